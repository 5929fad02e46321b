"""hhr-sim-hw's pieces: the config overlay, the overlay it writes, Motive's frame change."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from hhr import config as hcfg
from hhr.bridges.codecs import natnet
from hhr.bridges.natnet import NatNetConfig
from hhr.bridges.odrive_bridge import OdriveBridgeConfig
from hhr.bridges.serial_bridge import SerialBridgeConfig
from hhr.sim import devices


def test_an_overlay_changes_only_the_keys_it_names(tmp_path, monkeypatch, repo):
    base = repo / "config/robots/natnet.toml"
    (tmp_path / "config/robots").mkdir(parents=True)
    (tmp_path / "config/robots/natnet.toml").write_text('data_port = 4242\ninterface = "127.0.0.1"\n[bodies]\n"9" = "WAND"\n')
    monkeypatch.setenv(hcfg.OVERLAY_ENV, str(tmp_path))
    cfg = hcfg.load(NatNetConfig, base)
    assert cfg.data_port == 4242 and cfg.interface == "127.0.0.1"
    # tables merge: the base's bodies stay, the overlay's is added
    assert cfg.bodies["1"] == "ROBOT" and cfg.bodies["9"] == "WAND"
    assert cfg.multicast_group == "239.255.42.99"
    # --set still wins over both
    assert hcfg.load(NatNetConfig, base, ["data_port=5000"]).data_port == 5000
    # keyed by the path in the repository: config/spray.toml is not config/sim/spray.toml
    assert hcfg.overlay_path(repo / "config/sim/natnet.toml") is None
    # a config without an overlay file is read as it is
    assert hcfg.load(SerialBridgeConfig, repo / "config/robots/single_axis_serial.toml").port == "/dev/ttyACM0"
    monkeypatch.delenv(hcfg.OVERLAY_ENV)
    assert hcfg.load(NatNetConfig, base).data_port == 1511


def test_a_broken_overlay_is_named_in_the_error(tmp_path, monkeypatch, repo):
    (tmp_path / "config/robots").mkdir(parents=True)
    (tmp_path / "config/robots/natnet.toml").write_text("data_port = \n")
    monkeypatch.setenv(hcfg.OVERLAY_ENV, str(tmp_path))
    with pytest.raises(hcfg.ConfigError, match="overlay of"):
        hcfg.load(NatNetConfig, repo / "config/robots/natnet.toml")


def test_the_written_overlay_points_every_bridge_at_the_simulated_devices(tmp_path, monkeypatch, repo):
    dcfg = devices.load_devices("config/sim/drawing-devices.toml")
    files = devices.write_overlay(dcfg, tmp_path)
    assert set(files) == {"config/robots/natnet.toml", "config/robots/five_axis_servos_serial.toml",
                          "config/robots/five_axis_odrive.toml"}
    monkeypatch.setenv(hcfg.OVERLAY_ENV, str(tmp_path))
    nn = hcfg.load(NatNetConfig, repo / "config/robots/natnet.toml")
    assert nn.server_address == "127.0.0.1" and nn.interface == "127.0.0.1" and nn.data_port != 1511
    wrist = hcfg.load(SerialBridgeConfig, repo / "config/robots/five_axis_servos_serial.toml")
    assert wrist.port == str(tmp_path / "tty-wrist") and wrist.robot == "servos"
    od = hcfg.load(OdriveBridgeConfig, repo / "config/robots/five_axis_odrive.toml")
    base = tomllib.loads((repo / "config/robots/five_axis_odrive.toml").read_text())["axes"]
    # the same axes, gearing and joints; only the ports differ, one pty per ODrive
    assert [(a.joint, a.axis, a.turns_per_rad) for a in od.axes] == [(a["joint"], a["axis"], a["turns_per_rad"])
                                                                      for a in base]
    assert [a.port for a in od.axes] == [str(tmp_path / p) for p in ("odrive0", "odrive0", "odrive1")]


def test_motive_frame_change_is_the_inverse_of_the_bridges(tmp_path):
    rng = np.random.default_rng(4)
    for _ in range(20):
        p = rng.normal(size=3)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        if q[0] < 0:
            q = -q
        mp, mq = devices._to_motive(p, q)
        back_p, back_q = natnet.to_world(mp, mq, "y")
        assert np.allclose(back_p, p) and np.allclose(back_q, q)


def test_devices_config_needs_exactly_one_imu_board():
    with pytest.raises(hcfg.ConfigError, match="exactly one board"):
        hcfg.from_dict(devices.DevicesConfig, {"boards": [{"config": "a.toml"}, {"config": "b.toml"}]})


def test_servo_model_waits_its_dead_time_then_slews(tmp_path):
    b = devices.Board.__new__(devices.Board)
    b.cfg = devices.BoardConfig(config="x", servo_dead_s=0.01, servo_rate_rps=8.0)
    b.servo_events, b.servo_angle, b.servo_target, b.pulses = [], [0.0, 0.0], [0.0, 0.0], (0, 0)
    pulse = 1500 + round(0.4 * 636.62)
    b.servo_events.append((1_000_000_000, pulse, 1500))
    b.pulses = (pulse, 1500)
    got = [b.servos(1_000_000_000 + k * 1_000_000, 0.001)[0] for k in range(80)]
    assert got[9] == 0.0                       # within the dead time: still
    assert 0 < got[10] <= 0.008 + 1e-12        # then one tick's slew
    assert math.isclose(got[-1], (pulse - 1500) / 636.62, abs_tol=1e-9)  # there after 10 + 50 ms

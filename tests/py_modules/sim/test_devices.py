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


def _drive_rig(joint_max=(1.5708, 1.5708, 1.5708), jam=None):
    """Devices with one simulated ODrive (firmware 0.5.6's protocol, hhr.bridges.sims.odrive_sim) on axes 0-1
    moving world joints 0-1, over a five-axis world stub (its stops, and a linkage that jams where
    ``jam(joints)`` is true)."""
    from types import SimpleNamespace

    from hhr.bridges.sims import odrive_sim

    class Drive:   # OdriveDevice without its pty, on a test clock: the world's loop steps it
        def __init__(self):
            self.sim, self.now = odrive_sim.OdriveSim(0.01, baud=0), 0.0
            self.history = devices.DriveHistory()

        def step(self):
            self.sim.step(self.now)
            self.history.record(self.now, self.sim.axes)

    d = devices.Devices.__new__(devices.Devices)
    drive = Drive()
    d.drives, d.boards, d.counters = [drive], [], {}
    tpr = 1 / (2 * math.pi)
    d.axes = [(0, drive.sim.axes[0], tpr, 1.0, 0.0, drive.history, 0),
              (1, drive.sim.axes[1], tpr, 1.0, 0.0, drive.history, 1)]
    robot = SimpleNamespace(kind="five_axis", joint_min=[-0.0698] * 3 + [-0.26, -1.05],
                            joint_max=list(joint_max) + [0.61, 1.05])

    def fk(j):
        if jam is not None and jam(j):
            raise ValueError("the linkage cannot take this pose")
    world = SimpleNamespace(cfg=SimpleNamespace(robot=robot), joints=[0.2, 0.2, 0.2, 0.0, 0.0], utime=0, dt=0.001,
                            tick=0, joint_every=1, tip_fk=fk, joint_vel=[0.0] * 5)
    d.wall_minus_mono_ns = 0
    d.last_good = list(world.joints)
    for axis, j in ((drive.sim.axes[0], 0), (drive.sim.axes[1], 1)):
        axis.pos = axis.input_pos = tpr * world.joints[j]
    return d, drive, world


def _ask(drive, line: str) -> str:
    """One line to the simulated drive and its reply, as the bridge sends and reads it."""
    drive.sim.receive(line.encode() + b"\n", drive.now)
    return drive.sim.take_output(drive.now + 1.0).decode().strip()


def _run(d, drive, world, seconds):
    """The world on time: each tick at the drive's clock (bus time = the test clock)."""
    for _ in range(round(seconds / world.dt)):
        drive.now += world.dt
        world.tick += 1
        world.utime = round(drive.now * 1e6)
        d.actuate(world)


def test_a_world_catching_up_sees_the_arm_where_it_was_at_each_tick():
    # the world stalls 0.3 s while the drive moves its arm (the host descheduled the world, not the
    # drive's clock), then runs the missed ticks at once: each must read the arm as it was at that
    # tick. Before, every missed tick read the drive's present position: the move came in one step.
    d, drive, world = _drive_rig()
    _ask(drive, "w axis0.requested_state 8")
    _ask(drive, "w axis1.requested_state 8")
    tpr = 1 / (2 * math.pi)
    _run(d, drive, world, 0.05)
    _ask(drive, f"p 0 {tpr * 0.9:.6f} 0 0")          # joint 0: 0.2 -> 0.9 rad, tau 10 ms
    t_cmd = drive.now
    seen = []
    for _ in range(300):                               # the stall: the drive runs, the world does not
        drive.now += world.dt
        drive.step()
        seen.append((drive.now, drive.sim.axes[0].pos / tpr))
    for now, want in seen:                             # the catch-up: the world's missed ticks, at once
        world.tick += 1
        world.utime = round(now * 1e6)
        d.actuate(world)
        assert math.isclose(world.joints[0], want, abs_tol=1e-9), (now - t_cmd, world.joints[0], want)
    assert seen[0][1] < 0.35 and seen[-1][1] > 0.89     # the arm did move during the stall


def test_a_drive_held_by_its_arms_stop_reports_the_stop_not_its_setpoint():
    d, drive, world = _drive_rig(joint_max=(0.5, 1.5708, 1.5708))
    _ask(drive, "w axis0.requested_state 8")
    _ask(drive, "w axis1.requested_state 8")
    tpr = 1 / (2 * math.pi)
    _ask(drive, f"p 0 {tpr * 0.6:.6f} 0 0")   # 0.1 rad past joint 0's mechanical stop
    _ask(drive, f"p 1 {tpr * 0.3:.6f} 0 0")   # joint 1 free
    _run(d, drive, world, 0.3)
    pos0, vel0 = (float(x) for x in _ask(drive, "f 0").split())
    pos1, _ = (float(x) for x in _ask(drive, "f 1").split())
    assert world.joints[0] == 0.5
    assert math.isclose(pos0 / tpr, world.joints[0], abs_tol=1e-5), (pos0 / tpr, world.joints[0])  # at the stop
    assert abs(vel0) < 1e-6
    assert math.isclose(pos1 / tpr, 0.3, abs_tol=1e-3) and math.isclose(world.joints[1], pos1 / tpr, abs_tol=1e-9)
    # the setpoint is kept (the loop pushes on): back inside, it follows again
    _ask(drive, f"p 0 {tpr * 0.4:.6f} 0 0")
    _run(d, drive, world, 0.3)
    pos0, _ = (float(x) for x in _ask(drive, "f 0").split())
    assert math.isclose(pos0 / tpr, 0.4, abs_tol=1e-3) and math.isclose(world.joints[0], pos0 / tpr, abs_tol=1e-9)


def test_a_drive_whose_linkage_jams_reports_where_the_arm_stuck():
    d, drive, world = _drive_rig(jam=lambda j: j[0] - j[1] > 0.25)
    _ask(drive, "w axis0.requested_state 8")
    _ask(drive, "w axis1.requested_state 8")
    tpr = 1 / (2 * math.pi)
    _ask(drive, f"p 0 {tpr * 0.8:.6f} 0 0")   # joint 0 would go 0.6 past joint 1: the linkage jams at 0.25
    _run(d, drive, world, 0.3)
    pos0, _ = (float(x) for x in _ask(drive, "f 0").split())
    assert world.joints[0] - world.joints[1] <= 0.25
    assert math.isclose(pos0 / tpr, world.joints[0], abs_tol=1e-5), (pos0 / tpr, world.joints[0])
    assert d.counters.get("linkage_jammed", 0) > 0


def test_a_board_gets_every_imu_sample_of_a_catch_up_in_order():
    # a world catching up on a stall sends many samples at once, more than the socket to the board's
    # firmware holds: none is lost, the board reads them all in order once it reads again
    import socket
    import struct

    b = devices.Board.__new__(devices.Board)
    b.counters = {"send_errors": 0}
    b.sock, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    b.sock.setblocking(False)
    b.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    try:
        for k in range(2000):   # 2 s of 1 kHz samples, the board not reading
            b.imu(k * 1_000_000, (0.0, 0.0, 9.81), (0.0, 0.0, float(k)))
        assert b.counters["send_errors"] == 0
        theirs.setblocking(False)
        got = bytearray()
        for _ in range(10000):
            try:
                got += theirs.recv(65536)
            except BlockingIOError:
                b.flush()
                if not b.outbox:
                    try:
                        got += theirs.recv(65536)
                    except BlockingIOError:
                        break
        rec = struct.Struct("<cq6f")
        stamps = [rec.unpack_from(got, i)[1] for i in range(0, len(got), rec.size)]
        assert stamps == [k * 1_000_000 for k in range(2000)]
    finally:
        b.sock.close()
        theirs.close()


def test_drive_history_interpolates_and_keeps_only_its_window():
    from types import SimpleNamespace
    h = devices.DriveHistory(keep_s=1.0)
    assert h.at(0, 5.0) is None
    for i in range(5000):                    # 5 s at 1 kHz: axis 0 at 2 t, axis 1 at -t
        t = i * 1e-3
        h.record(t, [SimpleNamespace(pos=2 * t), SimpleNamespace(pos=-t)])
    assert math.isclose(h.at(0, 4.5005), 9.001, abs_tol=1e-9)     # between two steps
    assert math.isclose(h.at(1, 4.2), -4.2, abs_tol=1e-9)
    assert h.at(0, 9.0) == h.pos[-1][0]                            # ahead of the last step: the newest
    assert h.t[0] >= 4.999 - 2 * 1.0 and h.at(0, 0.0) == h.pos[0][0]   # older than kept: the oldest kept
    assert len(h.t) <= 2001

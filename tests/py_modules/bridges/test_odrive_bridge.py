"""OdriveBridge takes its links from outside, as the serial bridge's Bridge(cfg, bus, link) does: a node
test hands it an OdrivePort on a pty served by the simulated ODrive (firmware 0.5.6) in a thread, on a
memq:// bus, and the drive follows JOINT_CMD through that port. (The program against two drives in
their own processes: tests/integration/test_serial_odrive.py.)"""
import threading
import time

import pytest

from hhr import config as cfgmod
from hhr import msgs, process
from hhr.bridges.odrive_bridge import OdriveBridge, OdriveBridgeConfig, OdrivePort, open_ports
from hhr.bridges.sims.odrive_sim import OdriveSim, serve_pty
from hhr.bus import Bus

GEAR, OFFSET = 5.0, 0.25


@pytest.fixture
def drive(tmp_path):
    """A simulated ODrive on a pty: (its link, the sim)."""
    link, sim, stop, ready = str(tmp_path / "odrive0"), OdriveSim(tau_s=0.01, baud=0), [], threading.Event()
    t = threading.Thread(target=serve_pty, args=(sim, link, lambda: bool(stop), ready.set), daemon=True)
    t.start()
    assert ready.wait(20), "the simulated ODrive's pty never appeared"
    yield link, sim
    stop.append(1)
    t.join(20)


def config(link: str) -> OdriveBridgeConfig:
    return cfgmod.from_dict(OdriveBridgeConfig, {"axes": [
        {"joint": j, "port": link, "axis": j, "turns_per_rad": GEAR, "offset_turns": OFFSET} for j in range(2)]})


def test_the_bridge_drives_the_port_it_is_handed(drive):
    link, sim = drive
    cfg = config(link)
    port = OdrivePort(link, cfg.baud, cfg.checksum, cfg.reconnect_poll_s, cfg.reply_timeout_s)
    bus = Bus(process.MEMQ_URL)
    states = []
    bus.subscribe("JOINT_STATE", msgs.joint_state2_t, states.append)
    bridge = OdriveBridge(cfg, bus, {link: port})
    assert bridge.ports == {link: port} and bridge.ports[link] is port
    want = [0.3, -0.2]
    end = time.monotonic() + 30
    while time.monotonic() < end:
        m = msgs.joint_cmd2_t()
        m.utime, m.n, m.angle, m.reachable, m.clamp_dist_m = time.time_ns() // 1000, 5, want + [0.0] * 3, True, 0.0
        bus.publish("JOINT_CMD", m)
        t = time.monotonic() + 0.01
        while time.monotonic() < t:
            bridge.step(0.002)
        if states and all(abs(states[-1].angle[k] - want[k]) < 1e-3 for k in range(2)):
            break
    # through the port it was handed: that port connected, the drive took the setpoints, the read-back is on the bus
    assert port.counts["connects"] == 1
    assert [round(a.input_pos, 6) for a in sim.axes] == [round(GEAR * w + OFFSET, 6) for w in want]
    assert states and all(abs(states[-1].angle[k] - want[k]) < 1e-3 for k in range(2)), \
        [list(s.angle) for s in states[-3:]]
    bus.close()


def test_a_drive_without_its_port_is_refused_with_its_name(drive):
    link, _ = drive
    cfg = config(link)
    bus = Bus(process.MEMQ_URL)
    with pytest.raises(ValueError, match=f"no OdrivePort for {link}"):
        OdriveBridge(cfg, bus, {})
    other = OdrivePort(link + "-other", cfg.baud, cfg.checksum, cfg.reconnect_poll_s)
    with pytest.raises(ValueError, match="must open the device the axes name"):
        OdriveBridge(cfg, bus, {link: other})
    assert list(open_ports(cfg)) == [link]        # what the main hands in: one port per drive named
    bus.close()

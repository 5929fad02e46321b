"""Losses are counted wherever a channel carries a sequence number: in every
Python consumer's RIG_STATUS (missed:<CHANNEL>, 0 included) and in `hhr log
info` (which says "no seq" where a type has none, so the gap is never hidden)."""
from __future__ import annotations

import subprocess
import sys

import lcm
import numpy as np

from hhr import msgs
from hhr.bus import Bus, SeqGaps, StatusReporter
from hhr.busstats import BusStats, format_table
from hhr.paint_wire import full_update


def test_seq_gaps_rules():
    g = SeqGaps()
    for s in (5, 6, 9, 9, 10, 2, 3, 7):
        g.add(s)
    assert (g.first, g.missed, g.repeated, g.restarts, g.before_first) == (5, 2 + 3, 1, 1, 5)


def paint_updates(seqs):
    return [full_update(1000 + s, "m", np.zeros(4), np.ones(4), seq=s) for s in seqs]


def test_consumer_reports_missed_in_rig_status():
    bus = Bus("memq://", name="test")
    got = []
    bus.subscribe("PAINT_STATE", msgs.paint_update_t, lambda m: got.append(m.seq))
    bus.subscribe("IMU", msgs.imu_t, lambda m: None)
    status_seen = []
    bus.subscribe("RIG_STATUS", msgs.process_status_t,
                  lambda m: status_seen.append(dict(zip(m.counter_name, m.counter_value))))
    for m in paint_updates([0, 1, 4, 5, 9]):     # 2, 3, 6, 7, 8 lost
        bus.publish("PAINT_STATE", m)
    imu = msgs.imu_t()
    imu.seq = 7
    bus.publish("IMU", imu)
    bus.drain(0)
    StatusReporter(bus, "consumer").publish(1)
    bus.drain(0)
    assert got == [0, 1, 4, 5, 9]
    counters = status_seen[-1]
    assert counters["missed:PAINT_STATE"] == 5
    assert counters["missed:IMU"] == 0          # shown even when nothing was lost


def test_log_info_shows_gaps_and_where_they_cannot_be_seen(tmp_path, repo):
    path = tmp_path / "bus.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for m in paint_updates([0, 1, 2, 5, 6]):
        log.write_event(m.utime, "PAINT_STATE", m.encode())
    log.write_event(2000, "GANTRY_CMD", msgs.gantry_cmd_t().encode())   # the deprecated type, as in an old log
    log.close()
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "info", str(path)], capture_output=True,
                       text=True, cwd=repo)
    assert p.returncode == 0, p.stderr
    rows = {ln.split()[0]: ln for ln in p.stdout.splitlines()[2:] if ln.strip()}
    assert "2 MISSED" in rows["PAINT_STATE"], p.stdout
    assert "no seq" in rows["GANTRY_CMD"], p.stdout
    st = BusStats()
    for m in paint_updates([3, 4]):                 # a listener that came late
        st.add("PAINT_STATE", m.utime, m.encode())
    d = st.summary()["channels"]["PAINT_STATE"]
    assert d["missing"] == 0 and d["first_seq"] == 3
    assert "first seq 3" in format_table(st.summary())


def test_the_bus_numbers_every_message_of_a_bus_numbered_type_per_channel():
    bus = Bus("memq://", name="test")
    got = []
    bus.subscribe("JOINT_CMD", msgs.joint_cmd2_t, lambda m: got.append(("JOINT_CMD", m.seq)))
    bus.subscribe("EE_TARGET", msgs.ee_target2_t, lambda m: got.append(("EE_TARGET", m.seq)))
    imu_seen = []
    bus.subscribe("IMU", msgs.imu_t, lambda m: imu_seen.append(m.seq))
    for _ in range(3):
        m = msgs.joint_cmd2_t()
        m.seq = 99                      # whatever the caller left there: the bus numbers it
        bus.publish("JOINT_CMD", m)
    bus.publish("EE_TARGET", msgs.ee_target2_t())
    imu = msgs.imu_t()
    imu.seq = 41                        # the source's own sample counter: kept
    bus.publish("IMU", imu)
    bus.drain(0)
    assert got == [("JOINT_CMD", 0), ("JOINT_CMD", 1), ("JOINT_CMD", 2), ("EE_TARGET", 0)]
    assert imu_seen == [41]
    assert bus.seq["JOINT_CMD"].missed == 0 and bus.seq["JOINT_CMD"].repeated == 0


def test_every_type_a_consumer_depends_on_carries_a_sequence_number():
    """The rule of lcmtypes/README.md: every live type numbers its messages (RIG_STATUS and the log
    manifest excepted); the deprecated ones are read from old logs only."""
    import re
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[3] / "lcmtypes" / "README.md").read_text()
    deprecated = set(re.findall(r"`([a-z_]+_t)`", readme.split("Deprecated types:")[1].split("**Sequence")[0]))
    deprecated -= {n for n in deprecated if n.endswith("2_t") or n in ("paint_update_t",)}
    assert "state_t" in deprecated and "paint_state_t" in deprecated, deprecated
    for name, cls in msgs.TYPES.items():
        if name in deprecated or name in ("process_status_t", "log_manifest_t"):
            continue
        assert "seq" in cls.__slots__ or name == "rigid_body_t", f"{name} has no sequence number"

"""hhr-logger counts, per channel whose type has a sequence number, the messages it
never got: in its RIG_STATUS (missed:<CHANNEL>, 0 included) and when it stops."""
from __future__ import annotations

import signal
import subprocess
import time

import lcm
import numpy as np

from conftest import program
from hhr import msgs
from hhr.paint_wire import full_update

DEADLINE_S = 30.0


def test_logger_reports_sequence_gaps(lcm_url, tmp_path):
    log = tmp_path / "bus.lcmlog"
    p = subprocess.Popen([program("hhr-logger"), str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    lc = lcm.LCM(lcm_url)
    seen = {}

    def on_status(_c, d):
        m = msgs.process_status_t.decode(d)
        if m.process == "hhr-logger":
            seen.update(dict(zip(m.counter_name, m.counter_value)))
    lc.subscribe("RIG_STATUS", on_status)
    try:
        t_end = time.monotonic() + DEADLINE_S
        sent = False
        while time.monotonic() < t_end and not (sent and seen.get("missed:IMU") == 3
                                                 and seen.get("missed:PAINT_STATE") == 0
                                                 and seen.get("missed:GANTRY_CMD") == 1):
            if not sent and seen:           # the logger is up (it reported once): now the traffic
                for s in (0, 1, 2, 6, 7):   # 3, 4, 5 lost
                    m = msgs.imu_t()
                    m.utime, m.seq = 1000 + s, s
                    lc.publish("IMU", m.encode())
                for s in (0, 1):
                    lc.publish("PAINT_STATE", full_update(s, "m", np.zeros(3), np.ones(3), seq=s).encode())
                for s in (0, 1, 3, 4):      # a bus-numbered type (seq at byte 16): 1 lost
                    g = msgs.gantry_cmd2_t()
                    g.utime, g.seq = 2000 + s, s
                    lc.publish("GANTRY_CMD", g.encode())
                lc.publish("OLD_GANTRY_CMD", msgs.gantry_cmd_t().encode())   # deprecated type, no seq: not counted
                sent = True
            lc.handle_timeout(100)
    finally:
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=DEADLINE_S)
    assert seen.get("missed:IMU") == 3 and seen.get("missed:PAINT_STATE") == 0, seen
    assert seen.get("missed:GANTRY_CMD") == 1, seen
    assert not any(k == "missed:OLD_GANTRY_CMD" for k in seen)
    assert "4 missed (sequence gaps)" in err and "IMU: 3 missed" in err and "GANTRY_CMD: 1 missed" in err, err

"""The simulated world falling behind real time (a loaded host descheduling hhr-sim-hw), seen through
the hardware path of spray-hw: the real hhr-fw-sim, hhr-serial-bridge, hhr-natnet and hhr-eskf.

A real IMU chip samples on its own clock whatever the host does, so a world that is late with its
samples must not show the rig a hole in the IMU stream: the simulated chip's late samples still go
out one frame per IMU period, each with its own time. Before, the firmware's read after a stall
averaged every sample that had piled up into one frame stamped with the first one's time (and a
stall longer than its 64-sample queue lost the oldest): the next frame came 60-300 ms later and
the ESKF reset on the gap (imu_gaps), about once per stall of the loaded-machine bench-hil runs."""
from __future__ import annotations

import numpy as np

from hhr import msgs
from integration.test_hw_faults import Rig

PERIOD_US = 2000   # config/sim/spray-devices.toml: the robot's board streams IMU frames at 500 Hz


def test_a_world_stall_leaves_no_hole_in_the_imu_stream_and_the_eskf_does_not_reset(lcm_url, tmp_path):
    rig = Rig("procman/spray-hw.procman", "config/sim/spray-devices.toml", ["world", "robot", "mocap", "eskf"],
              tmp_path, lcm_url)
    imu: list[int] = []
    rig.lc.subscribe("IMU", lambda _c, d: imu.append(msgs.imu_t.decode(d).utime)).set_queue_capacity(100000)
    OK = msgs.state2_t.STATUS_OK
    try:
        assert rig.wait_for(lambda: sum(m.status == OK for _, m in rig.got["STATE_ROBOT"]) > 1000, 90), \
            "the ESKF never tracked through the hardware path"
        rig.spin(1.0)
        before = rig.status("eskf")
        n0 = len(imu)
        for stall_ms in (80, 150, 300):
            rig.fault(f"world_stall {stall_ms}")
            rig.spin(2.0)
        n1 = len(imu)
        assert rig.wait_for(lambda: rig.status("eskf").get("imu_in", 0) >= before.get("imu_in", 0) + 2000, 30)
        after = rig.status("eskf")
        world = (tmp_path / "run" / "world.stderr").read_text()
        assert world.count("fault world_stall") == 3, world
        t = np.array(imu[n0:n1])
        gaps = np.diff(t)
        # one frame per period through every stall: no hole, nothing twice, the clock mapping's slew aside
        assert gaps.max() <= PERIOD_US * 1.5 and gaps.min() > 0, \
            f"IMU stamps jump by {gaps.max()} us ({np.sum(gaps > 1.5 * PERIOD_US)} holes), min step {gaps.min()} us"
        assert after.get("imu_gaps", 0) == before.get("imu_gaps", 0), (before, after)
        assert after.get("resets", 0) == before.get("resets", 0), (before, after)
        # and it tracks on: poses fused after the last stall
        assert after.get("mocap_fused", 0) > before.get("mocap_fused", 0) + 300, (before, after)
    finally:
        rig.stop()

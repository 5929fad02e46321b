"""hhr-serial-bridge against hhr-fw-sim (the real firmware core) on a real pty, driven from the real LCM bus.

The simulator's event log says what the simulated hardware did and when, in
the device's own clock, which runs 80 ppm fast so the clock sync is tested
too. Timing checks compare device times (what the firmware did against when
the bus asked for it), not how long the test took.
"""
import signal

import numpy as np

import pytest
from conftest import program
from hhr.bridges.sims.fw_sim import BusProbe, SimDevice, now_us, start_bridge
from hhr.process import stop_child

from hhr import msgs
from hhr.bridges.codecs import nozzles

SYNC_TOL_US = 3000  # clock-sync error + the 1 ms control tick


@pytest.fixture
def rig(request, tmp_path, lcm_url):
    robot, sim_args = request.param if hasattr(request, "param") else ("single_axis", ())
    dev = SimDevice(program("hhr-fw-sim"), tmp_path, "--robot", robot, "--drift-ppm", "80", *sim_args)
    br = None
    try:
        br = start_bridge(program("hhr-serial-bridge"), robot, dev.link, lcm_url)
        yield dev, BusProbe(lcm_url)
    finally:
        if br is not None:
            stop_child(br)
        dev.stop()
    out, err = br.communicate()
    assert br.returncode == 0, f"bridge exited {br.returncode}: {err}"


def ready(bus):
    """The bridge has synced the device's clock well: 5 exchanges, the best within a 2 ms round trip,
    and the published mapping has slewed in all but 0.5 ms of the fit's last correction.

    (On a loaded machine the first exchanges can take several ms each way; the timing checks
    below are about the firmware and the mapping, so they start once the mapping is good.)
    """
    def good():
        st = bus.status()
        return (st.get("clock_samples", 0) >= 5 and st.get("clock_rtt_us", 1 << 30) < 2000
                and abs(st.get("clock_slew_us", 1 << 30)) < 500)
    assert bus.wait_for(good, 15), f"the bridge never synced well: {bus.status()}"
    assert bus.wait_for(lambda: len(bus.got["JOINT_STATE"]) > 5, 5)


def homed(bus):
    js = bus.got["JOINT_STATE"]
    went = any(j.angle[0] < -0.1 for j in js)
    return went and js and abs(js[-1].angle[0]) < 1e-4 and js[-1].vel[0] == 0.0


def gantry(bus, pos, arrive):
    m = msgs.gantry_cmd2_t()
    m.utime, m.pos_m, m.arrive_utime = now_us(), pos, arrive
    bus.publish("GANTRY_CMD", m)


def valve(bus, on, off, utime=None):
    m = msgs.valve_schedule2_t()
    m.utime = now_us() if utime is None else utime
    m.n_on, m.on_utime, m.n_off, m.off_utime = len(on), list(on), len(off), list(off)
    bus.publish("VALVE_SCHEDULE", m)


def test_gantry_reaches_the_commanded_position_at_the_commanded_bus_time(rig):
    dev, bus = rig
    # given the bridge homed the robot after connecting
    assert bus.wait_for(lambda: homed(bus), 20), "robot never homed"
    # when a 10 Hz planner asks for 40 mm at a time 0.6 s ahead
    arrive = now_us() + 600_000
    bus.spin(0.9, every=lambda: gantry(bus, 0.04, arrive))
    # then JOINT_STATE (device times mapped onto bus time) shows it got there at that time, not before
    js = [j for j in bus.got["JOINT_STATE"] if j.utime > arrive - 600_000]
    there = [j for j in js if abs(j.angle[0] - 0.04) < 0.5e-3]
    assert there, f"never reached 0.04 m: last {js[-1].angle[0] if js else None}"
    assert there[0].utime >= arrive - 40_000, f"arrived {(arrive - there[0].utime) / 1e3:.1f} ms early"
    assert there[0].utime <= arrive + 10_000, f"arrived {(there[0].utime - arrive) / 1e3:.1f} ms late"
    st = bus.status()
    assert st.get("dev_late_arrivals") == 0 and st.get("resyncs") == 1


def test_valve_opens_and_closes_at_the_commanded_bus_times(rig):
    dev, bus = rig
    ready(bus)
    t = now_us()
    on, off = [t + 300_000, t + 500_000], [t + 400_000, t + 600_000]
    bus.spin(0.8, every=lambda: valve(bus, on, off))
    ev = [e for e in dev.events("valve") if e["dev_us"] > dev.true_dev_us(t)]
    assert [e["open"] for e in ev] == [1, 0, 1, 0], ev
    for e, want in zip(ev, [on[0], off[0], on[1], off[1]]):
        err = e["dev_us"] - dev.true_dev_us(want)
        assert -SYNC_TOL_US < err < SYNC_TOL_US, f"acted {err / 1e3:.2f} ms from the commanded time"
    # and the bridge reports each switch on VALVE_STATE, stamped with the device's time of it on the bus clock
    vs = [m for m in bus.got["VALVE_STATE"] if m.utime > t]
    assert [m.open for m in vs] == [True, False, True, False], [(m.utime - t, m.open) for m in vs]
    for m, want in zip(vs, [on[0], off[0], on[1], off[1]]):
        assert abs(m.utime - want) < SYNC_TOL_US, f"VALVE_STATE {(m.utime - want) / 1e3:.2f} ms from the switch"


def test_watchdog_shuts_the_valve_when_the_planner_stops(rig):
    dev, bus = rig
    ready(bus)
    t = now_us()
    on, off = [t + 100_000], [t + 5_000_000]
    sent = []  # when each command went out

    def plan():
        valve(bus, on, off)
        sent.append(now_us())

    bus.spin(0.5, every=plan)
    last_cmd = sent[-1]  # the device got it after this, and is fed for 200 ms from then at least
    # when the planner stops (the bridge stops its keepalives 0.25 s later), the firmware's watchdog shuts
    # the valve. On a loaded host the watchdog may also have shut it mid-way (a bridge descheduled for
    # over 200 ms: the safe state) and the next command reopened it, so wait for the final close: every
    # command through the bridge, the valve shut since the last was sent
    def shut_for_good():
        ev = dev.events("valve")
        return (bus.status().get("valve_schedule_in") == len(sent) and ev and ev[-1]["open"] == 0
                and ev[-1]["dev_us"] > dev.true_dev_us(last_cmd))
    assert bus.wait_for(shut_for_good, 20), (len(sent), bus.status().get("valve_schedule_in"), dev.events("valve"))
    closed = dev.events("valve")[-1]
    assert closed["dev_us"] < dev.true_dev_us(off[0]) - 1_000_000, "closed by the schedule, not the watchdog"
    assert closed["dev_us"] > dev.true_dev_us(last_cmd) + 200_000, "closed before the watchdog period"
    # the firmware says it acted on no schedule (sched_us 0: the watchdog)
    acted = [e for e in dev.events("actuation") if e["dev_us"] == closed["dev_us"] and e["open"] == 0]
    assert acted and acted[-1]["sched_us"] == 0, acted
    assert bus.wait_for(lambda: bus.status().get("dev_watchdog_trips", 0) >= 1, 3)


def test_trigger_press_reaches_the_bus_with_a_synced_time(rig):
    dev, bus = rig
    ready(bus)
    assert bus.wait_for(lambda: bus.got["TRIGGER"], 3), "no initial TRIGGER state"
    assert not bus.got["TRIGGER"][0].pressed
    bus.got["TRIGGER"].clear()
    t = now_us()
    dev.signal(signal.SIGUSR2)
    assert bus.wait_for(lambda: bus.got["TRIGGER"], 3), "no TRIGGER"
    tr = bus.got["TRIGGER"][0]
    assert tr.pressed
    # debounced for 5 ms; the signal, the sim's 1 ms loop and the sync add a little
    assert t - 5_000 < tr.utime < t + 100_000, (tr.utime - t) / 1e3
    dev.signal(signal.SIGUSR2)
    assert bus.wait_for(lambda: len(bus.got["TRIGGER"]) == 2, 3)
    assert not bus.got["TRIGGER"][1].pressed


def test_unplug_and_replug_reconnects_resyncs_and_acts_on_time_again(rig):
    dev, bus = rig
    assert bus.wait_for(lambda: bus.status().get("resyncs") == 1, 20)  # a loaded host starts Python slowly
    dev.signal(signal.SIGUSR1)  # unplugged for 200 ms
    assert bus.wait_for(lambda: bus.status().get("disconnects", 0) >= 1 and bus.status().get("resyncs") == 2, 20), bus.status()
    n = len(bus.got["JOINT_STATE"])
    bus.spin(0.3)
    assert len(bus.got["JOINT_STATE"]) > n + 20, "joint state did not resume"
    t = now_us()
    on, off = [t + 200_000], [t + 300_000]
    bus.spin(0.5, every=lambda: valve(bus, on, off))
    ev = [e for e in dev.events("valve") if e["dev_us"] > dev.true_dev_us(t)]
    assert [e["open"] for e in ev] == [1, 0]
    assert abs(ev[0]["dev_us"] - dev.true_dev_us(on[0])) < SYNC_TOL_US


@pytest.mark.parametrize("rig", [("single_axis", ("--corrupt", "0.01", "--drop", "0.01", "--seed", "7"))],
                         indirect=True)
def test_corrupted_and_dropped_bytes_never_cause_a_wrong_actuation(rig):
    dev, bus = rig
    ready(bus)
    t0 = now_us()
    # a pulse every 50 ms (on for 20 ms); a 40 Hz planner restates the next two pulses in every schedule,
    # so each pulse goes out in about four frames and a lost one is made up by the next (short frames:
    # at 2 % lost or corrupted bytes a 49-byte frame survives 37 % of the time)
    on = [t0 + 300_000 + 50_000 * k for k in range(400)]
    off = [x + 20_000 for x in on]
    sent_on, sent_off = set(), set()

    def plan():
        t = now_us()
        pend_on = [x for x in on if x > t][:2]
        pend_off = [x for x in off if x > t][:2]
        sent_on.update(pend_on)
        sent_off.update(pend_off)
        valve(bus, pend_on, pend_off, utime=t)

    # until 30 pulses have been sent and are over, or 20 s: a loaded machine takes longer, never fails this
    end = now_us() + 20_000_000
    while now_us() < end and len([x for x in sent_off if x < now_us()]) < 60:
        plan()
        bus.spin(0.025)
    bus.spin(0.3)  # what was sent ahead has acted; the watchdog has closed the valve
    sent = sorted([(x, 1) for x in sent_on] + [(x, 0) for x in sent_off])
    assert len(sent) >= 60, f"the planner got out only {len(sent)} events in 20 s"
    want = sorted([(dev.true_dev_us(x), 1) for x in on] + [(dev.true_dev_us(x), 0) for x in off])

    def planned(x):  # the state the plan gives at device time x
        past = [st for w, st in want if w <= x]
        return past[-1] if past else 0

    acted = [e for e in dev.events("actuation") if e["dev_us"] > dev.true_dev_us(t0)]
    # wrong: the valve went to a state the plan does not give at that time (a schedule that arrived
    # late opens late, inside its interval: late, not wrong). The watchdog shutting the valve when
    # no valid frame got through for 200 ms (sched_us 0) is the safe state, not a wrong actuation.
    watchdog = [e for e in acted if e["sched_us"] == 0]
    assert all(e["open"] == 0 for e in watchdog)
    wrong = [e for e in acted if e["sched_us"] != 0
             and e["open"] not in {planned(e["dev_us"] + d) for d in (-SYNC_TOL_US, 0, SYNC_TOL_US)}]
    assert not wrong, f"{len(wrong)} wrong actuations: {wrong[:3]}"
    # the firmware never acts before the scheduled time it reports acting on
    early = [e for e in acted if e["sched_us"] != 0 and e["dev_us"] < e["sched_us"]]
    assert not early, f"{len(early)} actuations before their time: {early[:3]}"
    # delivered: the firmware acted on the event itself (its own log names the scheduled time, mapped
    # through the clock sync), however late a starved host got the frame out; ~1/3 of the frames carry
    # a corrupted or dropped byte and restated schedules make up most of them
    delivered = [(x, st) for x, st in sent
                 if any(e["open"] == st and abs(e["sched_us"] - dev.true_dev_us(x)) < SYNC_TOL_US for e in acted)]
    assert len(delivered) >= len(sent) // 4, f"only {len(delivered)} of {len(sent)} sent events acted on"
    # and the schedule ahead works: some of them acted within one control tick of their time
    on_time = [e for e in acted if e["sched_us"] != 0 and e["dev_us"] - e["sched_us"] <= 1000]
    assert on_time, "no event acted at its scheduled time: every frame arrived after its event"
    st = bus.status()
    assert sum(v for k, v in st.items() if k.startswith("rx_bad_")) > 0, st
    assert sum(v for k, v in st.items() if k.startswith("dev_rx_bad_")) > 0, st


@pytest.mark.parametrize("rig", [("inkjet", ())], indirect=True)
def test_inkjet_fires_the_nozzles_under_the_commanded_position_while_the_valve_is_open(rig):
    dev, bus = rig
    ready(bus)
    pos = nozzles.nozzle_pos_m(20)
    want_n = len(nozzles.nozzles_at(pos, 0.5e-3))
    t = now_us()
    on, off = [t + 200_000], [t + 300_000]

    def plan():
        gantry(bus, pos, t)
        valve(bus, on, off)

    bus.spin(0.6, every=plan)
    fires = [e for e in dev.events("fire") if e["dev_us"] > dev.true_dev_us(t)]
    assert fires, "never fired"
    assert {e["nozzles"] for e in fires} == {want_n}
    assert abs(fires[0]["dev_us"] - dev.true_dev_us(on[0])) < SYNC_TOL_US
    assert abs(fires[-1]["dev_us"] - dev.true_dev_us(off[0])) < SYNC_TOL_US
    assert 90 <= len(fires) <= 102, f"{len(fires)} drops in 100 ms at 1 kHz"


@pytest.mark.parametrize("rig", [("servos", ())], indirect=True)
def test_servos_follow_joint_cmd_and_go_limp_when_it_stops(rig):
    dev, bus = rig
    assert bus.wait_for(lambda: bus.status().get("resyncs", 0) >= 1, 10), "the bridge never synced"

    def ik():
        m = msgs.joint_cmd2_t()
        m.utime, m.n, m.angle = now_us(), 5, [0.1, 0.2, 0.3, 0.5, -0.25]
        m.reachable, m.clamp_dist_m = True, 0.0
        bus.publish("JOINT_CMD", m)

    bus.spin(0.6, every=ik, period_s=0.01)
    pulses = [e for e in dev.events("servo") if e["pulse_us"]]
    assert pulses, "the servos were never driven"
    assert {(e["idx"], e["pulse_us"]) for e in pulses[-2:]} == {(0, round(1500 + 0.5 * 636.62)),
                                                               (1, round(1500 - 0.25 * 636.62))}
    wrist = bus.got["JOINT_STATE_WRIST"]
    assert wrist and list(wrist[-1].angle) == [0.5, -0.25]
    # when the IK stops, the firmware's watchdog stops the pulses
    assert bus.wait_for(lambda: dev.events("servo")[-1]["pulse_us"] == 0, 3)


@pytest.mark.parametrize("rig", [("single_axis", ("--imu-hz", "200"))], indirect=True)
def test_robot_imu_samples_reach_the_bus_with_synced_times(rig):
    dev, bus = rig
    ready(bus)
    t = now_us()
    assert bus.wait_for(lambda: len([m for m in bus.got["IMU"] if m.utime > t]) >= 40, 5), len(bus.got["IMU"])
    imu = [m for m in bus.got["IMU"] if m.utime > t]
    assert all(abs(m.accel[2] - 9.81) < 1e-4 and list(m.gyro) == [0.0, 0.0, 0.0] for m in imu)
    # every sample the bridge published arrived, once and in order
    seq = np.array([m.seq for m in imu])
    assert np.all(np.diff(seq) == 1), f"bridge seq jumps at {[(a, b) for a, b in zip(seq, seq[1:]) if b != a + 1][:5]}"
    # 200 Hz of device time, mapped onto bus time: a whole number of 5 ms periods apart (more than one only
    # where frames were lost on the link, which the bridge counts), never a step in the clock mapping
    u = np.array([m.utime for m in imu])
    dt = np.diff(u)
    k = np.rint(dt / 5000)
    off = np.nonzero((k < 1) | (np.abs(dt - 5000 * k) >= 1000))[0]
    assert not len(off), f"{len(off)} of {len(dt)} intervals off: " + ", ".join(
        f"seq {seq[i]}->{seq[i + 1]}: {dt[i]} us" for i in off[:8])
    missing = int(np.sum(k - 1))
    if missing:
        assert bus.wait_for(lambda: bus.status().get("rx_lost", 0) >= missing, 5), (missing, bus.status())

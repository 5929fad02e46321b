"""The simulated world: deterministic, physically consistent, and what its
config says (rates, latency, noise, dropouts, actuators)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hhr import msgs
from hhr.config import ConfigError, from_dict, load
from hhr import rotation as rot
from hhr.sim.world import GRAVITY, SimConfig, World


def run(cfg: SimConfig, seconds: float, feed=None):
    w = World(cfg)
    out = []
    for _ in range(round(seconds * cfg.imu.rate_hz)):
        if feed:
            feed(w)
        out.extend(w.step())
    return w, out


def by_channel(out, ch):
    return [m for c, m in out if c == ch]


def cfg_with(**sections) -> SimConfig:
    return from_dict(SimConfig, sections)


def test_same_seed_same_world_other_seed_other_world():
    a = [m.encode() for _, m in run(cfg_with(seed=3), 1.0)[1]]
    b = [m.encode() for _, m in run(cfg_with(seed=3), 1.0)[1]]
    c = [m.encode() for _, m in run(cfg_with(seed=4), 1.0)[1]]
    assert a == b
    assert a != c


def test_imu_integrates_to_the_truth():
    """Strapdown integration of noise- and bias-free IMU samples reproduces the
    true trajectory: the IMU says exactly what moved the body."""
    cfg = cfg_with(imu={"accel_noise": 0.0, "gyro_noise": 0.0, "accel_bias_init": [0, 0, 0],
                        "gyro_bias_init": [0, 0, 0], "accel_bias_walk": 0.0, "gyro_bias_walk": 0.0},
                   truth_rate_hz=1000.0)
    w, out = run(cfg, 5.0)
    imu = by_channel(out, "IMU")
    truth = by_channel(out, "TRUTH_ROBOT")
    assert len(imu) == len(truth) == 5000
    p, v, q = list(truth[0].pos), list(truth[0].vel), tuple(truth[0].quat)
    dt = 1e-3
    worst_p = worst_q = 0.0
    for k in range(len(imu) - 1):
        a_world = rot.qrotate(q, imu[k].accel)
        a_world = (a_world[0], a_world[1], a_world[2] - GRAVITY)
        v = [vi + ai * dt for vi, ai in zip(v, a_world)]
        p = [pi + vi * dt for pi, vi in zip(p, v)]
        q = rot.qnormalize(rot.qmul(q, rot.qexp(tuple(g * dt for g in imu[k].gyro))))
        t = truth[k + 1]
        worst_p = max(worst_p, math.dist(p, t.pos))
        worst_q = max(worst_q, rot.angle_between(q, tuple(t.quat)))
    assert worst_p < 1e-6 and worst_q < 1e-9, (worst_p, worst_q)


def test_at_rest_the_accelerometer_reads_plus_g():
    cfg = cfg_with(hand={"path": "hold", "error": {"pos_dev_m": 0.0, "rot_dev_rad": 0.0, "tremor_amp_m": 0.0,
                                                    "tremor_rot_rad": 0.0}},
                   imu={"accel_noise": 0.0, "accel_bias_init": [0, 0, 0], "accel_bias_walk": 0.0})
    _, out = run(cfg, 0.5)
    last = by_channel(out, "IMU")[-1]
    assert last.accel == pytest.approx([0.0, 0.0, GRAVITY], abs=1e-6)


def test_mocap_rate_latency_noise_and_marker_offset():
    cfg = cfg_with(truth_rate_hz=1000.0)
    _, out = run(cfg, 10.0)
    mocap = by_channel(out, "MOCAP_ROBOT")
    truth = {m.utime: m for m in by_channel(out, "TRUTH_ROBOT")}
    assert 995 <= len(mocap) <= 1000
    assert {m.utime_recv - m.utime for m in mocap} == {13000}
    assert all(m.body == "ROBOT" and m.tracked for m in mocap)
    errs, rerrs = [], []
    for m in mocap:
        t = truth[m.utime]
        q_bm = rot.quat_from_euler_zyx(0.3, 0.0, 0.0)
        p_marker = np.add(t.pos, rot.qrotate(tuple(t.quat), (0.03, 0.02, 0.06)))
        errs.append(np.subtract(m.pos, p_marker))
        rerrs.append(rot.angle_between(tuple(m.quat), rot.qmul(tuple(t.quat), q_bm)))
    std = np.std(errs, axis=0)
    assert std == pytest.approx([0.0002] * 3, rel=0.15)
    assert np.mean(np.abs(np.mean(errs, axis=0))) < 3e-5
    # |3-D gaussian rotation| has mean sigma * sqrt(8/pi)
    assert np.mean(rerrs) == pytest.approx(0.001 * math.sqrt(8 / math.pi), rel=0.15)


def test_mocap_jitter_phase_and_dropouts():
    cfg = cfg_with(mocap={"jitter_ms": 11.0, "phase_ms": 0.5, "dropout_rate_hz": 1.0, "dropout_mean_s": 0.3})
    w, out = run(cfg, 30.0)
    mocap = by_channel(out, "MOCAP_ROBOT")
    lat = np.array([m.utime_recv - m.utime for m in mocap])
    assert lat.min() >= 13000 and lat.max() <= 24000 and lat.std() > 2000
    assert {(m.utime - cfg.start_utime) % 10000 for m in mocap} == {500}
    untracked = [m for m in mocap if not m.tracked]
    assert 0.05 < len(untracked) / len(mocap) < 0.6
    assert w.counters["mocap_dropped"] == len(untracked)
    # messages are published in order of arrival, never before they arrive
    recv = [m.utime_recv for m in mocap]
    assert recv == sorted(recv)


def test_human_error_matches_its_config():
    """Over a long hold, the body's deviation from the requested point has the
    configured RMS (thesis ch. 5: about 63 mm)."""
    cfg = cfg_with(hand={"path": "hold", "centre": [0, 0, 1]}, mocap={"rate_hz": 10.0})
    _, out = run(cfg, 120.0)
    pos = np.array([m.pos for m in by_channel(out, "TRUTH_ROBOT")])
    rms = math.sqrt(np.mean(np.sum((pos - [0, 0, 1]) ** 2, axis=1)))
    assert 0.035 < rms < 0.09, rms


def test_tremor_band_shows_in_the_accelerometer():
    cfg = cfg_with(hand={"path": "hold"}, imu={"accel_noise": 0.0})
    _, out = run(cfg, 8.0)
    a = np.array([m.accel for m in by_channel(out, "IMU")])[:, 0]
    spec = np.abs(np.fft.rfft(a - a.mean()))
    f = np.fft.rfftfreq(len(a), 1e-3)
    band = spec[(f >= 8) & (f <= 12)].sum()
    outside = spec[(f > 20) & (f < 200)].sum()
    assert band > outside


def test_five_axis_joints_follow_commands_within_limits():
    cfg = cfg_with(robot={"kind": "five_axis"})
    cmd = msgs.joint_cmd2_t()
    cmd.n, cmd.angle = 5, [1.0, 2.0, -1.0, 0.3, 0.0]  # alpha2 above its range, alpha3 below

    def feed(w):
        if w.tick == 10:
            w.on_joint_cmd(cmd)
    w, out = run(cfg, 0.5, feed)
    js = by_channel(out, "JOINT_STATE")
    assert len(js) == 100  # 200 Hz
    final = js[-1].angle
    r = cfg.robot
    assert final[0] == pytest.approx(1.0, abs=1e-9)
    assert final[1] == pytest.approx(r.joint_max[1]) and final[2] == pytest.approx(r.joint_min[2])
    speeds = np.abs(np.diff([j.angle for j in js], axis=0)) / 0.005
    assert np.all(speeds <= np.array(r.joint_rate_max) + 1e-9)
    bad = msgs.joint_cmd2_t()
    bad.n, bad.angle = 5, [float("nan")] * 5
    w.on_joint_cmd(bad)
    assert w.counters["bad_joint_cmd"] == 1 and w.joint_goal[0] == pytest.approx(1.0)


def test_gantry_arrives_on_time_and_valve_follows_schedule():
    cfg = cfg_with(robot={"kind": "single_axis", "trigger": [[0.1, 0.3]]})
    t0 = cfg.start_utime
    g = msgs.gantry_cmd2_t()
    g.utime, g.pos_m, g.arrive_utime = t0, 0.05, t0 + 400_000
    vs = msgs.valve_schedule2_t()
    vs.utime = t0
    vs.n_on, vs.on_utime, vs.n_off, vs.off_utime = 1, [t0 + 200_000], 1, [t0 + 350_000]

    def feed(w):
        if w.tick == 0:
            w.on_gantry_cmd(g)
            w.on_valve_schedule(vs)
    _, out = run(cfg, 0.6, feed)
    js = {m.utime: m.angle[0] for m in by_channel(out, "JOINT_STATE")}
    assert js[t0 + 400_000] == pytest.approx(0.05, abs=0.004)
    assert js[t0 + 200_000] < 0.045   # it moves over the time it was given, not at once
    valve = [(m.utime, m.open) for m in by_channel(out, "TRUTH_VALVE")]
    opened = [t for t, o in valve if o]
    assert min(opened) == t0 + 200_000 and max(opened) < t0 + 350_000
    # VALVE_STATE: the same transitions as the firmware reports them, stamped when the valve
    # switched, on the bus 2-3 ms later (config valve_report_latency_ms + jitter), never the truth's instant
    tick_utime = [m.utime for ch, m in out if ch == "IMU"]
    heard = {}
    k = -1
    for i, (ch, m) in enumerate(out):
        if ch == "IMU":
            k += 1
        elif ch == "VALVE_STATE":
            heard.setdefault((m.utime, m.open), tick_utime[k])
    reported = sorted(heard)
    assert reported == sorted(set(valve)), "VALVE_STATE reports what TRUTH_VALVE shows"
    lat = [heard[e] - e[0] for e in reported]
    assert all(2_000 <= d <= 3_000 for d in lat), lat
    trig = [(m.utime - t0, m.pressed) for m in by_channel(out, "TRIGGER")]
    changes = [x for i, x in enumerate(trig) if i == 0 or x[1] != trig[i - 1][1]]
    assert changes == [(0, False), (100_000, True), (300_000, False)]
    assert [t for t, _ in trig] == [k * 100_000 for k in range(6)]   # and the state at 10 Hz
    tips = by_channel(out, "TRUTH_TIP")
    assert len(tips) == len(js)


def test_steer_brings_the_reach_point_to_the_target():
    cfg = cfg_with(hand={"path": "steer", "error": {"pos_dev_m": 0.0, "rot_dev_rad": 0.0}})
    target = msgs.ee_target2_t()
    target.pos, target.axis = [0.3, 0.2, 0.9], [0, 0, -1]

    def feed(w):
        w.on_ee_target(target)
    w, _ = run(cfg, 4.0, feed)
    reach = np.add(w.pos, rot.qrotate(w.quat, cfg.hand.steer_offset))
    assert np.linalg.norm(reach - target.pos) < 0.01


def test_bad_configs_are_refused_naming_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"config.hand: path 'fly'"):
        from_dict(SimConfig, {"hand": {"path": "fly"}})
    with pytest.raises(ConfigError, match=r"config.imu.rate_hz: expected a number"):
        from_dict(SimConfig, {"imu": {"rate_hz": "fast"}})
    with pytest.raises(ConfigError, match=r"unknown key\(s\) colour"):
        from_dict(SimConfig, {"colour": 1})
    with pytest.raises(ConfigError, match="mocap rate 300"):
        World(from_dict(SimConfig, {"mocap": {"rate_hz": 300.0}}))
    p = tmp_path / "w.toml"
    p.write_text("[hand\npath = 1")
    with pytest.raises(ConfigError, match=str(p)):
        load(SimConfig, p)


def test_committed_world_config_loads(repo):
    cfg = load(SimConfig, repo / "config/sim/world.toml")
    assert cfg.mocap.latency_ms == 13.0 and cfg.hand.error.pos_dev_m == 0.063

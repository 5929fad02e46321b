"""Online tracking: the world-offset filter (eq. 4.15-4.20) and the streaming aligner."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hhr.ar.align import (STATUS_ALIGNED, STATUS_CALIBRATING, AlignerParams, AlignmentError, OnlineAligner,
                          WorldOffsetFilter, inv_T, make_T, transform_error, world_offset)
from hhr.rotation import matrix_to_pose
from hhr.ar.sim import WalkParams, simulate


def T(rv, t):
    return make_T(Rotation.from_rotvec(rv), t)


def test_world_offset_inverts_eq_4_9():
    rng = np.random.default_rng(0)
    T_ho = T(rng.normal(size=3), rng.normal(size=3))
    T_ro = T(rng.normal(size=3), rng.normal(size=3))
    P_h = T(rng.normal(size=3), rng.normal(size=3))
    P_r = T_ho @ P_h @ inv_T(T_ro)               # eq. 4.9: T_ho P_h = P_r T_ro
    np.testing.assert_allclose(world_offset(P_h, P_r, T_ro), T_ho, atol=1e-12)
    # the thesis's eq. 4.15 order (P_h^-1 P_r T_ro) is not the same thing
    assert not np.allclose(inv_T(P_h) @ P_r @ T_ro, T_ho, atol=1e-3)


def test_filter_step_response_is_first_order_with_f():
    T0 = T([0, 0, 0], [0, 0, 0])
    T1 = T([0, 0, 0.2], [0.1, -0.2, 0.05])
    dut = WorldOffsetFilter(f=0.01, T0=T0)
    for n in range(1, 301):
        out = dut.update(T1)
        ep, er = transform_error(out, T1)
        # translation IIR and slerp about a fixed axis both leave (1 - f)^n of the step
        assert ep == pytest.approx((1 - 0.01) ** n * np.linalg.norm([0.1, -0.2, 0.05]), rel=1e-9)
        assert er == pytest.approx((1 - 0.01) ** n * 0.2, rel=1e-9)
    # after 1/f updates 1/e of the step is left (time constant 100 updates)
    assert (1 - 0.01) ** 100 == pytest.approx(np.exp(-1), rel=0.01)


def test_filter_converges_and_smooths_noise():
    rng = np.random.default_rng(1)
    T_true = T([0.1, -0.3, 1.0], [1.0, 2.0, 0.5])
    dut = WorldOffsetFilter(f=0.01, T0=T([0, 0, 1.1], [1.05, 1.9, 0.5]))
    raw_err = []
    for _ in range(1500):
        noisy = T_true @ T(rng.normal(scale=2e-3, size=3), rng.normal(scale=1e-3, size=3))
        raw_err.append(transform_error(noisy, T_true))
        out = dut.update(noisy)
    ep, er = transform_error(out, T_true)
    raw = np.mean(raw_err, axis=0)
    # an IIR of f = 0.01 keeps about sqrt(f / 2) = 7 % of white noise
    assert ep < 0.2 * raw[0] and er < 0.2 * raw[1]


def test_filter_slerp_takes_the_short_way_across_the_quaternion_sign():
    T0 = T([0, 0, np.pi - 0.01], [0, 0, 0])
    T1 = T([0, 0, -np.pi + 0.01], [0, 0, 0])    # 0.02 rad away, quaternion of the other sign
    dut = WorldOffsetFilter(f=0.5, T0=T0)
    out = dut.update(T1)
    assert transform_error(out, T0)[1] == pytest.approx(0.01, abs=1e-9)


def test_filter_rejects_bad_coefficient():
    with pytest.raises(AlignmentError, match="f = 0"):
        WorldOffsetFilter(f=0)


def feed(dut, rec, t_end=None):
    """Feed mocap and VO in arrival order (mocap 13 ms late, VO 30 ms late on the bus)."""
    p = rec.walk.p
    ev = [(t + p.mocap_latency_s, 0, k) for k, t in enumerate(rec.mocap.t_s)]
    ev += [(t - p.time_offset_s + p.vo_latency_s, 1, k) for k, t in enumerate(rec.vo.t_s)]
    events = []
    for arrive, kind, k in sorted(ev):
        if t_end is not None and arrive > t_end:
            break
        if kind == 0:
            events += dut.add_mocap(rec.mocap.t_s[k], rec.mocap.pos[k], rec.mocap.quat[k])
        else:
            events += dut.add_vo(rec.vo.t_s[k], rec.vo.pos[k], rec.vo.quat[k])
    return events


def test_aligner_calibrates_then_tracks_the_drifting_world():
    # a faster drift than the default, so tracking it matters: 30 mm/min and 10 mrad/min
    rec = simulate(40.0, seed=2, params=WalkParams(vo_drift_m_per_min=0.03, vo_drift_rad_per_min=0.01))
    dut = OnlineAligner(AlignerParams(n_samples=300))
    assert dut.status == STATUS_CALIBRATING
    events = feed(dut, rec)
    kinds = [k for k, _ in events]
    assert kinds.count("calibrated") == 1 and "failed" not in kinds
    assert dut.status == STATUS_ALIGNED
    cal = events[kinds.index("calibrated")][1]
    assert transform_error(cal.T_marker, rec.walk.T_marker_opt)[0] < 1e-3
    # at the end, the filtered offset follows the drift; the calibration's offset alone does not
    t_end = rec.mocap.t_s[-1]
    truth = rec.walk.T_mw_hw(t_end)
    tracked = transform_error(dut.filter.T, truth)
    frozen = transform_error(cal.T_world, truth)
    assert tracked[0] < 3e-3 and tracked[1] < 3e-3
    assert frozen[0] > 3 * tracked[0]
    assert dut.counters["online_updates"] > 1000


def test_aligner_with_known_marker_offset_skips_the_walk():
    rec = simulate(6.0, seed=3)
    mp, mq = matrix_to_pose(rec.walk.T_marker_opt)
    dut = OnlineAligner(AlignerParams(known_marker_pos=tuple(mp), known_marker_quat=tuple(mq),
                                      known_time_offset_s=0.02))
    events = feed(dut, rec)
    assert "calibrated" not in [k for k, _ in events]
    assert dut.status == STATUS_ALIGNED
    ep, er = transform_error(dut.filter.T, rec.walk.T_mw_hw(rec.mocap.t_s[-1]))
    assert ep < 2e-3 and er < 2e-3


def test_aligner_reports_a_degenerate_walk_and_collects_again():
    rec = simulate(12.0, seed=1)
    no_turn = dataclasses.replace(rec.vo, quat=np.tile([1.0, 0, 0, 0], (len(rec.vo), 1)))
    mc = dataclasses.replace(rec.mocap, quat=np.tile([1.0, 0, 0, 0], (len(rec.mocap), 1)))
    rec2 = dataclasses.replace(rec, vo=no_turn, mocap=mc)
    dut = OnlineAligner(AlignerParams(n_samples=200))
    events = feed(dut, rec2)
    fails = [m for k, m in events if k == "failed"]
    assert fails and "one axis" in fails[0]
    assert dut.status == STATUS_CALIBRATING
    assert dut.counters["calib_failed"] == len(fails)


def test_aligner_forgets_old_poses_while_collecting_and_does_not_pile_up_without_mocap():
    rec = simulate(30.0, seed=4)
    dut = OnlineAligner(AlignerParams(n_samples=5000, collect_window_s=10.0))
    feed(dut, rec)
    assert dut.status == STATUS_CALIBRATING
    # only the last 10 s of headset poses are kept (60 Hz)
    assert len(dut._vo_t) <= 10 * 60 + 2 and dut.n_collected <= 10 * 60 + 2
    # aligned, then the mocap stops: headset poses waiting for it are dropped, not hoarded
    mp, mq = matrix_to_pose(rec.walk.T_marker_opt)
    dut = OnlineAligner(AlignerParams(known_marker_pos=tuple(mp), known_marker_quat=tuple(mq), buffer_s=1.0))
    for k in range(len(rec.vo)):
        dut.add_vo(rec.vo.t_s[k], rec.vo.pos[k], rec.vo.quat[k])
    assert len(dut._pending) <= 62
    assert dut.counters["vo_no_mocap"] >= len(rec.vo) - 62

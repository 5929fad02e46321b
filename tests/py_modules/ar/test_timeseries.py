"""The time series method (ch. 4.3.2): both transforms of eq. 4.9 and the clock offset."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hhr.ar.align import (AlignmentError, DegenerateError, PoseSeries, calibrate, estimate_time_offset,
                          holdoff_select, transform_error)
from hhr.ar.sim import HeadsetWalk, WalkParams, simulate

NOISELESS = WalkParams(mocap_pos_noise_m=0, mocap_rot_noise_rad=0, vo_pos_noise_m=0, vo_rot_noise_rad=0,
                       vo_drift_m_per_min=0, vo_drift_rad_per_min=0)


def errors(cal, rec):
    t_mid = 0.5 * (cal.t_first_s + cal.t_last_s) - rec.walk.p.time_offset_s
    return (*transform_error(cal.T_world, rec.walk.T_mw_hw(t_mid)),
            *transform_error(cal.T_marker, rec.walk.T_marker_opt),
            abs(cal.time_offset_s - rec.walk.p.time_offset_s))


def test_simulated_streams_satisfy_eq_4_9():
    walk = HeadsetWalk(3, dataclasses.replace(NOISELESS, vo_drift_m_per_min=0.01, vo_drift_rad_per_min=0.01))
    t = np.linspace(0, 20, 7)
    vo, mc = walk.vo(t), walk.mocap(t)
    for k in range(len(t)):
        P_h = np.eye(4); P_h[:3, :3] = vo.rot[k].as_matrix(); P_h[:3, 3] = vo.pos[k]
        P_r = np.eye(4); P_r[:3, :3] = mc.rot[k].as_matrix(); P_r[:3, 3] = mc.pos[k]
        lhs = walk.T_mw_hw(t[k]) @ P_h
        rhs = P_r @ walk.T_marker_opt
        np.testing.assert_allclose(lhs, rhs, atol=1e-12)
    np.testing.assert_allclose(vo.t_s - t, walk.p.time_offset_s)


def test_same_seed_same_walk_other_seed_other_walk():
    a, b, c = simulate(2.0, seed=4), simulate(2.0, seed=4), simulate(2.0, seed=5)
    np.testing.assert_array_equal(a.vo.pos, b.vo.pos)
    np.testing.assert_array_equal(a.mocap.quat, b.mocap.quat)
    assert not np.allclose(a.walk.T_marker_opt, c.walk.T_marker_opt)


def test_noiseless_walk_recovers_both_transforms_and_the_offset():
    rec = simulate(10.0, seed=2, params=NOISELESS)
    dut = calibrate(rec.vo, rec.mocap, n_samples=300)
    ew_p, ew_r, em_p, em_r, e_off = errors(dut, rec)
    # the only error left is the mocap interpolation's (100 Hz, linear/slerp)
    assert ew_p < 2e-4 and ew_r < 2e-4 and em_p < 2e-4 and em_r < 2e-4
    assert e_off < 2e-4
    assert dut.n_samples == 300
    assert dut.residual_pos_m < 1e-4


@pytest.mark.parametrize("seed", [0, 1])
def test_noisy_walk_with_500_samples_meets_the_targets(seed):
    rec = simulate(14.0, seed=seed)
    dut = calibrate(rec.vo, rec.mocap, n_samples=500)
    ew_p, ew_r, em_p, em_r, e_off = errors(dut, rec)
    assert ew_p < 1e-3 and em_p < 1e-3          # 1 mm
    assert ew_r < 2e-3 and em_r < 2e-3          # 2 mrad
    assert e_off < 2e-3                         # 2 ms
    assert dut.inlier_fraction > 0.98
    # the reported 1-sigma is consistent with the actual error (within 5 sigma)
    assert em_p < 5 * np.linalg.norm(dut.std[9:12]) + 1e-5


def test_solution_improves_on_the_svd_initialisation():
    rec = simulate(10.0, seed=3)
    dut = calibrate(rec.vo, rec.mocap, n_samples=400)
    t_mid = 0.5 * (dut.t_first_s + dut.t_last_s) - 0.02
    e_init = transform_error(dut.T_marker_init, rec.walk.T_marker_opt)[0]
    e_final = transform_error(dut.T_marker, rec.walk.T_marker_opt)[0]
    assert e_final < e_init / 5
    assert transform_error(dut.T_world, rec.walk.T_mw_hw(t_mid))[0] < \
        transform_error(dut.T_world_init, rec.walk.T_mw_hw(t_mid))[0]


@pytest.mark.parametrize("true_offset", [-0.08, 0.0, 0.02, 0.15])
def test_time_offset_start_from_angular_speeds_then_refined_by_the_solve(true_offset):
    rec = simulate(10.0, seed=1, params=WalkParams(time_offset_s=true_offset))
    # the coarse search brackets it ...
    assert estimate_time_offset(rec.vo, rec.mocap, max_offset_s=0.2) == pytest.approx(true_offset, abs=0.005)
    # ... the joint least squares makes it sub-millisecond
    dut = calibrate(rec.vo, rec.mocap, n_samples=400)
    assert dut.time_offset_s == pytest.approx(true_offset, abs=1e-3)


def test_solve_converges_from_a_poor_time_offset_start(monkeypatch):
    import hhr.ar.align as align_mod
    rec = simulate(10.0, seed=4)
    for start in (-0.05, 0.08):
        monkeypatch.setattr(align_mod, "estimate_time_offset", lambda *a, _s=start, **k: _s)
        dut = align_mod.calibrate(rec.vo, rec.mocap, n_samples=400)
        assert dut.time_offset_s == pytest.approx(0.02, abs=1e-3)


def test_given_time_offset_is_used_not_estimated():
    rec = simulate(8.0, seed=1)
    dut = calibrate(rec.vo, rec.mocap, n_samples=300, time_offset_s=0.035)
    assert dut.time_offset_s == pytest.approx(0.035, abs=1e-6)
    # a wrong offset shows as larger residuals than the estimated one
    good = calibrate(rec.vo, rec.mocap, n_samples=300)
    assert dut.residual_pos_m > 2 * good.residual_pos_m


def test_robust_loss_rejects_headset_glitches():
    p = WalkParams(vo_outlier_rate=0.05, vo_outlier_m=0.05, vo_outlier_rad=0.05)
    rec = simulate(14.0, seed=6, params=p)
    robust = calibrate(rec.vo, rec.mocap, n_samples=500, loss="soft_l1")
    plain = calibrate(rec.vo, rec.mocap, n_samples=500, loss="linear")
    e_rob, e_lin = errors(robust, rec), errors(plain, rec)
    assert e_rob[0] < 1e-3 and e_rob[2] < 1e-3 and e_rob[1] < 2e-3 and e_rob[3] < 2e-3
    assert e_lin[2] > 1.5 * e_rob[2]                # least squares is pulled by the glitches
    assert 0.9 < robust.inlier_fraction < 0.99


def test_walk_without_head_rotation_is_rejected():
    rec = simulate(8.0, seed=1, params=NOISELESS)
    still = PoseSeries(rec.vo.t_s, rec.vo.pos, np.tile([1.0, 0, 0, 0], (len(rec.vo), 1)))
    mc = PoseSeries(rec.mocap.t_s, rec.mocap.pos, np.tile([0.0, 1.0, 0, 0], (len(rec.mocap), 1)))
    with pytest.raises(DegenerateError, match="one axis"):
        calibrate(still, mc, n_samples=200)


def test_too_few_pairs_after_the_holdoff_are_rejected():
    rec = simulate(8.0, seed=1)
    standing = PoseSeries(rec.vo.t_s, np.zeros((len(rec.vo), 3)), rec.vo.quat)
    with pytest.raises(DegenerateError, match="hold-off"):
        calibrate(standing, rec.mocap, n_samples=200)


def test_bad_loss_name_is_rejected():
    rec = simulate(4.0, seed=1)
    with pytest.raises(AlignmentError, match="loss 'l3'"):
        calibrate(rec.vo, rec.mocap, loss="l3")


def test_holdoff_keeps_samples_5mm_apart():
    x = np.arange(0, 0.1, 0.001)                # 1 mm steps along x
    pos = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    np.testing.assert_array_equal(holdoff_select(pos, 0.0049), np.arange(0, 100, 5))
    # standing still then moving: only the first still pose is kept
    pos2 = np.vstack([np.zeros((50, 3)), pos + [0.0, 0.0, 0.0]])
    kept = holdoff_select(pos2, 0.0049)
    assert kept[0] == 0 and np.all(kept[1:] >= 55)
    # the distance is to the last kept sample, not the previous sample
    jitter = np.column_stack([0.004 * (np.arange(10) % 2), np.zeros(10), np.zeros(10)])
    np.testing.assert_array_equal(holdoff_select(jitter, 0.005), [0])


def test_pose_series_rejects_bad_quaternions():
    with pytest.raises(AlignmentError, match="norm"):
        PoseSeries([0, 1], [[0, 0, 0]] * 2, [[1, 0, 0, 0], [0.5, 0, 0, 0]])
    with pytest.raises(AlignmentError, match="NaN"):
        PoseSeries([0, 1], [[0, 0, np.nan]] * 2, [[1, 0, 0, 0]] * 2)


def test_mocap_gaps_drop_pairs_and_later_ones_fill_in():
    rec = simulate(12.0, seed=2)
    t = rec.mocap.t_s
    keep = ~(((t > 3.0) & (t < 3.3)) | ((t > 5.0) & (t < 5.2)))      # two tracking gaps
    mc = rec.mocap.select(keep)
    dut = calibrate(rec.vo, mc, n_samples=400)
    assert dut.n_samples == 400
    # no pair inside a gap: every pair's instant is bracketed by mocap at most 50 ms apart
    inst = dut.pair_t_s - dut.time_offset_s
    assert not np.any((inst > 3.0) & (inst < 3.3)) and not np.any((inst > 5.0) & (inst < 5.2))
    e = errors(dut, rec)
    assert e[0] < 1e-3 and e[2] < 1e-3


def test_analytic_jacobian_matches_finite_differences(monkeypatch):
    from scipy.optimize._numdiff import approx_derivative

    import hhr.ar.align as align_mod
    seen = {}
    real = align_mod.least_squares

    def spy(fun, x0, jac=None, **kw):
        x = np.random.default_rng(0).normal(scale=1e-4, size=x0.shape)
        seen["analytic"], seen["numeric"] = jac(x), approx_derivative(fun, x, method="3-point")
        return real(fun, x0, jac=jac, **kw)

    monkeypatch.setattr(align_mod, "least_squares", spy)
    rec = simulate(8.0, seed=1)
    align_mod.calibrate(rec.vo, rec.mocap, n_samples=200)
    Ja, Jn = seen["analytic"], seen["numeric"]
    assert Ja.shape == Jn.shape == (6 * 200, 13)
    scale = np.abs(Jn).max(axis=0)
    assert np.all(np.abs(Ja - Jn).max(axis=0) <= 1e-3 * scale + 1e-6)

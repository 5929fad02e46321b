"""The planner's fast path (C++ hot loops, c_modules/spray) makes the same decisions as
the numpy reference: the same path, the same valve steps, the same predicted paint, on
the benchmark's scenarios, with other settings, and on the torso where line of sight
matters."""
import dataclasses

import numpy as np
import pytest

from hhr.spray import planner as P
from hhr.spray import scenarios as S
from hhr.spray.mesh import torso_target
from hhr.spray.raycast import EmbreeCaster
from hhr.spray.spray import Nozzle

NOZ = Nozzle()


@pytest.fixture(scope="module")
def torso():
    t = torso_target("area").transformed(np.eye(3), [0.5, 0.0, 0.8])
    return t, EmbreeCaster(t)


def same_decision(t, paint, snap, cfg, noz, caster, mode="auto"):
    pr, pf = paint.copy(), paint.copy()
    dr = P.decide(t, pr, snap, cfg, noz, caster, mode=mode, impl="reference")
    df = P.decide(t, pf, snap, cfg, noz, caster, mode=mode, impl="fast")
    assert df.levels == dr.levels
    assert np.array_equal(df.positions_m, dr.positions_m)
    assert np.array_equal(df.valve_on, dr.valve_on)
    assert np.allclose(df.valve_t, dr.valve_t, rtol=0, atol=1e-12)
    assert df.score == pytest.approx(dr.score, rel=1e-9, abs=1e-15)
    assert np.allclose(pf, pr, rtol=1e-9, atol=1e-12)
    return dr


@pytest.mark.parametrize("k", range(32))
def test_same_decisions_on_the_32_benchmark_scenarios(plate, caster, k):
    t, snap, paint = S.scenario(k, 32, target=plate)
    same_decision(t, paint, snap, P.PlannerConfig(), NOZ, caster)


@pytest.mark.parametrize("k", [1, 6, 12, 19, 27])
@pytest.mark.parametrize("setting", [{"edge_score": "need"}, {"flow": 2.5e-3},
                                     {"divisions": 5, "speed_change": 1}, {"horizon_steps": 3}])
def test_same_decisions_with_other_settings(plate, caster, k, setting):
    t, snap, paint = S.scenario(k, 32, target=plate)
    cfg, noz = P.PlannerConfig(), NOZ
    if "flow" in setting:
        noz = dataclasses.replace(NOZ, flow=setting["flow"])
    else:
        cfg = dataclasses.replace(cfg, **setting)
    same_decision(t, paint, snap, cfg, noz, caster)


@pytest.mark.parametrize("k", [2, 14, 25])
def test_same_decisions_with_overpainted_faces(plate, caster, k):
    # mid-task paint as a real run leaves it: strips painted past their need and overspray
    # beside them (need < 0, which the "paint" score's map leaves out), the rest short of it
    t, snap, paint = S.scenario(k, 32, target=plate)
    rng = np.random.default_rng(k)
    over = (t.centroids[:, 2] > rng.uniform(-0.05, 0.05)) & (rng.uniform(0, 1, t.n_cells) < 0.5)
    paint = np.where(over & (t.required > 0), 1.4 * t.required, paint)
    paint = np.where(over & (t.required == 0), 0.2 * rng.uniform(0, 1, t.n_cells) * (rng.uniform(0, 1, t.n_cells) < 0.3),
                     paint)
    assert (t.required - paint < 0).sum() > 100 and (t.required - paint > 0).sum() > 100
    same_decision(t, paint, snap, P.PlannerConfig(), NOZ, caster)


@pytest.mark.parametrize("k", [0, 9, 21])
def test_same_decisions_in_semi_mode_and_with_drift(plate, caster, k):
    t, snap, paint = S.scenario(k, 32, target=plate)
    same_decision(t, paint, snap, P.PlannerConfig(), NOZ, caster, mode="semi")
    snap.vel = np.array([0.0, 0.04, 0.12])
    same_decision(t, paint, snap, P.PlannerConfig(), NOZ, caster)


def torso_snap(y, z, yaw, pitch, vel):
    """The nozzle 10 cm in front of the torso's front (x = 0.5 - 0.1), turned by yaw/pitch."""
    cy, sy, cp, spp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, spp], [0, 1, 0], [-spp, 0, cp]])
    R = Rz @ Ry
    return P.Snapshot(np.array([0.3, y, 0.8 + z]), R, np.asarray(vel, float), 0.0, 0.0)


@pytest.mark.parametrize("case", range(8))
def test_same_visibility_and_decisions_on_the_torso(torso, case):
    """On the torso some faces are hidden from oblique nozzles: the fast path casts the
    rays that matter and skips only faces nothing can hide; same visibility, same decision."""
    t, caster = torso
    rng = np.random.default_rng(50 + case)
    snap = torso_snap(rng.uniform(-0.12, 0.12), rng.uniform(0.25, 0.45), rng.uniform(-0.9, 0.9),
                      rng.uniform(-0.5, 0.5), [0.0, rng.uniform(-0.03, 0.03), rng.uniform(0.08, 0.15)])
    paint = np.where(t.required > 0, rng.uniform(0, 0.5, t.n_cells), 0.0)
    cfg = P.PlannerConfig()
    for p in (None, paint):
        sr = P.prepare(t, snap, cfg, NOZ, caster, p)
        sf = P.prepare_fast(t, snap, cfg, NOZ, caster, p)
        assert np.array_equal(sf.idx, sr.idx)
        assert np.array_equal(sf.visible, sr.visible)
        for k in ("a", "b", "c", "cosphi"):
            assert np.allclose(getattr(sf, k), getattr(sr, k), rtol=0, atol=1e-12)
    same_decision(t, paint, snap, cfg, NOZ, caster)


def test_some_torso_faces_are_hidden_and_the_fast_path_casts_for_them(torso):
    """The line-of-sight shortcut is not everything: a sideways nozzle sees faces hidden
    behind the torso's curve (the test above would pass trivially if none were)."""
    t, caster = torso
    snap = torso_snap(0.1, 0.2, 0.8, -0.8, [0.0, 0.0, 0.12])     # looking up under the chest, turned
    sr = P.prepare(t, snap, P.PlannerConfig(), NOZ, caster)
    assert (~sr.visible).sum() >= 5
    sf = P.prepare_fast(t, snap, P.PlannerConfig(), NOZ, caster)
    assert np.array_equal(sf.visible, sr.visible)
    fc = P.front_clear(t)
    assert 0 < fc.sum() < t.n_cells
    assert not fc[sr.idx[~sr.visible]].any()    # a hidden face is never one the shortcut skips


def test_front_clear_against_numpy(torso, plate):
    t, _ = torso
    rng = np.random.default_rng(0)
    pick = rng.choice(t.n_cells, 300, replace=False)
    over = np.einsum("fj,vj->fv", t.normals[pick], t.vertices) - np.einsum("fj,fj->f", t.normals[pick], t.centroids[pick])[:, None]
    assert np.array_equal(P.front_clear(t)[pick], over.max(axis=1) <= P.CLEAR_TOL_M)
    assert P.front_clear(plate).all()            # flat: nothing can be in front of any face


def test_map_edges_and_segment_agree_with_the_reference(plate, caster):
    cfg = P.PlannerConfig()
    t, snap, paint = S.scenario(5, 32, target=plate)
    snap.vel = np.array([0.0, 0.03, 0.15])
    scene = P.prepare(t, snap, cfg, NOZ, caster)
    pp = paint[scene.idx]
    mr, mf = P.density_map(scene, pp, snap, cfg, NOZ), P.density_map_fast(scene, pp, snap, cfg, NOZ)
    assert np.array_equal(mr.t, mf.t) and mr.s0 == mf.s0 and mr.c_ref == mf.c_ref
    scale = np.abs(mr.H).max()
    assert scale > 0
    assert np.allclose(mf.H, mr.H, rtol=0, atol=2e-6 * scale)
    for Ur, Uf in zip(mr.U, mf.U):
        assert np.allclose(Uf, Ur, rtol=0, atol=2e-6 * np.abs(Ur).max())
    Wr, Wf = P.edge_weights(mr, snap, cfg, NOZ), P.edge_weights_fast(mr, snap, cfg, NOZ)
    assert np.array_equal(np.isinf(Wr), np.isinf(Wf))
    fin = np.isfinite(Wr)
    assert np.allclose(Wf[fin], Wr[fin], rtol=1e-12, atol=1e-20)
    for g0, g1, k in [(0.0, 0.01, 0), (-0.03, -0.04, 2), (0.05, 0.05, 6)]:
        hr, hf = pp.copy(), pp.copy()
        onr, tr, sr = P.simulate_segment(scene, hr, snap, g0, g1, k, cfg, NOZ)
        onf, tf, sf = P.simulate_segment_fast(scene, hf, snap, g0, g1, k, cfg, NOZ)
        assert np.array_equal(onr, onf) and np.allclose(tr, tf, atol=1e-15)
        assert sf == pytest.approx(sr, rel=1e-9, abs=1e-18)
        assert np.allclose(hf, hr, rtol=1e-9, atol=1e-15)


def test_best_path_fast_equals_the_reference_on_random_graphs():
    rng = np.random.default_rng(4)
    for _ in range(40):
        K, J, D = rng.integers(2, 8), rng.integers(3, 16), rng.choice([1, 3, 5])
        step = int(rng.integers(1, 3))
        W = rng.uniform(0, 1, (K, J, D))
        W[rng.uniform(size=W.shape) < 0.1] = 0.0        # ties, as where nothing needs paint
        moves = (np.arange(D) - (D - 1) // 2) * step
        for j in range(J):
            for m in range(D):
                if not 0 <= j + moves[m] < J:
                    W[:, j, m] = -np.inf
        j0, m0, sc = int(rng.integers(J)), int(rng.integers(D)), int(rng.integers(0, D))
        try:
            want = P.best_path(W, j0, m0, sc, moves)
        except ValueError:
            with pytest.raises(ValueError):
                P.best_path_fast(W, j0, m0, sc, moves)
            continue
        got = P.best_path_fast(W, j0, m0, sc, moves)
        assert got[0] == want[0] and got[1] == pytest.approx(want[1], rel=1e-12)


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="W"):
        P.ext().best_path(np.zeros((2, 3)), 0, 0, 1, [0, 1, 2])
    with pytest.raises(ValueError, match="start state"):
        P.ext().best_path(np.zeros((2, 3, 3)), 5, 0, 1, [-1, 0, 1])
    with pytest.raises(ValueError, match="normals"):
        P.ext().select_faces(np.zeros((4, 3)), np.zeros((3, 3)), np.zeros(3), np.eye(3), np.zeros(3), 0.7, 0.1, 0.07, 0.3)
    with pytest.raises(ValueError, match="impl"):
        P.decide(None, None, None, P.PlannerConfig(), NOZ, impl="gpu")

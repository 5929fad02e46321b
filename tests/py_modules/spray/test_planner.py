"""The receding-horizon planner (ch. 6.2): map, graph, exact solver, valve timing."""
import itertools

import numpy as np
import pytest

from hhr.spray import planner as P
from hhr.spray import scenarios as S
from hhr.spray.mesh import Target
from hhr.spray.raycast import EmbreeCaster
from hhr.spray.spray import Nozzle

NOZ = Nozzle()


def test_rendered_density_map_matches_ray_brute_force_on_a_plane(plate, caster):
    cfg = P.PlannerConfig()
    t, snap, paint = S.scenario(7, target=plate)
    snap.vel = np.array([0.0, 0.03, 0.15])          # drift along the gantry too: the sheared grid
    scene = P.prepare(t, snap, cfg, NOZ, caster)
    dmap = P.density_map(scene, paint[scene.idx], snap, cfg, NOZ)
    g = np.array([-0.05, -0.01, 0.02, 0.06])
    tt = np.array([0.05, 0.25, 0.45, 0.65])
    fast = dmap(g[:, None], tt[None, :])
    brute = P.density_map_rays(t, paint, caster, snap, g, tt, NOZ, rays=40_000, seed=1)
    big = np.abs(brute) > 0.1 * np.abs(brute).max()
    assert big.sum() >= 4
    # the render drops the (1+u²+w²)^{3/2} factor (≈ 1 + 1.5σ²) and interpolates: a few % low
    assert np.allclose(fast[big], brute[big], rtol=0.08)
    assert np.all(np.abs(fast - brute) < 0.02 * np.abs(brute).max() + 0.06 * np.abs(brute))


def test_density_map_is_zero_when_all_painted(plate, caster):
    cfg = P.PlannerConfig()
    t, snap, _ = S.scenario(2, target=plate)
    scene = P.prepare(t, snap, cfg, NOZ, caster)
    dmap = P.density_map(scene, scene.required.copy(), snap, cfg, NOZ)
    assert np.all(dmap.H == 0)


def _random_graph(rng, K, J, D, step):
    W = rng.uniform(0, 1, (K, J, D))
    speeds = (np.arange(D) - (D - 1) // 2) * step
    for j in range(J):
        for m in range(D):
            if not 0 <= j + speeds[m] < J:
                W[:, j, m] = -np.inf
    return W, speeds


@pytest.mark.parametrize("K,J,D,step,sc", [(4, 6, 3, 1, 2), (5, 7, 3, 1, 1), (4, 9, 5, 1, 1), (3, 11, 5, 2, 2),
                                           (6, 5, 3, 1, 0)])
def test_exact_solver_equals_exhaustive_search(K, J, D, step, sc):
    rng = np.random.default_rng(K * 100 + J)
    for trial in range(5):
        W, speeds = _random_graph(rng, K, J, D, step)
        j0, m0 = int(rng.integers(0, J)), int(rng.integers(0, D))
        cfg = P.PlannerConfig(horizon_steps=K, divisions=D, speed_step_quanta=step, speed_change=sc,
                              gantry_span_m=(J - 1) * 0.01)
        paths = P.feasible_paths(j0, m0, cfg)
        # brute force over every level sequence, independent of feasible_paths
        brute = []
        for seq in itertools.product(range(D), repeat=K):
            js, mi, ok = j0, m0, True
            for m in seq:
                js += speeds[m]
                ok &= abs(m - mi) <= sc and 0 <= js < J
                mi = m
            if ok:
                brute.append(seq)
        assert sorted(paths) == sorted(brute)
        if not paths:
            with pytest.raises(ValueError):
                P.best_path(W, j0, m0, sc, speeds)
            continue
        best = max(P.path_weight(W, p, j0, cfg) for p in paths)
        levels, total = P.best_path(W, j0, m0, sc, speeds)
        assert total == pytest.approx(best, rel=1e-12)
        assert P.path_weight(W, levels, j0, cfg) == pytest.approx(best, rel=1e-12)


def test_speed_change_limit_is_honoured_even_when_a_jump_pays():
    K, J, D = 4, 9, 5
    speeds = np.arange(D) - 2
    W = np.zeros((K, J, D))
    W[1, :, 4] = 100.0           # full speed up in layer 1 pays hugely ...
    W[0, :, 0] = 1.0             # ... but the first layer lures the nozzle full speed down
    levels, _ = P.best_path(W, 4, 2, 1, speeds)      # start at rest, change by one level at most
    seq = [2] + levels
    assert all(abs(a - b) <= 1 for a, b in zip(seq, seq[1:]))
    js = np.cumsum([4] + list(speeds[levels]))
    assert np.all((js >= 0) & (js < J))
    unconstrained, _ = P.best_path(W, 4, 2, 4, speeds)
    assert unconstrained[1] == 4  # the same graph without the limit takes the jump


def test_planner_path_beats_most_paths_in_full_simulation(plate, caster):
    cfg = P.PlannerConfig(horizon_steps=4)           # 81 paths: quick
    ranks = []
    for k in (4, 12):
        t, snap, paint = S.scenario(k, target=plate)
        d = P.decide(t, paint.copy(), snap, cfg, NOZ, caster)
        scene = P.prepare(t, snap, cfg, NOZ, caster)
        j0, m0 = P.start_state(snap, cfg)
        scores = P.exhaustive_scores(scene, paint[scene.idx], snap, j0, m0, cfg, NOZ)
        assert len(scores) == len(P.feasible_paths(j0, m0, cfg))
        # the exhaustive evaluator agrees with simulating one path on its own
        some = next(iter(scores))
        assert scores[some] == pytest.approx(P.simulate_path(scene, paint[scene.idx], snap, some, j0, cfg, NOZ))
        ranks.append(P.rank_fraction(scores, d.levels))
        gl, _ = P.greedy_path(scene, paint[scene.idx], snap, j0, m0, cfg, NOZ)
        assert tuple(gl) in scores
    assert max(ranks) <= 0.1


def _strip_target(plate, z_lo):
    """The plate needing paint only above z_lo (the sweep moves up through it)."""
    return Target("strip", plate.vertices, plate.faces, (plate.centroids[:, 2] > z_lo).astype(float))


def test_valve_opens_when_the_spray_reaches_needed_paint(plate):
    cfg = P.PlannerConfig(occlusion=False)
    t = _strip_target(plate, 0.05)          # the sweep reaches z = 0.05 half way through segment 0
    snap = P.Snapshot(np.zeros(3), np.eye(3), np.array([0, 0, 1.0]))  # 1 m/s: 0.1 m per segment
    scene = P.prepare(t, snap, cfg, NOZ)
    paint = np.zeros(len(scene.idx))
    on, times, score = P.simulate_segment(scene, paint, snap, 0.0, 0.0, 0, cfg, NOZ)
    # off while the footprint is on paint-free plate, on once most of it lands on the strip
    assert not on[:3].any() and on[-4:].all()
    first_on = times[np.argmax(on)]
    assert 0.03 <= first_on <= 0.06
    assert score > 0 and paint.max() > 0
    # paint only where the valve was open: nothing below the strip but the spray's tail
    below = scene.centroids[:, 2] < 0.0
    assert paint[below].max() < 1e-3 * paint.max()


def test_valve_stays_shut_when_spraying_would_overdose(plate):
    cfg = P.PlannerConfig(occlusion=False)
    t = _strip_target(plate, -1.0)          # all of it needs paint ...
    snap = P.Snapshot(np.zeros(3), np.eye(3), np.array([0, 0, 0.2]))
    scene = P.prepare(t, snap, cfg, NOZ)
    paint = np.full(len(scene.idx), 0.999)   # ... but it is all but done
    on, _, score = P.simulate_segment(scene, paint.copy(), snap, 0.0, 0.0, 0, cfg, NOZ)
    assert not on.any() and score == 0.0
    # with no punishment, overdosing costs nothing and a sliver of need opens the valve
    cfg0 = P.PlannerConfig(occlusion=False, punish=0.0)
    on0, _, _ = P.simulate_segment(scene, paint.copy(), snap, 0.0, 0.0, 0, cfg0, NOZ)
    assert on0.all()


def test_semi_mode_keeps_the_nozzle_still(plate, caster):
    cfg = P.PlannerConfig()
    t, snap, paint = S.scenario(9, target=plate)
    d = P.decide(t, paint.copy(), snap, cfg, NOZ, caster, mode="semi")
    assert np.all(d.positions_m == d.positions_m[0])
    assert d.positions_m[0] == pytest.approx(snap.g0)
    with pytest.raises(ValueError):
        P.decide(t, paint.copy(), snap, cfg, NOZ, caster, mode="nonsense")


def test_decide_updates_paint_only_with_the_first_segment(plate, caster):
    cfg = P.PlannerConfig()
    t, snap, paint = S.scenario(3, target=plate)   # paint is needed within the first segment
    p = paint.copy()
    d = P.decide(t, p, snap, cfg, NOZ, caster)
    assert d.valve_on.any()
    added = p - paint
    assert added.min() >= 0 and added.max() > 0
    # nothing lands beyond the first segment's reach (sweep 0.15 m/s x 0.1 s plus the spray's tail)
    far = t.centroids[:, 2] > 0.015 + 5 * NOZ.sigma_rad * S.STANDOFF_M
    assert added[far].max() == 0


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="divisions"):
        P.PlannerConfig(divisions=4).validate()
    with pytest.raises(ValueError, match="edge_score"):
        P.PlannerConfig(edge_score="x").validate()


def test_occluded_faces_are_not_painted_or_counted():
    # a plate with a smaller plate 3 cm in front of it: the back plate's middle is hidden
    back = S.plate()
    front = M_plane(0.06).transformed(np.eye(3), [S.STANDOFF_M - 0.03, 0, 0])
    v = np.vstack([back.vertices, front.vertices])
    f = np.vstack([back.faces, front.faces + len(back.vertices)])
    req = np.concatenate([np.ones(back.n_cells), np.zeros(front.n_cells)])
    t = Target("two", v, f, req)
    caster = EmbreeCaster(t)
    snap = P.Snapshot(np.zeros(3), np.eye(3), np.array([0, 0, 0.15]))
    scene = P.prepare(t, snap, P.PlannerConfig(), NOZ, caster)
    on_back = scene.idx < back.n_cells
    y, z = scene.centroids[:, 1], scene.centroids[:, 2]
    hidden = on_back & (np.abs(y) < 0.028) & (np.abs(z) < 0.028)
    shown = on_back & ((np.abs(y) > 0.032) | (np.abs(z) > 0.032))
    assert hidden.sum() > 20 and not scene.visible[hidden].any()
    assert scene.visible[shown].all() and scene.visible[~on_back].all()


def M_plane(size):
    from hhr.spray.mesh import plane_target
    return plane_target(size, 0.004)


def test_nothing_to_paint_keeps_the_carriage_still(plate, caster):
    cfg = P.PlannerConfig()
    t = Target("clean", plate.vertices, plate.faces, np.zeros(plate.n_cells))
    snap = P.Snapshot(np.zeros(3), np.eye(3), np.array([0, 0, 0.15]), g0=0.02)
    d = P.decide(t, np.zeros(t.n_cells), snap, cfg, NOZ, caster)
    assert np.all(d.positions_m == pytest.approx(0.02)) and not d.valve_on.any()


def test_prepare_with_nothing_left_to_test_in_the_first_segment(plate, caster):
    """The plate still ahead of the first segment and already painted as required: no face needs a
    line-of-sight test. (This raised "zero-size array" in the rig and the planner sprayed nothing.)"""
    cfg = P.PlannerConfig()
    t, snap, _ = S.scenario(2, target=plate)
    snap.pos0 = np.array([0.0, 0.0, -0.2])          # 20 cm before the plate along the sweep
    scene = P.prepare(t, snap, cfg, NOZ, caster, paint=t.required.copy())
    assert len(scene.idx) > 0 and np.all(scene.visible)

"""The receding-horizon spray planner of thesis ch. 6.2 (Algorithms 1–5).

Per decision, given a snapshot of the robot (nozzle frame, velocity, carriage
position and speed) and the paint on the target:

1. ``density_map``: the required paint density over gantry position × time
   (eq. 6.1). The thesis casts 1024 rays per grid sample; here the same
   quantity is *rendered*: eq. 6.1 is the spray kernel's average of ρ²·need,
   and turning the average over solid angle into a sum over the faces
   (dΩ = A cos φ / ρ²) cancels the ρ², so
       d(g, t) = Σ_i A_i cos φ_i need_i · N(u_i) N(w_i)
   with (u_i, w_i) the face's offset from the nozzle axis at unit depth. In
   sheared coordinates s = g + v_y t that sum is separable, so the whole map
   is one (S×F)·(F×T) matrix product. ``density_map_rays`` is the thesis's
   brute force; the tests hold the two together.
2. ``edge_weights``: the base graph's edges (fig. 6.3) scored by eq. 6.2–6.5.
3. ``best_path``: the graph has one node per (layer, gantry quantum, incoming
   speed level) and edges only to the next layer, so a dynamic program over
   the layers finds the best path exactly (the thesis ran Dijkstra).
4. ``simulate_segment``: the dense simulation of eq. 6.6–6.7 that decides the
   valve in each fine step and updates the paint.

``greedy_path`` (ch. 6.3.1) and ``exhaustive_scores`` (every path of the tree,
full simulation) are the baselines of the benchmark.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .mesh import Target
from .spray import Nozzle, expected_density, spray_directions

SQRT2PI = np.sqrt(2 * np.pi)


@dataclasses.dataclass
class PlannerConfig:
    gantry_quanta_m: float = 0.01   # grid spacing along the gantry (thesis: typically 1 cm)
    gantry_span_m: float = 0.14     # outermost grid positions ±span/2 (150 mm stroke, 5 mm margin each end)
    horizon_steps: int = 7          # layers (thesis: 7 x 0.1 s)
    step_s: float = 0.1             # one layer = one command period (10 Hz)
    divisions: int = 3              # speed levels per layer, centred on standstill
    speed_step_quanta: int = 1      # quanta per layer between neighbouring levels (1 cm/0.1 s = 0.1 m/s)
    speed_change: int = 2           # max change of level at a node (>= divisions-1: unconstrained)
    edge_samples: int = 32          # samples of the map along an edge (eq. 6.5; thesis: 32)
    map_dt_s: float = 0.02          # time resolution of the rendered map, at most (also <= half the
                                    # spray footprint's crossing time σc/v: 27 ms at 0.15 m/s, 10 cm)
    map_ds_m: float = 0.005         # gantry resolution of the rendered map (spray footprint σ·c ≈ 8 mm; 2.5 mm ranks the same)
    fine_steps: int = 10            # dense simulation steps per layer (Algorithm 5)
    punish: float = 1.0             # eq. 6.6 punish factor P for overdosing paint
    edge_score: str = "paint"       # "need": eq. 6.4 as the thesis (w = d(g,t)); "paint": expected useful paint (README)
    occlusion: bool = True          # test each face's line of sight (one ray per face per decision)
    footprint_sigmas: float = 4.0   # faces farther than this many spray widths are ignored

    def validate(self):
        if self.divisions < 1 or self.divisions % 2 == 0:
            raise ValueError(f"divisions must be odd and >= 1, got {self.divisions}")
        if self.horizon_steps < 1 or self.edge_samples < 1 or self.fine_steps < 1:
            raise ValueError("horizon_steps, edge_samples and fine_steps must be >= 1")
        if self.speed_change < 0 or self.speed_step_quanta < 0:
            raise ValueError("speed_change and speed_step_quanta must be >= 0")
        for k in ("gantry_quanta_m", "gantry_span_m", "step_s", "map_dt_s", "map_ds_m", "footprint_sigmas"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)}")
        if self.edge_score not in ("need", "paint"):
            raise ValueError(f"edge_score must be 'need' or 'paint', got {self.edge_score!r}")
        if self.punish < 0:
            raise ValueError(f"punish must be >= 0, got {self.punish}")

    @property
    def n_positions(self) -> int:
        return int(round(self.gantry_span_m / self.gantry_quanta_m)) + 1

    def positions(self) -> np.ndarray:
        return (np.arange(self.n_positions) - (self.n_positions - 1) / 2) * self.gantry_quanta_m

    def level_speeds(self) -> np.ndarray:
        """Quanta moved per layer at each speed level."""
        return (np.arange(self.divisions) - (self.divisions - 1) // 2) * self.speed_step_quanta


@dataclasses.dataclass
class Snapshot:
    """The robot at decision time t = 0, extrapolated at constant velocity (ch. 6.3.2).

    pos0 (3,) world position of the nozzle at gantry 0 · R (3,3) R_world_nozzle
    (columns: spray axis, gantry, sweep) · vel (3,) world velocity of the body ·
    g0 carriage position, m · gdot0 carriage speed, m/s.
    """
    pos0: np.ndarray
    R: np.ndarray
    vel: np.ndarray
    g0: float = 0.0
    gdot0: float = 0.0

    def nozzle(self, g, t):
        """World nozzle positions (..., 3) for gantry g and time t (broadcast)."""
        g, t = np.broadcast_arrays(np.asarray(g, float), np.asarray(t, float))
        return self.pos0 + t[..., None] * self.vel + g[..., None] * self.R[:, 1]


@dataclasses.dataclass
class Scene:
    """The faces that matter to one decision, in the snapshot's nozzle frame."""
    idx: np.ndarray        # (F,) indices into the target's faces
    centroids: np.ndarray  # (F,3) world
    normals: np.ndarray
    areas: np.ndarray
    required: np.ndarray
    a: np.ndarray          # (F,) lateral offset along the gantry from pos0, m
    b: np.ndarray          # (F,) offset along the sweep direction, m
    c: np.ndarray          # (F,) depth along the spray axis when the nozzle passes, m
    cosphi: np.ndarray     # (F,) cos of the incidence angle for the axis direction
    visible: np.ndarray    # (F,) bool


def prepare(target: Target, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle, caster=None,
            paint: np.ndarray | None = None) -> Scene:
    """Select the faces the nozzle can reach within the horizon and test their line of sight.

    With ``paint`` given, only the faces one decision reads are tested (those whose
    need is not zero, for the map, and those the first segment can reach, for its
    simulation); the rest are taken as visible. Without it every selected face is
    tested (what the baselines need: they simulate every layer).
    """
    T = cfg.horizon_steps * cfg.step_s
    R = np.asarray(snap.R)
    v = R.T @ np.asarray(snap.vel)                     # body velocity in the nozzle frame
    loc = (target.centroids - snap.pos0) @ R
    c0, a, b = loc[:, 0], loc[:, 1], loc[:, 2]
    tstar = np.clip(b / v[2], 0, T) if abs(v[2]) > 1e-9 else np.zeros_like(b)
    c = c0 - v[0] * tstar
    cosphi = -(target.normals @ R[:, 0])
    pad = cfg.footprint_sigmas * nozzle.sigma_rad * np.maximum(c, 0)
    g_hi = cfg.gantry_span_m / 2
    ylo, yhi = -g_hi + min(0.0, v[1] * T), g_hi + max(0.0, v[1] * T)
    zlo, zhi = min(0.0, v[2] * T), max(0.0, v[2] * T)
    sel = (c > 1e-3) & (cosphi > 0) & (a > ylo - pad) & (a < yhi + pad) & (b > zlo - pad) & (b < zhi + pad)
    idx = np.nonzero(sel)[0]
    visible = np.ones(len(idx), bool)
    if cfg.occlusion and caster is not None and len(idx):
        test = np.ones(len(idx), bool)
        if paint is not None:
            zs = max(0.0, v[2] * cfg.step_s)
            zf = min(0.0, v[2] * cfg.step_s)
            first = (b[idx] > zf - pad[idx]) & (b[idx] < zs + pad[idx])
            test = first | (target.required[idx] != paint[idx])
        ti = idx[test]
        # one ray per face, from just in front of it back along the spray axis to the
        # nozzle's plane: anything in between hides it. (Rays leaving a surface mostly
        # escape at once: 5x cheaper than casting from the nozzle and checking the first hit.)
        # (None to test -- the first segment reaches nothing and all else is done -- is no error.)
        if len(ti):
            back = -R[:, 0]
            eps = 1e-6 + 1e-6 * np.abs(target.centroids[ti]).max()
            origins = target.centroids[ti] + eps * back
            visible[test] = ~caster.blocked(origins, np.broadcast_to(back, origins.shape), c0[ti] - eps)
    return Scene(idx, target.centroids[idx], target.normals[idx], target.areas[idx], target.required[idx],
                 a[idx], b[idx], c[idx], cosphi[idx], visible)


@dataclasses.dataclass
class DensityMap:
    """d(g, t) rendered on a sheared grid: H[s_k, t_l] with s = g + v_y t."""
    s0: float
    ds: float
    t: np.ndarray
    H: np.ndarray
    vy: float
    c_ref: float    # paint-weighted standoff distance, m (eq. 6.3's unit-distance conversion)
    U: list[np.ndarray] | None = None   # per speed level: fraction of the spray that would land usefully

    def __call__(self, g, t):
        """Bilinear sample of d(g,t) at gantry g (m) and time t (s), broadcast."""
        return self.sample(g, t, self.H)

    def sample(self, g, t, *fields):
        """Bilinear samples of each field at (g, t); one index computation for all of them."""
        g, t = np.broadcast_arrays(np.asarray(g, float), np.asarray(t, float))
        n_s, n_t = self.H.shape
        fs = np.clip((g + self.vy * t - self.s0) / self.ds, 0, n_s - 1.000001)
        dt = self.t[1] - self.t[0] if len(self.t) > 1 else 1.0
        ft = np.clip(t / dt, 0, n_t - 1.000001)
        i, j = fs.astype(np.intp), ft.astype(np.intp)
        x, y = fs - i, ft - j
        flat = i * n_t + j
        w00, w10, w01, w11 = (1 - x) * (1 - y), x * (1 - y), (1 - x) * y, x * y
        out = []
        for F in fields:
            Ff = F.ravel()
            out.append(w00 * Ff[flat] + w10 * Ff[flat + n_t] + w01 * Ff[flat + 1] + w11 * Ff[flat + n_t + 1])
        return out[0] if len(out) == 1 else out


def map_grid(n_faces: int, min_c: float, v, cfg: PlannerConfig, nozzle: Nozzle) -> tuple[float, float, float, float]:
    """The density map's grid: (s0, s_stop, dt, t_stop), its gantry samples being
    ``np.arange(s0, s_stop, cfg.map_ds_m)`` (the grid sheared by the body's lateral motion) and
    its times ``np.arange(0, t_stop, dt)``. dt is a whole part of the horizon and at most half
    the spray footprint's crossing time over the nearest of the ``n_faces`` faces (depth
    ``min_c``); v: the body velocity in the nozzle frame."""
    T = cfg.horizon_steps * cfg.step_s
    vy, vz = float(v[1]), float(v[2])
    dt = cfg.map_dt_s
    if n_faces and abs(vz) > 1e-6:
        dt = min(dt, max(0.005, 0.5 * nozzle.sigma_rad * float(min_c) / abs(vz)))
    dt = T / max(1, math.ceil(T / dt - 1e-9))          # a whole number of steps over the horizon
    g_hi = cfg.gantry_span_m / 2
    return -g_hi + min(0.0, vy * T), g_hi + max(0.0, vy * T) + 0.5 * cfg.map_ds_m, dt, T + 0.5 * dt


def _map_grid(scene: Scene, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle):
    """The density map's grid over ``scene`` as arrays: (v, s0, s, t)."""
    v = snap.R.T @ snap.vel
    s0, s_stop, dt, t_stop = map_grid(len(scene.c), float(np.min(scene.c)) if len(scene.c) else 0.0, v, cfg, nozzle)
    return v, s0, np.arange(s0, s_stop, cfg.map_ds_m), np.arange(0, t_stop, dt)


def density_map(scene: Scene, paint: np.ndarray, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle) -> DensityMap:
    """Eq. 6.1 rendered: d(g,t) = Σ_i A_i cosφ_i (p_i - c_i) N(u_i) N(w_i), one matrix product.

    ``paint`` is the current density on ``scene``'s faces. Units: dose·m² (the same
    as the thesis's ρ²·need averaged over rays).
    """
    sig = nozzle.sigma_rad
    v, s0, s, t = _map_grid(scene, snap, cfg, nozzle)
    need = scene.required - paint
    W = scene.areas * scene.cosphi * need * scene.visible
    needy = (need > 0) & scene.visible
    live = (W != 0)
    if not live.any():
        z = np.zeros((len(s), len(t)))
        return DensityMap(s0, cfg.map_ds_m, t, z, v[1], float(np.median(scene.c)) if len(scene.c) else 0.1,
                          [z] * cfg.divisions)
    c = scene.c[live]
    # float32 throughout: 4x faster exp and half the product's cost; the map needs ~1e-6 relative
    f32 = np.float32
    k = (1.0 / (np.sqrt(2.0) * sig * c)).astype(f32)
    xs = np.square((scene.a[live].astype(f32)[None, :] - s.astype(f32)[:, None]) * k[None, :])
    xt = np.square((scene.b[live].astype(f32)[:, None] - f32(v[2]) * t.astype(f32)[None, :]) * k[:, None])
    # beyond 7.7 sigma the kernel is exactly 0: float32 denormals would make the product 10x slower
    Gs = np.where(xs < 30, np.exp(-np.minimum(xs, 30)), f32(0))
    Gt = np.where(xt < 30, np.exp(-np.minimum(xt, 30)), f32(0))
    # all fields in one product: d(g,t) and, for edge_score "paint", per speed level m
    # the fraction of the spray that lands usefully, U_m = Σ N N A cosφ / c² · min(1, need / dose_m)
    # over cells with need > 0, where dose_m = flow / (c n_m √(2π) σ) is what one pass at
    # level m's surface speed n_m leaves on its centre line (eq. 6.3 per cell)
    norm = 1.0 / (2 * np.pi * sig**2)
    cols = [W[live] * norm]
    if cfg.edge_score == "paint":
        n = surface_speeds(snap, cfg)
        base = np.where(needy[live], scene.areas[live] * scene.cosphi[live] / c**2, 0.0) * norm
        for nm in n:
            dose = nozzle.flow / (c * max(nm, 1e-4) * SQRT2PI * sig)
            cols.append(base * np.clip(need[live] / dose, 0.0, 1.0))
    T_ = len(t)
    rhs = np.empty((len(c), len(cols) * T_), f32)
    for i, w in enumerate(cols):
        rhs[:, i * T_:(i + 1) * T_] = Gt * w.astype(f32)[:, None]
    HU = (Gs @ rhs).astype(np.float64)
    H = HU[:, :T_]
    U = [HU[:, (i + 1) * T_:(i + 2) * T_] for i in range(len(cols) - 1)]
    pos = np.maximum(W[live], 0)
    c_ref = float((pos * c).sum() / pos.sum()) if pos.sum() > 0 else float(np.median(c))
    return DensityMap(s0, cfg.map_ds_m, t, H, v[1], c_ref, U)


def surface_speeds(snap: Snapshot, cfg: PlannerConfig) -> np.ndarray:
    """Eq. 6.2: the nozzle's speed over the surface at each speed level (m/s)."""
    v = snap.R.T @ snap.vel
    return np.hypot(v[1] + _layout(cfg)[2], v[2])


def density_map_rays(target: Target, paint_full: np.ndarray, caster, snap: Snapshot, g: np.ndarray,
                     t: np.ndarray, nozzle: Nozzle, rays: int = 1024, seed: int = 0) -> np.ndarray:
    """The thesis's brute force of eq. 6.1: at each (g, t) cast ``rays`` rays and average ρ²·(p - c).

    Returns (len(g), len(t)). Misses contribute 0.
    """
    rng = np.random.default_rng(seed)
    out = np.zeros((len(g), len(t)))
    need = target.required - paint_full
    for i, gi in enumerate(g):
        for j, tj in enumerate(t):
            p = snap.nozzle(gi, tj)
            d = spray_directions(snap.R, rays, nozzle.sigma_rad, rng)
            face, dist = caster.cast(np.broadcast_to(p, d.shape), d)
            hit = face >= 0
            out[i, j] = np.sum(dist[hit] ** 2 * need[face[hit]]) / rays
    return out


def edge_weights(dmap: DensityMap, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle) -> np.ndarray:
    """Weights W[k, j, m] of the base graph's edges (eq. 6.2–6.5): layer k, start quantum j,
    speed level m. Edges that would leave the gantry get -inf."""
    J, D, K, S = cfg.n_positions, cfg.divisions, cfg.horizon_steps, cfg.edge_samples
    gpos = cfg.positions()
    speeds = cfg.level_speeds()
    fr = (np.arange(S) + 0.5) / S
    j = np.arange(J)[:, None, None]
    jend = j + speeds[None, :, None]
    valid = (jend >= 0) & (jend < J)
    jend_c = np.clip(jend, 0, J - 1)
    g = gpos[j] + (gpos[jend_c] - gpos[j]) * fr[None, None, :]              # (J, D, S)
    n = surface_speeds(snap, cfg)                                            # eq. 6.2, (D,)
    # eq. 6.3 with units made explicit: a pass at speed n leaves flow / (c n √(2π) σ) on its centre
    # line; times c² to compare with d(g,t) (paint at unit distance): f = flow c / (√(2π) σ n)
    f = nozzle.flow * dmap.c_ref / (SQRT2PI * nozzle.sigma_rad * np.maximum(n, 1e-4))
    tk = (np.arange(K)[:, None] + fr[None, :]) * cfg.step_s                # (K, S)
    if cfg.edge_score == "need":
        d = dmap(g[None], tk[:, None, None, :])                              # (K, J, D, S)
        w = np.where(f[None, None, :, None] < d, d, 0.0)                     # eq. 6.4: the need, if no overdose
    else:
        # the paint this sample would place usefully, as the dense simulation scores it:
        # the useful fraction U_m counts, the rest of the spray is punished, a net loss
        # means the valve stays shut
        w = np.empty((K, J, D, S))
        U = _useful(dmap)
        for m in range(D):
            u = np.clip(dmap.sample(g[None, :, m], tk[:, None, :], U[m]), 0.0, 1.0)  # (K, J, S)
            w[:, :, m] = np.maximum(u - cfg.punish * (1 - u), 0.0) * nozzle.flow * cfg.step_s / S
    W = w.mean(axis=3)                                                       # eq. 6.5
    # ties (nothing to paint) go to standing still, not to drifting to one end of the stroke
    W -= 1e-15 * np.abs(speeds)[None, None, :]
    W[:, ~valid[:, :, 0]] = -np.inf
    return W


def start_state(snap: Snapshot, cfg: PlannerConfig) -> tuple[int, int]:
    """Nearest gantry quantum and incoming speed level of the carriage."""
    J = cfg.n_positions
    # clip, then round half to even (np.rint); the same as the other way round, as J - 1 is whole
    j0 = round(min(max(float(snap.g0) / cfg.gantry_quanta_m + (J - 1) / 2, 0.0), J - 1.0))
    speeds = _layout(cfg)[2]
    gdot0 = float(snap.gdot0)
    m0 = min(range(len(speeds)), key=lambda m: abs(float(speeds[m]) - gdot0))   # the first nearest
    return int(j0), m0


def best_path(W: np.ndarray, j0: int, m0: int, speed_change: int, moves) -> tuple[list[int], float]:
    """Exact best path over the layered graph: nodes (layer, quantum, incoming level),
    an edge with level m allowed from incoming level m_in iff |m - m_in| <= speed_change.

    ``moves[m]``: quanta moved per layer at level m. Returns (levels per layer, total
    weight). Dynamic programming over the layers, O(K·J·D²).
    """
    K, J, D = W.shape
    V = np.full((J, D), -np.inf)
    V[j0, m0] = 0.0
    back = np.zeros((K, J, D, 2), dtype=np.int64)    # predecessor (j, m_in) of node (k+1, j', m)
    moves = [int(x) for x in moves]
    for k in range(K):
        Vn = np.full((J, D), -np.inf)
        for m in range(D):
            allowed = [mi for mi in range(D) if abs(m - mi) <= speed_change]
            # best incoming level at each start quantum for this outgoing level
            cand = V[:, allowed]
            best_mi = np.argmax(cand, axis=1)
            val = cand[np.arange(J), best_mi] + W[k, :, m]
            # level m moves every start quantum by the same step: an injective shift, no conflicts
            js = np.arange(max(0, -moves[m]), min(J, J - moves[m]))
            Vn[js + moves[m], m] = val[js]
            back[k, js + moves[m], m, 0] = js
            back[k, js + moves[m], m, 1] = np.asarray(allowed)[best_mi[js]]
        V = Vn
    j_end, m_end = np.unravel_index(np.argmax(V), V.shape)
    total = float(V[j_end, m_end])
    if not np.isfinite(total):
        raise ValueError("no feasible path from the start state")
    levels = []
    for k in range(K - 1, -1, -1):
        levels.append(int(m_end))
        j_end, m_end = back[k, j_end, m_end]
    return levels[::-1], total


def path_positions(levels, j0: int, cfg: PlannerConfig) -> np.ndarray:
    moves = _layout(cfg)[1]
    js = [j0]
    for m in levels:
        js.append(js[-1] + moves[m])
    return np.array(js)


def feasible_paths(j0: int, m0: int, cfg: PlannerConfig):
    """Every level sequence of the tree that respects the speed change and the gantry ends."""
    sp, J, D = cfg.level_speeds(), cfg.n_positions, cfg.divisions
    out = []

    def rec(prefix, j, m_in):
        if len(prefix) == cfg.horizon_steps:
            out.append(tuple(prefix))
            return
        for m in range(D):
            je = j + int(sp[m])
            if abs(m - m_in) <= cfg.speed_change and 0 <= je < J:
                rec(prefix + [m], je, m)
    rec([], j0, m0)
    return out


def path_weight(W, levels, j0, cfg) -> float:
    js = path_positions(levels, j0, cfg)
    return float(sum(W[k, js[k], m] for k, m in enumerate(levels)))


# --- dense simulation (Algorithm 5) -----------------------------------------

def simulate_segment(scene: Scene, paint: np.ndarray, snap: Snapshot, g_start: float, g_end: float,
                     k: int, cfg: PlannerConfig, nozzle: Nozzle, update: bool = True):
    """Simulate layer k's segment from g_start to g_end in ``cfg.fine_steps`` steps.

    In each step the paint the open nozzle would deposit (the ray model's expectation
    per face) is scored by eq. 6.6–6.7; the valve is open in that step iff the score
    is > 0, and only then is the paint added. Returns (valve_open (n,) bool, step
    start times (n,) s, total score); ``paint`` is updated in place when ``update``.
    """
    n = cfg.fine_steps
    dt = cfg.step_s / n
    t0 = k * cfg.step_s
    fr = (np.arange(n) + 0.5) / n
    tm = t0 + fr * cfg.step_s
    gm = g_start + (g_end - g_start) * fr
    v = snap.R.T @ snap.vel
    # the faces this segment can reach: a footprint box around its swept line
    sig = nozzle.sigma_rad * cfg.footprint_sigmas
    lat = gm + v[1] * tm
    lon = v[2] * tm
    pad = sig * scene.c
    near = ((scene.a > lat.min() - pad) & (scene.a < lat.max() + pad)
            & (scene.b > lon.min() - pad) & (scene.b < lon.max() + pad) & scene.visible)
    ii = np.nonzero(near)[0]
    C, N, A, P = scene.centroids[ii], scene.normals[ii], scene.areas[ii], scene.required[ii]
    h = paint[ii].copy()
    on = np.zeros(n, bool)
    total = 0.0
    amount = nozzle.flow * dt
    dens_all = amount * expected_density(C, N, snap.nozzle(gm, tm), snap.R, nozzle.sigma_rad)   # (n, F)
    for s in range(n):
        dens = dens_all[s]
        q = dens * A
        useful = np.minimum(q, np.maximum((P - h) * A, 0.0))
        score = float(useful.sum() - cfg.punish * (q - useful).sum())
        if score > 0:
            on[s] = True
            total += score
            h += dens
    if update:
        paint[ii] = h
    return on, t0 + np.arange(n) * dt, total


def simulate_path(scene, paint, snap, levels, j0, cfg, nozzle) -> float:
    """Full simulation along a whole path (ch. 6.3.1's ranking); ``paint`` is not modified."""
    gpos = cfg.positions()
    js = path_positions(levels, j0, cfg)
    h = paint.copy()
    total = 0.0
    for k in range(len(levels)):
        total += simulate_segment(scene, h, snap, gpos[js[k]], gpos[js[k + 1]], k, cfg, nozzle)[2]
    return total


def exhaustive_scores(scene, paint, snap, j0, m0, cfg, nozzle) -> dict:
    """Full-simulation score of every feasible path of the tree, sharing prefixes (DFS).

    Returns {levels tuple: score}.
    """
    gpos, sp, J, D = cfg.positions(), cfg.level_speeds(), cfg.n_positions, cfg.divisions
    out = {}

    def rec(prefix, j, m_in, h, acc):
        k = len(prefix)
        if k == cfg.horizon_steps:
            out[tuple(prefix)] = acc
            return
        for m in range(D):
            je = j + int(sp[m])
            if abs(m - m_in) <= cfg.speed_change and 0 <= je < J:
                hh = h.copy()
                s = simulate_segment(scene, hh, snap, gpos[j], gpos[je], k, cfg, nozzle)[2]
                rec(prefix + [m], je, m, hh, acc + s)
    rec([], j0, m0, paint.copy(), 0.0)
    return out


def greedy_path(scene, paint, snap, j0, m0, cfg, nozzle) -> tuple[list[int], float]:
    """Ch. 6.3.1's baseline: at each layer take the move whose full simulation scores most."""
    gpos, sp, J, D = cfg.positions(), cfg.level_speeds(), cfg.n_positions, cfg.divisions
    h = paint.copy()
    j, m_in, levels, total = j0, m0, [], 0.0
    for k in range(cfg.horizon_steps):
        best = None
        for m in range(D):
            je = j + int(sp[m])
            if abs(m - m_in) <= cfg.speed_change and 0 <= je < J:
                hh = h.copy()
                s = simulate_segment(scene, hh, snap, gpos[j], gpos[je], k, cfg, nozzle)[2]
                if best is None or s > best[0]:
                    best = (s, m, je, hh)
        if best is None:
            raise ValueError(f"no feasible move at layer {k} from quantum {j}")
        s, m_in, j, h = best
        levels.append(m_in)
        total += s
    return levels, total


def rank_fraction(scores: dict, levels) -> float:
    """Fraction of the tree's paths that score strictly better than ``levels`` (0 = best)."""
    vals = np.fromiter(scores.values(), float)
    mine = scores[tuple(levels)]
    tol = 1e-9 * np.abs(vals).max()          # relative: scores are paint volumes, ~1e-4
    return float(np.count_nonzero(vals > mine + tol) / len(vals))


# --- one decision (Algorithm 1) ----------------------------------------------

def _clock() -> float:
    """CPU time of this thread: the decision's cost on one core, whatever else the machine runs."""
    return time.thread_time()


@dataclasses.dataclass
class Decision:
    levels: list
    positions_m: np.ndarray     # gantry position at each layer boundary, m
    valve_on: np.ndarray        # (fine_steps,) bool for the first segment
    valve_t: np.ndarray         # (fine_steps,) step start times, s from the snapshot
    score: float                # first segment's simulated score
    timing_ms: dict


def decide(target: Target, paint_full: np.ndarray, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle,
           caster=None, mode: str = "auto", impl: str = "fast") -> Decision:
    """One planning cycle; updates ``paint_full`` with the first segment's simulated paint.

    mode "auto": the best path over the graph; "semi": the nozzle stays where it is
    (the stationary path) and only the valve is planned (ch. 7.3.1).
    impl "fast": the C++ hot loops (hhr_spray_ext, c_modules/spray); "reference": the
    numpy functions above. Both make the same decisions (test_planner_fast.py).
    """
    if impl not in ("fast", "reference"):
        raise ValueError(f"impl must be fast or reference, got {impl!r}")
    if mode not in ("auto", "semi"):
        raise ValueError(f"mode must be auto or semi, got {mode!r}")
    if impl == "fast":
        return _decide_fast(target, paint_full, snap, cfg, nozzle, caster, mode)
    f_prepare, f_map, f_edges, f_path, f_segment = (prepare, density_map, edge_weights, best_path, simulate_segment)
    t0 = _clock()
    scene = f_prepare(target, snap, cfg, nozzle, caster, paint_full)
    paint = paint_full[scene.idx]
    t1 = _clock()
    j0, m0 = start_state(snap, cfg)
    mid = (cfg.divisions - 1) // 2
    if mode == "auto":
        dmap = f_map(scene, paint, snap, cfg, nozzle)
        t2 = _clock()
        W = f_edges(dmap, snap, cfg, nozzle)
        t3 = _clock()
        levels, _ = f_path(W, j0, m0, cfg.speed_change, cfg.level_speeds())
        t4 = _clock()
    else:
        t2 = t3 = t4 = _clock()
        levels = [mid] * cfg.horizon_steps
    gpos = cfg.positions()
    js = path_positions(levels, j0, cfg)
    g_start = gpos[j0] if mode == "auto" else float(np.clip(snap.g0, gpos[0], gpos[-1]))
    g_end = gpos[js[1]] if mode == "auto" else g_start
    on, tt, score = f_segment(scene, paint, snap, g_start, g_end, 0, cfg, nozzle)
    paint_full[scene.idx] = paint
    t5 = _clock()
    pos = gpos[js] if mode == "auto" else np.full(len(js), g_start)
    timing = {"prepare": (t1 - t0) * 1e3, "map": (t2 - t1) * 1e3, "edges": (t3 - t2) * 1e3,
              "solve": (t4 - t3) * 1e3, "segment": (t5 - t4) * 1e3, "total": (t5 - t0) * 1e3}
    return Decision(levels, pos, on, tt, score, timing)


# --- the fast path: the same functions over the C++ hot loops (c_modules/spray) --------

def _load_ext():
    """hhr_spray_ext, built by the top-level CMake into build/python (as hhr_octree_ext)."""
    from hhr import extensions
    return extensions.load("hhr_spray_ext", "hhr.spray: the planner's C++ extension", "or use impl='reference'")


_EXT = None


def ext():
    global _EXT
    if _EXT is None:
        _EXT = _load_ext()
    return _EXT


# A ray leaving a face whose plane has no vertex of the mesh in front of it cannot hit
# the mesh: such faces need no line-of-sight ray. Only where the ray leaves at least this
# steeply (cos of the angle to the normal), so that Embree's float32 geometry around the
# ray's origin (1e-6 m in front of the face) cannot differ from the exact answer either.
CLEAR_MIN_COSPHI = 0.2
CLEAR_TOL_M = 1e-9


def front_clear(target: Target) -> np.ndarray:
    """(F,) bool per face: no vertex lies more than 1 nm in front of its plane (cached on the target)."""
    fc = target.__dict__.get("_front_clear")
    if fc is None or len(fc) != target.n_cells:
        fc = ext().front_clear(target.vertices, target.centroids, target.normals, CLEAR_TOL_M)
        target.__dict__["_front_clear"] = fc
    return fc


def prepare_fast(target: Target, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle, caster=None,
                 paint: np.ndarray | None = None) -> Scene:
    """``prepare`` with the selection in C++ and no line-of-sight ray for faces that
    nothing can hide (``front_clear``); the rest are cast exactly as ``prepare`` casts them."""
    R = np.asarray(snap.R, float)
    idx, a, b, c, c0, cosphi, first = ext().select_faces(
        target.centroids, target.normals, snap.pos0, R, snap.vel, cfg.horizon_steps * cfg.step_s,
        cfg.step_s, cfg.gantry_span_m / 2, cfg.footprint_sigmas * nozzle.sigma_rad)
    visible = np.ones(len(idx), bool)
    if cfg.occlusion and caster is not None and len(idx):
        test = first | (target.required[idx] != paint[idx]) if paint is not None else np.ones(len(idx), bool)
        cast = test & ~(front_clear(target)[idx] & (cosphi >= CLEAR_MIN_COSPHI))
        if cast.any():
            back = -R[:, 0]
            eps = 1e-6 + 1e-6 * np.abs(target.centroids[idx[test]]).max()   # as prepare: over every tested face
            ti = idx[cast]
            origins = target.centroids[ti] + eps * back
            visible[cast] = ~caster.blocked(origins, np.broadcast_to(back, origins.shape), c0[cast] - eps)
    return Scene(idx, target.centroids[idx], target.normals[idx], target.areas[idx], target.required[idx],
                 a, b, c, cosphi, visible)


def density_map_fast(scene: Scene, paint: np.ndarray, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle) -> DensityMap:
    """``density_map`` with the two Gaussian kernels from C++ (a recurrence: 4 exps per
    face instead of one per sample) and the same float32 product."""
    sig = nozzle.sigma_rad
    v, s0, s, t = _map_grid(scene, snap, cfg, nozzle)
    need = scene.required - paint
    W = scene.areas * scene.cosphi * need * scene.visible
    live = W != 0
    if not live.any():
        z = np.zeros((len(s), len(t)))
        return DensityMap(s0, cfg.map_ds_m, t, z, v[1], float(np.median(scene.c)) if len(scene.c) else 0.1,
                          [z] * cfg.divisions)
    c = scene.c[live]
    f32 = np.float32
    T_ = len(t)
    dt = t[1] - t[0] if T_ > 1 else 1.0
    Gs, Gt = ext().density_kernels(scene.a[live], scene.b[live], c, sig, s0, cfg.map_ds_m, len(s), v[2], dt, T_)
    norm = 1.0 / (2 * np.pi * sig**2)
    Wl = W[live]
    cols = [Wl * norm]
    if cfg.edge_score == "paint":
        n = surface_speeds(snap, cfg)
        needy = (need[live] > 0) & scene.visible[live]
        base = np.where(needy, scene.areas[live] * scene.cosphi[live] / c**2, 0.0) * norm
        nl = need[live]
        for nm in n:
            dose = nozzle.flow / (c * max(nm, 1e-4) * SQRT2PI * sig)
            cols.append(base * np.clip(nl / dose, 0.0, 1.0))
    w32 = np.stack(cols, axis=1).astype(f32)                      # (F, fields)
    rhs = (Gt[:, None, :] * w32[:, :, None]).reshape(len(c), len(cols) * T_)
    HU = (Gs @ rhs).astype(np.float64)
    H = HU[:, :T_]
    U = [HU[:, (i + 1) * T_:(i + 2) * T_] for i in range(len(cols) - 1)]
    pos = np.maximum(Wl, 0)
    c_ref = float((pos * c).sum() / pos.sum()) if pos.sum() > 0 else float(np.median(c))
    return DensityMap(s0, cfg.map_ds_m, t, H, v[1], c_ref, U)


def _useful(dmap: DensityMap) -> list[np.ndarray]:
    """The map's useful fractions per speed level, which the "paint" edge score samples."""
    if dmap.U is None:
        raise ValueError('edge_score = "paint" needs the density map\'s useful fractions (DensityMap.U)')
    return dmap.U


def edge_weights_fast(dmap: DensityMap, snap: Snapshot, cfg: PlannerConfig, nozzle: Nozzle) -> np.ndarray:
    """``edge_weights`` in C++: the same samples, scores and tie-break."""
    n = surface_speeds(snap, cfg)
    f = nozzle.flow * dmap.c_ref / (SQRT2PI * nozzle.sigma_rad * np.maximum(n, 1e-4))
    paint_score = cfg.edge_score == "paint"
    fields = [np.ascontiguousarray(U) for U in _useful(dmap)] if paint_score else [np.ascontiguousarray(dmap.H)]
    dt = dmap.t[1] - dmap.t[0] if len(dmap.t) > 1 else 1.0
    return ext().edge_weights(fields, dmap.s0, dmap.ds, dmap.vy, dt, cfg.horizon_steps, cfg.positions(),
                              [int(x) for x in cfg.level_speeds()], cfg.edge_samples, cfg.step_s, paint_score,
                              cfg.punish, nozzle.flow, f)


def best_path_fast(W: np.ndarray, j0: int, m0: int, speed_change: int, moves) -> tuple[list[int], float]:
    """``best_path`` in C++ (the same DP and the same tie-break: the first maximum)."""
    return ext().best_path(W, int(j0), int(m0), int(speed_change), [int(x) for x in moves])


def simulate_segment_fast(scene: Scene, paint: np.ndarray, snap: Snapshot, g_start: float, g_end: float,
                          k: int, cfg: PlannerConfig, nozzle: Nozzle, update: bool = True):
    """``simulate_segment`` in C++; ``paint`` (float64) is updated in place when ``update``."""
    h = paint if (update and paint.dtype == np.float64 and paint.flags.c_contiguous) else np.array(paint, np.float64)
    on, total = ext().simulate_segment(
        scene.centroids, scene.normals, scene.areas, scene.required, scene.a, scene.b, scene.c,
        scene.visible.view(np.uint8), h, snap.pos0, np.asarray(snap.R, float), snap.vel, float(g_start),
        float(g_end), int(k), cfg.fine_steps, cfg.step_s, nozzle.sigma_rad, nozzle.flow, cfg.punish,
        cfg.footprint_sigmas)
    if update and h is not paint:
        paint[:] = h
    dt = cfg.step_s / cfg.fine_steps
    return on, k * cfg.step_s + np.arange(cfg.fine_steps) * dt, total


def session(target: Target):
    """The C++ session of a target (its face arrays, borrowed, and ``front_clear``), cached on it."""
    cached = target.__dict__.get("_session")
    arrays = (target.centroids, target.normals, target.areas, target.required)
    if cached is None or any(x is not y for x, y in zip(cached[0], arrays)):
        s = ext().Session(*arrays, front_clear(target))
        cached = (arrays, s)
        target.__dict__["_session"] = cached
    return cached[1]


def _decide_fast(target, paint_full, snap, cfg, nozzle, caster, mode) -> Decision:
    """decide(impl="fast"): the same steps as the reference, each in C++ over the target's
    arrays (no per-face arrays in Python); Embree for the rays that matter, BLAS for the product."""
    if not (isinstance(paint_full, np.ndarray) and paint_full.dtype == np.float64 and paint_full.flags.c_contiguous
            and paint_full.shape == (target.n_cells,)):
        raise ValueError(f"paint must be a contiguous float64 array of {target.n_cells} cells")
    t0 = _clock()
    sess = session(target)
    R = np.asarray(snap.R, float)
    pos0, vel = np.asarray(snap.pos0, float), np.asarray(snap.vel, float)
    occl = bool(cfg.occlusion and caster is not None)
    cast_idx, cast_c0, eps, n_sel, min_c = sess.select(
        paint_full, pos0, R, vel, cfg.horizon_steps * cfg.step_s, cfg.step_s, cfg.gantry_span_m / 2,
        cfg.footprint_sigmas * nozzle.sigma_rad, occl, CLEAR_MIN_COSPHI)
    if len(cast_idx):
        back = -R[:, 0]
        origins = target.centroids[cast_idx] + eps * back
        sess.set_hidden(caster.blocked(origins, np.broadcast_to(back, origins.shape), cast_c0 - eps))
    t1 = _clock()
    gpos, moves, _ = _layout(cfg)
    j0, m0 = start_state(snap, cfg)
    mid = (cfg.divisions - 1) // 2
    if mode == "auto":
        v = R.T @ vel
        s0, n_s, n_t, dt = _map_grid_fast(n_sel, min_c, v, cfg, nozzle)
        paint_score = cfg.edge_score == "paint"
        speeds = surface_speeds(snap, cfg)
        GsT, rhs, c_ref = sess.map_kernels(paint_full, nozzle.sigma_rad, nozzle.flow, s0, cfg.map_ds_m, n_s, dt,
                                           n_t, v[2], paint_score, speeds)
        if len(GsT):
            HU = (GsT.T @ rhs).astype(np.float64)     # BLAS reads the transpose in place
        else:                                   # nothing left to paint in reach: a zero map
            HU = np.zeros((n_s, rhs.shape[1]))   # (c_ref is then irrelevant: every weight is 0)
        t2 = _clock()
        f = nozzle.flow * c_ref / (SQRT2PI * nozzle.sigma_rad * np.maximum(speeds, 1e-4))
        W = ext().edge_weights_hu(HU, n_t, s0, cfg.map_ds_m, v[1], dt, cfg.horizon_steps, gpos,
                                  moves, cfg.edge_samples, cfg.step_s, paint_score,
                                  cfg.punish, nozzle.flow, f)
        t3 = _clock()
        levels, _ = ext().best_path(W, j0, m0, int(cfg.speed_change), moves)
        t4 = _clock()
    else:
        t2 = t3 = t4 = _clock()
        levels = [mid] * cfg.horizon_steps
    js = path_positions(levels, j0, cfg)
    g_start = float(gpos[j0]) if mode == "auto" else float(np.clip(snap.g0, gpos[0], gpos[-1]))
    g_end = float(gpos[js[1]]) if mode == "auto" else g_start
    on, score = sess.segment(paint_full, pos0, R, vel, g_start, g_end, 0, cfg.fine_steps, cfg.step_s,
                             nozzle.sigma_rad, nozzle.flow, cfg.punish, cfg.footprint_sigmas)
    tt = np.arange(cfg.fine_steps) * (cfg.step_s / cfg.fine_steps)
    t5 = _clock()
    pos = gpos[js] if mode == "auto" else np.full(len(js), g_start)
    timing = {"prepare": (t1 - t0) * 1e3, "map": (t2 - t1) * 1e3, "edges": (t3 - t2) * 1e3,
              "solve": (t4 - t3) * 1e3, "segment": (t5 - t4) * 1e3, "total": (t5 - t0) * 1e3}
    return Decision(levels, pos, on, tt, score, timing)


def _map_grid_fast(n_sel, min_c, v, cfg, nozzle):
    """``map_grid`` as lengths, without building the arrays: (s0, len(s), len(t), dt)
    (np.arange's length is ceil((stop - start) / step))."""
    s0, s_stop, dt, t_stop = map_grid(n_sel, min_c, v, cfg, nozzle)
    n_t = math.ceil(t_stop / dt)
    return s0, math.ceil((s_stop - s0) / cfg.map_ds_m), n_t, (dt if n_t > 1 else 1.0)


_LAYOUTS: dict = {}


def _layout(cfg: PlannerConfig):
    """(gantry positions (J,), quanta per layer at each level [D], carriage speed m/s at each
    level (D,)) of a config, computed once per distinct grid."""
    key = (cfg.gantry_quanta_m, cfg.gantry_span_m, cfg.divisions, cfg.speed_step_quanta, cfg.step_s)
    hit = _LAYOUTS.get(key)
    if hit is None:
        gpos = cfg.positions()
        gpos.flags.writeable = False
        moves = [int(x) for x in cfg.level_speeds()]
        gdot = cfg.level_speeds() * cfg.gantry_quanta_m / cfg.step_s    # m/s: quanta per layer over a layer
        gdot.flags.writeable = False
        hit = _LAYOUTS[key] = (gpos, moves, gdot)
    return hit

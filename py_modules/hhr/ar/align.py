"""AR alignment math (thesis ch. 4) as plain functions over numpy arrays.

Frames and names (eq. 4.9, ``T_ho P_h = P_r T_ro``):

* ``P_h``  = ``T_hw_opt``:    the headset's optical centre in its own world (HEADSET_VO)
* ``P_r``  = ``T_mw_marker``: the headset marker in the mocap world (MOCAP_HEADSET)
* ``T_ho`` = ``T_mw_hw``:     headset world -> mocap world (the *world offset*)
* ``T_ro`` = ``T_marker_opt``: optical centre in the marker frame (the *marker offset*)

Transforms are 4x4 homogeneous matrices ``T_a_b`` mapping b coordinates to a;
series of poses are ``PoseSeries`` (times in s, positions (N, 3) m, unit
quaternions (N, 4) w, x, y, z). The solver works on plain rotation matrices
(scipy's ``Rotation`` costs about 1 ms a call, too much inside a 50 ms solve).

Contents:

* ``fit_rigid``: weighted Kabsch/Umeyama point-set alignment with the
  reflection correction eq. 4.5 omits (the *SVD method*, ch. 4.2, 4.3.1);
  ``model_pose`` applies it to a tracked body (eq. 4.8).
* ``estimate_time_offset``: a coarse search for the clock offset between the
  two streams (the start for the joint solve, which refines it).
* ``calibrate``: the *time series method* (ch. 4.3.2): hold-off sampling,
  SVD initialisation (eq. 4.11-4.13), then a robust nonlinear least squares
  over both transforms and the time offset with weighted SE(3) residuals.
* ``world_offset`` / ``WorldOffsetFilter``: online re-estimation of the world
  offset (eq. 4.15, with its product order corrected) smoothed as eq. 4.16-4.20.
* ``OnlineAligner``: the streaming state machine ``hhr-align`` runs (no LCM).
"""
from __future__ import annotations

import bisect
import dataclasses
import time
from collections import deque

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from hhr.rotation import pose_to_matrix, quat_to_matrix

ROBUST_LOSSES = ("linear", "huber", "soft_l1", "cauchy", "arctan")


class AlignmentError(ValueError):
    """Inputs an alignment cannot use; the message says what is wrong."""


class DegenerateError(AlignmentError):
    """Inputs that do not determine the transform (too few, collinear, no rotation)."""


# --------------------------------------------------------------------------- transforms

def make_T(R, t) -> np.ndarray:
    """4x4 transform from a rotation (3x3 matrix or Rotation) and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = R.as_matrix() if isinstance(R, Rotation) else np.asarray(R, float)
    T[:3, 3] = np.asarray(t, float)
    return T


def inv_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def transform_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation angle error rad) between two transforms."""
    dp = float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))
    dr = float(Rotation.from_matrix(T_true[:3, :3].T @ T_est[:3, :3]).magnitude())
    return dp, dr


# --------------------------------------------------------------------------- SVD method

@dataclasses.dataclass
class RigidFit:
    """``B ≈ scale * R @ A + t``; ``residuals`` are the per-point distances, m."""
    R: np.ndarray
    t: np.ndarray
    scale: float
    residuals: np.ndarray
    rms: float

    @property
    def T(self) -> np.ndarray:
        """The 4x4 transform (scale left out; it is 1 unless with_scale was asked)."""
        return make_T(self.R, self.t)


def _check_points(P, name: str) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise AlignmentError(f"{name}: expected an (N, 3) array of points, got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise AlignmentError(f"{name}: contains NaN or infinite coordinates")
    return P


def fit_rigid(A, B, weights=None, with_scale: bool = False,
              min_spread_ratio: float = 1e-3) -> RigidFit:
    """Least-squares rigid (or similarity) transform taking points ``A`` onto ``B``.

    Weighted Kabsch/Umeyama: ``min sum w_i |B_i - (s R A_i + t)|^2`` with
    ``det R = +1``. The thesis's eq. 4.5 (``R = U V^T``) omits the sign
    correction: when the best orthogonal matrix is a reflection (mirrored or
    noisy near-planar sets) it returns one; here the smallest singular
    direction is flipped instead (Umeyama 1991, eq. 39-40).

    A, B: (N, 3) corresponding points; weights: (N,) >= 0 or None.
    Raises DegenerateError for fewer than 3 points or (nearly) collinear sets:
    the rotation about their line is then undetermined. ``min_spread_ratio``
    is the smallest allowed ratio of the second to the first principal spread.
    """
    A = _check_points(A, "A")
    B = _check_points(B, "B")
    if A.shape != B.shape:
        raise AlignmentError(f"A and B must correspond point for point: shapes {A.shape} and {B.shape}")
    n = A.shape[0]
    if n < 3:
        raise DegenerateError(f"need at least 3 corresponding points, got {n}")
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise AlignmentError(f"weights: expected {n} finite values >= 0")
    if np.count_nonzero(w) < 3:
        raise DegenerateError(f"need at least 3 points with weight > 0, got {np.count_nonzero(w)}")
    w = w / w.sum()
    ca, cb = w @ A, w @ B
    A0, B0 = A - ca, B - cb
    for name, P in (("A", A0), ("B", B0)):
        s = np.linalg.svd(P * np.sqrt(w)[:, None], compute_uv=False)
        if s[0] <= 1e-12 or s[1] / s[0] < min_spread_ratio:
            raise DegenerateError(
                f"points {name} are collinear or coincident (spread ratio "
                f"{(s[1] / s[0]) if s[0] > 0 else 0:.2g} < {min_spread_ratio:g}): the rotation about "
                f"their line is undetermined")
    H = (A0 * w[:, None]).T @ B0                     # eq. 4.3 (weighted): sum w a b^T
    U, S, Vt = np.linalg.svd(H)                      # H = U S Vt
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0    # -1: the plain solution is a reflection
    D = np.diag([1.0, 1.0, d])
    R = Vt.T @ D @ U.T
    scale = 1.0
    if with_scale:
        var_a = float(np.sum(w * np.sum(A0 ** 2, axis=1)))
        scale = float(np.sum(S * np.diag(D)) / var_a)
    t = cb - scale * R @ ca                          # eq. 4.6
    res = np.linalg.norm(B - (scale * A @ R.T + t), axis=1)
    return RigidFit(R=R, t=t, scale=scale, residuals=res, rms=float(np.sqrt(w @ res ** 2)))


def model_pose(T_world_con: np.ndarray, T_model_con: np.ndarray) -> np.ndarray:
    """The pose of a body's meaningful model frame in the world (ch. 4.2).

    ``T_world_con``: the constellation pose the mocap reports;
    ``T_model_con``: ``fit_rigid(markers_in_constellation, markers_in_model).T``.
    Returns ``T_world_model = T_world_con T_model_con^-1``. (The thesis's eq.
    4.8, ``T_hhr = T_c T_con``, composes the two the other way round, which is
    only right when T_c maps model to constellation coordinates, the inverse of
    the R, t its eq. 4.6 computes.)
    """
    return T_world_con @ inv_T(T_model_con)


# --------------------------------------------------------------------------- pose series

@dataclasses.dataclass
class PoseSeries:
    """Poses over time: t_s (N,), pos (N, 3) m, quat (N, 4) w,x,y,z (body -> world)."""
    t_s: np.ndarray
    pos: np.ndarray
    quat: np.ndarray

    def __post_init__(self):
        self.t_s = np.asarray(self.t_s, dtype=float).reshape(-1)
        self.pos = np.asarray(self.pos, dtype=float).reshape(-1, 3)
        self.quat = np.asarray(self.quat, dtype=float).reshape(-1, 4)
        n = self.t_s.shape[0]
        if self.pos.shape[0] != n or self.quat.shape[0] != n:
            raise AlignmentError(f"pose series: {n} times, {self.pos.shape[0]} positions, "
                                 f"{self.quat.shape[0]} quaternions")
        if not (np.all(np.isfinite(self.t_s)) and np.all(np.isfinite(self.pos))
                and np.all(np.isfinite(self.quat))):
            raise AlignmentError("pose series: contains NaN or infinite values")
        norms = np.linalg.norm(self.quat, axis=1)
        if n and np.any(np.abs(norms - 1) > 1e-3):
            i = int(np.argmax(np.abs(norms - 1)))
            raise AlignmentError(f"pose series: quaternion {i} has norm {norms[i]:.4g}, expected 1")
        if n > 1 and np.any(np.diff(self.t_s) <= 0):
            order = np.argsort(self.t_s, kind="stable")
            keep = np.concatenate([[True], np.diff(self.t_s[order]) > 0])
            order = order[keep]
            self.t_s, self.pos, self.quat = self.t_s[order], self.pos[order], self.quat[order]
        self.quat = self.quat / np.linalg.norm(self.quat, axis=1, keepdims=True) if n else self.quat

    def __len__(self):
        return self.t_s.shape[0]

    @property
    def rot(self) -> Rotation:
        return Rotation.from_quat(self.quat, scalar_first=True)

    @property
    def R(self) -> np.ndarray:
        """Rotation matrices (N, 3, 3) (plain numpy: scipy's Rotation costs ~1 ms a call)."""
        return quat_to_matrix(self.quat)

    def select(self, idx) -> "PoseSeries":
        return PoseSeries(self.t_s[idx], self.pos[idx], self.quat[idx])

    def window(self, t0: float, t1: float) -> "PoseSeries":
        i0, i1 = np.searchsorted(self.t_s, [t0, t1], side="left")
        return self.select(slice(i0, i1))


class Interpolator:
    """Linear position / slerp rotation interpolation of a PoseSeries at many times.

    Per-segment relative rotations are computed once, so each call (the
    least-squares residual evaluates it once per iteration) costs a few
    vectorised operations. A query is valid when it falls inside the series
    and the bracketing samples are at most ``max_gap_s`` apart (a tracking gap
    is not bridged).
    """

    def __init__(self, series: PoseSeries, max_gap_s: float = 0.05):
        if len(series) < 2:
            raise DegenerateError(f"need at least 2 poses to interpolate, got {len(series)}")
        self.s = series
        self.R = series.R
        self.dt = np.diff(series.t_s)
        self.seg_rv = _log_so3(np.transpose(self.R[:-1], (0, 2, 1)) @ self.R[1:])
        self.max_gap_s = max_gap_s

    def _index(self, t):
        return np.clip(np.searchsorted(self.s.t_s, t, side="right") - 1, 0, len(self.dt) - 1)

    def valid(self, t) -> np.ndarray:
        t = np.asarray(t, float)
        i = self._index(t)
        return (t >= self.s.t_s[0]) & (t <= self.s.t_s[-1]) & (self.dt[i] <= self.max_gap_s)

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N, 3), rotation matrices (N, 3, 3)) at times t."""
        t = np.asarray(t, float)
        i = self._index(t)
        u = np.clip((t - self.s.t_s[i]) / self.dt[i], 0.0, 1.0)
        pos = self.s.pos[i] + u[:, None] * (self.s.pos[i + 1] - self.s.pos[i])
        return pos, self.R[i] @ _exp_so3(u[:, None] * self.seg_rv[i])

    def with_rates(self, t):
        """As ``__call__`` plus velocity (N, 3) m/s (world) and angular velocity (N, 3) rad/s (body)."""
        t = np.asarray(t, float)
        i = self._index(t)
        u = np.clip((t - self.s.t_s[i]) / self.dt[i], 0.0, 1.0)
        dp = self.s.pos[i + 1] - self.s.pos[i]
        pos = self.s.pos[i] + u[:, None] * dp
        R = self.R[i] @ _exp_so3(u[:, None] * self.seg_rv[i])
        return pos, R, dp / self.dt[i][:, None], self.seg_rv[i] / self.dt[i][:, None]


def holdoff_select(pos, holdoff_m: float = 0.005) -> np.ndarray:
    """Indices of samples each at least ``holdoff_m`` from the previous kept one (ch. 4.3.2.2).

    The thesis keeps a new pose pair only once the headset has moved 5 mm
    from the last kept one, so the series spans space rather than repeating
    a standing pose.
    """
    pos = np.asarray(pos, float).reshape(-1, 3)
    if len(pos) == 0:
        return np.zeros(0, dtype=int)
    keep = [0]
    last = pos[0]
    h2 = holdoff_m * holdoff_m
    for i in range(1, len(pos)):
        d = pos[i] - last
        if d @ d >= h2:
            keep.append(i)
            last = pos[i]
    return np.asarray(keep, dtype=int)


# --------------------------------------------------------------------------- time offset

def _project_so3(M: np.ndarray) -> np.ndarray:
    """The rotation nearest (Frobenius) to a 3x3 matrix: the chordal mean of summed rotations."""
    U, _, Vt = np.linalg.svd(M)
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0]) @ Vt


def _init_fit(p_h, Rh, p_r, Rr, rounds: int = 3):
    """SVD start (eq. 4.11-4.13) refined by alternation; returns (T_w, T_m, pos rms, rot rms).

    Rh, Rr: (n, 3, 3) rotation matrices. The thesis starts from the SVD on
    positions alone (marker at the optical centre) and ``T_ro = I``. Here the
    marker offset is then averaged from ``P_r^-1 T_ho P_h`` and the SVD
    redone on the optical centre seen through the marker, a few rounds, so
    the start is already close.
    """
    T_w = fit_rigid(p_h, p_r).T
    RrT = np.transpose(Rr, (0, 2, 1))
    for _ in range(rounds):
        R_w, t_w = T_w[:3, :3], T_w[:3, 3]
        R_mi = RrT @ (R_w @ Rh)                       # T_ro_i = P_r^-1 T_ho P_h
        t_mi = np.einsum("nij,nj->ni", RrT, p_h @ R_w.T + t_w - p_r)
        R_m = _project_so3(R_mi.sum(axis=0))
        T_m = make_T(R_m, t_mi.mean(axis=0))
        p_opt = p_r + Rr @ T_m[:3, 3]                 # optical centre seen through the marker
        fit = fit_rigid(p_h, p_opt)
        T_w = fit.T
    cos = np.clip((np.einsum("nij,ij->n", R_mi, R_m) - 1) / 2, -1, 1)   # trace(R_m^T R_mi)
    rot_rms = float(np.sqrt(np.mean(np.arccos(cos) ** 2)))
    return T_w, T_m, fit.rms, rot_rms


def estimate_time_offset(vo: PoseSeries, mocap: PoseSeries, max_offset_s: float = 0.2,
                         step_s: float = 0.02, pos_sigma_m: float = 0.001, rot_sigma_rad: float = 0.002,
                         max_pairs: int = 100, max_gap_s: float = 0.05,
                         interp: "Interpolator | None" = None) -> float:
    """Headset stamp minus mocap stamp for the same instant, s: a coarse 1-D search.

    ``vo`` holds the headset poses to pair (already hold-off selected). For
    each candidate offset on a ``step_s`` grid over ``±max_offset_s`` the
    pairs at that offset get the alternating SVD start (``_init_fit``); the
    offset whose start fits best (position and rotation RMS in sigma units)
    wins, refined by a parabola through its neighbours. A wrong offset shows
    as a misfit proportional to the head's speed (20 ms at 0.8 m/s is 16 mm),
    so this brackets the truth well within the joint solve's reach, which
    then refines it. At most ``max_pairs`` evenly spread pairs are used.
    (Correlating the two streams' angular speeds, which are frame-independent,
    was tried first: with 1 mrad noise its peak was off by up to 30 ms on
    10 s walks and unusable on 1 s ones.)
    """
    interp = interp or Interpolator(mocap, max_gap_s=max_gap_s)
    sel = np.unique(np.linspace(0, len(vo) - 1, min(len(vo), max_pairs)).round().astype(int))
    t = vo.t_s[sel]
    ok = interp.valid(t - max_offset_s) & interp.valid(t + max_offset_s)
    if np.count_nonzero(ok) < 10:
        raise DegenerateError(f"time offset: only {np.count_nonzero(ok)} headset poses have mocap "
                              f"within ±{max_offset_s} s; need 10")
    t, p_h, Rh = t[ok], vo.pos[sel][ok], quat_to_matrix(vo.quat[sel][ok])

    def cost(off):
        p_r, R_r = interp(t - off)
        _, _, e_p, e_r = _init_fit(p_h, Rh, p_r, R_r, rounds=2)
        return (e_p / pos_sigma_m) ** 2 + (e_r / rot_sigma_rad) ** 2

    lags = np.arange(-max_offset_s, max_offset_s + step_s / 2, step_s)
    c = np.array([cost(l) for l in lags])
    j = int(np.argmin(c))
    off = lags[j]
    if 0 < j < len(lags) - 1:
        y0, y1, y2 = c[j - 1], c[j], c[j + 1]
        den = y0 - 2 * y1 + y2
        if den > 0:
            off += 0.5 * step_s * (y0 - y2) / den
    return float(off)


# --------------------------------------------------------------------------- time series method

@dataclasses.dataclass
class Calibration:
    """Result of the time series method."""
    T_world: np.ndarray          # T_mw_hw: headset world -> mocap world (T_ho)
    T_marker: np.ndarray         # T_marker_opt: optical centre in the marker frame (T_ro)
    time_offset_s: float         # headset stamp minus mocap stamp, s
    n_samples: int               # pose pairs used
    residual_pos_m: float        # RMS position residual over the inliers, m
    residual_rot_rad: float      # RMS rotation residual over the inliers, rad
    inlier_fraction: float       # pairs whose residuals are within 3 robust scales
    t_first_s: float             # headset time of the first and last pair
    t_last_s: float
    std: np.ndarray              # 1-sigma of (world rot 3, world pos 3, marker rot 3, marker pos 3, offset s)
    nfev: int
    solve_s: float               # wall time of the solve (informational; not for tests)
    solve_cpu_s: float           # CPU time of the calling thread during the solve
    T_world_init: np.ndarray | None = dataclasses.field(repr=False, default=None)
    T_marker_init: np.ndarray | None = dataclasses.field(repr=False, default=None)
    pair_t_s: np.ndarray | None = dataclasses.field(repr=False, default=None)   # headset stamps of the pairs


def _rot_spread(R: np.ndarray) -> np.ndarray:
    """Principal spreads (rad, descending) of orientations (N, 3, 3) about their chordal mean."""
    rv = _log_so3(_project_so3(R.sum(axis=0)).T @ R)
    ev = np.linalg.eigvalsh(np.cov(rv.T)) if len(rv) > 2 else np.zeros(3)
    return np.sqrt(np.clip(ev[::-1], 0, None))


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 3) cross-product matrices."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _exp_so3(rv: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vectors (..., 3) -> matrices (..., 3, 3)."""
    rv = np.asarray(rv, float)
    th = np.linalg.norm(rv, axis=-1)[..., None, None]
    S = _skew(rv)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0, np.sin(ths) / ths)
    b = np.where(small, 0.5, (1 - np.cos(ths)) / ths ** 2)
    return np.eye(3) + a * S + b * (S @ S)


def _log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) -> rotation vectors (N, 3), angle in [0, pi]."""
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s_ = np.linalg.norm(v, axis=1)
    c = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1)
    th = np.arctan2(s_, c)
    near_pi = th > np.pi - 1e-3                      # sin ~ 0: the skew part loses the axis
    f = np.where(s_ < 1e-12, 1.0, th / np.where(s_ < 1e-12, 1.0, s_))
    out = v * f[:, None]
    if np.any(near_pi):
        out[near_pi] = Rotation.from_matrix(R[near_pi]).as_rotvec()
    return out


def _jr_inv(e: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian of SO(3) at rotation vectors e (N, 3) -> (N, 3, 3)."""
    th = np.linalg.norm(e, axis=1)
    S = _skew(e)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    c = np.where(small, 1.0 / 12.0, 1.0 / ths ** 2 - (1 + np.cos(ths)) / (2 * ths * np.sin(ths)))
    return np.eye(3) + 0.5 * S + c[:, None, None] * (S @ S)


def calibrate(vo: PoseSeries, mocap: PoseSeries, *, n_samples: int | None = None,
              holdoff_m: float = 0.005, pos_sigma_m: float = 0.001, rot_sigma_rad: float = 0.002,
              loss: str = "soft_l1", f_scale: float = 3.0, max_offset_s: float = 0.2,
              time_offset_s: float | None = None, estimate_offset: bool = True,
              max_gap_s: float = 0.05, min_samples: int = 20,
              min_rot_spread_rad: float = 0.01) -> Calibration:
    """Solve eq. 4.9 for both unknowns (and the clock offset) from two pose streams.

    1. Pairs: headset poses at least ``holdoff_m`` apart (the first
       ``n_samples`` of them), each matched with the mocap pose interpolated
       at the same instant (headset stamp minus the time offset).
    2. Time offset: a coarse search (``estimate_time_offset``) unless
       ``time_offset_s`` is given; refined with everything else in step 4.
    3. Initialisation: SVD on positions (eq. 4.11-4.13, marker assumed at
       the optical centre), refined by alternation (``_init_fit``; the thesis
       starts the marker offset at identity instead).
    4. Robust nonlinear least squares (``scipy.optimize.least_squares``,
       trust-region reflective) over 13 parameters: for both transforms a
       rotation increment (``R exp(phi)``) and a translation increment, and
       the time offset (left out when given). Residual of pair i:
       ``E_i = (T_ho P_h)^-1 (P_r(t_i - dt) T_ro)``; its position part in
       units of ``pos_sigma_m`` and its rotation vector in units of
       ``rot_sigma_rad`` (so 1 mm weighs as 2 mrad by default), with a
       robust ``loss`` of scale ``f_scale`` sigmas, so outlier pairs (VO
       glitches, marker swaps) lose their pull. This replaces the thesis's
       ``sum ||P_r T_ro P_h^-1 T_ho^-1 - I||`` (eq. 4.14), which mixes metres
       with rotation-matrix entries and, as an unsquared norm, has no smooth
       least-squares structure.

    Raises DegenerateError when the data cannot determine the transforms:
    too few pairs, positions on a line, or orientations that vary about one
    axis only (the marker offset along that axis is then unobservable).
    """
    t_start, cpu_start = time.perf_counter(), time.thread_time()
    if loss not in ROBUST_LOSSES:
        raise AlignmentError(f"loss {loss!r}: expected one of {', '.join(ROBUST_LOSSES)}")
    pairs = _pairs(vo, mocap, n_samples=n_samples, holdoff_m=holdoff_m, pos_sigma_m=pos_sigma_m,
                   rot_sigma_rad=rot_sigma_rad, max_offset_s=max_offset_s, time_offset_s=time_offset_s,
                   estimate_offset=estimate_offset, max_gap_s=max_gap_s, min_samples=min_samples,
                   min_rot_spread_rad=min_rot_spread_rad)
    # initialisation: SVD on positions (eq. 4.11-4.13), refined by alternation
    p_r, R_r = pairs.interp(pairs.t_h - pairs.dt0)
    T_w_init, T_m_init, _, _ = _init_fit(pairs.p_h, pairs.R_h, p_r, R_r)
    problem = _Problem(pairs, T_w_init, T_m_init, pos_sigma_m, rot_sigma_rad,
                       solve_dt=time_offset_s is None and estimate_offset)
    sol = problem.solve(loss, f_scale, max_offset_s)
    cal = problem.result(sol, loss, f_scale)
    cal.solve_s, cal.solve_cpu_s = time.perf_counter() - t_start, time.thread_time() - cpu_start
    return cal


@dataclasses.dataclass
class _PosePairs:
    """The headset poses a calibration uses and where to find the mocap pose of each."""
    t_h: np.ndarray              # headset stamps (n,)
    p_h: np.ndarray              # headset positions (n, 3)
    R_h: np.ndarray              # headset orientations (n, 3, 3)
    interp: Interpolator         # mocap poses, at headset stamp minus the offset
    dt0: float                   # the time offset to start from, s


def _pairs(vo: PoseSeries, mocap: PoseSeries, *, n_samples, holdoff_m, pos_sigma_m, rot_sigma_rad, max_offset_s,
           time_offset_s, estimate_offset, max_gap_s, min_samples, min_rot_spread_rad) -> _PosePairs:
    """Steps 1 and 2 of ``calibrate``: the pairs by hold-off, the checks that they can determine
    the transforms (DegenerateError), the coarse time offset, and the pairs that have a mocap pose."""
    if len(vo) < min_samples or len(mocap) < 2:
        raise DegenerateError(f"need at least {min_samples} headset poses and 2 mocap poses, "
                              f"got {len(vo)} and {len(mocap)}")
    # pairs by hold-off on the headset's own positions (independent of the unknowns)
    idx = holdoff_select(vo.pos, holdoff_m)
    # only pairs whose mocap match exists for any offset in the search range
    lo, hi = (mocap.t_s[0] + max_offset_s, mocap.t_s[-1] - max_offset_s) if time_offset_s is None \
        else (mocap.t_s[0] + time_offset_s, mocap.t_s[-1] + time_offset_s)
    idx_all = idx[(vo.t_s[idx] >= lo) & (vo.t_s[idx] <= hi)]
    idx = idx_all if n_samples is None else idx_all[:n_samples]
    if len(idx) < min_samples:
        raise DegenerateError(f"only {len(idx)} pose pairs after the {holdoff_m * 1000:g} mm hold-off "
                              f"(need {min_samples}): walk further while calibrating")
    t_h = vo.t_s[idx]
    p_h = vo.pos[idx]
    R_h = quat_to_matrix(vo.quat[idx])
    cand = idx_all[:2 * len(idx)]                      # pairs that may fill in for unmatched ones
    margin = (max_offset_s if time_offset_s is None else abs(time_offset_s)) + 0.1
    interp = Interpolator(mocap.window(t_h[0] - margin, vo.t_s[cand[-1]] + margin), max_gap_s=max_gap_s)

    spread = _rot_spread(R_h)
    if spread[1] < min_rot_spread_rad:
        raise DegenerateError(
            f"the headset turned about one axis only (orientation spreads "
            f"{spread[0] * 1000:.0f}, {spread[1] * 1000:.0f}, {spread[2] * 1000:.0f} mrad; need the "
            f"second >= {min_rot_spread_rad * 1000:.0f}): look up, down and around while walking")

    if time_offset_s is not None:
        dt0 = float(time_offset_s)
    elif estimate_offset:
        dt0 = estimate_time_offset(PoseSeries(t_h, p_h, vo.quat[idx]), mocap,
                                   max_offset_s=max_offset_s, pos_sigma_m=pos_sigma_m,
                                   rot_sigma_rad=rot_sigma_rad, max_gap_s=max_gap_s, interp=interp)
    else:
        dt0 = 0.0

    # the first n pairs with a mocap pose at the same instant (tracking gaps and lost
    # messages drop pairs; the following ones fill in)
    ok = interp.valid(vo.t_s[cand] - dt0)
    idx = cand[ok][:len(idx)]
    if len(idx) < min_samples:
        raise DegenerateError(f"only {len(idx)} pairs have a mocap pose at the same instant "
                              f"(tracking gaps?); need {min_samples}")
    return _PosePairs(vo.t_s[idx], vo.pos[idx], quat_to_matrix(vo.quat[idx]), interp, dt0)


class _Problem:
    """Step 4 of ``calibrate``: the robust least-squares problem over the pairs, around the initial
    transforms: 12 parameters (rotation and translation increments of both transforms) and, with
    ``solve_dt``, the time offset in ms."""

    def __init__(self, pairs: _PosePairs, T_w: np.ndarray, T_m: np.ndarray, pos_sigma_m: float,
                 rot_sigma_rad: float, solve_dt: bool):
        self.pairs, self.pos_sigma_m, self.rot_sigma_rad, self.solve_dt = pairs, pos_sigma_m, rot_sigma_rad, solve_dt
        self.T_w_init, self.T_m_init = T_w.copy(), T_m.copy()
        self.R_w0, self.t_w0 = T_w[:3, :3].copy(), T_w[:3, 3].copy()
        self.R_m0, self.t_m0 = T_m[:3, :3].copy(), T_m[:3, 3].copy()
        self.RhT = np.transpose(pairs.R_h, (0, 2, 1))
        self.n = len(pairs.t_h)
        self.n_par = 13 if solve_dt else 12

    def unpack(self, x):
        R_w = self.R_w0 @ _exp_so3(x[0:3])
        R_m = self.R_m0 @ _exp_so3(x[6:9])
        dt = self.pairs.dt0 + x[12] * 1e-3 if self.solve_dt else self.pairs.dt0    # offset step in ms
        return R_w, self.t_w0 + x[3:6], R_m, self.t_m0 + x[9:12], dt

    def parts(self, x):
        R_w, t_w, R_m, t_m, dt = self.unpack(x)
        pr, Rr, v, w_b = self.pairs.interp.with_rates(self.pairs.t_h - dt)
        Ra = R_w @ self.pairs.R_h                    # optical via the headset: T_ho P_h
        pa = self.pairs.p_h @ R_w.T + t_w
        Rb = Rr @ R_m                                # optical via the marker: P_r T_ro
        rtm = Rr @ t_m
        pb = rtm + pr
        e_rot = _log_so3(np.transpose(Ra, (0, 2, 1)) @ Rb)   # in the optical frame
        e_pos = pb - pa                                       # in the mocap frame
        return R_w, R_m, Rr, v, w_b, rtm, e_pos, e_rot

    def residuals(self, x):
        *_, e_pos, e_rot = self.parts(x)
        return np.concatenate([(e_pos / self.pos_sigma_m).ravel(), (e_rot / self.rot_sigma_rad).ravel()])

    def jacobian(self, x):
        # analytic, 6n x 13, for right-multiplied increments (README "Solver")
        R_w, R_m, Rr, v, w_b, rtm, e_pos, e_rot = self.parts(x)
        n = self.n
        Jr_inv = _jr_inv(e_rot)
        Jl_inv = np.transpose(Jr_inv, (0, 2, 1))     # J_l^-1(e) = J_r^-1(e)^T on SO(3)
        J = np.zeros((2, n, 3, 13))  # the offset column is dropped below when it is given
        # position rows: e_p = Rr t_m + pr - R_w p_h - t_w
        J[0, :, :, 0:3] = R_w @ _skew(self.pairs.p_h)
        J[0, :, :, 3:6] = -np.eye(3)
        J[0, :, :, 9:12] = Rr
        w_world = np.einsum("nij,nj->ni", Rr, w_b)
        J[0, :, :, 12] = -(v + np.cross(w_world, rtm)) * 1e-3
        # rotation rows: e_r = log(R_h^T R_w^T Rr R_m)
        J[1, :, :, 0:3] = -Jl_inv @ self.RhT
        J[1, :, :, 6:9] = Jr_inv
        J[1, :, :, 12] = -np.einsum("nij,nj->ni", Jr_inv, w_b @ R_m) * 1e-3
        J[0] /= self.pos_sigma_m
        J[1] /= self.rot_sigma_rad
        J = J.reshape(6 * n, 13)
        return J if self.solve_dt else J[:, :12]

    def solve(self, loss: str, f_scale: float, max_offset_s: float):
        """``scipy.optimize.least_squares`` (trust-region reflective) from zero increments."""
        x0 = np.zeros(self.n_par)
        lb, ub = np.full(self.n_par, -np.inf), np.full(self.n_par, np.inf)
        if self.solve_dt:                            # keep the offset inside the search range
            lb[12], ub[12] = (-max_offset_s - self.pairs.dt0) * 1e3, (max_offset_s - self.pairs.dt0) * 1e3
        return least_squares(self.residuals, x0, jac=self.jacobian, loss=loss, f_scale=f_scale, bounds=(lb, ub),
                             method="trf", x_scale="jac", xtol=1e-10, ftol=1e-10, max_nfev=200)

    def result(self, sol, loss: str, f_scale: float) -> Calibration:
        """The solution as a Calibration: transforms, residuals over the inliers, 1-sigma from the
        Jacobian (solve times are the caller's)."""
        n, n_par = self.n, self.n_par
        R_w, t_w, R_m, t_m, dt = self.unpack(sol.x)
        R_w, R_m = Rotation.from_matrix(R_w), Rotation.from_matrix(R_m)
        r = sol.fun.reshape(2, n, 3)
        norm_sig = np.sqrt(np.sum(r ** 2, axis=2))   # per pair, in sigmas
        inl = np.all(norm_sig <= f_scale * 3, axis=0) if loss != "linear" else np.ones(n, bool)
        e_pos = r[0] * self.pos_sigma_m
        e_rot = r[1] * self.rot_sigma_rad
        # covariance from the Jacobian at the solution (Gauss-Newton), in parameter units
        J = sol.jac
        dof = max(1, 6 * n - n_par)
        s2 = float(np.sum(sol.fun[np.tile(np.repeat(inl, 3), 2)] ** 2)) / dof
        std = np.zeros(13)
        try:
            std[:n_par] = np.sqrt(np.clip(np.diag(np.linalg.inv(J.T @ J) * s2), 0, None))
        except np.linalg.LinAlgError:
            std[:] = np.inf
        std[12] *= 1e-3                              # ms -> s (0 when the offset was given)
        t_h = self.pairs.t_h
        return Calibration(
            T_world=make_T(R_w, t_w), T_marker=make_T(R_m, t_m), time_offset_s=float(dt),
            n_samples=n,
            residual_pos_m=float(np.sqrt(np.mean(np.sum(e_pos[inl] ** 2, axis=1)))),
            residual_rot_rad=float(np.sqrt(np.mean(np.sum(e_rot[inl] ** 2, axis=1)))),
            inlier_fraction=float(np.mean(inl)), t_first_s=float(t_h[0]), t_last_s=float(t_h[-1]),
            std=std, nfev=int(sol.nfev), solve_s=0.0, solve_cpu_s=0.0,
            T_world_init=self.T_w_init, T_marker_init=self.T_m_init, pair_t_s=t_h)


# --------------------------------------------------------------------------- online

def world_offset(P_h: np.ndarray, P_r: np.ndarray, T_marker: np.ndarray) -> np.ndarray:
    """World offset from one matched pair once the marker offset is known.

    From eq. 4.9, ``T_ho = P_r T_ro P_h^-1``. (The thesis's eq. 4.15 writes
    ``P_h^-1 P_r T_ro``, which does not follow from eq. 4.9 unless the
    transforms commute.)
    """
    return P_r @ T_marker @ inv_T(P_h)


class WorldOffsetFilter:
    """The thesis's smoothing of the world offset (eq. 4.16-4.20).

    Translation: ``m_t = (1 - f) m_{t-1} + f m``; rotation:
    ``Q_t = slerp(Q_{t-1}, Q, f)``. ``f = 0.01`` per update (at 60 Hz a time
    constant of 1/f = 100 updates, 1.7 s): smaller is smoother and slower.
    """

    def __init__(self, f: float = 0.01, T0: np.ndarray | None = None):
        if not 0 < f <= 1:
            raise AlignmentError(f"filter coefficient f = {f}: expected 0 < f <= 1")
        self.f = f
        self.m = None if T0 is None else T0[:3, 3].copy()
        self.R = None if T0 is None else T0[:3, :3].copy()
        self.n = 0

    def reset(self, T0: np.ndarray):
        self.m = T0[:3, 3].copy()
        self.R = T0[:3, :3].copy()

    def update(self, T_meas: np.ndarray) -> np.ndarray:
        m, R = T_meas[:3, 3], T_meas[:3, :3]
        self.n += 1
        if self.m is None or self.R is None:
            self.m, self.R = m.copy(), R.copy()
        else:
            self.m = (1 - self.f) * self.m + self.f * m                                  # eq. 4.18
            # slerp(Q_hat, Q, f) = Q_hat exp(f log(Q_hat^-1 Q)), the short way round   # eq. 4.19
            step = _log_so3((self.R.T @ R)[None])[0]
            self.R = _project_so3(self.R @ _exp_so3(self.f * step))   # re-orthonormalised
        return self.T

    @property
    def T(self) -> np.ndarray:
        return make_T(self.R, self.m)                                               # eq. 4.20


STATUS_NONE, STATUS_CALIBRATING, STATUS_ALIGNED = 0, 1, 2   # as hhr.alignment2_t.STATUS_*


@dataclasses.dataclass
class AlignerParams:
    n_samples: int = 500
    holdoff_m: float = 0.005
    filter_f: float = 0.01
    pos_sigma_m: float = 0.001
    rot_sigma_rad: float = 0.002
    loss: str = "soft_l1"
    f_scale: float = 3.0
    max_offset_s: float = 0.2
    max_gap_s: float = 0.05
    min_rot_spread_rad: float = 0.01
    buffer_s: float = 5.0           # mocap history kept while tracking
    collect_window_s: float = 120.0  # while collecting, forget poses older than this (a user who
    #                                  stood still for minutes starts a fresh walk)
    # a marker offset (and time offset) known from an earlier calibration: skip the walk
    known_marker_pos: tuple[float, float, float] | None = None
    known_marker_quat: tuple[float, float, float, float] | None = None
    known_time_offset_s: float = 0.0


class OnlineAligner:
    """The streaming alignment: collect pairs, calibrate once, then track the world offset.

    Feed ``add_mocap`` / ``add_vo`` with each pose in arrival order (times in
    s; mocap in bus time, headset in its own stamp). ``add_vo`` returns a list
    of events (``("calibrated", Calibration)``, ``("failed", message)``,
    ``("updated", (t_bus_s, T_world_hat))`` with the bus time of the headset
    pose it came from). No LCM here; ``hhr.ar.process`` wraps it.
    """

    def __init__(self, p: AlignerParams):
        self.p = p
        self.status = STATUS_CALIBRATING
        self.calibration: Calibration | None = None
        self.T_marker: np.ndarray | None = None
        self.time_offset_s = 0.0
        self.filter = WorldOffsetFilter(p.filter_f)
        self.counters = {"pairs_collected": 0, "calibrations": 0, "calib_failed": 0,
                         "online_updates": 0, "vo_no_mocap": 0}
        self.last_error = ""
        self._mc_t: list[float] = []
        self._mc_pos: list[np.ndarray] = []
        self._mc_q: list[np.ndarray] = []
        self._vo_t: list[float] = []
        self._vo_pos: list[np.ndarray] = []
        self._vo_q: list[np.ndarray] = []
        self._n_kept = 0
        self._kept_t: list[float] = []
        self._last_kept = None
        self._pending: deque = deque()
        if p.known_marker_pos is not None and p.known_marker_quat is not None:
            self.T_marker = pose_to_matrix(p.known_marker_pos, p.known_marker_quat)
            self.time_offset_s = p.known_time_offset_s
            self.status = STATUS_NONE                   # aligned after the first matched pair

    @property
    def n_collected(self) -> int:
        return self._n_kept

    def add_mocap(self, t_s: float, pos, quat) -> list:
        if self._mc_t and t_s <= self._mc_t[-1]:
            return []
        self._mc_t.append(t_s)
        self._mc_pos.append(np.asarray(pos, float))
        self._mc_q.append(np.asarray(quat, float))
        if self.T_marker is not None:
            # online: keep a short buffer
            while len(self._mc_t) > 2 and self._mc_t[0] < t_s - self.p.buffer_s:
                self._mc_t.pop(0); self._mc_pos.pop(0); self._mc_q.pop(0)
            return self._drain_pending(self.T_marker)
        return self._maybe_calibrate()

    def add_vo(self, t_s: float, pos, quat) -> list:
        pos = np.asarray(pos, float)
        quat = np.asarray(quat, float)
        if self.T_marker is not None:
            self._pending.append((t_s, pos, quat))
            while self._pending[0][0] < t_s - self.p.buffer_s:   # mocap stopped: do not pile up
                self._pending.popleft()
                self.counters["vo_no_mocap"] += 1
            return self._drain_pending(self.T_marker)
        if self._vo_t and t_s <= self._vo_t[-1]:
            return []
        if self._vo_t and t_s - self._vo_t[0] > self.p.collect_window_s:
            self._forget_before(t_s - self.p.collect_window_s)
        self._vo_t.append(t_s)
        self._vo_pos.append(pos)
        self._vo_q.append(quat)
        if self._last_kept is None or np.sum((pos - self._last_kept) ** 2) >= self.p.holdoff_m ** 2:
            self._last_kept = pos
            self._kept_t.append(t_s)
            self._n_kept += 1
            self.counters["pairs_collected"] = self._n_kept
        return self._maybe_calibrate()

    def _forget_before(self, t0: float):
        i = bisect.bisect_left(self._vo_t, t0)
        del self._vo_t[:i], self._vo_pos[:i], self._vo_q[:i]
        k = bisect.bisect_left(self._kept_t, t0)
        del self._kept_t[:k]
        self._n_kept = len(self._kept_t)
        j = max(0, min(bisect.bisect_left(self._mc_t, t0 - self.p.max_offset_s - 1.0), len(self._mc_t) - 2))
        del self._mc_t[:j], self._mc_pos[:j], self._mc_q[:j]

    def _maybe_calibrate(self) -> list:
        if self._n_kept < self.p.n_samples or not self._mc_t:
            return []
        # a pair is usable once mocap covers its instant for every offset in the search range
        lo = self._mc_t[0] + self.p.max_offset_s
        hi = self._mc_t[-1] - self.p.max_offset_s
        usable = bisect.bisect_right(self._kept_t, hi) - bisect.bisect_left(self._kept_t, lo)
        if usable < self.p.n_samples:
            return []
        vo = PoseSeries(np.array(self._vo_t), np.array(self._vo_pos), np.array(self._vo_q))
        mc = PoseSeries(np.array(self._mc_t), np.array(self._mc_pos), np.array(self._mc_q))
        p = self.p
        try:
            cal = calibrate(vo, mc, n_samples=p.n_samples, holdoff_m=p.holdoff_m,
                            pos_sigma_m=p.pos_sigma_m, rot_sigma_rad=p.rot_sigma_rad, loss=p.loss,
                            f_scale=p.f_scale, max_offset_s=p.max_offset_s, max_gap_s=p.max_gap_s,
                            min_rot_spread_rad=p.min_rot_spread_rad)
        except AlignmentError as e:
            self.counters["calib_failed"] += 1
            self.last_error = f"calibration failed, collecting again: {e}"
            self._vo_t.clear(); self._vo_pos.clear(); self._vo_q.clear()
            keep = max(0, len(self._mc_t) - 2)
            del self._mc_t[:keep], self._mc_pos[:keep], self._mc_q[:keep]
            self._n_kept, self._last_kept = 0, None
            self._kept_t.clear()
            return [("failed", self.last_error)]
        self.counters["calibrations"] += 1
        self.calibration = cal
        self.T_marker = cal.T_marker
        self.time_offset_s = cal.time_offset_s
        self.filter.reset(cal.T_world)
        self.status = STATUS_ALIGNED
        self.last_error = ""
        # replay the headset poses after the calibration window through the online filter
        for t, ps, q in zip(self._vo_t, self._vo_pos, self._vo_q):
            if t > cal.t_last_s:
                self._pending.append((t, ps, q))
        self._vo_t.clear(); self._vo_pos.clear(); self._vo_q.clear()
        self._kept_t.clear()
        return [("calibrated", cal)] + self._drain_pending(cal.T_marker)

    def _drain_pending(self, T_marker: np.ndarray) -> list:
        """The pending headset poses through the online filter (aligned: ``T_marker`` is known)."""
        events = []
        while self._pending:
            t_h, pos, quat = self._pending[0]
            t_m = t_h - self.time_offset_s
            if not self._mc_t or self._mc_t[-1] < t_m:
                break                                   # mocap for that instant not here yet
            self._pending.popleft()
            i = bisect.bisect_right(self._mc_t, t_m) - 1
            if i < 0 or i + 1 >= len(self._mc_t) or self._mc_t[i + 1] - self._mc_t[i] > self.p.max_gap_s:
                if not (i >= 0 and self._mc_t[i] == t_m):
                    self.counters["vo_no_mocap"] += 1
                    continue
            if i + 1 < len(self._mc_t):
                t0, t1 = self._mc_t[i], self._mc_t[i + 1]
                u = (t_m - t0) / (t1 - t0)
                p_r = self._mc_pos[i] + u * (self._mc_pos[i + 1] - self._mc_pos[i])
                R0, R1 = quat_to_matrix(np.array([self._mc_q[i], self._mc_q[i + 1]]))
                R_r = R0 @ _exp_so3(u * _log_so3((R0.T @ R1)[None])[0])
            else:
                p_r = self._mc_pos[i]
                R_r = quat_to_matrix(self._mc_q[i])
            P_h = make_T(quat_to_matrix(quat), pos)
            T_meas = world_offset(P_h, make_T(R_r, p_r), T_marker)
            T_hat = self.filter.update(T_meas)
            self.status = STATUS_ALIGNED
            self.counters["online_updates"] += 1
            events.append(("updated", (t_m, T_hat)))
        return events

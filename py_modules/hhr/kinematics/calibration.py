"""Finding a meaningful robot frame from motion-capture markers.

Transforms are 4x4 homogeneous matrices named by their frames:
``T_a_b`` maps coordinates in frame b to frame a (``p_a = T_a_b @ p_b``), so
compositions read left to right: ``T_world_nozzle = T_world_con @ T_con_nozzle``.
(The thesis writes eq. 3.7 / 4.8 as ``T_hhr = T_c T_con``; with column vectors
the constellation pose must come first, which is what is done here.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hhr.rotation import _vec3


@dataclass
class CalibrationResult:
    T_con_frame: np.ndarray   # (4, 4) the meaningful frame in constellation coordinates
    rms_m: float              # rms residual of the fit, m
    stroke_m: float | None = None  # measured end-to-end travel (marker method with top/bottom), m


def nozzle_frame_from_markers(p_x1, p_x2, nozzle_world, T_world_con, gantry_m=None) -> CalibrationResult:
    """The single-axis robot's nozzle frame (thesis ch. 3.2.3.1, eq. 3.1-3.7).

    p_x1, p_x2: (3,) the two markers on the fore-aft rod, constellation frame
        (from the mocap's constellation definition); X = p_x2 - p_x1 (eq. 3.1).
    nozzle_world: (N, 3) a loose marker held at the nozzle, world frame, at N >= 2
        gantry positions (the thesis uses N = 2: bottom and top of the stroke).
    T_world_con: (N, 4, 4) the constellation pose at each of those measurements.
    gantry_m: (N,) the commanded gantry positions; default: the first half of the
        samples at the bottom, the rest at the top, centred on zero.

    Eq. 3.2 takes each nozzle point into the constellation frame; Z is the
    gantry direction and P_c the nozzle at the stroke centre. With N = 2 this is
    eq. 3.3/3.4 exactly; with more samples (or repeats) Z and P_c come from a
    least-squares line fit p_i = P_c + s_i * v, Z = v / |v|, which averages the
    marker noise. Y = Z x X (eq. 3.5), normalised, and X is then re-orthogonalised
    (X <- Y x Z) so the frame is a rotation even if the rod is not exactly
    perpendicular to the gantry; Z, the axis the robot moves along, is kept exact.
    """
    p1, p2 = _vec3(p_x1, "p_x1"), _vec3(p_x2, "p_x2")
    G = np.asarray(nozzle_world, dtype=float)
    T = np.asarray(T_world_con, dtype=float)
    if G.ndim != 2 or G.shape[1] != 3 or G.shape[0] < 2:
        raise ValueError(f"nozzle_world must be (N >= 2, 3), got shape {G.shape}")
    if T.shape != (G.shape[0], 4, 4):
        raise ValueError(f"T_world_con must be ({G.shape[0]}, 4, 4), got shape {T.shape}")
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(T))):
        raise ValueError("measurements contain non-finite values")
    # eq. 3.2: P = T_con^-1 G
    P = np.array([np.linalg.solve(Ti, np.append(g, 1.0))[:3] for Ti, g in zip(T, G)])
    n = len(P)
    if gantry_m is None:
        s = np.where(np.arange(n) < n // 2, -1.0, 1.0)  # bottom half, top half, unit spacing
        have_s = False
    else:
        s = np.asarray(gantry_m, dtype=float)
        if s.shape != (n,) or not np.all(np.isfinite(s)):
            raise ValueError(f"gantry_m must be {n} finite numbers")
        have_s = True
    if np.ptp(s) <= 0:
        raise ValueError("need nozzle measurements at two or more different gantry positions")
    # least squares p_i = c + s_i v  (eq. 3.3/3.4 when there are two samples)
    A = np.column_stack([np.ones(n), s])
    coef, *_ = np.linalg.lstsq(A, P, rcond=None)
    c, v = coef[0], coef[1]
    resid = P - A @ coef
    Z = v / np.linalg.norm(v)
    X = p2 - p1
    if np.linalg.norm(np.cross(Z, X)) < 1e-6 * np.linalg.norm(X):
        raise ValueError("the fore-aft rod is parallel to the gantry: cannot define X")
    Y = np.cross(Z, X)
    Y /= np.linalg.norm(Y)
    X = np.cross(Y, Z)
    Tc = np.eye(4)
    Tc[:3, 0], Tc[:3, 1], Tc[:3, 2], Tc[:3, 3] = X, Y, Z, c  # eq. 3.6
    # s = 0 is the stroke centre (the gantry's own convention, or midway between bottom and top)
    stroke = float(np.linalg.norm(v) * np.ptp(s))
    if have_s and abs(np.linalg.norm(v) - 1.0) > 0.05:
        raise ValueError(f"the nozzle moved {np.linalg.norm(v):.3f} m per commanded m: check gantry_m units")
    return CalibrationResult(T_con_frame=Tc, rms_m=float(np.sqrt(np.mean(np.sum(resid ** 2, axis=1)))),
                             stroke_m=stroke)


def svd_alignment(points_a, points_b) -> tuple[np.ndarray, float]:
    """The SVD method (thesis ch. 4.2, after Arun et al. / Ho 2013).

    points_a: (N, 3) markers in the arbitrary (constellation) frame a.
    points_b: (N, 3) the same markers, same order, in the meaningful frame b.
    Returns (T_b_a, rms_m): the rigid transform with b ~= R a + t (eq. 4.7)
    minimising the squared error, and its rms residual.

    With H = sum (a_i - C_a)(b_i - C_b)^T = U S V^T the rotation is
    R = V diag(1, 1, d) U^T, d = sign det(V U^T). (The thesis prints R = U V^T,
    which is the transpose for this H, and has no reflection guard; a planar or
    noisy marker set can otherwise give a mirror image.)
    """
    a = np.asarray(points_a, dtype=float)
    b = np.asarray(points_b, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"point sets must both be (N, 3), got {a.shape} and {b.shape}")
    if a.shape[0] < 3:
        raise ValueError(f"need at least 3 corresponding markers, got {a.shape[0]}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("marker positions contain non-finite values")
    ca, cb = a.mean(axis=0), b.mean(axis=0)  # eq. 4.1, 4.2
    H = (a - ca).T @ (b - cb)                # eq. 4.3
    U, S, Vt = np.linalg.svd(H)              # eq. 4.4
    if S[1] < 1e-9 * max(S[0], 1e-300):
        raise ValueError("markers are collinear: the rotation about their line is undetermined")
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T  # eq. 4.5, reflection-safe
    t = cb - R @ ca                          # eq. 4.6
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    resid = b - (a @ R.T + t)
    return T, float(np.sqrt(np.mean(np.sum(resid ** 2, axis=1))))

"""The spray: rays with a symmetric Gaussian angular distribution, paint on faces.

Units. Paint density is *relative*: 1.0 is the density a target cell needs
(``Target.required``), so the nozzle's flow is in dose·m²/s (the paint that
would bring that many m² to one full dose each second).

Nozzle frame ``R_world_nozzle`` (3x3): column 0 the spray axis, column 1 the
gantry direction, column 2 completes a right-handed frame (the sweep
direction). A spray ray's direction is ``R @ normalise([1, u, w])`` with u, w
independent N(0, sigma²): a symmetric Gaussian cross-section at unit distance
along the axis (for small sigma the same as a Gaussian in angle, Prévost et
al.). Rays carry equal shares of the emitted paint; because rays spread out,
the paint per area on a surface falls with distance squared (and with the
obliqueness cos φ) without any extra factor — ``expected_density`` writes that
out and the tests check it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .mesh import Target


@dataclasses.dataclass
class Nozzle:
    sigma_rad: float = 0.08     # std of the spray cross-section at unit distance (≈ 4.6°; 8 mm at 10 cm)
    flow: float = 1.0e-3        # dose·m²/s: one pass at 0.15 m/s, 0.1 m away leaves ≈ 0.33 dose on its centre line (an airbrush builds up)

    def validate(self):
        if not 0 < self.sigma_rad < 0.5:
            raise ValueError(f"sigma_rad must be in (0, 0.5) rad, got {self.sigma_rad}")
        if not self.flow > 0:
            raise ValueError(f"flow must be > 0, got {self.flow}")


def spray_directions(R_world_nozzle: np.ndarray, n: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """(n,3) unit directions in world of n spray rays."""
    uw = rng.standard_normal((n, 2)) * sigma
    local = np.column_stack([np.ones(n), uw])
    local /= np.linalg.norm(local, axis=1, keepdims=True)
    return local @ np.asarray(R_world_nozzle).T


def deposit_rays(caster, target: Target, pos: np.ndarray, R_world_nozzle: np.ndarray, amount: float,
                 n_rays: int, sigma: float, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Cast ``n_rays`` rays carrying ``amount`` (dose·m²) between them from ``pos``.

    Returns (density increment per face (F,), amount missed). Several rays on one
    face all accumulate (np.bincount). Conservation: (incr·areas).sum() + missed == amount.
    """
    dirs = spray_directions(R_world_nozzle, n_rays, sigma, rng)
    face, _ = caster.cast(np.broadcast_to(pos, dirs.shape), dirs)
    hit = face >= 0
    share = amount / n_rays
    landed = np.bincount(face[hit], minlength=target.n_cells) * share
    return landed / target.areas, share * float(np.count_nonzero(~hit))


def expected_density(centroids: np.ndarray, normals: np.ndarray, pos: np.ndarray, R_world_nozzle: np.ndarray,
                     sigma: float, visible: np.ndarray | None = None) -> np.ndarray:
    """Density each face receives per unit of emitted paint (1/m²): the ray model's
    expectation, without rays.

    A face at distance ρ seen in direction r̂ = (1, u, w)/|(1, u, w)| (nozzle frame)
    subtends dΩ = A cos φ / ρ², i.e. du dw = dΩ (1+u²+w²)^{3/2} of the (u, w)
    Gaussian; so density = N(u)N(w) (1+u²+w²)^{3/2} cos φ / ρ². Faces behind the
    nozzle, facing away or not ``visible`` receive nothing. ``pos`` (3,) gives (F,);
    (n,3) gives (n,F), one row per nozzle position.
    """
    pos = np.asarray(pos, float)
    r = centroids - pos[..., None, :]               # (..., F, 3) for pos (..., 3)
    local = r @ np.asarray(R_world_nozzle)          # depth c, lateral a, b
    c = local[..., 0]
    ok = c > 1e-6
    cs = np.where(ok, c, 1.0)
    u, w = local[..., 1] / cs, local[..., 2] / cs
    rho2 = np.maximum(np.einsum("...j,...j->...", r, r), 1e-300)
    cosphi = -np.einsum("...j,...j->...", r, normals) / np.sqrt(rho2)
    q2 = u * u + w * w
    # exponent capped at 500: the result is ~0 either way, and float64 denormals are slow
    pdf = np.exp(-np.minimum(0.5 * q2 / sigma**2, 500.0)) / (2 * np.pi * sigma**2)
    dens = np.where(ok & (cosphi > 0), pdf * (1 + q2) ** 1.5 * cosphi / rho2, 0.0)
    if visible is not None:
        dens = np.where(visible, dens, 0.0)
    return dens


def step_score(q: np.ndarray, h: np.ndarray, p: np.ndarray, punish: float) -> float:
    """Eq. 6.6–6.7 over cells, as paint volumes: q landing now, h already there, p required.

    The part of q that fills remaining need scores +1 per unit, the rest -punish per unit.
    (The thesis scores an overdosing cell (q+h-p)·P, which also re-punishes paint that was
    already excess and credits nothing for the part that did fill the need; this is the
    same rule without those two effects.)
    """
    useful = np.minimum(q, np.maximum(p - h, 0.0))
    return float(useful.sum() - punish * (q - useful).sum())


def task_score(paint: np.ndarray, required: np.ndarray, areas: np.ndarray, punish: float) -> float:
    """The task's score (m² of dose): correctly placed paint minus punish x excess."""
    good = np.minimum(paint, required)
    return float(((good - punish * (paint - good)) * areas).sum())


def metrics(paint: np.ndarray, target: Target, punish: float) -> dict:
    """coverage, mse, overspray, score as in paint_state_t (ch. 7.3.2.3 for the MSE)."""
    req = target.required
    inside = req > 0
    coverage = float(np.mean(paint[inside] >= 0.9 * req[inside])) if inside.any() else 0.0
    if inside.any():
        lo = target.centroids[inside].min(axis=0) - 1e-9
        hi = target.centroids[inside].max(axis=0) + 1e-9
        box = np.all((target.centroids >= lo) & (target.centroids <= hi), axis=1)
        mse = float(np.mean((paint[box] - req[box]) ** 2))
    else:
        mse = float(np.mean(paint ** 2))
    vol = paint * target.areas
    total = float(vol.sum())
    overspray = float(vol[~inside].sum() / total) if total > 0 else 0.0
    return {"coverage": coverage, "mse": mse, "overspray": overspray,
            "score": task_score(paint, req, target.areas, punish)}

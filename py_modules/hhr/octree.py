"""Loads the C++ octree (``c_modules/octree``) and gives brute-force references.

A leaf module: the drawing planner's line store (``hhr.drawing.store``) and the
viewer's live heatmap (``hhr.viewer.heatmap``) both query it.

The extension ``hhr_octree_ext`` is built by the top-level CMake into
``build/python/``; ``hhr.extensions`` finds it.

``Octree(lo, hi, capacity, leaf_size=8, max_depth=20)`` methods:
``insert(id, p)``, ``insert_many(ids, pts)``, ``remove(id)``, ``id in tree``,
``len(tree)``, ``position(id)``, ``knn(x, y, z, k)``,
``knn_weighted(anchors, weights, k, within_center=None, within_radius=inf,
nearest=None, nearest_weight=0)``,
``radius(x, y, z, r)``, ``check()``, ``stats()``. Errors are ``ValueError``.
"""
from __future__ import annotations

import numpy as np

from hhr import extensions

_ext = extensions.load("hhr_octree_ext", "hhr.octree: the C++ octree extension")
Octree = _ext.Octree


def weighted_keys(points: np.ndarray, anchors: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """sum_i weights[i] * |points - anchors[i]| for points (n, 3): the metric of eq. 8.1/8.2, (n,)."""
    d = np.linalg.norm(points[:, None, :] - np.asarray(anchors)[None, :, :], axis=2)
    return d @ np.asarray(weights, dtype=float)


def brute_knn(points: np.ndarray, ids: np.ndarray, anchors, weights, k: int,
              within_center=None, within_radius=np.inf, nearest=None, nearest_weight=0.0):
    """Reference k-NN by exhaustive search: (ids, keys), smallest key first."""
    anchors = np.asarray(anchors, dtype=float).reshape(-1, 3)
    keys = weighted_keys(points, anchors, np.atleast_1d(weights)) if len(anchors) else np.zeros(len(points))
    if nearest is not None:
        d = np.linalg.norm(points[:, None, :] - np.asarray(nearest)[None, :, :], axis=2)
        keys = keys + nearest_weight * d.min(axis=1)
    mask = np.ones(len(points), bool)
    if within_center is not None:
        mask = np.linalg.norm(points - within_center, axis=1) <= within_radius
    idx = np.flatnonzero(mask)
    order = idx[np.argsort(keys[idx], kind="stable")][:k]
    return ids[order], keys[order]


def brute_radius(points: np.ndarray, ids: np.ndarray, c, r: float) -> np.ndarray:
    """Reference radius query: ids with |p - c| <= r, sorted."""
    d2 = np.sum((points - np.asarray(c)) ** 2, axis=1)
    return np.sort(ids[d2 <= r * r])


__all__ = ["Octree", "brute_knn", "brute_radius", "weighted_keys"]

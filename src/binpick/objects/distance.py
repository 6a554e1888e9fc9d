"""Distance from points to a part's surface, in the object frame: analytic where the shape allows."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from binpick.objects.model import PartModel

__all__ = ["surface_distance"]


def surface_distance(model: PartModel, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance (mm, positive outside) of ``(N, 3)`` object-frame points to the part's surface.

    Exact for the torus and the sphere; a mesh query (trimesh) for every other part.
    """
    p = np.asarray(points, dtype=np.float64)
    if model.name == "torus":
        big_r, small_r = model.params["major_radius"], model.params["minor_radius"]
        return np.hypot(np.hypot(p[:, 0], p[:, 1]) - big_r, p[:, 2]) - small_r
    if model.name == "sphere":
        return np.linalg.norm(p, axis=1) - model.params["radius"]
    if model.name == "cylinder":
        r, h = model.params["radius"], model.params["height"] / 2
        d = np.stack([np.hypot(p[:, 0], p[:, 1]) - r, np.abs(p[:, 2]) - h], axis=1)
        outside = np.linalg.norm(np.clip(d, 0, None), axis=1)
        return outside + np.minimum(d.max(axis=1), 0)
    if model.name == "box":
        d = np.abs(p) - np.asarray(model.params["extents"]) / 2
        return np.linalg.norm(np.clip(d, 0, None), axis=1) + np.minimum(d.max(axis=1), 0)
    return -np.asarray(model.mesh.nearest.signed_distance(p))  # trimesh: positive inside

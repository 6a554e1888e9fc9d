"""Whether the measured surface holds the part where a grasp would close on it.

The legal grasp configurations are placed with the part's model (:func:`binpick.grasp.locate`): a grasp's
closing line runs through the model's material. If the model is placed wrong, the line runs through air
and the fingers close on nothing. The elevation map tells: every point of the closing segment that lies
inside the part must lie under the measured surface, on both sides of the grasp point.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from binpick.grasp.configurations import Configurations
from binpick.prism.maps import ElevationMap

__all__ = ["closing_support"]


def closing_support(
    configs: Configurations,
    elevation: ElevationMap,
    *,
    reach: float = 0.8,
    samples: int = 9,
    tol: float = 2.0,
) -> NDArray[np.float64]:
    """Share of the closing segment under the measured surface, on its worse side of the grasp point.

    Points are taken on the segment between the two contacts, from ``-reach`` to ``reach`` of the half
    opening about the grasp point (the contacts themselves sit on the part's edge, where stereo blurs).
    A point is held when the elevation map's height over it is at least its own height less ``tol``: the
    measured surface lies above it, so the part (or something on it) is there. Unknown cells hold
    nothing. Each side of the grasp point is scored alone and the smaller share returned, so a line that
    leaves the part on one side does not pass on the other side's strength.

    Parameters
    ----------
    configs : Configurations
        M configurations, world frame, mm.
    elevation : ElevationMap
        Measured world heights (NaN unknown), mm.
    reach : float
        Part of the half opening sampled each side, in (0, 1].
    samples : int
        Points along the segment (odd: the grasp point is one of them and counts on neither side).
    tol : float
        mm below the measured surface that still counts as under it (stereo's noise).

    Returns
    -------
    (M,) float64 ndarray
        In [0, 1]; 1 when the whole segment lies under the measured surface.
    """
    m = len(configs)
    if m == 0:
        return np.zeros(0)
    f = np.linspace(-reach, reach, samples)
    half = configs.opening / 2
    pts = configs.position[:, None, :] + (f[None, :] * half[:, None])[..., None] * configs.closing[:, None, :]
    grid = elevation.grid
    ny, nx = grid.shape
    j = np.rint((pts[..., 0] - elevation.origin[0]) / elevation.step).astype(np.int64)
    i = np.rint((pts[..., 1] - elevation.origin[1]) / elevation.step).astype(np.int64)
    inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
    h = np.full(pts.shape[:2], np.nan)
    h[inside] = grid[i[inside], j[inside]]
    held = np.isfinite(h) & (h >= pts[..., 2] - tol)
    neg, pos = f < 0, f > 0
    return np.minimum(held[:, neg].mean(axis=1), held[:, pos].mean(axis=1))

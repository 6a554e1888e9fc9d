"""The distance grid's lookup: each point's signed distance to the surface from the nearest voxel
centre's distance and gradient (a first-order expansion), and that gradient.
:func:`grid_query_numpy` is the reference; :func:`grid_query` the numba kernel with the same signature
(a test checks they agree)."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["grid_query", "grid_query_numpy"]


def grid_query_numpy(
    origin: NDArray[np.float64], spacing: float, distance: NDArray[np.float32], direction: NDArray[np.float32],
    points: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Reference implementation.

    Parameters
    ----------
    origin : (3,) ndarray
        Centre of voxel ``(0, 0, 0)``.
    spacing : float
    distance : (I, J, K) ndarray
        Signed distance at the voxel centres.
    direction : (I, J, K, 3) ndarray
        Its unit gradient there.
    points : (N, 3) ndarray

    Returns
    -------
    d, n : (N,) and (N, 3) ndarray
        Signed distances (NaN off the grid) and the nearest voxel's gradient (zero off the grid).
    """
    idx = np.rint((points - origin) / spacing).astype(np.int64)
    shape = np.asarray(distance.shape)
    inside = np.all((idx >= 0) & (idx < shape), axis=1)
    flat = np.ravel_multi_index(tuple(np.where(inside[:, None], idx, 0).T), distance.shape)
    n = direction.reshape(-1, 3)[flat].astype(np.float64)
    d = distance.ravel()[flat] + np.sum(n * (points - (origin + idx * spacing)), axis=1)
    d[~inside] = np.nan
    n[~inside] = 0.0
    return d, n


@numba.njit(cache=True)
def grid_query(
    origin: NDArray[np.float64], spacing: float, distance: NDArray[np.float32], direction: NDArray[np.float32],
    points: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    """As :func:`grid_query_numpy`."""
    ni, nj, nk = distance.shape
    m = points.shape[0]
    d = np.empty(m)
    n = np.zeros((m, 3))
    c = np.empty(3)
    ijk = np.empty(3, dtype=np.int64)
    for p in range(m):
        for a in range(3):
            ijk[a] = np.int64(np.rint((points[p, a] - origin[a]) / spacing))
            c[a] = origin[a] + ijk[a] * spacing
        if ijk[0] < 0 or ijk[0] >= ni or ijk[1] < 0 or ijk[1] >= nj or ijk[2] < 0 or ijk[2] >= nk:
            d[p] = np.nan
            continue
        i, j, k = ijk[0], ijk[1], ijk[2]
        s = np.float64(distance[i, j, k])
        for a in range(3):
            g = np.float64(direction[i, j, k, a])
            n[p, a] = g
            s += g * (points[p, a] - c[a])
        d[p] = s
    return d, n

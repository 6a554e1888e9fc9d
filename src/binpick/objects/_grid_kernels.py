"""The distance grid's lookup: each point's signed distance to the surface and its gradient, interpolated
trilinearly between the eight voxel centres about it.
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
        Trilinear signed distances (NaN off the grid) and the trilinear gradient made unit (zero off the
        grid). Both are continuous across the voxels, so an ICP on them has no steps to stop on.
    """
    f = (points - origin) / spacing
    i0 = np.floor(f).astype(np.int64)
    w = f - i0
    inside = np.all((i0 >= 0) & (i0 < np.asarray(distance.shape) - 1), axis=1)
    i0[~inside] = 0
    d = np.zeros(len(points))
    n = np.zeros((len(points), 3))
    for corner in range(8):
        c = np.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
        wt = np.prod(np.where(c, w, 1 - w), axis=1)
        i, j, k = (i0 + c).T
        d += wt * distance[i, j, k]
        n += wt[:, None] * direction[i, j, k]
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-12)[:, None]
    d[~inside] = np.nan
    n[~inside] = 0.0
    return d, n


@numba.njit(cache=True, nogil=True, parallel=True)
def grid_query(
    origin: NDArray[np.float64], spacing: float, distance: NDArray[np.float32], direction: NDArray[np.float32],
    points: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    """As :func:`grid_query_numpy`; the points are shared among the cores (each point's lookup is its own,
    so the result does not depend on how)."""
    ni, nj, nk = distance.shape
    m = points.shape[0]
    d = np.empty(m)
    n = np.zeros((m, 3))
    for p in numba.prange(m):
        fi = (points[p, 0] - origin[0]) / spacing
        fj = (points[p, 1] - origin[1]) / spacing
        fk = (points[p, 2] - origin[2]) / spacing
        li, lj, lk = np.floor(fi), np.floor(fj), np.floor(fk)
        if not (np.isfinite(li) and np.isfinite(lj) and np.isfinite(lk)):
            d[p] = np.nan
            continue
        i0, j0, k0 = np.int64(li), np.int64(lj), np.int64(lk)
        if i0 < 0 or i0 >= ni - 1 or j0 < 0 or j0 >= nj - 1 or k0 < 0 or k0 >= nk - 1:
            d[p] = np.nan
            continue
        wi, wj, wk = fi - li, fj - lj, fk - lk
        s = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for corner in range(8):
            ci, cj, ck = (corner >> 2) & 1, (corner >> 1) & 1, corner & 1
            wt = (wi if ci else 1 - wi) * (wj if cj else 1 - wj) * (wk if ck else 1 - wk)
            i, j, k = i0 + ci, j0 + cj, k0 + ck
            s += wt * distance[i, j, k]
            gx += wt * direction[i, j, k, 0]
            gy += wt * direction[i, j, k, 1]
            gz += wt * direction[i, j, k, 2]
        norm = max(np.sqrt(gx * gx + gy * gy + gz * gz), 1e-12)
        d[p] = s
        n[p, 0], n[p, 1], n[p, 2] = gx / norm, gy / norm, gz / norm
    return d, n

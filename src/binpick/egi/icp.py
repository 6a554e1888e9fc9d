"""Point-to-plane ICP of measured points on a part's distance grid, from many starting poses at once.

Every start is its own ICP; they are stacked so that each step is one grid lookup and one batched 6 × 6
solve for all of them, not a Python loop over starts.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from binpick.objects.distance_grid import DistanceGrid

__all__ = ["icp", "shift_to_surface"]


def _query(grid: DistanceGrid, obs: NDArray, rs: NDArray, ts: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """The observed points in each start's object frame ``(K, N, 3)``, their signed distances ``(K, N)``
    and the outward normals of their nearest surface points ``(K, N, 3)``."""
    q = (obs[None] - ts[:, None]) @ rs
    d, n = grid.query(q.reshape(-1, 3))
    return q, d.reshape(q.shape[:2]), n.reshape(q.shape)


def _median_of_numbers(x: NDArray, count: NDArray) -> NDArray:
    """Median along axis 1 of ``(K, N, 3)`` ``x`` over the ``count[k]`` numbers of each row (the rest NaN),
    as numpy.nanmedian gives it, without its Python loop over rows."""
    srt = np.sort(x, axis=1)  # NaN sorts last
    lo = ((count - 1) // 2)[:, None, None]
    hi = (count // 2)[:, None, None]
    return (np.take_along_axis(srt, lo, axis=1)[:, 0] + np.take_along_axis(srt, hi, axis=1)[:, 0]) / 2


def shift_to_surface(
    obs: NDArray[np.float64], rs: NDArray[np.float64], ts: NDArray[np.float64], grid: DistanceGrid, *,
    steps: int = 5, reach: float = 15.0,
) -> NDArray[np.float64]:
    """Each start's translation moved by the median offset of the observed points from their nearest
    surface points, a few times: point-to-point pairs pull along flat faces too, where point-to-plane
    pairs let the part slide.

    Parameters
    ----------
    obs : (N, 3) ndarray
        Measured points, camera frame, mm.
    rs, ts : (K, 3, 3) and (K, 3) ndarray
        Object-to-camera rotations and translations of the starts.
    grid : DistanceGrid
    steps : int
    reach : float
        Points further than this (mm) from the surface are left out.

    Returns
    -------
    (K, 3) ndarray
        The translations.
    """
    ts = np.array(ts, dtype=np.float64)
    active = np.ones(len(ts), dtype=bool)
    for _ in range(steps):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        _, d, n = _query(grid, obs, rs[idx], ts[idx])
        near = np.abs(d) <= reach  # NaN (off the grid) is not
        enough = near.sum(axis=1) >= 20
        off = np.where(near[..., None], d[..., None] * n, np.nan)[enough]
        step_obj = _median_of_numbers(off, near.sum(axis=1)[enough])
        step = (rs[idx[enough]] @ step_obj[..., None])[..., 0]  # object to camera frame
        ts[idx[enough]] += step
        active[idx[~enough]] = False
        active[idx[enough][np.linalg.norm(step, axis=1) < 0.05]] = False
    return ts


def icp(
    obs: NDArray[np.float64], rs: NDArray[np.float64], ts: NDArray[np.float64], grid: DistanceGrid, *,
    iterations: int, trim: float, reach: float = 15.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Point-to-plane ICP of the observed points on the part's surface from each start.

    Each step keeps the ``trim`` share of a start's points nearest the surface (of those within
    ``reach`` mm) and solves for the small motion that brings them onto their nearest surface points'
    tangent planes. A start stops when fewer than 20 points are in reach, when its motion is below 1e-4
    rad and 1e-3 mm, or when a step made its fit worse (that step is undone: a plane sliding, a wrong
    match).

    Parameters
    ----------
    obs : (N, 3) ndarray
        Measured points, camera frame, mm.
    rs, ts : (K, 3, 3) and (K, 3) ndarray
        Object-to-camera rotations and translations of the starts.
    grid : DistanceGrid
    iterations, trim, reach
        Steps at most; share of the nearest points solved with; mm.

    Returns
    -------
    rotations, translations, rms : (K, 3, 3), (K, 3), (K,) ndarray
        The fitted poses and the root mean square distance of each start's kept points at its last
        accepted step (inf if it never had 20 points in reach).
    """
    rs = np.array(rs, dtype=np.float64)
    ts = np.array(ts, dtype=np.float64)
    k = len(rs)
    rms = np.full(k, np.inf)
    r_prev, t_prev = rs.copy(), ts.copy()
    active = np.ones(k, dtype=bool)
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        q, d, n = _query(grid, obs, rs[idx], ts[idx])
        a = np.where(np.abs(d) <= reach, np.abs(d), np.inf)  # NaN (off the grid) is out of reach
        m = np.isfinite(a).sum(axis=1)
        enough = m >= 20
        # each start's trim quantile of its points in reach, interpolated as numpy.quantile does
        srt = np.sort(a, axis=1)
        pos = trim * np.maximum(m - 1, 0)
        lo = np.floor(pos).astype(np.int64)
        hi = np.minimum(lo + 1, np.maximum(m - 1, 0))
        rows = np.arange(len(idx))
        s_lo, s_hi = srt[rows, lo], srt[rows, hi]
        with np.errstate(invalid="ignore"):
            thr = s_lo + (pos - lo) * np.where(np.isfinite(s_hi), s_hi - s_lo, 0.0)
        keep = (a <= thr[:, None]) & enough[:, None]
        w = keep.astype(np.float64)
        cnt = np.maximum(w.sum(axis=1), 1.0)
        res = np.where(keep, d, 0.0)
        err = np.sqrt(np.sum(res**2, axis=1) / cnt)
        worse = enough & (err > rms[idx])
        rs[idx[worse]], ts[idx[worse]] = r_prev[idx[worse]], t_prev[idx[worse]]
        go = enough & ~worse
        active[idx[~go]] = False
        if not go.any():
            break
        idx, q, n, w, res, cnt = idx[go], q[go], n[go], w[go], res[go], cnt[go]
        rms[idx] = err[go]
        jac = np.empty((*q.shape[:2], 6))
        # q × n by components, as numpy.cross computes it, without its axis shuffling
        jac[..., 0] = q[..., 1] * n[..., 2] - q[..., 2] * n[..., 1]
        jac[..., 1] = q[..., 2] * n[..., 0] - q[..., 0] * n[..., 2]
        jac[..., 2] = q[..., 0] * n[..., 1] - q[..., 1] * n[..., 0]
        jac[..., 3:] = n
        jac *= w[..., None]
        jac_t = np.transpose(jac, (0, 2, 1))
        lhs = jac_t @ jac + 1e-3 * cnt[:, None, None] * np.eye(6)
        x = np.linalg.solve(lhs, -(jac_t @ res[..., None]))[..., 0]
        rd = Rotation.from_rotvec(x[:, :3]).as_matrix()
        # object-frame update q' = Rd q + v of the observed points: the part turns the other way
        r_prev[idx], t_prev[idx] = rs[idx], ts[idx]
        r_new = rs[idx] @ np.transpose(rd, (0, 2, 1))
        ts[idx] = ts[idx] - (r_new @ x[:, 3:, None])[..., 0]
        rs[idx] = r_new
        done = (np.linalg.norm(x[:, :3], axis=1) < 1e-4) & (np.linalg.norm(x[:, 3:], axis=1) < 1e-3)
        active[idx[done]] = False
    return rs, ts, rms

"""The surface fit's free-space share: for a part turned once and placed at K translations, the share of
its camera-facing surface, as the image sees it, that stands where the camera saw something else: in
front of the measured surface, or on a pixel known not to show the part. :func:`free_space_numpy` is the
reference; :func:`free_space` the numba kernel with the same signature (a test checks they agree).

Each sample counts by its foreshortening (the cosine between its normal and its ray): a face seen edge
on covers a few pixels of the image however large it is, and a one-pixel error in the measured edge
there is not most of the part standing in free space.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["free_space", "free_space_numpy"]


def free_space_numpy(
    pc: NDArray[np.float64], nc: NDArray[np.float64], ts: NDArray[np.float64], intrinsics: NDArray[np.float64],
    distortion: NDArray[np.float64], depth: NDArray[np.float64], margin: float, seen: NDArray[np.float64],
    cos_max: float, apart: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """Reference implementation.

    Parameters
    ----------
    pc, nc : (M, 3) ndarray
        The turned part's samples and their normals, camera frame, about its origin.
    ts : (K, 3) ndarray
        Translations to place it at.
    intrinsics : (4,) ndarray
        ``fx, fy, cx, cy``.
    distortion : (5,) ndarray
        ``k1, k2, p1, p2, k3`` (OpenCV's).
    depth : (H, W) ndarray
        Measured camera-frame depth, NaN unknown.
    margin : float
        mm in front of ``depth`` that counts as free space.
    seen : (H, W, 3) or (0, 0, 3) ndarray
        Measured normals (NaN unknown), or none: a sample whose pixel shows its normal within the angle
        whose cosine is ``cos_max`` is not free space in front of ``depth``.
    cos_max : float
    apart : (H, W) or (0, 0) bool ndarray
        Pixels known not to show the part (a hole of its region), or none: a sample there is free space
        unless it stands more than ``margin`` behind ``depth`` (hidden by something in front).

    Returns
    -------
    (K,) ndarray
        Free samples over the facing samples on known pixels, each weighted by its foreshortening; 1
        where no sample faces the camera, 0 where none falls on a known pixel.
    """
    k = len(ts)
    p = (pc[None] + ts[:, None]).reshape(-1, 3)
    n = np.tile(nc, (k, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        along = -np.sum(n * p, axis=1) / np.sqrt(np.sum(p * p, axis=1))
    facing = along > 0
    p, n, weight = p[facing], n[facing], along[facing]
    fx, fy, cx, cy = intrinsics
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    k1, k2, p1, p2, k3 = distortion
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    with np.errstate(invalid="ignore"):
        u, v = np.rint(fx * xd + cx), np.rint(fy * yd + cy)
    h, w = depth.shape
    inside = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    ui, vi = np.where(inside, u, 0).astype(np.int64), np.where(inside, v, 0).astype(np.int64)
    z = np.where(inside, depth[vi, ui], np.nan)
    known = np.isfinite(z)
    ahead = known & (p[:, 2] < z - margin)
    if seen.shape[0] > 0:
        ahead &= ~(np.sum(seen[vi, ui] * n, axis=1) >= cos_max)
    if apart.shape[0] > 0:
        ahead |= known & apart[vi, ui] & (p[:, 2] <= z + margin)
    which = np.repeat(np.arange(k), len(pc))[facing]
    w_known = np.bincount(which[known], weights=weight[known], minlength=k)
    w_ahead = np.bincount(which[ahead], weights=weight[ahead], minlength=k)
    n_facing = np.bincount(which, minlength=k)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = w_ahead / w_known
    return np.where(n_facing == 0, 1.0, np.where(w_known == 0, 0.0, share))


@numba.njit(cache=True, nogil=True, parallel=True)
def free_space(
    pc: NDArray[np.float64], nc: NDArray[np.float64], ts: NDArray[np.float64], intrinsics: NDArray[np.float64],
    distortion: NDArray[np.float64], depth: NDArray[np.float64], margin: float, seen: NDArray[np.float64],
    cos_max: float, apart: NDArray[np.bool_],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """As :func:`free_space_numpy`; the translations are shared among the cores (each is summed by one, in
    the samples' order, so the result does not depend on how)."""
    fx, fy, cx, cy = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3]
    k1, k2, p1, p2, k3 = distortion[0], distortion[1], distortion[2], distortion[3], distortion[4]
    h, w = depth.shape
    use_seen = seen.shape[0] > 0
    use_apart = apart.shape[0] > 0
    out = np.empty(len(ts))
    for j in numba.prange(len(ts)):
        n_facing = 0
        w_known = 0.0
        w_ahead = 0.0
        for i in range(len(pc)):
            px, py, pz = pc[i, 0] + ts[j, 0], pc[i, 1] + ts[j, 1], pc[i, 2] + ts[j, 2]
            along = -(nc[i, 0] * px + nc[i, 1] * py + nc[i, 2] * pz) / np.sqrt(px * px + py * py + pz * pz)
            if not along > 0:
                continue
            n_facing += 1
            x, y = px / pz, py / pz
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            u, v = np.rint(fx * xd + cx), np.rint(fy * yd + cy)
            if not (np.isfinite(u) and np.isfinite(v)) or u < 0 or u >= w or v < 0 or v >= h:
                continue
            ui, vi = int(u), int(v)
            z = depth[vi, ui]
            if not np.isfinite(z):
                continue
            w_known += along
            ahead = False
            if pz < z - margin:
                ahead = True
                if use_seen:
                    dot = seen[vi, ui, 0] * nc[i, 0] + seen[vi, ui, 1] * nc[i, 1] + seen[vi, ui, 2] * nc[i, 2]
                    if dot >= cos_max:
                        ahead = False
            if not ahead and use_apart and apart[vi, ui] and pz <= z + margin:
                ahead = True
            if ahead:
                w_ahead += along
        if n_facing == 0:
            out[j] = 1.0
        elif w_known == 0:
            out[j] = 0.0
        else:
            out[j] = w_ahead / w_known
    return out

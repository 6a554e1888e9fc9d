"""Surface normals of the stereo surface, seen from another camera.

Photometric stereo gives no orientation where a light is shadowed; a part lying along a bin wall is in
the wall's shadow under one of the three lights. Stereo still sees it under the projected texture, and
the gradient of its measured surface is an orientation too — coarser than photometric stereo's, but
enough to find, segment and match the part. :func:`surface_normals` carries the stereo surface into the
photometric camera's image, where it can complete the needle map.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.prism.maps import ElevationMap

__all__ = ["surface_normals"]


def _smooth_points(points: NDArray[np.float32], sigma: float, min_support: float) -> NDArray[np.float32]:
    """NaN-aware Gaussian smoothing of a per-pixel point image (normalised convolution)."""
    known = np.isfinite(points).all(axis=-1)
    weight = known.astype(np.float32)
    blur = lambda a: cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)  # noqa: E731
    support = blur(weight)
    out = np.empty_like(points, dtype=np.float32)
    for c in range(3):
        out[..., c] = blur(np.where(known, points[..., c], 0.0).astype(np.float32))
    with np.errstate(invalid="ignore", divide="ignore"):
        out /= support[..., None]
    out[~(known & (support >= min_support))] = np.nan
    return out


def surface_normals(
    elevation: ElevationMap,
    camera: Camera,
    *,
    sigma: float = 2.0,
    max_gap: float = 3.0,
) -> NDArray[np.float32]:
    """Unit normals of the stereo-measured surface at every pixel of ``camera``.

    The left camera's world points are smoothed (a NaN-aware Gaussian of ``sigma`` left pixels), their
    normals taken from central differences, and splatted into ``camera``'s image with a depth test, so
    that each pixel gets the normal of the nearest surface point landing on it; pixels between splats
    take the mean of their 3 × 3 neighbours'.

    Parameters
    ----------
    elevation : ElevationMap
        With per-pixel ``points`` (made with a camera, :meth:`HeightTable.elevation`).
    camera : Camera
        The camera whose image the normals are wanted in (the photometric camera), world-to-camera pose, mm.
    sigma : float
        Smoothing of the stereo points, left-image pixels.
    max_gap : float
        Neighbouring points farther apart than this, mm, straddle a step (one part over another): no
        normal there.

    Returns
    -------
    (H, W, 3) float32 ndarray
        Unit normals in ``camera``'s frame (OpenCV), facing it (n_z < 0); NaN where stereo saw nothing.

    Raises
    ------
    InputError
        The elevation map has no per-pixel points.
    """
    if elevation.points is None:
        msg = "the elevation map has no per-pixel points; make it with HeightTable.elevation(disp, camera=left)"
        raise InputError(msg)
    p = _smooth_points(np.asarray(elevation.points, dtype=np.float32), float(sigma), 0.5)
    du = np.full_like(p, np.nan)
    dv = np.full_like(p, np.nan)
    du[:, 1:-1] = p[:, 2:] - p[:, :-2]
    dv[1:-1] = p[2:] - p[:-2]
    n = np.cross(du, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        gap = np.maximum(np.linalg.norm(du, axis=-1), np.linalg.norm(dv, axis=-1)) > 2.0 * max_gap
    n[gap] = np.nan
    ok = np.isfinite(n).all(axis=-1) & np.isfinite(p).all(axis=-1)
    pts, nrm = p[ok].astype(np.float64), n[ok].astype(np.float64)
    # into the target camera's frame, facing it
    r = camera.pose.rotation
    nc = nrm @ r.T
    pc = camera.world_to_camera(pts)
    facing = np.einsum("ij,ij->i", nc, pc)
    nc = np.where((facing > 0)[:, None], -nc, nc)
    uv = camera.project(pts)
    h, w = camera.height, camera.width
    u = np.rint(uv[:, 0])
    v = np.rint(uv[:, 1])
    inside = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    idx = (v[inside] * w + u[inside]).astype(np.int64)
    depth = pc[inside, 2]
    nc = nc[inside]
    out = np.full((h * w, 3), np.nan, dtype=np.float32)
    if idx.size:
        order = np.lexsort((depth, idx))  # by pixel, nearest first
        first = np.ones(order.size, dtype=bool)
        first[1:] = idx[order][1:] != idx[order][:-1]
        keep = order[first]
        out[idx[keep]] = nc[keep]
    out = out.reshape(h, w, 3)
    return _fill_holes(out)


def _fill_holes(normals: NDArray[np.float32]) -> NDArray[np.float32]:
    """Pixels without a normal but with at least three of their 3 × 3 neighbours take the neighbours' mean."""
    known = np.isfinite(normals).all(axis=-1)
    k = np.ones((3, 3), np.float32)
    count = cv2.filter2D(known.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
    total = np.stack(
        [
            cv2.filter2D(
                np.where(known, normals[..., c], 0.0).astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT
            )
            for c in range(3)
        ],
        axis=-1,
    )
    fill = ~known & (count >= 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / np.linalg.norm(total, axis=-1, keepdims=True)
    out = normals.copy()
    out[fill] = mean[fill]
    return out

"""Filling and smoothing disparity fields: what a warp or a narrower search can follow where there is no match.

* :func:`fill_nearest` — each hole from the nearest valid entry on its row.
* :func:`fill_background` — each hole from the farther (smaller) of its row's two nearest valid entries.
* :func:`fill_membrane` — the membrane (Laplace) interpolation of the valid entries: linear across a
  narrow band between two valid regions, flat far from them.
* :func:`fill_planes` — each hole near valid entries from the plane fitted to them, the membrane
  elsewhere: it carries a slope into the hole, which a surface slanted in depth needs.
* :func:`smooth_field` — a median, then a Gaussian.

All take and return ``(H, W)`` float32 fields with a boolean ``(H, W)`` mask of valid entries; valid
entries come back unchanged.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.prism._kernels import fill_rows

__all__ = ["fill_background", "fill_membrane", "fill_nearest", "fill_planes", "smooth_field"]

_F32 = NDArray[np.float32]
_CROSS = np.array([[0, 0.25, 0], [0.25, 0, 0.25], [0, 0.25, 0]], np.float32)


def fill_nearest(field: _F32, valid: NDArray[np.bool_]) -> _F32:
    """Invalid entries from the nearest valid one on their row (rows without any, on their column).

    An all-invalid field gives zeros.
    """
    if valid.all():
        return field
    if not valid.any():
        return np.zeros_like(field)
    out, row_ok = fill_rows(field, valid, True)
    if not row_ok.all():
        out = fill_rows(out.T, np.broadcast_to(row_ok[:, None], out.shape).T, True)[0].T
    return np.ascontiguousarray(out)


def fill_background(field: _F32, valid: NDArray[np.bool_]) -> _F32:
    """Invalid entries from the smaller of the nearest valid entries left and right on their row.

    A hole beside a foreground surface is usually background the other camera cannot see (occlusion),
    and background is the smaller disparity.
    """
    out, row_ok = fill_rows(field, valid, False)
    if not row_ok.all():
        out = fill_rows(out.T, np.broadcast_to(row_ok[:, None], out.shape).T, True)[0].T
    return np.ascontiguousarray(out, dtype=np.float32)


def fill_membrane(field: _F32, valid: NDArray[np.bool_], *, iterations: int = 16) -> _F32:
    """Invalid entries by the membrane (Laplace) interpolation of the valid ones.

    Multigrid: the valid entries are averaged down a pyramid of 2 × 2 blocks until no block is empty;
    from the coarsest level down, each level starts from the one above and relaxes its holes
    ``iterations`` times to the mean of their four neighbours.

    Parameters
    ----------
    field : (H, W) float32 ndarray
    valid : (H, W) bool ndarray
    iterations : int
        Jacobi sweeps per pyramid level.

    Returns
    -------
    (H, W) float32 ndarray
        An all-invalid field gives zeros.
    """
    if valid.all():
        return field
    if not valid.any():
        return np.zeros_like(field)
    levels = [(np.where(valid, field, 0).astype(np.float32), valid.astype(np.float32))]
    while min(levels[-1][0].shape) > 4 and (levels[-1][1] == 0).any():
        s, n = levels[-1]
        h, w = s.shape
        h2, w2 = (h + 1) // 2, (w + 1) // 2
        pad = ((0, 2 * h2 - h), (0, 2 * w2 - w))
        s = np.pad(s, pad).reshape(h2, 2, w2, 2).sum(axis=(1, 3))
        n = np.pad(n, pad).reshape(h2, 2, w2, 2).sum(axis=(1, 3))
        levels.append((s, n))
    x: _F32 | None = None
    for s, n in reversed(levels):
        known = n > 0
        value = np.where(known, s / np.maximum(n, 1e-12), 0).astype(np.float32)
        if x is None:
            start = np.full_like(value, value[known].mean() if known.any() else 0.0)
        else:
            start = np.repeat(np.repeat(x, 2, axis=0), 2, axis=1)[: s.shape[0], : s.shape[1]]
        x = np.where(known, value, start).astype(np.float32)
        for _ in range(iterations):
            x = np.where(known, value, cv2.filter2D(x, -1, _CROSS, borderType=cv2.BORDER_REPLICATE))
    assert x is not None
    return np.where(valid, field, x).astype(np.float32)


def fill_planes(field: _F32, valid: NDArray[np.bool_], *, radius: int = 12, min_support: float = 0.05) -> _F32:
    """Invalid entries from the plane fitted to the valid entries of the window around them.

    Each invalid entry with valid entries on at least ``min_support`` of its ``(2 radius + 1)²`` window
    takes the value at its own position of the least-squares plane ``a + b u + c v`` through them (all
    windows at once, by box filters of the moments); the others take :func:`fill_membrane`'s value.
    Unlike a nearest or membrane fill, this carries the slope of a surface slanted in depth into a
    hole on it, so a warp by the filled field stretches or shears the image as the surface does.

    Parameters
    ----------
    field : (H, W) float32 ndarray
    valid : (H, W) bool ndarray
    radius : int
        Half side of the square window, pixels.
    min_support : float
        Least fraction of valid entries in the window for a plane fit.

    Returns
    -------
    (H, W) float32 ndarray
    """
    base = fill_membrane(field, valid)
    if valid.all() or not valid.any():
        return base
    h, w = field.shape
    size = (2 * radius + 1, 2 * radius + 1)
    m = valid.astype(np.float64)

    def box(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return cv2.boxFilter(a, cv2.CV_64F, size, normalize=True, borderType=cv2.BORDER_CONSTANT)

    n = box(m)
    use = ~valid & (n >= min_support)
    if not use.any():
        return base
    # Coordinates from the image centre, in float64: the moments about each pixel are differences of
    # raw moments, which float32 would cancel away.
    u = np.broadcast_to(np.arange(w, dtype=np.float64) - 0.5 * w, (h, w))
    v = np.broadcast_to(np.arange(h, dtype=np.float64)[:, None] - 0.5 * h, (h, w))
    f = np.where(valid, field, 0).astype(np.float64)
    mu, mv = m * u, m * v
    raw = {
        "u": box(mu), "v": box(mv), "uu": box(mu * u), "vv": box(mv * v), "uv": box(mu * v),
        "f": box(f), "fu": box(f * u), "fv": box(f * v),
    }
    r = {k: a[use] for k, a in raw.items()}
    s0, uc, vc = n[use], u[use], v[use]
    # Moments about the pixel itself (x = u' - u, y = v' - v).
    sx = r["u"] - uc * s0
    sy = r["v"] - vc * s0
    sxx = r["uu"] - 2 * uc * r["u"] + uc * uc * s0
    syy = r["vv"] - 2 * vc * r["v"] + vc * vc * s0
    sxy = r["uv"] - uc * r["v"] - vc * r["u"] + uc * vc * s0
    fx = r["fu"] - uc * r["f"]
    fy = r["fv"] - vc * r["f"]
    # The plane's value at the pixel is the first unknown of [[s0 sx sy] [sx sxx sxy] [sy sxy syy]] p = [f fx fy]:
    # Cramer's rule with the first column's cofactors.
    c0 = sxx * syy - sxy * sxy
    c1 = sy * sxy - sx * syy
    c2 = sx * sxy - sy * sxx
    det = s0 * c0 + sx * c1 + sy * c2
    # A degenerate window (valid entries on a line) gets the weighted mean instead of a plane.
    ok = np.abs(det) > 1e-6 * s0 * np.abs(sxx * syy) + 1e-300
    value = np.where(ok, (r["f"] * c0 + fx * c1 + fy * c2) / np.where(ok, det, 1.0), r["f"] / s0)
    # A plane carried across a wide hole may run off; keep it within what the valid entries span.
    lo, hi = float(field[valid].min()), float(field[valid].max())
    out = base.copy()
    out[use] = np.clip(value, lo, hi)
    return out


def smooth_field(field: _F32, *, median: int = 5, sigma: float = 2.0) -> _F32:
    """A ``median × median`` median, then a Gaussian of ``sigma`` px: a smooth field a warp can follow."""
    med = cv2.medianBlur(np.ascontiguousarray(field, dtype=np.float32), median)
    return cv2.GaussianBlur(med, (0, 0), sigma, borderType=cv2.BORDER_REFLECT_101)

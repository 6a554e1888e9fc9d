"""Filling and smoothing disparity fields: what a warp or a narrower search can follow where there is no match.

* :func:`fill_nearest` — each hole from the nearest valid entry on its row.
* :func:`fill_background` — each hole from the farther (smaller) of its row's two nearest valid entries.
* :func:`fill_membrane` — the membrane (Laplace) interpolation of the valid entries: linear across a
  narrow band between two valid regions, flat far from them.
* :func:`fill_planes` — each hole near valid entries from the plane fitted to them, the membrane
  elsewhere: it carries a slope into the hole, which a surface slanted in depth needs.
* :func:`smooth_field` — a median, then a Gaussian.
* :func:`block_sums` — sums over 2 × 2 blocks, a pyramid's step down.
* :func:`warp_right` — the right image brought to the left's pixels by a disparity field.

The fills take and return ``(H, W)`` float32 fields with a boolean ``(H, W)`` mask of valid entries; valid
entries come back unchanged.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.prism._kernels import fill_rows, relax
from binpick.prism._planes import plane_values

__all__ = [
    "block_sums", "fill_background", "fill_membrane", "fill_nearest", "fill_planes", "smooth_field", "warp_right",
]

_F32 = NDArray[np.float32]


def fill_nearest(field: _F32, valid: NDArray[np.bool_]) -> _F32:
    """Invalid entries from the nearest valid one on their row (rows without any, on their column).

    The values of invalid entries are never read (they may be NaN). An all-invalid field gives zeros.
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
        s, n = block_sums(np.pad(s, pad)), block_sums(np.pad(n, pad))
        levels.append((s, n))
    x: _F32 | None = None
    for s, n in reversed(levels):
        known = n > 0
        value = np.where(known, s / np.maximum(n, 1e-12), 0).astype(np.float32)
        if x is None:
            start = np.full_like(value, value[known].mean() if known.any() else 0.0)
        else:
            start = np.repeat(np.repeat(x, 2, axis=0), 2, axis=1)[: s.shape[0], : s.shape[1]]
        x = relax(np.where(known, value, start).astype(np.float32), known, iterations)
    assert x is not None
    return np.where(valid, field, x).astype(np.float32)


def fill_planes(
    field: _F32,
    valid: NDArray[np.bool_],
    *,
    radius: int = 12,
    min_support: float = 0.05,
    others: Literal["membrane", "nearest"] = "membrane",
) -> _F32:
    """Invalid entries from the plane fitted to the valid entries of the window around them.

    Each invalid entry with valid entries on at least ``min_support`` of its ``(2 radius + 1)²`` window
    takes the value at its own position of the least-squares plane ``a + b u + c v`` through them (all
    windows at once, from summed-area tables of the moments: :func:`binpick.prism._planes.plane_values`);
    the others take :func:`fill_membrane`'s value (or :func:`fill_nearest`'s).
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
    others : {'membrane', 'nearest'}
        How the holes without a fit are filled: the membrane is smooth; the nearest entry on the row is an
        order of magnitude cheaper, and for a warp as good (far from any match, the warp hardly matters).

    Returns
    -------
    (H, W) float32 ndarray
    """
    if others not in ("membrane", "nearest"):
        msg = f"others must be 'membrane' or 'nearest', got {others!r}"
        raise InputError(msg)
    if valid.all() or not valid.any():
        return fill_membrane(field, valid)
    size = 2 * radius + 1
    lo, hi = float(field[valid].min()), float(field[valid].max())
    mid = 0.5 * (lo + hi)  # moments of values about their middle stay small
    plane, use = plane_values((field - np.float32(mid)).astype(np.float32), valid, radius, min_support * size * size)
    rest = fill_membrane if others == "membrane" else lambda f, m: fill_nearest(np.nan_to_num(f), m)
    if not use.any():
        return rest(field, valid)
    # A plane carried across a wide hole may run off; keep it within what the valid entries span.
    out = rest(field, valid) if (~valid & ~use).any() else field.astype(np.float32)
    out[use] = np.clip(plane[use] + mid, lo, hi)
    return out


def block_sums(a: NDArray) -> NDArray:
    """Sums of the 2 × 2 blocks of an ``(H, W)`` array: ``(H // 2, W // 2)``, a last odd row or column dropped.

    Booleans are counted (uint8). Four strided adds: numpy's ``reshape(h, 2, w, 2).sum((1, 3))`` takes
    ten times as long.
    """
    a = a.astype(np.uint8) if a.dtype == np.bool_ else a
    h, w = a.shape[0] // 2 * 2, a.shape[1] // 2 * 2
    return (a[0:h:2, 0:w:2] + a[1:h:2, 0:w:2]) + (a[0:h:2, 1:w:2] + a[1:h:2, 1:w:2])


def smooth_field(field: _F32, *, median: int = 5, sigma: float = 2.0) -> _F32:
    """A ``median × median`` median, then a Gaussian of ``sigma`` px: a smooth field a warp can follow."""
    med = cv2.medianBlur(np.ascontiguousarray(field, dtype=np.float32), median)
    return cv2.GaussianBlur(med, (0, 0), sigma, borderType=cv2.BORDER_REFLECT_101)


def warp_right(right: _F32, disparity: _F32, vertical: _F32) -> _F32:
    """The right image seen from the left's pixels: ``right(u - disparity, v + vertical)``, bilinear.

    Parameters
    ----------
    right : (H, W) float32 ndarray
        The right image.
    disparity, vertical : (H, W) float32 ndarray
        Where each left pixel ``(u, v)`` lands in the right image, px.

    Returns
    -------
    (H, W) float32 ndarray
        Reflected at the image's borders.
    """
    h, w = disparity.shape
    uu = np.broadcast_to(np.arange(w, dtype=np.float32), (h, w))
    vv = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    return cv2.remap(right, uu - disparity, vv + vertical, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)

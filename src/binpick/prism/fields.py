"""Filling and smoothing disparity fields: what a warp or a narrower search can follow where there is no match.

* :func:`fill_nearest` — each hole from the nearest valid entry on its row (:func:`fill_rows`).
* :func:`fill_background` — each hole from the farther (smaller) of its row's two nearest valid entries.
* :func:`fill_membrane` — the membrane (Laplace) interpolation of the valid entries (:func:`relax`).
* :func:`fill_planes` — each hole near valid entries from the plane fitted to them (:func:`plane_values`,
  summed-area tables of the moments), the membrane elsewhere.
* :func:`smooth_field` — a median, then a Gaussian; :func:`resize_field` — bilinear to another size.
* :func:`block_sums` — sums over 2 × 2 blocks, a pyramid's step down.
* :func:`warp_right` — the right image brought to the left's pixels by a disparity field.

The fills take and return ``(H, W)`` float32 fields with a boolean ``(H, W)`` mask of valid entries; valid
entries come back unchanged. Each compiled kernel has a numpy twin with the same signature and result.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.errors import InputError

__all__ = [
    "block_sums", "fill_background", "fill_membrane", "fill_narrow_holes", "fill_narrow_holes_numba",
    "fill_narrow_holes_numpy", "fill_nearest", "fill_planes", "fill_rows", "fill_rows_numba", "fill_rows_numpy",
    "plane_values", "plane_values_numba", "plane_values_numpy", "relax", "relax_numba", "relax_numpy",
    "resize_field", "smooth_field", "warp_right",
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


def fill_narrow_holes_numpy(
    field: _F32, other: _F32, valid: NDArray[np.bool_], widest: int
) -> tuple[_F32, _F32, NDArray[np.bool_]]:
    """Holes at most ``widest`` pixels wide along their row, between two valid entries, from the smaller.

    As :func:`fill_background` (a narrow hole beside a foreground surface is mostly background the other
    camera cannot see, or a mismatch the left-right check dropped), but only where a valid entry bounds the
    hole on both sides within ``widest + 1`` pixels. ``other`` (a second field, e.g. the vertical offsets)
    is taken from the same side. Returns both fields filled and the mask of the entries filled.
    """
    h, w = field.shape
    idx = np.broadcast_to(np.arange(w), (h, w))
    left = np.maximum.accumulate(np.where(valid, idx, -1), axis=1)
    right = np.minimum.accumulate(np.where(valid, idx, w)[:, ::-1], axis=1)[:, ::-1]
    hole = ~valid & (left >= 0) & (right < w) & (right - left - 1 <= widest)
    if not hole.any():
        return field, other, hole
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    li, ri = np.clip(left, 0, w - 1), np.clip(right, 0, w - 1)
    dl, dr = field[rows, li], field[rows, ri]
    take_left = dl <= dr
    filled = np.where(hole, np.where(take_left, dl, dr), field).astype(np.float32)
    taken = np.where(take_left, other[rows, li], other[rows, ri])
    return filled, np.where(hole, taken, other).astype(np.float32), hole


@njit(cache=True, nogil=True)
def _narrow_holes(field, other, valid, widest, out, out_other, hole):  # pragma: no cover - compiled
    h, w = field.shape
    for v in range(h):
        last = -1  # the last valid column
        for u in range(w):
            out[v, u] = field[v, u]
            out_other[v, u] = other[v, u]
            hole[v, u] = False
            if not valid[v, u]:
                continue
            if last >= 0 and 0 < u - last - 1 <= widest:
                left = field[v, last] <= field[v, u]
                src = last if left else u
                for x in range(last + 1, u):
                    out[v, x] = field[v, src]
                    out_other[v, x] = other[v, src]
                    hole[v, x] = True
            last = u


def fill_narrow_holes_numba(
    field: _F32, other: _F32, valid: NDArray[np.bool_], widest: int
) -> tuple[_F32, _F32, NDArray[np.bool_]]:
    """The compiled twin of :func:`fill_narrow_holes_numpy`."""
    out, out_other = np.empty(field.shape, np.float32), np.empty(field.shape, np.float32)
    hole = np.empty(field.shape, np.bool_)
    _narrow_holes(np.ascontiguousarray(field, dtype=np.float32), np.ascontiguousarray(other, dtype=np.float32),
                  np.ascontiguousarray(valid, dtype=np.bool_), int(widest), out, out_other, hole)
    return out, out_other, hole


fill_narrow_holes = fill_narrow_holes_numba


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
    windows at once, from summed-area tables of the moments: :func:`binpick.prism.fields.plane_values`);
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


_CHANNELS = 9  # m, m x, m y, m x², m y², m x y, f, f x, f y


def _solve(
    s0: NDArray, sx: NDArray, sy: NDArray, sxx: NDArray, syy: NDArray, sxy: NDArray, f0: NDArray,
    fx: NDArray, fy: NDArray,
) -> NDArray[np.float64]:
    """The plane ``a + b dx + c dy`` at ``dx = dy = 0`` from moments about the pixel (numpy; arrays)."""
    # The first unknown of [[s0 sx sy] [sx sxx sxy] [sy sxy syy]] p = [f0 fx fy]: Cramer's rule with the
    # first column's cofactors.
    c0 = sxx * syy - sxy * sxy
    c1 = sy * sxy - sx * syy
    c2 = sx * sxy - sy * sxx
    det = s0 * c0 + sx * c1 + sy * c2
    # A degenerate window (valid entries on a line) gets the mean instead of a plane.
    ok = np.abs(det) > 1e-6 * s0 * np.abs(sxx * syy) + 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        plane = (f0 * c0 + fx * c1 + fy * c2) / np.where(ok, det, 1.0)
    return np.where(ok, plane, f0 / np.maximum(s0, 1.0))


def plane_values_numpy(
    values: NDArray[np.float32], valid: NDArray[np.bool_], radius: int, min_count: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The plane fitted to the valid entries of each hole's window, at the hole.

    Parameters
    ----------
    values : (H, W) float32 ndarray
        The field (read only where valid; best centred on its valid entries' range: smaller moments).
    valid : (H, W) bool ndarray
    radius : int
        Half side of the square window, pixels; the window is clipped at the borders.
    min_count : float
        Least number of valid entries in the window for a fit.

    Returns
    -------
    plane : (H, W) float64 ndarray
        The least-squares plane's value at each fitted hole (the window's mean where its valid entries
        lie on a line); NaN elsewhere.
    fitted : (H, W) bool ndarray
        The holes with at least ``min_count`` valid entries in their window.
    """
    h, w = valid.shape
    m = valid.astype(np.float64)
    f = np.where(valid, values, 0).astype(np.float64)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    tables = []
    for a in (m, m * x, m * y, m * x * x, m * y * y, m * x * y, f, f * x, f * y):
        t = np.zeros((h + 1, w + 1))
        t[1:, 1:] = np.cumsum(np.cumsum(a, axis=1), axis=0)
        tables.append(t)
    y0, y1 = np.clip(y - radius, 0, h).astype(int), np.clip(y + radius + 1, 0, h).astype(int)
    x0, x1 = np.clip(x - radius, 0, w).astype(int), np.clip(x + radius + 1, 0, w).astype(int)
    M, Mx, My, Mxx, Myy, Mxy, F, Fx, Fy = (t[y1, x1] - t[y0, x1] - t[y1, x0] + t[y0, x0] for t in tables)
    fitted = ~valid & (M >= min_count)
    # Moments about the pixel itself, from those about the image origin.
    sx, sy = Mx - x * M, My - y * M
    sxx = Mxx - 2 * x * Mx + x * x * M
    syy = Myy - 2 * y * My + y * y * M
    sxy = Mxy - x * My - y * Mx + x * y * M
    fx, fy = Fx - x * F, Fy - y * F
    with np.errstate(divide="ignore", invalid="ignore"):
        plane = _solve(M, sx, sy, sxx, syy, sxy, F, fx, fy)
    return np.where(fitted, plane, np.nan), fitted


@njit(cache=True, nogil=True, parallel=True)
def _tables(values, valid, t):  # pragma: no cover - compiled
    h, w = valid.shape
    for v in prange(h):  # running sums along each row
        acc = np.zeros(_CHANNELS)
        y = np.float64(v)
        for u in range(w):
            if valid[v, u]:
                x = np.float64(u)
                f = np.float64(values[v, u])
                acc[0] += 1.0
                acc[1] += x
                acc[2] += y
                acc[3] += x * x
                acc[4] += y * y
                acc[5] += x * y
                acc[6] += f
                acc[7] += f * x
                acc[8] += f * y
            for c in range(_CHANNELS):
                t[c, v + 1, u + 1] = acc[c]
    for c in prange(_CHANNELS):  # then down each column
        for v in range(1, h + 1):
            for u in range(1, w + 1):
                t[c, v, u] += t[c, v - 1, u]


@njit(cache=True, nogil=True, parallel=True)
def _fit(t, valid, radius, min_count, plane, fitted):  # pragma: no cover - compiled
    h, w = valid.shape
    for v in prange(h):
        s = np.empty(_CHANNELS)
        y = np.float64(v)
        y0, y1 = max(v - radius, 0), min(v + radius + 1, h)
        for u in range(w):
            x0, x1 = max(u - radius, 0), min(u + radius + 1, w)
            n = t[0, y1, x1] - t[0, y0, x1] - t[0, y1, x0] + t[0, y0, x0]
            if valid[v, u] or not n >= min_count:
                plane[v, u] = np.nan
                fitted[v, u] = False
                continue
            for c in range(_CHANNELS):
                s[c] = t[c, y1, x1] - t[c, y0, x1] - t[c, y1, x0] + t[c, y0, x0]
            x = np.float64(u)
            M, Mx, My, Mxx, Myy, Mxy, F, Fx, Fy = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
            sx, sy = Mx - x * M, My - y * M
            sxx = Mxx - 2 * x * Mx + x * x * M
            syy = Myy - 2 * y * My + y * y * M
            sxy = Mxy - x * My - y * Mx + x * y * M
            fx, fy = Fx - x * F, Fy - y * F
            c0 = sxx * syy - sxy * sxy
            c1 = sy * sxy - sx * syy
            c2 = sx * sxy - sy * sxx
            det = M * c0 + sx * c1 + sy * c2
            if abs(det) > 1e-6 * M * abs(sxx * syy) + 1e-300:
                plane[v, u] = (F * c0 + fx * c1 + fy * c2) / det
            else:
                plane[v, u] = F / max(M, 1.0)
            fitted[v, u] = True


def plane_values_numba(
    values: NDArray[np.float32], valid: NDArray[np.bool_], radius: int, min_count: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The compiled twin of :func:`plane_values_numpy` (same signature, same result to rounding)."""
    h, w = valid.shape
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    t = np.zeros((_CHANNELS, h + 1, w + 1))
    _tables(np.ascontiguousarray(values, dtype=np.float32), valid, t)
    plane = np.empty((h, w))
    fitted = np.empty((h, w), np.bool_)
    _fit(t, valid, int(radius), float(min_count), plane, fitted)
    return plane, fitted


plane_values = plane_values_numba


def fill_rows_numpy(
    field: NDArray[np.float32], valid: NDArray[np.bool_], nearest: bool
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Invalid entries of each row from the nearest valid entries to their left and right.

    Parameters
    ----------
    field : (H, W) float32 ndarray
    valid : (H, W) bool ndarray
    nearest : bool
        True: the nearer of the two (the left one on a tie). False: the smaller of the two (a farther
        surface, as an occluded pixel sees). Where only one side has a valid entry, that one.

    Returns
    -------
    filled : (H, W) float32 ndarray
        Valid entries unchanged; invalid ones filled; rows without a valid entry take the field's value
        at their last column (they are to be filled otherwise).
    row_ok : (H,) bool ndarray
        Rows with at least one valid entry.
    """
    h, w = field.shape
    cols = np.arange(w)
    left = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None]
    has_l, has_r = left >= 0, right < w
    fl = field[rows, np.clip(left, 0, w - 1)]
    fr = field[rows, np.clip(right, 0, w - 1)]
    if nearest:
        pick = np.where(has_l & (~has_r | (cols - left <= right - cols)), fl, fr)
    else:
        pick = np.where(has_l & has_r, np.minimum(fl, fr), np.where(has_l, fl, fr))
    out = np.where(valid, field, pick).astype(np.float32)
    return out, valid.any(axis=1)


@njit(cache=True, nogil=True, parallel=False)
def _fill_rows_numba(field, valid, nearest, out, row_ok):  # pragma: no cover - compiled
    h, w = field.shape
    for y in range(h):  # rows are independent
        right = np.empty(w, dtype=np.int64)
        nxt = w
        for x in range(w - 1, -1, -1):
            if valid[y, x]:
                nxt = x
            right[x] = nxt
        prev = -1
        for x in range(w):
            if valid[y, x]:
                prev = x
                out[y, x] = field[y, x]
                continue
            r = right[x]
            fl = field[y, max(prev, 0)]
            fr = field[y, min(r, w - 1)]
            if prev >= 0 and r < w:
                if nearest:
                    out[y, x] = fl if x - prev <= r - x else fr
                else:
                    out[y, x] = min(fl, fr)
            elif prev >= 0:
                out[y, x] = fl
            else:
                out[y, x] = fr
        row_ok[y] = right[0] < w


def fill_rows_numba(
    field: NDArray[np.float32], valid: NDArray[np.bool_], nearest: bool
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """The compiled twin of :func:`fill_rows_numpy` (same signature, same result)."""
    h, w = field.shape
    out = np.empty((h, w), dtype=np.float32)
    row_ok = np.empty(h, dtype=np.bool_)
    _fill_rows_numba(
        np.ascontiguousarray(field, dtype=np.float32), np.ascontiguousarray(valid, dtype=np.bool_), bool(nearest),
        out, row_ok,
    )
    return out, row_ok


fill_rows = fill_rows_numba


def relax_numpy(
    start: NDArray[np.float32], known: NDArray[np.bool_], iterations: int
) -> NDArray[np.float32]:
    """Jacobi sweeps of the membrane (Laplace) equation over the unknown entries of a field.

    Parameters
    ----------
    start : (H, W) float32 ndarray
        The field to start from; its ``known`` entries stay as they are.
    known : (H, W) bool ndarray
    iterations : int
        Sweeps; each sets every unknown entry to the mean of its four neighbours of the sweep before
        (the border replicated).

    Returns
    -------
    (H, W) float32 ndarray
    """
    x = np.ascontiguousarray(start, dtype=np.float32)
    for _ in range(iterations):
        p = np.pad(x, 1, mode="edge")
        mean = np.float32(0.25) * ((p[:-2, 1:-1] + p[2:, 1:-1]) + (p[1:-1, :-2] + p[1:-1, 2:]))
        x = np.where(known, x, mean).astype(np.float32)
    return x


@njit(cache=True, nogil=True)
def _relax_numba(x, known, iterations, y):  # pragma: no cover - compiled
    h, w = x.shape
    q = np.float32(0.25)
    for _ in range(iterations):
        for v in range(h):
            vm = max(v - 1, 0)
            vp = min(v + 1, h - 1)
            for u in range(w):
                if known[v, u]:
                    y[v, u] = x[v, u]
                    continue
                um = max(u - 1, 0)
                up = min(u + 1, w - 1)
                y[v, u] = q * ((x[vm, u] + x[vp, u]) + (x[v, um] + x[v, up]))
        x, y = y, x
    return x


def relax_numba(start: NDArray[np.float32], known: NDArray[np.bool_], iterations: int) -> NDArray[np.float32]:
    """The compiled twin of :func:`relax_numpy` (same signature, same result)."""
    x = np.array(start, dtype=np.float32, order="C")
    return _relax_numba(x, np.ascontiguousarray(known, dtype=np.bool_), int(iterations), np.empty_like(x))


relax = relax_numba


def resize_field(field: NDArray[np.float32], shape: tuple[int, int]) -> NDArray[np.float32]:
    return cv2.resize(field.astype(np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)

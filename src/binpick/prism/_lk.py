"""Per-pixel algebra of the Lucas-Kanade refinement with a vertical offset, one pass per step.

Between the image warps and the Gaussian window sums (OpenCV's), the refinement forms five products
of the gradients and the residual, and solves a 2 × 2 system per pixel; as numpy expressions that is
some thirty whole-image operations an iteration.

* :func:`lk_products` (:func:`lk_products_numba`) and :func:`lk_products_numpy`;
* :func:`lk_step` (:func:`lk_step_numba`) and :func:`lk_step_numpy`;
* :func:`windowed_step` (:func:`windowed_step_numba`) and :func:`windowed_step_numpy`: the fast matcher's
  one step, on the right image carried by the match rounded to whole pixels (a gather, no interpolation),
  its products (:func:`rounded_products_numpy`) summed over triangular windows and the step taken
  (:func:`rounded_step_numpy`) in one pass.

Each pair has the same signature and the same float32 result.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.prism._borders import reflected

__all__ = [
    "lk_products", "lk_products_numba", "lk_products_numpy", "lk_step", "lk_step_numba", "lk_step_numpy",
    "rounded_products_numpy", "rounded_step_numpy", "windowed_step", "windowed_step_numba", "windowed_step_numpy",
]

_F32 = NDArray[np.float32]
_STEP = np.float32(0.5)  # px: the most an iteration moves a match, in either direction


def lk_products_numpy(left: _F32, warped: _F32, gx: _F32, gy: _F32) -> tuple[_F32, _F32, _F32, _F32, _F32]:
    """The products whose window sums make the normal equations.

    Parameters
    ----------
    left, warped : (H, W) float32 ndarray
        The left ∇²G image and the right one warped by the current match.
    gx, gy : (H, W) float32 ndarray
        The warped right image's horizontal and vertical gradients.

    Returns
    -------
    gx², gx r, gy², gx gy, gy r : (H, W) float32 ndarray
        With the residual ``r = left - warped``.
    """
    r = left - warped
    return gx * gx, gx * r, gy * gy, gx * gy, gy * r


@njit(cache=True, nogil=True, parallel=True)
def _products(left, warped, gx, gy, xx, xr, yy, xy, yr):  # pragma: no cover - compiled
    h, w = left.shape
    for v in prange(h):
        for u in range(w):
            r = left[v, u] - warped[v, u]
            a, b = gx[v, u], gy[v, u]
            xx[v, u] = a * a
            xr[v, u] = a * r
            yy[v, u] = b * b
            xy[v, u] = a * b
            yr[v, u] = b * r


def lk_products_numba(left: _F32, warped: _F32, gx: _F32, gy: _F32) -> tuple[_F32, _F32, _F32, _F32, _F32]:
    """The compiled twin of :func:`lk_products_numpy`."""
    c = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    outs = tuple(np.empty(left.shape, np.float32) for _ in range(5))
    _products(c(left), c(warped), c(gx), c(gy), *outs)
    return outs  # type: ignore[return-value]


def lk_step_numpy(
    d: _F32, e: _F32, sxx: _F32, sxr: _F32, syy: _F32, sxy: _F32, syr: _F32
) -> tuple[_F32, _F32]:
    """One Gauss-Newton step of the match ``(d, e)`` from the window sums of the products.

    Parameters
    ----------
    d, e : (H, W) float32 ndarray
        Horizontal disparity and vertical offset, px.
    sxx, sxr, syy, sxy, syr : (H, W) float32 ndarray
        Window sums of :func:`lk_products_numpy`'s products.

    Returns
    -------
    d, e : (H, W) float32 ndarray
        Moved by the solution of ``[sxx, -sxy; -sxy, syy] [δd, δe] = [-sxr, syr]`` (the residual falls
        as ``r ≈ -gx δd + gy δe``), each component clipped to ±0.5 px; unmoved where the system is
        singular.
    """
    det = sxx * syy - sxy * sxy
    ok = det > np.float32(1e-6) * (sxx * syy) + np.float32(1e-30)
    det = np.where(ok, det, np.float32(1.0))
    dd = np.where(ok, (-sxr * syy + sxy * syr) / det, np.float32(0.0))
    de = np.where(ok, (sxx * syr - sxy * sxr) / det, np.float32(0.0))
    return d + np.clip(dd, -_STEP, _STEP), e + np.clip(de, -_STEP, _STEP)


@njit(cache=True, nogil=True, parallel=True)
def _step(d, e, sxx, sxr, syy, sxy, syr, od, oe):  # pragma: no cover - compiled
    h, w = d.shape
    lim = _STEP
    zero = np.float32(0.0)
    for v in prange(h):
        for u in range(w):
            a, b, c = sxx[v, u], syy[v, u], sxy[v, u]
            det = a * b - c * c
            dd = zero
            de = zero
            if det > np.float32(1e-6) * (a * b) + np.float32(1e-30):
                dd = (-sxr[v, u] * b + c * syr[v, u]) / det
                de = (a * syr[v, u] - c * sxr[v, u]) / det
            od[v, u] = d[v, u] + min(max(dd, -lim), lim)
            oe[v, u] = e[v, u] + min(max(de, -lim), lim)


def lk_step_numba(
    d: _F32, e: _F32, sxx: _F32, sxr: _F32, syy: _F32, sxy: _F32, syr: _F32
) -> tuple[_F32, _F32]:
    """The compiled twin of :func:`lk_step_numpy`."""
    c = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    od, oe = np.empty(d.shape, np.float32), np.empty(d.shape, np.float32)
    _step(c(d), c(e), c(sxx), c(sxr), c(syy), c(sxy), c(syr), od, oe)
    return od, oe


lk_products = lk_products_numba
lk_step = lk_step_numba



# --- the fast matcher's step: the right image carried by the rounded match ---------------------------


def rounded_products_numpy(left: _F32, right: _F32, d: _F32, e: _F32 | None) -> tuple[_F32, _F32]:
    """The two products whose window sums give one horizontal Gauss-Newton step of the match ``d``.

    Parameters
    ----------
    left, right : (H, W) float32 ndarray
        The left and right ∇²G images.
    d : (H, W) float32 ndarray
        A smooth match, px: left ``(u, v)`` against right ``(u - d, v + e)``.
    e : (H, W) float32 ndarray or None
        Vertical offsets, px (None: none).

    Returns
    -------
    g r, g² : (H, W) float32 ndarray
        ``g`` the left image's horizontal gradient (central differences, 0 on the first and last
        columns) and ``r`` the residual against the right image at the match to first order: carried by
        ``n = rint(d)`` and ``m = rint(e)`` (a gather, clamped into the image), then by the rest, ``r = left
        - right(u - n, v + m) + g (d - n) - g_v (e - m)`` with ``g_v`` the left image's vertical gradient.
    """
    h, w = left.shape
    half = np.float32(0.5)
    g = np.zeros_like(left)
    g[:, 1:-1] = half * (left[:, 2:] - left[:, :-2])
    n = np.rint(d).astype(np.int64)
    vv, uu = np.mgrid[0:h, 0:w]
    r = left + g * (d - n.astype(np.float32))
    if e is None:
        r = r - right[vv, np.clip(uu - n, 0, w - 1)]
    else:
        m = np.rint(e).astype(np.int64)
        gv = np.zeros_like(left)
        gv[1:-1] = half * (left[2:] - left[:-2])
        r = r - right[np.clip(vv + m, 0, h - 1), np.clip(uu - n, 0, w - 1)] - gv * (e - m.astype(np.float32))
    return (g * r).astype(np.float32), (g * g).astype(np.float32)


def rounded_step_numpy(d: _F32, start: _F32, valid: NDArray[np.bool_], sgr: _F32, sgg: _F32) -> _F32:
    """The step: ``d - Σ g r / Σ g²``, or the sign match ``start`` where that lands a pixel or more from it.

    Parameters
    ----------
    d, start : (H, W) float32 ndarray
        The smooth match the products were made at, and the sign match (filled), px.
    valid : (H, W) bool ndarray
    sgr, sgg : (H, W) float32 ndarray
        Window sums of :func:`rounded_products_numpy`'s products.

    Returns
    -------
    (H, W) float32 ndarray
        The refined disparity, NaN where not ``valid``.
    """
    out = d - sgr / np.maximum(sgg, np.float32(1e-12))
    out = np.where(np.abs(out - start) < np.float32(1.0), out, start)
    return np.where(valid, out, np.float32(np.nan)).astype(np.float32)


def _triangle_weights(side: int) -> _F32:
    """The box of ``side`` pixels convolved with itself: ``2 side - 1`` weights summing to 1."""
    return (np.convolve(np.ones(side), np.ones(side)) / float(side * side)).astype(np.float32)


def _triangle_numpy(a: _F32, k: _F32) -> _F32:
    """Separable filter by the symmetric ``k`` down the columns, then along the rows, each tap pair's two
    terms added before their weight multiplies them; borders reflected without the edge pixel (OpenCV's
    ``BORDER_REFLECT_101``, numpy's ``"reflect"``)."""
    r = k.size // 2
    h, w = a.shape
    p = np.pad(a, ((r, r), (0, 0)), mode="reflect")
    cols = np.zeros_like(a)
    for t in range(r):
        cols += k[t] * (p[t : t + h] + p[2 * r - t : 2 * r - t + h])
    cols += k[r] * p[r : r + h]
    p = np.pad(cols, ((0, 0), (r, r)), mode="reflect")
    out = np.zeros_like(a)
    for t in range(r):
        out += k[t] * (p[:, t : t + w] + p[:, 2 * r - t : 2 * r - t + w])
    out += k[r] * p[:, r : r + w]
    return out


def windowed_step_numpy(
    left: _F32, right: _F32, m: _F32, e: _F32 | None, start: _F32, valid: NDArray[np.bool_], smooth_side: int,
    side: int,
) -> _F32:
    """One horizontal Gauss-Newton step of a smoothed match over triangular windows.

    Parameters
    ----------
    left, right : (H, W) float32 ndarray
        The left and right ∇²G images.
    m : (H, W) float32 ndarray
        The match the step starts from, before its smoothing (a median of the sign match), px.
    e : (H, W) float32 ndarray or None
        Vertical offsets, px (None: none): left ``(u, v)`` against right ``(u - d, v + e)``.
    start : (H, W) float32 ndarray
        The sign match (filled), px.
    valid : (H, W) bool ndarray
    smooth_side, side : int
        ``m`` is smoothed by a box of ``smooth_side`` pixels applied twice into ``d``, and the products are
        summed over a box of ``side`` pixels applied twice (``2 side - 1`` taps a direction; the image's
        borders reflected without the edge pixel, as OpenCV's filters do by default).

    Returns
    -------
    (H, W) float32 ndarray
        ``d - Σ g r / Σ g²`` (the sums of :func:`rounded_products_numpy`'s products at ``d``, over the
        window), or ``start`` where that lands a pixel or more from it (:func:`rounded_step_numpy`); NaN where
        not ``valid``.
    """
    d = _triangle_numpy(m, _triangle_weights(smooth_side))
    k = _triangle_weights(side)
    gr, gg = rounded_products_numpy(left, right, d, e)
    return rounded_step_numpy(d, start, valid, _triangle_numpy(gr, k), _triangle_numpy(gg, k))


_WINDOW_ROWS = 32  # output rows a thread takes at a time: its products, with the window's margin, stay in cache


@njit(cache=True, nogil=True)
def _product_row(left, right, d, e, vertical, v, at, gr, gg):  # pragma: no cover - compiled
    """Row ``v`` of :func:`rounded_products_numpy`'s products, ``d`` that row of the match; ``at`` a scratch
    row of int32. The gradient by slices and the gather in a loop of its own: each loop vectorises (the
    gather among the arithmetic made the row 1.6 times slower)."""
    h, w = left.shape
    half = np.float32(0.5)
    lv = left[v]
    flat = right.ravel()
    g = gg  # the gradient, in gg until the last loop
    g[0] = 0
    g[w - 1] = 0
    if w > 2:
        lo, hi, mid = lv[: w - 2], lv[2:], g[1 : w - 1]
        for u in range(w - 2):
            mid[u] = half * (hi[u] - lo[u])
    # 32-bit indices: AVX2 converts floats to 32-bit integers only, and a conversion to 64 bits leaves the
    # loop scalar (0.55 -> 0.40 ms for the 480 rows of a 640 x 480 pair, on one thread)
    zero, last, w32 = np.int32(0), np.int32(w - 1), np.int32(w)
    if vertical:
        ev = e[v]
        top, v32 = np.int32(h - 1), np.int32(v)
        for u in range(w):
            x = min(max(np.int32(u) - np.int32(np.rint(d[u])), zero), last)
            at[u] = min(max(v32 + np.int32(np.rint(ev[u])), zero), top) * w32 + x
    else:
        row = np.int32(v * w)
        for u in range(w):
            at[u] = row + min(max(np.int32(u) - np.int32(np.rint(d[u])), zero), last)
    for u in range(w):
        gr[u] = flat[at[u]]
    if vertical:
        up, dn = left[max(v - 1, 0)], left[min(v + 1, h - 1)]
        inside = np.float32(1.0) if 0 < v < h - 1 else np.float32(0.0)
        for u in range(w):
            gv = inside * half * (dn[u] - up[u])
            gr[u] = lv[u] + g[u] * (d[u] - np.rint(d[u])) - gr[u] - gv * (ev[u] - np.rint(ev[u]))
    else:
        for u in range(w):
            gr[u] = lv[u] + g[u] * (d[u] - np.rint(d[u])) - gr[u]
    for u in range(w):
        gu = g[u]
        gr[u] = gu * gr[u]
        gg[u] = gu * gu


@njit(cache=True, nogil=True)
def _down_column(rows, first, v, h, k, acc):  # pragma: no cover - compiled
    """The symmetric filter ``k`` down the columns at row ``v`` into ``acc``, from a band of rows starting at
    image row ``first`` (in :func:`_triangle_numpy`'s order). Slices rather than offsets: only so does it
    vectorise."""
    r = k.size // 2
    w = acc.size
    acc[:] = 0
    for t in range(r):
        a = rows[reflected(v - r + t, h) - first]
        b = rows[reflected(v + r - t, h) - first]
        kt = k[t]
        for u in range(w):
            acc[u] += kt * (a[u] + b[u])
    a = rows[reflected(v, h) - first]
    kt = k[r]
    for u in range(w):
        acc[u] += kt * a[u]


@njit(cache=True, nogil=True)
def _down_columns(rows, rows2, first, v, h, k, acc, acc2):  # pragma: no cover - compiled
    """:func:`_down_column` of two bands at once (the same rows of each, one pass over the taps)."""
    r = k.size // 2
    w = acc.size
    acc[:] = 0
    acc2[:] = 0
    for t in range(r):
        i, j = reflected(v - r + t, h) - first, reflected(v + r - t, h) - first
        a, b, a2, b2 = rows[i], rows[j], rows2[i], rows2[j]
        kt = k[t]
        for u in range(w):
            acc[u] += kt * (a[u] + b[u])
            acc2[u] += kt * (a2[u] + b2[u])
    i = reflected(v, h) - first
    a, a2 = rows[i], rows2[i]
    kt = k[r]
    for u in range(w):
        acc[u] += kt * a[u]
        acc2[u] += kt * a2[u]


@njit(cache=True, nogil=True)
def _along_row(cols, k, pad, out):  # pragma: no cover - compiled
    """``out`` the symmetric filter ``k`` of ``cols`` along the row, its ends reflected; ``pad`` a scratch row."""
    w = cols.size
    r = k.size // 2
    mid = pad[r : r + w]
    for u in range(w):
        mid[u] = cols[u]
    for j in range(1, r + 1):
        pad[r - j] = cols[reflected(-j, w)]
        pad[r + w - 1 + j] = cols[reflected(w - 1 + j, w)]
    out[:] = 0
    for t in range(r):
        kt = k[t]
        a = pad[t : t + w]
        b = pad[2 * r - t : 2 * r - t + w]
        for u in range(w):
            out[u] += kt * (a[u] + b[u])
    kt = k[r]
    for u in range(w):
        out[u] += kt * mid[u]


@njit(cache=True, nogil=True, parallel=True)
def _windowed_step(left, right, m, e, vertical, start, valid, ks, k, out):  # pragma: no cover - compiled
    h, w = left.shape
    r = k.size // 2
    eps = np.float32(1e-12)
    one = np.float32(1.0)
    chunks = (h + _WINDOW_ROWS - 1) // _WINDOW_ROWS
    for c in prange(chunks):
        v0 = c * _WINDOW_ROWS
        v1 = min(h, v0 + _WINDOW_ROWS)
        lo = max(0, v0 - r)
        hi = min(h, v1 + r)
        acc = np.empty(w, np.float32)
        acc2 = np.empty(w, np.float32)
        pad = np.empty(w + 2 * max(r, ks.size // 2), np.float32)
        d = np.empty((hi - lo, w), np.float32)  # the smoothed match on the rows the products need
        gr = np.empty((hi - lo, w), np.float32)
        gg = np.empty((hi - lo, w), np.float32)
        at = np.empty(w, np.int32)
        for v in range(lo, hi):
            _down_column(m, 0, v, h, ks, acc)
            _along_row(acc, ks, pad, d[v - lo])
            _product_row(left, right, d[v - lo], e, vertical, v, at, gr[v - lo], gg[v - lo])
        sr = np.empty(w, np.float32)
        sg = np.empty(w, np.float32)
        for v in range(v0, v1):
            _down_columns(gr, gg, lo, v, h, k, acc, acc2)
            _along_row(acc, k, pad, sr)
            _along_row(acc2, k, pad, sg)
            dv, sv, ok, ov = d[v - lo], start[v], valid[v], out[v]
            for u in range(w):  # every select of values loaded before it (a load in a branch stays scalar)
                x = dv[u] - sr[u] / max(sg[u], eps)
                s = sv[u]
                x = x if abs(x - s) < one else s
                ov[u] = x if ok[u] else np.float32(np.nan)


def windowed_step_numba(
    left: _F32, right: _F32, m: _F32, e: _F32 | None, start: _F32, valid: NDArray[np.bool_], smooth_side: int,
    side: int,
) -> _F32:
    """The compiled twin of :func:`windowed_step_numpy`: each thread smooths the match on a band of rows
    (with the window's margin), forms the products there and sums them down the columns and along the rows
    while they are in cache."""
    c = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    out = np.empty(left.shape, np.float32)
    _windowed_step(
        c(left), c(right), c(m), c(m) if e is None else c(e), e is not None, c(start),
        np.ascontiguousarray(valid, dtype=np.bool_), _triangle_weights(smooth_side), _triangle_weights(side), out,
    )
    return out


windowed_step = windowed_step_numba

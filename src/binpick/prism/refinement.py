"""Gradient (Lucas-Kanade) refinement of sub-pixel matches on ∇²G images, with a vertical offset.

* :func:`refine_level`: the rounds' and semi-global methods' refinement of a scale's matches.
* :func:`lk_products` (:func:`lk_products_numba`, :func:`lk_products_numpy`) and :func:`lk_step`
  (:func:`lk_step_numba`, :func:`lk_step_numpy`): the five products of the gradients and the residual, and
  the 2 × 2 solve per pixel, one pass each.
* :func:`windowed_step` (:func:`windowed_step_numba`, :func:`windowed_step_numpy`): the fast method's one
  step, on the right image carried by the match rounded to whole pixels (a gather, no interpolation), its
  products (:func:`rounded_products_numpy`) summed over triangular windows and the step taken
  (:func:`rounded_step_numpy`) in one pass.

Each pair has the same signature and the same float32 result.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.prism.fields import fill_nearest
from binpick.prism.filters import along_row, laplacian_of_gaussian, reflected
from binpick.prism.maps import Level

__all__ = [
    "lk_products", "lk_products_numba", "lk_products_numpy", "lk_step", "lk_step_numba", "lk_step_numpy",
    "refine_level", "rounded_products_numpy", "rounded_step_numpy", "windowed_step", "windowed_step_numba",
    "windowed_step_numpy",
]

_BASIN = 2  # refinement iterations (±0.5 px each) after which a match must lie within 1 px of the sign match


_CONVERGED = 0.1  # px: a last refinement step this small means the refinement converged


_WINDOW_CUT = 3.0  # σ: the refinement's Gaussian windows are cut there (as good as OpenCV's 4 σ, and faster)


def refine_level(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    lev: Level,
    *,
    sigma: float,
    window: float,
    iterations: int,
    vertical: bool,
    left_gradients: bool = False,
) -> Level:
    """Gradient (Lucas-Kanade) refinement of the sub-pixel match on the ∇²G values themselves.

    The sign match is first smoothed where it is smooth (a 5 × 5 median, then a Gaussian wherever that
    changes it by less than half a pixel, so discontinuities stay sharp): a warp by a noisy field
    scrambles the window and cannot be corrected by it. Each iteration warps the right ∇²G image by the
    current ``(d, e)`` and solves, per pixel, the Gaussian-weighted least squares for the correction.
    A match that moves by a pixel or more from the sign match in the first two iterations is dropped,
    unless the last iteration moves it by less than 0.1 px (it converged).

    With ``left_gradients`` the equations take the gradients of the *left* ∇²G image instead of the warped
    right one's (the inverse compositional form of Baker and Matthews, for a translation): their window
    sums are made once, and each iteration warps one image and sums two products, not three and five.
    ``match`` uses it given a ``background``, where the bin's pixels start from their settled match: on
    five bench piles and eight held-out ones bad-2 1.881 -> 1.867 and 1.860 -> 1.829 %, the median error
    0.063 -> 0.061 px on both. Without one it is worse on the bin's walls, which start from the rounds'
    matches (five piles 4.88 -> 5.18 %), so the forward form stays there.
    """
    lg = laplacian_of_gaussian(left, sigma)
    rg = laplacian_of_gaussian(right, sigma)
    src = lg if left_gradients else rg
    gx = cv2.Sobel(src, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
    gy = cv2.Sobel(src, cv2.CV_32F, 0, 1, ksize=1, scale=0.5) if vertical else gx
    h, w = left.shape
    uu = np.arange(w, dtype=np.float32)[None, :]
    vv = np.arange(h, dtype=np.float32)[:, None]

    def blur(a: NDArray[np.float32], s: float) -> NDArray[np.float32]:
        k = 2 * math.ceil(_WINDOW_CUT * s) + 1
        return cv2.GaussianBlur(a, (k, k), s, borderType=cv2.BORDER_REFLECT_101)

    d0 = fill_nearest(np.nan_to_num(lev.disparity), lev.valid)
    e0 = fill_nearest(np.nan_to_num(lev.vertical), lev.valid) if vertical else np.zeros_like(d0)

    def smooth(f: NDArray[np.float32]) -> NDArray[np.float32]:
        med = cv2.medianBlur(np.ascontiguousarray(f, dtype=np.float32), 5)
        g = blur(med, 3.0)
        return np.where(np.abs(g - med) < 0.5, g, med)

    d = smooth(d0)
    e = smooth(e0) if vertical else e0
    fixed = None
    if left_gradients:  # the normal matrix is the left image's own: its window sums are made once
        fixed = tuple(blur(p, window) for p in ((gx * gx, gy * gy, gx * gy) if vertical else (gx * gx,)))
    near = lev.valid
    for it in range(iterations):
        if it == _BASIN:
            near = near & (np.abs(d - d0) < 1.0) & (np.abs(e - e0) < 1.0)
        d_prev, e_prev = d, e
        mx, my = uu - d, vv + e
        rw = cv2.remap(rg, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT_101)
        if left_gradients:
            # L(x + Δ) ≈ L + ∇L·Δ against the warped right image, Δ = (δd, -δe): the forward form's
            # equations with the left gradients in place of the warped right image's.
            ax, ay = gx, gy
        else:
            ax = cv2.remap(gx, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
            ay = cv2.remap(gy, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101) if vertical else ax
        if vertical and fixed is not None:
            r = lg - rw
            d, e = lk_step(d, e, fixed[0], blur(ax * r, window), fixed[1], fixed[2], blur(ay * r, window))
        elif vertical:
            d, e = lk_step(d, e, *(blur(p, window) for p in lk_products(lg, rw, ax, ay)))
        else:
            r = lg - rw  # r ≈ -ax δd
            sxx = fixed[0] if fixed is not None else blur(ax * ax, window)
            sxr = blur(ax * r, window)
            dd = np.where(sxx > 1e-30, -sxr / np.maximum(sxx, 1e-30), 0.0)
            d = d + np.clip(dd, -0.5, 0.5)
    if iterations <= _BASIN:
        near = near & (np.abs(d - d0) < 1.0) & (np.abs(e - e0) < 1.0)
    # A match the first iterations move by a pixel or more from the sign match is dropped unless the
    # refinement converged there. Keeping the sign match instead gives more matches but wrong ones (on
    # the five bench piles 1.8 % more of the pixels get a disparity, 29 % of those off by more than 2 px,
    # the map's other estimates 3 %: an elevation map for collision checks is better off not knowing).
    # The converged ones are nearly as good as the rest (same piles: 0.3–0.8 % of the pixels, 3–6 % of
    # them off by more than 2 px), and with the two further iterations the piles' maps have both fewer
    # holes (4.8 -> 4.0 % of the pixels) and fewer wrong matches (2.9 -> 2.7 %) than after two.
    converged = (np.abs(d - d_prev) < _CONVERGED) & (np.abs(e - e_prev) < _CONVERGED)
    valid = near | (lev.valid & converged)
    e_out = e if vertical else np.nan_to_num(lev.vertical)
    return Level(
        np.where(valid, d, np.nan).astype(np.float32), np.where(valid, e_out, np.nan).astype(np.float32),
        lev.agreement, lev.distinctiveness, valid, lev.signs, lev.consistent,
    )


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
            along_row(acc, ks, pad, d[v - lo])
            _product_row(left, right, d[v - lo], e, vertical, v, at, gr[v - lo], gg[v - lo])
        sr = np.empty(w, np.float32)
        sg = np.empty(w, np.float32)
        for v in range(v0, v1):
            _down_columns(gr, gg, lo, v, h, k, acc, acc2)
            along_row(acc, k, pad, sr)
            along_row(acc2, k, pad, sg)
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

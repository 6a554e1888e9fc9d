"""Gradient (Lucas-Kanade) refinement of sub-pixel matches on ∇²G images, with a vertical offset.

* :func:`refine_level`: the rounds' and semi-global methods' refinement of a scale's matches.
* :func:`lk_products` (:func:`lk_products_numba`, :func:`lk_products_numpy`) and :func:`lk_step`
  (:func:`lk_step_numba`, :func:`lk_step_numpy`): the five products of the gradients and the residual, and
  the 2 × 2 solve per pixel, one pass each.

Each pair has the same signature and the same float32 result.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.prism.fields import fill_nearest
from binpick.prism.filters import laplacian_of_gaussian
from binpick.prism.maps import Level

__all__ = [
    "lk_products", "lk_products_numba", "lk_products_numpy", "lk_step", "lk_step_numba", "lk_step_numpy",
    "refine_level",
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
    unless the last iteration moves it by less than 0.1 px (it converged). With ``vertical`` the
    vertical offset is solved for too; without it the level's own offsets, a height table's prediction
    (or none), are warped by as they are, and one equation a pixel is solved.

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
    # without ``vertical`` the level's own offsets (a height table's prediction) are warped by as they are
    ev = np.nan_to_num(lev.vertical)
    e0 = fill_nearest(ev, lev.valid) if vertical or ev.any() else np.zeros_like(d0)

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



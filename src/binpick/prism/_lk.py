"""Per-pixel algebra of the Lucas-Kanade refinement with a vertical offset, one pass per step.

Between the image warps and the Gaussian window sums (OpenCV's), the refinement forms five products
of the gradients and the residual, and solves a 2 × 2 system per pixel; as numpy expressions that is
some thirty whole-image operations an iteration.

* :func:`lk_products` (:func:`lk_products_numba`) and :func:`lk_products_numpy`;
* :func:`lk_step` (:func:`lk_step_numba`) and :func:`lk_step_numpy`.

Each pair has the same signature and the same float32 result.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

__all__ = ["lk_products", "lk_products_numba", "lk_products_numpy", "lk_step", "lk_step_numba", "lk_step_numpy"]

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

"""∇²G of both images of a pair at once, on both cores: a Gaussian blur, then the 5-point Laplacian.

OpenCV's separable filters run on one thread (in the wheels binpick installs), so a pair's two blurs took
twice one blur's time, or needed a second thread of Python that a core busy elsewhere delays. Here one
compiled call blurs both images, its threads taking bands of rows of either, and then takes the
Laplacian (:mod:`binpick.prism._laplace`) or its signs.

* :func:`pair_log` (:func:`pair_log_numba`) and :func:`pair_log_numpy`: the same signature and the same
  result. The blur adds each pair of symmetric taps before weighting it, down the columns and then along
  the rows, borders reflected without the edge pixel (OpenCV's default); with OpenCV's Gaussian weights
  (:func:`gaussian_kernel`) it is OpenCV's ``sepFilter2D`` up to the order of the sums.
* :func:`pair_halves` (:func:`pair_halves_numba`) and :func:`pair_halves_numpy`: both images' 2 × 2 block
  means, read as they are (an 8-bit pair needs no float copy for its first reduction).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.prism._borders import reflected
from binpick.prism._laplace import laplacian_numpy, laplacian_row, laplacian_signs_numpy
from binpick.prism._lk import _along_row
from binpick.prism.fields import block_sums

__all__ = [
    "gaussian_kernel", "pair_halves", "pair_halves_numba", "pair_halves_numpy", "pair_log", "pair_log_numba",
    "pair_log_numpy",
]

_F32 = NDArray[np.float32]
_CHUNKS = 8  # bands of rows of each image


def gaussian_kernel(sigma: float, cut: float = 3.0) -> _F32:
    """OpenCV's Gaussian weights (``getGaussianKernel``) of σ ``sigma`` px, cut at ``cut`` σ: ``2r + 1``
    float32 weights, ``r = max(1, ceil(cut σ))``."""
    r = max(1, math.ceil(cut * sigma))
    return cv2.getGaussianKernel(2 * r + 1, sigma, cv2.CV_32F).ravel()


def _blurred_numpy(image: NDArray, k: _F32) -> _F32:
    h, w = image.shape
    r = k.size // 2
    a = image.astype(np.float32)
    p = np.pad(a, ((r, r), (0, 0)), mode="reflect")
    cols = np.zeros_like(a)
    for t in range(r):
        cols += k[t] * (p[t : t + h] + p[2 * r - t : 2 * r - t + h])
    cols += k[r] * a
    p = np.pad(cols, ((0, 0), (r, r)), mode="reflect")
    out = np.zeros_like(a)
    for t in range(r):
        out += k[t] * (p[:, t : t + w] + p[:, 2 * r - t : 2 * r - t + w])
    out += k[r] * cols
    return out


def pair_log_numpy(left: NDArray, right: NDArray, k: _F32, signs: bool) -> tuple[NDArray, NDArray]:
    """∇²G of both images: the blur by the symmetric weights ``k``, then the 5-point Laplacian.

    Parameters
    ----------
    left, right : (H, W) ndarray
        The pair, of one integer or float dtype, finite.
    k : (2r + 1,) float32 ndarray
        Symmetric weights of the blur (:func:`gaussian_kernel`), applied down the columns, then along the
        rows, each pair of taps added before it is weighted; borders reflected without the edge pixel.
    signs : bool
        True: where the Laplacian is positive, ``(H + 2, W + 2)`` bool with a border of False
        (:func:`binpick.prism._laplace.laplacian_signs_numpy`). False: the Laplacian, ``(H, W)`` float32.

    Returns
    -------
    left's, right's : ndarray
    """
    k = np.asarray(k, np.float32)
    lap = laplacian_signs_numpy if signs else laplacian_numpy
    return lap(_blurred_numpy(left, k)), lap(_blurred_numpy(right, k))


@njit(cache=True, nogil=True)
def _blurred_rows(image, k, v0, v1, out, first):  # pragma: no cover - compiled
    """Rows ``v0 .. v1 - 1`` of the blur into ``out[v - first]``, in :func:`_blurred_numpy`'s order. Slices:
    the loops vectorise. The loop down the columns is :func:`binpick.prism._lk._down_column`'s, written out
    for the image's own dtype: through that function an 8-bit pair's signs took 1.19 ms, here 0.84 (640 × 480)."""
    h, w = image.shape
    r = k.size // 2
    acc = np.empty(w, np.float32)
    pad = np.empty(w + 2 * r, np.float32)
    for v in range(v0, v1):
        acc[:] = 0
        for t in range(r):
            a = image[reflected(v - r + t, h)]
            b = image[reflected(v + r - t, h)]
            kt = k[t]
            for u in range(w):
                acc[u] += kt * (np.float32(a[u]) + np.float32(b[u]))
        a = image[v]
        kt = k[r]
        for u in range(w):
            acc[u] += kt * np.float32(a[u])
        _along_row(acc, k, pad, out[v - first])


@njit(cache=True, nogil=True)
def _log_rows(image, k, signs, v0, v1, band, row, out):  # pragma: no cover - compiled
    """Rows ``v0 .. v1 - 1`` of the Laplacian of the blur (or its signs, into the bordered ``out``): the
    blurred rows ``v0 - 1 .. v1`` (reflected at the image's edges) made into ``band`` first, so that the
    blurred image is never written out whole."""
    h, w = image.shape
    first = max(v0 - 1, 0)
    last = min(v1 + 1, h)  # blurred rows first .. last - 1 into band[0 .. last - first - 1]
    _blurred_rows(image, k, first, last, band, first)
    zero = np.float32(0.0)
    for v in range(v0, v1):
        laplacian_row(band[reflected(v - 1, h) - first], band[v - first], band[reflected(v + 1, h) - first], row)
        if signs:
            o = out[v + 1, 1 : w + 1]
            for u in range(w):
                o[u] = np.uint8(row[u] > zero)
        else:
            o = out[v]
            for u in range(w):
                o[u] = row[u]


@njit(cache=True, nogil=True, parallel=True)
def _pair_log(left, right, k, signs, chunks, ol, orr):  # pragma: no cover - compiled
    h, w = left.shape
    for c in prange(2 * chunks):  # the bands of both images
        i = c % chunks
        v0, v1 = i * h // chunks, (i + 1) * h // chunks
        band = np.empty((v1 - v0 + 2, w), np.float32)
        row = np.empty(w, np.float32)
        if c < chunks:
            _log_rows(left, k, signs, v0, v1, band, row, ol)
        else:
            _log_rows(right, k, signs, v0, v1, band, row, orr)


def pair_log_numba(left: NDArray, right: NDArray, k: _F32, signs: bool) -> tuple[NDArray, NDArray]:
    """The compiled twin of :func:`pair_log_numpy` (same signature, same result)."""
    if left.shape != right.shape or left.dtype != right.dtype or left.ndim != 2 or left.size == 0:
        msg = (f"a pair of non-empty (H, W) images of one dtype, got {left.shape} {left.dtype} and "
               f"{right.shape} {right.dtype}")
        raise ValueError(msg)
    h, w = left.shape
    a, b = np.ascontiguousarray(left), np.ascontiguousarray(right)
    if signs:  # bytes (numba writes bools one by one), the border of False left zero
        ol, orr = np.zeros((h + 2, w + 2), np.uint8), np.zeros((h + 2, w + 2), np.uint8)
    else:  # every value written
        ol, orr = np.empty((h, w), np.float32), np.empty((h, w), np.float32)
    _pair_log(a, b, np.ascontiguousarray(k, dtype=np.float32), bool(signs), min(_CHUNKS, h), ol, orr)
    return (ol.view(np.bool_), orr.view(np.bool_)) if signs else (ol, orr)


pair_log = pair_log_numba


# --- the first step down the pyramid ---------------------------------------------------------------


def pair_halves_numpy(left: NDArray, right: NDArray) -> tuple[_F32, _F32]:
    """Both images' means over 2 × 2 blocks.

    Parameters
    ----------
    left, right : (H, W) ndarray
        The pair, of one integer or float dtype, finite; ``H`` and ``W`` even.

    Returns
    -------
    left's, right's : (H // 2, W // 2) float32 ndarray
        The block sums of the float32 images (:func:`binpick.prism.fields.block_sums`: ``(a + c) + (b + d)``
        for the top left, top right, bottom left and bottom right values) over 4. Of integer images below
        2^22 the sums are exact, so this is OpenCV's ``resize(INTER_AREA)`` by 2 of their float copies to the
        bit.
    """
    return _halves_numpy(left), _halves_numpy(right)


def _halves_numpy(image: NDArray) -> _F32:
    return block_sums(image.astype(np.float32)) * np.float32(0.25)


@njit(cache=True, nogil=True, parallel=True)
def _pair_halves(left, right, chunks, ol, orr):  # pragma: no cover - compiled
    hh, wh = ol.shape
    quarter = np.float32(0.25)
    for c in prange(2 * chunks):  # bands of rows of both images
        image, out = (left, ol) if c < chunks else (right, orr)
        i = c % chunks
        for y in range(i * hh // chunks, (i + 1) * hh // chunks):
            a, b, o = image[2 * y], image[2 * y + 1], out[y]
            for x in range(wh):
                first = np.float32(a[2 * x]) + np.float32(b[2 * x])
                o[x] = (first + (np.float32(a[2 * x + 1]) + np.float32(b[2 * x + 1]))) * quarter


def pair_halves_numba(left: NDArray, right: NDArray) -> tuple[_F32, _F32]:
    """The compiled twin of :func:`pair_halves_numpy` (same signature, same result)."""
    h, w = left.shape
    if left.shape != right.shape or left.dtype != right.dtype or h % 2 or w % 2 or left.size == 0:
        msg = (f"a pair of one dtype and of even size, got {left.shape} {left.dtype} and "
               f"{right.shape} {right.dtype}")
        raise ValueError(msg)
    ol, orr = np.empty((h // 2, w // 2), np.float32), np.empty((h // 2, w // 2), np.float32)
    _pair_halves(np.ascontiguousarray(left), np.ascontiguousarray(right), min(_CHUNKS, h // 2), ol, orr)
    return ol, orr


pair_halves = pair_halves_numba

"""∇²G filtering, image reduction and packed sign descriptors (Ikeuchi et al. 1986, sec. 2.2; Nishihara 1984).

The PRISM matcher does not match zero-crossing contours: it matches the *sign* of the image convolved
with a Laplacian of a Gaussian.

* :func:`laplacian_of_gaussian`, :func:`sigma_of_width`, :func:`reduce_image` (area averages).
* :func:`image_noise` (the image's noise, Immerkær 1996) and :func:`log_noise_gain` (how much of it the
  ∇²G operator passes): the signs too near zero to trust.
* :func:`pack_signs` (:func:`pack_rows`, :func:`row_windows`): every pixel gets the ``p × p`` signs of the
  patch around it as ``p * p / 64`` ``uint64`` words, so that the binary correlation of two patches is an
  XOR and a popcount per word.

Each compiled function has a numpy twin with the same signature and result; the tests check them.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.errors import InputError

__all__ = [
    "image_noise", "laplacian_of_gaussian", "log_noise_gain", "pack_rows", "pack_rows_numba", "pack_rows_numpy",
    "pack_signs", "reduce_image", "row_windows", "sigma_of_width",
]


def sigma_of_width(width: float) -> float:
    """Gaussian σ (px) of a ∇²G operator whose negative centre is ``width`` px across: ``w = 2√2 σ``."""
    return float(width) / (2.0 * math.sqrt(2.0))


def laplacian_of_gaussian(image: NDArray[np.float32], sigma: float) -> NDArray[np.float32]:
    """Convolve an image with ∇²G (exact, separable: ``G''(x) G(y) + G(x) G''(y)``).

    Parameters
    ----------
    image : (H, W) float32 ndarray
    sigma : float
        Gaussian standard deviation in pixels (> 0).

    Returns
    -------
    (H, W) float32 ndarray
        The filtered image; borders are reflected. The operator is scaled by ``σ²`` so that its
        response does not shrink with scale; only the sign matters for matching.
    """
    g, g2 = _log_kernels(sigma)
    src = np.ascontiguousarray(image, dtype=np.float32)
    border = cv2.BORDER_REFLECT_101
    a = cv2.sepFilter2D(src, cv2.CV_32F, g2, g, borderType=border)
    b = cv2.sepFilter2D(src, cv2.CV_32F, g, g2, borderType=border)
    return cv2.add(a, b)


def _log_kernels(sigma: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The 1-D Gaussian and ``σ² G''`` (zero DC) whose two outer products sum to the ∇²G operator."""
    if not sigma > 0:
        msg = f"∇²G needs a positive sigma, got {sigma}"
        raise InputError(msg)
    r = max(1, math.ceil(4.0 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    g2 = (x * x / sigma**2 - 1.0) * g  # σ² G''(x)
    g2 -= g2.mean() * g / g.mean()  # zero DC, so a constant image gives exactly 0 up to rounding
    return g.astype(np.float32), g2.astype(np.float32)


def log_noise_gain(sigma: float) -> float:
    """The standard deviation of :func:`laplacian_of_gaussian` of unit white noise: the operator's L2 norm.

    Parameters
    ----------
    sigma : float
        Gaussian standard deviation in pixels (> 0).

    Returns
    -------
    float
    """
    g, g2 = (k.astype(np.float64) for k in _log_kernels(sigma))
    return float(np.sqrt(np.sum((np.outer(g2, g) + np.outer(g, g2)) ** 2)))


_NOISE_BLOCK = 16  # px: the blocks whose noise estimates are ranked


_NOISE_PERCENTILE = 10.0  # the block ranked: a texture raises a block's estimate, the noise is in every one


def image_noise(image: NDArray[np.float32]) -> float:
    """The standard deviation of an image's noise, in its grey levels (Immerkær 1996), robust to texture.

    Immerkær's estimate is the mean absolute response to a 3 × 3 operator that cancels planes and
    second-order surfaces, ``σ = √(π/2) / 6 · mean |I ∗ N|``; an image's texture raises it too, so it is
    taken in ``16 × 16`` blocks and the tenth percentile of the blocks kept: the noise is in every block,
    the texture (a projected pattern, an edge) is not.

    Parameters
    ----------
    image : (H, W) float32 ndarray
        At least 3 × 3.

    Returns
    -------
    float
        σ of the noise; 0 for an image with none (a constant, or any plane).
    """
    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    src = np.ascontiguousarray(image, dtype=np.float32)
    r = np.abs(cv2.filter2D(src, cv2.CV_32F, k, borderType=cv2.BORDER_REFLECT_101))[1:-1, 1:-1]
    b = _NOISE_BLOCK
    hb, wb = max(1, r.shape[0] // b), max(1, r.shape[1] // b)
    blocks = cv2.resize(r[: hb * b, : wb * b] if min(r.shape) >= b else r, (wb, hb), interpolation=cv2.INTER_AREA)
    return float(np.percentile(blocks, _NOISE_PERCENTILE)) * math.sqrt(math.pi / 2.0) / 6.0


def pack_signs(signs: NDArray[np.bool_], *, patch: int = 16) -> NDArray[np.uint64]:
    """Pack the signs of the ``patch × patch`` window around every pixel into ``uint64`` words.

    Parameters
    ----------
    signs : (H, W) bool ndarray
        The sign of the ∇²G image (True where positive).
    patch : {8, 16, 32}
        Window side in pixels; the descriptor has ``patch**2`` bits.

    Returns
    -------
    (H, W, patch**2 // 64) uint64 ndarray
        Each word holds ``64 // patch`` window rows; samples outside the image are 0
        (layout: :func:`binpick.prism.filters.pack_rows_numpy`).
    """
    if patch not in (8, 16, 32):
        msg = f"patch must be 8, 16 or 32 pixels per side, got {patch}"
        raise InputError(msg)
    return pack_rows(np.asarray(signs, dtype=bool), patch)


_F32 = NDArray[np.float32]


def pack_rows_numpy(signs: NDArray[np.bool_], patch: int) -> NDArray[np.uint64]:
    """Packed sign descriptors of a ``patch × patch`` window (stride 1) around every pixel.

    Parameters
    ----------
    signs : (H, W) bool ndarray
    patch : {8, 16, 32}

    Returns
    -------
    (H, W, patch**2 // 64) uint64 ndarray
        Bit ``b`` of word ``q`` is the sign at row offset ``q * (64 // patch) + b // patch - patch // 2``
        and column offset ``b % patch - patch // 2``; samples outside the image are 0.
    """
    h, w = signs.shape
    half = patch // 2
    pad = patch
    s = np.zeros((h + 2 * pad, w + 2 * pad), dtype=np.uint64)
    s[pad : pad + h, pad : pad + w] = signs
    rows = np.zeros((h + 2 * pad, w), dtype=np.uint64)
    for j in range(patch):
        c0 = pad + j - half
        rows |= s[:, c0 : c0 + w] << np.uint64(j)
    per_word = 64 // patch
    words = patch * patch // 64
    out = np.zeros((h, w, words), dtype=np.uint64)
    for q in range(words):
        for r in range(per_word):
            r0 = pad + q * per_word + r - half
            out[:, :, q] |= rows[r0 : r0 + h] << np.uint64(r * patch)
    return out


@njit(cache=True, nogil=True, parallel=True)
def _row_windows(signs, half, out):  # pragma: no cover - compiled
    """``out[y + half, x]``: bit ``j`` is the sign at ``(y, x + j - half)`` (a ``2 half`` window), 0 outside."""
    h, w = signs.shape
    patch = 2 * half
    for y in prange(h):  # slide the window along the row
        acc = np.uint64(0)
        for j in range(patch):
            xx = j - half
            if 0 <= xx < w and signs[y, xx]:
                acc |= np.uint64(1) << np.uint64(j)
        out[y + half, 0] = acc
        for x in range(1, w):
            acc >>= np.uint64(1)
            xx = x + patch - 1 - half
            if xx < w and signs[y, xx]:
                acc |= np.uint64(1) << np.uint64(patch - 1)
            out[y + half, x] = acc


def row_windows(
    signs: NDArray[np.bool_], patch: int, dtype: type[np.unsignedinteger], *, pad_rows: int, pad_cols: int = 0
) -> NDArray[np.unsignedinteger]:
    """Each pixel's row of ``patch`` signs as one unsigned integer: bit ``j`` is column offset ``j - patch // 2``.

    Parameters
    ----------
    signs : (H, W) bool ndarray
    patch : {8, 16, 32}
    dtype : unsigned integer type of at least ``patch`` bits
    pad_rows, pad_cols : int
        Rows above and below (at least ``patch // 2``) and columns left and right of zeros.

    Returns
    -------
    (H + 2 pad_rows, W + 2 pad_cols) ndarray
        Pixel ``(y, x)`` at ``[y + pad_rows, x + pad_cols]``; samples outside the image are 0.
    """
    h, w = signs.shape
    half = patch // 2
    out = np.zeros((h + 2 * pad_rows, w + 2 * pad_cols), dtype)
    _row_windows(np.ascontiguousarray(signs, dtype=np.bool_), half, out[pad_rows - half :, pad_cols : pad_cols + w])
    return out


@njit(cache=True, nogil=True, parallel=True)
def _pack_rows_numba(rows, patch, out):  # pragma: no cover - compiled
    h = out.shape[0]
    w = out.shape[1]
    half = patch // 2
    per_word = 64 // patch
    words = patch * patch // 64
    # A descriptor word is per_word consecutive row words; every word of every pixel is one of these
    # stacks, so each is made once and copied (word q of row y is the stack starting at y + q per_word - half).
    n_stacks = h + 2 * patch - per_word + 1
    stacks = np.empty((n_stacks, w), dtype=np.uint64)
    for y in prange(n_stacks):
        for x in range(w):
            acc = rows[y, x]
            for r in range(1, per_word):
                acc |= rows[y + r, x] << np.uint64(r * patch)
            stacks[y, x] = acc
    for y in prange(h):
        for q in range(words):
            src = y + q * per_word - half + patch
            for x in range(w):
                out[y, x, q] = stacks[src, x]


def pack_rows_numba(signs: NDArray[np.bool_], patch: int) -> NDArray[np.uint64]:
    """The compiled twin of :func:`pack_rows_numpy` (same signature, same result)."""
    h, w = signs.shape
    out = np.empty((h, w, patch * patch // 64), dtype=np.uint64)
    # Row word (y, x) at rows[y + patch, x]: patch rows of zeros above and below.
    _pack_rows_numba(row_windows(signs, patch, np.uint64, pad_rows=patch), int(patch), out)
    return out


pack_rows = pack_rows_numba


def reduce_image(image: NDArray[np.float32], factor: int) -> NDArray[np.float32]:
    if factor == 1:
        return image
    h, w = image.shape
    return cv2.resize(image, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)

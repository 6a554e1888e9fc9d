"""∇²G filtering, image reduction and packed sign descriptors (Ikeuchi et al. 1986, sec. 2.2; Nishihara 1984).

The PRISM matcher does not match zero-crossing contours: it matches the *sign* of the image convolved
with a Laplacian of a Gaussian.

* :func:`laplacian_of_gaussian`, :func:`sigma_of_width`, :func:`reduce_image` (area averages).
* :func:`pack_signs` (:func:`pack_rows`, :func:`row_windows`): every pixel gets the ``p × p`` signs of the
  patch around it as ``p * p / 64`` ``uint64`` words, so that the binary correlation of two patches is an
  XOR and a popcount per word.
* :func:`pair_log` (:func:`pair_log_numba`, :func:`pair_log_numpy`): ∇²G of both images of a pair in one
  compiled call on both cores, a Gaussian blur (:func:`gaussian_kernel`, OpenCV's weights) and then the
  5-point Laplacian (:func:`laplacian_row`; :func:`laplacian_numpy`, :func:`laplacian_signs_numpy`) or its
  bordered signs.
* :func:`pair_halves` (:func:`pair_halves_numba`, :func:`pair_halves_numpy`): both images' 2 × 2 block means.
* :func:`reflected` (:func:`reflected_numpy`): indices past an edge reflected without repeating it
  (OpenCV's ``BORDER_REFLECT_101``), as every compiled filter here reads its borders;
  :func:`along_row`, a compiled row convolution.

Each compiled function has a numpy twin with the same signature and result; the tests check them.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.prism.fields import block_sums

__all__ = [
    "along_row", "gaussian_kernel", "laplacian_numpy", "laplacian_of_gaussian", "laplacian_row",
    "laplacian_signs_numpy", "pack_rows", "pack_rows_numba", "pack_rows_numpy", "pack_signs", "pair_halves",
    "pair_halves_numba", "pair_halves_numpy", "pair_log", "pair_log_numba", "pair_log_numpy", "reduce_image",
    "reflected", "reflected_numpy", "row_windows", "sigma_of_width",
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
    if not sigma > 0:
        msg = f"∇²G needs a positive sigma, got {sigma}"
        raise InputError(msg)
    r = max(1, math.ceil(4.0 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    g2 = (x * x / sigma**2 - 1.0) * g  # σ² G''(x)
    g2 -= g2.mean() * g / g.mean()  # zero DC, so a constant image gives exactly 0 up to rounding
    g32, g2_32 = g.astype(np.float32), g2.astype(np.float32)
    src = np.ascontiguousarray(image, dtype=np.float32)
    border = cv2.BORDER_REFLECT_101
    a = cv2.sepFilter2D(src, cv2.CV_32F, g2_32, g32, borderType=border)
    b = cv2.sepFilter2D(src, cv2.CV_32F, g32, g2_32, borderType=border)
    return cv2.add(a, b)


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


@njit(cache=True, nogil=True, inline="always")
def reflected(i, n):  # pragma: no cover - compiled
    """Index ``i`` reflected into ``0 .. n - 1`` (an image of one pixel: 0)."""
    if n == 1:
        return 0
    while i < 0 or i >= n:
        i = -i if i < 0 else 2 * n - 2 - i
    return i


def reflected_numpy(i: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """:func:`reflected` of every index in ``i``."""
    if n == 1:
        return np.zeros_like(i)
    i = np.array(i, copy=True)
    while ((i < 0) | (i >= n)).any():
        i = np.where(i < 0, -i, np.where(i >= n, 2 * n - 2 - i, i))
    return i


_F32 = NDArray[np.float32]


def laplacian_numpy(image: _F32) -> _F32:
    """The 5-point Laplacian ``f(u, v ± 1) + f(u ± 1, v) - 4 f(u, v)``.

    Parameters
    ----------
    image : (H, W) float32 ndarray

    Returns
    -------
    (H, W) float32 ndarray
        Borders reflected (``BORDER_REFLECT_101``).
    """
    p = np.pad(_checked(image), 1, mode="reflect")
    return (p[:-2, 1:-1] + p[2:, 1:-1]) + (p[1:-1, :-2] + p[1:-1, 2:]) - np.float32(4.0) * p[1:-1, 1:-1]


def laplacian_signs_numpy(image: _F32) -> NDArray[np.bool_]:
    """Where :func:`laplacian_numpy` is positive, with a one-pixel border of False: ``(H + 2, W + 2)`` bool."""
    lap = laplacian_numpy(image)
    out = np.zeros((lap.shape[0] + 2, lap.shape[1] + 2), np.bool_)
    out[1:-1, 1:-1] = lap > 0
    return out


@njit(cache=True, nogil=True)
def laplacian_row(up, centre, down, row):  # pragma: no cover - compiled
    """The Laplacian of the row ``centre`` into ``row``, ``up`` and ``down`` the rows beside it (already
    reflected at the image's edges): the inner columns in a loop the compiler vectorises."""
    w = centre.size
    four = np.float32(4.0)
    for u in range(1, w - 1):
        row[u] = (up[u] + down[u]) + (centre[u - 1] + centre[u + 1]) - four * centre[u]
    for u in (0, w - 1):
        row[u] = (up[u] + down[u]) + (centre[reflected(u - 1, w)] + centre[reflected(u + 1, w)]) - four * centre[u]


def _checked(image: _F32) -> _F32:
    a = np.ascontiguousarray(image, dtype=np.float32)
    if a.ndim != 2 or a.size == 0:
        msg = f"the Laplacian needs a non-empty (H, W) image, got shape {a.shape}"
        raise ValueError(msg)
    return a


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
        (:func:`binpick.prism.filters.laplacian_signs_numpy`). False: the Laplacian, ``(H, W)`` float32.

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
    the loops vectorise. The loop down the columns is :func:`binpick.prism.refinement._down_column`'s, written out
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
        along_row(acc, k, pad, out[v - first])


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


@njit(cache=True, nogil=True)
def along_row(cols, k, pad, out):  # pragma: no cover - compiled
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


def reduce_image(image: NDArray[np.float32], factor: int) -> NDArray[np.float32]:
    if factor == 1:
        return image
    h, w = image.shape
    return cv2.resize(image, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)

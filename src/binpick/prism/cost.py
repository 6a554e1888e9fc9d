"""The matching cost of the semi-global matcher: ∇²G sign descriptors and their Hamming distances.

Each pixel's descriptor is the ∇²G signs (Ikeuchi et al. 1986, sec. 2.2) of the ``7 × 9`` window around
it, 63 bits in one ``uint64``: a census-like binary descriptor of the band-passed image. The cost of a
left pixel at disparity ``d`` is the number of bits in which its descriptor differs from that of right
pixel ``(u - d, v + e)``, minimised over the few vertical offsets ``e`` searched around a per-pixel
prediction (a pair that is not quite rectified). Each pixel searches its own band of ``N`` disparities
from ``lo[v, u]``: the band a coarser scale guides it to.

* :func:`sign_descriptors` (:func:`sign_descriptors_numba`) and :func:`sign_descriptors_numpy`;
* :func:`band_costs` (:func:`band_costs_numba`) and :func:`band_costs_numpy`: the ``(H, W, N)`` costs;
* :func:`best_offsets` (:func:`best_offsets_numba`) and :func:`best_offsets_numpy`: the vertical offset
  that gives the cost at one chosen disparity per pixel;
* :func:`warped_costs` (:func:`warped_costs_numba`) and :func:`warped_costs_numpy`: the costs of bands
  that start at a fractional, per-pixel disparity ``base``, each candidate ``j`` matched against the right
  ∇²G image warped by the field ``base + j`` (a surface slanted in depth lines up under its window, as a
  smooth coarser answer predicts it).

Each pair has the same signature and the same result; the tests check that they agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = [
    "DESCRIPTOR_BITS", "FAR", "band_costs", "band_costs_numba", "band_costs_numpy", "best_offsets",
    "best_offsets_numba", "best_offsets_numpy", "sign_descriptors", "sign_descriptors_numba",
    "sign_descriptors_numpy", "warped_costs", "warped_costs_numba", "warped_costs_numpy",
]

_ROWS, _COLS = 7, 9
DESCRIPTOR_BITS = _ROWS * _COLS  # 63
FAR = DESCRIPTOR_BITS  # the cost of a candidate whose right pixel lies outside the image


@intrinsic
def popcount(typingctx, x):
    """The CPU's population count of an unsigned integer (LLVM ``ctpop``)."""
    sig = x(x)

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return sig, codegen


def sign_descriptors_numpy(signs: NDArray[np.bool_]) -> NDArray[np.uint64]:
    """Each pixel's ``7 × 9`` window of signs as the bits of one ``uint64`` (row-major, the window's first
    sign the lowest bit; borders replicated).

    Parameters
    ----------
    signs : (H, W) bool ndarray

    Returns
    -------
    (H, W) uint64 ndarray
    """
    h, w = signs.shape
    ry, rx = _ROWS // 2, _COLS // 2
    p = np.pad(signs, ((ry, ry), (rx, rx)), mode="edge").astype(np.uint64)
    out = np.zeros((h, w), np.uint64)
    bit = 0
    for dy in range(_ROWS):
        for dx in range(_COLS):
            out |= p[dy : dy + h, dx : dx + w] << np.uint64(bit)
            bit += 1
    return out


@njit(cache=True, nogil=True, parallel=True)
def _descriptors(signs, out):  # pragma: no cover - compiled
    h, w = signs.shape
    ry, rx = _ROWS // 2, _COLS // 2
    rows = np.empty((h, w), np.uint64)  # each pixel's 9 signs along its row
    for v in prange(h):
        for u in range(w):
            acc = np.uint64(0)
            for dx in range(_COLS):
                x = min(max(u + dx - rx, 0), w - 1)
                if signs[v, x]:
                    acc |= np.uint64(1) << np.uint64(dx)
            rows[v, u] = acc
    for v in prange(h):
        for u in range(w):
            acc = np.uint64(0)
            for dy in range(_ROWS):
                y = min(max(v + dy - ry, 0), h - 1)
                acc |= rows[y, u] << np.uint64(dy * _COLS)
            out[v, u] = acc


def sign_descriptors_numba(signs: NDArray[np.bool_]) -> NDArray[np.uint64]:
    """The compiled twin of :func:`sign_descriptors_numpy`."""
    out = np.empty(signs.shape, np.uint64)
    _descriptors(np.ascontiguousarray(signs, dtype=np.bool_), out)
    return out


def _popcount_numpy(x: NDArray[np.uint64]) -> NDArray[np.int64]:
    b = np.unpackbits(np.ascontiguousarray(x)[..., None].view(np.uint8), axis=-1)
    return b.sum(axis=-1, dtype=np.int64)


def band_costs_numpy(
    left: NDArray[np.uint64], right: NDArray[np.uint64], lo: NDArray[np.int32], n: int,
    offsets: NDArray[np.int32], vertical_range: int,
) -> NDArray[np.uint8]:
    """Hamming costs of each left pixel over its band of disparities.

    Parameters
    ----------
    left, right : (H, W) uint64 ndarray
        Descriptors (:func:`sign_descriptors_numpy`).
    lo : (H, W) int32 ndarray
        The first disparity of each pixel's band.
    n : int
        Candidates per band: disparities ``lo .. lo + n - 1``.
    offsets : (H, W) int32 ndarray
        The predicted vertical offset of each pixel: offsets ``offsets ± vertical_range`` are searched.
    vertical_range : int

    Returns
    -------
    (H, W, n) uint8 ndarray
        The least Hamming distance over the offsets searched; :data:`FAR` where the right pixel lies
        outside the image at every offset.
    """
    h, w = left.shape
    vv, uu = np.mgrid[0:h, 0:w]
    out = np.full((h, w, n), FAR, np.uint8)
    for j in range(n):
        ur = uu - (lo + j)
        for e in range(-vertical_range, vertical_range + 1):
            vr = vv + offsets + e
            inside = (ur >= 0) & (ur < w) & (vr >= 0) & (vr < h)
            c = np.full((h, w), FAR, np.int64)
            c[inside] = _popcount_numpy(left[inside] ^ right[vr[inside], ur[inside]])
            out[..., j] = np.minimum(out[..., j], c)
    return out


@njit(cache=True, nogil=True, parallel=True)
def _band_costs(left, right, lo, n, offsets, vr, out):  # pragma: no cover - compiled
    h, w = left.shape
    for v in prange(h):
        for u in range(w):
            dl = left[v, u]
            for j in range(n):
                out[v, u, j] = FAR
            for e in range(-vr, vr + 1):
                y = v + offsets[v, u] + e
                if y < 0 or y >= h:
                    continue
                for j in range(n):
                    x = u - lo[v, u] - j
                    if x >= 0 and x < w:
                        c = popcount(dl ^ right[y, x])
                        if c < out[v, u, j]:
                            out[v, u, j] = c


def band_costs_numba(
    left: NDArray[np.uint64], right: NDArray[np.uint64], lo: NDArray[np.int32], n: int,
    offsets: NDArray[np.int32], vertical_range: int,
) -> NDArray[np.uint8]:
    """The compiled twin of :func:`band_costs_numpy`."""
    out = np.empty((*left.shape, n), np.uint8)
    c = np.ascontiguousarray
    _band_costs(c(left), c(right), c(lo, dtype=np.int32), int(n), c(offsets, dtype=np.int32), int(vertical_range),
                out)
    return out


def best_offsets_numpy(
    left: NDArray[np.uint64], right: NDArray[np.uint64], disparity: NDArray[np.int32], offsets: NDArray[np.int32],
    vertical_range: int,
) -> NDArray[np.int32]:
    """The vertical offset (of ``offsets ± vertical_range``, the first of equals) that gives each pixel's
    cost at its whole-pixel ``disparity``; ``offsets`` itself where no right pixel lies inside."""
    h, w = left.shape
    vv, uu = np.mgrid[0:h, 0:w]
    ur = uu - disparity
    best = np.full((h, w), FAR + 1, np.int64)
    out = np.asarray(offsets, np.int32).copy()
    for e in range(-vertical_range, vertical_range + 1):
        vr = vv + offsets + e
        inside = (ur >= 0) & (ur < w) & (vr >= 0) & (vr < h)
        c = np.full((h, w), FAR + 1, np.int64)
        c[inside] = _popcount_numpy(left[inside] ^ right[vr[inside], ur[inside]])
        better = c < best
        best = np.where(better, c, best)
        out = np.where(better, offsets + e, out).astype(np.int32)
    return out


@njit(cache=True, nogil=True, parallel=True)
def _best_offsets(left, right, disparity, offsets, vr, out):  # pragma: no cover - compiled
    h, w = left.shape
    for v in prange(h):
        for u in range(w):
            out[v, u] = offsets[v, u]
            best = FAR + 1
            x = u - disparity[v, u]
            if x < 0 or x >= w:
                continue
            for e in range(-vr, vr + 1):
                y = v + offsets[v, u] + e
                if y >= 0 and y < h:
                    c = popcount(left[v, u] ^ right[y, x])
                    if c < best:
                        best = c
                        out[v, u] = offsets[v, u] + e


def best_offsets_numba(
    left: NDArray[np.uint64], right: NDArray[np.uint64], disparity: NDArray[np.int32], offsets: NDArray[np.int32],
    vertical_range: int,
) -> NDArray[np.int32]:
    """The compiled twin of :func:`best_offsets_numpy`."""
    out = np.empty(left.shape, np.int32)
    c = np.ascontiguousarray
    _best_offsets(c(left), c(right), c(disparity, dtype=np.int32), c(offsets, dtype=np.int32), int(vertical_range),
                  out)
    return out


def _bilinear_numpy(image: NDArray[np.float32], x: NDArray, y: NDArray) -> tuple[NDArray, NDArray[np.bool_]]:
    """``image`` at ``(x, y)`` (float64 bilinear), and whether the point lies inside."""
    h, w = image.shape
    inside = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    xc, yc = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
    x0 = np.minimum(np.floor(xc).astype(np.int64), w - 2 if w > 1 else 0)
    y0 = np.minimum(np.floor(yc).astype(np.int64), h - 2 if h > 1 else 0)
    fx, fy = xc - x0, yc - y0
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    im = image.astype(np.float64)
    top = (1.0 - fx) * im[y0, x0] + fx * im[y0, x1]
    bottom = (1.0 - fx) * im[y1, x0] + fx * im[y1, x1]
    return (1.0 - fy) * top + fy * bottom, inside


def warped_costs_numpy(
    left: NDArray[np.uint64], right_log: NDArray[np.float32], base: NDArray[np.float32], n: int,
    offsets: NDArray[np.float32], vertical_range: int,
) -> NDArray[np.uint8]:
    """Hamming costs of each left pixel against the right ∇²G image warped by each candidate's field.

    Parameters
    ----------
    left : (H, W) uint64 ndarray
        Left descriptors (:func:`sign_descriptors_numpy`).
    right_log : (H, W) float32 ndarray
        The right image's ∇²G.
    base : (H, W) float32 ndarray
        Candidate ``j`` of pixel ``(u, v)`` is disparity ``base + j``: the right ∇²G sampled (bilinear) at
        ``(u - base - j, v + offsets + e)`` over the whole image gives the warped signs whose descriptors
        are compared.
    n : int
    offsets : (H, W) float32 ndarray
        Vertical offsets of the warp, px; whole offsets ``e`` in ``-vertical_range .. vertical_range`` are
        added and the least cost kept.
    vertical_range : int

    Returns
    -------
    (H, W, n) uint8 ndarray
        :data:`FAR` where the warped point of the pixel itself lies outside the right image.
    """
    h, w = left.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    out = np.full((h, w, n), FAR, np.uint8)
    for j in range(n):
        for e in range(-vertical_range, vertical_range + 1):
            val, inside = _bilinear_numpy(right_log, uu - base.astype(np.float64) - j,
                                          vv + offsets.astype(np.float64) + e)
            c = _popcount_numpy(left ^ sign_descriptors_numpy(val > 0))
            c = np.where(inside, c, FAR)
            out[..., j] = np.minimum(out[..., j], c)
    return out


@njit(cache=True, nogil=True)
def _bilinear(image, x, y):  # pragma: no cover - compiled
    h, w = image.shape
    inside = x >= 0 and x <= w - 1 and y >= 0 and y <= h - 1
    xc = min(max(x, 0.0), w - 1.0)
    yc = min(max(y, 0.0), h - 1.0)
    x0 = min(np.int64(np.floor(xc)), w - 2 if w > 1 else 0)
    y0 = min(np.int64(np.floor(yc)), h - 2 if h > 1 else 0)
    fx, fy = xc - x0, yc - y0
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    top = (1.0 - fx) * np.float64(image[y0, x0]) + fx * np.float64(image[y0, x1])
    bottom = (1.0 - fx) * np.float64(image[y1, x0]) + fx * np.float64(image[y1, x1])
    return (1.0 - fy) * top + fy * bottom, inside


@njit(cache=True, nogil=True, parallel=True)
def _warped_costs(left, right_log, base, n, offsets, vr, signs, inside, desc, out):  # pragma: no cover
    h, w = left.shape
    for v in prange(h):
        for u in range(w):
            for j in range(n):
                out[v, u, j] = FAR
    for j in range(n):
        for e in range(-vr, vr + 1):
            for v in prange(h):
                for u in range(w):
                    val, ok = _bilinear(right_log, u - np.float64(base[v, u]) - j, v + np.float64(offsets[v, u]) + e)
                    signs[v, u] = val > 0
                    inside[v, u] = ok
            _descriptors(signs, desc)
            for v in prange(h):
                for u in range(w):
                    if inside[v, u]:
                        c = popcount(left[v, u] ^ desc[v, u])
                        if c < out[v, u, j]:
                            out[v, u, j] = c


def warped_costs_numba(
    left: NDArray[np.uint64], right_log: NDArray[np.float32], base: NDArray[np.float32], n: int,
    offsets: NDArray[np.float32], vertical_range: int,
) -> NDArray[np.uint8]:
    """The compiled twin of :func:`warped_costs_numpy`."""
    h, w = left.shape
    out = np.empty((h, w, n), np.uint8)
    c = np.ascontiguousarray
    _warped_costs(c(left), c(right_log, dtype=np.float32), c(base, dtype=np.float32), int(n),
                  c(offsets, dtype=np.float32), int(vertical_range), np.empty((h, w), np.bool_),
                  np.empty((h, w), np.bool_), np.empty((h, w), np.uint64), out)
    return out


sign_descriptors = sign_descriptors_numba
band_costs = band_costs_numba
best_offsets = best_offsets_numba
warped_costs = warped_costs_numba

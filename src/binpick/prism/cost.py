"""The matching cost of the semi-global matcher: ∇²G sign descriptors and their Hamming distances.

Each pixel's descriptor is the ∇²G signs (Ikeuchi et al. 1986, sec. 2.2) of the ``7 × 9`` window around
it, 63 bits in one ``uint64``: a census-like binary descriptor of the band-passed image. The cost of a
left pixel at disparity ``d`` is the number of bits in which its descriptor differs from that of right
pixel ``(u - d, v + e)``, minimised over the few vertical offsets ``e`` searched around a per-pixel
prediction (a pair that is not quite rectified). Each pixel searches its own band of ``N`` disparities
from ``lo[v, u]``: the band a coarser scale guides it to (the right image then warped by the coarser
answer, and ``d`` the residual disparity left).

* :func:`sign_descriptors` (:func:`sign_descriptors_numba`) and :func:`sign_descriptors_numpy`;
* :func:`band_costs` (:func:`band_costs_numba`) and :func:`band_costs_numpy`: the ``(H, W, N)`` costs.

Each pair has the same signature and the same result; the tests check that they agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = [
    "DESCRIPTOR_BITS", "FAR", "band_costs", "band_costs_numba", "band_costs_numpy", "sign_descriptors",
    "sign_descriptors_numba", "sign_descriptors_numpy",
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
    offsets: NDArray[np.int32], vertical_range: int, seen: NDArray[np.bool_],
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
    seen : (H, W) bool ndarray
        The right pixels that hold a point of the right image (a warped image's are not all).

    Returns
    -------
    (H, W, n) uint8 ndarray
        The least Hamming distance over the offsets searched; :data:`FAR` where the right pixel lies
        outside the image or is not ``seen`` at every offset.
    """
    h, w = left.shape
    vv, uu = np.mgrid[0:h, 0:w]
    out = np.full((h, w, n), FAR, np.uint8)
    for j in range(n):
        ur = uu - (lo + j)
        for e in range(-vertical_range, vertical_range + 1):
            vr = vv + offsets + e
            inside = (ur >= 0) & (ur < w) & (vr >= 0) & (vr < h)
            inside[inside] = seen[vr[inside], ur[inside]]
            c = np.full((h, w), FAR, np.int64)
            c[inside] = _popcount_numpy(left[inside] ^ right[vr[inside], ur[inside]])
            out[..., j] = np.minimum(out[..., j], c)
    return out


@njit(cache=True, nogil=True, parallel=True)
def _band_costs(left, right, lo, n, offsets, vr, seen, out):  # pragma: no cover - compiled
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
                    if x >= 0 and x < w and seen[y, x]:
                        c = popcount(dl ^ right[y, x])
                        if c < out[v, u, j]:
                            out[v, u, j] = c


def band_costs_numba(
    left: NDArray[np.uint64], right: NDArray[np.uint64], lo: NDArray[np.int32], n: int,
    offsets: NDArray[np.int32], vertical_range: int, seen: NDArray[np.bool_],
) -> NDArray[np.uint8]:
    """The compiled twin of :func:`band_costs_numpy`."""
    out = np.empty((*left.shape, n), np.uint8)
    c = np.ascontiguousarray
    _band_costs(c(left), c(right), c(lo, dtype=np.int32), int(n), c(offsets, dtype=np.int32), int(vertical_range),
                c(seen, dtype=np.bool_), out)
    return out


sign_descriptors = sign_descriptors_numba
band_costs = band_costs_numba

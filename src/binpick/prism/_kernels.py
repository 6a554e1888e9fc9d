"""Binary correlation of packed sign descriptors: a numba kernel and its plain numpy reference.

Both functions have the same signature and give the same result (STYLE.md rule 4); ``tests`` check it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, types
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = ["correlate", "correlate_numba", "correlate_numpy"]


@intrinsic
def _popcount(typingctx, x):  # noqa: ARG001 - numba's intrinsic protocol
    """The CPU's population count of a ``uint64`` (LLVM ``ctpop``)."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        return builder.ctpop(args[0])

    return sig, codegen


def correlate_numpy(
    left: NDArray[np.uint64],
    right: NDArray[np.uint64],
    d_lo: NDArray[np.int32],
    n_d: int,
    e_lo: NDArray[np.int32],
    n_e: int,
) -> NDArray[np.int16]:
    """Sign agreement of every left patch with right patches at a band of disparities and vertical offsets.

    Parameters
    ----------
    left, right : (H, W, K) uint64 ndarray
        Packed sign descriptors (:func:`binpick.prism.filters.pack_signs`) of the left and right image.
    d_lo : (H, W) int32 ndarray
        First candidate disparity of each left pixel; candidates are ``d_lo + i`` for ``i < n_d``.
    n_d : int
        Number of candidate disparities.
    e_lo : (H, W) int32 ndarray
        First candidate vertical offset of each pixel; candidates are ``e_lo + j`` for ``j < n_e``.
    n_e : int
        Number of candidate vertical offsets.

    Returns
    -------
    (H, W, n_e, n_d) int16 ndarray
        Number of agreeing sign bits (0 .. 64 K) of left ``(u, v)`` and right ``(u - d, v + e)``;
        -1 where the right pixel falls outside the image.
    """
    h, w, k = left.shape
    out = np.full((h, w, n_e, n_d), -1, dtype=np.int16)
    vv, uu = np.mgrid[0:h, 0:w]
    nbits = 64 * k
    for j in range(n_e):
        vr = vv + e_lo + j
        for i in range(n_d):
            ur = uu - (d_lo + i)
            ok = (vr >= 0) & (vr < h) & (ur >= 0) & (ur < w)
            x = left[ok] ^ right[vr[ok], ur[ok]]
            # popcount of uint64 words: bytes, then a table.
            pc = np.unpackbits(x.view(np.uint8).reshape(x.shape[0], -1), axis=1).sum(axis=1)
            out[ok, j, i] = (nbits - pc).astype(np.int16)
    return out


@njit(parallel=True, cache=True, nogil=True)
def _correlate_numba(left, right, d_lo, n_d, e_lo, n_e, out):  # pragma: no cover - compiled
    h, w, k = left.shape
    nbits = 64 * k
    for v in prange(h):
        for u in range(w):
            for j in range(n_e):
                vr = v + e_lo[v, u] + j
                if vr < 0 or vr >= h:
                    for i in range(n_d):
                        out[v, u, j, i] = -1
                    continue
                for i in range(n_d):
                    ur = u - (d_lo[v, u] + i)
                    if ur < 0 or ur >= w:
                        out[v, u, j, i] = -1
                        continue
                    pc = 0
                    for q in range(k):
                        pc += _popcount(left[v, u, q] ^ right[vr, ur, q])
                    out[v, u, j, i] = nbits - pc


def correlate_numba(
    left: NDArray[np.uint64],
    right: NDArray[np.uint64],
    d_lo: NDArray[np.int32],
    n_d: int,
    e_lo: NDArray[np.int32],
    n_e: int,
) -> NDArray[np.int16]:
    """The compiled twin of :func:`correlate_numpy` (same signature, same result)."""
    h, w, _ = left.shape
    out = np.empty((h, w, n_e, n_d), dtype=np.int16)
    _correlate_numba(
        np.ascontiguousarray(left), np.ascontiguousarray(right),
        np.ascontiguousarray(d_lo, dtype=np.int32), int(n_d),
        np.ascontiguousarray(e_lo, dtype=np.int32), int(n_e), out,
    )
    return out


correlate = correlate_numba

"""Binary correlation of packed ∇²G sign patches: the kernels of the rounds method and of settling on a backdrop.

* :func:`band_peaks` (:func:`band_peaks_numba`, :func:`band_peaks_numpy`): the correlation peak of each
  pixel over its own band of candidates, its sub-pixel position (:data:`EQUIANGULAR` or :data:`PARABOLA`),
  agreement and distinctiveness, without storing the volume (:func:`correlate_numpy`, the reference's).
* :func:`residual_peaks` (:func:`residual_peaks_numba`, :func:`residual_peaks_numpy`): on a warped pair,
  where every pixel searches the same residuals, the agreement of every patch at every residual as running
  sums down the columns of per-row XOR popcounts; forward and back peaks from one sweep.
* :func:`round_bands` (:func:`round_bands_numba`, :func:`round_bands_numpy`): which pixels a round searches,
  over which residuals.
* :func:`merge_round` (:func:`merge_round_numba`, :func:`merge_round_numpy`): a round's matches turned into
  disparities, tested, and merged with the matches kept from before, in one pass over the pixels.
* :func:`popcount`: the CPU's population count inside compiled code.

Each compiled function has a numpy twin with the same signature and result; the tests check them.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from numba import njit, prange
from numba.extending import intrinsic
from numpy.typing import NDArray

from binpick.prism.filters import pack_rows_numpy, row_windows

__all__ = [
    "BACK_CANDIDATES", "EQUIANGULAR", "PARABOLA", "SETTLED", "WARPED_AGREEMENT", "Subpixel", "band_peaks",
    "band_peaks_numba", "band_peaks_numpy", "correlate_numpy", "merge_round", "merge_round_numba",
    "merge_round_numpy", "popcount", "popcount_numpy", "residual_peaks", "residual_peaks_numba",
    "residual_peaks_numpy", "round_bands", "round_bands_numba", "round_bands_numpy", "subpixel_one",
]

Subpixel = Literal["parabola", "equiangular"]
EQUIANGULAR = 0


PARABOLA = 1

WARPED_AGREEMENT = 0.15  # more agreement asked of the match on the warped pair than min_agreement
SETTLED = 0.5  # px: a match that a round moves by less has not changed
BACK_CANDIDATES = 5  # disparities of the left-right check's search around the negated residual


_F32 = NDArray[np.float32]


_Peaks = tuple[_F32, _F32, _F32, _F32, NDArray[np.bool_]]


@intrinsic
def popcount(typingctx, x):
    """The CPU's population count of an unsigned integer of any width (LLVM ``ctpop``)."""
    sig = x(x)

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return sig, codegen


def popcount_numpy(x: NDArray[np.uint64]) -> NDArray[np.int64]:
    """Population count of every ``uint64`` along the last axis, summed."""
    b = np.unpackbits(np.ascontiguousarray(x).view(np.uint8).reshape(*x.shape[:-1], -1), axis=-1)
    return b.sum(axis=-1, dtype=np.int64)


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
    for j in range(n_e):
        vr = vv + e_lo + j
        for i in range(n_d):
            ur = uu - (d_lo + i)
            ok = (vr >= 0) & (vr < h) & (ur >= 0) & (ur < w)
            pc = popcount_numpy(left[ok] ^ right[vr[ok], ur[ok]])
            out[ok, j, i] = (64 * k - pc).astype(np.int16)
    return out


def band_peaks_numpy(
    left: NDArray[np.uint64],
    right: NDArray[np.uint64],
    d_lo: NDArray[np.int32],
    d_n: NDArray[np.int32],
    e_lo: NDArray[np.int32],
    n_e: int,
    d_first: int,
    d_last: int,
    kind: int,
) -> _Peaks:
    """The correlation peak of every pixel over its own band of candidates.

    Parameters
    ----------
    left, right : (H, W, K) uint64 ndarray
        Packed sign descriptors.
    d_lo, d_n : (H, W) int32 ndarray
        Each pixel's candidate disparities ``d_lo .. d_lo + d_n - 1``; a pixel with ``d_n = 0`` is not
        searched (no candidate: NaN, not interior).
    e_lo : (H, W) int32 ndarray
        Each pixel's first candidate vertical offset.
    n_e : int
        Number of candidate vertical offsets.
    d_first, d_last : int
        A peak at a disparity outside ``d_first .. d_last`` is not interior (it may lie outside the range).
    kind : {0, 1}
        Sub-pixel fit: :data:`EQUIANGULAR` (V-shaped) or :data:`PARABOLA`.

    Returns
    -------
    disparity, vertical : (H, W) float32 ndarray
        Sub-pixel peak position (the vertical offset by a parabola); NaN where there is no candidate.
    agreement : (H, W) float32 ndarray
        Fraction of agreeing signs at the peak (0.5 = chance).
    distinctiveness : (H, W) float32 ndarray
        Peak agreement minus that of the best other local maximum over disparity (or of the lowest
        candidate, if there is no other maximum).
    interior : (H, W) bool ndarray
        The peak has both disparity neighbours inside the band and lies within ``d_first .. d_last``.
    """
    h, w, k = left.shape
    nbits = 64 * k
    n_d = max(1, int(d_n.max()))
    c = correlate_numpy(left, right, d_lo, n_d, e_lo, n_e).astype(np.float64)
    inband = np.arange(n_d)[None, None, :] < d_n[:, :, None]
    c[~np.broadcast_to(inband[:, :, None, :], c.shape)] = -1
    c[c < 0] = -np.inf
    flat = c.reshape(h, w, -1)
    kbest = flat.argmax(axis=2)  # first maximum in (e, d) order, as the compiled kernel
    j, i = np.divmod(kbest, n_d)
    vv, uu = np.mgrid[0:h, 0:w]
    best = flat[vv, uu, kbest]
    found = np.isfinite(best)
    cm = np.where(i > 0, c[vv, uu, j, np.maximum(i - 1, 0)], -np.inf)
    cp = np.where(i < n_d - 1, c[vv, uu, j, np.minimum(i + 1, n_d - 1)], -np.inf)
    d_int = d_lo + i
    interior = found & np.isfinite(cm) & np.isfinite(cp) & (d_int >= d_first) & (d_int <= d_last)
    dd = np.where(interior, _subpixel_numpy(cm, best, cp, kind), 0.0)
    em = np.where(j > 0, c[vv, uu, np.maximum(j - 1, 0), i], -np.inf)
    ep = np.where(j < n_e - 1, c[vv, uu, np.minimum(j + 1, n_e - 1), i], -np.inf)
    v_in = found & np.isfinite(em) & np.isfinite(ep)
    de = np.where(v_in, _subpixel_numpy(em, best, ep, PARABOLA), 0.0)
    curve = c.max(axis=2)
    pad = np.full((h, w, 1), -np.inf)
    lft = np.concatenate([pad, curve[:, :, :-1]], axis=2)
    rgt = np.concatenate([curve[:, :, 1:], pad], axis=2)
    local = (curve >= lft) & (curve >= rgt) & np.isfinite(curve)
    near = np.abs(np.arange(n_d)[None, None, :] - i[:, :, None]) <= 1
    others = np.where(local & ~near, curve, -np.inf).max(axis=2)
    lowest = np.where(np.isfinite(curve), curve, np.inf).min(axis=2)
    second = np.where(np.isfinite(others), others, lowest)
    agreement = np.where(found, best / nbits, 0.0).astype(np.float32)
    distinct = np.where(found, (best - second) / nbits, 0.0).astype(np.float32)
    disparity = np.where(found, d_int + dd, np.nan).astype(np.float32)
    vertical = np.where(found, e_lo + j + de, np.nan).astype(np.float32)
    return disparity, vertical, agreement, distinct, interior


def _subpixel_numpy(cm: NDArray, c0: NDArray, cp: NDArray, kind: int) -> NDArray[np.float64]:
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == PARABOLA:
            den = 2.0 * (2.0 * c0 - cm - cp)
        else:
            den = 2.0 * np.maximum(c0 - cm, c0 - cp)
        off = np.where(den > 0, (cp - cm) / den, 0.0)
    return np.clip(np.nan_to_num(off), -0.5, 0.5)


@njit(cache=True, nogil=True, inline="always")
def subpixel_one(cm, c0, cp, kind):  # pragma: no cover - compiled
    if kind == 1:
        den = 2.0 * (2.0 * c0 - cm - cp)
    else:
        den = 2.0 * max(c0 - cm, c0 - cp)
    if den <= 0:
        return 0.0
    off = (cp - cm) / den
    return min(0.5, max(-0.5, off))


@njit(cache=True, nogil=True, inline="always")
def _disagreeing(left, v, u, rr, ur, k):  # pragma: no cover - compiled
    """Disagreeing sign bits of left pixel ``(v, u)`` and pixel ``ur`` of the right row ``rr``."""
    if k == 4:  # the default 16-pixel patch, unrolled: a fifth faster than the loop
        return (
            popcount(left[v, u, 0] ^ rr[ur, 0]) + popcount(left[v, u, 1] ^ rr[ur, 1])
            + popcount(left[v, u, 2] ^ rr[ur, 2]) + popcount(left[v, u, 3] ^ rr[ur, 3])
        )
    pc = np.uint64(0)
    for q in range(k):
        pc += popcount(left[v, u, q] ^ rr[ur, q])
    return pc


@njit(cache=True, nogil=True)
def _band_peaks_row(
    left, right, v, d_lo, d_n, e_lo, n_e, d_first, d_last, kind, cost, curve, o_d, o_e, o_a, o_s, o_in
):  # pragma: no cover - compiled
    """Row ``v`` of :func:`band_peaks`; ``cost`` holds ``n_e × max(d_n)`` and ``curve`` ``max(d_n)`` entries.

    A function of its own, not the body of the ``prange`` loop: numba optimises it as well as serial code
    (the loop body inlined into the parallel region ran a quarter slower).
    """
    h, w, k = left.shape
    nbits = 64 * k
    for u in range(w):
        nd = d_n[v, u]
        best = -1
        bi = 0
        bj = 0
        if nd > 0:  # a pixel not searched skips it all: the loops below cost ~10 ns a pixel even empty
            dl = d_lo[v, u]
            el = e_lo[v, u]
            # Candidates whose right pixel u - dl - i lies in the image.
            i0 = min(nd, max(0, u - dl - w + 1))
            i1 = max(i0, min(nd, u - dl + 1))
            for j in range(n_e):
                vr = v + el + j
                row = j * nd
                if vr < 0 or vr >= h:
                    for i in range(nd):
                        cost[row + i] = -1
                    continue
                for i in range(i0):
                    cost[row + i] = -1
                for i in range(i1, nd):
                    cost[row + i] = -1
                rr = right[vr]
                for i in range(i0, i1):
                    c = nbits - np.int32(_disagreeing(left, v, u, rr, u - dl - i, k))
                    cost[row + i] = c
                    if c > best:
                        best = c
                        bi = i
                        bj = j
        if best < 0:
            o_d[v, u] = np.nan
            o_e[v, u] = np.nan
            o_a[v, u] = 0.0
            o_s[v, u] = 0.0
            o_in[v, u] = False
            continue
        at = bj * nd + bi
        cm = cost[at - 1] if bi > 0 else -1
        cp = cost[at + 1] if bi < nd - 1 else -1
        dint = dl + bi
        inside = cm >= 0 and cp >= 0 and dint >= d_first and dint <= d_last
        dd = subpixel_one(float(cm), float(best), float(cp), kind) if inside else 0.0
        em = cost[at - nd] if bj > 0 else -1
        ep = cost[at + nd] if bj < n_e - 1 else -1
        de = subpixel_one(float(em), float(best), float(ep), 1) if (em >= 0 and ep >= 0) else 0.0
        for i in range(nd):
            m = cost[i]
            for j in range(1, n_e):
                m = max(m, cost[j * nd + i])
            curve[i] = m
        other = -1
        lowest = nbits + 1
        for i in range(nd):
            ci = curve[i]
            if ci < 0:
                continue
            if ci < lowest:
                lowest = ci
            if abs(i - bi) <= 1:
                continue
            lft = curve[i - 1] if i > 0 else -1
            rgt = curve[i + 1] if i < nd - 1 else -1
            if ci >= lft and ci >= rgt and ci > other:
                other = ci
        second = other if other >= 0 else lowest
        o_d[v, u] = dint + dd
        o_e[v, u] = el + bj + de
        o_a[v, u] = best / nbits
        o_s[v, u] = (best - second) / nbits
        o_in[v, u] = inside


@njit(cache=True, nogil=True, parallel=True)
def _band_peaks_numba(
    left, right, d_lo, d_n, e_lo, n_e, d_first, d_last, kind, n_max, o_d, o_e, o_a, o_s, o_in
):  # pragma: no cover - compiled
    for v in prange(left.shape[0]):  # rows are independent
        cost = np.empty(n_e * n_max, dtype=np.int32)  # cost[j * nd + i]: offset e_lo + j, disparity d_lo + i
        curve = np.empty(n_max, dtype=np.int32)
        _band_peaks_row(
            left, right, v, d_lo, d_n, e_lo, n_e, d_first, d_last, kind, cost, curve, o_d, o_e, o_a, o_s, o_in
        )


def band_peaks_numba(
    left: NDArray[np.uint64],
    right: NDArray[np.uint64],
    d_lo: NDArray[np.int32],
    d_n: NDArray[np.int32],
    e_lo: NDArray[np.int32],
    n_e: int,
    d_first: int,
    d_last: int,
    kind: int,
) -> _Peaks:
    """The compiled twin of :func:`band_peaks_numpy` (same signature, same result)."""
    h, w, _ = left.shape
    outs = [np.empty((h, w), np.float32) for _ in range(4)] + [np.empty((h, w), np.bool_)]
    d_n = np.ascontiguousarray(d_n, dtype=np.int32)
    _band_peaks_numba(
        np.ascontiguousarray(left), np.ascontiguousarray(right),
        np.ascontiguousarray(d_lo, dtype=np.int32), d_n, np.ascontiguousarray(e_lo, dtype=np.int32),
        int(n_e), int(d_first), int(d_last), int(kind), max(1, int(d_n.max())), *outs,
    )
    return outs[0], outs[1], outs[2], outs[3], outs[4]


band_peaks = band_peaks_numba


_Sweep = tuple[_F32, _F32, _F32, NDArray[np.bool_], _F32]


_WORD = {8: np.uint8, 16: np.uint16, 32: np.uint32}


def residual_peaks_numpy(
    left: NDArray[np.bool_],
    right: NDArray[np.bool_],
    lo: NDArray[np.int32],
    n: NDArray[np.int32],
    d_first: int,
    d_last: int,
    kind: int,
    patch: int,
    back: int,
) -> _Sweep:
    """Each left pixel's correlation peak over its band, and the back match of each right pixel.

    Parameters
    ----------
    left, right : (H, W) bool ndarray
        Signs of the ∇²G images of the left and the (warped) right image.
    lo, n : (H, W) int32 ndarray
        Each left pixel's candidate residuals ``lo .. lo + n - 1`` (left ``(u, v)`` against right
        ``(u - r, v)``); ``n = 0``: not searched.
    d_first, d_last : int
        A peak outside ``d_first .. d_last`` is not interior (forward and back alike).
    kind : {0, 1}
        Sub-pixel fit of the forward peak (:data:`~binpick.prism.correlation.EQUIANGULAR` or ``PARABOLA``);
        the back peak is fitted by a parabola.
    patch : {8, 16, 32}
        Side of the correlation patch, pixels.
    back : int
        Candidates of the back match: right pixel ``u`` against left ``u - d'`` for the ``back``
        disparities ``d'`` from ``-rint(r) - back // 2``, ``r`` the forward peak at pixel ``u`` (0 where
        there is none).

    Returns
    -------
    residual : (H, W) float32 ndarray
        Sub-pixel forward peak, pixels; NaN where there is no candidate.
    agreement, distinctiveness : (H, W) float32 ndarray
        As :func:`~binpick.prism.correlation.band_peaks_numpy` gives them.
    interior : (H, W) bool ndarray
        The forward peak has both neighbours in its band and lies within ``d_first .. d_last``.
    back_disparity : (H, W) float32 ndarray
        Sub-pixel back peak ``d'``; NaN where it is not interior.
    """
    dl, dr = pack_rows_numpy(left, patch), pack_rows_numpy(right, patch)
    zero = np.zeros(left.shape, np.int32)
    d, _, agreement, distinct, interior = band_peaks_numpy(dl, dr, lo, n, zero, 1, d_first, d_last, kind)
    start = (-np.rint(np.where(np.isnan(d), 0, d)) - back // 2).astype(np.int32)
    count = np.full(left.shape, back, np.int32)
    db, _, _, _, inside = band_peaks_numpy(dr, dl, start, count, zero, 1, d_first, d_last, PARABOLA)
    return d, agreement, distinct, interior, np.where(inside, db, np.float32(np.nan)).astype(np.float32)


@njit(cache=True, nogil=True)
def _band_range(lo, n):  # pragma: no cover - compiled
    """Smallest and largest candidate of all searched pixels (0, 0 if none is searched)."""
    first, last, seen = 0, 0, False
    for v in range(lo.shape[0]):
        for u in range(lo.shape[1]):
            if n[v, u] > 0:
                a, b = lo[v, u], lo[v, u] + n[v, u] - 1
                if not seen:
                    first, last, seen = a, b, True
                else:
                    first, last = min(first, a), max(last, b)
    return first, last


@njit(cache=True, nogil=True)
def _row_peaks(
    sums, base, step, klo, khi, r_min, nbits, d_first, d_last, kind, v, scratch, o_d, o_a, o_s, o_in
):  # pragma: no cover - compiled
    """Peaks of row ``v`` over ``k`` of ``c_k(u) = nbits - sums[k, base + u + step k]``, ``klo <= k < khi``.

    ``step = 0``: the forward search, candidate residual ``r_min + k``. ``step = 1``: the back search,
    candidate disparity ``-(r_min + k)`` (descending in ``k``, so ties go to the larger ``k`` and the
    neighbours swap, as :func:`band_peaks_numpy` scans ascending disparities). Written as selects over
    whole rows of ``int16`` so that the compiler vectorises every loop.
    """
    n_r = sums.shape[0]
    w = klo.shape[0]
    best, bk, cm, cp, other, lowest, cprev, ccur = scratch
    none = np.int16(-1)
    big = np.int16(nbits + 1)
    full = np.int16(nbits)
    for u in range(w):
        best[u] = none
        bk[u] = 0
        cm[u] = none
        cp[u] = none
        other[u] = none
        lowest[u] = big
        cprev[u] = none
    for k in range(n_r):
        s = sums[k, base + step * k : base + step * k + w]
        kk = np.int16(k)
        if step == 0:
            for u in range(w):
                x, b, kb = np.int16(full - s[u]), best[u], bk[u]
                c = x if (kk >= klo[u]) & (kk < khi[u]) else none
                m = c > b
                best[u] = c if m else b
                bk[u] = kk if m else kb
        else:
            for u in range(w):
                x, b, kb = np.int16(full - s[u]), best[u], bk[u]
                c = x if (kk >= klo[u]) & (kk < khi[u]) else none
                m = c >= b
                best[u] = c if m else b
                bk[u] = kk if m else kb
    s = sums[0, base : base + w]
    for u in range(w):
        x = np.int16(full - s[u])
        ccur[u] = x if (klo[u] <= 0) & (khi[u] > 0) else none
    for k in range(n_r):
        k1 = min(k + 1, n_r - 1)
        s = sums[k1, base + step * k1 : base + step * k1 + w]
        kk = np.int16(k)
        kn = np.int16(k + 1)
        for u in range(w):
            x, c, a, b = np.int16(full - s[u]), ccur[u], cm[u], cp[u]
            cn = x if (kn >= klo[u]) & (kn < khi[u]) else none
            dk = np.int16(kk - bk[u])
            lowest[u] = min(lowest[u], c if c >= 0 else big)
            cm[u] = c if dk == -1 else a
            cp[u] = c if dk == 1 else b
            local = (c >= cprev[u]) & (c >= cn) & ((dk > 1) | (dk < -1))
            other[u] = max(other[u], c if local else none)
            cprev[u] = c
            ccur[u] = cn
    for u in range(w):
        b = best[u]
        if b < 0:
            o_d[v, u] = np.nan
            o_a[v, u] = 0.0
            o_s[v, u] = 0.0
            o_in[v, u] = False
            continue
        if step == 0:
            dint = r_min + bk[u]
            below, above = cm[u], cp[u]
        else:
            dint = -(r_min + bk[u])
            below, above = cp[u], cm[u]
        inside = below >= 0 and above >= 0 and d_first <= dint <= d_last
        dd = subpixel_one(float(below), float(b), float(above), kind) if inside else 0.0
        second = other[u] if other[u] >= 0 else lowest[u]
        o_d[v, u] = dint + dd
        o_a[v, u] = b / nbits
        o_s[v, u] = (b - second) / nbits
        o_in[v, u] = inside


@njit(cache=True, nogil=True)
def _sweep_rows(
    wl, wr, lo, n, r_min, n_r, pad, d_first, d_last, kind, back, v0, v1, half, fwd, bwd
):  # pragma: no cover - compiled
    """Rows ``v0 .. v1 - 1``: running column sums of the patch disagreements at every residual."""
    w = wl.shape[1]
    patch = 2 * half
    nbits = patch * patch
    sums = np.zeros((n_r, w + 2 * pad), np.int16)  # sums[k, pad + u]: left u against right u - r_min - k
    for y in range(v0, v0 + patch):
        a = wl[y]
        for k in range(n_r):
            r = r_min + k
            b = wr[y, pad - r : pad - r + w]
            s = sums[k, pad : pad + w]
            for u in range(w):
                s[u] = np.int16(s[u] + np.int16(popcount(a[u] ^ b[u])))
    scratch = [np.empty(w, np.int16) for _ in range(8)]
    klo = np.empty(w, np.int16)
    khi = np.empty(w, np.int16)
    f_d, f_a, f_s, f_in = fwd
    b_d, b_a, b_s, b_in = bwd
    for v in range(v0, v1):
        if v > v0:  # row v + half - 1 enters the patches, row v - half - 1 leaves
            a1, a0 = wl[v + patch - 1], wl[v - 1]
            for k in range(n_r):
                r = r_min + k
                b1 = wr[v + patch - 1, pad - r : pad - r + w]
                b0 = wr[v - 1, pad - r : pad - r + w]
                s = sums[k, pad : pad + w]
                for u in range(w):
                    enter = np.int16(popcount(a1[u] ^ b1[u]))
                    leave = np.int16(popcount(a0[u] ^ b0[u]))
                    s[u] = np.int16(s[u] + np.int16(enter - leave))
        lov, nv = lo[v], n[v]
        for u in range(w):  # residual r in [lo, lo + n) with the right pixel u - r in the image
            klo[u] = np.int16(max(lov[u] - r_min, u - w + 1 - r_min, 0))
            khi[u] = np.int16(min(lov[u] + nv[u] - r_min, u + 1 - r_min, n_r))
        _row_peaks(sums, pad, 0, klo, khi, r_min, nbits, d_first, d_last, kind, v, scratch, f_d, f_a, f_s, f_in)
        for u in range(w):  # d' = -r in [start, start + back) with the left pixel u + r in the image
            r0 = f_d[v, u]
            start = -np.int32(np.rint(0.0 if np.isnan(r0) else r0)) - back // 2
            klo[u] = np.int16(max(-start - back + 1 - r_min, -u - r_min, 0))
            khi[u] = np.int16(min(-start + 1 - r_min, w - u - r_min, n_r))
        _row_peaks(
            sums, pad + r_min, 1, klo, khi, r_min, nbits, d_first, d_last, PARABOLA, v, scratch, b_d, b_a, b_s, b_in
        )


@njit(cache=True, nogil=True, parallel=True)
def _sweep(wl, wr, lo, n, r_min, n_r, pad, d_first, d_last, kind, back, chunks, half, fwd, bwd):  # pragma: no cover
    h = fwd[0].shape[0]
    for c in prange(chunks):  # each chunk of rows starts its own running sums
        _sweep_rows(
            wl, wr, lo, n, r_min, n_r, pad, d_first, d_last, kind, back, c * h // chunks, (c + 1) * h // chunks,
            half, fwd, bwd,
        )


def residual_peaks_numba(
    left: NDArray[np.bool_],
    right: NDArray[np.bool_],
    lo: NDArray[np.int32],
    n: NDArray[np.int32],
    d_first: int,
    d_last: int,
    kind: int,
    patch: int,
    back: int,
) -> _Sweep:
    """The compiled twin of :func:`residual_peaks_numpy` (same signature, same result)."""
    h, w = left.shape
    half = patch // 2
    lo = np.ascontiguousarray(lo, dtype=np.int32)
    n = np.ascontiguousarray(n, dtype=np.int32)
    r_lo, r_hi = _band_range(lo, n)
    # The back candidates lie within back // 2 + 1 of the negated forward residuals (or of 0).
    r_min = min(r_lo, 0) - 1 - (back - 1 - back // 2)
    r_max = max(r_hi, 0) + 1 + back // 2
    pad = max(-r_min, r_max) + 1
    wl = row_windows(left, patch, _WORD[patch], pad_rows=half)
    wr = row_windows(right, patch, _WORD[patch], pad_rows=half, pad_cols=pad)
    fwd = (np.empty((h, w), np.float32), np.empty((h, w), np.float32), np.empty((h, w), np.float32),
           np.empty((h, w), np.bool_))
    bwd = (np.empty((h, w), np.float32), np.empty((h, w), np.float32), np.empty((h, w), np.float32),
           np.empty((h, w), np.bool_))
    chunks = max(1, min(8, h // patch))
    _sweep(wl, wr, lo, n, int(r_min), int(r_max - r_min + 1), int(pad), int(d_first), int(d_last), int(kind),
           int(back), chunks, half, fwd, bwd)
    return fwd[0], fwd[1], fwd[2], fwd[3], np.where(bwd[3], bwd[0], np.float32(np.nan)).astype(np.float32)


residual_peaks = residual_peaks_numba


_Bands = tuple[NDArray[np.bool_], NDArray[np.int32], NDArray[np.int32]]


def round_bands_numpy(
    field: _F32,
    field_e: _F32,
    previous: _F32,
    previous_e: _F32,
    done: NDArray[np.bool_],
    patch: int,
    limits: tuple[float, float],
    near: int,
    band: int,
) -> _Bands:
    """Which pixels a round matches again, and the residuals each searches.

    Parameters
    ----------
    field, field_e : (H, W) float32 ndarray
        This round's warp (horizontal and vertical disparity, px).
    previous, previous_e : (H, W) float32 ndarray
        The last round's (``inf`` before the first round: every pixel moved).
    done : (H, W) bool ndarray
        Pixels consistently matched so far.
    patch : int
        Side of the correlation patch, px.
    limits : (float, float)
        ``(threshold, cap)``: a pixel is searched again if the warp moved by more than ``threshold`` px on
        average over the ``(patch + 1)²`` window around it, each pixel's move counted up to ``cap`` px.
    near, band : int
        Half widths of the residual band of a pixel matched so far and of one not matched yet, px.

    Returns
    -------
    active : (H, W) bool ndarray
        Not done, or the warp moved under it.
    lo, n : (H, W) int32 ndarray
        Its residual band ``lo .. lo + n - 1``; ``n = 0`` where not active.
    """
    threshold, cap = (np.float32(x) for x in limits)
    change = np.minimum(np.maximum(np.abs(field - previous), np.abs(field_e - previous_e)), cap)
    mean = cv2.boxFilter(change, -1, (patch + 1, patch + 1), borderType=cv2.BORDER_REPLICATE)
    active = ~done | (mean > threshold)
    n = np.where(active, np.where(done, np.int32(2 * near + 1), np.int32(2 * band + 1)), np.int32(0))
    return active, np.where(done, np.int32(-near), np.int32(-band)), n.astype(np.int32)


@njit(cache=True, nogil=True, parallel=True)
def _change(field, field_e, previous, previous_e, cap, out):  # pragma: no cover - compiled
    h, w = field.shape
    for v in prange(h):
        for u in range(w):
            c = max(abs(field[v, u] - previous[v, u]), abs(field_e[v, u] - previous_e[v, u]))
            out[v, u] = min(c, cap)


@njit(cache=True, nogil=True, parallel=True)
def _bands(mean, done, threshold, near, band, active, lo, n):  # pragma: no cover - compiled
    h, w = mean.shape
    for v in prange(h):
        for u in range(w):
            a = (not done[v, u]) or mean[v, u] > threshold
            active[v, u] = a
            lo[v, u] = -near if done[v, u] else -band
            n[v, u] = (2 * near + 1 if done[v, u] else 2 * band + 1) if a else 0


def round_bands_numba(
    field: _F32,
    field_e: _F32,
    previous: _F32,
    previous_e: _F32,
    done: NDArray[np.bool_],
    patch: int,
    limits: tuple[float, float],
    near: int,
    band: int,
) -> _Bands:
    """The compiled twin of :func:`round_bands_numpy` (same signature, same result)."""
    c = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    threshold, cap = (np.float32(x) for x in limits)
    change = np.empty(field.shape, np.float32)
    _change(c(field), c(field_e), c(previous), c(previous_e), cap, change)
    mean = cv2.boxFilter(change, -1, (patch + 1, patch + 1), borderType=cv2.BORDER_REPLICATE)
    active = np.empty(field.shape, np.bool_)
    lo, n = np.empty(field.shape, np.int32), np.empty(field.shape, np.int32)
    _bands(mean, np.ascontiguousarray(done, dtype=np.bool_), threshold, int(near), int(band), active, lo, n)
    return active, lo, n


round_bands = round_bands_numba


_Merged = tuple[_F32, _F32, _F32, _F32, NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_], int, int]


def merge_round_numpy(
    residual: _F32,
    agreement_new: _F32,
    distinct_new: _F32,
    interior: NDArray[np.bool_],
    back: _F32,
    field: _F32,
    field_e: _F32,
    active: NDArray[np.bool_],
    done: NDArray[np.bool_],
    disparity: _F32,
    vertical: _F32,
    agreement: _F32,
    distinct: _F32,
    limits: tuple[float, float, float, float, float, float],
) -> _Merged:
    """A warped round's matches, tested and merged with the matches kept from the rounds before.

    Parameters
    ----------
    residual, agreement_new, distinct_new, interior, back : (H, W) ndarray
        The round's search (:func:`residual_peaks`): forward residual (px, NaN: none), its agreement
        and distinctiveness, whether it is interior, and the back match of each warped right pixel.
    field, field_e : (H, W) float32 ndarray
        The warp: horizontal and vertical disparity the right image was warped by, px.
    active : (H, W) bool ndarray
        Pixels searched this round.
    done : (H, W) bool ndarray
        Pixels consistently matched before this round.
    disparity, vertical, agreement, distinct : (H, W) float32 ndarray
        The matches so far (NaN where none).
    limits : tuple of float
        ``(min_agreement, min_distinctiveness, d_first, d_last, tolerance, settled)``: the least
        agreement and distinctiveness of a match, its disparity range, the left-right tolerance (px) and
        the move (px) below which a kept match counts as unchanged.

    Returns
    -------
    disparity, vertical, agreement, distinct : (H, W) float32 ndarray
        Updated: a pixel not searched keeps its match; a searched one takes the round's match where it
        passes the tests (disparity = residual + the field where the right pixel lands, linearly
        interpolated along the row), NaN where it does not.
    valid, consistent, done : (H, W) bool ndarray
        Has a match; passes the left-right check (the back match at the nearest warped right pixel is
        the negated residual within the tolerance); both.
    n_done : int
        Pixels done after the round.
    changed : int
        Pixels done anew, less those no longer done, plus those done before and after whose disparity
        moved by more than ``settled``.
    """
    # The tests are made in float32, as numpy compares a float32 array with a Python float.
    min_agreement, min_distinct, d_first, d_last, tolerance, settled = (np.float32(x) for x in limits)
    h, w = residual.shape
    r0 = np.where(np.isnan(residual), 0.0, residual.astype(np.float64))
    x = np.clip(np.arange(w)[None, :] - r0, 0.0, w - 1.0)
    i = np.floor(x).astype(np.int64)
    f = x - i
    j = np.minimum(i + 1, w - 1)
    rows = np.arange(h)[:, None]
    at = lambda a: (a[rows, i] * (1.0 - f) + a[rows, j] * f).astype(np.float32)  # noqa: E731
    d = residual + at(field.astype(np.float64))
    e = at(field_e.astype(np.float64))
    ok = active & interior & (agreement_new >= min_agreement) & (distinct_new >= min_distinct)
    ok &= (d >= d_first) & (d <= d_last)
    back_at = back[rows, np.rint(x).astype(np.int64)]
    agrees = ok & (np.abs(back_at + residual) <= tolerance)
    keep = done & ~active
    nan = np.float32(np.nan)
    new_d = np.where(keep, disparity, np.where(ok, d, nan)).astype(np.float32)
    new_e = np.where(keep, vertical, np.where(ok, e, nan)).astype(np.float32)
    new_a = np.where(active, agreement_new, agreement).astype(np.float32)
    new_s = np.where(active, distinct_new, distinct).astype(np.float32)
    valid = keep | ok
    consistent = keep | agrees
    now = valid & consistent
    moved = done & now & (np.abs(new_d - disparity) > settled)
    n_done = int(now.sum())
    return new_d, new_e, new_a, new_s, valid, consistent, now, n_done, n_done - int(done.sum()) + int(moved.sum())


@njit(cache=True, nogil=True, parallel=True)
def _merge_round(
    residual, agr_new, dst_new, interior, back, field, field_e, active, done, disparity, vertical, agreement,
    distinct, limits, o_d, o_e, o_a, o_s, o_valid, o_cons, o_done, counts,
):  # pragma: no cover - compiled
    min_agreement, min_distinct, d_first, d_last, tolerance, settled = limits  # float32, as the twin's
    h, w = residual.shape
    for v in prange(h):
        n_now = 0
        n_before = 0
        n_moved = 0
        for u in range(w):
            r = residual[v, u]
            r0 = 0.0 if np.isnan(r) else np.float64(r)
            x = min(max(u - r0, 0.0), w - 1.0)
            i = int(np.floor(x))
            f = x - i
            j = min(i + 1, w - 1)
            d = r + np.float32(field[v, i] * (1.0 - f) + field[v, j] * f)
            e = np.float32(field_e[v, i] * (1.0 - f) + field_e[v, j] * f)
            act = active[v, u]
            ok = (
                act and interior[v, u] and agr_new[v, u] >= min_agreement and dst_new[v, u] >= min_distinct
                and d >= d_first and d <= d_last
            )
            agrees = ok and abs(back[v, int(np.rint(x))] + r) <= tolerance
            was = done[v, u]
            keep = was and not act
            if keep:
                o_d[v, u] = disparity[v, u]
                o_e[v, u] = vertical[v, u]
            elif ok:
                o_d[v, u] = d
                o_e[v, u] = e
            else:
                o_d[v, u] = np.nan
                o_e[v, u] = np.nan
            o_a[v, u] = agr_new[v, u] if act else agreement[v, u]
            o_s[v, u] = dst_new[v, u] if act else distinct[v, u]
            valid = keep or ok
            cons = keep or agrees
            now = valid and cons
            o_valid[v, u] = valid
            o_cons[v, u] = cons
            o_done[v, u] = now
            n_now += now
            n_before += was
            if was and now and abs(o_d[v, u] - disparity[v, u]) > settled:
                n_moved += 1
        counts[v, 0] = n_now
        counts[v, 1] = n_before
        counts[v, 2] = n_moved


def merge_round_numba(
    residual: _F32,
    agreement_new: _F32,
    distinct_new: _F32,
    interior: NDArray[np.bool_],
    back: _F32,
    field: _F32,
    field_e: _F32,
    active: NDArray[np.bool_],
    done: NDArray[np.bool_],
    disparity: _F32,
    vertical: _F32,
    agreement: _F32,
    distinct: _F32,
    limits: tuple[float, float, float, float, float, float],
) -> _Merged:
    """The compiled twin of :func:`merge_round_numpy` (same signature, same result)."""
    h, w = residual.shape
    c = np.ascontiguousarray
    outs = [np.empty((h, w), np.float32) for _ in range(4)] + [np.empty((h, w), np.bool_) for _ in range(3)]
    counts = np.empty((h, 3), np.int64)
    _merge_round(
        c(residual), c(agreement_new), c(distinct_new), c(interior), c(back), c(field), c(field_e), c(active),
        c(done), c(disparity), c(vertical), c(agreement), c(distinct),
        tuple(np.float32(x) for x in limits), *outs, counts,
    )
    n_now, n_before, n_moved = (int(x) for x in counts.sum(axis=0))
    return (*outs, n_now, n_now - n_before + n_moved)  # type: ignore[return-value]


merge_round = merge_round_numba

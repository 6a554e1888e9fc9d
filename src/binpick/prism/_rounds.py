"""Kernels of the warped rounds: the search (forward and back peaks from one sweep) and the merge.

On the warped pair every pixel searches a band of *residual* disparities around zero, the same few
dozen for the whole image, and has no vertical offset. That lets the agreement of every patch at every
residual be kept as running sums down the columns of per-row XOR popcounts — a 16-pixel row window is
one ``uint16``, and the CPU counts sixteen of them at once — instead of a popcount of the whole
``16 × 16`` patch per candidate. Both searches read the same sums: the back match of right pixel ``u'``
at disparity ``d'`` is the forward match of left pixel ``u' - d'`` at residual ``-d'``.

* :func:`residual_peaks` (:func:`residual_peaks_numba`) and its reference :func:`residual_peaks_numpy`,
  which is two calls of :func:`binpick.prism._kernels.band_peaks_numpy` on packed descriptors: the same
  signature, the same result.
* :func:`round_bands` (:func:`round_bands_numba`) and :func:`round_bands_numpy`: which pixels a round
  searches, and over which residuals.
* :func:`merge_round` (:func:`merge_round_numba`) and its reference :func:`merge_round_numpy`: a round's
  matches turned into disparities, tested, and merged with the matches kept from before, in one pass
  over the pixels instead of some thirty whole-image numpy operations.
"""

from __future__ import annotations

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.prism._kernels import PARABOLA, _popcount, _subpixel_one, band_peaks_numpy, pack_rows_numpy, row_windows

__all__ = [
    "merge_round", "merge_round_numba", "merge_round_numpy", "residual_peaks", "residual_peaks_numba",
    "residual_peaks_numpy", "round_bands", "round_bands_numba", "round_bands_numpy",
]

_F32 = NDArray[np.float32]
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
        Sub-pixel fit of the forward peak (:data:`~binpick.prism._kernels.EQUIANGULAR` or ``PARABOLA``);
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
        As :func:`~binpick.prism._kernels.band_peaks_numpy` gives them.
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
        dd = _subpixel_one(float(below), float(b), float(above), kind) if inside else 0.0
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
                s[u] = np.int16(s[u] + np.int16(_popcount(a[u] ^ b[u])))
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
                    enter = np.int16(_popcount(a1[u] ^ b1[u]))
                    leave = np.int16(_popcount(a0[u] ^ b0[u]))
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


# --- the pixels a round searches ------------------------------------------------------------------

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


# --- merging a round's matches ---------------------------------------------------------------------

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

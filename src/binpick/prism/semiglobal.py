"""``match(..., method='semiglobal')``: ∇²G sign descriptors, their Hamming cost aggregated along paths.

Each pixel's descriptor is the ∇²G signs of the ``7 × 9`` window around it, a census-like descriptor of
the band-passed image in two ``uint64`` of 63 bits: where ∇²G is positive, and where it is negative. A
value within ``noise_threshold`` times the image noise's ∇²G (:func:`binpick.prism.filters.image_noise`) of
zero is neither: its sign is the noise's. The cost of a left pixel at disparity ``d`` against right pixel
``(u - d, v + e)`` counts 2 for each of the 63 positions where the two have opposite signs and 1 where one
has a sign and the other none (a ternary census, Stein 2004), minimised over the vertical offsets
searched. Each pixel searches its own band of ``N`` disparities from ``lo[v, u]``: the band a
coarser scale guides it to, on the right image warped by the coarser answer (Rothermel et al. 2012's
hierarchical form). Along each path direction ``r`` (the rows and the columns both ways, and with
``paths=8`` the two diagonals) the aggregated cost is (Hirschmüller 2008)

    ``L_r(p, d) = C(p, d) + min(L_r(q, d), L_r(q, d ± 1) + P1, min_k L_r(q, k) + P2) - min_k L_r(q, k)``

with ``q = p - r``, ``L_r(q, d)`` read in ``q``'s own band, and ``P2`` falling where the image changes
between ``q`` and ``p``: ``P2(p, q) = max(P1, P2 τ / (τ + |I(p) - I(q)|))``. The winner at each pixel is
the disparity matched, placed to a fraction of a pixel by a fit through its neighbours; the right image's
winners, for the left-right check, are read from the same volume.

Given a backdrop (a calibrated bin), the finest scale's pixels it explains take its disparity, decided
on the same descriptors: a pixel's cost at the backdrop (on the right ∇²G image warped by it) against
its winner's, and, for a match in front of it, the best of the ``5 × 5`` windows inside the descriptor
that hold the pixel at either (:class:`SemiGlobal`'s ``settle`` and ``fall_back``).

* :class:`SemiGlobal`, the thresholds; :func:`match_semiglobal`, the method;
* :func:`sign_descriptors`, :func:`band_costs`, :func:`aggregate`, :func:`both_winners` (:func:`winners_numpy`
  and :func:`right_winners_numpy` in one pass), :func:`level_tests` (the left-right and uniqueness tests),
  :func:`window_costs` (a descriptor's cost whole and over its windows, :func:`window_masks`),
  :func:`winner_rows` (the vertical offset of each winner, where rows are searched), each a numba
  kernel beside its numpy twin (``*_numba``, ``*_numpy``) with the same signature and result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import cv2
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.prism.backdrop import Backdrop, fallen_back, settled_by_backdrop, with_settled
from binpick.prism.correlation import EQUIANGULAR, popcount, popcount_numpy
from binpick.prism.fields import fill_background, resize_field
from binpick.prism.filters import image_noise, laplacian_of_gaussian, log_noise_gain, reduce_image, sigma_of_width
from binpick.prism.heights import VerticalGuide
from binpick.prism.maps import Level, taken
from binpick.prism.refinement import refine_level

__all__ = [
    "AXES", "DESCRIPTOR_BITS", "DIRECTIONS", "FAR", "SemiGlobal", "aggregate", "aggregate_numba", "aggregate_numpy",
    "band_costs", "band_costs_numba", "band_costs_numpy", "both_winners", "both_winners_numba", "both_winners_numpy",
    "level_tests", "level_tests_numba", "level_tests_numpy",
    "match_semiglobal", "residual_band", "residual_band_numba", "residual_band_numpy", "right_winners_numpy",
    "sign_descriptors", "sign_descriptors_numba", "sign_descriptors_numpy", "ternary_costs_numpy", "window_costs",
    "window_costs_numba", "window_costs_numpy", "window_masks", "winner_rows", "winner_rows_numba",
    "winner_rows_numpy", "winners_numpy",
]

_ROWS, _COLS = 7, 9


DESCRIPTOR_BITS = _ROWS * _COLS  # 63


FAR = 2 * DESCRIPTOR_BITS  # the greatest cost, and that of a candidate whose right pixel lies outside the image


def sign_descriptors_numpy(log: NDArray[np.float32], threshold: float) -> NDArray[np.uint64]:
    """Each pixel's ``7 × 9`` window of ternary ∇²G signs (row-major, the window's first sign the lowest bit;
    borders replicated).

    Parameters
    ----------
    log : (H, W) float32 ndarray
        The ∇²G image.
    threshold : float
        Values within this of zero (``|v| <= threshold``) have no sign; 0 leaves only exact zeros without.

    Returns
    -------
    (H, W, 2) uint64 ndarray
        The positions where the value is above ``threshold``, and where it is below ``-threshold``.
    """
    h, w = log.shape
    ry, rx = _ROWS // 2, _COLS // 2
    p = np.pad(np.asarray(log, dtype=np.float32), ((ry, ry), (rx, rx)), mode="edge")
    t = np.float32(threshold)
    out = np.zeros((h, w, 2), np.uint64)
    bit = 0
    for dy in range(_ROWS):
        for dx in range(_COLS):
            win = p[dy : dy + h, dx : dx + w]
            out[..., 0] |= (win > t).astype(np.uint64) << np.uint64(bit)
            out[..., 1] |= (win < -t).astype(np.uint64) << np.uint64(bit)
            bit += 1
    return out


@njit(cache=True, nogil=True, parallel=False)
def _descriptors(log, t, out):  # pragma: no cover - compiled
    h, w = log.shape
    ry, rx = _ROWS // 2, _COLS // 2
    rows = np.empty((2, h, w), np.uint16)  # each pixel's 9 signs along its row, positive and negative
    one, top = np.uint16(1), np.uint16(_COLS - 1)
    for v in range(h):
        pos = np.uint16(0)
        neg = np.uint16(0)
        # the window slides a pixel a step: its signs shift down a bit and the new one enters at the top
        for k in range(w + _COLS - 1):
            val = log[v, min(max(k - rx, 0), w - 1)]
            pos = (pos >> one) | (np.uint16(val > t) << top)
            neg = (neg >> one) | (np.uint16(val < -t) << top)
            if k >= _COLS - 1:
                rows[0, v, k - _COLS + 1] = pos
                rows[1, v, k - _COLS + 1] = neg
    acc_pos, acc_neg = np.empty(w, np.uint64), np.empty(w, np.uint64)
    for v in range(h):
        acc_pos[:] = 0
        acc_neg[:] = 0
        for dy in range(_ROWS):
            y = min(max(v + dy - ry, 0), h - 1)
            b = np.uint64(dy * _COLS)
            row_pos, row_neg = rows[0, y], rows[1, y]
            for u in range(w):
                acc_pos[u] |= np.uint64(row_pos[u]) << b
                acc_neg[u] |= np.uint64(row_neg[u]) << b
        for u in range(w):
            out[v, u, 0] = acc_pos[u]
            out[v, u, 1] = acc_neg[u]


def sign_descriptors_numba(log: NDArray[np.float32], threshold: float) -> NDArray[np.uint64]:
    """The compiled twin of :func:`sign_descriptors_numpy`."""
    out = np.empty((*log.shape, 2), np.uint64)
    _descriptors(np.ascontiguousarray(log, dtype=np.float32), np.float32(threshold), out)
    return out


def ternary_costs_numpy(a: NDArray[np.uint64], b: NDArray[np.uint64]) -> NDArray[np.int64]:
    """The cost of descriptors ``a`` against ``b`` (``(..., 2)`` each, module docstring): 2 a position of
    opposite signs, 1 a position signed in one only."""
    strong = (a[..., 0] & b[..., 1]) | (a[..., 1] & b[..., 0])
    half = (a[..., 0] | a[..., 1]) ^ (b[..., 0] | b[..., 1])
    return 2 * popcount_numpy(strong[..., None]) + popcount_numpy(half[..., None])


@njit(cache=True, nogil=True)
def _ternary_cost(ap, an, bp, bn):  # pragma: no cover - compiled
    return 2 * popcount((ap & bn) | (an & bp)) + popcount((ap | an) ^ (bp | bn))


def band_costs_numpy(
    left: NDArray[np.uint64], right: NDArray[np.uint64], lo: NDArray[np.int32], n: int,
    offsets: NDArray[np.int32], vertical_range: int, seen: NDArray[np.bool_],
) -> NDArray[np.uint8]:
    """Hamming costs of each left pixel over its band of disparities.

    Parameters
    ----------
    left, right : (H, W, 2) uint64 ndarray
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
        The least cost (:func:`ternary_costs_numpy`) over the offsets searched; :data:`FAR` where the right
        pixel lies outside the image or is not ``seen`` at every offset.
    """
    h, w = left.shape[:2]
    vv, uu = np.mgrid[0:h, 0:w]
    out = np.full((h, w, n), FAR, np.uint8)
    for j in range(n):
        for e in range(-vertical_range, vertical_range + 1):
            out[..., j] = np.minimum(out[..., j], _costs_at(left, right, uu - (lo + j), vv + offsets + e, seen))
    return out


def _costs_at(
    left: NDArray[np.uint64], right: NDArray[np.uint64], x: NDArray[np.int_], y: NDArray[np.int_],
    seen: NDArray[np.bool_],
) -> NDArray[np.int64]:
    """Each left pixel's cost (:func:`ternary_costs_numpy`) against right pixel ``(x, y)``; :data:`FAR` where
    that lies outside the image or is not ``seen``."""
    h, w = left.shape[:2]
    ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    ok[ok] = seen[y[ok], x[ok]]
    c = np.full((h, w), FAR, np.int64)
    c[ok] = ternary_costs_numpy(left[ok], right[y[ok], x[ok]])
    return c


@njit(cache=True, nogil=True, parallel=True)
def _band_costs(left, right, lo, n, offsets, vr, seen, out):  # pragma: no cover - compiled
    h, w = left.shape[:2]
    for v in prange(h):
        for u in range(w):
            lp, ln = left[v, u, 0], left[v, u, 1]
            for j in range(n):
                out[v, u, j] = FAR
            if vr == 0:  # one row: a branch per candidate is the faster loop
                y = v + offsets[v, u]
                if y < 0 or y >= h:
                    continue
                for j in range(n):
                    x = u - lo[v, u] - j
                    if x >= 0 and x < w and seen[y, x]:
                        out[v, u, j] = _ternary_cost(lp, ln, right[y, x, 0], right[y, x, 1])
                continue
            # several rows: the candidates inside the image (j0 .. j1 - 1) as a select and a least value,
            # which vectorise (twice as fast at 320 x 240 x 31 x 3)
            b = u - lo[v, u]
            j0, j1 = max(0, b - w + 1), min(n, b + 1)
            o = out[v, u]
            for e in range(-vr, vr + 1):
                y = v + offsets[v, u] + e
                if y < 0 or y >= h:
                    continue
                rr, ss = right[y], seen[y]
                for j in range(j0, j1):
                    c = np.uint8(_ternary_cost(lp, ln, rr[b - j, 0], rr[b - j, 1])) if ss[b - j] else np.uint8(FAR)
                    o[j] = min(o[j], c)


def band_costs_numba(
    left: NDArray[np.uint64], right: NDArray[np.uint64], lo: NDArray[np.int32], n: int,
    offsets: NDArray[np.int32], vertical_range: int, seen: NDArray[np.bool_],
) -> NDArray[np.uint8]:
    """The compiled twin of :func:`band_costs_numpy`."""
    out = np.empty((*left.shape[:2], n), np.uint8)
    c = np.ascontiguousarray
    _band_costs(c(left), c(right), c(lo, dtype=np.int32), int(n), c(offsets, dtype=np.int32), int(vertical_range),
                c(seen, dtype=np.bool_), out)
    return out


sign_descriptors = sign_descriptors_numba


band_costs = band_costs_numba


# (dv, du) of each path: along the rows both ways, then down and up the columns and the two diagonals
DIRECTIONS = ((0, 1), (0, -1), (1, -1), (1, 0), (1, 1), (-1, -1), (-1, 0), (-1, 1))


# the four paths along the rows and the columns alone (``paths=4``)
AXES = ((0, 1), (0, -1), (1, 0), (-1, 0))


# the compiled twin's two threads: the paths that run down (and along the rows to the right), the ones up
_SPLIT = {
    8: np.array([[(0, 1), (1, -1), (1, 0), (1, 1)], [(0, -1), (-1, -1), (-1, 0), (-1, 1)]], np.int64),
    4: np.array([[(0, 1), (1, 0)], [(0, -1), (-1, 0)]], np.int64),
}


_BIG = 1 << 20


_BIG16 = 8000  # the compiled paths' stand-in for _BIG: int16, and above any path cost (p2 < 4000)


def aggregate_numpy(
    cost: NDArray[np.uint8], lo: NDArray[np.int32], image: NDArray[np.float32], p1: int, p2: int, tau: float,
    paths: int = 8,
) -> NDArray[np.uint16]:
    """The sum over :data:`DIRECTIONS` (``paths=8``) or :data:`AXES` (``paths=4``) of the path costs
    ``L_r`` (module docstring).

    Parameters
    ----------
    cost : (H, W, N) uint8 ndarray
        Each pixel's costs over its band.
    lo : (H, W) int32 ndarray
        The first disparity of each pixel's band.
    image : (H, W) float32 ndarray
        The left image (grey levels), whose changes lower ``P2``.
    p1, p2 : int
        The penalties of a 1 px change of disparity and of a larger one, ``0 < p1 <= p2``.
    tau : float
        The intensity change (grey levels) that halves ``P2``.
    paths : {8, 4}
        The eight directions, or the rows' and the columns' four alone.

    Returns
    -------
    (H, W, N) uint16 ndarray
    """
    _check_paths(paths)
    h, w, n = cost.shape
    out = np.zeros((h, w, n), np.int64)
    idx = np.arange(n)
    for dv, du in DIRECTIONS if paths == 8 else AXES:
        # a path's pixels advance a row (or, along the rows, a column) a step: every path of a direction
        # steps together, vectorised over the other axis
        horizontal = dv == 0
        c_all = cost.transpose(1, 0, 2) if horizontal else cost
        lo_all = lo.T if horizontal else lo
        im_all = (image.T if horizontal else image).astype(np.float64)
        step = du if horizontal else dv
        shift_q = 0 if horizontal else du  # the previous pixel of column u lies in column u - du
        steps = range(c_all.shape[0]) if step > 0 else range(c_all.shape[0] - 1, -1, -1)
        acc = out.transpose(1, 0, 2) if horizontal else out
        prev = prev_lo = prev_min = prev_im = None
        m = c_all.shape[1]
        cols = np.arange(m)
        for s in steps:
            c = c_all[s].astype(np.int64)  # (m, n)
            lo_s = lo_all[s].astype(np.int64)
            im_s = im_all[s]
            if prev is None:
                cur = c
            else:
                q = cols - shift_q
                has = (q >= 0) & (q < m)
                qc = np.clip(q, 0, m - 1)
                pv, pl, pm = prev[qc], prev_lo[qc], prev_min[qc]
                jump = _jump_penalty(np.abs(im_s - prev_im[qc]), p1, p2, tau)
                jq = idx[None, :] + (lo_s - pl)[:, None]  # candidate j here is candidate jq there

                def at(k: NDArray, pv: NDArray = pv) -> NDArray:
                    ok = (k >= 0) & (k < n)
                    return np.where(ok, np.take_along_axis(pv, np.clip(k, 0, n - 1), 1), _BIG)

                best = np.minimum(at(jq), np.minimum(at(jq - 1), at(jq + 1)) + p1)
                best = np.minimum(best, pm[:, None] + jump[:, None])
                cur = np.where(has[:, None], c + best - pm[:, None], c)
            acc[s] += cur
            prev, prev_lo, prev_min, prev_im = cur, lo_s, cur.min(1), im_s
    return out.astype(np.uint16)


def _check_paths(paths: int) -> None:
    if paths not in _SPLIT:
        msg = f"paths must be 8 or 4, got {paths!r}"
        raise InputError(msg)


def _jump_penalty(change: NDArray, p1: int, p2: int, tau: float) -> NDArray[np.int64]:
    """``P2`` lowered by the intensity ``change`` (module docstring), whole units as the kernels take it."""
    return np.maximum(p1, np.floor(p2 * tau / (tau + change))).astype(np.int64)


@njit(cache=True, nogil=True)
def _jump(a, b, p1, p2, tau):  # pragma: no cover - compiled
    return max(p1, np.int32(np.floor(p2 * tau / (tau + abs(np.float64(a) - np.float64(b))))))


@njit(cache=True, nogil=True)
def _penalties(image, p1, p2, tau, dv, du):  # pragma: no cover - compiled
    """``P2`` between each pixel and the one before it on path ``(dv, du)`` (module docstring)."""
    h, w = image.shape
    pen = np.zeros((h, w), np.int16)
    for v in range(max(dv, 0), h + min(dv, 0)):
        for u in range(max(du, 0), w + min(du, 0)):
            pen[v, u] = _jump(image[v, u], image[v - dv, u - du], p1, p2, tau)
    return pen


@njit(cache=True, nogil=True)
def _row_path(cost, lo, pen, p1, du, out):  # pragma: no cover - compiled
    """The path along the rows, left to right (``du = 1``) or back, added into ``out``. As
    :func:`_column_path`, with one previous pixel."""
    h, w, n = cost.shape
    pad = n + 2
    big = np.int16(_BIG16)
    bufs = np.full((3, 3 * n + 4), big, np.int16)  # two that alternate, and a path's start (all big)
    for v in range(h):
        mp = np.int16(0)
        for k in range(w):
            u = k if du > 0 else w - 1 - k
            shift = 0 if k == 0 else min(max(lo[v, u] - lo[v, u - du], -n - 1), n + 1)
            c = cost[v, u]
            o = out[v, u]
            nx = bufs[k % 2, pad : pad + n]
            pr = bufs[2 if k == 0 else (k + 1) % 2, pad + shift - 1 : pad + shift + n + 1]
            top = np.int16(mp + pen[v, u])
            m = big
            for j in range(n):  # one loop: the recurrence, its least value and the sum
                a = pr[j + 1]
                b = np.int16(min(pr[j], pr[j + 2]) + p1)
                x = np.int16(np.int16(c[j]) + min(a, min(b, top)) - mp)
                nx[j] = x
                m = min(m, x)
                o[j] += np.uint16(x)
            mp = m


@njit(cache=True, nogil=True)
def _column_path(cost, lo, pen, p1, dv, du, out):  # pragma: no cover - compiled
    """A path that steps a row ``dv`` at a time (and a column ``du``), row by row, added into ``out``.

    Each pixel's previous values sit in a buffer padded with a large value on both sides (its band at
    ``n + 2``), so that the shift between two pixels' bands is a plain offset into it. A path's first
    pixel reads an all-large buffer whose least value is 0, with ``P2 = 0`` (:func:`_penalties` leaves it
    0 there): the recurrence then gives its costs as they are, and one loop, int16 throughout, does every
    pixel on SIMD lanes."""
    h, w, n = cost.shape
    pad = n + 2
    big = np.int16(_BIG16)
    prev = np.full((w + 1, 3 * n + 4), big, np.int16)  # row w: a path's start
    nxt = np.full((w + 1, 3 * n + 4), big, np.int16)
    pmin = np.zeros(w + 1, np.int16)
    nmin = np.zeros(w + 1, np.int16)
    for k in range(h):
        v = k if dv > 0 else h - 1 - k
        for u in range(w):
            q = u - du
            start = k == 0 or q < 0 or q >= w
            qq = w if start else q
            shift = 0 if start else min(max(lo[v, u] - lo[v - dv, q], -n - 1), n + 1)
            c = cost[v, u]
            o = out[v, u]
            nx = nxt[u, pad : pad + n]
            pr = prev[qq, pad + shift - 1 : pad + shift + n + 1]
            mp = pmin[qq]
            top = np.int16(mp + pen[v, u])
            m = big
            for j in range(n):  # one loop: the recurrence, its least value and the sum
                a = pr[j + 1]
                b = np.int16(min(pr[j], pr[j + 2]) + p1)
                x = np.int16(np.int16(c[j]) + min(a, min(b, top)) - mp)
                nx[j] = x
                m = min(m, x)
                o[j] += np.uint16(x)
            nmin[u] = m
        prev, nxt = nxt, prev
        pmin, nmin = nmin, pmin


@njit(cache=True, nogil=True)
def _path(cost, lo, image, p1, p2, tau, dv, du, out):  # pragma: no cover - compiled
    """One path direction ``(dv, du)`` over the whole image, added into ``out``."""
    pen = _penalties(image, p1, p2, tau, dv, du)
    if dv == 0:
        _row_path(cost, lo, pen, np.int16(p1), du, out)
    else:
        _column_path(cost, lo, pen, np.int16(p1), dv, du, out)


@njit(cache=True, nogil=True, parallel=True)
def _aggregate(cost, lo, image, p1, p2, tau, split, ahead, back):  # pragma: no cover - compiled
    for t in prange(2):  # four paths on one thread, the four opposite ones on another
        out = ahead if t == 0 else back
        for k in range(split.shape[1]):
            _path(cost, lo, image, p1, p2, tau, split[t, k, 0], split[t, k, 1], out)


def aggregate_numba(
    cost: NDArray[np.uint8], lo: NDArray[np.int32], image: NDArray[np.float32], p1: int, p2: int, tau: float,
    paths: int = 8,
) -> NDArray[np.uint16]:
    """The compiled twin of :func:`aggregate_numpy`: the paths that run down the image (along the rows
    left to right, and down) on one thread, the ones that run up on another."""
    _check_paths(paths)
    ahead, back = np.zeros(cost.shape, np.uint16), np.zeros(cost.shape, np.uint16)
    _aggregate(np.ascontiguousarray(cost, dtype=np.uint8), np.ascontiguousarray(lo, dtype=np.int32),
               np.ascontiguousarray(image, dtype=np.float32), np.int32(p1), np.int32(p2), float(tau), _SPLIT[paths],
               ahead, back)
    ahead += back
    return ahead


def winners_numpy(
    total: NDArray[np.uint16], lo: NDArray[np.int32]
) -> tuple[NDArray[np.int32], NDArray[np.float32], NDArray[np.int32], NDArray[np.int32]]:
    """Each pixel's winning candidate, its sub-pixel offset and the costs that test it.

    Parameters
    ----------
    total : (H, W, N) uint16 ndarray
        The aggregated volume.
    lo : (H, W) int32 ndarray

    Returns
    -------
    disparity : (H, W) int32 ndarray
        The winning whole-pixel disparity, ``lo + j`` (the first of equal costs).
    offset : (H, W) float32 ndarray
        Sub-pixel offset in ``[-0.5, 0.5]`` of the equiangular (V-shaped) fit through the winner and its
        neighbours (0 at a band's edge).
    best, second : (H, W) int32 ndarray
        The winner's aggregated cost and the least cost of the candidates more than 1 apart from it
        (``2**20`` when there is none).
    """
    n = total.shape[2]
    t = total.astype(np.int64)
    j = np.argmin(t, axis=2)
    best = np.take_along_axis(t, j[..., None], 2)[..., 0]
    idx = np.arange(n)[None, None, :]
    far = np.abs(idx - j[..., None]) > 1
    second = np.where(far, t, _BIG).min(2)
    inner = (j > 0) & (j < n - 1)
    jm, jp = np.clip(j - 1, 0, n - 1), np.clip(j + 1, 0, n - 1)
    cm = np.take_along_axis(t, jm[..., None], 2)[..., 0].astype(np.float64)
    cp = np.take_along_axis(t, jp[..., None], 2)[..., 0].astype(np.float64)
    c0 = best.astype(np.float64)
    slope = np.maximum(cm, cp) - c0
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.where(slope > 0, 0.5 * (cm - cp) / slope, 0.0)
    off = np.where(inner, np.clip(off, -0.5, 0.5), 0.0)
    return (lo + j).astype(np.int32), off.astype(np.float32), best.astype(np.int32), second.astype(np.int32)


def right_winners_numpy(total: NDArray[np.uint16], base: NDArray[np.float32]) -> NDArray[np.float32]:
    """The winning disparity of each right pixel (module docstring): candidate ``j`` of left pixel
    ``(u, v)`` is disparity ``base + j`` and lands on right pixel ``rint(u - base - j)``; of equal costs the
    first met (left to right, then by candidate). NaN where no band reaches a right pixel."""
    h, w, n = total.shape
    out = np.full((h, w), np.nan, np.float32)
    for v in range(h):
        best = np.full(w, _BIG, np.int64)
        for u in range(w):
            for j in range(n):
                d = np.float32(base[v, u]) + np.float32(j)
                x = int(np.rint(np.float32(u) - d))
                if 0 <= x < w and int(total[v, u, j]) < best[x]:
                    best[x] = int(total[v, u, j])
                    out[v, x] = d
    return out


def both_winners_numpy(
    total: NDArray[np.uint16], lo: NDArray[np.int32]
) -> tuple[NDArray[np.int32], NDArray[np.float32], NDArray[np.int32], NDArray[np.int32], NDArray[np.float32]]:
    """:func:`winners_numpy` and :func:`right_winners_numpy` of the bands starting at ``lo``: disparity,
    offset, best, second and each right pixel's winning disparity."""
    return (*winners_numpy(total, lo), right_winners_numpy(total, lo.astype(np.float32)))


@njit(cache=True, nogil=True, parallel=True)
def _both_winners(total, lo, disp, off, best, second, back):  # pragma: no cover - compiled
    h, w, n = total.shape
    for v in prange(h):
        right = np.empty(w, np.int32)
        for u in range(w):
            right[u] = _BIG
            back[v, u] = np.nan
        for u in range(w):
            jb = 0
            cb = np.int32(total[v, u, 0])
            b = u - lo[v, u]  # candidate j lands on right pixel b - j
            for j in range(n):
                c = np.int32(total[v, u, j])
                if c < cb:
                    cb = c
                    jb = j
                x = b - j
                if x >= 0 and x < w and c < right[x]:
                    right[x] = c
                    back[v, x] = np.float32(lo[v, u] + j)
            s = _BIG
            for j in range(n):
                if abs(j - jb) > 1:
                    s = min(s, np.int32(total[v, u, j]))
            o = 0.0
            if jb > 0 and jb < n - 1:
                cm = np.float64(total[v, u, jb - 1])
                cp = np.float64(total[v, u, jb + 1])
                slope = max(cm, cp) - cb
                if slope > 0:
                    o = min(max(0.5 * (cm - cp) / slope, -0.5), 0.5)
            disp[v, u] = lo[v, u] + jb
            off[v, u] = o
            best[v, u] = cb
            second[v, u] = s


def both_winners_numba(
    total: NDArray[np.uint16], lo: NDArray[np.int32]
) -> tuple[NDArray[np.int32], NDArray[np.float32], NDArray[np.int32], NDArray[np.int32], NDArray[np.float32]]:
    """The compiled twin of :func:`both_winners_numpy`: one pass over the volume."""
    h, w, _ = total.shape
    disp, off = np.empty((h, w), np.int32), np.empty((h, w), np.float32)
    best, second, back = np.empty((h, w), np.int32), np.empty((h, w), np.int32), np.empty((h, w), np.float32)
    _both_winners(np.ascontiguousarray(total), np.ascontiguousarray(lo, dtype=np.int32), disp, off, best, second, back)
    return disp, off, best, second, back


def level_tests_numpy(
    disparity: NDArray[np.int32], offset: NDArray[np.float32], best: NDArray[np.int32], second: NDArray[np.int32],
    back: NDArray[np.float32], cost: NDArray[np.uint8], lo: NDArray[np.int32], tolerance: float, uniqueness: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """The tests of a scale's winners (:func:`both_winners_numpy`'s outputs) and the maps they keep.

    Returns
    -------
    consistent : (H, W) bool ndarray
        The right pixel the winner lands on lies in the image, and its own winner is within ``tolerance``
        (at least 1) px of it: the left-right check.
    valid : (H, W) bool ndarray
        Consistent, and every candidate more than 1 px from the winner costs more, and at least
        ``1 + uniqueness`` times as much (a tie, as between unsigned windows, is no match).
    agreement : (H, W) float32 ndarray
        How far the winner's descriptors agree, unaggregated: ``1 - cost / FAR`` (1 all, 0 every sign opposite).
    distinct : (H, W) float32 ndarray
        ``(second - best) / max(best, 1)``.
    residual : (H, W) float32 ndarray
        The winner placed to a fraction of a pixel, ``disparity + offset``.
    """
    w = disparity.shape[1]
    xr = np.arange(w, dtype=np.int64)[None, :] - disparity
    inside = (xr >= 0) & (xr < w)
    dback = np.take_along_axis(back, np.clip(xr, 0, w - 1), 1)
    consistent = inside & (np.abs(dback - disparity) <= max(1.0, tolerance))
    valid = consistent & (second >= (1.0 + uniqueness) * best) & (second > best)
    raw = np.take_along_axis(cost, (disparity - lo)[..., None], 2)[..., 0]
    agreement = (1.0 - raw.astype(np.float32) / FAR).astype(np.float32)
    distinct = ((second - best) / np.maximum(best, 1)).astype(np.float32)
    return consistent, valid, agreement, distinct, (disparity + offset).astype(np.float32)


@njit(cache=True, nogil=True)
def _level_tests(disp, off, best, second, back, cost, lo, tol, ratio, consistent, valid, agreement, distinct,
                 residual):  # pragma: no cover - compiled
    h, w = disp.shape
    bits = np.float32(FAR)
    one = np.float32(1.0)
    for v in range(h):
        for u in range(w):
            j = disp[v, u]
            x = u - j
            ok = False
            if x >= 0 and x < w:
                ok = abs(np.float64(back[v, x]) - np.float64(j)) <= tol  # NaN: not consistent
            consistent[v, u] = ok
            sb = np.float64(second[v, u])
            valid[v, u] = ok and second[v, u] > best[v, u] and sb >= ratio * np.float64(best[v, u])
            agreement[v, u] = one - np.float32(cost[v, u, j - lo[v, u]]) / bits
            distinct[v, u] = np.float32(np.float64(second[v, u] - best[v, u]) / np.float64(max(best[v, u], 1)))
            residual[v, u] = np.float32(np.float64(j) + np.float64(off[v, u]))


def level_tests_numba(
    disparity: NDArray[np.int32], offset: NDArray[np.float32], best: NDArray[np.int32], second: NDArray[np.int32],
    back: NDArray[np.float32], cost: NDArray[np.uint8], lo: NDArray[np.int32], tolerance: float, uniqueness: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """The compiled twin of :func:`level_tests_numpy`: one pass."""
    shape = disparity.shape
    consistent, valid = np.empty(shape, np.bool_), np.empty(shape, np.bool_)
    agreement, distinct, residual = (np.empty(shape, np.float32) for _ in range(3))
    c = np.ascontiguousarray
    _level_tests(c(disparity, dtype=np.int32), c(offset, dtype=np.float32), c(best, dtype=np.int32),
                 c(second, dtype=np.int32), c(back, dtype=np.float32), c(cost, dtype=np.uint8), c(lo, dtype=np.int32),
                 max(1.0, float(tolerance)), 1.0 + float(uniqueness), consistent, valid, agreement, distinct,
                 residual)
    return consistent, valid, agreement, distinct, residual


def window_masks(rows: int, cols: int) -> NDArray[np.uint64]:
    """The positions of every ``rows × cols`` window inside the descriptor's ``7 × 9`` that holds its
    centre, each as the descriptor's bits (row-major, the window's first sign the lowest bit)."""
    out = []
    for top in range(_ROWS - rows + 1):
        for first in range(_COLS - cols + 1):
            if top <= _ROWS // 2 < top + rows and first <= _COLS // 2 < first + cols:
                m = 0
                for dy in range(top, top + rows):
                    for dx in range(first, first + cols):
                        m |= 1 << (dy * _COLS + dx)
                out.append(m)
    return np.array(out, np.uint64)


def window_costs_numpy(
    left: NDArray[np.uint64], right: NDArray[np.uint64], shift: NDArray[np.int32], seen: NDArray[np.bool_],
    windowed: NDArray[np.bool_], masks: NDArray[np.uint64],
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """The cost of each left pixel ``(u, v)`` against right pixel ``(u - shift, v)``, over the whole
    descriptor and over its best window.

    Parameters
    ----------
    left, right : (H, W, 2) uint64 ndarray
        Descriptors (:func:`sign_descriptors_numpy`).
    shift : (H, W) int32 ndarray
    seen : (H, W) bool ndarray
        The right pixels that hold a point of the right image.
    windowed : (H, W) bool ndarray
        The left pixels whose windows are scored.
    masks : (K,) uint64 ndarray
        The windows (:func:`window_masks`).

    Returns
    -------
    cost : (H, W) uint8 ndarray
        :func:`ternary_costs_numpy` of the two descriptors.
    least : (H, W) uint8 ndarray
        The least cost of the positions of one window, over ``masks`` (shiftable windows that all hold the
        pixel: one clear of a depth edge beside it tells the pixel's side); :data:`FAR` where not
        ``windowed``.

    Both are :data:`FAR` where the right pixel lies outside the image or is not ``seen``.
    """
    h, w = left.shape[:2]
    vv, uu = np.mgrid[0:h, 0:w]
    x = uu - shift
    ok = (x >= 0) & (x < w)
    ok[ok] = seen[vv[ok], x[ok]]
    a, b = left[ok], right[vv[ok], x[ok]]
    strong = (a[:, 0] & b[:, 1]) | (a[:, 1] & b[:, 0])
    half = (a[:, 0] | a[:, 1]) ^ (b[:, 0] | b[:, 1])

    def weighed(m: np.uint64) -> NDArray[np.int64]:
        return 2 * popcount_numpy((strong & m)[:, None]) + popcount_numpy((half & m)[:, None])

    cost, least = np.full((h, w), FAR, np.uint8), np.full((h, w), FAR, np.uint8)
    cost[ok] = weighed(np.uint64(2**DESCRIPTOR_BITS - 1))
    if len(masks):
        least[ok] = np.where(windowed[ok], np.min([weighed(m) for m in masks], axis=0), FAR)
    return cost, least


@njit(cache=True, nogil=True)
def _window_costs(left, right, shift, seen, windowed, masks, cost, least):  # pragma: no cover - compiled
    h, w = left.shape[:2]
    for v in range(h):
        for u in range(w):
            x = u - shift[v, u]
            c, m = FAR, FAR
            if x >= 0 and x < w and seen[v, x]:
                ap, an, bp, bn = left[v, u, 0], left[v, u, 1], right[v, x, 0], right[v, x, 1]
                strong = (ap & bn) | (an & bp)
                half = (ap | an) ^ (bp | bn)
                c = 2 * popcount(strong) + popcount(half)
                if windowed[v, u]:
                    for k in masks:
                        m = min(m, 2 * popcount(strong & k) + popcount(half & k))
            cost[v, u] = c
            least[v, u] = m


def window_costs_numba(
    left: NDArray[np.uint64], right: NDArray[np.uint64], shift: NDArray[np.int32], seen: NDArray[np.bool_],
    windowed: NDArray[np.bool_], masks: NDArray[np.uint64],
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """The compiled twin of :func:`window_costs_numpy`."""
    cost, least = np.empty(left.shape[:2], np.uint8), np.empty(left.shape[:2], np.uint8)
    c = np.ascontiguousarray
    _window_costs(c(left), c(right), c(shift, dtype=np.int32), c(seen, dtype=np.bool_), c(windowed, dtype=np.bool_),
                  c(masks, dtype=np.uint64), cost, least)
    return cost, least


window_costs = window_costs_numba


def winner_rows_numpy(
    left: NDArray[np.uint64], right: NDArray[np.uint64], winner: NDArray[np.int32], offsets: NDArray[np.int32],
    vertical_range: int, seen: NDArray[np.bool_],
) -> NDArray[np.float32]:
    """The vertical offset of each left pixel's winner: of right pixels ``(u - winner, v + offsets + e)``,
    ``|e| <= vertical_range``, the row whose descriptor costs least (:func:`ternary_costs_numpy`; the first
    of equal costs), placed to a fraction of a row by the equiangular fit through its neighbours (none at
    the search's ends or on a flat), as ``offsets + e``; ``offsets`` where no row is inside the image and
    ``seen``."""
    h, w = left.shape[:2]
    vv, uu = np.mgrid[0:h, 0:w]
    x = uu - winner
    rows = [_costs_at(left, right, x, vv + offsets + e, seen) for e in range(-vertical_range, vertical_range + 1)]
    c = np.stack(rows, -1).astype(np.float64)
    k = np.argmin(c, 2)
    n = c.shape[2]
    c0 = np.take_along_axis(c, k[..., None], 2)[..., 0]
    cm = np.take_along_axis(c, np.clip(k - 1, 0, n - 1)[..., None], 2)[..., 0]
    cp = np.take_along_axis(c, np.clip(k + 1, 0, n - 1)[..., None], 2)[..., 0]
    slope = np.maximum(cm, cp) - c0
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(slope > 0, 0.5 * (cm - cp) / slope, 0.0)
    frac = np.where((k > 0) & (k < n - 1), np.clip(frac, -0.5, 0.5), 0.0)
    out = offsets + (k - vertical_range) + frac
    return np.where(c0 < FAR, out, offsets).astype(np.float32)


@njit(cache=True, nogil=True)
def _winner_rows(left, right, winner, offsets, vr, seen, out):  # pragma: no cover - compiled
    h, w = left.shape[:2]
    n = 2 * vr + 1
    c = np.empty(n, np.int64)
    for v in range(h):
        for u in range(w):
            x = u - winner[v, u]
            kb = 0
            for k in range(n):
                y = v + offsets[v, u] + k - vr
                c[k] = FAR
                if x >= 0 and x < w and y >= 0 and y < h and seen[y, x]:
                    c[k] = _ternary_cost(left[v, u, 0], left[v, u, 1], right[y, x, 0], right[y, x, 1])
                if c[k] < c[kb]:
                    kb = k
            frac = 0.0
            if kb > 0 and kb < n - 1:
                cm, c0, cp = np.float64(c[kb - 1]), np.float64(c[kb]), np.float64(c[kb + 1])
                slope = max(cm, cp) - c0
                if slope > 0:
                    frac = min(max(0.5 * (cm - cp) / slope, -0.5), 0.5)
            out[v, u] = np.float32(offsets[v, u] + kb - vr + frac) if c[kb] < FAR else np.float32(offsets[v, u])


def winner_rows_numba(
    left: NDArray[np.uint64], right: NDArray[np.uint64], winner: NDArray[np.int32], offsets: NDArray[np.int32],
    vertical_range: int, seen: NDArray[np.bool_],
) -> NDArray[np.float32]:
    """The compiled twin of :func:`winner_rows_numpy`."""
    out = np.empty(left.shape[:2], np.float32)
    c = np.ascontiguousarray
    _winner_rows(c(left), c(right), c(winner, dtype=np.int32), c(offsets, dtype=np.int32), int(vertical_range),
                 c(seen, dtype=np.bool_), out)
    return out


winner_rows = winner_rows_numba


aggregate = aggregate_numba
both_winners = both_winners_numba
level_tests = level_tests_numba






@dataclass(frozen=True)
class SemiGlobal:
    """The thresholds of the semi-global matcher (``match(..., method='semiglobal')``).

    Attributes
    ----------
    sigma : float
        σ of the ∇²G operator whose signs make the descriptors, pixels of each scale.
    noise_threshold : float
        A ∇²G value within this many standard deviations of the image noise's ∇²G of zero has no sign (the
        noise is estimated once on the full-resolution pair, :func:`binpick.prism.filters.image_noise`, and
        falls with each halving); 0 signs every value. 2 was chosen on the bench piles
        (``docs/experiments/stereo_noise.py``): bad-2 without the
        bin under the random texture, laser dots, speckle and flood light 11.6, 11.4, 11.3, 69.0 % with 0,
        11.1, 11.0, 10.6, 67.3 with 1, 10.5, 10.8, 10.5, 63.7 with 2, 10.9, 11.0, 11.2, 60.9 with 3; given the
        bin 48.8, 46.8, 44.7, 39.8 % under flood light and 0.48-0.63 % under the patterns with any. 3 would
        suit flood light better, but the estimate reads a texture of a pixel's grain as noise too (at 200 ×
        150 the random texture leaves half the positions unsigned at 3), and the pipeline on the nine 200
        × 150 piles of seeds 5-13 picked in 4 with 0 and with 2, in 3 with 1 and in 1 with 3.
        Middlebury tsukuba 3.77, 3.73, 3.55, 3.49 %, venus 2.79, 2.18, 2.13, 2.19 % with 0, 1, 2, 3.
    p1, p2 : int
        Penalties of a 1 px disparity change and of a larger one along a path, in the costs' units (a
        position of opposite signs costs 2, :data:`FAR` in all).
    tau : float
        The change of the left image between neighbours, in grey levels of 255 over the pair's range, that
        halves ``p2`` (depth changes where intensity does).
    coarse_range : int
        The coarsest scale is the first, halving from full resolution, whose disparity range is at most
        this many pixels (or a quarter of full resolution); it searches its whole range.
    band : int
        Each finer scale searches the coarser answer's range over a 3 × 3 neighbourhood, doubled, widened
        by ``band`` pixels each way...
    candidates : int
        ...in a band of this many disparities (centred on the pixel's own guide where that range is wider).
    warp_sigma : float
        σ of the Gaussian that smooths the coarser answer into the field each finer scale's right image is
        warped by, pixels of that scale.
    uniqueness : float
        A winner is kept where every candidate more than 1 px from it costs at least ``1 + uniqueness``
        times as much.
    refine_sigma : float
        σ of the ∇²G images of the final gradient refinement, full-resolution pixels.
    settle_by : {'patches', 'descriptors'}
        How the pixels a ``background`` explains are found. ``'patches'`` (the default): as
        ``method='rounds'`` settles them, a 16-pixel patch's sign correlation on the right image warped by
        it, and a match in front of it falls back to it where a 5 × 5 window of the intensities says so.
        ``'descriptors'``: on the matcher's own descriptors, as ``settle``, ``settle_margin``,
        ``settle_cost`` and ``fall_back`` say below; on the bench piles given the bin a seventh of the
        match's time (the patches nearly a third) and about as accurate (bad-2 0.63-0.78 against
        0.49-0.60 %, the median height error 0.25-0.27 against 0.28 mm, 25.7 against 44.7 % under flood
        light), but on the 320 × 240 piles of the pipeline's tests, whose parts have less texture, it
        moves most of a part's pixels onto the bin (a part's descriptor costs as little there as at its
        match).
    settle : bool
        Given a ``background``, settle the pixels it explains on it (``settle_by``). With
        ``'descriptors'`` the pixels it explains take its disparity: where the cost of a pixel's
        descriptor at the backdrop's disparity (on the right ∇²G image warped by it) is at most
        ``settle_cost`` and at most the winner's unaggregated cost plus ``settle_margin`` (any, where the
        tests left no winner).
    settle_margin, settle_cost : int
        In the costs' units. 4 and 50 were chosen on the bench piles given the bin (bad-2 under the random
        texture, laser dots and speckle 0.66, 0.79, 0.78 % with the margin 0, 0.65, 0.79, 0.75 with 2,
        0.65, 0.78, 0.74 with 4, 0.64, 0.81, 0.73 with 8, with the cost 40; the median height error
        0.25-0.27 mm with each; with the margin 4, 0.68, 0.79, 0.79 % with the cost 30, 0.63, 0.78, 0.73
        with 50, 0.64, 0.78, 0.74 with none). A settled pixel takes the bin's disparity itself: the best of
        ±1 px around it gave bad-2 0.62, 0.78, 0.72 % but the median height error 0.29 mm.
    fall_back : bool
        Given a ``background``, a match in front of it falls back to it (``settle_by``). With
        ``'descriptors'``: a match more than 1 px in front of it falls back to it where its best
        ``5 × 5`` window of the descriptor (of the 15 that hold the pixel, :func:`window_masks`) costs less
        at the backdrop than at the match: the window clear of a part's edge tells a floor pixel beside
        it, which its whole ``7 × 9`` window, mostly on the part, does not. On the bench piles given the bin
        (random texture, laser dots; the settling then searching ±1 px around the bin) bad-2 0.82, 0.86 %
        without it, 0.62, 0.77 with 5 × 5 windows, 0.68, 0.83 with 3 × 5, 0.65, 0.75 with 5 × 7, 0.72,
        0.83 with 3 × 3.
    narrow_holes : int
        Fill the holes left by the tests up to this many pixels wide along a row, between two matches, from
        the farther of the two (:func:`binpick.prism.fields.fill_narrow_holes`); 0 fills none. 8 was chosen
        on Middlebury's tsukuba (bad-2 5.20, 4.23, 3.77, 3.66 % with 0, 4, 8, 16) and checked on venus (3.59
        -> 2.39 %) and the bench piles, whose median height error without the bin 16 lifts past 0.4 mm.
    paths : {4, 8}
        The aggregation's path directions: the rows and the columns both ways, or those and the two
        diagonals. Four were chosen on the bench piles (bad-2 without the bin 12.9 against 18.2 % under the
        random texture, 13.0 against 17.5 % under laser dots, 12.5 against 18.2 % under speckle; given the
        bin 0.51-0.63 against 0.54-0.66 %) and checked on Middlebury (tsukuba 3.77 against 3.82 %, venus
        2.79 against 2.33 %); they take about half the aggregation's time.
    """

    sigma: float = 1.2
    noise_threshold: float = 2.0
    p1: int = 24
    p2: int = 256
    tau: float = 16.0
    coarse_range: int = 40
    band: int = 2
    candidates: int = 8
    warp_sigma: float = 2.0
    uniqueness: float = 0.02
    refine_sigma: float = 2.0
    settle_by: Literal["patches", "descriptors"] = "patches"
    settle: bool = True
    settle_margin: int = 4
    settle_cost: int = 50
    fall_back: bool = True
    narrow_holes: int = 8
    paths: int = 4

    def __post_init__(self) -> None:
        _check_paths(self.paths)
        if self.settle_by not in ("patches", "descriptors"):
            msg = f"settle_by must be 'patches' or 'descriptors', got {self.settle_by!r}"
            raise InputError(msg)
        if not self.noise_threshold >= 0:
            msg = f"noise_threshold must be >= 0 (0 signs every value), got {self.noise_threshold!r}"
            raise InputError(msg)


def match_semiglobal(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    dmin: int,
    dmax: int,
    *,
    vertical_range: int,
    refine: int,
    lr_tolerance: float,
    vguide: VerticalGuide | None,
    backdrop: Backdrop | None,
    settings: SemiGlobal,
) -> Level | None:
    """Coarse-guides-fine semi-global matching of ∇²G sign descriptors (see ``match``'s Notes).

    The coarsest scale searches its whole range on the right image as it is. Each finer one warps the
    right ∇²G image once by a smooth field through the coarser answer, ``right(u - g(u), v + e(u))``, and
    searches a narrow band of whole residual disparities ``r`` in the warped image: a left pixel ``u``
    matched to warped pixel ``u - r`` lies at disparity ``r + g(u - r)``, exactly, and a surface slanted
    in depth is no longer sheared under the descriptor's window. The aggregation runs over the residuals,
    which a smooth surface keeps nearly constant.
    """

    s = settings
    h, w = left.shape
    lo_i = min(float(left.min()), float(right.min()))
    grey = 255.0 / max(max(float(left.max()), float(right.max())) - lo_i, 1e-12)
    factor = 1
    while factor < 4 and (dmax - dmin) / factor > s.coarse_range and min(h, w) // (2 * factor) >= 32:
        factor *= 2
    guide: NDArray[np.float32] | None = None
    # without a table, the rows searched about the coarser scale's winners' rows (none at the coarsest)
    rows_guide: NDArray[np.float32] | None = None
    lev: Level | None = None
    noise = 0.5 * (image_noise(left) + image_noise(right)) * s.noise_threshold * log_noise_gain(s.sigma)
    while factor >= 1:
        lf, rf = reduce_image(left, factor), reduce_image(right, factor)
        hl, wl = lf.shape
        uu = np.arange(wl, dtype=np.float32)[None, :]
        vv = np.arange(hl, dtype=np.float32)[:, None]
        lo_all, hi_all = math.floor(dmin / factor), math.ceil(dmax / factor)
        threshold = noise / factor  # an area average of factor² pixels: the noise falls by factor
        dl = sign_descriptors(laplacian_of_gaussian(lf, s.sigma), threshold)
        rlog = laplacian_of_gaussian(rf, s.sigma)
        if guide is None:  # the coarsest scale: the whole range, on the right image as it is
            n = hi_all - lo_all + 1
            field = np.zeros((hl, wl), np.float32)
            lo = np.full((hl, wl), lo_all, np.int32)
            center = np.full((hl, wl), 0.5 * (dmin + dmax), np.float32)
            seen = np.ones((hl, wl), bool)
        else:  # a finer one: the right image warped by the coarser answer, a band of residuals around it
            g = resize_field(guide, (hl, wl)) * 2.0  # the coarser scale's disparities, in this scale's pixels
            if backdrop is not None:  # nothing lies behind the backdrop: the guide raised to it
                bd, known, _ = backdrop.at((hl, wl), factor)
                g = np.where(known & (g < bd), bd, g).astype(np.float32)
            n = min(s.candidates, hi_all - lo_all + 1)
            field = cv2.GaussianBlur(g, (0, 0), s.warp_sigma) if s.warp_sigma > 0 else g
            lo = residual_band(g, field, s.band, n, lo_all, hi_all)
            center = field * factor
        if backdrop is not None:  # nothing lies behind the backdrop: no band starts more than 1 px behind it
            bd, known, _ = backdrop.at((hl, wl), factor)
            lo = np.where(known, np.maximum(lo, np.floor(bd - 1.0 - field)), lo)
            lo = np.clip(lo, np.floor(lo_all - field), np.ceil(hi_all - field) - n + 1).astype(np.int32)
        if vguide is not None:
            vfield = (vguide.predict(center, factor) / factor).astype(np.float32)
        elif rows_guide is not None:
            vfield = resize_field(rows_guide, (hl, wl)) * 2.0
        else:
            vfield = np.zeros((hl, wl), np.float32)
        if guide is None:
            dr = sign_descriptors(rlog, threshold)
            offsets = np.rint(vfield).astype(np.int32)
        else:
            mx, my = uu - field, vv + vfield
            seen = (mx >= 0) & (mx <= wl - 1) & (my >= 0) & (my <= hl - 1)
            dr = sign_descriptors(cv2.remap(rlog, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), threshold)
            offsets = np.zeros((hl, wl), np.int32)
        # with a vertical table its prediction is taken as it is, at every scale: no search around it (at the
        # coarsest, searching a row either side of it too raised bad-2 on the bench piles, 11.6 -> 12.9 %)
        vr = vertical_range if vguide is None else 0
        if rows_guide is not None:
            # without one, a finer scale searches a row either side of the coarser winners' rows: on the
            # bench's dots plates, the pile's median height error through their tables 0.27, 0.27, 0.30 mm
            # searching 1, 2 and every row of vertical_range (8) there
            vr = min(vr, 1)
        cost = band_costs(dl, dr, lo, n, offsets, vr, seen)
        total = aggregate(cost, lo, (lf - lo_i) * grey, s.p1, s.p2, s.tau, s.paths)
        j, off, best, second, back = both_winners(total, lo)
        # r, the residual: the disparity adds the field where it lands
        consistent, valid, agreement, distinct, r = level_tests(j, off, best, second, back, cost, lo, lr_tolerance,
                                                               s.uniqueness)
        at = uu - r
        at_v = np.broadcast_to(vv, at.shape).astype(np.float32)
        if guide is None:
            d = r
        else:
            d = r + cv2.remap(field, at, at_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if vguide is None and vr > 0:  # the winners' rows, in the right image as warped, are the offsets
            rows = winner_rows(dl, dr, j, offsets, vr, seen)
            vfield = rows if guide is None else rows + cv2.remap(vfield, at, at_v, cv2.INTER_LINEAR,
                                                                 borderMode=cv2.BORDER_REPLICATE)
        if factor > 1:
            filled = fill_background(np.where(valid, d, np.nan).astype(np.float32), valid) if valid.any() else None
            guide = filled if filled is not None else np.full((hl, wl), 0.5 * (lo_all + hi_all), np.float32)
            if vguide is None and vr > 0 and valid.any():
                rows_guide = fill_background(np.where(valid, vfield, np.nan).astype(np.float32), valid)
            factor //= 2
            continue
        lev = Level(
            np.where(valid, d, np.nan).astype(np.float32), np.where(valid, vfield, np.nan).astype(np.float32),
            agreement, distinct, valid, consistent=consistent,
        )
        if backdrop is not None and s.settle and s.settle_by == "descriptors":
            lev = _on_backdrop(lev, dl, rlog, dr, j, seen, backdrop, vguide, threshold, s)
        break
    if lev is None:
        return None
    if backdrop is not None and s.settle and s.settle_by == "patches":
        # the pixels the backdrop explains settled on it as the rounds settle them: a patch's sign
        # correlation on the right image warped by the backdrop
        sigma = sigma_of_width(8.0)
        level_backdrop = backdrop.at((h, w), 1)
        settled = settled_by_backdrop(
            laplacian_of_gaussian(left, sigma) > 0, right, level_backdrop, vguide, sigma=sigma, patch=16,
            kind=EQUIANGULAR, limits=(0.6, 0.02, math.floor(dmin), math.ceil(dmax), lr_tolerance),
        )
        lev = with_settled(lev, settled)
        if s.fall_back:
            lev = fallen_back(left, right, lev, settled, level_backdrop)
    if not lev.valid.any():
        return None
    if refine > 0:  # polished where the refinement stays near the match; the match kept where it does not
        polished = refine_level(left, right, lev, sigma=s.refine_sigma, window=s.refine_sigma * 1.5,
                           iterations=refine, vertical=vertical_range > 0 and vguide is None,
                           left_gradients=backdrop is not None)
        near = polished.valid & (np.abs(polished.disparity - lev.disparity) < 0.5)
        lev = replace(
            lev, disparity=np.where(near, polished.disparity, lev.disparity).astype(np.float32),
            vertical=np.where(near, polished.vertical, lev.vertical).astype(np.float32),
        )
    return lev


_FALL_BACK_WINDOW = (5, 5)  # rows, columns (SemiGlobal.fall_back)


def _on_backdrop(
    lev: Level, left_descriptors: NDArray[np.uint64], right_log: NDArray[np.float32],
    right_descriptors: NDArray[np.uint64], winner: NDArray[np.int32], seen: NDArray[np.bool_], backdrop: Backdrop,
    vguide: VerticalGuide | None, threshold: float, s: SemiGlobal,
) -> Level:
    """The finest level with the pixels the backdrop explains on it (:class:`SemiGlobal`'s ``settle`` and
    ``fall_back``): ``right_descriptors``, ``winner`` and ``seen`` are the scale's warped right
    descriptors, whole residual winners and seen right pixels."""
    h, w = lev.disparity.shape
    bd, known, _ = backdrop.at((h, w), 1)
    bd = np.where(known, bd, 0).astype(np.float32)
    if vguide is not None:
        # the table's offset at the backdrop from half resolution, a quarter of the polynomial's work: on
        # the bench piles within 0.03 px of the full-resolution one at 99 % of the bin's pixels
        half = backdrop.at((h // 2, w // 2), 2)[0] * 2
        eb = cv2.resize(vguide.predict(half, 2), (w, h), interpolation=cv2.INTER_LINEAR)
    else:
        eb = np.zeros((h, w), np.float32)
    mx = np.arange(w, dtype=np.float32)[None, :] - bd
    my = np.arange(h, dtype=np.float32)[:, None] + eb
    inside = known & (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
    behind = sign_descriptors(cv2.remap(right_log, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE),
                              threshold)
    front = lev.valid & inside & (np.where(lev.valid, lev.disparity, 0) > bd + 1.0)
    masks = window_masks(*_FALL_BACK_WINDOW) if s.fall_back else np.zeros(0, np.uint64)
    cost, least = window_costs(left_descriptors, behind, np.zeros((h, w), np.int32), inside, front, masks)
    own = np.where(lev.valid, np.rint((1.0 - lev.agreement) * FAR), FAR)
    on = inside & (cost <= np.minimum(own + s.settle_margin, s.settle_cost))
    if s.fall_back:
        front &= ~on
        _, at_match = window_costs(left_descriptors, right_descriptors, winner, seen, front, masks)
        on |= front & (least < at_match)
    agreement = np.where(on, 1.0 - cost.astype(np.float32) / FAR, lev.agreement).astype(np.float32)
    return taken(lev, on, bd, eb.astype(np.float32), agreement, lev.distinctiveness)


def residual_band_numpy(
    guide: NDArray[np.float32], field: NDArray[np.float32], band: int, n: int, lo_all: int, hi_all: int
) -> NDArray[np.int32]:
    """The first residual disparity of each pixel's ``n`` candidates in the right image warped by ``field``:
    the guide's range over 3 × 3 pixels (both sides of an edge), widened by ``band`` and centred in the
    ``n``, or ``n`` centred on the pixel's own guide where that range is wider; kept inside ``lo_all ..
    hi_all``."""
    kernel = np.ones((3, 3), np.uint8)
    g = np.ascontiguousarray(guide, dtype=np.float32)
    lo = np.floor(cv2.erode(g, kernel) - field) - band
    span = np.ceil(cv2.dilate(g, kernel) - field) + band - lo + 1
    first = np.where(span > n, np.rint(g - field) - n // 2, lo - (n - span) // 2)
    first = np.clip(first, np.floor(lo_all - field), np.ceil(hi_all - field) - n + 1)
    return first.astype(np.int32)


@njit(cache=True, nogil=True)
def _residual_band(guide, field, band, n, lo_all, hi_all, out):  # pragma: no cover - compiled
    h, w = guide.shape
    fb, fn, half = np.float32(band), np.float32(n), np.float32(n // 2)
    f_lo, f_hi = np.float32(lo_all), np.float32(hi_all)
    row_min, row_max = np.empty((h, w), np.float32), np.empty((h, w), np.float32)
    for v in range(h):  # the 3 x 3 range in two passes: along the row, then down the column
        g = guide[v]
        for u in range(w):
            a, b, c = g[max(u - 1, 0)], g[u], g[min(u + 1, w - 1)]
            row_min[v, u] = min(a, min(b, c))
            row_max[v, u] = max(a, max(b, c))
    for v in range(h):
        up, down = max(v - 1, 0), min(v + 1, h - 1)
        for u in range(w):
            mn = min(row_min[up, u], min(row_min[v, u], row_min[down, u]))
            mx = max(row_max[up, u], max(row_max[v, u], row_max[down, u]))
            f = field[v, u]
            lo = np.floor(mn - f) - fb
            span = np.ceil(mx - f) + fb - lo + np.float32(1)
            first = np.rint(guide[v, u] - f) - half if span > fn else lo - np.floor((fn - span) / np.float32(2))
            first = min(max(first, np.floor(f_lo - f)), np.ceil(f_hi - f) - fn + np.float32(1))
            out[v, u] = np.int32(first)


def residual_band_numba(
    guide: NDArray[np.float32], field: NDArray[np.float32], band: int, n: int, lo_all: int, hi_all: int
) -> NDArray[np.int32]:
    """The compiled twin of :func:`residual_band_numpy`."""
    out = np.empty(guide.shape, np.int32)
    _residual_band(np.ascontiguousarray(guide, dtype=np.float32), np.ascontiguousarray(field, dtype=np.float32),
                   int(band), int(n), int(lo_all), int(hi_all), out)
    return out


residual_band = residual_band_numba

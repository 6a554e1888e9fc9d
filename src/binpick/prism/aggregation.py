"""Semi-global aggregation of a banded cost volume, and its winners (Hirschmüller 2008, after the
hierarchical, per-pixel-range form of Rothermel et al. 2012).

Each pixel ``p`` holds costs over its own band of ``N`` disparities starting at ``lo[p]``. Along each path
direction ``r`` the aggregated cost is

    ``L_r(p, d) = C(p, d) + min(L_r(q, d), L_r(q, d ± 1) + P1, min_k L_r(q, k) + P2) - min_k L_r(q, k)``

with ``q = p - r``, where ``L_r(q, d)`` is read in ``q``'s own band (a disparity outside it costs
``min_k L_r(q, k) + P2``, a jump). ``P2`` falls where the image changes between ``q`` and ``p``,
``P2(p, q) = max(P1, P2 τ / (τ + |I(p) - I(q)|))``: depth changes where intensity does. The paths' sums
are the aggregated volume; its winner at each pixel is
the disparity matched, a fit through the winner and its two neighbours places it to a fraction of a pixel,
and the best other candidate (not beside the winner) measures how distinct the winner is. The right
image's winners, for the left-right check, are read from the same volume: right pixel ``x`` takes the
disparity of least aggregated cost among the left candidates that land on it.

* :func:`aggregate` (:func:`aggregate_numba`) and :func:`aggregate_numpy`;
* :func:`winners` (:func:`winners_numba`) and :func:`winners_numpy`;
* :func:`right_winners` (:func:`right_winners_numba`) and :func:`right_winners_numpy`.

Each pair has the same signature and the same result; the tests check that they agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

__all__ = [
    "DIRECTIONS", "aggregate", "aggregate_numba", "aggregate_numpy", "right_winners", "right_winners_numba",
    "right_winners_numpy", "winners", "winners_numba", "winners_numpy",
]

# (dv, du) of each path: along the rows both ways, then down and up the columns and the two diagonals
DIRECTIONS = ((0, 1), (0, -1), (1, -1), (1, 0), (1, 1), (-1, -1), (-1, 0), (-1, 1))
# the compiled twin's two threads: the four paths that run down (and along the rows to the right), the four up
_SPLIT = np.array([[(0, 1), (1, -1), (1, 0), (1, 1)], [(0, -1), (-1, -1), (-1, 0), (-1, 1)]], np.int64)
_BIG = 1 << 20
_BIG16 = 8000  # the compiled paths' stand-in for _BIG: int16, and above any path cost (p2 < 4000)


def aggregate_numpy(
    cost: NDArray[np.uint8], lo: NDArray[np.int32], image: NDArray[np.float32], p1: int, p2: int, tau: float
) -> NDArray[np.uint16]:
    """The sum over :data:`DIRECTIONS` of the path costs ``L_r`` (module docstring).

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

    Returns
    -------
    (H, W, N) uint16 ndarray
    """
    h, w, n = cost.shape
    out = np.zeros((h, w, n), np.int64)
    idx = np.arange(n)
    for dv, du in DIRECTIONS:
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
            for j in range(n):
                a = pr[j + 1]
                b = np.int16(min(pr[j], pr[j + 2]) + p1)
                x = np.int16(np.int16(c[j]) + min(a, min(b, top)) - mp)
                nx[j] = x
                m = min(m, x)
            for j in range(n):
                o[j] += np.uint16(nx[j])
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
            for j in range(n):
                a = pr[j + 1]
                b = np.int16(min(pr[j], pr[j + 2]) + p1)
                x = np.int16(np.int16(c[j]) + min(a, min(b, top)) - mp)
                nx[j] = x
                m = min(m, x)
            nmin[u] = m
            for j in range(n):
                o[j] += np.uint16(nx[j])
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
        for k in range(4):
            _path(cost, lo, image, p1, p2, tau, split[t, k, 0], split[t, k, 1], out)


def aggregate_numba(
    cost: NDArray[np.uint8], lo: NDArray[np.int32], image: NDArray[np.float32], p1: int, p2: int, tau: float
) -> NDArray[np.uint16]:
    """The compiled twin of :func:`aggregate_numpy`: the four paths that run down the image (along the
    rows left to right, and down) in one pass over the rows, the four that run up in another, on a
    thread each."""
    ahead, back = np.zeros(cost.shape, np.uint16), np.zeros(cost.shape, np.uint16)
    _aggregate(np.ascontiguousarray(cost, dtype=np.uint8), np.ascontiguousarray(lo, dtype=np.int32),
               np.ascontiguousarray(image, dtype=np.float32), np.int32(p1), np.int32(p2), float(tau), _SPLIT, ahead,
               back)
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


@njit(cache=True, nogil=True, parallel=True)
def _winners(total, lo, disp, off, best, second):  # pragma: no cover - compiled
    h, w, n = total.shape
    for v in prange(h):
        for u in range(w):
            jb = 0
            cb = np.int32(total[v, u, 0])
            for j in range(1, n):
                c = np.int32(total[v, u, j])
                if c < cb:
                    cb = c
                    jb = j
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


def winners_numba(
    total: NDArray[np.uint16], lo: NDArray[np.int32]
) -> tuple[NDArray[np.int32], NDArray[np.float32], NDArray[np.int32], NDArray[np.int32]]:
    """The compiled twin of :func:`winners_numpy`."""
    h, w, _ = total.shape
    disp, off = np.empty((h, w), np.int32), np.empty((h, w), np.float32)
    best, second = np.empty((h, w), np.int32), np.empty((h, w), np.int32)
    _winners(np.ascontiguousarray(total), np.ascontiguousarray(lo, dtype=np.int32), disp, off, best, second)
    return disp, off, best, second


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


@njit(cache=True, nogil=True, parallel=True)
def _right_winners(total, base, out):  # pragma: no cover - compiled
    h, w, n = total.shape
    for v in prange(h):
        best = np.full(w, _BIG, np.int32)
        for u in range(w):
            out[v, u] = np.nan
        for u in range(w):
            for j in range(n):
                d = np.float32(base[v, u]) + np.float32(j)
                x = np.int64(np.rint(np.float32(u) - d))
                if x >= 0 and x < w:
                    c = np.int32(total[v, u, j])
                    if c < best[x]:
                        best[x] = c
                        out[v, x] = d


def right_winners_numba(total: NDArray[np.uint16], base: NDArray[np.float32]) -> NDArray[np.float32]:
    """The compiled twin of :func:`right_winners_numpy`."""
    out = np.empty(total.shape[:2], np.float32)
    _right_winners(np.ascontiguousarray(total), np.ascontiguousarray(base, dtype=np.float32), out)
    return out


aggregate = aggregate_numba
winners = winners_numba
right_winners = right_winners_numba

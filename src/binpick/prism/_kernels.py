"""Binary correlation of packed sign descriptors: numba kernels and their plain numpy references.

Each compiled function has a numpy twin with the same signature and the same result (STYLE.md rule 4);
the tests check that they agree on random input.

* :func:`correlate` — the agreement counts over a band of candidates (a cost volume).
* :func:`band_peaks` — the correlation peak of each pixel over its own band, its sub-pixel position,
  agreement and distinctiveness, without storing the volume (what matching uses).
* :func:`pack_rows` — the packed sign descriptors themselves, from :func:`row_windows` (each pixel's row
  of signs as one integer; the warped rounds' sweep uses them directly).
* :func:`fill_rows` — invalid entries of a field from the nearest valid ones on their row.
* :func:`relax` — Jacobi sweeps of a membrane over the unknown entries of a field.
* :func:`plane_points` — where the left camera's pixel rays meet the planes of their heights (elevation).
* :func:`polyval` — per-pixel polynomials of the normalised disparity (the height tables' vertical table).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numba.extending import intrinsic
from numpy.typing import NDArray

from binpick.geometry import Camera

__all__ = [
    "EQUIANGULAR",
    "PARABOLA",
    "band_peaks",
    "band_peaks_numba",
    "band_peaks_numpy",
    "correlate",
    "correlate_numba",
    "correlate_numpy",
    "fill_rows",
    "fill_rows_numba",
    "fill_rows_numpy",
    "pack_rows",
    "pack_rows_numba",
    "pack_rows_numpy",
    "plane_points",
    "plane_points_numba",
    "plane_points_numpy",
    "polyval",
    "polyval_numba",
    "polyval_numpy",
    "relax",
    "relax_numba",
    "relax_numpy",
    "row_windows",
]

EQUIANGULAR = 0
PARABOLA = 1

_F32 = NDArray[np.float32]
_Peaks = tuple[_F32, _F32, _F32, _F32, NDArray[np.bool_]]


@intrinsic
def _popcount(typingctx, x):
    """The CPU's population count of an unsigned integer of any width (LLVM ``ctpop``)."""
    sig = x(x)

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return sig, codegen


def _popcount_numpy(x: NDArray[np.uint64]) -> NDArray[np.int64]:
    """Population count of every ``uint64`` along the last axis, summed."""
    b = np.unpackbits(np.ascontiguousarray(x).view(np.uint8).reshape(*x.shape[:-1], -1), axis=-1)
    return b.sum(axis=-1, dtype=np.int64)


# --- the cost volume -------------------------------------------------------------------------------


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
            pc = _popcount_numpy(left[ok] ^ right[vr[ok], ur[ok]])
            out[ok, j, i] = (64 * k - pc).astype(np.int16)
    return out


@njit(cache=True, nogil=True)
def _correlate_numba(left, right, d_lo, n_d, e_lo, n_e, out):  # pragma: no cover - compiled
    h, w, k = left.shape
    nbits = 64 * k
    for v in range(h):
        for u in range(w):
            for j in range(n_e):
                vr = v + e_lo[v, u] + j
                for i in range(n_d):
                    ur = u - (d_lo[v, u] + i)
                    if vr < 0 or vr >= h or ur < 0 or ur >= w:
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


# --- peaks over per-pixel bands --------------------------------------------------------------------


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
def _subpixel_one(cm, c0, cp, kind):  # pragma: no cover - compiled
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
            _popcount(left[v, u, 0] ^ rr[ur, 0]) + _popcount(left[v, u, 1] ^ rr[ur, 1])
            + _popcount(left[v, u, 2] ^ rr[ur, 2]) + _popcount(left[v, u, 3] ^ rr[ur, 3])
        )
    pc = np.uint64(0)
    for q in range(k):
        pc += _popcount(left[v, u, q] ^ rr[ur, q])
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
        dd = _subpixel_one(float(cm), float(best), float(cp), kind) if inside else 0.0
        em = cost[at - nd] if bj > 0 else -1
        ep = cost[at + nd] if bj < n_e - 1 else -1
        de = _subpixel_one(float(em), float(best), float(ep), 1) if (em >= 0 and ep >= 0) else 0.0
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


# --- packing sign bits -----------------------------------------------------------------------------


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


# --- rays meeting planes of known height -----------------------------------------------------------


def plane_points_numpy(camera: Camera, height: NDArray[np.float32]) -> NDArray[np.float64]:
    """World points where the camera's pixel rays meet the planes ``z = height``.

    Parameters
    ----------
    camera : Camera
        Of the image size of ``height``; its rays are undistorted by :meth:`Camera.pixel_rays`.
    height : (H, W) float32 ndarray
        World z of each pixel's plane, mm; NaN where unknown.

    Returns
    -------
    (H, W, 3) float64 ndarray
        World XYZ, mm; NaN where the height is unknown.
    """
    rays = camera.pixel_rays(camera.pixel_grid())  # camera frame, z = 1, undistorted
    world_dirs = rays @ camera.pose.rotation  # R^T r
    c = camera.center
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height.astype(np.float64) - c[2]) / world_dirs[..., 2]
    return c + t[..., None] * world_dirs


@njit(cache=True, nogil=True)
def _plane_points_numba(height, fx, fy, cx, cy, dist, rot, c, iterations, out):  # pragma: no cover - compiled
    h, w = height.shape
    k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
    for v in range(h):
        yd = (v - cy) / fy
        for u in range(w):
            z = height[v, u]
            if np.isnan(z):
                out[v, u, 0] = np.nan
                out[v, u, 1] = np.nan
                out[v, u, 2] = np.nan
                continue
            xd = (u - cx) / fx
            x = xd
            y = yd
            for _ in range(iterations):  # Camera.undistort's fixed point, pixel by pixel, until it stands
                r2 = x * x + y * y
                radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
                dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
                dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
                xn, yn = (xd - dx) / radial, (yd - dy) / radial
                if xn == x and yn == y:
                    break
                x, y = xn, yn
            # world direction R^T (x, y, 1)
            d0 = rot[0, 0] * x + rot[1, 0] * y + rot[2, 0]
            d1 = rot[0, 1] * x + rot[1, 1] * y + rot[2, 1]
            d2 = rot[0, 2] * x + rot[1, 2] * y + rot[2, 2]
            t = (np.float64(z) - c[2]) / d2
            out[v, u, 0] = c[0] + t * d0
            out[v, u, 1] = c[1] + t * d1
            out[v, u, 2] = c[2] + t * d2


def plane_points_numba(camera: Camera, height: NDArray[np.float32]) -> NDArray[np.float64]:
    """The compiled twin of :func:`plane_points_numpy` (same signature, same result to rounding)."""
    h, w = height.shape
    out = np.empty((h, w, 3), dtype=np.float64)
    iterations = 20 if camera.has_distortion else 0
    _plane_points_numba(
        np.ascontiguousarray(height, dtype=np.float32), float(camera.fx), float(camera.fy), float(camera.cx),
        float(camera.cy), np.ascontiguousarray(camera.distortion, dtype=np.float64),
        np.ascontiguousarray(camera.pose.rotation, dtype=np.float64),
        np.ascontiguousarray(camera.center, dtype=np.float64), iterations, out,
    )
    return out


plane_points = plane_points_numba


# --- filling a field along its rows ----------------------------------------------------------------


def fill_rows_numpy(
    field: NDArray[np.float32], valid: NDArray[np.bool_], nearest: bool
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Invalid entries of each row from the nearest valid entries to their left and right.

    Parameters
    ----------
    field : (H, W) float32 ndarray
    valid : (H, W) bool ndarray
    nearest : bool
        True: the nearer of the two (the left one on a tie). False: the smaller of the two (a farther
        surface, as an occluded pixel sees). Where only one side has a valid entry, that one.

    Returns
    -------
    filled : (H, W) float32 ndarray
        Valid entries unchanged; invalid ones filled; rows without a valid entry take the field's value
        at their last column (they are to be filled otherwise).
    row_ok : (H,) bool ndarray
        Rows with at least one valid entry.
    """
    h, w = field.shape
    cols = np.arange(w)
    left = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None]
    has_l, has_r = left >= 0, right < w
    fl = field[rows, np.clip(left, 0, w - 1)]
    fr = field[rows, np.clip(right, 0, w - 1)]
    if nearest:
        pick = np.where(has_l & (~has_r | (cols - left <= right - cols)), fl, fr)
    else:
        pick = np.where(has_l & has_r, np.minimum(fl, fr), np.where(has_l, fl, fr))
    out = np.where(valid, field, pick).astype(np.float32)
    return out, valid.any(axis=1)


@njit(cache=True, nogil=True, parallel=True)
def _fill_rows_numba(field, valid, nearest, out, row_ok):  # pragma: no cover - compiled
    h, w = field.shape
    for y in prange(h):  # rows are independent
        right = np.empty(w, dtype=np.int64)
        nxt = w
        for x in range(w - 1, -1, -1):
            if valid[y, x]:
                nxt = x
            right[x] = nxt
        prev = -1
        for x in range(w):
            if valid[y, x]:
                prev = x
                out[y, x] = field[y, x]
                continue
            r = right[x]
            fl = field[y, max(prev, 0)]
            fr = field[y, min(r, w - 1)]
            if prev >= 0 and r < w:
                if nearest:
                    out[y, x] = fl if x - prev <= r - x else fr
                else:
                    out[y, x] = min(fl, fr)
            elif prev >= 0:
                out[y, x] = fl
            else:
                out[y, x] = fr
        row_ok[y] = right[0] < w


def fill_rows_numba(
    field: NDArray[np.float32], valid: NDArray[np.bool_], nearest: bool
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """The compiled twin of :func:`fill_rows_numpy` (same signature, same result)."""
    h, w = field.shape
    out = np.empty((h, w), dtype=np.float32)
    row_ok = np.empty(h, dtype=np.bool_)
    _fill_rows_numba(
        np.ascontiguousarray(field, dtype=np.float32), np.ascontiguousarray(valid, dtype=np.bool_), bool(nearest),
        out, row_ok,
    )
    return out, row_ok


fill_rows = fill_rows_numba


# --- relaxing a membrane ---------------------------------------------------------------------------


def relax_numpy(
    start: NDArray[np.float32], known: NDArray[np.bool_], iterations: int
) -> NDArray[np.float32]:
    """Jacobi sweeps of the membrane (Laplace) equation over the unknown entries of a field.

    Parameters
    ----------
    start : (H, W) float32 ndarray
        The field to start from; its ``known`` entries stay as they are.
    known : (H, W) bool ndarray
    iterations : int
        Sweeps; each sets every unknown entry to the mean of its four neighbours of the sweep before
        (the border replicated).

    Returns
    -------
    (H, W) float32 ndarray
    """
    x = np.ascontiguousarray(start, dtype=np.float32)
    for _ in range(iterations):
        p = np.pad(x, 1, mode="edge")
        mean = np.float32(0.25) * ((p[:-2, 1:-1] + p[2:, 1:-1]) + (p[1:-1, :-2] + p[1:-1, 2:]))
        x = np.where(known, x, mean).astype(np.float32)
    return x


@njit(cache=True, nogil=True)
def _relax_numba(x, known, iterations, y):  # pragma: no cover - compiled
    h, w = x.shape
    q = np.float32(0.25)
    for _ in range(iterations):
        for v in range(h):
            vm = max(v - 1, 0)
            vp = min(v + 1, h - 1)
            for u in range(w):
                if known[v, u]:
                    y[v, u] = x[v, u]
                    continue
                um = max(u - 1, 0)
                up = min(u + 1, w - 1)
                y[v, u] = q * ((x[vm, u] + x[vp, u]) + (x[v, um] + x[v, up]))
        x, y = y, x
    return x


def relax_numba(start: NDArray[np.float32], known: NDArray[np.bool_], iterations: int) -> NDArray[np.float32]:
    """The compiled twin of :func:`relax_numpy` (same signature, same result)."""
    x = np.array(start, dtype=np.float32, order="C")
    return _relax_numba(x, np.ascontiguousarray(known, dtype=np.bool_), int(iterations), np.empty_like(x))


relax = relax_numba


# --- per-pixel polynomials ---------------------------------------------------------------------------


def polyval_numpy(
    coef: NDArray[np.float64], d: NDArray[np.float64], center: float, scale: float
) -> NDArray[np.float64]:
    """``sum_j coef[j] t^j`` at every pixel, ``t = (d - center) / scale`` (0 where ``d`` is not finite).

    Parameters
    ----------
    coef : (R, H, W) float64 ndarray
        Each pixel's coefficients, constant term first.
    d : (H, W) float64 ndarray
        Disparity, px.
    center, scale : float
        The normalisation of ``d``.

    Returns
    -------
    (H, W) float64 ndarray
        By Horner's rule, highest power first.
    """
    t = np.nan_to_num((d - center) / scale)
    out = np.zeros(d.shape)
    for j in range(coef.shape[0] - 1, -1, -1):
        out *= t
        out += coef[j]
    return out


@njit(cache=True, nogil=True, parallel=True)
def _polyval_numba(coef, d, center, scale, chunks, out):  # pragma: no cover - compiled
    """Horner's rule a row at a time, each step over the whole row: a loop over the coefficients inside the
    one over the pixels stays scalar (0.70 against 0.23 ms at 640 x 480)."""
    r, h, w = coef.shape
    big = 1.7976931348623157e308
    for c in prange(chunks):
        t = np.empty(w, np.float64)
        for v in range(c * h // chunks, (c + 1) * h // chunks):
            dv, acc = d[v], out[v]
            for u in range(w):  # nan_to_num's: NaN to 0, infinities to the largest floats
                x = (dv[u] - center) / scale
                x = x if np.isfinite(x) else (0.0 if np.isnan(x) else (big if x > 0 else -big))
                t[u] = x
                acc[u] = 0.0
            for j in range(r - 1, -1, -1):
                cj = coef[j, v]
                for u in range(w):
                    acc[u] = acc[u] * t[u] + cj[u]


def polyval_numba(
    coef: NDArray[np.float64], d: NDArray[np.float64], center: float, scale: float
) -> NDArray[np.float64]:
    """The compiled twin of :func:`polyval_numpy` (same signature, same result)."""
    out = np.empty(d.shape, np.float64)
    _polyval_numba(
        np.ascontiguousarray(coef, dtype=np.float64), np.ascontiguousarray(d, dtype=np.float64), float(center),
        float(scale), max(1, min(8, d.shape[0])), out,
    )
    return out


polyval = polyval_numba

"""Kernels of a disparity map's last steps, each beside its numpy twin (same signature, same result).

* :func:`speckle_codes` — the fixed-point disparities ``cv2.filterSpeckles`` takes.
* :func:`masked_maps` — the map's disparity, vertical offset, quality and distinctiveness, NaN (or 0)
  where invalid, in one pass instead of a dozen whole-image numpy operations.
* :func:`cell_sums` — count, disparity sum and quality sum of the valid pixels of each grid cell.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

__all__ = [
    "NO_CODE", "cell_sums", "cell_sums_numba", "cell_sums_numpy", "masked_maps", "masked_maps_numba",
    "masked_maps_numpy", "speckle_codes", "speckle_codes_numba", "speckle_codes_numpy",
]

_F32 = NDArray[np.float32]
NO_CODE = np.iinfo(np.int16).min  # the code of a pixel without a disparity


def speckle_codes_numpy(disparity: _F32, valid: NDArray[np.bool_]) -> NDArray[np.int16]:
    """Disparity in 1/16 px as int16 (clipped to ±32000), :data:`NO_CODE` where not valid.

    Parameters
    ----------
    disparity : (H, W) float32 ndarray
        Pixels; may be NaN where not valid.
    valid : (H, W) bool ndarray

    Returns
    -------
    (H, W) int16 ndarray
    """
    scaled = np.clip(np.nan_to_num(disparity).astype(np.float32) * np.float32(16), -32000, 32000)
    return np.where(valid, np.rint(scaled), NO_CODE).astype(np.int16)


@njit(cache=True, nogil=True, parallel=True)
def _speckle_codes(disparity, valid, out):  # pragma: no cover - compiled
    h, w = disparity.shape
    for v in prange(h):
        for u in range(w):
            x = disparity[v, u]
            x = np.float32(0.0) if np.isnan(x) else x * np.float32(16)
            x = min(max(x, np.float32(-32000)), np.float32(32000))
            out[v, u] = np.int16(np.rint(x)) if valid[v, u] else np.int16(NO_CODE)


def speckle_codes_numba(disparity: _F32, valid: NDArray[np.bool_]) -> NDArray[np.int16]:
    """The compiled twin of :func:`speckle_codes_numpy` (same signature, same result)."""
    out = np.empty(disparity.shape, np.int16)
    c = np.ascontiguousarray
    _speckle_codes(c(disparity, dtype=np.float32), c(valid, dtype=np.bool_), out)
    return out


speckle_codes = speckle_codes_numba


def masked_maps_numpy(
    disparity: _F32, vertical: _F32, agreement: _F32, distinct: _F32, valid: NDArray[np.bool_]
) -> tuple[_F32, _F32, _F32, _F32]:
    """The map's arrays where ``valid``: disparity, vertical and distinctiveness NaN elsewhere, quality 0.

    Parameters
    ----------
    disparity, vertical : (H, W) float32 ndarray
        Pixels.
    agreement, distinct : (H, W) float32 ndarray
        Peak agreement fraction and distinctiveness.
    valid : (H, W) bool ndarray

    Returns
    -------
    disparity, vertical, quality, distinctiveness : (H, W) float32 ndarray
        Quality is ``2 agreement - 1`` clipped to ``[0, 1]``.
    """
    nan = np.float32(np.nan)
    quality = np.clip(np.float32(2) * agreement.astype(np.float32) - np.float32(1), 0, 1)
    return (
        np.where(valid, disparity, nan).astype(np.float32), np.where(valid, vertical, nan).astype(np.float32),
        np.where(valid, quality, 0).astype(np.float32), np.where(valid, distinct, nan).astype(np.float32),
    )


@njit(cache=True, nogil=True, parallel=True)
def _masked_maps(disparity, vertical, agreement, distinct, valid, o_d, o_e, o_q, o_s):  # pragma: no cover
    h, w = disparity.shape
    nan = np.float32(np.nan)
    for v in prange(h):
        for u in range(w):  # every select of values loaded before it: a load in a branch stays scalar on AVX2
            ok, d, e, s = valid[v, u], disparity[v, u], vertical[v, u], distinct[v, u]
            q = min(max(np.float32(2) * agreement[v, u] - np.float32(1), np.float32(0)), np.float32(1))
            o_d[v, u] = d if ok else nan
            o_e[v, u] = e if ok else nan
            o_q[v, u] = q if ok else np.float32(0)
            o_s[v, u] = s if ok else nan


def masked_maps_numba(
    disparity: _F32, vertical: _F32, agreement: _F32, distinct: _F32, valid: NDArray[np.bool_]
) -> tuple[_F32, _F32, _F32, _F32]:
    """The compiled twin of :func:`masked_maps_numpy` (same signature, same result)."""
    outs = [np.empty(disparity.shape, np.float32) for _ in range(4)]
    c = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    _masked_maps(
        c(disparity), c(vertical), c(agreement), c(distinct), np.ascontiguousarray(valid, dtype=np.bool_), *outs
    )
    return outs[0], outs[1], outs[2], outs[3]


masked_maps = masked_maps_numba


def cell_sums_numpy(
    disparity: _F32, quality: _F32, valid: NDArray[np.bool_], nx: int, ny: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Count, disparity sum and quality sum of the valid pixels of each of ``nx × ny`` cells.

    Parameters
    ----------
    disparity, quality : (H, W) float32 ndarray
    valid : (H, W) bool ndarray
    nx, ny : int
        Cells across and down, ``1 <= nx <= W``, ``1 <= ny <= H``; pixel column ``u`` is in cell
        column ``u nx // W``, row ``v`` in cell row ``v ny // H``.

    Returns
    -------
    n, disparity_sum, quality_sum : (ny, nx) float64 ndarray
    """
    h, w = disparity.shape
    cu = np.minimum((np.arange(w) * nx) // w, nx - 1)
    cv = np.minimum((np.arange(h) * ny) // h, ny - 1)
    cell = (cv[:, None] * nx + cu[None, :])[valid]
    sums = [
        np.bincount(cell, weights=None if x is None else x[valid].astype(np.float64), minlength=nx * ny)
        for x in (None, disparity, quality)
    ]
    return tuple(s.astype(np.float64).reshape(ny, nx) for s in sums)  # type: ignore[return-value]


@njit(cache=True, nogil=True, parallel=True)
def _cell_sums(disparity, quality, valid, nx, ny, n, sd, sq):  # pragma: no cover - compiled
    h, w = disparity.shape
    starts = np.empty(nx + 1, np.int64)  # cell column c holds pixel columns starts[c] .. starts[c + 1] - 1
    c = 0
    for u in range(w):
        while c <= min((u * nx) // w, nx - 1):
            starts[c] = u
            c += 1
    while c <= nx:
        starts[c] = w
        c += 1
    for cv in prange(ny):  # a row of cells is its own: each cell's pixels are added in the twin's order
        for v in range(h):
            if min((v * ny) // h, ny - 1) != cv:
                continue
            dv, qv, ok = disparity[v], quality[v], valid[v]
            for c in range(nx):  # a cell's sums in registers along its run of the row (0.30 -> 0.18 ms, 640 x 480)
                a_n, a_d, a_q = n[cv, c], sd[cv, c], sq[cv, c]
                for u in range(starts[c], starts[c + 1]):
                    if ok[u]:
                        a_n += 1.0
                        a_d += np.float64(dv[u])
                        a_q += np.float64(qv[u])
                n[cv, c], sd[cv, c], sq[cv, c] = a_n, a_d, a_q


def cell_sums_numba(
    disparity: _F32, quality: _F32, valid: NDArray[np.bool_], nx: int, ny: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The compiled twin of :func:`cell_sums_numpy` (same signature, same sums: pixels added in the same order)."""
    outs = [np.zeros((ny, nx), np.float64) for _ in range(3)]
    c = np.ascontiguousarray
    _cell_sums(c(disparity), c(quality), c(valid, dtype=np.bool_), int(nx), int(ny), *outs)
    return outs[0], outs[1], outs[2]


cell_sums = cell_sums_numba

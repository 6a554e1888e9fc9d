"""Least-squares planes through the valid entries of a window around every hole of a field.

The moments of each window — how many valid entries, their offsets, squared offsets, values and
value-weighted offsets — are differences of summed-area tables (float64, exact for the counts and
offsets), so a window of any size costs four lookups per moment; the plane's value at the hole is then
Cramer's rule on the 3 × 3 normal equations.

* :func:`plane_values` (:func:`plane_values_numba`) and its numpy reference :func:`plane_values_numpy`:
  the same signature, the same result.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

__all__ = ["plane_values", "plane_values_numba", "plane_values_numpy"]

_CHANNELS = 9  # m, m x, m y, m x², m y², m x y, f, f x, f y


def _solve(
    s0: NDArray, sx: NDArray, sy: NDArray, sxx: NDArray, syy: NDArray, sxy: NDArray, f0: NDArray,
    fx: NDArray, fy: NDArray,
) -> NDArray[np.float64]:
    """The plane ``a + b dx + c dy`` at ``dx = dy = 0`` from moments about the pixel (numpy; arrays)."""
    # The first unknown of [[s0 sx sy] [sx sxx sxy] [sy sxy syy]] p = [f0 fx fy]: Cramer's rule with the
    # first column's cofactors.
    c0 = sxx * syy - sxy * sxy
    c1 = sy * sxy - sx * syy
    c2 = sx * sxy - sy * sxx
    det = s0 * c0 + sx * c1 + sy * c2
    # A degenerate window (valid entries on a line) gets the mean instead of a plane.
    ok = np.abs(det) > 1e-6 * s0 * np.abs(sxx * syy) + 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        plane = (f0 * c0 + fx * c1 + fy * c2) / np.where(ok, det, 1.0)
    return np.where(ok, plane, f0 / np.maximum(s0, 1.0))


def plane_values_numpy(
    values: NDArray[np.float32], valid: NDArray[np.bool_], radius: int, min_count: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The plane fitted to the valid entries of each hole's window, at the hole.

    Parameters
    ----------
    values : (H, W) float32 ndarray
        The field (read only where valid; best centred on its valid entries' range: smaller moments).
    valid : (H, W) bool ndarray
    radius : int
        Half side of the square window, pixels; the window is clipped at the borders.
    min_count : float
        Least number of valid entries in the window for a fit.

    Returns
    -------
    plane : (H, W) float64 ndarray
        The least-squares plane's value at each fitted hole (the window's mean where its valid entries
        lie on a line); NaN elsewhere.
    fitted : (H, W) bool ndarray
        The holes with at least ``min_count`` valid entries in their window.
    """
    h, w = valid.shape
    m = valid.astype(np.float64)
    f = np.where(valid, values, 0).astype(np.float64)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    tables = []
    for a in (m, m * x, m * y, m * x * x, m * y * y, m * x * y, f, f * x, f * y):
        t = np.zeros((h + 1, w + 1))
        t[1:, 1:] = np.cumsum(np.cumsum(a, axis=1), axis=0)
        tables.append(t)
    y0, y1 = np.clip(y - radius, 0, h).astype(int), np.clip(y + radius + 1, 0, h).astype(int)
    x0, x1 = np.clip(x - radius, 0, w).astype(int), np.clip(x + radius + 1, 0, w).astype(int)
    M, Mx, My, Mxx, Myy, Mxy, F, Fx, Fy = (t[y1, x1] - t[y0, x1] - t[y1, x0] + t[y0, x0] for t in tables)
    fitted = ~valid & (M >= min_count)
    # Moments about the pixel itself, from those about the image origin.
    sx, sy = Mx - x * M, My - y * M
    sxx = Mxx - 2 * x * Mx + x * x * M
    syy = Myy - 2 * y * My + y * y * M
    sxy = Mxy - x * My - y * Mx + x * y * M
    fx, fy = Fx - x * F, Fy - y * F
    with np.errstate(divide="ignore", invalid="ignore"):
        plane = _solve(M, sx, sy, sxx, syy, sxy, F, fx, fy)
    return np.where(fitted, plane, np.nan), fitted


@njit(cache=True, nogil=True, parallel=True)
def _tables(values, valid, t):  # pragma: no cover - compiled
    h, w = valid.shape
    for v in prange(h):  # running sums along each row
        acc = np.zeros(_CHANNELS)
        y = np.float64(v)
        for u in range(w):
            if valid[v, u]:
                x = np.float64(u)
                f = np.float64(values[v, u])
                acc[0] += 1.0
                acc[1] += x
                acc[2] += y
                acc[3] += x * x
                acc[4] += y * y
                acc[5] += x * y
                acc[6] += f
                acc[7] += f * x
                acc[8] += f * y
            for c in range(_CHANNELS):
                t[c, v + 1, u + 1] = acc[c]
    for c in prange(_CHANNELS):  # then down each column
        for v in range(1, h + 1):
            for u in range(1, w + 1):
                t[c, v, u] += t[c, v - 1, u]


@njit(cache=True, nogil=True, parallel=True)
def _fit(t, valid, radius, min_count, plane, fitted):  # pragma: no cover - compiled
    h, w = valid.shape
    for v in prange(h):
        s = np.empty(_CHANNELS)
        y = np.float64(v)
        y0, y1 = max(v - radius, 0), min(v + radius + 1, h)
        for u in range(w):
            x0, x1 = max(u - radius, 0), min(u + radius + 1, w)
            n = t[0, y1, x1] - t[0, y0, x1] - t[0, y1, x0] + t[0, y0, x0]
            if valid[v, u] or not n >= min_count:
                plane[v, u] = np.nan
                fitted[v, u] = False
                continue
            for c in range(_CHANNELS):
                s[c] = t[c, y1, x1] - t[c, y0, x1] - t[c, y1, x0] + t[c, y0, x0]
            x = np.float64(u)
            M, Mx, My, Mxx, Myy, Mxy, F, Fx, Fy = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
            sx, sy = Mx - x * M, My - y * M
            sxx = Mxx - 2 * x * Mx + x * x * M
            syy = Myy - 2 * y * My + y * y * M
            sxy = Mxy - x * My - y * Mx + x * y * M
            fx, fy = Fx - x * F, Fy - y * F
            c0 = sxx * syy - sxy * sxy
            c1 = sy * sxy - sx * syy
            c2 = sx * sxy - sy * sxx
            det = M * c0 + sx * c1 + sy * c2
            if abs(det) > 1e-6 * M * abs(sxx * syy) + 1e-300:
                plane[v, u] = (F * c0 + fx * c1 + fy * c2) / det
            else:
                plane[v, u] = F / max(M, 1.0)
            fitted[v, u] = True


def plane_values_numba(
    values: NDArray[np.float32], valid: NDArray[np.bool_], radius: int, min_count: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The compiled twin of :func:`plane_values_numpy` (same signature, same result to rounding)."""
    h, w = valid.shape
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    t = np.zeros((_CHANNELS, h + 1, w + 1))
    _tables(np.ascontiguousarray(values, dtype=np.float32), valid, t)
    plane = np.empty((h, w))
    fitted = np.empty((h, w), np.bool_)
    _fit(t, valid, int(radius), float(min_count), plane, fitted)
    return plane, fitted


plane_values = plane_values_numba

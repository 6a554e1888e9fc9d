"""The 5-point Laplacian of a blurred image, as values or as the bordered signs the fast matcher takes.

OpenCV's ``Laplacian`` (``ksize=1``) runs a general 3 × 3 filter; the fast matcher needs four of them at
full resolution a call, and only the signs of two. These kernels read each row and its two neighbours
once and write the values, or the signs straight into the array with a border of False that
:func:`binpick.prism._warped.warped_windows` takes (no separate comparison and copy). They run on one
thread (0.07 ms a 640 × 480 call): parallel, the matcher was no faster.

* :func:`laplacian` (:func:`laplacian_numba`) and :func:`laplacian_numpy`;
* :func:`laplacian_signs` (:func:`laplacian_signs_numba`) and :func:`laplacian_signs_numpy`.

Borders are reflected without repeating the edge (OpenCV's ``BORDER_REFLECT_101``). Each compiled
function has a numpy twin with the same signature and the same result, bit for bit: both add
``(up + down) + (left + right) - 4 centre`` in float32 in that order.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "laplacian", "laplacian_numba", "laplacian_numpy", "laplacian_signs", "laplacian_signs_numba",
    "laplacian_signs_numpy",
]

_F32 = NDArray[np.float32]


def laplacian_numpy(image: _F32) -> _F32:
    """The 5-point Laplacian ``f(u, v ± 1) + f(u ± 1, v) - 4 f(u, v)``.

    Parameters
    ----------
    image : (H, W) float32 ndarray

    Returns
    -------
    (H, W) float32 ndarray
        Borders reflected (``BORDER_REFLECT_101``).
    """
    p = np.pad(_checked(image), 1, mode="reflect")
    return (p[:-2, 1:-1] + p[2:, 1:-1]) + (p[1:-1, :-2] + p[1:-1, 2:]) - np.float32(4.0) * p[1:-1, 1:-1]


def laplacian_signs_numpy(image: _F32) -> NDArray[np.bool_]:
    """Where :func:`laplacian_numpy` is positive, with a one-pixel border of False: ``(H + 2, W + 2)`` bool."""
    lap = laplacian_numpy(image)
    out = np.zeros((lap.shape[0] + 2, lap.shape[1] + 2), np.bool_)
    out[1:-1, 1:-1] = lap > 0
    return out


@njit(cache=True, nogil=True, inline="always")
def _row(image, v, row):  # pragma: no cover - compiled
    """The Laplacian of row ``v`` into ``row``: the inner columns in a loop the compiler vectorises."""
    h, w = image.shape
    up = image[_reflected(v - 1, h)]
    down = image[_reflected(v + 1, h)]
    c = image[v]
    four = np.float32(4.0)
    for u in range(1, w - 1):
        row[u] = (up[u] + down[u]) + (c[u - 1] + c[u + 1]) - four * c[u]
    for u in (0, w - 1):
        row[u] = (up[u] + down[u]) + (c[_reflected(u - 1, w)] + c[_reflected(u + 1, w)]) - four * c[u]


@njit(cache=True, nogil=True, inline="always")
def _reflected(i, n):  # pragma: no cover - compiled
    """Index ``i`` in ``-1 .. n`` reflected into ``0 .. n - 1`` without repeating the edge (n = 1: 0)."""
    if n == 1:
        return 0
    return 1 if i < 0 else (n - 2 if i >= n else i)


@njit(cache=True, nogil=True)
def _laplacian(image, out):  # pragma: no cover - compiled
    for v in range(image.shape[0]):
        _row(image, v, out[v])


@njit(cache=True, nogil=True)
def _laplacian_signs(image, out):  # pragma: no cover - compiled
    h, w = image.shape
    zero = np.float32(0.0)
    row = np.empty(w, np.float32)
    for v in range(h):
        _row(image, v, row)
        o = out[v + 1, 1 : w + 1]
        for u in range(w):
            o[u] = np.uint8(row[u] > zero)


def _checked(image: _F32) -> _F32:
    a = np.ascontiguousarray(image, dtype=np.float32)
    if a.ndim != 2 or a.size == 0:
        msg = f"the Laplacian needs a non-empty (H, W) image, got shape {a.shape}"
        raise ValueError(msg)
    return a


def laplacian_numba(image: _F32) -> _F32:
    """The compiled twin of :func:`laplacian_numpy` (same signature, same result)."""
    a = _checked(image)
    out = np.empty(a.shape, np.float32)
    _laplacian(a, out)
    return out


def laplacian_signs_numba(image: _F32) -> NDArray[np.bool_]:
    """The compiled twin of :func:`laplacian_signs_numpy` (same signature, same result)."""
    a = _checked(image)
    h, w = a.shape
    out = np.zeros((h + 2, w + 2), np.uint8)  # bytes: numba writes bools one by one
    _laplacian_signs(a, out)
    return out.view(np.bool_)


laplacian = laplacian_numba
laplacian_signs = laplacian_signs_numba

"""Indices past an image's edge reflected back into it without repeating the edge pixel.

OpenCV's filters read past the border this way by default (``BORDER_REFLECT_101``: ``-1 -> 1``,
``n -> n - 2``), reflecting again as often as an index needs on images narrower than the filter; the
compiled kernels that stand in for OpenCV's filters (:mod:`binpick.prism._lk`, :mod:`binpick.prism._warped`,
:mod:`binpick.prism._gauss`) read their borders the same way, and their numpy twins through
:func:`reflected_numpy`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["reflected", "reflected_numpy"]


@njit(cache=True, nogil=True, inline="always")
def reflected(i, n):  # pragma: no cover - compiled
    """Index ``i`` reflected into ``0 .. n - 1`` (an image of one pixel: 0)."""
    if n == 1:
        return 0
    while i < 0 or i >= n:
        i = -i if i < 0 else 2 * n - 2 - i
    return i


def reflected_numpy(i: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """:func:`reflected` of every index in ``i``."""
    if n == 1:
        return np.zeros_like(i)
    i = np.array(i, copy=True)
    while ((i < 0) | (i >= n)).any():
        i = np.where(i < 0, -i, np.where(i >= n, 2 * n - 2 - i, i))
    return i

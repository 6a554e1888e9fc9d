"""Binary masks grown and filled as :mod:`scipy.ndimage` grows and fills them, faster.

:func:`dilated` is ``scipy.ndimage.binary_dilation(mask, iterations=steps)`` (the 4-connected cross,
pixels off the image false) as one OpenCV dilation by the cross's ``steps``-fold sum, a diamond;
:func:`filled_holes` is ``scipy.ndimage.binary_fill_holes(mask)`` on the mask's bounding box alone,
outside which nothing is enclosed. Tests check both against scipy on random masks.
"""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import binary_fill_holes

__all__ = ["dilated", "filled_holes"]


@cache
def _diamond(steps: int) -> NDArray[np.uint8]:
    i, j = np.mgrid[-steps : steps + 1, -steps : steps + 1]
    return (np.abs(i) + np.abs(j) <= steps).astype(np.uint8)


def dilated(mask: ArrayLike, steps: int) -> NDArray[np.bool_]:
    """The pixels within ``steps`` 4-connected steps of ``mask`` (city-block distance), ``mask`` included."""
    m = np.ascontiguousarray(mask, dtype=bool)
    if steps <= 0 or m.size == 0:
        return m.copy()
    return cv2.dilate(m.view(np.uint8), _diamond(int(steps)), borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


def filled_holes(mask: ArrayLike) -> NDArray[np.bool_]:
    """``mask`` with the pixels it encloses (4-connected to no border through the complement) set."""
    m = np.ascontiguousarray(mask, dtype=bool)
    out = m.copy()
    if m.ndim != 2 or not m.any():
        return out
    x, y, w, h = cv2.boundingRect(m.view(np.uint8))
    out[y : y + h, x : x + w] = binary_fill_holes(m[y : y + h, x : x + w])
    return out

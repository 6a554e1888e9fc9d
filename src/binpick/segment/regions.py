"""Regions of continuous smooth surface cut from a needle map (Ikeuchi et al. 1986, sec. 2.4 step 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Region"]


@dataclass(frozen=True)
class Region:
    """One isolated region of the needle map.

    Attributes
    ----------
    label : int
        The region's value in the region map (1, 2, ...).
    mask : (H, W) bool ndarray
    area : int
        Pixels.
    euler_number : int
        Connected components minus holes: 1 for a disc-like region, 0 for a face-up torus (one hole).
    centroid : (2,) ndarray
        ``(u, v)`` pixel coordinates of the centroid.
    bbox : (4,) ndarray of int
        ``(u_min, v_min, u_max, v_max)``, inclusive.
    reason : str
        Empty for a region; for the "no region" result of :func:`~binpick.segment.select_target`, why
        nothing qualified (then the object is falsy, the mask empty and the area 0).
    """

    label: int
    mask: NDArray[np.bool_]
    area: int
    euler_number: int
    centroid: NDArray[np.float64]
    bbox: NDArray[np.int64]
    reason: str = ""

    def __bool__(self) -> bool:
        return not self.reason

    @classmethod
    def none(cls, shape: tuple[int, int], reason: str) -> Region:
        """The falsy "no region" of image size ``shape`` ``(H, W)``, carrying ``reason``."""
        return cls(
            0, np.zeros(shape, dtype=bool), 0, 0, np.full(2, np.nan), np.full(4, -1, dtype=np.int64), reason
        )

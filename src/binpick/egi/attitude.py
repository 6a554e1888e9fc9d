"""The attitude found by EGI matching (Ikeuchi et al. 1986, sec. 2.3)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Attitude"]


@dataclass(frozen=True)
class Attitude:
    """A part's rotation as seen by the camera.

    Attributes
    ----------
    rotation : (3, 3) ndarray
        Object-to-camera rotation (OpenCV camera frame), compared modulo the part's symmetry.
    score : float
        Match score in [0, 1]; 1 is a perfect match of the observed and prototype EGIs.
    candidates : tuple
        The other attitudes considered, best first, as ``(rotation, score)`` pairs.
    reason : str
        Empty, or why no attitude was found (then ``rotation`` is NaN and the object is falsy).
    """

    rotation: NDArray[np.float64]
    score: float
    candidates: tuple = field(default_factory=tuple)
    reason: str = ""

    def __bool__(self) -> bool:
        return not self.reason

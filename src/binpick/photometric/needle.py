"""The needle map: surface orientation at every pixel, the result of photometric stereo."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from binpick._validate import check_shape

__all__ = ["NeedleMap", "Reason", "angular_error"]


class Reason(IntEnum):
    """Why a pixel of a needle map has no orientation (``NeedleMap.reason``)."""

    OK = 0
    MASKED = 1  # outside the mask the caller gave
    SHADOW = 2  # a channel below the dark level
    SATURATED = 3  # a channel at the sensor's ceiling
    IMPOSSIBLE = 4  # a brightness triple no orientation produces (mutual illumination, shadow edges)


@dataclass(frozen=True)
class NeedleMap:
    """Unit surface normals per pixel (Ikeuchi et al. 1986, sec. 2.1: the needle diagram).

    Attributes
    ----------
    normals : (H, W, 3) float32 ndarray
        Unit normals in the camera frame (OpenCV: x right, y down, z forward), facing the camera
        (n_z < 0). NaN where not ``valid``.
    valid : (H, W) bool ndarray
    albedo : (H, W) float32 ndarray
        Relative albedo (1 = the calibration object's); NaN where unknown.
    reason : (H, W) uint8 ndarray
        A :class:`Reason` code per pixel; ``Reason.OK`` exactly where ``valid``.
    """

    normals: NDArray[np.float32]
    valid: NDArray[np.bool_]
    albedo: NDArray[np.float32]
    reason: NDArray[np.uint8]

    def __post_init__(self) -> None:
        check_shape(self.normals, ["H", "W", 3], name="normals")
        h, w = self.normals.shape[:2]
        for name in ("valid", "albedo", "reason"):
            check_shape(getattr(self, name), [h, w], name=name)

    @property
    def shape(self) -> tuple[int, int]:
        return self.normals.shape[:2]

    @classmethod
    def from_normals(cls, normals: NDArray, valid: NDArray | None = None) -> NeedleMap:
        """A needle map from known normals (ground truth, or another method's output)."""
        n = np.asarray(normals, dtype=np.float32)
        v = np.isfinite(n).all(-1) if valid is None else np.asarray(valid, dtype=bool) & np.isfinite(n).all(-1)
        n = np.where(v[..., None], n, np.nan).astype(np.float32)
        albedo = np.where(v, 1.0, np.nan).astype(np.float32)
        reason = np.where(v, Reason.OK, Reason.MASKED).astype(np.uint8)
        return cls(n, v, albedo, reason)


def angular_error(normals: NDArray, truth: NDArray) -> NDArray[np.float64]:
    """Angle between two ``(..., 3)`` normal fields, radians; NaN where either is NaN.

    Both are normalised first, so scaled vectors (e.g. albedo times normal) compare by direction.
    """
    a = np.asarray(normals, dtype=np.float64)
    b = np.asarray(truth, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = a / np.linalg.norm(a, axis=-1, keepdims=True)
        b = b / np.linalg.norm(b, axis=-1, keepdims=True)
        # atan2 of |a x b| and a . b stays accurate for small angles, where arccos does not.
        return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), (a * b).sum(-1))

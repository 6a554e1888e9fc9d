"""The two sensors together: what stereo says about pixels the needle map cannot."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from binpick.photometric import NeedleMap, Reason

__all__ = ["complete_needle_map", "mask_background"]


def mask_background(needle: NeedleMap, background: NDArray[np.bool_]) -> NeedleMap:
    """The needle map with ``background`` pixels (the bin floor, height steps) masked out."""
    return NeedleMap(
        np.where(background[..., None], np.nan, needle.normals).astype(np.float32),
        needle.valid & ~background,
        needle.albedo,
        np.where(background & needle.valid, Reason.MASKED, needle.reason).astype(np.uint8),
    )


def complete_needle_map(needle: NeedleMap, normals: NDArray[np.float32]) -> tuple[NeedleMap, NDArray[np.bool_]]:
    """The needle map with its unsolved pixels taken from another source of normals.

    Parameters
    ----------
    needle : NeedleMap
        Photometric stereo's map.
    normals : (H, W, 3) float32 ndarray
        Unit normals in the same camera's frame, NaN where unknown (:func:`binpick.prism.surface_normals`).

    Returns
    -------
    completed : NeedleMap
        Pixels that photometric stereo left in shadow, saturated or impossible but ``normals`` knows are
        valid with that normal (relative albedo NaN); masked pixels stay masked.
    filled : (H, W) bool ndarray
        The pixels taken from ``normals``.
    """
    known = np.isfinite(normals).all(axis=-1)
    filled = ~needle.valid & (needle.reason != Reason.MASKED) & known
    completed = NeedleMap(
        np.where(filled[..., None], normals, needle.normals).astype(np.float32),
        needle.valid | filled,
        np.where(filled, np.nan, needle.albedo).astype(np.float32),
        np.where(filled, Reason.OK, needle.reason).astype(np.uint8),
    )
    return completed, filled

"""The camera's response curve: digital values back to linear brightness, before photometric stereo.

A sensor of response ``v = white · x^(1 / γ)`` (``x`` the linear exposure, 1 at the white level) is
linearised by ``x = (v / white)^γ``. A power law keeps a common factor common (an albedo or an
exposure scales all three channels alike), but the near-light maps and least squares are linear in
``x``, so the table works on linearised images.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError

__all__ = ["check_response", "linear_level", "linearise"]


def check_response(gamma: float, white_level: float | None) -> tuple[float, float]:
    """``(gamma, white_level)`` checked; white_level 0 means "linear, units kept" (gamma 1 only)."""
    g = float(gamma)
    w = 0.0 if white_level is None else float(white_level)
    if not np.isfinite(g) or g <= 0:
        msg = f"response_gamma must be a positive number, got {gamma}"
        raise InputError(msg)
    if g != 1.0 and not (np.isfinite(w) and w > 0):
        msg = f"a response_gamma of {g} needs the white level (the digital value of exposure 1), got {white_level}"
        raise InputError(msg)
    return g, w


def linear_level(value: NDArray | float, gamma: float, white_level: float) -> NDArray[np.float32]:
    """Linearise levels (a dark or saturation threshold, per channel) the way :func:`linearise` does images."""
    v = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if gamma == 1.0 and white_level == 0.0:
        return v.astype(np.float32)
    out = np.full(v.shape, np.inf)
    fin = np.isfinite(v)
    out[fin] = (np.clip(v[fin], 0, None) / white_level) ** gamma
    return out.astype(np.float32)


def linearise(images: NDArray[np.float32], gamma: float, white_level: float, *, integer: bool) -> NDArray[np.float32]:
    """``(K, H, W)`` images to linear brightness ``(v / white_level)^gamma``.

    Parameters
    ----------
    images : (K, H, W) float32 ndarray
        Checked finite.
    gamma, white_level : float
        From :func:`check_response`; ``(1, 0)`` returns the images as they are.
    integer : bool
        The values came from an integer dtype: a table of every level replaces the power.
    """
    if gamma == 1.0 and white_level == 0.0:
        return images
    if gamma == 1.0:
        return images * np.float32(1.0 / white_level)
    if integer and images.size > 4096 and 0 <= float(images.min()) and float(images.max()) < 2**16:
        lut = ((np.arange(int(images.max()) + 1, dtype=np.float64) / white_level) ** gamma).astype(np.float32)
        return lut[images.astype(np.int32)]
    return ((np.clip(images, 0, None) * np.float32(1.0 / white_level)) ** np.float32(gamma)).astype(np.float32)

"""∇²G filtering and packed sign descriptors (Ikeuchi et al. 1986, sec. 2.2; Nishihara 1984).

The PRISM matcher does not match zero-crossing contours: it matches the *sign* of the image convolved
with a Laplacian of a Gaussian. Here the sign map of each scale is packed into bits: every pixel gets
the ``p × p`` signs of the patch around it as ``p * p / 64`` ``uint64`` words (``64 / p`` rows per word),
so that the binary correlation of two patches is an XOR and a popcount per word.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.prism._kernels import pack_rows

__all__ = ["laplacian_of_gaussian", "pack_signs", "sigma_of_width"]


def sigma_of_width(width: float) -> float:
    """Gaussian σ (px) of a ∇²G operator whose negative centre is ``width`` px across: ``w = 2√2 σ``."""
    return float(width) / (2.0 * math.sqrt(2.0))


def laplacian_of_gaussian(image: NDArray[np.float32], sigma: float) -> NDArray[np.float32]:
    """Convolve an image with ∇²G (exact, separable: ``G''(x) G(y) + G(x) G''(y)``).

    Parameters
    ----------
    image : (H, W) float32 ndarray
    sigma : float
        Gaussian standard deviation in pixels (> 0).

    Returns
    -------
    (H, W) float32 ndarray
        The filtered image; borders are reflected. The operator is scaled by ``σ²`` so that its
        response does not shrink with scale; only the sign matters for matching.
    """
    if not sigma > 0:
        msg = f"∇²G needs a positive sigma, got {sigma}"
        raise InputError(msg)
    r = max(1, math.ceil(4.0 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    g2 = (x * x / sigma**2 - 1.0) * g  # σ² G''(x)
    g2 -= g2.mean() * g / g.mean()  # zero DC, so a constant image gives exactly 0 up to rounding
    g32, g2_32 = g.astype(np.float32), g2.astype(np.float32)
    src = np.ascontiguousarray(image, dtype=np.float32)
    border = cv2.BORDER_REFLECT_101
    a = cv2.sepFilter2D(src, cv2.CV_32F, g2_32, g32, borderType=border)
    b = cv2.sepFilter2D(src, cv2.CV_32F, g32, g2_32, borderType=border)
    return cv2.add(a, b)


def pack_signs(signs: NDArray[np.bool_], *, patch: int = 16) -> NDArray[np.uint64]:
    """Pack the signs of the ``patch × patch`` window around every pixel into ``uint64`` words.

    Parameters
    ----------
    signs : (H, W) bool ndarray
        The sign of the ∇²G image (True where positive).
    patch : {8, 16, 32}
        Window side in pixels; the descriptor has ``patch**2`` bits.

    Returns
    -------
    (H, W, patch**2 // 64) uint64 ndarray
        Each word holds ``64 // patch`` window rows; samples outside the image are 0
        (layout: :func:`binpick.prism._kernels.pack_rows_numpy`).
    """
    if patch not in (8, 16, 32):
        msg = f"patch must be 8, 16 or 32 pixels per side, got {patch}"
        raise InputError(msg)
    return pack_rows(np.asarray(signs, dtype=bool), patch)

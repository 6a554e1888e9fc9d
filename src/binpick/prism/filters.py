"""∇²G filtering and packed sign descriptors (Ikeuchi et al. 1986, sec. 2.2; Nishihara 1984).

The PRISM matcher does not match zero-crossing contours: it matches the *sign* of the image convolved
with a Laplacian of a Gaussian. Here the sign map of each scale is packed into bits: every pixel gets a
descriptor of ``p × p`` sign samples of the patch around it, ``p * p / 64`` ``uint64`` words, so that the
binary correlation of two patches is an XOR and a popcount per word.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError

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


def pack_signs(signs: NDArray[np.bool_], *, patch: int = 16, stride: int = 1) -> NDArray[np.uint64]:
    """Pack the sign samples of the patch around every pixel into ``uint64`` words.

    Parameters
    ----------
    signs : (H, W) bool ndarray
        The sign of the ∇²G image (True where positive).
    patch : {8, 16, 32}
        Samples per side of the patch; the descriptor has ``patch**2`` bits.
    stride : int
        Pixels between samples; the patch covers ``(patch - 1) * stride + 1`` pixels per side.

    Returns
    -------
    (H, W, patch**2 // 64) uint64 ndarray
        Bit ``j`` of word ``k`` holds the sign at row offset ``(i - patch // 2) * stride`` and column offset
        ``(j % patch - patch // 2) * stride`` with ``i = k * (64 // patch) + j // patch``. Samples outside
        the image are 0.
    """
    if patch not in (8, 16, 32):
        msg = f"patch must be 8, 16 or 32 samples per side, got {patch}"
        raise InputError(msg)
    if stride < 1:
        msg = f"stride must be at least 1 pixel, got {stride}"
        raise InputError(msg)
    h, w = signs.shape
    half = patch // 2
    pad = half * stride + stride
    s = np.zeros((h + 2 * pad, w + 2 * pad), dtype=np.uint64)
    s[pad : pad + h, pad : pad + w] = signs
    # Row words: the `patch` horizontal samples of every (padded) row, as the low bits of one word.
    rows = np.zeros((h + 2 * pad, w), dtype=np.uint64)
    for j in range(patch):
        c0 = pad + (j - half) * stride
        rows |= s[:, c0 : c0 + w] << np.uint64(j)
    per_word = 64 // patch
    words = patch * patch // 64
    out = np.zeros((h, w, words), dtype=np.uint64)
    for k in range(words):
        acc = np.zeros((h, w), dtype=np.uint64)
        for q in range(per_word):
            i = k * per_word + q
            r0 = pad + (i - half) * stride
            acc |= rows[r0 : r0 + h] << np.uint64(q * patch)
        out[:, :, k] = acc
    return out

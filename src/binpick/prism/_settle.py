"""The pixels a backdrop explains: matched first on the right image warped by it.

A calibrated bin's floor, walls and rim are most of a bin-picking image, and their disparity is known
(:func:`binpick.prism.bin_disparity`). Warped by it, the right image's view of the bin lines up with the
left's — a wall seen at a grazing angle is no longer sheared — so one search over a few pixels of
residual disparity around the backdrop, left-right checked, tells which pixels lie on it and where
exactly. Those pixels are settled before the rounds begin; the rounds are left the parts.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.prism._rounds import merge_round, residual_peaks
from binpick.prism.filters import laplacian_of_gaussian

__all__ = ["Settled", "settle_on_backdrop"]

_F32 = NDArray[np.float32]


class Settled(NamedTuple):
    """What :func:`settle_on_backdrop` found; every array ``(H, W)`` of the scale matched."""

    on: NDArray[np.bool_]
    """The pixel's match lies on the backdrop (within ``near`` px) and passes every test."""
    disparity: _F32
    """Sub-pixel disparity of the match on the warped pair, px; NaN where there is none."""
    vertical: _F32
    """Vertical offset of the warp where the match lands, px."""
    agreement: _F32
    """Peak agreement fraction of the match."""
    distinctiveness: _F32
    """Margin of the peak over the best other peak."""


def settle_on_backdrop(
    left_signs: NDArray[np.bool_],
    right: _F32,
    backdrop: _F32,
    known: NDArray[np.bool_],
    vertical: _F32,
    *,
    sigma: float,
    kind: int,
    patch: int,
    band: int,
    near: float,
    back: int,
    limits: tuple[float, float, float, float, float, float],
) -> Settled:
    """Match each pixel where the backdrop is known on the right image warped by it.

    Parameters
    ----------
    left_signs : (H, W) bool ndarray
        Signs of the left image's ∇²G at this scale.
    right : (H, W) float32 ndarray
        The right image at this scale.
    backdrop : (H, W) float32 ndarray
        Disparity of the backdrop at this scale, px (any value where not ``known``).
    known : (H, W) bool ndarray
        Where the backdrop is known; only those pixels are searched.
    vertical : (H, W) float32 ndarray
        Vertical offset of the right pixel at the backdrop's disparity, px (zeros for a rectified pair).
    sigma : float
        σ of this scale's ∇²G, px.
    kind : int
        Sub-pixel fit (:data:`~binpick.prism._kernels.EQUIANGULAR` or ``PARABOLA``).
    patch : {8, 16, 32}
        Side of the correlation patch, px.
    band : int
        Residual disparities ``-band .. band`` are searched around the backdrop, px.
    near : float
        A match within this many px of the backdrop lies on it.
    back : int
        Candidates of the left-right check around the negated residual.
    limits : tuple of float
        ``(min_agreement, min_distinctiveness, d_first, d_last, tolerance, settled)`` as
        :func:`binpick.prism._rounds.merge_round` takes them.

    Returns
    -------
    Settled
    """
    h, w = backdrop.shape
    uu = np.broadcast_to(np.arange(w, dtype=np.float32), (h, w))
    vv = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    field = np.where(known, backdrop, 0).astype(np.float32)
    field_e = np.where(known, vertical, 0).astype(np.float32)
    warped = cv2.remap(right, uu - field, vv + field_e, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    right_signs = laplacian_of_gaussian(warped, sigma) > 0
    lo = np.full((h, w), -band, np.int32)
    n = np.where(known, 2 * band + 1, 0).astype(np.int32)
    r, agr, dst, interior, rb = residual_peaks(left_signs, right_signs, lo, n, -band + 1, band - 1, kind, patch, back)
    nan = np.full((h, w), np.nan, np.float32)
    zero = np.zeros((h, w), np.float32)
    disparity, vert, agreement, distinct, valid, consistent, *_ = merge_round(
        r, agr, dst, interior, rb, field, field_e, known, np.zeros((h, w), np.bool_), nan, nan, zero, zero, limits
    )
    on = valid & consistent & known & (np.abs(disparity - field) <= near)
    return Settled(on, disparity, vert, agreement, distinct)

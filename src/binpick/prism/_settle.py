"""The pixels a backdrop explains: matched first on the right image warped by it.

A calibrated bin's floor, walls and rim are most of a bin-picking image, and their disparity is known
(:func:`binpick.prism.bin_disparity`). Warped by it, the right image's view of the bin lines up with the
left's — a wall seen at a grazing angle is no longer sheared — so one search over a few pixels of
residual disparity around the backdrop, left-right checked, tells which pixels lie on it and where
exactly. Those pixels are settled before the rounds begin; the rounds are left the parts.

Two tests by small windows of the intensities (not the signs) then mend the edges the patches blur: a
match in front of the backdrop falls back to it (:func:`fall_back_to_backdrop`), and a match behind a
neighbour's is brought forward to it (:func:`bring_forward`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.prism._rounds import merge_round, residual_peaks
from binpick.prism.fields import warp_right
from binpick.prism.filters import laplacian_of_gaussian

__all__ = ["Settled", "bring_forward", "fall_back_to_backdrop", "settle_on_backdrop", "zncc_at"]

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
    backdrop_vertical: _F32
    """Vertical offset of the right pixel at the backdrop's disparity, px (the warp's)."""
    backdrop_warped: _F32
    """The right image seen from the left's pixels through the backdrop (0 px where it is not known)."""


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
    field = np.where(known, backdrop, 0).astype(np.float32)
    field_e = np.where(known, vertical, 0).astype(np.float32)
    warped = warp_right(right, field, field_e)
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
    return Settled(on, disparity, vert, agreement, distinct, field_e, warped)


def zncc_at(left: _F32, warped: Sequence[_F32], window: int) -> list[_F32]:
    """Zero-mean normalised cross-correlation of each left pixel's window with the right image there.

    Parameters
    ----------
    left : (H, W) float32 ndarray
        The left image.
    warped : sequence of (H, W) float32 ndarray
        The right image seen from the left's pixels under each hypothesis (:func:`warp_right`). The left
        window's statistics are computed once for all.
    window : int
        Side of the square window, px (odd).

    Returns
    -------
    list of (H, W) float32 ndarray
        The correlation under each hypothesis, -1 .. 1 (0 where either window is flat).
    """

    def mean(a: _F32) -> _F32:
        return cv2.boxFilter(a, -1, (window, window), borderType=cv2.BORDER_REFLECT_101)

    ml = mean(left)
    vl = mean(left * left) - ml * ml
    out = []
    for image in warped:
        mr = mean(image)
        cov = mean(left * image) - ml * mr
        var = np.maximum(vl * (mean(image * image) - mr * mr), 0)
        out.append(np.where(var > 1e-12, cov / np.sqrt(np.maximum(var, 1e-12)), 0).astype(np.float32))
    return out


def fall_back_to_backdrop(
    left: _F32,
    right: _F32,
    disparity: _F32,
    vertical: _F32,
    valid: NDArray[np.bool_],
    backdrop: _F32,
    backdrop_warped: _F32,
    known: NDArray[np.bool_],
    *,
    window: int,
    shift: int,
    least: float,
    front: float,
) -> NDArray[np.bool_]:
    """Matched pixels in front of the backdrop that its window of intensities says lie on it.

    A pixel of the floor beside a part is matched at the part's disparity when its patch takes most of
    its signs from the part's contour; a small window of the intensities themselves still tells the two
    apart. A pixel matched more than ``front`` px in front of the backdrop falls back to it when its
    ``window`` × ``window`` window correlates better with the right image at the backdrop than at its
    own match, and by more than ``least``. Each hypothesis is scored by the best of the windows that
    hold the pixel, centred up to ``shift`` px away (shiftable windows: a max filter over the correlation
    maps): a floor pixel next to a part's edge has a window clear of the part, which its centred window
    is not.

    Parameters
    ----------
    left, right : (H, W) float32 ndarray
        The two images at full resolution.
    disparity, vertical : (H, W) float32 ndarray
        The matches, px (any value where not ``valid``).
    valid : (H, W) bool ndarray
        The matches to test.
    backdrop : (H, W) float32 ndarray
        The backdrop's disparity, px (any value where not ``known``).
    backdrop_warped : (H, W) float32 ndarray
        The right image warped by the backdrop (:attr:`Settled.backdrop_warped`: made once, for the
        settling).
    known : (H, W) bool ndarray
        Where the backdrop is known.
    window : int
        Side of the correlation window, px (odd).
    shift : int
        Farthest off-centre position of a window scored for a pixel, px (0: the centred window only).
    least : float
        Least correlation at the backdrop.
    front : float
        Only matches more than this many px in front of the backdrop are tested.

    Returns
    -------
    (H, W) bool ndarray
        The pixels that fall back to the backdrop.
    """
    test = valid & known
    test &= np.where(test, disparity, 0) > np.where(test, backdrop, 0) + front
    if not test.any():
        return test
    at_own = warp_right(
        right, np.where(valid, disparity, 0).astype(np.float32), np.where(valid, vertical, 0).astype(np.float32)
    )
    own, behind = zncc_at(left, [at_own, backdrop_warped], window)
    if shift > 0:  # each hypothesis's best window that still holds the pixel
        kernel = np.ones((2 * shift + 1, 2 * shift + 1), np.uint8)
        own, behind = cv2.dilate(own, kernel), cv2.dilate(behind, kernel)
    return test & (behind > own) & (behind > least)


def bring_forward(
    left: _F32,
    right: _F32,
    disparity: _F32,
    vertical: _F32,
    valid: NDArray[np.bool_],
    vertical_of: Callable[[_F32], _F32] | None,
    *,
    reach: int,
    jump: float,
    step: int,
    offsets: Sequence[float],
    window: int,
    shift: int,
    least: float,
    margin: float,
) -> tuple[NDArray[np.bool_], _F32, _F32]:
    """Matches behind a neighbour's that a window of intensities says lie on the neighbour's surface.

    The mirror of :func:`fall_back_to_backdrop`. A pixel of a part near its edge whose patch holds more of what lies
    behind than of the part is matched behind (a narrow strip, such as the top of a ring standing on edge, loses a
    band of pixels along each side). A pixel matched more than ``jump`` px behind the most forward match within
    ``reach`` px, and within ``reach`` px of a step (a pixel more than ``jump`` px in front of another in its
    ``step`` × ``step`` window — not a surface slanted in depth, such as a bin's wall), is tried at that disparity
    and at ``offsets`` around it; it takes the best of them where that correlates better than its own match by more
    than ``margin``, and by more than ``least``, each hypothesis scored by its best ``window`` × ``window`` window
    that holds the pixel, centred up to ``shift`` px away.

    Parameters
    ----------
    left, right, disparity, vertical : (H, W) float32 ndarray
        As :func:`fall_back_to_backdrop` takes them: the images at full resolution and the matches, px.
    valid : (H, W) bool ndarray
        The matches to use and to test.
    vertical_of : callable or None
        The vertical offset at a disparity field (the height table's); ``None``: each pixel keeps its
        own.
    reach : int
        Half side of the square neighbourhood searched for a match in front, px.
    jump : float
        Least disparity step to that match for a pixel to be tested, px.
    step : int
        Side of the window a step is looked for in, px (odd).
    offsets : sequence of float
        Disparities tried around the forward match, px.
    window, shift, least :
        As :func:`fall_back_to_backdrop` takes them.
    margin : float
        How much better than its own match a hypothesis must correlate.

    Returns
    -------
    moved : (H, W) bool ndarray
        The pixels brought forward.
    disparity, vertical : (H, W) float32 ndarray
        The matches with those pixels moved (the input's values elsewhere).
    """
    none = np.float32(-1e9)  # no match: cv2.dilate gives -FLT_MAX for -inf at the borders, not -inf
    own_d = np.where(valid, disparity, none).astype(np.float32)
    front = cv2.dilate(own_d, np.ones((2 * reach + 1, 2 * reach + 1), np.uint8))
    test = valid & (front > own_d + np.float32(jump))
    if test.any():  # the front side of a step, where a patch can straddle an edge
        k = np.ones((step, step), np.uint8)
        high = cv2.dilate(own_d, k)
        low = cv2.erode(np.where(valid, disparity, -none).astype(np.float32), k)
        edge = valid & (high - low > np.float32(jump)) & (own_d >= high - np.float32(0.5 * jump))
        test &= cv2.dilate(edge.view(np.uint8), np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)).view(bool)
    if not test.any():
        return test, disparity, vertical
    own_d = np.where(valid, disparity, 0).astype(np.float32)
    own_e = np.where(valid, vertical, 0).astype(np.float32)
    # Each hypothesis warps every pixel by the forward matches around it, so that the windows of a pixel
    # tested see one surface, not a patchwork of hypotheses.
    front = np.where(front > none, front, 0).astype(np.float32)
    # The table's vertical offset changes by about a hundredth of a pixel over the offsets tried.
    front_e = vertical_of(front) if vertical_of is not None else own_e
    warped = [warp_right(right, own_d, own_e)]
    warped += [warp_right(right, front + np.float32(o), front_e) for o in offsets]
    scores = zncc_at(left, warped, window)
    if shift > 0:
        kernel = np.ones((2 * shift + 1, 2 * shift + 1), np.uint8)
        scores = [cv2.dilate(z, kernel) for z in scores]
    best, new_d = scores[1], front + np.float32(offsets[0])
    for o, z in zip(offsets[1:], scores[2:], strict=True):
        better = z > best
        best = np.maximum(best, z)
        new_d = np.where(better, front + np.float32(o), new_d)
    moved = test & (best > scores[0] + np.float32(margin)) & (best > np.float32(least))
    return (
        moved, np.where(moved, new_d, disparity).astype(np.float32),
        np.where(moved, front_e, vertical).astype(np.float32),
    )

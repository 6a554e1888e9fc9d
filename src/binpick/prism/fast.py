"""PRISM's fast matcher: the paper's coarse-guides-fine sign correlation, every scale matched on a warped pair.

:func:`match_fast` keeps what the paper's PRISM did — ∇²G at three scales, the signs matched by
binary correlation of patches, the coarse scale searching the whole range and guiding the finer ones,
a quality for every match — and spends its time only on that. Where :func:`binpick.prism.match` adds
rounds of warped matching, hole searches, the intensities' fall-back and bring-forward and four gradient
iterations (each a few tens of milliseconds on a 640 × 480 pair), :func:`match_fast` matches each scale
in a few passes of one kernel (:mod:`binpick.prism._warped`) and takes one gradient step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError
from binpick.prism._gauss import gaussian_kernel, pair_halves, pair_log
from binpick.prism._kernels import EQUIANGULAR, PARABOLA
from binpick.prism._lk import windowed_step
from binpick.prism._warped import WORD, rounded_warp, warped_peaks, warped_windows
from binpick.prism.fields import fill_nearest
from binpick.prism.filters import sigma_of_width
from binpick.prism.maps import DisparityMap
from binpick.prism.matching import (
    Subpixel,
    _all_invalid,
    _backdrop,
    _checked_pair,
    _grid,
    _not_behind,
    _reduce,
    _speckles,
    _texture_reason,
    _vertical_guide,
    _VerticalGuide,
)

if TYPE_CHECKING:
    from binpick.prism.heights import HeightTable

__all__ = ["match_fast"]

# More agreement asked of a match on a warped pair than min_agreement: a warp by a wrong field lines up
# noise as well as it lines up a surface. On two pairs of unrelated textures (160 x 120) +0 / 0.05 / 0.1 /
# 0.15 matched 27 / 17 / 9 / 4 % of the pixels (every match false; match: 14 %), the speed pair's bad-2 2.40 /
# 1.99 / 1.97 / 2.22 %, the five bench piles' 15.2 / 15.3 / 16.1 / 18.2 % (docs/experiments/stereo_fast.py).
_WARPED_AGREEMENT = 0.10
# Side of the box filters, applied twice (about a Gaussian of σ = side / 2.5, at half its cost here): the guide
# of a scale's next pass, on the field reduced by 2 (σ ≈ 2 px there, 4 px of the scale), the refinement's
# start (after a 3 × 3 median) and its window; docs/experiments/stereo_fast.py measures the choices.
_GUIDE_BOX = 5
_START_BOX = 5
_WINDOW_BOX = 5
# The refinement's ∇²G Gaussian is cut at 2 σ (7 taps where 3 σ takes 11): as accurate on the bench piles.
_REFINE_CUT = 2.0


def _twice_boxed(a: NDArray[np.float32], side: int) -> NDArray[np.float32]:
    return cv2.blur(cv2.blur(a, (side, side)), (side, side))


def match_fast(
    left: ArrayLike,
    right: ArrayLike,
    *,
    min_disparity: int = 0,
    max_disparity: int = 64,
    widths: tuple[float, ...] = (32.0, 16.0, 8.0),
    passes: tuple[int, ...] = (3, 1, 1),
    patch: int = 16,
    band: int = 10,
    follow_band: int | None = None,
    min_agreement: float = 0.6,
    min_distinctiveness: float = 0.02,
    subpixel: Subpixel = "equiangular",
    left_right_tolerance: int = 1,
    refine: bool = True,
    speckle_size: int = 0,
    heights: HeightTable | None = None,
    grid_shape: tuple[int, int] = (36, 26),
    background: ArrayLike | None = None,
) -> DisparityMap:
    """Dense disparity by ∇²G sign correlation, coarse guiding fine, in a few passes per scale.

    Parameters
    ----------
    left, right : (H, W) array_like
        The two images, any integer or float dtype, the same size. Without ``heights`` they must be
        rectified (no vertical search); with it, each pixel is matched at the vertical offset its table
        predicts.
    min_disparity, max_disparity : int
        The horizontal disparity range searched, pixels, ``min_disparity < max_disparity``. A left pixel
        ``(u, v)`` matches the right pixel ``(u - d, v + vertical)``.
    widths : tuple of float
        Centre widths ``w = 2√2 σ`` of the ∇²G operators, coarse to fine, pixels. Each scale is matched
        on the image reduced by ``round(w / widths[-1])``.
    passes : tuple of int
        Passes of each scale (one number per width, each >= 1). The first searches the whole range (the
        coarsest scale) or ``±band`` around the coarser answer; each further pass searches
        ``±follow_band`` around the scale's own last answer. The coarsest scale's passes cost a sixteenth
        of one at full resolution and let its warp follow a surface slanted in depth; the middle scale's
        second and third passes bought less than a wider ``band`` (below).
    patch : {8, 16, 32}
        Side of the correlation patch in pixels of each scale's image.
    band : int
        Half width of the residual band of a finer scale's first pass, pixels of that scale. Wide, because
        the finest scale's band decides where a pile's edges land: on the five bench piles (raw pairs and
        their tables) bad-2 16.0, 15.0, 14.7 and 14.1 % with ±8, ±9, ±10 and ±12 (``passes=(3, 1, 1)``),
        in 0.75, 0.77, 0.80 and 0.82 of StereoBM's time on the 640 × 480 pair, against 16.4 % in 0.86 for the
        defaults before, ``passes=(3, 3, 1)`` with ±6 (the median height error 0.39–0.40 mm throughout;
        ``docs/experiments/stereo_fast.py``).
    follow_band : int, optional
        Half width of the band of a scale's further passes, pixels of that scale (from 1 to ``band``);
        default ``min(4, band)``. Against 6 for them, on the five bench piles bad-2 14.7 -> 15.5 %, on the
        640 × 480 pair 1.91 -> 2.59 % (``docs/experiments/stereo_fast.py``).
    min_agreement, min_distinctiveness : float
        Least peak agreement (0.5 is chance) and least margin over the best other peak of a valid match.
    subpixel : {'equiangular', 'parabola'}
        Fit through the agreement at the peak and its two neighbours.
    left_right_tolerance : int
        Whole pixels: the right pixel a match lands on must match back within this many.
    refine : bool
        One gradient (Lucas-Kanade) step of the sub-pixel match on ∇²G values half as wide as the finest
        operator (see Notes); False keeps the sign matches' sub-pixel fit.
    speckle_size : int
        Drop islands of matches smaller than this many pixels (0 keeps them).
    heights : HeightTable, optional
        Calibration tables of the pair; their vertical table gives each pixel's vertical offset.
    grid_shape : (int, int)
        Cells ``(nx, ny)`` of the coarse grid output.
    background : (H, W) array_like, optional
        Disparity of what nothing in the scene lies behind, pixels, NaN where unknown — a calibrated bin
        (:func:`binpick.prism.bin_disparity`). The coarsest scale's first pass then searches in front of it,
        every guide is raised to it where it lies behind it by more than a pixel of its scale, and the
        finest scale is matched once more on the right signs warped by it (±2 px), a match within 1 px of it
        taking the pixel. On the five bench piles bad-2 16.1 -> 7.7 % (``binpick bench stereo``,
        ``prism_fast_bin``).

    Returns
    -------
    DisparityMap
        As :func:`binpick.prism.match` gives it; a pair without texture gives an all-invalid map whose
        ``reason`` says so. With ``heights``, ``vertical`` is the table's offset the finest scale matched
        at (the middle scale's, interpolated: :func:`_finest_offsets`).

    Raises
    ------
    InputError
        As :func:`binpick.prism.match`, and ``passes`` not one whole number >= 1 per width; a background of
        another size or with infinite entries.

    Notes
    -----
    Every pass is a match on a warped pair: the right image's signs are carried by a whole-pixel field
    ``g`` (the middle of the range on the coarsest scale's first pass, the coarser scale's answer on a
    finer scale's first, the scale's own answer after that), so that ``right(u - g, v)`` lines up with
    ``left(u, v)`` and every pixel searches the same residuals; the disparity is the residual plus ``g``
    averaged under the patch, where the right pixel lands. The field is the matches filled along their
    rows and blurred (two 11-pixel boxes, about a Gaussian of σ = 4 px of the scale). Warping the signs by
    the field undoes the shear and stretch of a surface slanted in depth between the views, which square
    patches lose; passes on the coarse and middle scales, where they cost a sixteenth and a quarter of one
    at full resolution, let the warp follow such a surface before it guides the next scale. The left-right
    check reads the same correlation sums (see
    :mod:`binpick.prism._warped`). Compared with :func:`binpick.prism.match` there are no rounds, holes
    searched, fall-back or bring-forward; ``binpick bench stereo`` measures both.

    Sign correlation places a match to a fifth of a pixel or so; ``refine`` then takes one gradient step on
    the ∇²G values (σ half the finest operator's) from the smoothed sign match, with the right image
    carried by the match rounded to whole pixels and the rest to first order, no interpolation (vertically
    too, by the table's offsets). On the five bench piles it takes the median height error from 1.24 to
    0.40 mm (``docs/experiments/stereo_fast.py``).

    Examples
    --------
    >>> import numpy as np, binpick as bp
    >>> rng = np.random.default_rng(0)
    >>> left = rng.random((64, 96)).astype(np.float32)
    >>> right = np.roll(left, -5, axis=1)  # right(u) = left(u + 5): disparity 5
    >>> dm = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=16)
    >>> round(float(np.nanmedian(dm.disparity)), 1)
    5.0
    """
    l8, r8, factors = _checked_pair(left, right, min_disparity, max_disparity, 0, widths, band, subpixel, as_read=True)
    passes = _checked_passes(passes, len(widths))
    l8, r8 = _as_read(l8, r8)
    follow_band = min(4, band) if follow_band is None else follow_band
    if not float(follow_band).is_integer() or not 1 <= follow_band <= band:
        msg = f"follow_band must be a whole number of pixels from 1 to band ({band}), got {follow_band}"
        raise InputError(msg)
    follow_band = int(follow_band)
    if patch not in WORD:
        msg = f"patch must be 8, 16 or 32 pixels per side, got {patch}"
        raise InputError(msg)
    if not float(left_right_tolerance).is_integer() or left_right_tolerance < 0:
        msg = f"left_right_tolerance must be a whole number of pixels >= 0, got {left_right_tolerance}"
        raise InputError(msg)
    h, w = l8.shape
    if (reason := _texture_reason(l8, r8)) is not None:  # an 8-bit pair's extremes read in a quarter of the time
        return _all_invalid((h, w), reason, grid_shape)
    vguide = _vertical_guide(heights, (h, w)) if heights is not None else None
    backdrop = _backdrop(background, (h, w)) if background is not None else None
    kind = EQUIANGULAR if subpixel == "equiangular" else PARABOLA
    dmin, dmax = int(min_disparity), int(max_disparity)
    guide: NDArray[np.float32] | None = None  # full-resolution disparity of the last scale, its pixels
    guide_ev: NDArray[np.float32] | None = None  # the table's vertical offsets at the guide, full-resolution px
    ev: NDArray[np.float32] | None = None  # the finest scale's; the map's `vertical` where valid
    prev = 1
    lp, rp = _pyramids(l8, r8, factors)
    for k, (width, factor) in enumerate(zip(widths, factors, strict=True)):
        pair = (lp[factor], rp[factor])  # the pair itself at factor 1
        sl, sr = pair_log(*pair, gaussian_kernel(_scale_sigma(width, factor)), True)
        shape = (sl.shape[0] - 2, sl.shape[1] - 2)
        wl = warped_windows(sl, None, None, patch)
        lo_all, hi_all = math.floor(dmin / factor) - 1, math.ceil(dmax / factor) + 1
        limits = (min_agreement, min_distinctiveness, lo_all + 1, hi_all - 1, int(left_right_tolerance))
        warped_limits = (min_agreement + _WARPED_AGREEMENT, *limits[1:])
        level_backdrop = backdrop.at(shape, factor) if backdrop is not None else None
        if guide is None:  # the whole range, as residuals around its middle
            mid = (lo_all + hi_all) // 2
            radius = max(mid - lo_all, hi_all - mid)
            field = np.full(shape, float(mid), np.float32)
            if level_backdrop is not None:  # in front of the backdrop, where it is known
                bd, seen, _ = level_backdrop
                field = np.where(seen, bd + np.float32(radius - 1), field).astype(np.float32)
        else:
            # scaled before it is enlarged: a quarter of the multiplications, the same field where the ratio is
            # a power of two (the default widths' 2)
            field = cv2.resize(guide * np.float32(prev / factor), (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
            radius = band
        finest = k == len(widths) - 1
        if vguide is not None and finest:
            ev = _finest_offsets(vguide, field, guide_ev)
        for p in range(passes[k]):
            dx, base = _warp(field, patch)
            if vguide is None:
                dy = None
            else:
                dy = np.rint(ev).astype(np.int32) if finest else _vertical_offsets(vguide, field, factor)
            r = radius if p == 0 else follow_band
            disparity, quality, distinct, valid = warped_peaks(
                wl, warped_windows(sr, dx, dy, patch, r), base, r, kind, limits if k == 0 and p == 0 else warped_limits
            )
            if not valid.any():
                reason = "no scale found a distinct correlation peak (no usable texture?)"
                return _all_invalid((h, w), reason, grid_shape)
            if level_backdrop is not None and finest and p == passes[k] - 1:
                disparity, quality, distinct, valid = _settled(
                    (disparity, quality, distinct, valid), wl, sr, field, level_backdrop, dy, patch, kind,
                    warped_limits,
                )
            if p < passes[k] - 1 or not finest:
                field = _guide(disparity, valid)
                if level_backdrop is not None:
                    field = _not_behind(field, level_backdrop)
        guide, prev = field, factor
        if vguide is not None and k == len(widths) - 2:  # for the finest scale (_finest_offsets)
            guide_ev = vguide.predict(field * np.float32(factor), factor)
    if speckle_size > 0:
        dropped = _speckles(disparity, valid, int(speckle_size))
        valid = valid & ~dropped
        disparity = np.where(valid, disparity, np.float32(np.nan))
        quality = np.where(valid, quality, np.float32(0))
        distinct = np.where(valid, distinct, np.float32(np.nan))
    if refine and valid.any():
        s = sigma_of_width(widths[-1]) / 2.0  # finer than the match's: the step needs the texture's detail
        disparity = _refined(*pair_log(l8, r8, gaussian_kernel(s, _REFINE_CUT), False), disparity, valid, ev)
    # where(valid, ev, NaN) by the map's rule that the disparity is NaN exactly where not valid, in a sixth
    # of the time (0.03 against 0.18 ms at 640 x 480)
    nan_or_zero = disparity - disparity
    vertical = nan_or_zero if ev is None else ev + nan_or_zero
    reason = "" if valid.any() else "no match passed the agreement, distinctiveness and left-right tests"
    grid = _grid(disparity, quality, valid, grid_shape)
    return DisparityMap(disparity, vertical, quality, valid, reason, grid, distinct)


def _warp(field: NDArray[np.float32], patch: int) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
    """The whole-pixel warp of a field and the disparity its residuals add to: the warp averaged under the
    patch (where it steps by a pixel inside a patch, the peak lies between its two values), as
    OpenCV's box filter gives it to the bit (:func:`binpick.prism._warped.rounded_warp`)."""
    return rounded_warp(field, patch)


def _settled(
    found: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_]],
    wl: NDArray[np.unsignedinteger],
    sr: NDArray[np.bool_],
    field: NDArray[np.float32],
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int],
    dy: NDArray[np.int32] | None,
    patch: int,
    kind: int,
    limits: tuple[float, float, float, float, int],
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_]]:
    """The finest scale matched once more on the right signs warped by the backdrop (±2 px): a match within
    1 px of it replaces the pixel's (``found``: disparity, quality, distinctiveness, validity). The vertical
    offsets ``dy`` are the last pass's: they change by a small fraction of a pixel per pixel of disparity."""
    bd, seen, _ = backdrop
    dx, base = _warp(np.where(seen, bd, field), patch)
    d, q, s, v = warped_peaks(wl, warped_windows(sr, dx, dy, patch, 2), base, 2, kind, limits)
    on = v & seen & (np.abs(d - bd) <= 1.0)
    return tuple(np.where(on, new, old) for new, old in zip((d, q, s, on), found, strict=True))  # type: ignore[return-value]


def _guide(disparity: NDArray[np.float32], valid: NDArray[np.bool_]) -> NDArray[np.float32]:
    """The field a scale's next pass, or the next scale, is warped by: the matches filled along the rows,
    blurred on the field reduced by 2 (two 5-pixel boxes there) and enlarged back: a third of the cost of two
    11-pixel boxes at the scale's own resolution, and as accurate."""
    filled = fill_nearest(disparity, valid)
    h, w = filled.shape
    if min(h, w) < 2 * _GUIDE_BOX:  # too small to reduce: the same blur at full resolution
        return _twice_boxed(filled, 2 * _GUIDE_BOX + 1)
    half = cv2.resize(filled, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    return cv2.resize(_twice_boxed(half, _GUIDE_BOX), (w, h), interpolation=cv2.INTER_LINEAR)


def _refined(
    lg: NDArray[np.float32],
    rg: NDArray[np.float32],
    disparity: NDArray[np.float32],
    valid: NDArray[np.bool_],
    vertical: NDArray[np.float32] | None,
) -> NDArray[np.float32]:
    """One gradient (Lucas-Kanade) step of the sub-pixel match on ∇²G values, horizontal only.

    The sign match is filled and smoothed (a 3 × 3 median, then two 5 × 5 boxes as one filter): a step
    from a noisy match scrambles its window. The right image is carried to that smooth match by a gather
    to the nearest pixel and the rest to first order (no interpolation), and the match moves by
    ``-Σ g r / Σ g²`` over a window of two 5 × 5 boxes (9 taps a direction, about a Gaussian of σ = 2 px);
    one that lands a pixel or more from the sign match keeps the sign match
    (:func:`binpick.prism._lk.windowed_step`: the products, their sums and the step in one pass).
    """
    start = fill_nearest(disparity, valid)
    return windowed_step(lg, rg, cv2.medianBlur(start, 3), vertical, start, valid, _START_BOX, _WINDOW_BOX)


def _checked_passes(passes: tuple[int, ...], n: int) -> tuple[int, ...]:
    out = tuple(passes)
    if len(out) != n or any(not float(p).is_integer() or p < 1 for p in out):
        msg = f"passes must give one whole number >= 1 for each of the {n} widths, got {passes}"
        raise InputError(msg)
    return tuple(int(p) for p in out)


def _as_read(left: NDArray, right: NDArray) -> tuple[NDArray, NDArray]:
    """The pair as the kernels read it: as it is where both images are of one dtype (8- or 16-bit, or float32:
    :func:`binpick._validate.image_as_read`), else both as float32 copies. The full-resolution blurs
    (:func:`binpick.prism._gauss.pair_log`) read an 8- or 16-bit pair as it is, each value exact in float32:
    the same map (16-bit: 1.01 -> 0.95 ms a pair's signs at 640 × 480)."""
    if left.dtype == right.dtype:
        return np.ascontiguousarray(left), np.ascontiguousarray(right)
    return left.astype(np.float32), right.astype(np.float32)


def _pyramids(left: NDArray, right: NDArray, factors: list[int]) -> tuple[dict[int, NDArray], dict[int, NDArray]]:
    """Both images reduced by each factor (area averages, float32), each from the finest reduction already made
    whose factor divides it: at 640 × 480 a reduction by 4 from the one by 2 costs a fifth of one from the image
    (and for sizes the factors divide, the same averages up to rounding). A reduction by 2 of a pair of even
    size is :func:`binpick.prism._gauss.pair_halves`, which reads an 8- or 16-bit pair as it is: OpenCV's
    ``resize(INTER_AREA)`` of its float copies to the bit, in a quarter of the time with the copies (0.20 ->
    0.05 ms at 640 × 480)."""
    lo: dict[int, NDArray] = {1: left}
    ro: dict[int, NDArray] = {1: right}
    for f in sorted(set(factors) - {1}):
        g = max(k for k in lo if f % k == 0)
        a, b = lo[g], ro[g]
        if f // g == 2 and a.shape[0] % 2 == 0 and a.shape[1] % 2 == 0:
            lo[f], ro[f] = pair_halves(a, b)
        else:
            lo[f], ro[f] = (_reduce(x.astype(np.float32, copy=False), f // g) for x in (a, b))
    return lo, ro


def _scale_sigma(width: float, factor: int) -> float:
    """σ of a scale's ∇²G in pixels of its image reduced by ``factor`` (the reduction's own blur, a box of
    ``factor`` pixels, taken off)."""
    return math.sqrt(max(sigma_of_width(width) ** 2 - (factor**2 - 1) / 12.0, 0.25)) / factor


def _finest_offsets(
    vguide: _VerticalGuide, field: NDArray[np.float32], coarser: NDArray[np.float32] | None
) -> NDArray[np.float32]:
    """The table's vertical offsets for the finest scale, full-resolution px: the middle scale's, at its last
    answer, interpolated (the table's polynomials at every full-resolution pixel cost a millisecond a call;
    the offsets change by a small fraction of a pixel per pixel of disparity; as accurate on the bench piles).
    With one scale, the table's
    own at ``field``."""
    if coarser is None:
        return vguide.predict(field, 1)
    h, w = field.shape
    return cv2.resize(coarser, (w, h), interpolation=cv2.INTER_LINEAR)


def _vertical_offsets(vguide: _VerticalGuide, field: NDArray[np.float32], factor: int) -> NDArray[np.int32]:
    """Whole-pixel vertical offsets of a scale, the table's prediction at the field's disparity."""
    return np.rint(vguide.predict(field * np.float32(factor), factor) / factor).astype(np.int32)

"""PRISM matching (Ikeuchi et al. 1986, sec. 2.2, after Nishihara 1984): :func:`match`, one entry for every method.

The left and right images are convolved with ∇²G; the signs of the result are matched at several scales,
the coarse scale guiding the finer ones; each match carries a quality measure. :func:`match` checks the
input, runs the method asked for (:mod:`binpick.prism.semiglobal`, :mod:`binpick.prism.rounds`) and makes
the map the same way for both: the left-right check, the speckle filter, the optional fill and the coarse
grid.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick._validate import as_image
from binpick.errors import InputError
from binpick.prism.backdrop import checked_backdrop
from binpick.prism.correlation import Subpixel
from binpick.prism.fields import fill_background, fill_narrow_holes, fill_nearest
from binpick.prism.heights import HeightTable, checked_vertical_guide
from binpick.prism.maps import DisparityMap, Level, coarse_grid, masked_maps, speckle_mask
from binpick.prism.rounds import ROUND_DEFAULTS, match_rounds
from binpick.prism.semiglobal import SemiGlobal, match_semiglobal

__all__ = [
    "PRESETS", "Method", "Preset", "match", "match_fast",
]

Method = Literal["semiglobal", "rounds"]
Preset = Literal["accurate", "fast"]
# Each method's default ``refine``. One iteration for the semi-global method, chosen on the bench piles (given
# the bin, median height error 0.344 / 0.308 / 0.338 mm with two, 0.321 / 0.296 / 0.324 with one) and checked
# on Middlebury (tsukuba bad-2 3.77 -> 3.82 %, venus 2.39 -> 2.33 %).
_REFINE = {"semiglobal": 1, "rounds": 4}
# The semi-global matcher's settings and ``refine`` of each ``preset``: 'fast' starts a scale coarser
# where the range allows and skips the gradient refinement.
PRESETS: Mapping[str, tuple[SemiGlobal, int]] = MappingProxyType({
    "accurate": (SemiGlobal(), _REFINE["semiglobal"]),
    "fast": (SemiGlobal(coarse_range=16), 0),
})


def match(
    left: ArrayLike,
    right: ArrayLike,
    *,
    min_disparity: int = 0,
    max_disparity: int = 64,
    vertical_range: int = 1,
    widths: tuple[float, ...] = (32.0, 16.0, 8.0),
    patch: int = 16,
    band: int = 2,
    min_agreement: float = 0.6,
    min_distinctiveness: float = 0.02,
    subpixel: Subpixel = "equiangular",
    refine: int | None = None,
    rounds: int | None = None,
    guide_rounds: int | None = None,
    left_right_check: bool = True,
    left_right_tolerance: float = 1.0,
    speckle_size: int = 100,
    fill: bool = False,
    heights: HeightTable | None = None,
    grid_shape: tuple[int, int] = (36, 26),
    background: ArrayLike | None = None,
    method: Method = "semiglobal",
    semiglobal: SemiGlobal | None = None,
    preset: Preset = "accurate",
    hole_search: bool = True,
    bring_forward: bool = True,
) -> DisparityMap:
    """Dense disparity of a stereo pair by ∇²G sign correlation, coarse guiding fine.

    Parameters
    ----------
    left, right : (H, W) array_like
        The two images, any integer or float dtype, the same size. They need not be rectified: a few
        vertical offsets are searched too.
    min_disparity, max_disparity : int
        The horizontal disparity range searched, pixels, ``min_disparity < max_disparity``. A left pixel
        ``(u, v)`` matches the right pixel ``(u - d, v + vertical)``; ``d > 0`` for a normal pair.
    vertical_range : int
        Largest vertical offset searched, pixels (0 for a rectified pair).
    widths : tuple of float
        Centre widths ``w = 2√2 σ`` of the ∇²G operators, coarse to fine, pixels. Each scale is matched
        on the image reduced by ``round(w / widths[-1])``, so the operator is ``widths[-1]`` wide there.
    patch : {8, 16, 32}
        Side of the correlation patch in pixels of each scale's image.
    band : int
        ``'rounds'``: half width, in pixels of the finer scale, of the disparity band searched around the
        coarser answer.
    min_agreement : float
        Least fraction of agreeing signs at the peak (0.5 is chance) for a valid match; the final match
        on the warped pair (see Notes) asks for 0.15 more.
    min_distinctiveness : float
        Least margin of the peak's agreement over the best other peak.
    subpixel : {'equiangular', 'parabola'}
        Fit through the agreement at the peak and its two neighbours (see Notes).
    refine : int, optional
        Iterations of gradient refinement of the sub-pixel match on the finest ∇²G images (0: signs only);
        a match the first two move by a pixel or more is dropped unless the refinement converged (with
        ``method='semiglobal'`` it keeps its semi-global match instead, and takes the refined one only
        within half a pixel of it). With ``heights`` it refines the disparity alone and keeps the table's
        vertical offsets. Default 1 with ``method='semiglobal'`` (0 with ``preset='fast'``), 4 with
        ``'rounds'``.
    rounds : int, optional
        Most rounds of the match on the warped pair that grow matches into slanted surfaces (see Notes);
        1 matches the warped pair once. Default 5, or 2 with a ``background``.
    guide_rounds : int, optional
        Most rounds of the same warped match on each scale between the coarsest and the finest, before
        that scale guides the next (see Notes); 0 guides by the sign matches alone. Default 8, or 0 with
        a ``background``.
    left_right_check : bool
        Also match right to left and keep only matches that agree within ``left_right_tolerance`` px.
    left_right_tolerance : float
        Pixels.
    speckle_size : int
        Drop islands of matches smaller than this many pixels (4-connected, neighbours within 1 px of
        disparity): isolated mismatches. 0 keeps them.
    fill : bool
        Give every pixel a disparity: an unmatched pixel takes the smaller (farther) of the nearest
        matched disparities to its left and right on its row, as an occluded pixel would. Filled pixels
        are marked valid with quality 0 and NaN distinctiveness.
    heights : HeightTable, optional
        Calibration tables; their vertical-disparity table predicts the vertical offset at each pixel
        from the disparity, and only ``vertical_range`` pixels around the prediction are searched.
    grid_shape : (int, int)
        Cells ``(nx, ny)`` of the coarse grid output, the paper's 36 × 26 by default.
    background : (H, W) array_like, optional
        Disparity of what nothing in the scene lies behind, pixels, NaN where unknown — a calibrated bin's
        floor, walls and rim (:func:`binpick.prism.bin_disparity`). See Notes.
    method : {'semiglobal', 'rounds'}
        ``'semiglobal'`` (the default): the ∇²G signs of each pixel's 7 × 9 window as a census-like binary
        descriptor, the Hamming cost aggregated along the rows and the columns (Hirschmüller 2008's paths,
        ``SemiGlobal.paths``); the coarsest scale
        searches the whole range, each finer one the narrow band the coarser answer guides it to, on the
        right ∇²G warped once by that answer (Rothermel et al. 2012's hierarchical form), so that slanted
        surfaces line up; given a ``background``, the pixels it explains are settled on it and fall back to
        it as with ``'rounds'`` (or as its own descriptors say, ``SemiGlobal.settle_by``). ``widths``,
        ``patch``, ``band``, ``min_agreement``, ``min_distinctiveness``, ``subpixel``, ``rounds``,
        ``guide_rounds``, ``hole_search`` and ``bring_forward`` do not apply to it.
        ``'rounds'``: the patches' sign correlation, grown into slanted surfaces by rounds of warped matches
        (see Notes); ``semiglobal`` and ``preset`` do not apply to it. ``binpick bench stereo`` compares
        them (``docs/stereo.md``).
    semiglobal : SemiGlobal, optional
        The semi-global matcher's thresholds; default those of ``preset``.
    preset : {'accurate', 'fast'}
        ``'semiglobal'``: the thresholds and ``refine`` of :data:`PRESETS`; ``'fast'`` starts a scale coarser
        where the disparity range allows and skips the gradient refinement, at a coarser height
        (``docs/experiments/stereo_paths.py``). Explicit ``semiglobal`` and ``refine`` take precedence.
    hole_search : bool
        ``'rounds'``: search the pixels still without a match over the whole range at the finest scale.
    bring_forward : bool
        ``'rounds'``: bring forward the matches behind a neighbour's near a step where the intensities say so.

    Returns
    -------
    DisparityMap
        Dense ``(H, W)`` disparity, vertical offset, quality (``2 a - 1`` for peak agreement ``a``),
        validity and distinctiveness, plus the coarse ``grid``. A pair without texture gives an
        all-invalid map whose ``reason`` says so.

    Raises
    ------
    InputError
        Images of different sizes, smaller than 16 × 16 or with non-finite pixels; an empty or too wide
        disparity range; a negative vertical range; bad scale widths; a background of another size or
        with infinite entries; an unknown ``method`` or ``preset``.

    Notes
    -----
    ``'rounds'`` departs from the paper, which produced a 36 × 26 grid with a single module that estimated
    the distance to the nearby correlation peak: every pixel is correlated (dense) over a band of
    disparities, by XOR and popcount of packed sign bits, and the peak is located to a fraction of a pixel
    by the equiangular fit (sign agreement falls off linearly near its peak: ``1/2 + arcsin(ρ)/π`` of the
    filtered images' correlation ``ρ``). With ``refine > 0`` the match is polished by Lucas-Kanade steps
    on the finest ∇²G values. Square patches lose surfaces slanted in depth, so the finest scale (and,
    ``guide_rounds``, each middle one) is matched again on the right image warped by the smoothed answer,
    over ±12 px of residual, in rounds whose holes are filled from planes fitted around them; the left-right
    check matches the warped right image back. Given a ``background``, each pixel where it is known is
    first matched on the right image warped by it over ±2 px, and a match within 1 px that passes the tests
    settles the pixel; the guides and warps are raised to it where they lie behind it; a match more than
    1 px in front of it falls back to it where a 5 × 5 window of the intensities, shifted up to 2 px,
    correlates better there by more than 0.9. The pixels still without a match are searched once more
    over the whole range at the finest scale (``hole_search``), and matches behind the most forward one
    within half a patch, near a step, are brought forward where shifted 5 × 5 windows correlate better
    there by more than 0.05 (``bring_forward``). Islands of fewer than ``speckle_size`` matches are dropped.
    The experiments behind these choices are in ``docs/experiments/stereo_*.py``.

    ``'semiglobal'`` is described under ``method`` and in :mod:`binpick.prism.semiglobal`; ``docs/stereo.md``
    compares the methods.

    Examples
    --------
    >>> import numpy as np, binpick as bp
    >>> rng = np.random.default_rng(0)
    >>> left = rng.random((64, 96)).astype(np.float32)
    >>> right = np.roll(left, -5, axis=1)  # right(u) = left(u + 5): disparity 5
    >>> dm = bp.prism.match(left, right, min_disparity=0, max_disparity=16)
    >>> round(float(np.nanmedian(dm.disparity)), 1)
    5.0
    """
    if method not in _REFINE:
        msg = f"method must be 'semiglobal' or 'rounds', got {method!r}"
        raise InputError(msg)
    if preset not in PRESETS:
        msg = f"preset must be one of {', '.join(PRESETS)}, got {preset!r}"
        raise InputError(msg)
    preset_settings, preset_refine = PRESETS[preset]
    settings = semiglobal if semiglobal is not None else preset_settings
    lf, rf, factors = _checked_pair(left, right, min_disparity, max_disparity, vertical_range, widths, band, subpixel)
    h, w = lf.shape
    default_rounds, default_guide_rounds = ROUND_DEFAULTS[background is not None]
    rounds = default_rounds if rounds is None else rounds
    guide_rounds = default_guide_rounds if guide_rounds is None else guide_rounds
    if not float(rounds).is_integer() or rounds < 1:
        msg = f"rounds must be a whole number >= 1, got {rounds}"
        raise InputError(msg)
    if not float(guide_rounds).is_integer() or guide_rounds < 0:
        msg = f"guide_rounds must be a whole number >= 0, got {guide_rounds}"
        raise InputError(msg)
    if refine is None:
        refine = preset_refine if method == "semiglobal" else _REFINE[method]
    if not float(refine).is_integer() or refine < 0:
        msg = f"refine must be a whole number >= 0, got {refine}"
        raise InputError(msg)
    dmin, dmax = int(min_disparity), int(max_disparity)
    widths = tuple(float(x) for x in widths)
    if (reason := _texture_reason(lf, rf)) is not None:
        return _all_invalid((h, w), reason, grid_shape)
    vguide = checked_vertical_guide(heights, (h, w)) if heights is not None else None
    backdrop = checked_backdrop(background, (h, w)) if background is not None else None
    if method == "semiglobal":
        lv = match_semiglobal(
            lf, rf, dmin, dmax, vertical_range=int(vertical_range), refine=int(refine),
            lr_tolerance=float(left_right_tolerance), vguide=vguide, backdrop=backdrop,
            settings=settings,
        )
    else:
        lv = match_rounds(
            lf, rf, dmin, dmax, vguide=vguide, backdrop=backdrop, widths=widths, factors=factors, patch=patch,
            band=band, vertical_range=int(vertical_range), min_agreement=min_agreement,
            min_distinctiveness=min_distinctiveness, subpixel=subpixel, refine=int(refine), rounds=int(rounds),
            guide_rounds=int(guide_rounds), lr_tolerance=float(left_right_tolerance), hole_search=bool(hole_search),
            bring_forward=bool(bring_forward),
        )
    return _finish(
        lv, (h, w), left_right_check=left_right_check, speckle_size=int(speckle_size), fill=fill, grid_shape=grid_shape,
        narrow_holes=settings.narrow_holes if method == "semiglobal" else 0,
    )


def match_fast(left: ArrayLike, right: ArrayLike, **options: object) -> DisparityMap:
    """:func:`match` with ``preset='fast'``: ``match_fast(left, right, **options)`` is
    ``match(left, right, preset='fast', **options)``; see :func:`match` for the options."""
    return match(left, right, preset="fast", **options)  # type: ignore[arg-type]


def _checked_pair(
    left: ArrayLike,
    right: ArrayLike,
    min_disparity: int,
    max_disparity: int,
    vertical_range: int,
    widths: tuple[float, ...],
    band: int,
    subpixel: str,
) -> tuple[NDArray, NDArray, list[int]]:
    """The pair as float32 images and each scale's reduction factor, or InputError naming what is wrong."""
    lf = as_image(left, name="left")
    rf = as_image(right, name="right")
    if lf.shape != rf.shape:
        msg = f"left and right images differ in size: {lf.shape} and {rf.shape}; give a pair of equal size"
        raise InputError(msg)
    if min(lf.shape) < 16:
        msg = f"images of {lf.shape} are too small to match; give at least 16 × 16 pixels"
        raise InputError(msg)
    _check_options(min_disparity, max_disparity, vertical_range, widths, lf.shape[1], band, subpixel)
    return lf, rf, [max(1, round(float(x) / float(widths[-1]))) for x in widths]


def _texture_reason(left: NDArray[np.float32], right: NDArray[np.float32]) -> str | None:
    """Why the pair cannot be matched for want of texture, or None."""
    if (flat := [name for name, image in (("left", left), ("right", right)) if _textureless(image)]):
        which = flat[0]
        return (
            f"textureless pair: the {which} image has no contrast at the ∇²G scales; "
            "project a random texture onto the scene"
        )
    return None


def _finish(
    lv: Level | None,
    shape: tuple[int, int],
    *,
    left_right_check: bool,
    speckle_size: int,
    fill: bool,
    grid_shape: tuple[int, int],
    narrow_holes: int = 0,
) -> DisparityMap:
    """The finest level's matches, checked, cleaned of speckles and filled as asked (``narrow_holes``: holes
    up to that many pixels wide along a row, :func:`binpick.prism.fields.fill_narrow_holes`), as a
    DisparityMap."""
    if lv is None:
        reason = "no scale found a distinct correlation peak (no usable texture?)"
        return _all_invalid(shape, reason, grid_shape)
    valid = lv.valid.copy()
    if left_right_check and lv.consistent is not None:  # made by the match on the warped pair
        valid &= lv.consistent
    if speckle_size > 0:
        valid &= ~speckle_mask(lv.disparity, valid, int(speckle_size))
    disparity, vertical, quality, distinct = masked_maps(
        lv.disparity, lv.vertical, lv.agreement, lv.distinctiveness, valid
    )
    if narrow_holes > 0 and not fill and valid.any():
        disparity, vertical, filled = fill_narrow_holes(disparity, vertical, valid, narrow_holes)
        valid = valid | filled
    if fill and valid.any():
        disparity = fill_background(disparity, valid)
        vertical = fill_nearest(np.nan_to_num(vertical), valid)
        valid = np.ones_like(valid)
    reason = "" if valid.any() else "no match passed the agreement, distinctiveness and left-right tests"
    return DisparityMap(
        disparity, vertical, quality, valid, reason, coarse_grid(disparity, quality, valid, grid_shape), distinct
    )


def _check_options(
    dmin: int, dmax: int, vrange: int, widths: tuple[float, ...], w: int, band: int, subpixel: str
) -> None:
    for name, val in (("min_disparity", dmin), ("max_disparity", dmax), ("vertical_range", vrange)):
        if not float(val).is_integer():
            msg = f"{name} must be a whole number of pixels, got {val}"
            raise InputError(msg)
    if dmin >= dmax:
        msg = (
            f"empty disparity range: min_disparity={dmin} must be less than max_disparity={dmax}; "
            "give e.g. min_disparity=0, max_disparity=64"
        )
        raise InputError(msg)
    if dmax - dmin >= w:
        msg = f"disparity range {dmin}..{dmax} is as wide as the image ({w} px); narrow it"
        raise InputError(msg)
    if vrange < 0:
        msg = f"vertical_range must be >= 0 pixels, got {vrange}"
        raise InputError(msg)
    if len(widths) < 1 or any(not x > 0 for x in widths) or list(widths) != sorted(widths, reverse=True):
        msg = f"widths must be positive and ordered coarse to fine, got {widths}"
        raise InputError(msg)
    if band < 1:
        msg = f"band must be at least 1 pixel, got {band}"
        raise InputError(msg)
    if subpixel not in ("parabola", "equiangular"):
        msg = f"subpixel must be 'parabola' or 'equiangular', got {subpixel!r}"
        raise InputError(msg)


def _textureless(image: NDArray[np.float32]) -> bool:
    """True when the image is constant up to rounding (its ∇²G response is nothing but noise of floats)."""
    lo, hi = float(image.min()), float(image.max())
    return hi - lo <= 1e-5 * max(1.0, abs(lo), abs(hi))


def _all_invalid(shape: tuple[int, int], reason: str, grid_shape: tuple[int, int]) -> DisparityMap:
    nan = np.full(shape, np.nan, dtype=np.float32)
    valid = np.zeros(shape, dtype=bool)
    return DisparityMap(
        nan, nan.copy(), np.zeros(shape, np.float32), valid, reason,
        coarse_grid(nan, np.zeros(shape, np.float32), valid, grid_shape), nan.copy(),
    )

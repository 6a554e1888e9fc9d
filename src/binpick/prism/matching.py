"""PRISM matching: binary correlation of ∇²G signs at three scales, coarse guiding fine.

Ikeuchi et al. 1986, sec. 2.2 (after Nishihara 1984): the left and right images are convolved with
∇²G; the sign of the result is matched by binary correlation of patches; three operator sizes are used,
the coarse scale guiding the finer ones; each match carries a quality measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick._validate import as_image, image_as_read
from binpick.errors import InputError
from binpick.prism._kernels import EQUIANGULAR, PARABOLA, band_peaks
from binpick.prism._lk import lk_products, lk_step
from binpick.prism._outputs import NO_CODE, cell_sums, masked_maps, speckle_codes
from binpick.prism._rounds import merge_round, residual_peaks, round_bands
from binpick.prism._settle import Settled, bring_forward, fall_back_to_backdrop, settle_on_backdrop
from binpick.prism.fields import block_sums, fill_background, fill_nearest, fill_planes, smooth_field, warp_right
from binpick.prism.filters import laplacian_of_gaussian, pack_signs, sigma_of_width
from binpick.prism.maps import DisparityMap

if TYPE_CHECKING:
    from binpick.prism.heights import HeightTable

__all__ = ["match"]

Subpixel = Literal["parabola", "equiangular"]
Method = Literal["semiglobal", "rounds"]
_WARPED_AGREEMENT = 0.15  # more agreement asked of the match on the warped pair than min_agreement
_PLANE_RADIUS = 20  # px: the window of the plane fits that fill a warp's holes
_WARP_CHANGE = 0.1  # px: a warp that moved less on average under a pixel's patch leaves its match as it was
_MOVE_CAP = 4.0  # px: a pixel's move counts up to this much in that average
_MIN_GAIN = 2.5e-3  # fraction of the pixels: a round of propagation that changes fewer is the last
_SETTLED = 0.5  # px: a match that a round moves by less has not changed
# px: half width of the residual disparities searched on the warped pair where there was no match yet
# (pixels matched so far search band + 2): a plane carried into a hole is off by several pixels a few
# patches in.
_RESIDUAL_BAND = 12
_GUIDE_BAND = 16  # px of the middle scale (twice as many at full resolution): the same on its rounds
_BACK_CANDIDATES = 5  # disparities of the left-right check's search around the negated residual
_BASIN = 2  # refinement iterations (±0.5 px each) after which a match must lie within 1 px of the sign match
_CONVERGED = 0.1  # px: a last refinement step this small means the refinement converged
_WINDOW_CUT = 3.0  # σ: the refinement's Gaussian windows are cut there (as good as OpenCV's 4 σ, and faster)
# The rounds' defaults without a background and with one: with the bin known, the pixels it explains are
# settled before the rounds (see Notes), which are left the parts (docs/experiments/stereo_settle.py).
_ROUNDS = {False: (5, 8), True: (2, 0)}
_ON_BACKDROP_BAND = 2  # px: the residuals searched around the backdrop
_ON_BACKDROP = 1.0  # px: a match this close to the backdrop lies on it
# A match more than _FRONT px in front of the backdrop falls back to it when a _ZNCC_WINDOW-pixel window of
# the intensities correlates better there, and by more than _ZNCC_LEAST; each hypothesis is scored by its
# best window that holds the pixel, up to _ZNCC_SHIFT px off-centre, so that a floor pixel beside a part
# finds a window clear of the part's edge.
_FRONT = 1.0
_ZNCC_WINDOW = 5
_ZNCC_LEAST = 0.9
_ZNCC_SHIFT = 2
# A match more than _FORWARD_JUMP px behind the most forward one within _FORWARD_REACH px (half the patch: as
# far as a patch straddling an edge reaches) is tried at that disparity and _FORWARD_OFFSETS around it, and
# brought forward where the intensities' shifted windows correlate better there by more than _FORWARD_MARGIN;
# only pixels within _FORWARD_REACH of a step (more than _FORWARD_JUMP across _FORWARD_STEP x _FORWARD_STEP
# pixels) are tried, which leaves out the bin's slanted walls (docs/experiments/stereo_standing.py).
_FORWARD_REACH = 8
_FORWARD_JUMP = 2.0
_FORWARD_STEP = 5
_FORWARD_OFFSETS = (-2.0, -1.0, 0.0, 1.0, 2.0)
_FORWARD_MARGIN = 0.05


@dataclass(frozen=True)
class _Level:
    """One scale's result, in that level's pixels."""

    disparity: NDArray[np.float32]  # sub-pixel, NaN where invalid
    vertical: NDArray[np.float32]
    agreement: NDArray[np.float32]  # peak agreement fraction, 0.5 = chance
    distinctiveness: NDArray[np.float32]
    valid: NDArray[np.bool_]
    signs: NDArray[np.bool_] | None = None  # the left ∇²G signs at full resolution, if made
    consistent: NDArray[np.bool_] | None = None  # the left-right check, once made

    @property
    def checked(self) -> NDArray[np.bool_]:
        """Valid and, once the left-right check is made, consistent."""
        return self.valid if self.consistent is None else self.valid & self.consistent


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
        Half width, in pixels of the finer scale, of the disparity band searched around the coarser answer.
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
        within half a pixel of it). Default 2 with ``method='semiglobal'``, else 4.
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
        descriptor, the Hamming cost aggregated along eight paths (Hirschmüller 2008); the coarsest scale
        searches the whole range, each finer one the narrow band the coarser answer guides it to, on the
        right ∇²G warped once by that answer (Rothermel et al. 2012's hierarchical form), so that slanted
        surfaces line up; given a ``background``, the pixels it explains are settled on it and fall back to
        it as with ``'rounds'``. ``widths``, ``patch``, ``band``, ``min_agreement``, ``min_distinctiveness``,
        ``subpixel``, ``rounds``, ``guide_rounds``, ``hole_search`` and ``bring_forward`` do not apply to it.
        ``'rounds'``: the patches' sign correlation, grown into slanted surfaces by rounds of warped matches
        (see Notes). ``binpick bench stereo`` compares them (``docs/stereo.md``).
    semiglobal : SemiGlobal, optional
        The semi-global matcher's thresholds (default ``SemiGlobal()``).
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
        with infinite entries.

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

    ``'semiglobal'`` is described under ``method`` and in ``_semiglobal``; ``docs/stereo.md`` compares the two.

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
    lf, rf, factors = _checked_pair(left, right, min_disparity, max_disparity, vertical_range, widths, band, subpixel)
    h, w = lf.shape
    default_rounds, default_guide_rounds = _ROUNDS[background is not None]
    rounds = default_rounds if rounds is None else rounds
    guide_rounds = default_guide_rounds if guide_rounds is None else guide_rounds
    if not float(rounds).is_integer() or rounds < 1:
        msg = f"rounds must be a whole number >= 1, got {rounds}"
        raise InputError(msg)
    if not float(guide_rounds).is_integer() or guide_rounds < 0:
        msg = f"guide_rounds must be a whole number >= 0, got {guide_rounds}"
        raise InputError(msg)
    if method not in ("semiglobal", "rounds"):
        msg = f"method must be 'semiglobal' or 'rounds', got {method!r}"
        raise InputError(msg)
    refine = (2 if method == "semiglobal" else 4) if refine is None else refine
    if not float(refine).is_integer() or refine < 0:
        msg = f"refine must be a whole number >= 0, got {refine}"
        raise InputError(msg)
    dmin, dmax = int(min_disparity), int(max_disparity)
    widths = tuple(float(x) for x in widths)
    if (reason := _texture_reason(lf, rf)) is not None:
        return _all_invalid((h, w), reason, grid_shape)

    opts = dict(
        widths=widths, factors=factors, patch=patch, band=band, vertical_range=int(vertical_range),
        min_agreement=min_agreement, min_distinctiveness=min_distinctiveness, subpixel=subpixel,
        refine=int(refine), rounds=int(rounds), guide_rounds=int(guide_rounds),
        lr_tolerance=float(left_right_tolerance), hole_search=bool(hole_search), bring_forward=bool(bring_forward),
    )
    vguide = _vertical_guide(heights, (h, w)) if heights is not None else None
    backdrop = _backdrop(background, (h, w)) if background is not None else None
    if method == "semiglobal":
        lv = _semiglobal(
            lf, rf, dmin, dmax, vertical_range=int(vertical_range), refine=int(refine),
            lr_tolerance=float(left_right_tolerance), vguide=vguide, backdrop=backdrop,
            settings=semiglobal or SemiGlobal(),
        )
        return _finish(
            lv, (h, w), left_right_check=left_right_check, speckle_size=speckle_size, fill=fill, grid_shape=grid_shape
        )
    lv = _match_levels(lf, rf, dmin, dmax, vguide=vguide, backdrop=backdrop, **opts)
    return _finish(
        lv, (h, w), left_right_check=left_right_check, speckle_size=speckle_size, fill=fill, grid_shape=grid_shape
    )


def _checked_pair(
    left: ArrayLike,
    right: ArrayLike,
    min_disparity: int,
    max_disparity: int,
    vertical_range: int,
    widths: tuple[float, ...],
    band: int,
    subpixel: str,
    *,
    as_read: bool = False,
) -> tuple[NDArray, NDArray, list[int]]:
    """The pair as float32 images and each scale's reduction factor, or InputError naming what is wrong;
    ``as_read``: 8- and 16-bit images as they are (:func:`binpick._validate.image_as_read`)."""
    read = image_as_read if as_read else as_image
    lf = read(left, name="left")
    rf = read(right, name="right")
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
    lv: _Level | None,
    shape: tuple[int, int],
    *,
    left_right_check: bool,
    speckle_size: int,
    fill: bool,
    grid_shape: tuple[int, int],
) -> DisparityMap:
    """The finest level's matches, checked, cleaned of speckles and filled as asked, as a DisparityMap."""
    if lv is None:
        reason = "no scale found a distinct correlation peak (no usable texture?)"
        return _all_invalid(shape, reason, grid_shape)
    valid = lv.valid.copy()
    if left_right_check and lv.consistent is not None:  # made by the match on the warped pair
        valid &= lv.consistent
    if speckle_size > 0:
        valid &= ~_speckles(lv.disparity, valid, int(speckle_size))
    disparity, vertical, quality, distinct = masked_maps(
        lv.disparity, lv.vertical, lv.agreement, lv.distinctiveness, valid
    )
    if fill and valid.any():
        disparity = fill_background(disparity, valid)
        vertical = fill_nearest(np.nan_to_num(vertical), valid)
        valid = np.ones_like(valid)
    reason = "" if valid.any() else "no match passed the agreement, distinctiveness and left-right tests"
    return DisparityMap(
        disparity, vertical, quality, valid, reason, _grid(disparity, quality, valid, grid_shape), distinct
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
        _grid(nan, np.zeros(shape, np.float32), valid, grid_shape), nan.copy(),
    )


def _reduce(image: NDArray[np.float32], factor: int) -> NDArray[np.float32]:
    if factor == 1:
        return image
    h, w = image.shape
    return cv2.resize(image, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)


def _resize(field: NDArray[np.float32], shape: tuple[int, int]) -> NDArray[np.float32]:
    return cv2.resize(field.astype(np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def _match_levels(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    dmin: int,
    dmax: int,
    *,
    widths: tuple[float, ...],
    factors: list[int],
    patch: int,
    band: int,
    vertical_range: int,
    min_agreement: float,
    min_distinctiveness: float,
    subpixel: Subpixel,
    refine: int,
    rounds: int,
    guide_rounds: int,
    lr_tolerance: float,
    vguide: _VerticalGuide | None,
    backdrop: _Backdrop | None = None,
    hole_search: bool = True,
    bring_forward: bool = True,
) -> _Level | None:
    """Coarse-guides-fine over all scales; the finest level's result, in full-resolution pixels."""
    guide_d: NDArray[np.float32] | None = None
    guide_e: NDArray[np.float32] | None = None
    prev_factor = 1
    result: _Level | None = None
    kind = EQUIANGULAR if subpixel == "equiangular" else PARABOLA
    round_options = dict(
        patch=patch, band=max(band + 2, _RESIDUAL_BAND), near=band + 2, kind=kind,
        vertical=vertical_range > 0 or vguide is not None, min_agreement=min_agreement,
        min_distinctiveness=min_distinctiveness, tolerance=lr_tolerance,
    )
    for k, (width, factor) in enumerate(zip(widths, factors, strict=True)):
        lw, rw = _reduce(left, factor), _reduce(right, factor)
        sigma = math.sqrt(max(sigma_of_width(width) ** 2 - (factor**2 - 1) / 12.0, 0.25)) / factor
        sl = laplacian_of_gaussian(lw, sigma) > 0
        dl = pack_signs(sl, patch=patch)
        dr = pack_signs(laplacian_of_gaussian(rw, sigma) > 0, patch=patch)
        shape = lw.shape
        lo_all, hi_all = math.floor(dmin / factor) - 1, math.ceil(dmax / factor) + 1
        ev = math.ceil(vertical_range / factor)
        level_backdrop = backdrop.at(shape, factor) if backdrop is not None else None
        if guide_d is None:
            d_lo = np.full(shape, lo_all, dtype=np.int32)
            d_n = np.full(shape, hi_all - lo_all + 1, dtype=np.int32)
            e_c = np.zeros(shape, np.float32)
            if vguide is not None:
                e_c = vguide.predict(np.full(shape, 0.5 * (dmin + dmax)), factor) / factor
            e_lo = (np.rint(e_c) - ev).astype(np.int32)
            n_e = 2 * ev + 1
        else:
            ratio = prev_factor / factor
            gd = _resize(guide_d, shape) * ratio
            ge = _resize(guide_e, shape) * ratio
            d_lo, d_n = _band(gd, band, patch, lo_all, hi_all)
            if vguide is not None and factor == 1:
                ge = vguide.predict(gd * factor, factor) / factor
                e_lo = np.rint(ge).astype(np.int32)
                n_e = 1
            elif vguide is not None:
                ge = vguide.predict(gd * factor, factor) / factor
                e_lo = (np.rint(ge) - ev).astype(np.int32)
                n_e = 2 * ev + 1
            elif vertical_range > 0:
                e_lo = (np.clip(np.rint(ge), -ev, ev) - 1).astype(np.int32)
                n_e = 3
            else:
                e_lo, n_e = np.zeros(shape, np.int32), 1
        settled = None
        if level_backdrop is not None and k == len(widths) - 1:
            settled = _settled(
                sl, rw, level_backdrop, vguide, sigma=sigma, patch=patch, kind=kind,
                limits=(min_agreement, min_distinctiveness, lo_all + 1, hi_all - 1, lr_tolerance),
            )
            d_n = np.where(settled.on, 0, d_n).astype(np.int32)  # their search would be overwritten
        d, e, agreement, distinct, interior = band_peaks(
            dl, dr, d_lo, d_n, e_lo, n_e, lo_all + 1, hi_all - 1, kind
        )
        if vguide is not None and guide_d is not None and factor == 1:
            e = ge.astype(np.float32)  # the table's vertical offset, matched at the nearest whole pixel
        ok = interior & (agreement >= min_agreement) & (distinct >= min_distinctiveness)
        lev = _Level(np.where(ok, d, np.nan), np.where(ok, e, np.nan), agreement, distinct, ok)
        if settled is not None:
            lev = _with_settled(lev, settled)
        if not lev.valid.any():
            return None
        if 0 < k < len(widths) - 1 and guide_rounds > 0:
            # A middle scale grows its matches into slanted surfaces as the finest does (see _propagate),
            # so that it guides the finest there too: a round at half resolution costs a quarter and
            # reaches twice as far in full-resolution pixels.
            grown = _propagate(
                rw, replace(lev, signs=sl), rounds=guide_rounds, sigma=sigma, d_range=(lo_all + 1, hi_all - 1),
                backdrop=level_backdrop, **{**round_options, "band": max(band + 2, _GUIDE_BAND)},
            )
            assert grown.consistent is not None  # made by every round
            ok = grown.valid & grown.consistent
            lev = _Level(
                np.where(ok, grown.disparity, np.nan), np.where(ok, grown.vertical, np.nan), grown.agreement,
                grown.distinctiveness, ok,
            )
        if factor != factors[-1]:
            guide_d = fill_nearest(np.nan_to_num(lev.disparity), lev.valid)
            guide_e = fill_nearest(np.nan_to_num(lev.vertical), lev.valid)
            if level_backdrop is not None:
                guide_d = _not_behind(guide_d, level_backdrop)
        prev_factor = factor
        result = lev
    assert result is not None
    # The finest scale is matched at full resolution (its reduction factor is 1).
    result = _propagate(
        right, replace(result, signs=sl), rounds=rounds, sigma=sigma, d_range=(lo_all + 1, hi_all - 1),
        backdrop=level_backdrop, **round_options,
    )
    if settled is not None:
        result = _with_settled(result, settled)
        assert level_backdrop is not None
        result = _fallen_back(left, right, result, settled, level_backdrop)
    if hole_search and len(widths) > 1:
        result = _searched_holes(
            result, dl, dr, (lo_all, hi_all), vguide, 0.5 * (dmin + dmax), 0 if vguide is not None else ev,
            backdrop=level_backdrop, min_agreement=min_agreement,
            min_distinctiveness=min_distinctiveness, kind=kind, tolerance=lr_tolerance,
        )
    if bring_forward:
        result = _brought_forward(left, right, result, vguide)
    if refine > 0:
        result = _refine(
            left, right, result, sigma=sigma_of_width(widths[-1]) / 2.0, window=3.0 * patch / 16.0,
            iterations=refine, vertical=vertical_range > 0 or vguide is not None, left_gradients=backdrop is not None,
        )
    return result


def _searched_holes(
    lev: _Level,
    dl: NDArray[np.uint64],
    dr: NDArray[np.uint64],
    d_all: tuple[int, int],
    vguide: _VerticalGuide | None,
    d_mid: float,
    ev: int,
    *,
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int] | None,
    min_agreement: float,
    min_distinctiveness: float,
    kind: int,
    tolerance: float,
) -> _Level:
    """The finest level with its holes matched over the whole range, left-right checked over it too.

    ``lev`` is the finest level after the rounds; a pixel without a consistent match is a hole. ``dl``,
    ``dr``: the finest scale's packed signs; ``d_all``: the whole range of candidates, ``lo .. hi``;
    vertical offsets ``±ev`` around the table's prediction at ``d_mid`` (or around 0 without a table)
    are searched, and a match then takes the table's offset at its own disparity. ``match`` gives
    ``ev = 0`` with a table: over the bench piles' whole range the table's offset changes by at most
    1.2 px, and searching ±1 px around it gave no better matches (five piles given the bin 0.940 against
    0.937 % bad-2, eight held-out 0.888 against 0.885) in three times the candidates. Given the
    ``backdrop`` (the level's values, where known, factor 1), only the holes where it is known are
    searched, and only disparities no more than 1 px behind it: nothing lies behind the bin, and outside
    it there is nothing to pick (on the bench piles 94-99 % of the holes lay there, beyond the bin's rim
    and in the left image's margin, and what the search found there was matched where no surface is seen
    by both cameras). A match is kept where it passes ``min_agreement`` and ``min_distinctiveness`` and
    the right pixel it lands on, searched over the whole range back, finds it again within ``tolerance``
    px.
    """
    h, w = lev.valid.shape
    hole = ~lev.checked
    lo_all, hi_all = d_all
    n_all = hi_all - lo_all + 1
    first = np.full((h, w), lo_all, np.int32)
    if backdrop is not None:
        bd0, seen, _ = backdrop
        hole &= seen
        first = np.where(seen, np.clip(np.floor(bd0 - _ON_BACKDROP) - 1, lo_all, hi_all), lo_all).astype(np.int32)
    if not hole.any():
        return lev
    e_c = vguide.predict(np.full((h, w), d_mid), 1) if vguide is not None else np.zeros((h, w))
    hd, he, ha, hs, inside = band_peaks(
        dl, dr, first, np.where(hole, hi_all - first + 1, 0).astype(np.int32),
        (np.rint(e_c) - ev).astype(np.int32), 2 * ev + 1, lo_all + 1, hi_all - 1, kind,
    )
    hok = hole & inside & (ha >= min_agreement) & (hs >= min_distinctiveness)
    if not hok.any():
        return lev
    if vguide is not None:
        he = vguide.predict(np.where(hok, hd, d_mid), 1).astype(np.float32)
    vv, uu = np.nonzero(hok)
    ur = uu - np.rint(hd[vv, uu]).astype(np.int64)
    vr = vv + np.rint(he[vv, uu]).astype(np.int64)
    inb = (ur >= 0) & (ur < w) & (vr >= 0) & (vr < h)
    vv, uu, ur, vr = vv[inb], uu[inb], ur[inb], vr[inb]
    b_n = np.zeros((h, w), np.int32)
    b_n[vr, ur] = n_all
    b_e = np.zeros((h, w), np.int32)
    b_e[vr, ur] = -np.rint(he[vv, uu]).astype(np.int32)
    bd, _, _, _, b_in = band_peaks(
        dr, dl, np.full((h, w), -hi_all, np.int32), b_n, b_e, 1, -hi_all + 1, -lo_all - 1, kind,
    )
    agree = np.zeros((h, w), bool)
    agree[vv, uu] = b_in[vr, ur] & (np.abs(-bd[vr, ur] - hd[vv, uu]) <= tolerance)
    return _taken(lev, hok & agree, hd, he, ha, hs)


def _settled(
    left_signs: NDArray[np.bool_],
    right: NDArray[np.float32],
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int],
    vguide: _VerticalGuide | None,
    *,
    sigma: float,
    patch: int,
    kind: int,
    limits: tuple[float, float, int, int, float],
) -> Settled:
    """The pixels of the finest scale that lie on the backdrop (:func:`settle_on_backdrop`), tested as the
    rounds test their matches. ``limits``: ``(min_agreement, min_distinctiveness, d_first, d_last,
    tolerance)``, the first pass's agreement (the rounds ask for more)."""
    min_agreement, min_distinctiveness, d_first, d_last, tolerance = limits
    d, seen, factor = backdrop
    ge = vguide.predict(d * factor, factor) / factor if vguide is not None else np.zeros_like(d)
    return settle_on_backdrop(
        left_signs, right, d, seen, ge.astype(np.float32), sigma=sigma, kind=kind, patch=patch,
        band=_ON_BACKDROP_BAND, near=_ON_BACKDROP, back=_BACK_CANDIDATES,
        limits=(min_agreement + _WARPED_AGREEMENT, min_distinctiveness, d_first, d_last, tolerance, _SETTLED),
    )


def _fallen_back(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    lev: _Level,
    settled: Settled,
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int],
) -> _Level:
    """The finest level with the matches that lie on the backdrop after all moved onto it
    (:func:`fall_back_to_backdrop`)."""
    d, known, _ = backdrop
    back = fall_back_to_backdrop(
        left, right, lev.disparity, lev.vertical, lev.valid & ~settled.on, d, settled.backdrop_warped, known,
        window=_ZNCC_WINDOW, shift=_ZNCC_SHIFT, least=_ZNCC_LEAST, front=_FRONT,
    )
    if not back.any():
        return lev
    return replace(
        lev, disparity=np.where(back, d, lev.disparity).astype(np.float32),
        vertical=np.where(back, settled.backdrop_vertical, lev.vertical).astype(np.float32),
    )


def _brought_forward(
    left: NDArray[np.float32], right: NDArray[np.float32], lev: _Level, vguide: _VerticalGuide | None
) -> _Level:
    """The finest level with the matches behind a neighbour's brought forward to it (:func:`bring_forward`);
    their agreement and distinctiveness stay the sign match's, and the refinement polishes them with the rest."""
    moved, d, e = bring_forward(
        left, right, lev.disparity, lev.vertical, lev.checked,
        (lambda f: vguide.predict(f, 1)) if vguide is not None else None,
        reach=_FORWARD_REACH, jump=_FORWARD_JUMP, step=_FORWARD_STEP, offsets=_FORWARD_OFFSETS, window=_ZNCC_WINDOW,
        shift=_ZNCC_SHIFT, least=_ZNCC_LEAST, margin=_FORWARD_MARGIN,
    )
    return replace(lev, disparity=d, vertical=e) if moved.any() else lev


def _with_settled(lev: _Level, settled: Settled) -> _Level:
    """A level's matches with the backdrop's wherever it explains the pixel (consistent there)."""
    return _taken(lev, settled.on, settled.disparity, settled.vertical, settled.agreement, settled.distinctiveness)


def _taken(
    lev: _Level,
    where: NDArray[np.bool_],
    disparity: NDArray[np.float32],
    vertical: NDArray[np.float32],
    agreement: NDArray[np.float32],
    distinctiveness: NDArray[np.float32],
) -> _Level:
    """A level with other matches taken at ``where``: valid and left-right consistent there."""

    def take(new: NDArray[np.float32], old: NDArray[np.float32]) -> NDArray[np.float32]:
        return np.where(where, new, old).astype(np.float32)

    return replace(
        lev, disparity=take(disparity, lev.disparity), vertical=take(vertical, lev.vertical),
        agreement=take(agreement, lev.agreement), distinctiveness=take(distinctiveness, lev.distinctiveness),
        valid=lev.valid | where, consistent=None if lev.consistent is None else lev.consistent | where,
    )


def _propagate(
    right: NDArray[np.float32],
    lev: _Level,
    *,
    rounds: int,
    sigma: float,
    patch: int,
    band: int,
    near: int,
    kind: int,
    vertical: bool,
    min_agreement: float,
    min_distinctiveness: float,
    d_range: tuple[int, int],
    tolerance: float,
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int] | None = None,
) -> _Level:
    """A scale's match again on its right image warped by the match so far, grown over ``rounds``.

    A patch on a surface slanted in depth is sheared and stretched between the views, and sign
    correlation of square patches loses it (the bin's walls, seen at a grazing angle, shrink to half
    their width in one view). Warping the right image by a smooth disparity field (``right(u - g, v +
    g_e)``) undoes that distortion wherever the field follows the surface, so each pixel is matched
    again over ``±near`` px (a pixel matched so far) or ``±band`` px (one not yet matched) of *residual*
    disparity around the field; the disparity is the residual plus the field where the right pixel lands.

    The field is the consistent matches so far, their holes filled by :func:`fill_planes` — a plane
    fitted to the matches around a hole carries the surface's slope into it — then smoothed. Each round
    matches, on the right image warped by that field, the pixels not yet consistently matched and those
    under whose patch the warp moved by more than 0.1 px on average, so matches grow into a slanted
    surface from its matched edge, a band of pixels a round, and settle there as the warp follows the
    surface more closely. It stops after ``rounds`` rounds, or when a round changes fewer than 0.25 % of
    the pixels: matches some anew or moves their match by more than half a pixel.
    """
    assert lev.signs is not None
    h, w = right.shape
    disparity, vertical_out = lev.disparity, lev.vertical
    agreement, distinct = lev.agreement, lev.distinctiveness
    found = lev.valid  # the matches the warp follows: the first pass's, then each round's consistent ones
    n_done = 0  # consistent matches after the last round (none before the first)
    gd_prev = ge_prev = np.full((h, w), np.inf, np.float32)
    for _ in range(rounds):
        gd = _warp_field(disparity, found, planes=True)
        if backdrop is not None:  # a bin's wall is followed from the first round, not grown into
            gd = _not_behind(gd, backdrop)
        ge = _warp_field(vertical_out, found, planes=False) if vertical else np.zeros_like(gd)
        srw = laplacian_of_gaussian(warp_right(right, gd, ge), sigma) > 0
        # A pixel is matched again if unmatched, or if the warp moved under its patch: by more than
        # _WARP_CHANGE on average, each pixel's move counted up to _MOVE_CAP (a few pixels of a filled
        # hole jumping do not shift the correlation of the whole patch). Pixels matched so far search
        # ±near around the warp, the others (holes the warp was filled across, where a plane may be a
        # few pixels off) ±band.
        active, d_lo, d_n = round_bands(
            gd, ge, gd_prev, ge_prev, found, patch, (_WARP_CHANGE, _MOVE_CAP), near, band
        )
        gd_prev, ge_prev = gd, ge
        # The left-right check in the warped frame comes from the same sweep: the warped right pixel
        # matched back to the left image over ±2 px around the negated residual there (the residual
        # varies little over the few pixels between a left pixel and where it lands).
        r, agr, dst, interior, rb = residual_peaks(
            lev.signs, srw, d_lo, d_n, -band + 1, band - 1, kind, patch, _BACK_CANDIDATES
        )
        # Merged: the disparity is the residual plus the field where the right pixel lands; a match
        # asks for more agreement on the aligned patches than the first pass's; a round changed a pixel
        # if it matched it anew or moved its match by more than _SETTLED (the matches on a slanted wall
        # keep improving after nearly all of it is matched).
        before = n_done
        disparity, vertical_out, agreement, distinct, valid_now, consistent, found, n_done, changed = merge_round(
            r, agr, dst, interior, rb, gd, ge, active, found, disparity, vertical_out, agreement, distinct,
            (min_agreement + _WARPED_AGREEMENT, min_distinctiveness, *d_range, tolerance, _SETTLED),
        )
        if before and changed < _MIN_GAIN * h * w:
            break
    return _Level(
        np.where(valid_now, disparity, np.nan).astype(np.float32),
        np.where(valid_now, vertical_out, np.nan).astype(np.float32),
        agreement, distinct, valid_now, signs=lev.signs, consistent=consistent,
    )


def _warp_field(field: NDArray[np.float32], valid: NDArray[np.bool_], *, planes: bool) -> NDArray[np.float32]:
    """A smooth field through the valid entries, for a warp: made on the field halved (2 × 2 block means;
    a quarter of the pixels costs a quarter of the time), its holes filled by :func:`fill_planes` (or
    from the nearest entry on their row, as are holes too far from any entry for a plane), smoothed (a
    3 × 3 median, a Gaussian of 1 px there), and brought back to full resolution."""
    h, w = field.shape
    n = block_sums(valid)
    if valid.all() or not n.any():  # nothing to fill, or no valid entry left in the halved field
        return smooth_field(fill_nearest(np.nan_to_num(field), valid))
    mean = block_sums(np.where(valid, field, 0).astype(np.float32)) / np.maximum(n, 1)
    if planes:
        half = fill_planes(mean, n > 0, radius=_PLANE_RADIUS // 2, others="nearest")
    else:
        half = fill_nearest(mean, n > 0)
    # Half-resolution sample (i, j) sits at full-resolution (2 j + 0.5, 2 i + 0.5).
    return cv2.resize(smooth_field(half, median=3, sigma=1.0), (w, h), interpolation=cv2.INTER_LINEAR)


def _refine(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    lev: _Level,
    *,
    sigma: float,
    window: float,
    iterations: int,
    vertical: bool,
    left_gradients: bool = False,
) -> _Level:
    """Gradient (Lucas-Kanade) refinement of the sub-pixel match on the ∇²G values themselves.

    The sign match is first smoothed where it is smooth (a 5 × 5 median, then a Gaussian wherever that
    changes it by less than half a pixel, so discontinuities stay sharp): a warp by a noisy field
    scrambles the window and cannot be corrected by it. Each iteration warps the right ∇²G image by the
    current ``(d, e)`` and solves, per pixel, the Gaussian-weighted least squares for the correction.
    A match that moves by a pixel or more from the sign match in the first two iterations is dropped,
    unless the last iteration moves it by less than 0.1 px (it converged).

    With ``left_gradients`` the equations take the gradients of the *left* ∇²G image instead of the warped
    right one's (the inverse compositional form of Baker and Matthews, for a translation): their window
    sums are made once, and each iteration warps one image and sums two products, not three and five.
    ``match`` uses it given a ``background``, where the bin's pixels start from their settled match: on
    five bench piles and eight held-out ones bad-2 1.881 -> 1.867 and 1.860 -> 1.829 %, the median error
    0.063 -> 0.061 px on both. Without one it is worse on the bin's walls, which start from the rounds'
    matches (five piles 4.88 -> 5.18 %), so the forward form stays there.
    """
    lg = laplacian_of_gaussian(left, sigma)
    rg = laplacian_of_gaussian(right, sigma)
    src = lg if left_gradients else rg
    gx = cv2.Sobel(src, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
    gy = cv2.Sobel(src, cv2.CV_32F, 0, 1, ksize=1, scale=0.5) if vertical else gx
    h, w = left.shape
    uu = np.arange(w, dtype=np.float32)[None, :]
    vv = np.arange(h, dtype=np.float32)[:, None]

    def blur(a: NDArray[np.float32], s: float) -> NDArray[np.float32]:
        k = 2 * math.ceil(_WINDOW_CUT * s) + 1
        return cv2.GaussianBlur(a, (k, k), s, borderType=cv2.BORDER_REFLECT_101)

    d0 = fill_nearest(np.nan_to_num(lev.disparity), lev.valid)
    e0 = fill_nearest(np.nan_to_num(lev.vertical), lev.valid) if vertical else np.zeros_like(d0)

    def smooth(f: NDArray[np.float32]) -> NDArray[np.float32]:
        med = cv2.medianBlur(np.ascontiguousarray(f, dtype=np.float32), 5)
        g = blur(med, 3.0)
        return np.where(np.abs(g - med) < 0.5, g, med)

    d = smooth(d0)
    e = smooth(e0) if vertical else e0
    fixed = None
    if left_gradients:  # the normal matrix is the left image's own: its window sums are made once
        fixed = tuple(blur(p, window) for p in ((gx * gx, gy * gy, gx * gy) if vertical else (gx * gx,)))
    near = lev.valid
    for it in range(iterations):
        if it == _BASIN:
            near = near & (np.abs(d - d0) < 1.0) & (np.abs(e - e0) < 1.0)
        d_prev, e_prev = d, e
        mx, my = uu - d, vv + e
        rw = cv2.remap(rg, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT_101)
        if left_gradients:
            # L(x + Δ) ≈ L + ∇L·Δ against the warped right image, Δ = (δd, -δe): the forward form's
            # equations with the left gradients in place of the warped right image's.
            ax, ay = gx, gy
        else:
            ax = cv2.remap(gx, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
            ay = cv2.remap(gy, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101) if vertical else ax
        if vertical and fixed is not None:
            r = lg - rw
            d, e = lk_step(d, e, fixed[0], blur(ax * r, window), fixed[1], fixed[2], blur(ay * r, window))
        elif vertical:
            d, e = lk_step(d, e, *(blur(p, window) for p in lk_products(lg, rw, ax, ay)))
        else:
            r = lg - rw  # r ≈ -ax δd
            sxx = fixed[0] if fixed is not None else blur(ax * ax, window)
            sxr = blur(ax * r, window)
            dd = np.where(sxx > 1e-30, -sxr / np.maximum(sxx, 1e-30), 0.0)
            d = d + np.clip(dd, -0.5, 0.5)
    if iterations <= _BASIN:
        near = near & (np.abs(d - d0) < 1.0) & (np.abs(e - e0) < 1.0)
    # A match the first iterations move by a pixel or more from the sign match is dropped unless the
    # refinement converged there. Keeping the sign match instead gives more matches but wrong ones (on
    # the five bench piles 1.8 % more of the pixels get a disparity, 29 % of those off by more than 2 px,
    # the map's other estimates 3 %: an elevation map for collision checks is better off not knowing).
    # The converged ones are nearly as good as the rest (same piles: 0.3–0.8 % of the pixels, 3–6 % of
    # them off by more than 2 px), and with the two further iterations the piles' maps have both fewer
    # holes (4.8 -> 4.0 % of the pixels) and fewer wrong matches (2.9 -> 2.7 %) than after two.
    converged = (np.abs(d - d_prev) < _CONVERGED) & (np.abs(e - e_prev) < _CONVERGED)
    valid = near | (lev.valid & converged)
    e_out = e if vertical else np.nan_to_num(lev.vertical)
    return _Level(
        np.where(valid, d, np.nan).astype(np.float32), np.where(valid, e_out, np.nan).astype(np.float32),
        lev.agreement, lev.distinctiveness, valid, lev.signs, lev.consistent,
    )


def _band(
    guide: NDArray[np.float32], band: int, patch: int, lo_all: int, hi_all: int
) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """First candidate and count of each pixel's disparity band around the guide.

    The band spans the guide's range over half the patch (a discontinuity inside the patch keeps both
    sides' disparities as candidates), widened by ``band``, and is at most ``2 band + 1 + patch // 2``
    wide (centred on the pixel's own guide where the range is wider).
    """
    kernel = np.ones((patch // 2 + 1, patch // 2 + 1), np.uint8)
    g = np.ascontiguousarray(guide, dtype=np.float32)
    lo = np.floor(cv2.erode(g, kernel)) - band
    hi = np.ceil(cv2.dilate(g, kernel)) + band
    cap = 2 * band + 1 + patch // 2
    wide = hi - lo + 1 > cap
    own = np.rint(g)
    lo = np.where(wide, own - cap // 2, lo)
    hi = np.where(wide, own + cap // 2, hi)
    lo = np.clip(lo, lo_all, hi_all)
    hi = np.clip(hi, lo_all, hi_all)
    return lo.astype(np.int32), np.maximum(hi - lo + 1, 1).astype(np.int32)


def _speckles(disparity: NDArray[np.float32], valid: NDArray[np.bool_], size: int) -> NDArray[np.bool_]:
    """Valid pixels in 4-connected islands (steps of at most 1 px) of fewer than ``size`` pixels."""
    fixed = speckle_codes(disparity, valid)
    cv2.filterSpeckles(fixed, NO_CODE, size, 16)
    return valid & (fixed == NO_CODE)


def _grid(
    disparity: NDArray[np.float32], quality: NDArray[np.float32], valid: NDArray[np.bool_],
    grid_shape: tuple[int, int],
) -> dict:
    """The paper-style output: mean disparity and mean quality of the valid pixels of each cell."""
    h, w = disparity.shape
    nx, ny = (int(x) for x in grid_shape)
    nx, ny = max(1, min(nx, w)), max(1, min(ny, h))
    ue, ve = np.linspace(0, w, nx + 1), np.linspace(0, h, ny + 1)
    n, sd, sq = cell_sums(disparity, quality, valid, nx, ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        gd = np.where(n > 0, sd / n, np.nan).astype(np.float32)
        gq = np.where(n > 0, sq / n, 0.0).astype(np.float32)
    return {
        "u": (0.5 * (ue[:-1] + ue[1:]) - 0.5).astype(np.float32),
        "v": (0.5 * (ve[:-1] + ve[1:]) - 0.5).astype(np.float32),
        "disparity": gd, "quality": gq,
    }


@dataclass(frozen=True)
class _Backdrop:
    """The disparity nothing lies behind (a calibrated bin), brought to each scale."""

    disparity: NDArray[np.float32]  # full resolution, NaN where unknown

    def at(self, shape: tuple[int, int], factor: int) -> tuple[NDArray[np.float32], NDArray[np.bool_], int]:
        """In the pixels of a level reduced by ``factor`` to ``shape``: values, where known, the factor."""
        size = (shape[1], shape[0])
        known = np.isfinite(self.disparity)
        d = cv2.resize(np.where(known, self.disparity, 0).astype(np.float32), size, interpolation=cv2.INTER_AREA)
        # Known only where the whole block is: a block across the bin's edge has no single disparity.
        seen = cv2.resize(known.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.99
        return (d / factor).astype(np.float32), seen, factor


def _not_behind(
    field: NDArray[np.float32], backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int]
) -> NDArray[np.float32]:
    """The field raised to the backdrop's disparity where it lies behind it by more than a pixel of its scale.

    Only raised, never taken where the field has no match: a backdrop below the scene (a bin's floor under
    the parts) would otherwise replace the fills of the parts' holes (on the five bench piles taking the
    backdrop in every hole gave bad-2 3.61 % against 3.78, but on a wall 6 px above its backdrop it lost
    two thirds of the wall).
    """
    d, seen, factor = backdrop
    return np.where(seen & (field < d - 1.0 / factor), d, field).astype(np.float32)


def _backdrop(background: ArrayLike, shape: tuple[int, int]) -> _Backdrop:
    b = np.asarray(background, dtype=np.float32)
    if b.shape != tuple(shape):
        msg = f"background disparity is {b.shape}, the pair is {tuple(shape)}; give one value per left pixel"
        raise InputError(msg)
    if np.isinf(b).any():
        msg = "background disparity has infinite entries; give NaN where it is unknown"
        raise InputError(msg)
    return _Backdrop(b)


@dataclass(frozen=True)
class _VerticalGuide:
    """Vertical offset predicted by a height table from full-resolution disparity and position."""

    table: HeightTable

    def predict(self, disparity: NDArray, factor: int) -> NDArray[np.float32]:
        """Full-resolution vertical offset at each pixel of a level reduced by ``factor``."""
        h, w = disparity.shape
        u = (np.arange(w, dtype=np.float64) + 0.5) * factor - 0.5  # a row and a column: a grid
        v = (np.arange(h, dtype=np.float64)[:, None] + 0.5) * factor - 0.5
        return self.table.vertical(disparity, u, v).astype(np.float32)


def _vertical_guide(table: HeightTable, shape: tuple[int, int]) -> _VerticalGuide:
    if tuple(table.image_shape) != tuple(shape):
        msg = f"height table was calibrated on {tuple(table.image_shape)} images, the pair is {shape}"
        raise InputError(msg)
    return _VerticalGuide(table)


@dataclass(frozen=True)
class SemiGlobal:
    """The thresholds of the semi-global matcher (``match(..., method='semiglobal')``).

    Attributes
    ----------
    sigma : float
        σ of the ∇²G operator whose signs make the descriptors, pixels of each scale.
    p1, p2 : int
        Penalties of a 1 px disparity change and of a larger one along a path, in descriptor bits (of 63).
    tau : float
        The change of the left image between neighbours, in grey levels of 255 over the pair's range, that
        halves ``p2`` (depth changes where intensity does).
    coarse_range : int
        The coarsest scale is the first, halving from full resolution, whose disparity range is at most
        this many pixels (or a quarter of full resolution); it searches its whole range.
    band : int
        Each finer scale searches the coarser answer's range over a 3 × 3 neighbourhood, doubled, widened
        by ``band`` pixels each way...
    candidates : int
        ...in a band of this many disparities (centred on the pixel's own guide where that range is wider).
    warp_sigma : float
        σ of the Gaussian that smooths the coarser answer into the field each finer scale's right image is
        warped by, pixels of that scale.
    uniqueness : float
        A winner is kept where every candidate more than 1 px from it costs at least ``1 + uniqueness``
        times as much.
    refine_sigma : float
        σ of the ∇²G images of the final gradient refinement, full-resolution pixels.
    settle : bool
        Given a ``background``, first settle the pixels it explains on it, as ``method='rounds'`` does.
    """

    sigma: float = 1.2
    p1: int = 12
    p2: int = 128
    tau: float = 16.0
    coarse_range: int = 40
    band: int = 2
    candidates: int = 8
    warp_sigma: float = 2.0
    uniqueness: float = 0.02
    refine_sigma: float = 2.0
    settle: bool = True
    fall_back: bool = True


def _semiglobal(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    dmin: int,
    dmax: int,
    *,
    vertical_range: int,
    refine: int,
    lr_tolerance: float,
    vguide: _VerticalGuide | None,
    backdrop: _Backdrop | None,
    settings: SemiGlobal,
) -> _Level | None:
    """Coarse-guides-fine semi-global matching of ∇²G sign descriptors (see ``match``'s Notes).

    The coarsest scale searches its whole range on the right image as it is. Each finer one warps the
    right ∇²G image once by a smooth field through the coarser answer, ``right(u - g(u), v + e(u))``, and
    searches a narrow band of whole residual disparities ``r`` in the warped image: a left pixel ``u``
    matched to warped pixel ``u - r`` lies at disparity ``r + g(u - r)``, exactly, and a surface slanted
    in depth is no longer sheared under the descriptor's window. The aggregation runs over the residuals,
    which a smooth surface keeps nearly constant.
    """
    from binpick.prism.aggregation import aggregate, right_winners, winners
    from binpick.prism.cost import DESCRIPTOR_BITS, band_costs, sign_descriptors

    s = settings
    h, w = left.shape
    lo_i = min(float(left.min()), float(right.min()))
    grey = 255.0 / max(max(float(left.max()), float(right.max())) - lo_i, 1e-12)
    factor = 1
    while factor < 4 and (dmax - dmin) / factor > s.coarse_range and min(h, w) // (2 * factor) >= 32:
        factor *= 2
    guide: NDArray[np.float32] | None = None
    lev: _Level | None = None
    while factor >= 1:
        lf, rf = _reduce(left, factor), _reduce(right, factor)
        hl, wl = lf.shape
        uu = np.arange(wl, dtype=np.float32)[None, :]
        vv = np.arange(hl, dtype=np.float32)[:, None]
        lo_all, hi_all = math.floor(dmin / factor), math.ceil(dmax / factor)
        dl = sign_descriptors(laplacian_of_gaussian(lf, s.sigma) > 0)
        rlog = laplacian_of_gaussian(rf, s.sigma)
        if guide is None:  # the coarsest scale: the whole range, on the right image as it is
            n = hi_all - lo_all + 1
            field = np.zeros((hl, wl), np.float32)
            lo = np.full((hl, wl), lo_all, np.int32)
            center = np.full((hl, wl), 0.5 * (dmin + dmax), np.float32)
            seen = np.ones((hl, wl), bool)
        else:  # a finer one: the right image warped by the coarser answer, a band of residuals around it
            g = _resize(guide, (hl, wl)) * 2.0  # the coarser scale's disparities, in this scale's pixels
            if backdrop is not None:  # nothing lies behind the backdrop: the guide raised to it
                bd, known, _ = backdrop.at((hl, wl), factor)
                g = np.where(known & (g < bd), bd, g).astype(np.float32)
            n = min(s.candidates, hi_all - lo_all + 1)
            field = cv2.GaussianBlur(g, (0, 0), s.warp_sigma) if s.warp_sigma > 0 else g
            lo = _residual_band(g, field, s.band, n, lo_all, hi_all)
            center = field * factor
        if backdrop is not None:  # nothing lies behind the backdrop: no band starts more than 1 px behind it
            bd, known, _ = backdrop.at((hl, wl), factor)
            lo = np.where(known, np.maximum(lo, np.floor(bd - 1.0 - field)), lo)
            lo = np.clip(lo, np.floor(lo_all - field), np.ceil(hi_all - field) - n + 1).astype(np.int32)
        if vguide is not None:
            vfield = (vguide.predict(center, factor) / factor).astype(np.float32)
        else:
            vfield = np.zeros((hl, wl), np.float32)
        if guide is None:
            dr = sign_descriptors(rlog > 0)
            offsets = np.rint(vfield).astype(np.int32)
        else:
            mx, my = uu - field, vv + vfield
            seen = (mx >= 0) & (mx <= wl - 1) & (my >= 0) & (my <= hl - 1)
            dr = sign_descriptors(cv2.remap(rlog, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) > 0)
            offsets = np.zeros((hl, wl), np.int32)
        # with a vertical table its prediction is taken as it is past the coarsest scale: no search around it
        vr = vertical_range if guide is None or vguide is None else 0
        cost = band_costs(dl, dr, lo, n, offsets, vr, seen)
        total = aggregate(cost, lo, (lf - lo_i) * grey, s.p1, s.p2, s.tau)
        j, off, best, second = winners(total, lo)
        back = right_winners(total, lo.astype(np.float32))
        xr = uu.astype(np.int64) - j
        inside = (xr >= 0) & (xr < wl)
        dback = np.take_along_axis(back, np.clip(xr, 0, wl - 1), 1)
        consistent = inside & (np.abs(dback - j) <= max(1.0, lr_tolerance))
        valid = consistent & (second >= (1.0 + s.uniqueness) * best)
        raw = np.take_along_axis(cost, (j - lo)[..., None], 2)[..., 0]
        agreement = (1.0 - raw.astype(np.float32) / DESCRIPTOR_BITS).astype(np.float32)
        distinct = ((second - best) / np.maximum(best, 1)).astype(np.float32)
        r = (j + off).astype(np.float32)  # the residual; the disparity adds the field where it lands
        at = uu - r
        if guide is None:
            d = r
        else:
            d = r + cv2.remap(field, at, np.broadcast_to(vv, at.shape).astype(np.float32), cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)
        if factor > 1:
            filled = fill_background(np.where(valid, d, np.nan).astype(np.float32), valid) if valid.any() else None
            guide = filled if filled is not None else np.full((hl, wl), 0.5 * (lo_all + hi_all), np.float32)
            factor //= 2
            continue
        lev = _Level(
            np.where(valid, d, np.nan).astype(np.float32), np.where(valid, vfield, np.nan).astype(np.float32),
            agreement, distinct, valid, consistent=consistent,
        )
        break
    if lev is None:
        return None
    if backdrop is not None and s.settle:
        # the pixels the backdrop explains settled on it as the rounds settle them: a patch's sign
        # correlation on the right image warped by the backdrop
        sigma = sigma_of_width(8.0)
        level_backdrop = backdrop.at((h, w), 1)
        settled = _settled(laplacian_of_gaussian(left, sigma) > 0, right, level_backdrop, vguide, sigma=sigma,
                           patch=16, kind=EQUIANGULAR, limits=(0.6, 0.02, math.floor(dmin), math.ceil(dmax),
                                                               lr_tolerance))
        lev = _with_settled(lev, settled)
        if s.fall_back:
            lev = _fallen_back(left, right, lev, settled, level_backdrop)
    if not lev.valid.any():
        return None
    if refine > 0:  # polished where the refinement stays near the match; the match kept where it does not
        polished = _refine(left, right, lev, sigma=s.refine_sigma, window=s.refine_sigma * 1.5,
                           iterations=refine, vertical=vertical_range > 0 or vguide is not None,
                           left_gradients=backdrop is not None)
        near = polished.valid & (np.abs(polished.disparity - lev.disparity) < 0.5)
        lev = replace(
            lev, disparity=np.where(near, polished.disparity, lev.disparity).astype(np.float32),
            vertical=np.where(near, polished.vertical, lev.vertical).astype(np.float32),
        )
    return lev


def _residual_band(
    guide: NDArray[np.float32], field: NDArray[np.float32], band: int, n: int, lo_all: int, hi_all: int
) -> NDArray[np.int32]:
    """The first residual disparity of each pixel's ``n`` candidates in the right image warped by ``field``:
    the guide's range over 3 × 3 pixels (both sides of an edge), widened by ``band`` and centred in the
    ``n``, or ``n`` centred on the pixel's own guide where that range is wider; kept inside ``lo_all ..
    hi_all``."""
    kernel = np.ones((3, 3), np.uint8)
    g = np.ascontiguousarray(guide, dtype=np.float32)
    lo = np.floor(cv2.erode(g, kernel) - field) - band
    span = np.ceil(cv2.dilate(g, kernel) - field) + band - lo + 1
    first = np.where(span > n, np.rint(g - field) - n // 2, lo - (n - span) // 2)
    first = np.clip(first, np.floor(lo_all - field), np.ceil(hi_all - field) - n + 1)
    return first.astype(np.int32)

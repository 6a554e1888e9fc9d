"""``match(..., method='rounds')``: patch sign correlation grown into slanted surfaces by rounds of warped matches.

:func:`match_rounds` runs the scales coarse to fine (:func:`binpick.prism.correlation.band_peaks` within
the band each coarser answer guides a pixel to), then matches the finest scale again on the right image
warped by the smoothed answer, over ±12 px of residual, in rounds whose holes are filled from planes
fitted around them (:func:`binpick.prism.fields.fill_planes`); the pixels still without a match are
searched over the whole range, and a backdrop's pixels are settled first
(:mod:`binpick.prism.backdrop`). :func:`binpick.prism.match` describes the options.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.prism.backdrop import (
    ON_BACKDROP,
    Backdrop,
    brought_forward,
    fallen_back,
    not_behind,
    settled_by_backdrop,
    with_settled,
)
from binpick.prism.correlation import (
    BACK_CANDIDATES,
    EQUIANGULAR,
    PARABOLA,
    SETTLED,
    WARPED_AGREEMENT,
    Subpixel,
    band_peaks,
    merge_round,
    residual_peaks,
    round_bands,
)
from binpick.prism.fields import block_sums, fill_nearest, fill_planes, resize_field, smooth_field, warp_right
from binpick.prism.filters import laplacian_of_gaussian, pack_signs, reduce_image, sigma_of_width
from binpick.prism.heights import VerticalGuide
from binpick.prism.maps import Level, taken
from binpick.prism.refinement import refine_level

__all__ = [
    "ROUND_DEFAULTS", "match_rounds",
]

_PLANE_RADIUS = 20  # px: the window of the plane fits that fill a warp's holes


_WARP_CHANGE = 0.1  # px: a warp that moved less on average under a pixel's patch leaves its match as it was


_MOVE_CAP = 4.0  # px: a pixel's move counts up to this much in that average


_MIN_GAIN = 2.5e-3  # fraction of the pixels: a round of propagation that changes fewer is the last


# px: half width of the residual disparities searched on the warped pair where there was no match yet
# (pixels matched so far search band + 2): a plane carried into a hole is off by several pixels a few
# patches in.
_RESIDUAL_BAND = 12


_GUIDE_BAND = 16  # px of the middle scale (twice as many at full resolution): the same on its rounds


# The rounds' defaults without a background and with one: with the bin known, the pixels it explains are
# settled before the rounds (see Notes), which are left the parts (docs/experiments/stereo_settle.py).
ROUND_DEFAULTS = {False: (5, 8), True: (2, 0)}


def match_rounds(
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
    vguide: VerticalGuide | None,
    backdrop: Backdrop | None = None,
    hole_search: bool = True,
    bring_forward: bool = True,
) -> Level | None:
    """Coarse-guides-fine over all scales; the finest level's result, in full-resolution pixels."""
    guide_d: NDArray[np.float32] | None = None
    guide_e: NDArray[np.float32] | None = None
    prev_factor = 1
    result: Level | None = None
    kind = EQUIANGULAR if subpixel == "equiangular" else PARABOLA
    round_options = dict(
        patch=patch, band=max(band + 2, _RESIDUAL_BAND), near=band + 2, kind=kind,
        vertical=vertical_range > 0 or vguide is not None, min_agreement=min_agreement,
        min_distinctiveness=min_distinctiveness, tolerance=lr_tolerance,
    )
    for k, (width, factor) in enumerate(zip(widths, factors, strict=True)):
        lw, rw = reduce_image(left, factor), reduce_image(right, factor)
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
            gd = resize_field(guide_d, shape) * ratio
            ge = resize_field(guide_e, shape) * ratio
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
            settled = settled_by_backdrop(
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
        lev = Level(np.where(ok, d, np.nan), np.where(ok, e, np.nan), agreement, distinct, ok)
        if settled is not None:
            lev = with_settled(lev, settled)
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
            lev = Level(
                np.where(ok, grown.disparity, np.nan), np.where(ok, grown.vertical, np.nan), grown.agreement,
                grown.distinctiveness, ok,
            )
        if factor != factors[-1]:
            guide_d = fill_nearest(np.nan_to_num(lev.disparity), lev.valid)
            guide_e = fill_nearest(np.nan_to_num(lev.vertical), lev.valid)
            if level_backdrop is not None:
                guide_d = not_behind(guide_d, level_backdrop)
        prev_factor = factor
        result = lev
    assert result is not None
    # The finest scale is matched at full resolution (its reduction factor is 1).
    result = _propagate(
        right, replace(result, signs=sl), rounds=rounds, sigma=sigma, d_range=(lo_all + 1, hi_all - 1),
        backdrop=level_backdrop, **round_options,
    )
    if settled is not None:
        result = with_settled(result, settled)
        assert level_backdrop is not None
        result = fallen_back(left, right, result, settled, level_backdrop)
    if hole_search and len(widths) > 1:
        result = _searched_holes(
            result, dl, dr, (lo_all, hi_all), vguide, 0.5 * (dmin + dmax), 0 if vguide is not None else ev,
            backdrop=level_backdrop, min_agreement=min_agreement,
            min_distinctiveness=min_distinctiveness, kind=kind, tolerance=lr_tolerance,
        )
    if bring_forward:
        result = brought_forward(left, right, result, vguide)
    if refine > 0:
        result = refine_level(
            left, right, result, sigma=sigma_of_width(widths[-1]) / 2.0, window=3.0 * patch / 16.0,
            iterations=refine, vertical=vertical_range > 0 and vguide is None, left_gradients=backdrop is not None,
        )
    return result


def _searched_holes(
    lev: Level,
    dl: NDArray[np.uint64],
    dr: NDArray[np.uint64],
    d_all: tuple[int, int],
    vguide: VerticalGuide | None,
    d_mid: float,
    ev: int,
    *,
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int] | None,
    min_agreement: float,
    min_distinctiveness: float,
    kind: int,
    tolerance: float,
) -> Level:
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
        first = np.where(seen, np.clip(np.floor(bd0 - ON_BACKDROP) - 1, lo_all, hi_all), lo_all).astype(np.int32)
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
    return taken(lev, hok & agree, hd, he, ha, hs)


def _propagate(
    right: NDArray[np.float32],
    lev: Level,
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
) -> Level:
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
            gd = not_behind(gd, backdrop)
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
            lev.signs, srw, d_lo, d_n, -band + 1, band - 1, kind, patch, BACK_CANDIDATES
        )
        # Merged: the disparity is the residual plus the field where the right pixel lands; a match
        # asks for more agreement on the aligned patches than the first pass's; a round changed a pixel
        # if it matched it anew or moved its match by more than SETTLED (the matches on a slanted wall
        # keep improving after nearly all of it is matched).
        before = n_done
        disparity, vertical_out, agreement, distinct, valid_now, consistent, found, n_done, changed = merge_round(
            r, agr, dst, interior, rb, gd, ge, active, found, disparity, vertical_out, agreement, distinct,
            (min_agreement + WARPED_AGREEMENT, min_distinctiveness, *d_range, tolerance, SETTLED),
        )
        if before and changed < _MIN_GAIN * h * w:
            break
    return Level(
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

"""PRISM matching: binary correlation of ∇²G signs at three scales, coarse guiding fine.

Ikeuchi et al. 1986, sec. 2.2 (after Nishihara 1984): the left and right images are convolved with
∇²G; the sign of the result is matched by binary correlation of patches; three operator sizes are used,
the coarse scale guiding the finer ones; each match carries a quality measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from binpick._validate import as_image
from binpick.errors import InputError
from binpick.prism._kernels import correlate
from binpick.prism.filters import laplacian_of_gaussian, pack_signs, sigma_of_width
from binpick.prism.maps import DisparityMap

if TYPE_CHECKING:
    from binpick.prism.heights import HeightTable

__all__ = ["match"]

Subpixel = Literal["parabola", "equiangular"]


@dataclass(frozen=True)
class _Level:
    """One scale's result, in that level's pixels."""

    disparity: NDArray[np.float32]  # sub-pixel, NaN where invalid
    vertical: NDArray[np.float32]
    agreement: NDArray[np.float32]  # peak agreement fraction, 0.5 = chance
    distinctiveness: NDArray[np.float32]
    valid: NDArray[np.bool_]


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
    refine: int = 2,
    left_right_check: bool = True,
    left_right_tolerance: float = 1.0,
    heights: HeightTable | None = None,
    grid_shape: tuple[int, int] = (36, 26),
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
        Least fraction of agreeing signs at the peak (0.5 is chance) for a valid match.
    min_distinctiveness : float
        Least margin of the peak's agreement over the best other peak.
    subpixel : {'equiangular', 'parabola'}
        Fit through the agreement at the peak and its two neighbours (see Notes).
    refine : int
        Iterations of gradient refinement of the sub-pixel match on the finest ∇²G images (0: signs only).
    left_right_check : bool
        Also match right to left and keep only matches that agree within ``left_right_tolerance`` px.
    left_right_tolerance : float
        Pixels.
    heights : HeightTable, optional
        Calibration tables; their vertical-disparity table predicts the vertical offset at each pixel
        from the disparity, and only ``vertical_range`` pixels around the prediction are searched.
    grid_shape : (int, int)
        Cells ``(nx, ny)`` of the coarse grid output, the paper's 36 × 26 by default.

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
        disparity range; a negative vertical range; bad scale widths.

    Notes
    -----
    Departures from the paper, which produced a 36 × 26 grid with a single module that estimated the
    distance to the nearby correlation peak: binpick correlates every pixel (dense) over a band of
    disparities, by XOR and popcount of packed sign bits, and locates the peak to a fraction of a pixel.
    Near its peak the sign agreement of ∇²G-filtered texture falls off linearly, not quadratically
    (agreement is ``1/2 + arcsin(ρ)/π`` of the filtered images' correlation ``ρ``), so the default
    sub-pixel fit is the equiangular (V-shaped) one; ``'parabola'`` is kept for comparison.
    """
    lf = as_image(left, name="left")
    rf = as_image(right, name="right")
    if lf.shape != rf.shape:
        msg = f"left and right images differ in size: {lf.shape} and {rf.shape}; give a pair of equal size"
        raise InputError(msg)
    h, w = lf.shape
    if min(h, w) < 16:
        msg = f"images of {lf.shape} are too small to match; give at least 16 × 16 pixels"
        raise InputError(msg)
    _check_options(min_disparity, max_disparity, vertical_range, widths, w, band, subpixel)
    dmin, dmax = int(min_disparity), int(max_disparity)
    widths = tuple(float(x) for x in widths)
    factors = [max(1, round(x / widths[-1])) for x in widths]

    if _textureless(lf) or _textureless(rf):
        which = "left" if _textureless(lf) else "right"
        return _all_invalid(
            (h, w),
            f"textureless pair: the {which} image has no contrast at the ∇²G scales; "
            "project a random texture onto the scene",
            grid_shape,
        )

    opts = dict(
        widths=widths, factors=factors, patch=patch, band=band, vertical_range=int(vertical_range),
        min_agreement=min_agreement, min_distinctiveness=min_distinctiveness, subpixel=subpixel,
        refine=int(refine),
    )
    vguide = _vertical_guide(heights, (h, w)) if heights is not None else None
    lv = _match_levels(lf, rf, dmin, dmax, vguide=vguide, **opts)
    if lv is None:
        return _all_invalid((h, w), "no scale found a distinct correlation peak (no usable texture?)", grid_shape)
    valid = lv.valid.copy()
    if left_right_check:
        rguide = None
        if vguide is not None:
            rguide = _mirrored_guide(vguide, w)
        rv = _match_levels(rf[:, ::-1], lf[:, ::-1], dmin, dmax, vguide=rguide, **opts)
        if rv is None:
            valid[:] = False
        else:
            valid &= _consistent(lv, rv.disparity[:, ::-1], left_right_tolerance)
    disparity = np.where(valid, lv.disparity, np.nan).astype(np.float32)
    vertical = np.where(valid, lv.vertical, np.nan).astype(np.float32)
    quality = np.where(valid, np.clip(2.0 * lv.agreement - 1.0, 0.0, 1.0), 0.0).astype(np.float32)
    distinct = np.where(valid, lv.distinctiveness, np.nan).astype(np.float32)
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
    scale = max(1.0, float(np.abs(image).max()))
    return float(image.max() - image.min()) <= 1e-5 * scale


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


def _fill(field: NDArray[np.float32], valid: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Invalid entries take the value of the nearest valid one."""
    if valid.all():
        return field
    idx = ndimage.distance_transform_edt(~valid, return_distances=False, return_indices=True)
    return field[idx[0], idx[1]]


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
    vguide: _VerticalGuide | None,
) -> _Level | None:
    """Coarse-guides-fine over all scales; the finest level's result, in full-resolution pixels."""
    guide_d: NDArray[np.float32] | None = None
    guide_e: NDArray[np.float32] | None = None
    prev_factor = 1
    result: _Level | None = None
    for width, factor in zip(widths, factors, strict=True):
        lw, rw = _reduce(left, factor), _reduce(right, factor)
        sigma = math.sqrt(max(sigma_of_width(width) ** 2 - (factor**2 - 1) / 12.0, 0.25)) / factor
        dl = pack_signs(laplacian_of_gaussian(lw, sigma) > 0, patch=patch)
        dr = pack_signs(laplacian_of_gaussian(rw, sigma) > 0, patch=patch)
        shape = lw.shape
        lo_all, hi_all = math.floor(dmin / factor) - 1, math.ceil(dmax / factor) + 1
        ev = math.ceil(vertical_range / factor)
        if guide_d is None:
            d_lo = np.full(shape, lo_all, dtype=np.int32)
            n_d = hi_all - lo_all + 1
            e_c = np.zeros(shape, np.float32)
            if vguide is not None:
                e_c = vguide.predict(np.full(shape, 0.5 * (dmin + dmax)), factor) / factor
            e_lo = (np.rint(e_c) - ev).astype(np.int32)
            n_e = 2 * ev + 1
        else:
            ratio = prev_factor / factor
            gd = _resize(guide_d, shape) * ratio
            ge = _resize(guide_e, shape) * ratio
            d_lo, n_d = _band(gd, band, patch, lo_all, hi_all)
            if vguide is not None:
                ge = vguide.predict(gd * factor, factor) / factor
                e_lo = (np.rint(ge) - ev).astype(np.int32)
                n_e = 2 * ev + 1
            elif vertical_range > 0:
                e_lo = (np.clip(np.rint(ge), -ev, ev) - 1).astype(np.int32)
                n_e = 3
            else:
                e_lo, n_e = np.zeros(shape, np.int32), 1
        counts = correlate(dl, dr, d_lo, n_d, e_lo, n_e)
        lev = _peaks(
            counts, d_lo, e_lo, 64 * dl.shape[2], subpixel,
            lo_all + 1, hi_all - 1, min_agreement, min_distinctiveness,
        )
        if not lev.valid.any():
            return None
        guide_d = _fill(np.nan_to_num(lev.disparity), lev.valid)
        guide_e = _fill(np.nan_to_num(lev.vertical), lev.valid)
        prev_factor = factor
        result = lev
    assert result is not None
    if prev_factor != 1:
        result = _upsample_level(result, left.shape, prev_factor)
    if refine > 0:
        result = _refine(
            left, right, result, sigma=sigma_of_width(widths[-1]) / 2.0, window=3.0 * patch / 16.0,
            iterations=refine, vertical=vertical_range > 0 or vguide is not None,
        )
    return result


def _refine(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    lev: _Level,
    *,
    sigma: float,
    window: float,
    iterations: int,
    vertical: bool,
) -> _Level:
    """Gradient (Lucas-Kanade) refinement of the sub-pixel match on the ∇²G values themselves.

    The sign match is first smoothed where it is smooth (a 5 × 5 median, then a Gaussian wherever that
    changes it by less than half a pixel, so discontinuities stay sharp): a warp by a noisy field
    scrambles the window and cannot be corrected by it. Each iteration warps the right ∇²G image by the
    current ``(d, e)`` and solves, per pixel, the Gaussian-weighted least squares for the correction.
    Matches that move by a pixel or more from the sign match are dropped.
    """
    lg = laplacian_of_gaussian(left, sigma)
    rg = laplacian_of_gaussian(right, sigma)
    gx = cv2.Sobel(rg, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
    gy = cv2.Sobel(rg, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)
    h, w = left.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    blur = lambda a, s: cv2.GaussianBlur(a, (0, 0), s, borderType=cv2.BORDER_REFLECT_101)  # noqa: E731
    d0 = _fill(np.nan_to_num(lev.disparity), lev.valid)
    e0 = _fill(np.nan_to_num(lev.vertical), lev.valid) if vertical else np.zeros_like(d0)

    def smooth(f: NDArray[np.float32]) -> NDArray[np.float32]:
        med = cv2.medianBlur(np.ascontiguousarray(f, dtype=np.float32), 5)
        g = blur(med, 3.0)
        return np.where(np.abs(g - med) < 0.5, g, med)

    d = smooth(d0)
    e = smooth(e0) if vertical else e0
    for _ in range(iterations):
        mx, my = uu - d, vv + e
        rw = cv2.remap(rg, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT_101)
        ax = cv2.remap(gx, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        r = lg - rw  # r ≈ -ax δd + ay δe
        sxx, sxr = blur(ax * ax, window), blur(ax * r, window)
        if vertical:
            ay = cv2.remap(gy, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
            syy, sxy, syr = blur(ay * ay, window), blur(ax * ay, window), blur(ay * r, window)
            det = sxx * syy - sxy * sxy
            ok = det > 1e-6 * (sxx * syy) + 1e-30
            det = np.where(ok, det, 1.0)
            # [sxx, -sxy; -sxy, syy] [δd, δe] = [-sxr, syr]
            dd = np.where(ok, (-sxr * syy + sxy * syr) / det, 0.0)
            de = np.where(ok, (sxx * syr - sxy * sxr) / det, 0.0)
            e = e + np.clip(de, -0.5, 0.5)
        else:
            dd = np.where(sxx > 1e-30, -sxr / np.maximum(sxx, 1e-30), 0.0)
        d = d + np.clip(dd, -0.5, 0.5)
    valid = lev.valid & (np.abs(d - d0) < 1.0) & (np.abs(e - e0) < 1.0)
    return _Level(
        np.where(valid, d, np.nan).astype(np.float32),
        np.where(valid, e if vertical else lev.vertical, np.nan).astype(np.float32),
        lev.agreement, lev.distinctiveness, valid,
    )


def _upsample_level(lev: _Level, shape: tuple[int, int], factor: int) -> _Level:
    valid = _resize(lev.valid.astype(np.float32), shape) > 0.5
    return _Level(
        _resize(np.nan_to_num(lev.disparity), shape) * factor,
        _resize(np.nan_to_num(lev.vertical), shape) * factor,
        _resize(lev.agreement, shape), _resize(np.nan_to_num(lev.distinctiveness), shape), valid,
    )


def _band(
    guide: NDArray[np.float32], band: int, patch: int, lo_all: int, hi_all: int
) -> tuple[NDArray[np.int32], int]:
    """First candidate and count of the disparity band around the guide.

    The band spans the guide's range over the patch (a discontinuity inside the patch keeps both
    sides' disparities as candidates), widened by ``band``, and is at most ``2 band + 1 + 2 patch // 4``.
    """
    lo = np.floor(ndimage.minimum_filter(guide, size=patch // 2 + 1)) - band
    hi = np.ceil(ndimage.maximum_filter(guide, size=patch // 2 + 1)) + band
    cap = 2 * band + 1 + 2 * (patch // 4)
    width = hi - lo + 1
    n_d = int(min(cap, max(2 * band + 1, width.max())))
    own = np.rint(guide) - n_d // 2
    lo = np.where(width > n_d, own, lo)
    lo = np.clip(lo, lo_all, max(lo_all, hi_all - n_d + 1))
    return lo.astype(np.int32), n_d


def _peaks(
    counts: NDArray[np.int16],
    d_lo: NDArray[np.int32],
    e_lo: NDArray[np.int32],
    nbits: int,
    subpixel: Subpixel,
    d_first: int,
    d_last: int,
    min_agreement: float,
    min_distinctiveness: float,
) -> _Level:
    """Correlation peak, sub-pixel position, agreement and distinctiveness of every pixel."""
    h, w, n_e, n_d = counts.shape
    c = counts.astype(np.float32)
    c[counts < 0] = -np.inf
    flat = c.reshape(h, w, n_e * n_d)
    k = flat.argmax(axis=2)
    j, i = np.divmod(k, n_d)
    vv, uu = np.mgrid[0:h, 0:w]
    best = flat[vv, uu, k]
    cm = np.where(i > 0, c[vv, uu, j, np.maximum(i - 1, 0)], -np.inf)
    cp = np.where(i < n_d - 1, c[vv, uu, j, np.minimum(i + 1, n_d - 1)], -np.inf)
    d_int = d_lo + i
    interior = np.isfinite(cm) & np.isfinite(cp) & (d_int >= d_first) & (d_int <= d_last) & np.isfinite(best)
    dd = _subpixel(np.where(interior, cm, 0), best, np.where(interior, cp, 0), subpixel)
    em = np.where(j > 0, c[vv, uu, np.maximum(j - 1, 0), i], -np.inf)
    ep = np.where(j < n_e - 1, c[vv, uu, np.minimum(j + 1, n_e - 1), i], -np.inf)
    v_in = np.isfinite(em) & np.isfinite(ep)
    de = np.where(v_in, _subpixel(np.where(v_in, em, 0), best, np.where(v_in, ep, 0), "parabola"), 0.0)
    # Distinctiveness: the peak against the best other local maximum of the curve over disparity.
    curve = c.max(axis=2)
    left_n = np.concatenate([np.full((h, w, 1), -np.inf, np.float32), curve[:, :, :-1]], axis=2)
    right_n = np.concatenate([curve[:, :, 1:], np.full((h, w, 1), -np.inf, np.float32)], axis=2)
    local = (curve >= left_n) & (curve >= right_n) & np.isfinite(curve)
    near = np.abs(np.arange(n_d)[None, None, :] - i[:, :, None]) <= 1
    others = np.where(local & ~near, curve, -np.inf).max(axis=2)
    floor = np.where(np.isfinite(curve), curve, np.inf).min(axis=2)
    second = np.where(np.isfinite(others), others, floor)
    agreement = np.where(np.isfinite(best), best / nbits, 0.0).astype(np.float32)
    distinct = np.where(np.isfinite(best), (best - second) / nbits, 0.0).astype(np.float32)
    valid = interior & (agreement >= min_agreement) & (distinct >= min_distinctiveness)
    disparity = np.where(valid, d_int + dd, np.nan).astype(np.float32)
    vertical = np.where(valid, e_lo + j + de, np.nan).astype(np.float32)
    return _Level(disparity, vertical, agreement, distinct, valid)


def _subpixel(cm: NDArray, c0: NDArray, cp: NDArray, kind: Subpixel) -> NDArray[np.float32]:
    """Offset in (-0.5, 0.5) of the peak from the middle of three samples."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "parabola":
            den = 2.0 * (2.0 * c0 - cm - cp)
        else:
            den = 2.0 * np.maximum(c0 - cm, c0 - cp)
        off = np.where(den > 0, (cp - cm) / den, 0.0)
    return np.clip(np.nan_to_num(off), -0.5, 0.5).astype(np.float32)


def _consistent(lv: _Level, right_disp: NDArray[np.float32], tol: float) -> NDArray[np.bool_]:
    """Left matches whose right pixel matches back within ``tol`` pixels."""
    h, w = right_disp.shape
    vv, uu = np.mgrid[0:h, 0:w]
    d = np.nan_to_num(lv.disparity)
    ur = np.clip(np.rint(uu - d).astype(np.int64), 0, w - 1)
    vr = np.clip(np.rint(vv + np.nan_to_num(lv.vertical)).astype(np.int64), 0, h - 1)
    back = right_disp[vr, ur]
    return np.abs(back - d) <= tol


def _grid(
    disparity: NDArray[np.float32], quality: NDArray[np.float32], valid: NDArray[np.bool_],
    grid_shape: tuple[int, int],
) -> dict:
    """The paper-style output: median disparity and mean quality of the valid pixels of each cell."""
    h, w = disparity.shape
    nx, ny = (int(x) for x in grid_shape)
    nx, ny = max(1, min(nx, w)), max(1, min(ny, h))
    ue, ve = np.linspace(0, w, nx + 1), np.linspace(0, h, ny + 1)
    gd = np.full((ny, nx), np.nan, np.float32)
    gq = np.zeros((ny, nx), np.float32)
    ui, vi = np.floor(ue).astype(int), np.floor(ve).astype(int)
    for a in range(ny):
        for b in range(nx):
            sl = (slice(vi[a], vi[a + 1]), slice(ui[b], ui[b + 1]))
            m = valid[sl]
            if m.any():
                gd[a, b] = np.median(disparity[sl][m])
                gq[a, b] = quality[sl][m].mean()
    return {
        "u": (0.5 * (ue[:-1] + ue[1:]) - 0.5).astype(np.float32),
        "v": (0.5 * (ve[:-1] + ve[1:]) - 0.5).astype(np.float32),
        "disparity": gd, "quality": gq,
    }


@dataclass(frozen=True)
class _VerticalGuide:
    """Vertical offset predicted by a height table, as a function of full-resolution disparity."""

    table: HeightTable
    shape: tuple[int, int]
    mirrored: bool = False

    def predict(self, disparity: NDArray, factor: int) -> NDArray[np.float32]:
        """Full-resolution vertical offset at each pixel of a level reduced by ``factor``."""
        h, w = disparity.shape
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
        u, v = (uu + 0.5) * factor - 0.5, (vv + 0.5) * factor - 0.5
        if self.mirrored:
            # Right-to-left matching of mirrored images: right pixel (u', v) is mirrored, its left match
            # is at u = W - 1 - u' + d, and the vertical offset is negated.
            ul = (self.shape[1] - 1 - u) + disparity
            vl = v - 0.0
            return -self.table.vertical(disparity, ul, vl).astype(np.float32)
        return self.table.vertical(disparity, u, v).astype(np.float32)


def _vertical_guide(table: HeightTable, shape: tuple[int, int]) -> _VerticalGuide:
    if tuple(table.image_shape) != tuple(shape):
        msg = f"height table was calibrated on {table.image_shape} images, the pair is {shape}"
        raise InputError(msg)
    return _VerticalGuide(table, shape)


def _mirrored_guide(guide: _VerticalGuide, w: int) -> _VerticalGuide:  # noqa: ARG001
    return _VerticalGuide(guide.table, guide.shape, mirrored=True)

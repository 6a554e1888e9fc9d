"""``match(..., method='fast')``: the paper's coarse-guides-fine sign correlation, a few passes a scale.

:func:`match_warped` matches every scale as residuals around a warp: the right image's ∇²G signs are
carried by a whole-pixel disparity field (a constant at the coarsest scale, the coarser answer below it, a
scale's own answer on its later passes) and each left pixel searches the same ``±radius`` residuals. With
one band for the whole image, the agreement of every patch at every residual is a running sum down the
columns of per-row XOR popcounts of 16-pixel row windows; the left-right check reads the same sums along
the diagonal, so a scale costs a few passes over ``(2 radius + 1) × H × W`` small integers.

* :func:`warped_windows` (:func:`warped_windows_numba`, :func:`warped_windows_numpy`);
* :func:`warped_peaks` (:func:`warped_peaks_numba`, :func:`warped_peaks_numpy`);
* :func:`rounded_warp` (:func:`rounded_warp_numba`, :func:`rounded_warp_numpy`): a field's whole-pixel
  warp and its mean under the patch, the disparity a pass's residuals add to.

Each compiled function has a numpy twin with the same signature and result. Images smaller than
``_PARALLEL_PIXELS`` run on one thread; the sweep, whose work grows with the band, runs from
``_SWEEP_PARALLEL_PIXELS`` in ``_SMALL_CHUNKS`` chunks.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit, prange, types
from numba.extending import overload
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.prism.backdrop import Backdrop, not_behind
from binpick.prism.correlation import EQUIANGULAR, PARABOLA, Subpixel, popcount
from binpick.prism.fields import fill_nearest
from binpick.prism.filters import (
    gaussian_kernel,
    pair_halves,
    pair_log,
    reduce_image,
    reflected,
    reflected_numpy,
    sigma_of_width,
)
from binpick.prism.heights import VerticalGuide
from binpick.prism.maps import Level
from binpick.prism.refinement import windowed_step

__all__ = [
    "WORD", "as_read_pair", "bordered", "checked_fast_options", "key_dtype", "match_warped", "rounded_warp",
    "rounded_warp_numba", "rounded_warp_numpy", "warped_peaks", "warped_peaks_numba", "warped_peaks_numpy",
    "warped_windows", "warped_windows_numba", "warped_windows_numpy",
]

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


def match_warped(
    l8: NDArray,
    r8: NDArray,
    dmin: int,
    dmax: int,
    *,
    widths: tuple[float, ...],
    factors: list[int],
    passes: tuple[int, ...],
    patch: int,
    band: int,
    follow_band: int,
    min_agreement: float,
    min_distinctiveness: float,
    subpixel: Subpixel,
    left_right_tolerance: int,
    refine: bool,
    vguide: VerticalGuide | None,
    backdrop: Backdrop | None,
) -> Level | None:
    """``match(..., method='fast')``: every scale matched in a few passes of one kernel on a warped pair.

    The pair as :func:`as_read_pair` gives it and the checked options of :func:`binpick.prism.match`;
    the finest scale's matches in full-resolution pixels, or None where a pass finds none.

    Every pass is a match on a warped pair: the right image's signs are carried by a whole-pixel field
    ``g`` (the middle of the range on the coarsest scale's first pass, the coarser scale's answer on a
    finer scale's first, the scale's own answer after that), so that ``right(u - g, v)`` lines up with
    ``left(u, v)`` and every pixel searches the same residuals; the disparity is the residual plus ``g``
    averaged under the patch, where the right pixel lands. The field is the matches filled along their
    rows and blurred. The first pass of a scale searches the whole range (the coarsest) or ``±band``
    around the coarser answer, each further pass ``±follow_band`` around its own. Given a ``backdrop``,
    the coarsest scale's first pass searches in front of it, every guide is raised to it, and the finest
    scale is matched once more on the right signs warped by it (±2 px), a match within 1 px of it taking
    the pixel. ``refine`` takes one gradient step on ∇²G values half as wide as the finest operator
    (:func:`binpick.prism.refinement.windowed_step`).
    """
    h, w = l8.shape
    kind = EQUIANGULAR if subpixel == "equiangular" else PARABOLA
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
        limits = (min_agreement, min_distinctiveness, lo_all + 1, hi_all - 1, left_right_tolerance)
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
                return None
            if level_backdrop is not None and finest and p == passes[k] - 1:
                disparity, quality, distinct, valid = _settled(
                    (disparity, quality, distinct, valid), wl, sr, field, level_backdrop, dy, patch, kind,
                    warped_limits,
                )
            if p < passes[k] - 1 or not finest:
                field = _guide(disparity, valid)
                if level_backdrop is not None:
                    field = not_behind(field, level_backdrop)
        guide, prev = field, factor
        if vguide is not None and k == len(widths) - 2:  # for the finest scale (_finest_offsets)
            guide_ev = vguide.predict(field * np.float32(factor), factor)
    if refine and valid.any():
        s = sigma_of_width(widths[-1]) / 2.0  # finer than the match's: the step needs the texture's detail
        disparity = _refined(*pair_log(l8, r8, gaussian_kernel(s, _REFINE_CUT), False), disparity, valid, ev)
    # where(valid, ev, NaN) by the map's rule that the disparity is NaN exactly where not valid, in a sixth
    # of the time (0.03 against 0.18 ms at 640 x 480)
    nan_or_zero = disparity - disparity
    vertical = nan_or_zero if ev is None else ev + nan_or_zero
    vertical = np.zeros((h, w), np.float32) if ev is None else ev.astype(np.float32)
    agreement = ((quality + np.float32(1)) * np.float32(0.5)).astype(np.float32)  # quality is 2 a - 1
    return Level(disparity, vertical, agreement, distinct, valid)


def checked_fast_options(
    passes: tuple[int, ...], n: int, band: int, follow_band: int | None, patch: int, left_right_tolerance: float
) -> dict:
    """``passes``, ``follow_band`` and ``left_right_tolerance`` of ``match(..., method='fast')``, checked."""
    passes = _checked_passes(passes, n)
    follow_band = min(4, band) if follow_band is None else follow_band
    if not float(follow_band).is_integer() or not 1 <= follow_band <= band:
        msg = f"follow_band must be a whole number of pixels from 1 to band ({band}), got {follow_band}"
        raise InputError(msg)
    if patch not in WORD:
        msg = f"patch must be 8, 16 or 32 pixels per side, got {patch}"
        raise InputError(msg)
    if not float(left_right_tolerance).is_integer() or left_right_tolerance < 0:
        msg = f"left_right_tolerance must be a whole number of pixels >= 0, got {left_right_tolerance}"
        raise InputError(msg)
    return {"passes": passes, "follow_band": int(follow_band), "left_right_tolerance": int(left_right_tolerance)}


def _warp(field: NDArray[np.float32], patch: int) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
    """The whole-pixel warp of a field and the disparity its residuals add to: the warp averaged under the
    patch (where it steps by a pixel inside a patch, the peak lies between its two values), as
    OpenCV's box filter gives it to the bit (:func:`binpick.prism.fast.rounded_warp`)."""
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
    (:func:`binpick.prism.refinement.windowed_step`: the products, their sums and the step in one pass).
    """
    start = fill_nearest(disparity, valid)
    return windowed_step(lg, rg, cv2.medianBlur(start, 3), vertical, start, valid, _START_BOX, _WINDOW_BOX)


def _checked_passes(passes: tuple[int, ...], n: int) -> tuple[int, ...]:
    out = tuple(passes)
    if len(out) != n or any(not float(p).is_integer() or p < 1 for p in out):
        msg = f"passes must give one whole number >= 1 for each of the {n} widths, got {passes}"
        raise InputError(msg)
    return tuple(int(p) for p in out)


def as_read_pair(left: NDArray, right: NDArray) -> tuple[NDArray, NDArray]:
    """The pair as the kernels read it: as it is where both images are of one dtype (8- or 16-bit, or float32:
    :func:`binpick._validate.image_as_read`), else both as float32 copies. The full-resolution blurs
    (:func:`binpick.prism.filters.pair_log`) read an 8- or 16-bit pair as it is, each value exact in float32:
    the same map (16-bit: 1.01 -> 0.95 ms a pair's signs at 640 × 480)."""
    if left.dtype == right.dtype:
        return np.ascontiguousarray(left), np.ascontiguousarray(right)
    return left.astype(np.float32), right.astype(np.float32)


def _pyramids(left: NDArray, right: NDArray, factors: list[int]) -> tuple[dict[int, NDArray], dict[int, NDArray]]:
    """Both images reduced by each factor (area averages, float32), each from the finest reduction already made
    whose factor divides it: at 640 × 480 a reduction by 4 from the one by 2 costs a fifth of one from the image
    (and for sizes the factors divide, the same averages up to rounding). A reduction by 2 of a pair of even
    size is :func:`binpick.prism.filters.pair_halves`, which reads an 8- or 16-bit pair as it is: OpenCV's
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
            lo[f], ro[f] = (reduce_image(x.astype(np.float32, copy=False), f // g) for x in (a, b))
    return lo, ro


def _scale_sigma(width: float, factor: int) -> float:
    """σ of a scale's ∇²G in pixels of its image reduced by ``factor`` (the reduction's own blur, a box of
    ``factor`` pixels, taken off)."""
    return math.sqrt(max(sigma_of_width(width) ** 2 - (factor**2 - 1) / 12.0, 0.25)) / factor


def _finest_offsets(
    vguide: VerticalGuide, field: NDArray[np.float32], coarser: NDArray[np.float32] | None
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


def _vertical_offsets(vguide: VerticalGuide, field: NDArray[np.float32], factor: int) -> NDArray[np.int32]:
    """Whole-pixel vertical offsets of a scale, the table's prediction at the field's disparity."""
    return np.rint(vguide.predict(field * np.float32(factor), factor) / factor).astype(np.int32)


WORD = {8: np.uint8, 16: np.uint16, 32: np.uint32}


_PARALLEL_PIXELS = 40_000


_CHUNKS = 8  # row chunks of a parallel call (each starts its own running sums)


_SWEEP_PARALLEL_PIXELS = 10_000


_SMALL_CHUNKS = 4  # below _PARALLEL_PIXELS: fewer, longer chunks (each repeats a patch of rows)


_F32 = NDArray[np.float32]


_Peaks = tuple[_F32, _F32, _F32, NDArray[np.bool_]]


def bordered(signs: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The signs with a one-pixel border of False, as :func:`warped_windows` takes them."""
    h, w = signs.shape
    out = np.zeros((h + 2, w + 2), np.bool_)
    out[1:-1, 1:-1] = signs
    return out


def warped_windows_numpy(
    signs: NDArray[np.bool_], dx: NDArray[np.int32] | None, dy: NDArray[np.int32] | None, patch: int,
    pad_cols: int = 0,
) -> NDArray[np.unsignedinteger]:
    """Row windows of the signs warped by whole-pixel offsets.

    Parameters
    ----------
    signs : (H + 2, W + 2) bool ndarray
        ∇²G signs of an image with a border of False (:func:`bordered`).
    dx, dy : (H, W) int32 ndarray or None
        The warp: pixel ``(u, v)`` of the warped image is the sign at ``(u - dx, v + dy)`` (False outside
        the image); None is no offset.
    patch : {8, 16, 32}
    pad_cols : int
        Columns of empty windows left and right of the image's.

    Returns
    -------
    (H + patch, W + 2 pad_cols) ndarray of ``WORD[patch]``
        ``out[v + patch // 2, u + pad_cols]``: bit ``j`` is the warped sign at ``(u + j - patch // 2, v)``
        (0 outside the image); ``patch // 2`` rows of zeros above and below.
    """
    h, w = signs.shape[0] - 2, signs.shape[1] - 2
    half = patch // 2
    vv, uu = np.mgrid[0:h, 0:w]
    x = uu - (0 if dx is None else dx)
    y = vv + (0 if dy is None else dy)
    warped = signs[np.clip(y, -1, h) + 1, np.clip(x, -1, w) + 1]
    padded = np.zeros((h, w + patch), np.uint64)
    padded[:, half : half + w] = warped
    acc = np.zeros((h, w), np.uint64)
    for j in range(patch):
        acc |= padded[:, j : j + w] << np.uint64(j)
    out = np.zeros((h + patch, w + 2 * pad_cols), WORD[patch])
    out[half : half + h, pad_cols : pad_cols + w] = acc.astype(WORD[patch])
    return out


@njit(cache=True, nogil=True, inline="always")
def _doubled(a, b, n, patch):  # pragma: no cover - compiled
    """The ``patch``-bit windows of the bits in ``a``, into ``a``, by doubling: a window of 2m bits is the one of
    m bits at u OR the one at u + m shifted by m. Written out with constant shifts: with the shift a
    variable the compiler does not vectorise it (20 times slower)."""
    t = a.dtype.type
    for u in range(n - 1):
        b[u] = a[u] | t(a[u + 1] << t(1))
    for u in range(n - 3):
        a[u] = b[u] | t(b[u + 2] << t(2))
    for u in range(n - 7):
        b[u] = a[u] | t(a[u + 4] << t(4))
    if patch == 8:
        for u in range(n - 7):
            a[u] = b[u]
        return
    for u in range(n - 15):
        a[u] = b[u] | t(b[u + 8] << t(8))
    if patch == 32:
        for u in range(n - 31):
            b[u] = a[u] | t(a[u + 16] << t(16))
        for u in range(n - 31):
            a[u] = b[u]


@njit(cache=True, nogil=True, inline="always")
def _copied(src, dst):  # pragma: no cover - compiled
    """``dst[:] = src[:len(dst)]`` as a loop the compiler vectorises (numba's slice assignment does not)."""
    for u in range(dst.shape[0]):
        dst[u] = src[u]


@njit(cache=True, nogil=True)
def _windows_rows(signs, dx, dy, warp, vertical, half, pad_cols, v0, v1, out):  # pragma: no cover - compiled
    """Rows ``v0 .. v1 - 1``: the warped row first (a gather, the index clamped onto the border of False
    rather than tested), then the windows by doubling (:func:`_doubled`). No loop carries a value from
    pixel to pixel, so both vectorise."""
    h = signs.shape[0] - 2
    w = signs.shape[1] - 2
    patch = 2 * half
    t = out.dtype.type
    a = np.zeros(w + patch, out.dtype)
    b = np.zeros(w + patch, out.dtype)
    for v in range(v0, v1):
        a[:half] = 0  # the doubling below overwrote the borders on the row before
        a[half + w :] = 0
        row = a[half : half + w]  # slices, not offsets: the copy below vectorises only so
        if not warp:
            sv = signs[v + 1, 1 : w + 1]
            for u in range(w):
                row[u] = t(sv[u])
        elif not vertical:
            sv = signs[v + 1]
            dv = dx[v]
            for u in range(w):
                row[u] = t(sv[min(max(u - dv[u], -1), w) + 1])
        else:
            for u in range(w):
                y = min(max(v + dy[v, u], -1), h) + 1
                row[u] = t(signs[y, min(max(u - dx[v, u], -1), w) + 1])
        _doubled(a, b, w + patch, patch)
        _copied(a, out[v + half, pad_cols : pad_cols + w])


@njit(cache=True, nogil=True, parallel=True)
def _warped_windows(signs, dx, dy, warp, vertical, half, pad_cols, chunks, out):  # pragma: no cover - compiled
    h = signs.shape[0] - 2
    for c in prange(chunks):
        _windows_rows(signs, dx, dy, warp, vertical, half, pad_cols, c * h // chunks, (c + 1) * h // chunks, out)


def warped_windows_numba(
    signs: NDArray[np.bool_], dx: NDArray[np.int32] | None, dy: NDArray[np.int32] | None, patch: int,
    pad_cols: int = 0,
) -> NDArray[np.unsignedinteger]:
    """The compiled twin of :func:`warped_windows_numpy` (same signature, same result)."""
    h, w = signs.shape[0] - 2, signs.shape[1] - 2
    out = np.zeros((h + patch, w + 2 * pad_cols), WORD[patch])
    warp, vertical = dx is not None or dy is not None, dy is not None
    if vertical and dx is None:  # the vertical path reads both offsets
        dx = np.zeros((h, w), np.int32)
    unused = np.zeros((1, 1), np.int32)
    args = (
        np.ascontiguousarray(signs, dtype=np.bool_).view(np.uint8),  # bytes: numba copies bools one by one
        unused if dx is None else np.ascontiguousarray(dx, dtype=np.int32),
        unused if dy is None else np.ascontiguousarray(dy, dtype=np.int32),
        warp, vertical, patch // 2, int(pad_cols),
    )
    if h * w < _PARALLEL_PIXELS:
        _windows_rows(*args, 0, h, out)
    else:
        _warped_windows(*args, _CHUNKS, out)
    return out


warped_windows = warped_windows_numba


def rounded_warp_numpy(field: _F32, patch: int) -> tuple[NDArray[np.int32], _F32]:
    """The whole-pixel warp of a field, and the warp averaged under the patch.

    Parameters
    ----------
    field : (H, W) float32 ndarray
        A finite disparity field, pixels.
    patch : int
        Side of the correlation patch.

    Returns
    -------
    dx : (H, W) int32 ndarray
        ``rint(field)`` (halves to even).
    base : (H, W) float32 ndarray
        The mean of ``dx`` over rows ``v - patch // 2 .. v + patch // 2 - 1`` and the same columns, the
        borders reflected without the edge pixel: OpenCV's ``boxFilter(dx, -1, (patch, patch))`` of the
        rounded field, to the bit (integer sums, then one division by a power of two).
    """
    h, w = field.shape
    half = patch // 2
    dx = np.rint(field).astype(np.int32)
    rows = reflected_numpy(np.arange(-half, h + half - 1), h)
    cols = reflected_numpy(np.arange(-half, w + half - 1), w)
    a = dx.astype(np.int64)[rows][:, cols]
    c = np.zeros((a.shape[0] + 1, a.shape[1]), np.int64)
    c[1:] = np.cumsum(a, axis=0)
    a = c[patch:] - c[:-patch]
    c = np.zeros((h, a.shape[1] + 1), np.int64)
    c[:, 1:] = np.cumsum(a, axis=1)
    sums = c[:, patch:] - c[:, :-patch]
    return dx, sums.astype(np.float32) * np.float32(1.0 / (patch * patch))


@njit(cache=True, nogil=True)
def _rounded_rows(field, dx, v0, v1):  # pragma: no cover - compiled
    w = field.shape[1]
    for v in range(v0, v1):
        f = field[v]
        d = dx[v]
        for u in range(w):
            d[u] = np.int32(np.rint(f[u]))


@njit(cache=True, nogil=True)
def _box_rows(dx, patch, v0, v1, base):  # pragma: no cover - compiled
    """Rows ``v0 .. v1 - 1`` of the box means: the column sums carried down the rows (started afresh at
    ``v0``), then each row's prefix sums. Integers throughout, so where a chunk starts does not change a
    bit. Slices rather than offsets, as in :func:`_windows_rows`: only so do the loops vectorise."""
    h, w = dx.shape
    half = patch // 2
    n = w + patch - 1
    scale = np.float32(1.0 / (patch * patch))
    col = np.zeros(w, np.int32)
    pad = np.zeros(n, np.int32)
    pre = np.zeros(n + 1, np.int32)
    for j in range(-half, half):
        r = dx[reflected(v0 + j, h)]
        for u in range(w):
            col[u] += r[u]
    mid = pad[half : half + w]
    hi, lo = pre[patch : patch + w], pre[:w]
    for v in range(v0, v1):
        if v > v0:
            add, sub = dx[reflected(v + half - 1, h)], dx[reflected(v - half - 1, h)]
            for u in range(w):
                col[u] += add[u] - sub[u]
        for u in range(w):
            mid[u] = col[u]
        for j in range(half):
            pad[j] = col[reflected(j - half, w)]
        for j in range(half + w, n):
            pad[j] = col[reflected(j - half, w)]
        s = np.int32(0)
        for j in range(n):
            s += pad[j]
            pre[j + 1] = s
        b = base[v]
        for u in range(w):
            b[u] = np.float32(hi[u] - lo[u]) * scale


@njit(cache=True, nogil=True, parallel=True)
def _rounded_warp(field, patch, chunks, dx, base):  # pragma: no cover - compiled
    h = field.shape[0]
    for c in prange(chunks):
        _rounded_rows(field, dx, c * h // chunks, (c + 1) * h // chunks)
    for c in prange(chunks):
        _box_rows(dx, patch, c * h // chunks, (c + 1) * h // chunks, base)


def rounded_warp_numba(field: _F32, patch: int) -> tuple[NDArray[np.int32], _F32]:
    """The compiled twin of :func:`rounded_warp_numpy` (same signature, same result)."""
    h, w = field.shape
    f = np.ascontiguousarray(field, dtype=np.float32)
    dx, base = np.empty((h, w), np.int32), np.empty((h, w), np.float32)
    if h * w < _PARALLEL_PIXELS or h < 2 * _CHUNKS:
        _rounded_rows(f, dx, 0, h)
        _box_rows(dx, int(patch), 0, h, base)
    else:
        _rounded_warp(f, int(patch), _CHUNKS, dx, base)
    return dx, base


rounded_warp = rounded_warp_numba


# Each residual's patch sum is kept as one unsigned key, the disagreement count above the residual's index
# (``count << shift | k``): the least key is the least count, the first of equals, so the forward and the
# back search are a plain minimum over the rows. Why: numba lowers ``x if c else a[u]`` to a load inside a
# branch; a loop so written vectorises only where the CPU has masked loads of its width (AVX-512BW for 16
# bits), and on AVX2 alone (a Zen 3 here) the search that selected the index beside its minimum ran scalar:
# the finest 640 x 480 sweep took 22 ms on one thread, 3.2 ms with the keys and every select reading values
# loaded before it. 16-bit keys hold a count up to 511 and 128 residuals (patch 8 or 16, radius up to 63);
# other sweeps take 32-bit keys.
_SHIFT16 = 7


_SHIFT32 = 16


def _key_shift(keys):  # pragma: no cover - typed only, in compiled code
    raise NotImplementedError


@overload(_key_shift, inline="always")
def _key_shift_typed(keys):  # pragma: no cover - compiled
    """The shift of a key array's dtype, as a constant of the compiled code (a variable shift, or one read from
    the array's itemsize at run time, leaves the loops scalar)."""
    if keys.dtype == types.uint16:
        return lambda keys: np.uint16(_SHIFT16)
    return lambda keys: np.uint32(_SHIFT32)


def key_dtype(patch: int, radius: int) -> type:
    """The narrowest key that holds a patch's counts (up to ``patch² + 2``) and the residuals' indices."""
    if patch * patch + 2 < 1 << (16 - _SHIFT16) and 2 * radius + 1 <= 1 << _SHIFT16:
        return np.uint16
    return np.uint32


def warped_peaks_numpy(
    left: NDArray[np.unsignedinteger],
    right: NDArray[np.unsignedinteger],
    base: NDArray[np.float32],
    radius: int,
    kind: int,
    limits: tuple[float, float, float, float, int],
) -> _Peaks:
    """Each left pixel's peak over residuals ``-radius .. radius`` on the warped pair, checked and tested.

    Parameters
    ----------
    left : (H + patch, W) ndarray of ``WORD[patch]``
        Row windows (:func:`warped_windows`) of the left signs.
    right : (H + patch, W + 2 radius) ndarray of ``WORD[patch]``
        Those of the right signs warped by a whole-pixel field ``dx``, with ``radius`` columns of empty
        windows on either side.
    base : (H, W) float32 ndarray
        The disparity a residual is added to, pixels: the warp ``dx`` averaged over the patch around each
        pixel (where ``dx`` steps by a pixel inside a patch, the peak lies between its two values).
    radius : int
        Residuals searched on either side of the warp, pixels (>= 1).
    kind : {0, 1}
        Sub-pixel fit (:data:`~binpick.prism.correlation.EQUIANGULAR` or ``PARABOLA``).
    limits : tuple
        ``(min_agreement, min_distinctiveness, d_first, d_last, tolerance)``: the least peak agreement
        and distinctiveness of a valid match, its disparity range (pixels) and the left-right check's
        tolerance (whole pixels).

    Returns
    -------
    disparity : (H, W) float32 ndarray
        ``r + base[v, u - rint(r)]`` for the sub-pixel residual peak ``r`` (left ``(u, v)`` against warped
        right ``(u - r, v)``), pixels; NaN where not valid.
    quality : (H, W) float32 ndarray
        ``2 a - 1`` for the fraction ``a`` of agreeing signs at the peak (0.5 = chance), clipped to
        ``[0, 1]``; 0 where not valid.
    distinctiveness : (H, W) float32 ndarray
        Peak agreement minus that of the best other local maximum more than one residual away (or of the
        lowest residual, if there is none); NaN where not valid.
    valid : (H, W) bool ndarray
        The peak is interior (not at ``±radius``), passes both least values, lies in the disparity range,
        and the warped right pixel it lands on matches back (its own best residual over the same band,
        the first of equals) within the tolerance.
    """
    min_agreement, min_distinct, d_first, d_last, tolerance = limits
    hp, w = left.shape
    patch = 8 * left.dtype.itemsize
    h = hp - patch
    nbits = patch * patch
    n = 2 * radius + 1
    rp = right
    agree = np.empty((n, h, w), np.int64)
    for k in range(n):
        r = k - radius
        rows = np.bitwise_count(left ^ rp[:, radius - r : radius - r + w]).astype(np.int64)
        csum = np.concatenate([np.zeros((1, w), np.int64), np.cumsum(rows, axis=0)])
        agree[k] = nbits - (csum[patch : patch + h] - csum[:h])
    best = agree.max(axis=0)
    kb = agree.argmax(axis=0)
    vv, uu = np.mgrid[0:h, 0:w]
    interior = (kb > 0) & (kb < n - 1)
    nb = np.float32(nbits)
    b = best.astype(np.float32)
    cm = np.where(kb > 0, agree[np.maximum(kb - 1, 0), vv, uu], nbits - (nbits + 2)).astype(np.float32)
    cp = np.where(kb < n - 1, agree[np.minimum(kb + 1, n - 1), vv, uu], nbits - (nbits + 2)).astype(np.float32)
    two = np.float32(2.0)
    den = two * (two * b - cm - cp) if kind == PARABOLA else two * np.maximum(b - cm, b - cp)
    fit = interior & (den > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        sub = np.where(fit, np.clip((cp - cm) / np.where(fit, den, np.float32(1.0)), -0.5, 0.5), 0.0)
    sub = sub.astype(np.float32)
    ext = np.concatenate([np.full((1, h, w), -2), agree, np.full((1, h, w), -2)])
    local = (agree >= ext[:-2]) & (agree >= ext[2:]) & (np.abs(np.arange(n)[:, None, None] - kb) > 1)
    others = np.where(local, agree, -1).max(axis=0)
    second = np.where(others >= 0, others, agree.min(axis=0)).astype(np.float32)
    # The back match of right pixel u': the best residual k of left pixel u' + r (inside the image).
    back_agree = np.full((n, h, w), -1, np.int64)
    for k in range(n):
        r = k - radius
        lo, hi = max(0, -r), min(w, w - r)
        back_agree[k, :, lo:hi] = agree[k, :, lo + r : hi + r]
    kback = back_agree.argmax(axis=0)
    land = uu - (kb - radius)
    inside = (land >= 0) & (land < w)
    landc = np.clip(land, 0, w - 1)
    consistent = inside & (np.abs(kback[vv, landc] - kb) <= tolerance)
    disparity = (kb - radius).astype(np.float32) + sub + base[vv, landc].astype(np.float32)
    agreement = b / nb
    distinct = (b - second) / nb
    valid = interior & consistent & (agreement >= np.float32(min_agreement))
    valid &= distinct >= np.float32(min_distinct)
    valid &= (disparity >= np.float32(d_first)) & (disparity <= np.float32(d_last))
    quality = np.where(valid, np.clip(np.float32(2) * agreement - np.float32(1), 0, 1), 0).astype(np.float32)
    nan = np.float32(np.nan)
    return np.where(valid, disparity, nan).astype(np.float32), quality, np.where(valid, distinct, nan), valid


@njit(cache=True, nogil=True, error_model="numpy")
def _peaks_rows(left, right, base, radius, kind, limits, keys, v0, v1, o_d, o_q, o_s, o_v):  # pragma: no cover
    """Rows ``v0 .. v1 - 1`` of :func:`warped_peaks_numpy`, the patch sums kept running down the columns.

    ``right`` has ``radius`` columns of empty windows on either side; ``keys`` is an empty array of the
    sums' dtype (:func:`key_dtype`). Every inner loop over the residuals runs over a row with selects only
    and writes one array, and every select chooses between values computed before it: numba lowers
    ``x if c else y`` to branches, and a load or a ``min`` inside one, or a select that stores back the value
    it loaded, leaves the loop scalar where the CPU has no masked loads and stores of the width (AVX2 for 16
    bits). The peak's neighbours come from two passes (gathered, they took longer at 21 residuals); the values
    at the pixel a match lands on are gathered, once a pixel.
    """
    min_agreement, min_distinct, d_first, d_last, tolerance = limits
    hp, w = left.shape
    patch = hp - o_d.shape[0]  # the windows' rows of zeros above and below
    t = keys.dtype.type
    sh = _key_shift(keys)
    low = t((1 << sh) - 1)
    nbits = np.int16(patch * patch)
    none = np.int16(patch * patch + 2)
    n = 2 * radius + 1
    pad = radius
    # sums[1 + k, pad + u]: disagreements of left u against warped right u - (k - radius), as the key
    # count << sh | k. Rows 0 and n + 1 hold `none` (a residual beyond the band is never a neighbour); the
    # pads hold nbits + 1, so that the back search never picks a left pixel outside the image.
    sums = np.empty((n + 2, w + 2 * pad), keys.dtype)
    sums[0, :] = t(t(none) << sh)
    sums[n + 1, :] = t(t(none) << sh)
    for k in range(n):
        sums[1 + k, :] = t(t(t(nbits + 1) << sh) | t(k))
        s = sums[1 + k, pad : pad + w]
        s[:] = t(k)
        for y in range(v0, v0 + patch):
            a = left[y]
            b = right[y, 2 * radius - k : 2 * radius - k + w]
            for u in range(w):
                s[u] = t(s[u] + t(t(popcount(a[u] ^ b[u])) << sh))
    least = np.empty(w, keys.dtype)
    back = np.empty(w, keys.dtype)
    best = np.empty(w, np.int16)
    kbest = np.empty(w, np.int16)
    lowest = np.empty(w, np.int16)
    kback = np.full(w + 2 * pad, np.int16(-2 * n - 2 * tolerance - 2), np.int16)  # pads: never consistent
    other = np.empty(w, np.int16)
    cmv = np.empty(w, np.int16)
    cpv = np.empty(w, np.int16)
    kland = np.empty(w, np.int16)
    dland = np.empty(w, np.float32)
    half = np.float32(0.5)
    nb = np.float32(nbits)
    parabola = kind == PARABOLA
    for v in range(v0, v1):
        if v > v0:  # image row v + half - 1 enters the patches, v - half - 1 leaves (padded rows v + patch - 1, v - 1)
            a1, a0 = left[v + patch - 1], left[v - 1]
            for k in range(n):
                b1 = right[v + patch - 1, 2 * radius - k : 2 * radius - k + w]
                b0 = right[v - 1, 2 * radius - k : 2 * radius - k + w]
                s = sums[1 + k, pad : pad + w]
                for u in range(w):  # modulo the key's width: the count itself never leaves its range
                    s[u] = t(s[u] + t(t(popcount(a1[u] ^ b1[u])) << sh) - t(t(popcount(a0[u] ^ b0[u])) << sh))
        least[:] = t(-1)
        back[:] = t(-1)
        for k in range(n):  # forward: the least disagreement, the first of equals
            s = sums[1 + k, pad : pad + w]
            for u in range(w):
                least[u] = min(least[u], s[u])
        for k in range(n):  # back: right pixel u' against left u' + r reads sums[1 + k, pad + u' + r]
            sb = sums[1 + k, k : k + w]
            for u in range(w):
                back[u] = min(back[u], sb[u])
        kb_ = kback[pad : pad + w]
        first, final = sums[1, pad : pad + w], sums[n, pad : pad + w]
        for u in range(w):
            best[u] = np.int16(least[u] >> sh)
            kbest[u] = np.int16(least[u] & low)
            # the lowest agreement, read only where no other local minimum is: the curve then falls to its
            # peak and rises from it, so that lies at an end of the band
            lowest[u] = np.int16(max(first[u], final[u]) >> sh)
            kb_[u] = np.int16(back[u] & low)
        other[:] = none
        for k in range(n):  # the best other local minimum more than one residual away
            sm = sums[k, pad : pad + w]
            s = sums[1 + k, pad : pad + w]
            sp = sums[2 + k, pad : pad + w]
            kk = np.int16(k)
            for u in range(w):
                c = np.int16(s[u] >> sh)
                kd = np.int16(kk - kbest[u])
                o = other[u]
                local = (c <= np.int16(sm[u] >> sh)) & (c <= np.int16(sp[u] >> sh)) & ((kd > 1) | (kd < -1))
                other[u] = min(o, c) if local else o
        bv = base[v]
        for k in range(n):  # the peak's neighbours (rows 0 and n + 1 beyond the band)
            sm = sums[k, pad : pad + w]
            kk = np.int16(k)
            for u in range(w):
                a, b = cmv[u], np.int16(sm[u] >> sh)
                cmv[u] = b if kbest[u] == kk else a
        for k in range(n):
            sp = sums[2 + k, pad : pad + w]
            kk = np.int16(k)
            for u in range(w):
                a, b = cpv[u], np.int16(sp[u] >> sh)
                cpv[u] = b if kbest[u] == kk else a
        for u in range(w):
            kb = np.int32(kbest[u])
            land = u - kb + radius
            kland[u] = kback[pad + land]
            dland[u] = bv[min(max(land, 0), w - 1)]
        od, oq, os, ov = o_d[v], o_q[v], o_s[v], o_v[v]
        for u in range(w):  # agreement in oq and distinctiveness in os for now
            b = nb - np.float32(best[u])
            lo, o = lowest[u], other[u]
            lw = lo if o > nbits else o
            oq[u] = b / nb
            os[u] = (b - (nb - np.float32(lw))) / nb
        two = np.float32(2.0)
        for u in range(w):  # the sub-pixel fit's denominator, in od for now
            b = nb - np.float32(best[u])
            cm = nb - np.float32(cmv[u])
            cp = nb - np.float32(cpv[u])
            od[u] = two * (two * b - cm - cp) if parabola else two * max(b - cm, b - cp)
        for u in range(w):
            kb = kbest[u]
            den = od[u]
            fit = (kb > 0) & (kb < n - 1) & (den > 0)
            sub = (nb - np.float32(cpv[u]) - nb + np.float32(cmv[u])) / (den if fit else np.float32(1.0))
            sub = min(half, max(-half, sub))
            od[u] = sub if fit else np.float32(0.0)
        for u in range(w):
            kb = kbest[u]
            d = np.float32(kb - radius) + od[u] + dland[u]
            ok = (kb > np.int16(0)) & (kb < np.int16(n - 1)) & (oq[u] >= min_agreement) & (os[u] >= min_distinct)
            dk = np.int16(kland[u] - kb)
            ok = ok & (dk <= np.int16(tolerance)) & (dk >= np.int16(-tolerance)) & (d >= d_first) & (d <= d_last)
            od[u] = d if ok else np.float32(np.nan)
        for u in range(w):  # one array written a loop, bytes for the bools: the loops vectorise
            ov[u] = np.uint8(od[u] == od[u])
        for u in range(w):
            q = min(np.float32(1.0), max(np.float32(0.0), two * oq[u] - np.float32(1.0)))
            oq[u] = q if od[u] == od[u] else np.float32(0.0)
        for u in range(w):  # NaN where not valid, by arithmetic: a select storing back what it read stays scalar
            os[u] = os[u] + (od[u] - od[u])


@njit(cache=True, nogil=True, parallel=True)
def _warped_peaks(left, right, base, radius, kind, limits, keys, chunks, o_d, o_q, o_s, o_v):  # pragma: no cover
    h = o_d.shape[0]
    for c in prange(chunks):  # each chunk of rows starts its own running sums
        v0, v1 = c * h // chunks, (c + 1) * h // chunks
        _peaks_rows(left, right, base, radius, kind, limits, keys, v0, v1, o_d, o_q, o_s, o_v)


def warped_peaks_numba(
    left: NDArray[np.unsignedinteger],
    right: NDArray[np.unsignedinteger],
    base: NDArray[np.float32],
    radius: int,
    kind: int,
    limits: tuple[float, float, float, float, int],
) -> _Peaks:
    """The compiled twin of :func:`warped_peaks_numpy` (same signature, same result)."""
    hp, w = left.shape
    h = hp - 8 * left.dtype.itemsize
    if right.shape != (hp, w + 2 * radius):
        msg = f"right windows are {right.shape}, need {(hp, w + 2 * radius)}: pad_cols=radius"
        raise ValueError(msg)
    outs = (np.empty((h, w), np.float32), np.empty((h, w), np.float32), np.empty((h, w), np.float32),
            np.empty((h, w), np.uint8))
    lim = (np.float32(limits[0]), np.float32(limits[1]), np.float32(limits[2]), np.float32(limits[3]),
           min(int(limits[4]), 2 * int(radius) + 1))  # wider accepts no more: 16 bits hold it
    args = (np.ascontiguousarray(left), np.ascontiguousarray(right), np.ascontiguousarray(base, dtype=np.float32),
            int(radius), int(kind), lim, np.empty(0, key_dtype(8 * left.dtype.itemsize, int(radius))))
    if h * w < _SWEEP_PARALLEL_PIXELS or h < 2 * _CHUNKS:
        _peaks_rows(*args, 0, h, *outs)
    else:
        _warped_peaks(*args, _CHUNKS if h * w >= _PARALLEL_PIXELS else _SMALL_CHUNKS, *outs)
    return outs[0], outs[1], outs[2], outs[3].view(np.bool_)


warped_peaks = warped_peaks_numba

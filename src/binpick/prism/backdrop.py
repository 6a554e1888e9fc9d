"""The disparity of what lies behind everything in a stereo pair — a calibrated bin — and the pixels it explains.

Nothing in a bin lies behind its floor or walls, and their disparity follows from the bin's pose and the
two cameras (:func:`bin_disparity`). :func:`binpick.prism.match` takes it as ``background``
(:class:`Backdrop`): a scale's guide is raised to it where it lies behind it (:func:`not_behind`), and the
pixels it explains are settled on it: matched on the right image warped by it over a few pixels of residual,
left-right checked (:func:`settle_on_backdrop`, :func:`settled_by_backdrop`), so that a wall seen at a
grazing angle is no longer sheared. Two tests by small windows of the intensities then mend the edges the
patches blur: a match in front of the backdrop falls back to it (:func:`fall_back_to_backdrop`,
:func:`fallen_back`), and a match behind a neighbour's is brought forward to it (:func:`bring_forward`,
:func:`brought_forward`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError
from binpick.geometry import Camera
from binpick.prism.correlation import BACK_CANDIDATES, SETTLED, WARPED_AGREEMENT, merge_round, residual_peaks
from binpick.prism.fields import warp_right
from binpick.prism.filters import laplacian_of_gaussian
from binpick.prism.heights import VerticalGuide
from binpick.prism.maps import Level, taken

__all__ = [
    "ON_BACKDROP", "Backdrop", "Settled", "bin_disparity", "bring_forward", "brought_forward", "checked_backdrop",
    "fall_back_to_backdrop", "fallen_back", "not_behind", "settle_on_backdrop", "settled_by_backdrop",
    "with_settled", "zncc_at",
]


def bin_disparity(left: Camera, right: Camera, bin_spec: Mapping) -> NDArray[np.float32]:
    """Disparity of the bin's floor, inner walls and rim at each pixel of the left camera.

    Parameters
    ----------
    left, right : Camera
        The stereo pair's cameras (world-to-camera poses in mm, world z up); ``left`` is the reference.
    bin_spec : mapping
        The bundle's ``meta['bin']``: ``size`` = inner ``(x, y, height)`` in mm of a box centred on the
        world origin with its floor at ``z = 0``, and ``wall`` = wall thickness, mm (the rim's width).

    Returns
    -------
    (H, W) float32 ndarray
        ``u_left - u_right`` of the first bin face each left pixel's ray meets, pixels (raw, distorted
        image coordinates, as :func:`binpick.prism.match` measures disparity); NaN where the ray misses
        the bin or the point falls outside the right image.

    Raises
    ------
    InputError
        ``bin_spec`` lacks ``size`` or ``wall``, or they are not positive.
    """
    try:
        lx, ly, height = (float(v) for v in bin_spec["size"])
        wall = float(bin_spec["wall"])
    except (KeyError, TypeError, ValueError) as exc:
        msg = f"bin_spec must give 'size' = (x, y, height) and 'wall' in mm, got {bin_spec!r}"
        raise InputError(msg) from exc
    if min(lx, ly, height) <= 0 or wall < 0:
        msg = f"the bin's size must be positive and its wall not negative, got size {bin_spec['size']}, wall {wall}"
        raise InputError(msg)
    # The bin's disparity depends on the rig alone, which does not move between picks, and a ray cast
    # through every (undistorted) pixel takes a few tenths of a second: one per rig, read only.
    key = (json.dumps([left.to_dict(), right.to_dict()], sort_keys=True), (lx, ly, height, wall))
    if key not in _CACHE:
        if len(_CACHE) >= 4:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _bin_disparity(left, right, lx, ly, height, wall)
    return _CACHE[key]


_CACHE: dict[tuple, NDArray[np.float32]] = {}


def _bin_disparity(
    left: Camera, right: Camera, lx: float, ly: float, height: float, wall: float
) -> NDArray[np.float32]:
    ax, ay = lx / 2, ly / 2
    uv = left.pixel_grid()
    rays = left.pixel_rays(uv) @ left.pose.rotation  # world directions of the left pixels' rays
    c = left.center
    first = np.full(uv.shape[:2], np.inf)

    def coords(t: NDArray, axis: int) -> NDArray:
        return c[axis] + t * rays[..., axis]

    def on_floor(t: NDArray) -> NDArray[np.bool_]:
        return (np.abs(coords(t, 0)) <= ax) & (np.abs(coords(t, 1)) <= ay)

    def on_wall(t: NDArray, along: int, half: float) -> NDArray[np.bool_]:
        z = coords(t, 2)
        return (np.abs(coords(t, along)) <= half) & (z >= 0) & (z <= height)

    def on_rim(t: NDArray) -> NDArray[np.bool_]:
        x, y = np.abs(coords(t, 0)), np.abs(coords(t, 1))
        return (x <= ax + wall) & (y <= ay + wall) & ((x > ax) | (y > ay))

    faces = [
        (2, 0.0, on_floor), (0, -ax, lambda t: on_wall(t, 1, ay)), (0, ax, lambda t: on_wall(t, 1, ay)),
        (1, -ay, lambda t: on_wall(t, 0, ax)), (1, ay, lambda t: on_wall(t, 0, ax)), (2, height, on_rim),
    ]
    for axis, value, inside in faces:  # the nearest face each ray meets
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (value - c[axis]) / rays[..., axis]
        first = np.where((t > 0) & (t < first) & inside(t), t, first)
    hit = np.isfinite(first)
    points = np.where(hit[..., None], c + np.where(hit, first, 0)[..., None] * rays, np.nan)
    ur = right.project(points)
    seen = (ur[..., 0] >= 0) & (ur[..., 0] <= right.width - 1) & (ur[..., 1] >= 0) & (ur[..., 1] <= right.height - 1)
    out = np.where(seen, uv[..., 0] - ur[..., 0], np.nan).astype(np.float32)
    out.setflags(write=False)
    return out


_ON_BACKDROP_BAND = 2  # px: the residuals searched around the backdrop


ON_BACKDROP = 1.0  # px: a match this close to the backdrop lies on it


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


def settled_by_backdrop(
    left_signs: NDArray[np.bool_],
    right: NDArray[np.float32],
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int],
    vguide: VerticalGuide | None,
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
        band=_ON_BACKDROP_BAND, near=ON_BACKDROP, back=BACK_CANDIDATES,
        limits=(min_agreement + WARPED_AGREEMENT, min_distinctiveness, d_first, d_last, tolerance, SETTLED),
    )


def fallen_back(
    left: NDArray[np.float32],
    right: NDArray[np.float32],
    lev: Level,
    settled: Settled,
    backdrop: tuple[NDArray[np.float32], NDArray[np.bool_], int],
) -> Level:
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


def brought_forward(
    left: NDArray[np.float32], right: NDArray[np.float32], lev: Level, vguide: VerticalGuide | None
) -> Level:
    """The finest level with the matches behind a neighbour's brought forward to it (:func:`bring_forward`);
    their agreement and distinctiveness stay the sign match's, and the refinement polishes them with the rest."""
    moved, d, e = bring_forward(
        left, right, lev.disparity, lev.vertical, lev.checked,
        (lambda f: vguide.predict(f, 1)) if vguide is not None else None,
        reach=_FORWARD_REACH, jump=_FORWARD_JUMP, step=_FORWARD_STEP, offsets=_FORWARD_OFFSETS, window=_ZNCC_WINDOW,
        shift=_ZNCC_SHIFT, least=_ZNCC_LEAST, margin=_FORWARD_MARGIN,
    )
    return replace(lev, disparity=d, vertical=e) if moved.any() else lev


def with_settled(lev: Level, settled: Settled) -> Level:
    """A level's matches with the backdrop's wherever it explains the pixel (consistent there)."""
    return taken(lev, settled.on, settled.disparity, settled.vertical, settled.agreement, settled.distinctiveness)


@dataclass(frozen=True)
class Backdrop:
    """The disparity nothing lies behind (a calibrated bin), brought to each scale."""

    disparity: NDArray[np.float32]  # full resolution, NaN where unknown
    # each level's, made once: a match asks for a scale's several times
    _levels: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def at(self, shape: tuple[int, int], factor: int) -> tuple[NDArray[np.float32], NDArray[np.bool_], int]:
        """In the pixels of a level reduced by ``factor`` to ``shape``: values, where known, the factor
        (read only)."""
        key = (tuple(shape), factor)
        if key not in self._levels:
            self._levels[key] = self._at(shape, factor)
        return self._levels[key]

    def _at(self, shape: tuple[int, int], factor: int) -> tuple[NDArray[np.float32], NDArray[np.bool_], int]:
        size = (shape[1], shape[0])
        known = np.isfinite(self.disparity)
        d = cv2.resize(np.where(known, self.disparity, 0).astype(np.float32), size, interpolation=cv2.INTER_AREA)
        # Known only where the whole block is: a block across the bin's edge has no single disparity.
        seen = cv2.resize(known.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.99
        out = (d / factor).astype(np.float32)
        out.setflags(write=False)
        seen.setflags(write=False)
        return out, seen, factor


def not_behind(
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


def checked_backdrop(background: ArrayLike, shape: tuple[int, int]) -> Backdrop:
    b = np.asarray(background, dtype=np.float32)
    if b.shape != tuple(shape):
        msg = f"background disparity is {b.shape}, the pair is {tuple(shape)}; give one value per left pixel"
        raise InputError(msg)
    if np.isinf(b).any():
        msg = "background disparity has infinite entries; give NaN where it is unknown"
        raise InputError(msg)
    return Backdrop(b)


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
        Sub-pixel fit (:data:`~binpick.prism.correlation.EQUIANGULAR` or ``PARABOLA``).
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
        :func:`binpick.prism.correlation.merge_round` takes them.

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

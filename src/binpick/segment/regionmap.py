"""Segmentation of a needle map into isolated regions of continuous smooth surface, and the choice of
the target region (Ikeuchi et al. 1986, sec. 2.4 steps 3 and 4)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage, sparse
from scipy.sparse.csgraph import connected_components
from skimage.measure import euler_number as _skimage_euler

from binpick._validate import check_shape
from binpick.errors import InputError
from binpick.objects.model import PartModel
from binpick.photometric.needle import NeedleMap
from binpick.segment.kernels import grow
from binpick.segment.regions import Region

__all__ = ["Regions", "euler_number", "segment", "select_target", "smooth_neighbours"]


@dataclass(frozen=True)
class Regions:
    """The region map.

    Attributes
    ----------
    labels : (H, W) int32 ndarray
        Region label per pixel (1, 2, ... in order of decreasing area); 0 where no region is (invalid
        pixels, and pieces smaller than the minimum area).
    regions : tuple of Region
        ``regions[k].label == k + 1``.
    """

    labels: NDArray[np.int32]
    regions: tuple[Region, ...]

    def __len__(self) -> int:
        return len(self.regions)

    def __iter__(self) -> Iterator[Region]:
        return iter(self.regions)

    def __getitem__(self, k: int) -> Region:
        return self.regions[k]

    @property
    def shape(self) -> tuple[int, int]:
        return self.labels.shape


def smooth_neighbours(
    normals: NDArray[np.floating],
    valid: NDArray[np.bool_],
    max_turn_deg: float,
    other_source: NDArray[np.bool_] | None = None,
    seam_turn_deg: float | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which 4-neighbour pairs are joined: both valid and the normal turns by at most ``max_turn_deg``,
    or by at most ``seam_turn_deg`` between a pixel of ``other_source`` and one not of it.

    Parameters
    ----------
    normals : (H, W, 3) ndarray
        Unit normals (any values where not ``valid``).
    valid : (H, W) bool ndarray
    max_turn_deg : float
    other_source : (H, W) bool ndarray, optional
        Pixels whose normals another sensor gave (:func:`segment`).
    seam_turn_deg : float, optional
        The limit across the seam; default ``max_turn_deg``.

    Returns
    -------
    right : (H, W-1) bool ndarray
        Pixel ``(v, u)`` is joined to ``(v, u+1)``.
    down : (H-1, W) bool ndarray
        Pixel ``(v, u)`` is joined to ``(v+1, u)``.
    """
    n = np.where(valid[..., None], normals, 0.0).astype(np.float64)
    c = np.cos(np.radians(max_turn_deg))
    c_r, c_d = c, c
    if other_source is not None and seam_turn_deg is not None:
        c_seam = np.cos(np.radians(seam_turn_deg))
        c_r = np.where(other_source[:, :-1] != other_source[:, 1:], c_seam, c)
        c_d = np.where(other_source[:-1] != other_source[1:], c_seam, c)
    right = valid[:, :-1] & valid[:, 1:] & (np.einsum("ijk,ijk->ij", n[:, :-1], n[:, 1:]) >= c_r)
    down = valid[:-1] & valid[1:] & (np.einsum("ijk,ijk->ij", n[:-1], n[1:]) >= c_d)
    return right, down


def euler_number(mask: ArrayLike, *, min_hole_area: int = 0) -> int:
    """Euler number of a 4-connected binary region: components minus holes (8-connected background).

    Holes of fewer than ``min_hole_area`` pixels (single invalid pixels inside a surface) are filled first.
    """
    m = np.pad(np.asarray(mask, dtype=bool), 1)
    if min_hole_area > 1:
        holes, n = ndimage.label(~m, structure=np.ones((3, 3), dtype=bool))
        sizes = np.bincount(holes.ravel(), minlength=n + 1)
        small = sizes < min_hole_area
        small[0] = small[holes[0, 0]] = False  # the foreground, and the background around the region
        m = m | small[holes]
    return int(_skimage_euler(m, connectivity=1))


def segment(
    needle: NeedleMap,
    *,
    max_turn_deg: float = 30.0,
    min_area: int = 50,
    min_hole_area: int = 16,
    rim_cos: float = 0.3,
    max_grow: int = 8,
    neck: int = 2,
    other_source: ArrayLike | None = None,
    seam_turn_deg: float = 45.0,
) -> Regions:
    """Cut a needle map into isolated regions of continuous smooth surface.

    Boundaries are where the normal turns by more than ``max_turn_deg`` between neighbouring pixels
    (4-neighbourhood), where the surface is seen at a grazing angle (``|n_z| < rim_cos``: the occluding
    rims, where one part hides another), and where the needle map is invalid (impossible brightness
    triples from mutual illumination, shadows, masked pixels). The connected pieces of what is left are
    the cores of the regions; boundary pixels are then handed back, ring by ring (``max_grow`` rings), to
    a core they join smoothly, so that a region keeps its rim. Pieces of at least ``min_area`` pixels are
    the regions (Ikeuchi et al. 1986, sec. 2.4 step 3).

    Parameters
    ----------
    needle : NeedleMap
    max_turn_deg : float
        Largest turn of the normal between neighbouring pixels within one region, degrees.
    min_area : int
        Smallest region kept, pixels.
    min_hole_area : int
        Holes smaller than this (pixels) do not count in a region's Euler number.
    rim_cos : float
        Pixels whose normal is within ``arccos(rim_cos)`` of perpendicular to the camera axis are
        boundary pixels (0 turns this off).
    max_grow : int
        Rings of boundary pixels handed back to the regions.
    neck : int
        Regions joined only through a bridge narrower than ``2 * neck + 1`` pixels are cut apart there
        (two parts that touch where their normals happen to agree); 0 keeps them joined.
    other_source : (H, W) bool array_like, optional
        Pixels whose normals come from another sensor than their neighbours' (stereo's surface where
        photometric stereo is in shadow, :func:`binpick.pipeline.hybrid.complete_needle_map`).
    seam_turn_deg : float
        Largest turn of the normal across the seam between ``other_source`` pixels and the others: two
        sensors' normals differ by both their errors (on a ring half in a wall's shadow, the turn across
        the seam is 16° median, 45° at the 90th percentile, where the turn within one source is some 4°).

    Returns
    -------
    Regions
        Empty (``len == 0``) when the needle map has no valid pixel.

    Raises
    ------
    InputError
        Not a NeedleMap, or options out of range.

    Notes
    -----
    The paper marks boundary pixels and labels what is left; giving the rims back afterwards keeps the
    pixels where the EGI weighs most (grazing normals) without letting them bridge two parts: a boundary
    pixel joins one region only, so two cores never merge through it.

    Examples
    --------
    >>> import numpy as np
    >>> from binpick.photometric import NeedleMap
    >>> n = np.full((20, 30, 3), np.nan); n[2:18, 2:12] = (0, 0, -1); n[2:18, 16:28] = (0, 0.6, -0.8)
    >>> [r.area for r in segment(NeedleMap.from_normals(n), min_area=10)]
    [192, 160]
    """
    if not isinstance(needle, NeedleMap):
        msg = f"segment needs a NeedleMap, not {type(needle).__name__}; use NeedleMap.from_normals(normals)"
        raise InputError(msg)
    if not 0 < max_turn_deg < 180:
        msg = f"max_turn_deg must be in (0, 180) degrees, got {max_turn_deg}"
        raise InputError(msg)
    if not 0 <= rim_cos < 1 or max_grow < 0:
        msg = f"rim_cos must be in [0, 1) and max_grow >= 0, got {rim_cos} and {max_grow}"
        raise InputError(msg)
    if min_area < 1 or min_hole_area < 0:
        msg = f"min_area must be >= 1 and min_hole_area >= 0, got {min_area} and {min_hole_area}"
        raise InputError(msg)
    if not 0 < seam_turn_deg < 180:
        msg = f"seam_turn_deg must be in (0, 180) degrees, got {seam_turn_deg}"
        raise InputError(msg)
    h, w = needle.shape
    valid = np.asarray(needle.valid, dtype=bool)
    other = None
    if other_source is not None:
        other = np.asarray(other_source, dtype=bool)
        check_shape(other, [h, w], name="other_source")
    right, down = smooth_neighbours(needle.normals, valid, max_turn_deg, other, max(seam_turn_deg, max_turn_deg))
    # Boundary pixels: next to a sharp turn of the normal, or seen at grazing angle (occluding rims).
    sharp_r, sharp_d = valid[:, :-1] & valid[:, 1:] & ~right, valid[:-1] & valid[1:] & ~down
    boundary = np.zeros((h, w), dtype=bool)
    boundary[:, :-1] |= sharp_r
    boundary[:, 1:] |= sharp_r
    boundary[:-1] |= sharp_d
    boundary[1:] |= sharp_d
    with np.errstate(invalid="ignore"):
        boundary |= valid & ~(np.abs(needle.normals[..., 2]) >= rim_cos)
    core = valid & ~boundary
    comp = _components(core, right, down)
    if neck > 0:
        comp = _split_necks(comp, core, right, down, neck, max(1, min_area // 2))
    comp = grow(comp, valid, right, down, max_grow)
    rest = _components(valid & (comp < 0), right, down)
    comp = np.where(rest >= 0, rest + comp.max() + 1, comp).ravel()
    ids, counts = np.unique(comp[comp >= 0], return_counts=True)
    keep = counts >= min_area
    order = np.argsort(-counts[keep], kind="stable")
    kept = ids[keep][order]
    lut = np.zeros(comp.max() + 2 if comp.size else 1, dtype=np.int32)
    lut[kept + 1] = np.arange(1, len(kept) + 1, dtype=np.int32)
    labels = lut[comp + 1].reshape(h, w)
    boxes = ndimage.find_objects(labels)
    regions = tuple(_region(labels, k, boxes[k - 1], min_hole_area) for k in range(1, len(kept) + 1))
    return Regions(labels, regions)


def _split_necks(
    comp: NDArray[np.int64],
    core: NDArray[np.bool_],
    right: NDArray[np.bool_],
    down: NDArray[np.bool_],
    neck: int,
    min_seed: int,
) -> NDArray[np.int64]:
    """Cut regions joined only by a bridge narrower than ``2 * neck + 1`` pixels.

    Two parts that touch where their normals happen to agree join through a thin neck of smooth
    surface. Eroding the region by ``neck`` pixels separates them; every pixel then goes to the nearest
    eroded piece of its own region. A region that erosion does not split is left as it was.
    """
    from scipy.ndimage import binary_erosion, distance_transform_edt, find_objects

    seeds = _components(binary_erosion(core, iterations=neck), right, down)
    out = comp.copy()
    nxt = int(comp.max()) + 1
    boxes = find_objects(comp + 1)
    # a region holds two seeds of min_seed pixels only if it has 2 * min_seed pixels: the many small
    # pieces of a pile's needle map are passed over without a look
    sizes = np.bincount(comp[comp >= 0].ravel(), minlength=len(boxes))
    for k in np.flatnonzero(sizes >= 2 * min_seed):
        box = boxes[k]
        if box is None:
            continue
        inside = comp[box] == k
        sd = np.where(inside, seeds[box], -1)
        ids, counts = np.unique(sd[sd >= 0], return_counts=True)
        ids = ids[counts >= min_seed]
        if len(ids) < 2:
            continue
        is_seed = np.isin(sd, ids)
        _, (iv, iu) = distance_transform_edt(~is_seed, return_indices=True)
        piece = np.searchsorted(ids, sd[iv, iu])
        sub = out[box]
        sub[inside] = nxt + piece[inside]
        nxt += len(ids)
    return out


def _components(mask: NDArray[np.bool_], right: NDArray[np.bool_], down: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Connected components of ``mask`` pixels joined by smooth edges; -1 outside ``mask``."""
    h, w = mask.shape
    r, d = right & mask[:, :-1] & mask[:, 1:], down & mask[:-1] & mask[1:]
    idx = np.arange(h * w).reshape(h, w)
    src = np.concatenate([idx[:, :-1][r], idx[:-1][d]])
    dst = np.concatenate([idx[:, 1:][r], idx[1:][d]])
    graph = sparse.coo_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(h * w, h * w))
    _, comp = connected_components(graph, directed=False)
    return np.where(mask.ravel(), comp, -1).reshape(h, w)


def _region(labels: NDArray[np.int32], k: int, box: tuple[slice, slice], min_hole_area: int) -> Region:
    """Region ``k`` of the label map, ``box`` its bounding slices (``ndimage.find_objects``)."""
    mask = labels == k
    crop = mask[box]
    vv, uu = np.nonzero(crop)
    v0, u0 = box[0].start, box[1].start
    vv, uu = vv + v0, uu + u0
    u1, v1 = box[1].stop - 1, box[0].stop - 1
    return Region(
        label=k,
        mask=mask,
        area=len(uu),
        euler_number=euler_number(crop, min_hole_area=min_hole_area),
        centroid=np.array([uu.mean(), vv.mean()]),
        bbox=np.array([u0, v0, u1, v1], dtype=np.int64),
    )


def select_target(
    regions: Regions,
    model: PartModel | None = None,
    *,
    euler_number: int | None = None,
    heights: ArrayLike | None = None,
    min_area: int = 0,
    max_area: int | None = None,
    area_tie: float = 0.1,
) -> Region:
    """The target region: Euler number that fits the part, then the largest area (sec. 2.4 step 4).

    Parameters
    ----------
    regions : Regions
        From :func:`segment`.
    model : PartModel, optional
        Gives the Euler number wanted (``model.euler_number``: 0 for the torus, 1 otherwise).
    euler_number : int, optional
        The Euler number wanted, instead of the model's; with neither, any Euler number qualifies.
    heights : (H, W) array_like, optional
        Height of the surface per pixel (world z, mm; NaN where unknown). Among qualifying regions whose
        area is within ``area_tie`` of the largest, the topmost (highest median height) wins.
    min_area : int
        Smallest qualifying area, pixels.
    max_area : int, optional
        Largest qualifying area, pixels: a region bigger than one part can look (the floor, a wall's
        rim) is not a part.
    area_tie : float
        Relative area difference treated as a tie.

    Returns
    -------
    Region
        The chosen region, or a falsy :meth:`Region.none` whose ``reason`` says why none qualified.

    Raises
    ------
    InputError
        ``regions`` is not a Regions, or ``heights`` has another shape.

    Examples
    --------
    >>> import numpy as np
    >>> from binpick.photometric import NeedleMap
    >>> target = select_target(segment(NeedleMap.from_normals(np.full((8, 8, 3), np.nan))), euler_number=0)
    >>> bool(target), target.reason
    (False, 'no regions: the needle map has no valid surface of at least the minimum area')
    """
    fits, h, why = _qualifying(regions, model, euler_number, heights, min_area, max_area)
    return _ranked(fits, h, area_tie)[0] if fits else Region.none(regions.shape, why)


def _qualifying(
    regions: Regions, model: PartModel | None, euler_number: int | None, heights: ArrayLike | None,
    min_area: int, max_area: int | None,
) -> tuple[list[Region], NDArray[np.float64] | None, str]:
    """The regions that may be the target (:func:`select_target`'s rules), the heights as an array, and why
    none qualifies when none does."""
    if not isinstance(regions, Regions):
        msg = f"select_target needs the Regions from segment(), got {type(regions).__name__}"
        raise InputError(msg)
    h = None
    if heights is not None:
        h = np.asarray(heights, dtype=np.float64)
        check_shape(h, list(regions.shape), name="heights")
    if len(regions) == 0:
        return [], h, "no regions: the needle map has no valid surface of at least the minimum area"
    want = euler_number if euler_number is not None else (model.euler_number if model is not None else None)
    top = max_area if max_area is not None else np.inf
    fits = [r for r in regions if (want is None or r.euler_number == want) and min_area <= r.area <= top]
    if fits:
        return fits, h, ""
    found = sorted({r.euler_number for r in regions})
    within = f"area in [{min_area}, {top}] px" if max_area is not None else f"area >= {min_area} px"
    return [], h, (
        f"none of the {len(regions)} regions has Euler number {want} and {within} "
        f"(Euler numbers found: {found}, largest area {max(r.area for r in regions)} px)"
    )


def _ranked(fits: list[Region], h: NDArray[np.float64] | None, area_tie: float) -> list[Region]:
    """Largest first; among areas within ``area_tie`` of the largest left, the topmost first."""
    left, out = list(fits), []
    tops: dict[int, float] = {}  # each region's median height, found once (a pile has many ties)

    def top(r: Region) -> float:
        if id(r) not in tops:
            own = h[r.mask]
            tops[id(r)] = float(np.nanmedian(own)) if np.isfinite(own).any() else -np.inf
        return tops[id(r)]

    while left:
        largest = max(r.area for r in left)
        ties = [r for r in left if r.area >= (1 - area_tie) * largest]
        if h is None or len(ties) == 1:
            pick = max(ties, key=lambda r: r.area)
        else:
            pick = ties[int(np.argmax([top(r) for r in ties]))]
        out.append(pick)
        left = [r for r in left if r is not pick]
    return out


def rank_targets(
    regions: Regions,
    model: PartModel | None = None,
    *,
    euler_number: int | None = None,
    heights: ArrayLike | None = None,
    min_area: int = 0,
    max_area: int | None = None,
    area_tie: float = 0.1,
    fallback_area: int | None = None,
) -> list[Region]:
    """Every candidate target, best first: :func:`select_target`'s order, then the fallbacks.

    The regions with the part's Euler number come first, in the order :func:`select_target` would
    choose them one after another. With ``fallback_area``, regions of another Euler number at least
    that large follow, largest first: a doughnut whose hole a neighbour covers has Euler number 1, and
    a planner that finds no grasp on the first target tries the next.

    Returns
    -------
    list of Region
        Empty when nothing qualifies (:func:`select_target` says why).
    """
    fits, h, _ = _qualifying(regions, model, euler_number, heights, min_area, max_area)
    out = _ranked(fits, h, area_tie)
    top = max_area if max_area is not None else np.inf
    if fallback_area is not None:
        taken = {r.label for r in out}
        rest = [r for r in regions if r.label not in taken and max(min_area, fallback_area) <= r.area <= top]
        out += sorted(rest, key=lambda r: -r.area)
    return out

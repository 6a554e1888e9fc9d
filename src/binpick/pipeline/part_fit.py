"""A machined part's whole visible surface and its pose from the stereo surface: the target region grown
over its neighbours on the same part, its measured points, and the attitude settled by ICP.

Segmentation cuts a needle map at every crease, so a part with sharp edges (a nut, a bracket) comes out
as one region per face; one face's EGI cannot fix the attitude. Neighbouring regions whose heights
continue across the shared boundary, and that together fit in the part's image size, are taken as the
same part.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import label

from binpick import egi as egi_mod
from binpick.egi.attitude import Attitude
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform
from binpick.objects.distance_grid import distance_grid
from binpick.objects.model import PartModel
from binpick.photometric.needle import NeedleMap
from binpick.segment.morphology import dilated, filled_holes
from binpick.segment.regionmap import Regions, euler_number
from binpick.segment.regions import Region

__all__ = ["Settled", "camera_points", "enclosed", "explained", "grow_to_part", "part_points", "settle_part"]


def camera_points(
    camera: Camera, heights: NDArray[np.float64], mask: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """``(H, W, 3)`` camera-frame points where each pixel's ray meets the measured world ``heights`` (NaN
    where unknown), mm; with a ``mask``, the ``(N, 3)`` points of its pixels only."""
    rays = camera.grid_rays()
    h = np.asarray(heights, dtype=np.float64)
    if mask is not None:
        rays, h = rays[mask], h[mask]
    down = rays @ camera.pose.rotation[:, 2]  # the rays' world z components (R^T d)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (h - camera.center[2]) / down
    return rays * s[..., None]


def _min_width(vv: NDArray[np.int64], uu: NDArray[np.int64]) -> float:
    """The least width (pixels) of the pixels ``(vv, uu)`` over all directions: across one of their convex
    hull's edges (rotating calipers), a pixel's own width included."""
    hull = cv2.convexHull(np.stack([uu, vv], axis=1).astype(np.float32)).reshape(-1, 2).astype(np.float64)
    if len(hull) < 3:
        return 1.0
    edges = np.roll(hull, -1, axis=0) - hull
    lengths = np.linalg.norm(edges, axis=1)
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)[lengths > 0] / lengths[lengths > 0, None]
    spans = hull @ normals.T
    return float((spans.max(axis=0) - spans.min(axis=0)).min()) + 1.0


def grow_to_part(
    target: Region,
    regions: Regions,
    heights: NDArray[np.float64],
    model: PartModel,
    camera: Camera,
    *,
    max_step: float = 4.0,
    gap: int = 2,
    foreground: NDArray[np.bool_] | None = None,
) -> Region:
    """The target region with every neighbouring region on the same part.

    A neighbour (within ``gap`` pixels) joins when the median height difference across the shared
    boundary is under ``max_step`` mm, or when it lies in a hole of the target and stands in front of it
    (a gear's hub inside its disc's ring: a step stereo sees, but nothing else stands there without
    covering the target), and the union stays within the part's image diameter (its bounding sphere at
    the target's depth); neighbours are taken nearest in height first, repeatedly. With a
    ``foreground`` mask (pixels above the floor and off any height step), its connected component
    through the target is taken first when it fits the part's image diameter: faces too small to be
    regions of their own join too.

    Returns
    -------
    Region
        The union (label of the target), its area, Euler number, centroid and box recomputed.
    """
    h = np.asarray(heights, dtype=np.float64)
    mask = target.mask.copy()
    z_own = camera_points(camera, h, mask)[:, 2]
    z = np.nanmedian(z_own) if np.isfinite(z_own).any() else np.nan
    if not np.isfinite(z):
        return target
    diameter_px = 2 * model.bounding_radius * max(camera.fx, camera.fy) / z
    # every view of the part is narrower than this across some direction: two parts side by side are not
    # (a shaft and the shaft beside it); a tenth and a pixel either side for the regions' ragged edges
    width_px = 1.1 * model.narrow_width * max(camera.fx, camera.fy) / z + 2.0

    def fits(vv: NDArray[np.int64], uu: NDArray[np.int64]) -> bool:
        return bool(len(uu)) and max(np.ptp(uu), np.ptp(vv)) <= diameter_px and _min_width(vv, uu) <= width_px
    labels = regions.labels
    joined = {target.label}
    if foreground is not None:
        comp, _ = label(np.asarray(foreground, dtype=bool) | mask)
        union = np.isin(comp, np.unique(comp[mask])) & (comp > 0)
        vv, uu = np.nonzero(union)
        if fits(vv, uu):
            mask = union
            joined |= {int(x) for x in np.unique(labels[mask]) if x > 0} | {-1}
    # every union taken holds the target and spans at most its diameter, so it lies in this window; a
    # region that reaches the window's edge spans more with the target and is not taken
    x, y, bw, bh = cv2.boundingRect(np.ascontiguousarray(target.mask, dtype=bool).view(np.uint8))
    m = int(np.ceil(diameter_px)) + gap + 2
    win = np.s_[max(y - m, 0) : y + bh - 1 + m + 1, max(x - m, 0) : x + bw - 1 + m + 1]
    labels, h, mask = labels[win], h[win], mask[win]
    while True:
        ring = dilated(mask, gap) & ~mask
        filled = None  # the target's holes, made when a neighbour's step asks
        best = None
        for lab in np.unique(labels[ring]):
            if lab <= 0 or lab in joined:
                continue
            other = labels == lab
            near_other = ring & other
            near_mask = dilated(other, gap) & mask
            known_o, known_m = h[near_other], h[near_mask]
            known_o, known_m = known_o[np.isfinite(known_o)], known_m[np.isfinite(known_m)]
            rise = np.median(known_o) - np.median(known_m) if len(known_o) and len(known_m) else np.nan
            step = abs(rise)
            if not np.isfinite(step):
                continue
            # a face in the target's hole that stands in front of it is the part's own (a hub, a sleeve):
            # anything else there would cover the target too
            if step > max_step:
                if not rise > 0:
                    continue
                filled = filled_holes(mask) if filled is None else filled
                if np.any(other & ~filled):
                    continue
            union = mask | other
            vv, uu = np.nonzero(union)
            if not fits(vv, uu):
                continue
            if best is None or step < best[0]:
                best = (step, lab, union)
        if best is None:
            break
        _, lab, mask = best
        joined.add(int(lab))
    if len(joined) == 1:
        return target
    whole = np.zeros_like(target.mask)
    whole[win] = mask
    mask = whole
    vv, uu = np.nonzero(mask)
    u0, u1, v0, v1 = int(uu.min()), int(uu.max()), int(vv.min()), int(vv.max())
    return replace(
        target,
        mask=mask,
        area=len(uu),
        euler_number=euler_number(mask[v0 : v1 + 1, u0 : u1 + 1], min_hole_area=16),
        centroid=np.array([uu.mean(), vv.mean()]),
        bbox=np.array([u0, v0, u1, v1], dtype=np.int64),
    )


def part_points(
    part: NDArray[np.bool_], foreground: NDArray[np.bool_], heights: NDArray[np.float64], *, floor_height: float = 4.0,
    reach: int = 8, walls: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """The pixels whose measured points the surface fit takes: the ``part`` mask and, within ``reach``
    pixels of it, the pixels connected to it that the ``foreground`` leaves out as beside a height step
    but that stand above ``floor_height`` mm and do not see the bin's ``walls``.

    A thin wall standing towards the camera (a bracket's upright) is a height step on both sides, so the
    foreground loses it; without its points, the part turned over with the wall hidden fits the rest as
    well as the truth.
    """
    part = np.asarray(part, dtype=bool)
    with np.errstate(invalid="ignore"):
        steps = dilated(part, reach) & ~np.asarray(foreground, dtype=bool) & (
            np.asarray(heights) > floor_height)
    if walls is not None:
        steps &= ~np.asarray(walls, dtype=bool)
    comp, _ = label(steps | part)
    return part | (np.isin(comp, np.unique(comp[part])) & steps)


@dataclass(frozen=True)
class Settled:
    """A target's part, attitude and pose from its EGI and the stereo surface.

    Attributes
    ----------
    model : PartModel
        The part recognised (the only one when the catalogue has one entry).
    target : Region
        The target grown over the part's other faces (the EGI's pixels).
    egi : EGI
    attitude : Attitude
        Object-to-camera rotation of the surface fit, settled on its face where ``on_face`` is truthy
        (score: the EGI match's); falsy when nothing fitted.
    pose : RigidTransform or None
        Object-to-world pose of the same.
    recognition : Recognition
    on_face : FaceSettle or None
        How the pose was settled on the target's flat face (falsy, with why, where it was not); None
        when that was not asked or nothing was fitted.
    """

    model: PartModel
    target: Region
    egi: egi_mod.EGI
    attitude: Attitude
    pose: RigidTransform | None
    recognition: egi_mod.Recognition
    on_face: egi_mod.FaceSettle | None = None


def enclosed(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The pixels off ``mask`` that it encloses (its holes)."""
    m = np.asarray(mask, dtype=bool)
    return filled_holes(m) & ~m


def explained(model: PartModel, fit: egi_mod.SurfaceFit, points: NDArray[np.float64], *, within: float = 2.0) -> float:
    """The share of ``points`` (camera frame, mm) within ``within`` mm of the part's surface at the fitted
    pose; 1 for no points."""
    if len(points) == 0:
        return 1.0
    d, _ = distance_grid(model).query((points - fit.translation) @ fit.rotation)
    return float(np.mean(np.abs(np.nan_to_num(d, nan=np.inf)) < within))


def settle_part(
    target: Region,
    regions: Regions,
    needle: NeedleMap,
    heights: NDArray[np.float64],
    foreground: NDArray[np.bool_],
    camera: Camera,
    catalogue: Mapping[str, tuple[PartModel, egi_mod.PrototypeTable]],
    *,
    max_step: float = 4.0,
    floor_height: float = 4.0,
    seen: NeedleMap | None = None,
    walls: NDArray[np.bool_] | None = None,
    min_explained: float = 0.9,
    face_settle: bool = True,
) -> Settled:
    """Which catalogue part the target shows, its attitude and its pose.

    The target is grown over its part's faces (:func:`grow_to_part`, by regions for the EGI and through
    the ``foreground`` for the measured points, with the walls beside it that stereo cut out as height
    steps: :func:`part_points`), then :func:`binpick.egi.recognize` matches every entry by EGI and
    settles each by ICP on the points; the best fit wins. ``seen`` is the whole view's needle map
    (``needle`` may hold the target's pixels only): where it shows a placed part's normal, the part is
    not in free space in front of the measured surface. ``walls``: the pixels that see the bin's walls,
    never taken as the part's. The holes of the target grown by regions are where the camera sees through
    the part: their points are not the part's, and a pose that puts the part's surface there pays as for
    free space. When the fit explains under ``min_explained`` of the target's own points
    (:func:`explained`), the growing took in a neighbour and the fit went to it: the target is fitted
    alone, and that fit kept if it explains more (on the rendered piles looked at, right fits explained
    97-100 %; a bracket and a shaft whose targets grew over a touching neighbour's face explained 74 % and
    61 %, and their targets alone 97 % and 100 %, within 0.4° and 0.9 mm). With ``face_settle``, where the
    target region is one flat face of the part its pose is settled on it (:func:`binpick.egi.settle_on_face`:
    the face's tilt from the measured normals, its turn from its outline).
    """
    seen_normals = np.where((seen if seen is not None else needle).valid[..., None],
                            (seen if seen is not None else needle).normals, np.nan)
    pts = camera_points(camera, heights)
    depth = pts[..., 2]
    own = pts[target.mask]
    own = own[np.isfinite(own).all(axis=1)]

    def recognise(
        size: PartModel, entries: Mapping, *, grow: bool = True
    ) -> tuple[Region, egi_mod.EGI, egi_mod.Recognition]:
        grown = grow_to_part(target, regions, heights, size, camera, max_step=max_step) if grow else target
        wide = grow_to_part(grown, regions, heights, size, camera, max_step=max_step,
                            foreground=foreground) if grow else target
        e = egi_mod.histogram(needle, grown.mask, camera=camera)
        # the camera sees through the part's holes: stereo fills them, the regions do not (the foreground
        # pass would take them in)
        holes = enclosed(grown.mask)
        mask = part_points(wide.mask, foreground, heights, floor_height=floor_height, walls=walls) & ~holes
        obs = pts[mask]
        obs = obs[np.isfinite(obs).all(axis=1)]
        z = float(np.median(obs[:, 2])) if len(obs) else float("nan")
        area = e.total_area * (z / camera.fx) * (z / camera.fy) if np.isfinite(z) else None
        rec = egi_mod.recognize(e, entries, area_mm2=area, euler_number=grown.euler_number,
                                points=obs if len(obs) >= 20 else None, camera=camera, depth=depth,
                                seen=seen_normals, apart=holes)
        return grown, e, rec

    big = max((m for m, _ in catalogue.values()), key=lambda m: m.bounding_radius)
    grown, e, rec = recognise(big, catalogue)
    if rec and rec.fit and catalogue[rec.name][0].bounding_radius < big.bounding_radius:
        # the class was found on the target grown to the largest part's size, which may take in a smaller
        # part's neighbours: its pose is fitted again on the target grown to its own size
        grown2, e2, rec2 = recognise(catalogue[rec.name][0], {rec.name: catalogue[rec.name]})
        if rec2 and rec2.fit:
            grown, e, rec = grown2, e2, replace(rec2, scores=rec.scores)
    share = explained(catalogue[rec.name][0], rec.fit, own) if rec and rec.fit else 1.0
    if share < min_explained:
        # grown over a neighbour that continues it (two shafts side by side), the fit may settle on the
        # neighbour: the target alone then
        alone = recognise(catalogue[rec.name][0], {rec.name: catalogue[rec.name]}, grow=False)
        if alone[2] and alone[2].fit and explained(catalogue[rec.name][0], alone[2].fit, own) > share:
            grown, e, rec = *alone[:2], replace(alone[2], scores=rec.scores)
    model = catalogue[rec.name][0] if rec else big
    if not rec:
        return Settled(model, grown, e, rec.attitude, None, rec)
    fit = rec.fit
    if fit is None or not fit:
        return Settled(model, grown, e, rec.attitude, None, rec)
    # the recognition keeps the fit as costed; the pose is the settled one
    placed = RigidTransform(fit.rotation, fit.translation)
    on_face = None
    if face_settle:
        normals = np.where(needle.valid[..., None], needle.normals, np.nan)
        on_face = egi_mod.settle_on_face(model, fit.rotation, fit.translation, target.mask, normals, camera)
        if on_face:
            placed = RigidTransform(on_face.rotation, on_face.translation)
    pose = camera.pose.inverse() @ placed
    att = Attitude(placed.rotation, rec.attitude.score, rec.attitude.candidates)
    return Settled(model, grown, e, att, pose, rec, on_face)

"""A machined part's whole visible surface and its pose from the stereo surface: the target region grown
over its neighbours on the same part, its measured points, and the attitude settled by ICP.

Segmentation cuts a needle map at every crease, so a part with sharp edges (a nut, a bracket) comes out
as one region per face; one face's EGI cannot fix the attitude. Neighbouring regions whose heights
continue across the shared boundary, and that together fit in the part's image size, are taken as the
same part.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation

from binpick.geometry.camera import Camera
from binpick.objects.model import PartModel
from binpick.segment.regionmap import Regions, euler_number
from binpick.segment.regions import Region

__all__ = ["camera_points", "grow_to_part"]


def camera_points(camera: Camera, heights: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(H, W, 3)`` camera-frame points where each pixel's ray meets the measured world ``heights`` (NaN
    where unknown), mm."""
    rays = camera.pixel_rays(camera.pixel_grid())
    down = rays @ camera.pose.rotation  # world directions of the rays (R^T d)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (np.asarray(heights, dtype=np.float64) - camera.center[2]) / down[..., 2]
    return rays * s[..., None]


def grow_to_part(
    target: Region,
    regions: Regions,
    heights: NDArray[np.float64],
    model: PartModel,
    camera: Camera,
    *,
    max_step: float = 4.0,
    gap: int = 2,
) -> Region:
    """The target region with every neighbouring region on the same part.

    A neighbour (within ``gap`` pixels) joins when the median height difference across the shared
    boundary is under ``max_step`` mm and the union stays within the part's image diameter (its bounding
    sphere at the target's depth); neighbours are taken nearest in height first, repeatedly.

    Returns
    -------
    Region
        The union (label of the target), its area, Euler number, centroid and box recomputed.
    """
    h = np.asarray(heights, dtype=np.float64)
    mask = target.mask.copy()
    pts = camera_points(camera, h)
    z = np.nanmedian(pts[..., 2][mask]) if np.isfinite(pts[..., 2][mask]).any() else np.nan
    if not np.isfinite(z):
        return target
    diameter_px = 2 * model.bounding_radius * max(camera.fx, camera.fy) / z
    labels = regions.labels
    joined = {target.label}
    while True:
        ring = binary_dilation(mask, iterations=gap) & ~mask
        best = None
        for lab in np.unique(labels[ring]):
            if lab <= 0 or lab in joined:
                continue
            other = labels == lab
            near_other = ring & other
            near_mask = binary_dilation(other, iterations=gap) & mask
            step = abs(np.nanmedian(h[near_other]) - np.nanmedian(h[near_mask])) if near_other.any() else np.inf
            if not np.isfinite(step) or step > max_step:
                continue
            union = mask | other
            vv, uu = np.nonzero(union)
            if max(np.ptp(uu), np.ptp(vv)) > diameter_px:
                continue
            if best is None or step < best[0]:
                best = (step, lab, union)
        if best is None:
            break
        _, lab, mask = best
        joined.add(int(lab))
    if len(joined) == 1:
        return target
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

"""The bin the cell knows (``meta['bin']``: a floor at z = 0 centred on the world origin, inner size and
wall height): its walls in the elevation map the planner avoids, and the pixels that see a wall.

A wall's inner face stands high above the floor, so the floor test of segmentation keeps it, and a part
leaning on the wall joins the wall's region: the region is then neither the part nor anything a grasp
should be planned on. The bin's pose is known in a cell (from its calibration, as the cameras' are);
what the camera sees of its walls need not be found from the images.
"""

from __future__ import annotations

import dataclasses
import functools
import json

import cv2
import numpy as np
from numpy.typing import NDArray

from binpick.geometry.camera import Camera
from binpick.prism import ElevationMap

__all__ = ["wall_pixels", "with_bin_walls"]


def with_bin_walls(elevation: ElevationMap, bin_spec: dict | None) -> ElevationMap:
    """The elevation map with the bin's walls, when the bundle knows the bin (``meta['bin']``).

    Stereo rarely measures a wall's thin top, and an unknown cell takes the height of its known
    neighbours, here the floor; a hand coming in at a tilt would then be planned through the wall.
    Every cell that reaches past the bin's inner floor is raised to the wall height: a cell is looked
    up for any point within half a step of its centre, so a cell whose centre is on the floor but whose
    extent crosses a wall's inner face is wall too (else a palm may be planned up to a step into it).
    """
    if not bin_spec:
        return elevation
    lx, ly, h = (float(v) for v in bin_spec["size"])
    ny, nx = elevation.grid.shape
    half = 0.5 * elevation.step
    x = elevation.origin[0] + np.arange(nx) * elevation.step
    y = elevation.origin[1] + np.arange(ny) * elevation.step
    outside = (np.abs(x)[None, :] + half > lx / 2) | (np.abs(y)[:, None] + half > ly / 2)
    grid = np.where(outside, np.fmax(elevation.grid, h), elevation.grid).astype(np.float32)
    return dataclasses.replace(elevation, grid=grid)


def wall_pixels(
    camera: Camera, elevation: ElevationMap, bin_spec: dict | None, *, tolerance: float = 3.0,
    margin: float | None = None,
) -> NDArray[np.bool_]:
    """Pixels of ``camera`` that see the bin's walls (their inner faces and rims) rather than a part.

    A pixel's ray that enters the bin's opening and meets a wall before the floor sees that wall unless
    something inside the bin stands on the ray. The bin's inner volume is convex, so any point of it on
    the ray lies in front of the wall: the measured surface's columns (``elevation``, each cell from the
    floor to its height plus ``tolerance``) are projected into the image, and a wall pixel they cover
    sees a part. A ray that passes outside the opening sees the rim or what lies beyond the bin.

    Parameters
    ----------
    camera : Camera
    elevation : ElevationMap
        The measured surface (without :func:`with_bin_walls`).
    bin_spec : dict or None
        ``{'size': [lx, ly, h]}`` (inner size and wall height, mm); None: no pixel is wall.
    tolerance : float
        Stereo's height noise, mm: a cell this high or lower hides no wall, and a column reaches this
        far above its height.
    margin : float, optional
        Grid cells this close to a wall hold the wall's own measured points and are not read, mm
        (default two grid steps).

    Returns
    -------
    (H, W) bool ndarray
    """
    shape = (camera.height, camera.width)
    if not bin_spec:
        return np.zeros(shape, dtype=bool)
    lx, ly, h = (float(v) for v in bin_spec["size"])
    margin = 2.0 * elevation.step if margin is None else float(margin)
    opening, onto_wall, reach = _rays_into_bin(json.dumps(camera.to_dict(), sort_keys=True), lx, ly, h)
    if not onto_wall.any():
        return ~opening
    seen = _columns_seen(camera, elevation, (lx / 2 - margin, ly / 2 - margin), reach, tolerance)
    return ~opening | (onto_wall & ~seen)


@functools.lru_cache(maxsize=8)
def _rays_into_bin(camera_json: str, lx: float, ly: float, h: float) -> tuple[NDArray, NDArray, float]:
    """Which pixels' rays enter the bin's opening, which of those meet a wall before the floor, and the
    longest horizontal run of such a ray from the opening to its wall (mm). A cell's camera and bin do
    not change from pick to pick: computed once each."""
    camera = Camera.from_dict(json.loads(camera_json))
    c = np.asarray(camera.center, dtype=np.float64)
    r = camera.grid_rays("world")
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = (h - c[2]) / r[..., 2]
        t_floor = -c[2] / r[..., 2]
        t_wall = np.fmin((np.sign(r[..., 0]) * lx / 2 - c[0]) / r[..., 0],
                         (np.sign(r[..., 1]) * ly / 2 - c[1]) / r[..., 1])
    top = c[:2] + t_top[..., None] * r[..., :2]
    opening = (r[..., 2] < 0) & (np.abs(top[..., 0]) < lx / 2) & (np.abs(top[..., 1]) < ly / 2)
    onto_wall = opening & (t_wall < t_floor)
    run = np.linalg.norm(r[..., :2], axis=-1) * (t_wall - t_top)
    reach = float(run[onto_wall].max()) if onto_wall.any() else 0.0
    opening.setflags(write=False)
    onto_wall.setflags(write=False)
    return opening, onto_wall, reach


def _columns_seen(
    camera: Camera, elevation: ElevationMap, inner: tuple[float, float], reach: float, tolerance: float
) -> NDArray[np.bool_]:
    """Pixels that see a column of the measured surface (floor to height) within ``|x| < inner[0]``,
    ``|y| < inner[1]`` and ``reach`` of a wall (no ray onto a wall passes over a cell farther in)."""
    ny, nx = elevation.grid.shape
    x = elevation.origin[0] + np.arange(nx) * elevation.step
    y = elevation.origin[1] + np.arange(ny) * elevation.step
    ax, ay = np.abs(x)[None, :], np.abs(y)[:, None]
    grid = np.nan_to_num(elevation.grid, nan=-np.inf)
    near = (ax > inner[0] - reach) | (ay > inner[1] - reach)
    stand = (ax < inner[0]) & (ay < inner[1]) & near & (grid > tolerance)
    i, j = np.nonzero(stand)
    seen = np.zeros((camera.height, camera.width), dtype=np.uint8)
    if i.size == 0:
        return seen.astype(bool)
    # each column sampled every half grid step up to its height plus the tolerance
    dz = 0.5 * elevation.step
    tops = grid[i, j].astype(np.float64) + tolerance
    counts = np.ceil(tops / dz).astype(np.int64) + 1
    start = np.repeat(np.cumsum(counts) - counts, counts)
    z = np.minimum((np.arange(int(counts.sum())) - start) * dz, np.repeat(tops, counts))
    pts = np.stack([np.repeat(x[j], counts), np.repeat(y[i], counts), z], axis=-1)
    uv = camera.project(pts)
    uv = uv[np.isfinite(uv).all(axis=1)]
    # each point marks the pixels around it: neighbouring cells' points lie up to ~3 px apart
    for du in (np.floor, np.ceil):
        for dv in (np.floor, np.ceil):
            u, v = du(uv[:, 0]).astype(np.int64), dv(uv[:, 1]).astype(np.int64)
            ok = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
            seen[v[ok], u[ok]] = 1
    return cv2.dilate(seen, np.ones((3, 3), np.uint8)).astype(bool)

"""The bin the cell knows (``meta['bin']``: a floor at z = 0 centred on the world origin, inner size and
wall height): its walls in the elevation map the planner avoids, and the pixels that see a wall.

A wall's inner face stands high above the floor, so the floor test of segmentation keeps it, and a part
leaning on the wall joins the wall's region: the region is then neither the part nor anything a grasp
should be planned on. The bin's pose is known in a cell (from its calibration, as the cameras' are);
what the camera sees of its walls need not be found from the images.
"""

from __future__ import annotations

import dataclasses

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
    something stands in front of it: the ray is walked from the opening to the wall, and a measured
    surface (``elevation``, stereo's) within ``tolerance`` below the ray at any point more than
    ``margin`` from the walls is a part in front. A ray that passes outside the opening sees the rim or
    what lies beyond the bin.

    Parameters
    ----------
    camera : Camera
    elevation : ElevationMap
        The measured surface (without :func:`with_bin_walls`).
    bin_spec : dict or None
        ``{'size': [lx, ly, h]}`` (inner size and wall height, mm); None: no pixel is wall.
    tolerance : float
        How far below the ray (mm) a measured surface still occludes the wall (stereo's noise).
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
    c = np.asarray(camera.center, dtype=np.float64)
    r = camera.pose.inverse().apply_vectors(camera.pixel_rays(camera.pixel_grid())).reshape(-1, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = (h - c[2]) / r[:, 2]
        t_floor = -c[2] / r[:, 2]
        t_x = np.where(r[:, 0] != 0, (np.sign(r[:, 0]) * lx / 2 - c[0]) / r[:, 0], np.inf)
        t_y = np.where(r[:, 1] != 0, (np.sign(r[:, 1]) * ly / 2 - c[1]) / r[:, 1], np.inf)
    top = c[:2] + t_top[:, None] * r[:, :2]
    opening = (r[:, 2] < 0) & (np.abs(top[:, 0]) < lx / 2) & (np.abs(top[:, 1]) < ly / 2)
    t_wall = np.minimum(t_x, t_y)
    onto_wall = opening & (t_wall < t_floor)
    wall = ~opening
    idx = np.flatnonzero(onto_wall)
    if idx.size:
        # samples half a grid step apart along the longest horizontal run from the opening to a wall
        run = np.linalg.norm(r[idx, :2], axis=1) * (t_wall[idx] - t_top[idx])
        s = np.linspace(0.0, 1.0, int(np.clip(np.ceil(2.0 * run.max() / elevation.step), 2, 400)))
        for k in range(0, idx.size, 8192):  # in chunks: a full-size image's wall band at once is ~100 MB
            i = idx[k : k + 8192]
            t = t_top[i, None] + s[None, :] * (t_wall[i] - t_top[i])[:, None]
            p = c + t[..., None] * r[i, None, :]
            inner = (np.abs(p[..., 0]) < lx / 2 - margin) & (np.abs(p[..., 1]) < ly / 2 - margin)
            z = elevation.sample(p[..., :2])
            wall[i] = ~(inner & (z >= p[..., 2] - tolerance)).any(axis=1)
    return wall.reshape(shape)

"""Constructed elevation maps for the grasp tests: a torus on a floor, with blocks and walls as obstacles."""

from __future__ import annotations

import numpy as np

import binpick as bp
from binpick.bench.constructed_piles import render_heights
from binpick.geometry import RigidTransform, axis_angle
from binpick.prism.maps import ElevationMap

STEP = 1.0
SIZE = 201  # cells; the map spans 0..200 mm in x and y
CENTRE = np.array([100.0, 100.0])


def torus_pose(tilt_deg: float = 0.0, *, axis: tuple[float, float, float] = (0.0, 1.0, 0.0),
               xy: np.ndarray = CENTRE) -> RigidTransform:
    """Pose of the default torus resting on the floor (z = 0) with its axis tilted by ``tilt_deg``."""
    model = bp.objects.torus()
    rot = axis_angle(axis, np.radians(tilt_deg)) if tilt_deg else np.eye(3)
    lowest = float(np.min((model.mesh.vertices @ rot.T)[:, 2]))
    return RigidTransform(rot, [xy[0], xy[1], -lowest])


def torus_grid(pose: RigidTransform) -> np.ndarray:
    """(SIZE, SIZE) height field of the default torus at ``pose`` on the floor."""
    mesh = bp.objects.torus().mesh.copy()
    mesh.apply_transform(pose.matrix())
    return render_heights([mesh], np.zeros(2), STEP, (SIZE, SIZE))


def cell_xy() -> tuple[np.ndarray, np.ndarray]:
    """World x and y of every cell centre, each (SIZE, SIZE)."""
    y, x = np.mgrid[0:SIZE, 0:SIZE] * STEP
    return x, y


def add_block(grid: np.ndarray, x0: float, x1: float, y0: float, y1: float, height: float) -> np.ndarray:
    """Raise the cells with ``x0 <= x <= x1`` and ``y0 <= y <= y1`` to at least ``height``."""
    x, y = cell_xy()
    inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    out = grid.copy()
    out[inside] = np.maximum(out[inside], height)
    return out


def add_wall(grid: np.ndarray, centre: np.ndarray, r0: float, r1: float, height: float) -> np.ndarray:
    """Raise a ring of cells between radii ``r0`` and ``r1`` about ``centre`` to at least ``height``."""
    x, y = cell_xy()
    rho = np.hypot(x - centre[0], y - centre[1])
    inside = (rho >= r0) & (rho <= r1)
    out = grid.copy()
    out[inside] = np.maximum(out[inside], height)
    return out


def elevation(grid: np.ndarray) -> ElevationMap:
    return ElevationMap.from_grid(grid, np.zeros(2), STEP)


def fig19_scene() -> tuple[ElevationMap, RigidTransform]:
    """Fig. 19: a tilted doughnut whose highest rim has a tall neighbour right beside it.

    The torus is tilted 25° about world y, so its highest rim lies towards -x; a block 45 mm tall
    stands just beyond that rim. The simple strategy grips there and collides; elsewhere around the
    ring the fingers are free.
    """
    pose = torus_pose(25.0)
    grid = torus_grid(pose)
    cx, cy = CENTRE
    grid = add_block(grid, cx - 60.0, cx - 41.0, cy - 20.0, cy + 20.0, 45.0)
    return elevation(grid), pose


def fig23_scene() -> tuple[ElevationMap, RigidTransform]:
    """Fig. 23: a flat doughnut ringed by obstacles taller than its mid-plane all round.

    A wall 14 mm tall (the mid-plane is at 10 mm, the top at 20 mm) runs all round from 43 to 70 mm
    from the centre, so no finger can get down beside the rim with the approach along the axis;
    tilting the hand to come from above the hole (beta > 0) keeps the outer finger above the wall.
    """
    pose = torus_pose(0.0)
    grid = add_wall(torus_grid(pose), CENTRE, 43.0, 70.0, 14.0)
    return elevation(grid), pose

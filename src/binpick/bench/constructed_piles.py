"""Constructed height fields for testing and benchmarking the grasp planner without the renderer.

A part's world height field is found by casting vertical rays at its mesh (trimesh, embree); a pile
is built by dropping parts one by one onto the height field of those before, each coming to rest
where its underside first touches (no physics: the parts keep their random attitudes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.geometry.transforms import RigidTransform, axis_angle
from binpick.grasp.placement import part_surfaces
from binpick.objects.model import PartModel
from binpick.prism.maps import ElevationMap

__all__ = ["Pile", "drop_pile", "part_surfaces", "render_heights"]


def render_heights(
    meshes: list[trimesh.Trimesh], origin: NDArray, step: float, shape: tuple[int, int], *, floor: float = 0.0
) -> NDArray[np.float64]:
    """(Ny, Nx) world height field of world-frame meshes on a floor at ``floor``, mm."""
    grid = np.full(shape, float(floor))
    for m in meshes:
        top, _ = part_surfaces(m, origin, step, shape)
        grid = np.fmax(grid, top)
    return grid


@dataclass(frozen=True)
class Pile:
    """A constructed pile of parts.

    Attributes
    ----------
    elevation : ElevationMap
        The true world height field.
    poses : tuple of RigidTransform
        Object-to-world pose of each part, in drop order.
    visible : (N,) ndarray
        Share of each part's top surface cells that are the topmost surface of the pile.
    """

    elevation: ElevationMap
    poses: tuple[RigidTransform, ...]
    visible: NDArray[np.float64]


def drop_pile(
    model: PartModel,
    n_parts: int,
    *,
    seed: int | np.random.Generator = 0,
    size: float = 200.0,
    step: float = 1.0,
    tilt_deg: float = 30.0,
    max_rest: float = 30.0,
    tries: int = 20,
) -> Pile:
    """Drop ``n_parts`` copies of ``model`` at random onto a square bin floor ``size`` mm across.

    Each part gets a uniform random turn about the vertical, a tilt of its axis (object z) from the
    vertical with a half-normal spread ``tilt_deg``, a random position inside the bin (kept a
    bounding radius from the edges), and comes to rest at the lowest height where it lies on the
    floor or the parts below it. A part whose underside would rest higher than ``max_rest`` mm is
    tried elsewhere, up to ``tries`` spots, as if it slid off the stack.
    """
    if n_parts < 1 or size <= 0 or step <= 0:
        msg = f"drop_pile needs n_parts >= 1, size > 0 and step > 0, got {n_parts}, {size}, {step}"
        raise InputError(msg)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = int(np.ceil(size / step)) + 1
    shape = (n, n)
    origin = np.zeros(2)
    grid = np.zeros(shape)
    rad = model.bounding_radius
    poses = []
    tops = []
    for _ in range(n_parts):
        tilt = min(abs(rng.normal(0.0, np.radians(tilt_deg))), np.radians(80.0))
        azim = rng.uniform(0, 2 * np.pi)
        spin = rng.uniform(0, 2 * np.pi)
        rot = axis_angle([np.cos(azim), np.sin(azim), 0.0], tilt) @ axis_angle([0, 0, 1.0], spin)
        # Parts slide off tall stacks: of a few random spots, take the first low enough, else the lowest.
        best = None
        for _ in range(tries):
            xy = rng.uniform(rad, size - rad, 2) if size > 2 * rad else np.full(2, size / 2)
            mesh = model.mesh.copy()
            mesh.apply_transform(RigidTransform(rot, [xy[0], xy[1], 0.0]).matrix())
            top, bottom = part_surfaces(mesh, origin, step, shape)
            ok = np.isfinite(bottom)
            z = float(np.max(grid[ok] - bottom[ok])) if ok.any() else 0.0
            if best is None or z < best[0]:
                best = (z, xy, top)
            if z + float(np.nanmin(bottom)) <= max_rest:
                break
        z, xy, top = best
        grid = np.fmax(grid, top + z)
        poses.append(RigidTransform(rot, [xy[0], xy[1], z]))
        tops.append(top + z)
    visible = np.array([
        np.mean(np.abs(t[np.isfinite(t)] - grid[np.isfinite(t)]) < 0.5 * step) if np.isfinite(t).any() else 0.0
        for t in tops
    ])
    return Pile(ElevationMap.from_grid(grid, origin, step), tuple(poses), visible)

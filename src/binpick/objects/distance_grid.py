"""A part's signed distance to its surface, sampled on a grid about it with the direction away from the
nearest surface point: nearest-point queries of many points at once as array lookups, for the surface
fit's ICP, instead of tree searches."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from functools import cache

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from binpick._cache import cache_dir, save_npz
from binpick.objects._grid_kernels import grid_query
from binpick.objects.model import PartModel

__all__ = ["DistanceGrid", "distance_grid"]


@dataclass(frozen=True, eq=False)
class DistanceGrid:
    """The signed distance field of a part and its gradient at the centres of a cubic grid.

    Attributes
    ----------
    origin : (3,) ndarray
        Object-frame centre of voxel ``(0, 0, 0)``, mm.
    spacing : float
        Voxel edge, mm.
    distance : (I, J, K) ndarray of float32
        Signed distance of each voxel centre from the surface, mm, positive outside.
    direction : (I, J, K, 3) ndarray of float32
        Unit gradient of the distance there: the outward normal of the nearest surface point.
    """

    origin: NDArray[np.float64]
    spacing: float
    distance: NDArray[np.float32]
    direction: NDArray[np.float32]

    def query(self, points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Signed distance (mm, positive outside; NaN off the grid) and outward unit normal (zero off the
        grid) of the nearest surface point for ``(N, 3)`` object-frame points.

        Both are interpolated trilinearly between the voxel centres (exact beside a flat face, and
        continuous, so an ICP on them has no steps to stop on); the nearest surface point is
        ``points - distance * normal``.
        """
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        return grid_query(self.origin, self.spacing, self.distance, self.direction, p)


def distance_grid(
    model: PartModel, *, spacing: float = 1.0, margin: float = 15.0, cache: bool = True
) -> DistanceGrid:
    """The part's :class:`DistanceGrid` over its bounding box grown by ``margin`` mm, built once per mesh
    and parameters (about a second for a catalogue part) and kept in memory; with ``cache``, also on disk
    in ``cache_dir('grids')`` by the mesh hash and the parameters, so that a new process (a ``binpick run``)
    reads it in milliseconds.

    Voxels within 4 mm of the surface take their nearest point from 200 000 random surface samples (0.2
    mm apart on a catalogue part), the others from 4000; beside a face the distance is that to the
    face's plane, so the samples' spacing does not show in it.
    """
    return _grid(model.mesh_hash, model.mesh, float(spacing), float(margin), bool(cache))


_FORMAT = 1  # bump when the grid's construction changes, so that cached grids are built again


@cache
def _grid(mesh_key: str, mesh: trimesh.Trimesh, spacing: float, margin: float, on_disk: bool) -> DistanceGrid:
    path = cache_dir("grids") / f"{mesh_key}_{spacing:g}_{margin:g}_v{_FORMAT}.npz" if on_disk else None
    if path is not None and path.exists():
        try:
            with np.load(path) as z:
                return DistanceGrid(z["origin"], float(z["spacing"]), z["distance"], z["direction"])
        except (OSError, ValueError, KeyError, zipfile.BadZipFile):
            pass  # unreadable (another binpick's format, a damaged disk): built again and rewritten
    grid = _build(mesh, spacing, margin)
    if path is not None:
        save_npz(path, {"origin": grid.origin, "spacing": grid.spacing, "distance": grid.distance,
                        "direction": grid.direction})
    return grid


def _build(mesh: trimesh.Trimesh, spacing: float, margin: float) -> DistanceGrid:
    lo, hi = np.asarray(mesh.bounds, dtype=np.float64)
    axes = [np.arange(lo[i] - margin, hi[i] + margin + spacing, spacing) for i in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(0)
    coarse, coarse_faces = trimesh.sample.sample_surface_even(mesh, 4000, seed=rng)
    d, j = cKDTree(coarse).query(centres)
    foot = np.asarray(coarse)[j]
    normal = np.asarray(mesh.face_normals)[coarse_faces][j]
    # a tree of dense samples is slow for far points (many leaves nearly as far), so only the band near
    # the surface asks it, within a bound
    band = np.flatnonzero(d < 4.0)
    dense, dense_faces = trimesh.sample.sample_surface(mesh, 200_000, seed=rng)
    d_b, j_b = cKDTree(dense).query(centres[band], distance_upper_bound=4.0 + 2 * spacing)
    found = np.isfinite(d_b)
    foot[band[found]] = np.asarray(dense)[j_b[found]]
    normal[band[found]] = np.asarray(mesh.face_normals)[dense_faces][j_b[found]]
    off = centres - foot
    length = np.linalg.norm(off, axis=1)
    along = np.einsum("ij,ij->i", off, normal)
    # the side of the nearest sample's face is wrong inside beside a concave edge: ask the mesh (ray tests)
    sign = np.where(along < 0, -1.0, 1.0)
    sign[band] = np.where(mesh.contains(centres[band]), -1.0, 1.0)
    # beside a face (the offset along its normal, or the point on the surface) the plane gives the
    # distance exactly; beyond an edge or a corner the offset's own direction is the gradient
    flat = (sign * along >= 0.95 * length) | (length < 0.25 * spacing)
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.where(flat[:, None], normal, sign[:, None] * off / length[:, None])
    distance = np.where(flat, along, sign * length)
    shape = tuple(len(a) for a in axes)
    return DistanceGrid(
        np.array([a[0] for a in axes]), spacing, distance.reshape(shape).astype(np.float32),
        direction.reshape(*shape, 3).astype(np.float32),
    )

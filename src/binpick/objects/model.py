"""The part model: triangle mesh, symmetry and physics collision shape of one kind of part."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
import trimesh
from numpy.typing import NDArray

from binpick.objects.symmetry import Symmetry

__all__ = ["CollisionGeom", "PartModel", "mesh_hash"]

GeomKind = Literal["capsule", "cylinder", "box", "sphere", "mesh"]


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """First 16 hex digits of the SHA-256 of a mesh's vertices (float64) and faces (int64)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class CollisionGeom:
    """One convex piece of a part's collision shape, in the object frame (mm).

    Attributes
    ----------
    kind : {'capsule', 'cylinder', 'box', 'sphere', 'mesh'}
    size : (3,) ndarray
        MuJoCo's ``size`` for the kind: capsule and cylinder ``(radius, half_length, 0)``; box half
        extents; sphere ``(radius, 0, 0)``; unused for a mesh.
    pos : (3,) ndarray
        Centre of the piece.
    quat : (4,) ndarray
        Orientation ``(w, x, y, z)``; a capsule or cylinder runs along the piece's z axis.
    vertices : (V, 3) ndarray or None
        The convex hull's vertices, for ``kind == 'mesh'``.
    """

    kind: GeomKind
    size: NDArray[np.float64]
    pos: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    quat: NDArray[np.float64] = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    vertices: NDArray[np.float64] | None = None


@dataclass(frozen=True, eq=False)
class PartModel:
    """A kind of part: what the simulator drops, renders and grasps, and what the vision stages match.

    The object frame has its origin at the part's natural centre (the torus's centre, the box's
    centroid) and, for parts of revolution, the axis along z.

    Attributes
    ----------
    name : str
        ``'torus'``, ``'cylinder'``, ``'box'``, ``'sphere'`` or a mesh's name.
    params : dict
        What builds the part again (``spec()``); dimensions in mm.
    mesh : trimesh.Trimesh
        Watertight triangle mesh in the object frame, mm, outward normals.
    symmetry : Symmetry
    collision : tuple of CollisionGeom
        Convex pieces for physics.
    euler_number : int or None
        Euler number of the part's silhouette seen face-on (torus 0, others 1); segmentation uses it.
        None for a part whose through-holes show from some views and not from others (a nut, a
        bracket): then a target region of any Euler number qualifies.
    """

    name: str
    params: dict
    mesh: trimesh.Trimesh
    symmetry: Symmetry
    collision: tuple[CollisionGeom, ...]
    euler_number: int | None = 1

    @cached_property
    def mesh_hash(self) -> str:
        """SHA-256 of the mesh's vertices and faces: the key of everything cached about this part."""
        return mesh_hash(self.mesh)

    @property
    def bounding_radius(self) -> float:
        """Radius (mm) of the smallest origin-centred sphere holding the part."""
        return float(np.linalg.norm(self.mesh.vertices, axis=1).max())

    @cached_property
    def narrow_width(self) -> float:
        """A width (mm) that every view of the part is narrower than across some direction: the diagonal
        of the two shorter sides of its oriented bounding box (a view's width across the direction at
        right angles to the box's longest side is at most that)."""
        sides = np.sort(np.asarray(self.mesh.bounding_box_oriented.primitive.extents, dtype=np.float64))
        return float(np.hypot(sides[0], sides[1]))

    def spec(self) -> dict:
        """JSON description from which :func:`binpick.objects.from_spec` rebuilds the model."""
        if "catalogue" in self.params:
            return {"kind": "catalogue", "name": self.params["catalogue"]}
        return {"kind": self.name if self.name in ("torus", "cylinder", "box", "sphere") else "mesh", **self.params}

    def __repr__(self) -> str:
        n, c = len(self.mesh.faces), len(self.collision)
        return f"PartModel({self.name!r}, {self.params}, {n} triangles, {c} collision pieces)"

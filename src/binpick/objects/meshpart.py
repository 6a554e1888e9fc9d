"""Any watertight mesh as a part: loaded with trimesh, checked, split into convex pieces with CoACD."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import trimesh

from binpick._cache import cache_dir
from binpick.errors import MeshError
from binpick.objects.model import CollisionGeom, PartModel, mesh_hash
from binpick.objects.symmetry import Symmetry

__all__ = ["check_mesh", "convex_decomposition", "from_file", "from_mesh"]

log = logging.getLogger(__name__)


def check_mesh(mesh: trimesh.Trimesh, *, name: str = "mesh") -> None:
    """Refuse a mesh that cannot be a solid part, saying which test failed.

    Raises
    ------
    MeshError
        Empty; non-finite vertices; degenerate (zero-area) faces; not watertight (holes: open edges);
        inconsistent winding; non-positive volume.
    """
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        msg = f"{name} has no triangles; give a closed triangle mesh (STL, OBJ or PLY)"
        raise MeshError(msg)
    if not np.isfinite(mesh.vertices).all():
        msg = f"{name} has non-finite vertex coordinates; repair the file"
        raise MeshError(msg)
    areas = mesh.area_faces
    tiny = int(np.sum(areas <= 1e-12 * max(mesh.area, 1e-300)))
    if tiny:
        msg = (
            f"{name} is degenerate: {tiny} of {len(areas)} triangles have zero area; "
            "remove them (trimesh: mesh.update_faces(mesh.nondegenerate_faces()))"
        )
        raise MeshError(msg)
    if not mesh.is_watertight:
        edges = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
        msg = (
            f"{name} is not watertight: {len(edges)} open edges (holes); "
            "close the holes (e.g. trimesh.repair.fill_holes) or export a solid"
        )
        raise MeshError(msg)
    if not mesh.is_winding_consistent:
        msg = f"{name} has inconsistent triangle winding; fix it (trimesh.repair.fix_winding) before use"
        raise MeshError(msg)
    if mesh.volume <= 0:
        msg = f"{name} encloses volume {mesh.volume:.3g} mm^3 <= 0 (normals point inwards?); invert its faces"
        raise MeshError(msg)


def convex_decomposition(mesh: trimesh.Trimesh, *, threshold: float = 0.05, seed: int = 0) -> list[np.ndarray]:
    """Convex pieces of ``mesh`` by CoACD (Wei et al. 2022), cached on disk by the mesh's hash.

    Returns
    -------
    list of (V, 3) ndarray
        Vertices of each convex piece, object frame, mm.
    """
    import coacd  # deferred: only meshes of arbitrary shape need it

    path = cache_dir("coacd") / f"{mesh_hash(mesh)}_{threshold:g}_{seed}.npz"
    if path.exists():
        with np.load(path) as z:
            return [z[k] for k in sorted(z.files, key=lambda s: int(s[1:]))]
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), threshold=threshold, seed=seed
    )
    pieces = [np.asarray(v, dtype=np.float64) for v, _ in parts]
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **{f"p{i}": p for i, p in enumerate(pieces)})
    tmp.replace(path)
    return pieces


def from_mesh(
    mesh: trimesh.Trimesh, *, name: str = "mesh", center: bool = True, source: str | None = None
) -> PartModel:
    """A part from a watertight trimesh (mm). ``center`` moves the centre of mass to the origin."""
    check_mesh(mesh, name=name)
    mesh = mesh.copy()
    if center:
        mesh.apply_translation(-mesh.center_mass)
    pieces = convex_decomposition(mesh)
    geoms = tuple(CollisionGeom("mesh", np.zeros(3), vertices=p) for p in pieces)
    params: dict = {"name": name}
    if source is not None:
        params["path"] = source
    euler = 1 if mesh.euler_number == 2 else 0
    return PartModel(name, params, mesh, Symmetry.none(), geoms, euler_number=euler)


def from_file(path: str | Path, *, scale: float = 1.0) -> PartModel:
    """Load a watertight STL, OBJ or PLY mesh (units: mm after ``scale``) as a part.

    Raises
    ------
    MeshError
        The file is missing or unreadable, or the mesh fails :func:`check_mesh`.
    """
    p = Path(path)
    if not p.is_file():
        msg = f"mesh file {p} does not exist"
        raise MeshError(msg)
    try:
        mesh = trimesh.load(p, force="mesh", process=True)
    except Exception as e:
        msg = f"cannot read mesh {p}: {e}"
        raise MeshError(msg) from e
    if not isinstance(mesh, trimesh.Trimesh):
        msg = f"{p} holds no triangle mesh"
        raise MeshError(msg)
    if scale != 1.0:
        mesh.apply_scale(scale)
    return from_mesh(mesh, name=p.stem, source=str(p.resolve()))

"""Any watertight mesh as a part: loaded with trimesh, checked, split into convex pieces with CoACD."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import trimesh

from binpick._cache import cache_dir, save_npz
from binpick.errors import MeshError
from binpick.objects.intersections import self_intersections
from binpick.objects.model import CollisionGeom, PartModel, mesh_hash
from binpick.objects.step import STEP_SUFFIXES, load_step
from binpick.objects.symmetry_search import find_symmetry
from binpick.objects.units import check_size, unit_scale

__all__ = ["MESH_SUFFIXES", "check_mesh", "convex_decomposition", "from_file", "from_mesh"]

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", *STEP_SUFFIXES)

log = logging.getLogger(__name__)


def check_mesh(mesh: trimesh.Trimesh, *, name: str = "mesh") -> None:
    """Refuse a mesh that cannot be a solid part, saying which test failed.

    Raises
    ------
    MeshError
        Empty; non-finite vertices; degenerate (zero-area) faces; not watertight (holes: open edges);
        inconsistent winding; non-positive volume; self-intersecting (triangles that cross each other).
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
    crossing = self_intersections(mesh)
    if len(crossing):
        where = np.round(mesh.triangles_center[crossing[0, 0]], 2).tolist()
        msg = (
            f"{name} intersects itself: {len(crossing)} pairs of triangles cross (the first near {where} mm); "
            "merge the overlapping bodies into one solid (a boolean union in CAD, or trimesh.boolean.union)"
        )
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
    save_npz(path, {f"p{i}": p for i, p in enumerate(pieces)})
    return pieces


def from_mesh(
    mesh: trimesh.Trimesh,
    *,
    name: str = "mesh",
    center: bool = True,
    source: str | None = None,
    symmetry_tol: float = 0.01,
    params: dict | None = None,
    collision: list[np.ndarray] | None = None,
) -> PartModel:
    """A part from a watertight trimesh (mm). ``center`` moves the centre of mass to the origin.

    The part's symmetry is found from the mesh (:func:`~binpick.objects.symmetry_search.find_symmetry`,
    within ``symmetry_tol`` of the bounding diagonal); attitudes are compared modulo it. ``params``
    go into the model's :attr:`~PartModel.params` (and so its spec). ``collision`` gives the physics
    shape as convex pieces' vertices in the mesh's frame; without it the mesh is split by CoACD.
    """
    check_mesh(mesh, name=name)
    mesh = mesh.copy()
    shift = -np.asarray(mesh.center_mass) if center else np.zeros(3)
    mesh.apply_translation(shift)
    if collision is None:
        pieces = convex_decomposition(mesh)
    else:
        pieces = [np.asarray(p, dtype=np.float64) + shift for p in collision]
    geoms = tuple(CollisionGeom("mesh", np.zeros(3), vertices=p) for p in pieces)
    params = {"name": name, **(params or {})}
    if source is not None:
        params["path"] = source
    # a solid without through-holes (genus 0) shows a simply connected silhouette; one with them shows
    # its holes from some views only
    euler = 1 if mesh.euler_number == 2 else None
    sym = find_symmetry(mesh, tol=symmetry_tol)
    return PartModel(name, params, mesh, sym, geoms, euler_number=euler)


def from_file(path: str | Path, *, units: str = "mm", scale: float = 1.0) -> PartModel:
    """Load a watertight STL, OBJ, PLY or STEP part file as a part, in mm.

    Parameters
    ----------
    path : str or Path
        STEP (``.step``, ``.stp``) needs the optional build123d (``pip install 'binpick[cad]'``).
    units : {'mm', 'cm', 'm', 'inch'}
        The file's length unit. A part under 2 mm or over 2 m across once read warns
        (:class:`~binpick.objects.units.UnitsWarning`) naming the unit it is likely in.
    scale : float
        A further factor (e.g. a drawing's scale).

    Raises
    ------
    MeshError
        The file is missing or unreadable, or the mesh fails :func:`check_mesh`.
    InputError
        Unknown unit.
    """
    factor = unit_scale(units) * float(scale)
    p = Path(path)
    if not p.is_file():
        msg = f"mesh file {p} does not exist"
        raise MeshError(msg)
    if p.suffix.lower() in STEP_SUFFIXES:
        mesh = load_step(p)
    else:
        try:
            mesh = trimesh.load(p, force="mesh", process=True)
        except Exception as e:
            msg = f"cannot read mesh {p}: {e}"
            raise MeshError(msg) from e
    if not isinstance(mesh, trimesh.Trimesh):
        msg = f"{p} holds no triangle mesh"
        raise MeshError(msg)
    if factor != 1.0:
        mesh.apply_scale(factor)
    if len(mesh.vertices):
        check_size(float(np.ptp(mesh.vertices, axis=0).max()), units, name=p.name)
    model = from_mesh(mesh, name=p.stem, source=str(p.resolve()))
    if units != "mm" or scale != 1.0:
        extra = {"units": units} if scale == 1.0 else {"units": units, "scale": float(scale)}
        model = dataclasses.replace(model, params={**model.params, **extra})
    return model

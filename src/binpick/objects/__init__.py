"""Part models: the torus (the paper's doughnut), cylinder, box, sphere and any watertight mesh."""

from __future__ import annotations

from binpick.errors import InputError
from binpick.objects.meshpart import check_mesh, convex_decomposition, from_file, from_mesh
from binpick.objects.model import CollisionGeom, PartModel
from binpick.objects.primitives import box, cylinder, sphere, torus, torus_mesh
from binpick.objects.symmetry import Symmetry

__all__ = [
    "CollisionGeom",
    "PartModel",
    "Symmetry",
    "box",
    "check_mesh",
    "convex_decomposition",
    "cylinder",
    "from_file",
    "from_mesh",
    "from_spec",
    "get",
    "sphere",
    "torus",
    "torus_mesh",
]

_BUILTIN = {"torus": torus, "cylinder": cylinder, "box": box, "sphere": sphere}


def get(name: str | PartModel) -> PartModel:
    """A part model by name (``'torus'``, ``'cylinder'``, ``'box'``, ``'sphere'``) or a mesh file path."""
    if isinstance(name, PartModel):
        return name
    if name in _BUILTIN:
        return _BUILTIN[name]()
    if name.lower().endswith((".stl", ".obj", ".ply", ".off", ".glb")):
        return from_file(name)
    msg = f"unknown part model {name!r}; use one of {sorted(_BUILTIN)} or a path to an STL/OBJ/PLY mesh"
    raise InputError(msg)


def from_spec(spec: dict) -> PartModel:
    """Rebuild a part model from :meth:`PartModel.spec`."""
    s = dict(spec)
    kind = s.pop("kind", None)
    if kind == "mesh":
        if "path" not in s:
            msg = f"mesh part spec {spec} has no 'path'"
            raise InputError(msg)
        return from_file(s["path"])
    if kind not in _BUILTIN:
        msg = f"unknown part kind {kind!r} in spec {spec}; use one of {sorted(_BUILTIN)} or 'mesh'"
        raise InputError(msg)
    return _BUILTIN[kind](**s)

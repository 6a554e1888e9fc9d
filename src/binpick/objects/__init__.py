"""Part models: the torus (the paper's doughnut), cylinder, box, sphere and any watertight mesh."""

from __future__ import annotations

from binpick.errors import InputError
from binpick.objects.catalogue import ALIASES, CATALOGUE, catalogue_names, catalogue_part
from binpick.objects.meshpart import MESH_SUFFIXES, check_mesh, convex_decomposition, from_file, from_mesh
from binpick.objects.model import CollisionGeom, PartModel
from binpick.objects.primitives import box, cylinder, sphere, torus, torus_mesh
from binpick.objects.symmetry import Symmetry
from binpick.objects.units import UNITS, UnitsWarning

__all__ = [
    "UNITS",
    "CollisionGeom",
    "PartModel",
    "Symmetry",
    "UnitsWarning",
    "box",
    "catalogue_names",
    "catalogue_part",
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


def get(name: str | PartModel, *, units: str = "mm") -> PartModel:
    """A part model by name (``'torus'``, ``'cylinder'``, ``'box'``, ``'sphere'``, a catalogue part such as
    ``'bracket'``) or a part file's path.

    ``units`` is the file's length unit (``'mm'``, ``'cm'``, ``'m'``, ``'inch'``); see :func:`from_file`.
    """
    if isinstance(name, PartModel):
        return name
    if name in _BUILTIN:
        return _BUILTIN[name]()
    if name in CATALOGUE or name in ALIASES:
        return catalogue_part(name)
    if name.lower().endswith(MESH_SUFFIXES):
        return from_file(name, units=units)
    msg = (
        f"unknown part model {name!r}; use one of {sorted(_BUILTIN)}, a catalogue part "
        f"({', '.join(CATALOGUE)}) or a path to an STL/OBJ/PLY/STEP file"
    )
    raise InputError(msg)


def from_spec(spec: dict) -> PartModel:
    """Rebuild a part model from :meth:`PartModel.spec`."""
    s = dict(spec)
    kind = s.pop("kind", None)
    if kind == "mesh":
        if "path" not in s:
            msg = f"mesh part spec {spec} has no 'path'"
            raise InputError(msg)
        return from_file(s["path"], units=s.get("units", "mm"), scale=float(s.get("scale", 1.0)))
    if kind == "catalogue":
        return catalogue_part(s["name"])
    if kind not in _BUILTIN:
        msg = f"unknown part kind {kind!r} in spec {spec}; use one of {sorted(_BUILTIN)}, 'catalogue' or 'mesh'"
        raise InputError(msg)
    return _BUILTIN[kind](**s)

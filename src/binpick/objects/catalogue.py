"""A catalogue of machined parts built from code (trimesh primitives and manifold3d booleans, in mm).

Each part's physics shape is built with it, as convex pieces of its solids (a ring as sectors, a plate as
a box; small holes through a plate are left solid), instead of a convex decomposition of the mesh.
Each is sized for the default gripper (at most 42 mm across some pair of faces, so that it fits the
50 mm opening with its 4 mm margins) and keeps its CAD frame: the centre of mass at the origin, the
main axis along z.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np
import trimesh

from binpick.errors import InputError
from binpick.objects.meshpart import from_mesh
from binpick.objects.model import PartModel

__all__ = ["ALIASES", "CATALOGUE", "PIECES", "catalogue_mesh", "catalogue_names", "catalogue_part"]

_SECTIONS = 64


def _cyl(radius: float, height: float, z0: float = 0.0, *, sections: int = _SECTIONS) -> trimesh.Trimesh:
    """A cylinder about z from ``z0`` to ``z0 + height``."""
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    m.apply_translation((0, 0, z0 + height / 2))
    return m


def _box(extents: tuple[float, float, float], corner: tuple[float, float, float]) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=extents)
    m.apply_translation(np.asarray(corner) + np.asarray(extents) / 2)
    return m


def _along(m: trimesh.Trimesh, axis: str) -> trimesh.Trimesh:
    """``m`` (built about z) turned so that its z runs along ``axis`` ('x' or 'y')."""
    r = {"x": trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)),
         "y": trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0))}[axis]
    m = m.copy()
    m.apply_transform(r)
    return m


def _union(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.union(list(meshes), engine="manifold")


def _minus(base: trimesh.Trimesh, *cuts: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([base, *cuts], engine="manifold")


Pieces = list[np.ndarray]


def _ring(r_in: float, r_out: float, z0: float, z1: float, *, sides: int = 0, n: int = 12) -> Pieces:
    """Convex sectors (vertex arrays) of a ring about z from ``z0`` to ``z1``; the outside is a circle, or
    a regular polygon of ``sides`` sides with corners at radius ``r_out`` (a corner on +x)."""
    out = []
    for k in range(n):
        th = np.linspace(2 * np.pi * k / n, 2 * np.pi * (k + 1) / n, 5)
        if sides:
            half = np.pi / sides
            r = r_out * np.cos(half) / np.cos((th % (2 * half)) - half)
        else:
            r = np.full_like(th, r_out / np.cos(np.pi / n / 4))  # the hull's chords reach the circle
        rim = np.concatenate([np.stack([r * np.cos(th), r * np.sin(th)], 1),
                              np.stack([r_in * np.cos(th[[0, -1]]), r_in * np.sin(th[[0, -1]])], 1)])
        out.append(np.concatenate([np.column_stack([rim, np.full(len(rim), z)]) for z in (z0, z1)]))
    return out


def _solid(radius: float, z0: float, z1: float, n: int = 24) -> Pieces:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rim = np.stack([radius * np.cos(th), radius * np.sin(th)], 1)
    return [np.concatenate([np.column_stack([rim, np.full(n, z)]) for z in (z0, z1)])]


def _corners(extents: tuple[float, float, float], corner: tuple[float, float, float]) -> Pieces:
    return [np.asarray(_box(extents, corner).vertices)]


def _turned(pieces: Pieces, axis: str) -> Pieces:
    r = {"x": np.array([[0, 0, 1.0], [0, 1, 0], [-1, 0, 0]]), "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])}
    return [p @ r[axis].T for p in pieces]


def l_bracket() -> trimesh.Trimesh:
    """An angle bracket: a 44 × 30 × 5 mm base and a 36 mm upright, two 6.5 mm holes in the base and an
    8.5 mm hole in the upright."""
    base = _box((44, 30, 5), (0, -15, 0))
    upright = _box((5, 30, 36), (0, -15, 0))
    holes = [_cyl(3.25, 20, -5, sections=32) for _ in range(2)]
    holes[0].apply_translation((28, -7.5, 0))
    holes[1].apply_translation((28, 7.5, 0))
    side = _along(_cyl(4.25, 20, -10, sections=32), "x")
    side.apply_translation((0, 0, 22))
    return _minus(_union(base, upright), *holes, side)


def hex_nut() -> trimesh.Trimesh:
    """An M14-like hex nut: 24 mm across flats, 12 mm thick, a 13 mm bore."""
    body = _cyl(24 / np.sqrt(3), 12, -6, sections=6)
    return _minus(body, _cyl(6.5, 20, -10))


def flanged_bushing() -> trimesh.Trimesh:
    """A bushing: a 20 mm sleeve 24 mm long on a 34 × 5 mm flange, a 12 mm bore."""
    return _minus(_union(_cyl(17, 5, 0), _cyl(10, 24, 0)), _cyl(6, 40, -5))


def tee_fitting() -> trimesh.Trimesh:
    """A T pipe fitting: a 56 mm run and a 30 mm branch of 22 mm tube with 14 mm bores."""
    run = _along(_cyl(11, 56, -28), "x")
    branch = _cyl(11, 30, 0)
    run_bore = _along(_cyl(7, 60, -30), "x")
    branch_bore = _cyl(7, 32, 0)
    return _minus(_union(run, branch), run_bore, branch_bore)


def gear_blank() -> trimesh.Trimesh:
    """A gear blank: a 40 × 10 mm disc with a 20 mm hub standing 6 mm proud on one face, a 10 mm bore."""
    return _minus(_union(_cyl(20, 10, 0), _cyl(10, 16, 0)), _cyl(5, 30, -5))


def stepped_shaft() -> trimesh.Trimesh:
    """A stepped shaft: 20 mm for 30 mm, 14 mm for 25 mm, 10 mm for 20 mm."""
    return _union(_cyl(10, 30, 0), _cyl(7, 25, 29.5), _cyl(5, 20, 54))


PIECES: dict[str, Callable[[], Pieces]] = {
    "bracket": lambda: _corners((44, 30, 5), (0, -15, 0)) + _corners((5, 30, 36), (0, -15, 0)),
    "nut": lambda: _ring(6.5, 24 / np.sqrt(3), -6, 6, sides=6),
    "bushing": lambda: _ring(6, 17, 0, 5) + _ring(6, 10, 5, 24),
    "tee": lambda: _turned(_ring(7, 11, -28, 28), "x") + _ring(7, 11, 8, 30, n=8),
    "gear": lambda: _ring(5, 20, 0, 10) + _ring(5, 10, 10, 16, n=8),
    "shaft": lambda: _solid(10, 0, 30) + _solid(7, 30, 55) + _solid(5, 55, 74),
}

CATALOGUE: dict[str, Callable[[], trimesh.Trimesh]] = {
    "bracket": l_bracket,
    "nut": hex_nut,
    "bushing": flanged_bushing,
    "tee": tee_fitting,
    "gear": gear_blank,
    "shaft": stepped_shaft,
}
ALIASES = {
    "l_bracket": "bracket",
    "hex_nut": "nut",
    "flanged_bushing": "bushing",
    "t_fitting": "tee",
    "tee_fitting": "tee",
    "gear_blank": "gear",
    "stepped_shaft": "shaft",
}


def catalogue_names() -> list[str]:
    """The catalogue's part names (``--model`` accepts these and :data:`ALIASES`)."""
    return list(CATALOGUE)


def _canonical(name: str) -> str:
    key = ALIASES.get(name, name)
    if key not in CATALOGUE:
        msg = f"unknown catalogue part {name!r}; use one of {', '.join(CATALOGUE)}"
        raise InputError(msg)
    return key


def catalogue_mesh(name: str) -> trimesh.Trimesh:
    """The watertight mesh of catalogue part ``name`` as built (CAD frame, mm)."""
    return CATALOGUE[_canonical(name)]()


@cache
def _part(key: str) -> PartModel:
    return from_mesh(catalogue_mesh(key), name=key, params={"catalogue": key}, collision=PIECES[key]())


def catalogue_part(name: str) -> PartModel:
    """Catalogue part ``name`` as a :class:`PartModel` (built once per process; its convex pieces,
    symmetry and prototype tables are cached on disk by mesh hash)."""
    return _part(_canonical(name))

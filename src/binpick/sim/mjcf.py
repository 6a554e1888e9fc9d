"""MJCF text for a bin of parts (MuJoCo works in metres here; binpick's millimetres are converted)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from binpick.objects.model import CollisionGeom, PartModel

__all__ = ["MM", "Bin", "bin_xml", "part_assets_xml", "part_body_xml"]

MM = 1e-3  # metres per millimetre


@dataclass(frozen=True)
class Bin:
    """The bin: a floor at z = 0 centred on the world origin and four walls (mm).

    Attributes
    ----------
    size : (3,) tuple
        Inner length (x), width (y) and wall height (z), mm. Default 400 × 300 × 150.
    wall : float
        Wall thickness, mm.
    """

    size: tuple[float, float, float] = (400.0, 300.0, 150.0)
    wall: float = 10.0

    def to_dict(self) -> dict:
        return {"size": list(self.size), "wall": self.wall}

    @classmethod
    def from_dict(cls, d: dict) -> Bin:
        return cls(tuple(float(x) for x in d["size"]), float(d.get("wall", 10.0)))

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether ``(N, 3)`` world points (mm) lie inside the bin's inner volume (plus ``margin``)."""
        lx, ly, h = self.size
        p = np.asarray(points)
        return (
            (np.abs(p[..., 0]) <= lx / 2 + margin)
            & (np.abs(p[..., 1]) <= ly / 2 + margin)
            & (p[..., 2] >= -margin)
            & (p[..., 2] <= h + margin)
        )


def _v(a: Sequence[float], scale: float = MM) -> str:
    return " ".join(f"{x * scale:.9g}" for x in a)


def bin_xml(b: Bin) -> str:
    """Floor and four walls as static geoms of the world body."""
    lx, ly, h = b.size
    t = b.wall
    walls = [
        ((0, 0, -t / 2), (lx / 2 + t, ly / 2 + t, t / 2)),
        ((lx / 2 + t / 2, 0, h / 2), (t / 2, ly / 2 + t, h / 2)),
        ((-lx / 2 - t / 2, 0, h / 2), (t / 2, ly / 2 + t, h / 2)),
        ((0, ly / 2 + t / 2, h / 2), (lx / 2, t / 2, h / 2)),
        ((0, -ly / 2 - t / 2, h / 2), (lx / 2, t / 2, h / 2)),
    ]
    names = ["floor", "wall_px", "wall_nx", "wall_py", "wall_ny"]
    return "\n".join(
        f'<geom name="bin_{n}" type="box" pos="{_v(p)}" size="{_v(s)}" rgba="0.6 0.6 0.6 1"/>'
        for n, (p, s) in zip(names, walls, strict=True)
    )


def part_assets_xml(model: PartModel, tag: str) -> str:
    """Mesh assets for the convex pieces of a mesh part (none for primitive pieces)."""
    out = []
    for k, g in enumerate(model.collision):
        if g.kind == "mesh":
            assert g.vertices is not None
            out.append(f'<mesh name="{tag}_hull{k}" vertex="{_v(g.vertices.ravel())}"/>')
    return "\n".join(out)


def _geom_xml(g: CollisionGeom, name: str, tag: str, k: int) -> str:
    common = f'name="{name}_g{k}" pos="{_v(g.pos)}" quat="{_v(g.quat, 1.0)}"'
    if g.kind == "mesh":
        return f'<geom {common} type="mesh" mesh="{tag}_hull{k}"/>'
    size = {"capsule": g.size[:2], "cylinder": g.size[:2], "box": g.size, "sphere": g.size[:1]}[g.kind]
    return f'<geom {common} type="{g.kind}" size="{_v(size)}"/>'


def part_body_xml(model: PartModel, name: str, tag: str, pos_mm: np.ndarray, quat: np.ndarray) -> str:
    """A free body for one part, its geoms in the object frame."""
    geoms = "\n".join(_geom_xml(g, name, tag, k) for k, g in enumerate(model.collision))
    return (
        f'<body name={quoteattr(name)} pos="{_v(pos_mm)}" quat="{_v(quat, 1.0)}">\n'
        f'<freejoint name="{name}_free"/>\n{geoms}\n</body>'
    )

"""STEP files read with build123d (OpenCascade), when the optional ``cad`` extra is installed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from binpick.errors import MeshError

__all__ = ["STEP_SUFFIXES", "load_step"]

STEP_SUFFIXES = (".step", ".stp")


def load_step(path: str | Path, *, tolerance: float = 0.02, angular_tolerance: float = 0.2) -> trimesh.Trimesh:
    """Tessellate the solids of a STEP file into one triangle mesh, in the file's length unit.

    Parameters
    ----------
    path : str or Path
    tolerance : float
        Largest distance of the triangles from the exact surface, in the file's unit.
    angular_tolerance : float
        Largest angle between neighbouring triangles on a curved face, radians.

    Raises
    ------
    MeshError
        build123d is not installed (install ``binpick[cad]``, or export the part as STL), or the file
        holds no solid.
    """
    p = Path(path)
    try:
        import build123d  # deferred: OpenCascade is heavy and optional
    except ImportError as e:
        msg = (
            f"reading STEP ({p.name}) needs build123d: pip install 'binpick[cad]'; "
            "or export the part from your CAD program as STL (binary, in mm) and pass that"
        )
        raise MeshError(msg) from e
    try:
        shape = build123d.import_step(str(p))
    except Exception as e:
        msg = f"cannot read STEP file {p}: {e}; export it again, or as STL"
        raise MeshError(msg) from e
    verts, tris = shape.tessellate(tolerance, angular_tolerance)
    if len(tris) == 0:
        msg = f"STEP file {p} holds no solid to tessellate; export the part as a solid body"
        raise MeshError(msg)
    v = np.array([[q.X, q.Y, q.Z] for q in verts], dtype=np.float64)
    return trimesh.Trimesh(v, np.asarray(tris, dtype=np.int64), process=True)

"""Ray-cast test scenes for the segment and egi tests: parts at known attitudes before a 160×120 camera."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from binpick.egi._raycast import render_normals
from binpick.geometry import Camera, RigidTransform
from binpick.objects import PartModel
from binpick.photometric import NeedleMap

CAMERA = Camera(160, 120, 220.0, 220.0, 79.5, 59.5)
DISTANCE = 250.0  # mm, part centre on the optical axis


def view(
    parts: list[tuple[PartModel, NDArray[np.float64], tuple[float, float, float]]],
) -> tuple[NeedleMap, NDArray[np.int32]]:
    """Needle map and instance ids of parts given as ``(model, object-to-camera rotation, position mm)``."""
    img = render_normals([(m, RigidTransform(r, t)) for m, r, t in parts], CAMERA)
    return NeedleMap.from_normals(img.normals), img.ids


def single(model: PartModel, rotation: NDArray[np.float64]) -> tuple[NeedleMap, NDArray[np.bool_]]:
    """One part on the optical axis: its needle map and its mask."""
    needle, ids = view([(model, rotation, (0.0, 0.0, DISTANCE))])
    return needle, ids == 1

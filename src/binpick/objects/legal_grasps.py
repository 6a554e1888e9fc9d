"""A mesh part's legal grasp configurations for a gripper, searched once and cached on disk."""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING

import numpy as np

from binpick._cache import cache_dir, save_npz
from binpick.objects.model import PartModel

if TYPE_CHECKING:
    from binpick.grasp.configurations import Configurations
    from binpick.grasp.gripper import Gripper

__all__ = ["legal_grasps"]

_FORMAT = 3
# The configurations already read or searched in this process, by cache file name: the planner asks for
# them on every target, and a service plans many.
_LOADED: dict[str, Configurations] = {}


def legal_grasps(
    model: PartModel, gripper: Gripper, *, friction: float = 0.0, seed: int = 0, cache: bool = True
) -> Configurations:
    """The antipodal legal grasp configurations of ``model`` that fit ``gripper``, object frame.

    :func:`binpick.grasp.mesh_configurations` on the part's mesh (contact pairs whose normals lie on the
    line between them, widths within the gripper's opening, rotations about the line where neither
    finger enters the part), cached in ``cache_dir('grasps')`` by the mesh hash, the gripper and the
    search's options, and kept in memory once read.

    Parameters
    ----------
    model : PartModel
    gripper : Gripper
    friction : float
    seed : int
    cache : bool

    Returns
    -------
    Configurations
    """
    from binpick.grasp.configurations import Configurations, mesh_configurations  # the planner's search

    options = {"gripper": gripper.to_dict(), "friction": float(friction), "seed": int(seed), "format": _FORMAT}
    key = hashlib.sha256(json.dumps(options, sort_keys=True).encode()).hexdigest()[:12]
    name = f"{model.mesh_hash}_{key}.npz"
    if cache and name in _LOADED:
        return _LOADED[name]
    path = cache_dir("grasps") / name if cache else None
    if path is not None and path.exists():
        with np.load(path) as z:
            params = {k[2:]: z[k] for k in z.files if k.startswith("p_")}
            c = Configurations(z["position"], z["approach"], z["closing"], z["opening"], params)
    else:
        c = mesh_configurations(model.mesh, gripper, friction=friction, seed=seed)
        if path is not None:
            save_npz(path, {"position": c.position, "approach": c.approach, "closing": c.closing,
                            "opening": c.opening, **{f"p_{k}": v for k, v in c.params.items()}})
    if cache:
        for a in (c.position, c.approach, c.closing, c.opening, *c.params.values()):
            a.setflags(write=False)  # shared by every later call: a caller that writes into it must copy
        _LOADED[name] = c
    return c

"""The pipeline's answer: where to grasp, how it was found, how long each stage took."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["RESULT_SCHEMA_VERSION", "PickResult"]

RESULT_SCHEMA_VERSION = 1


def _plain(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, np.ndarray):
        return _plain(o.tolist())
    if isinstance(o, (np.floating, float)):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


@dataclass
class PickResult:
    """What :func:`binpick.pipeline.run` found.

    "Nothing to pick" is a normal result: ``ok`` False with ``reason`` saying why.

    Attributes
    ----------
    ok : bool
        A collision-free grasp was found.
    reason : str
        Empty when ``ok``; otherwise the stage that stopped and why.
    model : dict
        The part model's spec.
    target : dict or None
        The target region: ``label``, ``area_px``, ``euler_number``, ``centroid_uv``, ``bbox``.
    attitude : dict or None
        ``rotation_camera`` (object-to-camera, OpenCV frame), ``rotation_world``, ``axis_world`` (the
        object z axis in the world) and the match ``score``.
    pose : dict or None
        The target's estimated object-to-world pose (mm).
    grasp : dict or None
        The chosen grasp (world mm): position, approach, closing, opening, clearance, strategy, params.
    candidates : dict
        ``{'scored': n, 'collision_free': n}`` configurations.
    timings : dict
        Wall seconds per stage; ``'latency'`` is the pipeline from images to grasp (calibration apart).
    errors : dict
        Against ground truth, when the bundle has it (see :mod:`binpick.eval.metrics`).
    intermediates : dict
        Needle maps, regions, disparity, elevation, EGI, plan: kept for the report, not serialised.
    """

    ok: bool
    reason: str = ""
    model: dict = field(default_factory=dict)
    target: dict | None = None
    attitude: dict | None = None
    pose: dict | None = None
    grasp: dict | None = None
    candidates: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)
    calibration: dict = field(default_factory=dict)
    intermediates: dict = field(default_factory=dict, repr=False)

    def __bool__(self) -> bool:
        return self.ok

    def to_dict(self) -> dict:
        """JSON-ready dictionary (NaN becomes null)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "intermediates"}
        return _plain({"schema_version": RESULT_SCHEMA_VERSION, **d})

    def to_json(self, **kw: Any) -> str:
        return json.dumps(self.to_dict(), **({"indent": 1} | kw))

"""The pipeline's answer: where to grasp, how it was found, how long each stage took."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.grasp.plan import Grasp

__all__ = ["RESULT_SCHEMA_VERSION", "Attitude", "Grasp", "Intermediates", "PickResult", "Target"]

RESULT_SCHEMA_VERSION = 1
# the grasp's keys in result.json that PickResult.robot holds (binpick.pipeline.robot.robot_targets)
ROBOT_KEYS = ("tool_frame", "base_frame", "pose_base", "pre_grasp", "retreat", "flange_base", "pose_world", "pose")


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


def _field(d: dict, key: str, kind: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        msg = f"a result's {kind} needs {key!r}; got {sorted(d) if isinstance(d, dict) else type(d).__name__}"
        raise InputError(msg)
    return d[key]


@dataclass(frozen=True)
class Target:
    """The target region the pipeline chose (sec. 2.4 step 4), as ``result.json`` reports it.

    Attributes
    ----------
    label : int
        The region's label in the segmentation.
    area_px : int
    euler_number : int
    centroid_uv : (2,) tuple of float
        Image centroid ``(u, v)``, pixels.
    bbox : (4,) tuple of int
        ``(u0, v0, u1, v1)``, pixels.
    rank : int
        1 for the first-ranked candidate; more when earlier candidates had no grasp, or one that cleared
        its neighbours by less (``grasp.min_clearance``).
    tried : int
        Candidate regions attempted.
    needle : str
        The needle map segmented: ``'photometric'`` or ``'photometric+stereo'``.
    """

    label: int
    area_px: int
    euler_number: int
    centroid_uv: tuple[float, float]
    bbox: tuple[int, ...]
    rank: int = 1
    tried: int = 1
    needle: str = "photometric"

    def to_dict(self) -> dict:
        return {
            "label": int(self.label), "area_px": int(self.area_px), "euler_number": int(self.euler_number),
            "centroid_uv": [float(c) for c in self.centroid_uv], "bbox": [int(b) for b in self.bbox],
            "rank": int(self.rank), "tried": int(self.tried), "needle": self.needle,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Target:
        try:
            return cls(
                int(_field(d, "label", "target")), int(_field(d, "area_px", "target")),
                int(_field(d, "euler_number", "target")),
                tuple(float(c) for c in _field(d, "centroid_uv", "target")),  # type: ignore[arg-type]
                tuple(int(b) for b in _field(d, "bbox", "target")),
                int(d.get("rank", 1)), int(d.get("tried", 1)), str(d.get("needle", "photometric")),
            )
        except (TypeError, ValueError) as e:
            msg = f"a result's target holds a value of the wrong kind: {e}"
            raise InputError(msg) from e


@dataclass(frozen=True)
class Attitude:
    """The target's attitude as the pipeline reports it: the EGI match (sec. 2.4 step 6) in both frames.

    Attributes
    ----------
    rotation_camera : (3, 3) ndarray
        Object-to-camera rotation (OpenCV frame of the photometric camera).
    rotation_world : (3, 3) ndarray
        Object-to-world rotation.
    score : float
        The EGI match score in [0, 1].
    """

    rotation_camera: NDArray[np.float64]
    rotation_world: NDArray[np.float64]
    score: float

    @property
    def axis_world(self) -> NDArray[np.float64]:
        """The object's z axis in the world (a torus's or cylinder's axis)."""
        return np.asarray(self.rotation_world)[:, 2]

    def to_dict(self) -> dict:
        return {
            "rotation_camera": np.asarray(self.rotation_camera).tolist(),
            "rotation_world": np.asarray(self.rotation_world).tolist(),
            "axis_world": self.axis_world.tolist(),
            "score": float(self.score),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Attitude:
        rc = np.asarray(_field(d, "rotation_camera", "attitude"), dtype=np.float64)
        rw = np.asarray(_field(d, "rotation_world", "attitude"), dtype=np.float64)
        if rc.shape != (3, 3) or rw.shape != (3, 3):
            msg = f"a result's attitude rotations must be 3x3 matrices, got {rc.shape} and {rw.shape}"
            raise InputError(msg)
        return cls(rc, rw, float(_field(d, "score", "attitude")))


@dataclass
class Intermediates:
    """What the stages made on the way to a pick, for the report and for study; never serialised.

    Every field is None until the stage that makes it has run (a pick that stops early leaves the rest
    None).

    Attributes
    ----------
    images : (3, H, W) ndarray
        The photometric images as the pipeline read them.
    camera : Camera
        The photometric camera.
    model : PartModel
    needle : NeedleMap
        Photometric stereo's needle map of the whole image.
    disparity : DisparityMap
    elevation : ElevationMap
    regions : Regions
        The segmentation the target came from.
    pixel_heights : (H, W) ndarray
        Stereo's height at each photometric pixel, mm (NaN where unknown).
    needle_source : {'photometric', 'photometric+stereo'}
    needle_completed : NeedleMap
        The needle map completed by stereo's normals, when that pass ran.
    stereo_filled : (H, W) bool ndarray
        Where the completion filled in stereo's normals.
    target : Region or Target-like region
        The chosen target region (``segment``'s region, with its mask), or the paper's rule's falsy
        answer when nothing qualified.
    needle_target : NeedleMap
        The detailed needle map of the target.
    egi : OrientationHistogram
    attitude : binpick.egi.Attitude
        The EGI match, with its other candidates.
    plan : GraspPlan
    targets_tried : list of int
        Labels of the candidate regions attempted, in order.
    """

    images: Any = None
    camera: Any = None
    model: Any = None
    needle: Any = None
    disparity: Any = None
    elevation: Any = None
    regions: Any = None
    pixel_heights: Any = None
    needle_source: str = "photometric"
    needle_completed: Any = None
    stereo_filled: Any = None
    target: Any = None
    needle_target: Any = None
    egi: Any = None
    attitude: Any = None
    plan: Any = None
    targets_tried: list = field(default_factory=list)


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
    target : Target or None
        The target region.
    attitude : Attitude or None
        The target's attitude in the camera and the world frames, with the EGI match score.
    pose : dict or None
        The target's estimated object-to-world pose (mm).
    grasp : Grasp or None
        The chosen grasp (world mm): position, approach, closing, opening, clearance, strategy, params.
    candidates : dict
        ``{'scored': n, 'collision_free': n}`` configurations.
    timings : dict
        Wall seconds per stage; ``'latency'`` is the pipeline from images to grasp (calibration apart).
    errors : dict
        Against ground truth, when the bundle has it (see :mod:`binpick.eval.metrics`).
    robot : dict
        The grasp as a robot takes it (:func:`binpick.pipeline.robot.robot_targets`: ``pose_base``,
        ``pre_grasp``, ``retreat``, ``flange_base``, ``pose_world``, ``pose``, ``tool_frame``,
        ``base_frame``); ``result.json`` holds these keys in its ``grasp``.
    intermediates : Intermediates
        Needle maps, regions, disparity, elevation, EGI, plan: kept for the report, not serialised.
    """

    ok: bool
    reason: str = ""
    model: dict = field(default_factory=dict)
    target: Target | None = None
    attitude: Attitude | None = None
    pose: dict | None = None
    grasp: Grasp | None = None
    candidates: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)
    calibration: dict = field(default_factory=dict)
    robot: dict = field(default_factory=dict)
    intermediates: Intermediates = field(default_factory=Intermediates, repr=False)

    def __bool__(self) -> bool:
        return self.ok

    def to_dict(self) -> dict:
        """JSON-ready dictionary (NaN becomes null)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k not in ("intermediates", "robot")}
        for k in ("target", "attitude", "grasp"):
            if d[k] is not None:
                d[k] = d[k].to_dict()
        if d["grasp"] is not None:
            d["grasp"].update(self.robot)
        return _plain({"schema_version": RESULT_SCHEMA_VERSION, **d})

    @classmethod
    def from_dict(cls, d: dict) -> PickResult:
        """A result read back from :meth:`to_dict` (``result.json``); intermediates are not kept there.

        Raises
        ------
        InputError
            Another schema version, or a field of the wrong kind.
        """
        if not isinstance(d, dict) or d.get("schema_version") != RESULT_SCHEMA_VERSION:
            got = d.get("schema_version") if isinstance(d, dict) else type(d).__name__
            msg = f"result schema version {got!r} is not {RESULT_SCHEMA_VERSION}; re-run 'binpick run' to write it"
            raise InputError(msg)
        typed = {"target": Target, "attitude": Attitude, "grasp": Grasp}
        kw = {k: d[k] for k in cls.__dataclass_fields__ if k in d and k not in ("intermediates", "robot")}
        if isinstance(d.get("grasp"), dict):
            kw["robot"] = {k: v for k, v in d["grasp"].items() if k in ROBOT_KEYS}
        for k, kind in typed.items():
            if kw.get(k) is not None:
                kw[k] = kind.from_dict(kw[k])
        return cls(**kw)

    def to_json(self, **kw: Any) -> str:
        return json.dumps(self.to_dict(), **({"indent": 1} | kw))

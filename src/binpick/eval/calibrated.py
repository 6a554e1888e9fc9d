"""``binpick eval --calibrated``: each pile seen as a real cell sees it. Its cameras are calibrated from
the pile's rendered board sets and the robot base from its hand-eye views (:mod:`binpick.pipeline.cameras`);
the pipeline plans with those, and the grasp is executed as the robot takes it, given in the base frame
calibration found and carried out from where the base truly stands."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from binpick.grasp import Grasp
from binpick.io.scene import Scene
from binpick.pipeline.cameras import apply_calibration, calibrated_scene, calibration_errors
from binpick.pipeline.robot import as_executed

__all__ = ["CalibratedCell", "calibrated_scene", "executed_grasp", "view_columns"]


def executed_grasp(grasp: Grasp, calibration: dict | None, true_base: NDArray[np.float64] | None) -> Grasp:
    """The grasp where the robot takes it: moved by the hand-eye error (:func:`~binpick.pipeline.robot.
    as_executed`) when ``calibration`` has a robot and ``true_base`` (where the base truly stands) is known;
    else as planned."""
    robot = (calibration or {}).get("robot")
    if robot is None or true_base is None:
        return grasp
    return Grasp.from_dict(as_executed(grasp.to_dict(), robot["world_from_base"], true_base))


@dataclass(frozen=True)
class CalibratedCell:
    """A cell calibrated once, from the board sets of a bin's first view, as a real cell is before a shift:
    how each later view of the bin is seen (its cameras the calibrated ones) and where a grasp is taken.

    Attributes
    ----------
    calibration : dict
        ``calibration.json``'s content (:func:`~binpick.pipeline.cameras.calibrated_scene`).
    true_world_from_base : (4, 4) array or None
        Where the robot base truly stands (the simulator's truth), from which grasps are executed.
    """

    calibration: dict
    true_world_from_base: NDArray[np.float64] | None

    @classmethod
    def from_scene(cls, scene: Scene) -> tuple[Scene, CalibratedCell]:
        """The calibrated view of ``scene`` (a first view with board sets) and the cell calibrated from it."""
        view, doc = calibrated_scene(scene)
        return view, cls(doc, scene.truth.get("calibration/world_from_base"))

    def view(self, scene: Scene) -> Scene:
        """``scene`` (a later view of the same rig) as the calibrated cell sees it; ``scene`` is left as it is."""
        return apply_calibration(dataclasses.replace(scene, cameras=dict(scene.cameras)), self.calibration)

    def executed(self, grasp: Grasp) -> Grasp:
        """The grasp where the robot takes it (:func:`executed_grasp`)."""
        return executed_grasp(grasp, self.calibration, self.true_world_from_base)


def view_columns(scene: Scene, calibration: dict | None) -> dict:
    """What a row records of the cameras it planned with: ``cameras`` (``'calibrated'`` or
    ``'simulator'``), ``robot_base`` (``'hand-eye'`` or ``'world'``) and, calibrated, the errors against
    the simulator's truth: ``cal_camera_mm`` and ``cal_camera_deg`` (the photometric camera's world pose),
    ``cal_stereo_mm`` (the worse stereo camera's), ``cal_base_mm`` and ``cal_base_deg`` (the robot base)."""
    if calibration is None:
        return {"cameras": "simulator", "robot_base": "world"}
    err = calibration_errors(scene.cameras, calibration, truth_arrays=scene.truth)
    out: dict = {"cameras": "calibrated", "robot_base": "hand-eye" if "robot" in calibration else "world"}
    if "photometric" in err:
        out["cal_camera_mm"] = err["photometric"]["position_mm"]
        out["cal_camera_deg"] = err["photometric"]["rotation_deg"]
    stereo = [err[n]["position_mm"] for n in ("stereo/left", "stereo/right") if n in err]
    if stereo:
        out["cal_stereo_mm"] = float(np.max(stereo))
    if "base_position_mm" in err:
        out["cal_base_mm"] = err["base_position_mm"]
        out["cal_base_deg"] = err["base_rotation_deg"]
    return out

"""The frames and pose formats a pick is answered in: the one place a new frame or format plugs in.

Frames: ``base`` (the robot's, from the bundle's hand-eye calibration), ``world`` (bin floor z = 0, z up,
mm) and ``camera`` (the photometric camera's, OpenCV convention). Formats: ``vectors`` (``position_mm``,
``approach``, ``closing``: the tool's z and y axes) and :data:`binpick.geometry.poses.POSE_FORMATS`. The
answer's ``grasp.pose`` is the tool centre point's pose (:mod:`binpick.geometry.tool_frame`) in the frame
and format asked; ``pose_base``, ``pose_world`` and the rest stay as ``result.json`` has them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from binpick.geometry.poses import POSE_FORMATS as MATRIX_FORMATS
from binpick.geometry.poses import format_pose
from binpick.geometry.tool_frame import tool_pose
from binpick.geometry.transforms import RigidTransform
from binpick.pipeline.robot import in_frame
from binpick.service.errors import RequestError

__all__ = ["FRAMES", "POSE_FORMATS", "CellFrames"]

FRAMES: tuple[str, ...] = ("base", "world", "camera")
POSE_FORMATS: tuple[str, ...] = ("vectors", *MATRIX_FORMATS)


@dataclass(frozen=True)
class CellFrames:
    """Where a cell's frames stand in the world: what turns a world grasp into any frame asked.

    Attributes
    ----------
    world_from_base : (4, 4) array or None
        The robot base's pose in the world (``calibration.json``); None without a hand-eye calibration.
    camera : RigidTransform or None
        The photometric camera's world-to-camera pose.
    frame, pose_format : str
        What an answer uses when a request names none (the server's ``robot.frame`` and
        ``robot.pose_format``; ``base`` falls back to ``world`` without a hand-eye calibration).
    """

    world_from_base: NDArray[np.float64] | None = None
    camera: RigidTransform | None = None
    frame: str = "world"
    pose_format: str = "vectors"

    @property
    def frames(self) -> tuple[str, ...]:
        """The frames this cell can answer in."""
        return tuple(f for f in FRAMES if (f != "base" or self.world_from_base is not None)
                     and (f != "camera" or self.camera is not None))

    def check(self, frame: str | None, pose_format: str | None) -> tuple[str, str]:
        """The frame and format an answer will use (the defaults for None).

        Raises
        ------
        RequestError
            422 for a frame this cell cannot give (``base`` without a hand-eye calibration) or an unknown format.
        """
        if frame is None:
            frame = self.frame if self.frame in self.frames else "world"
        if frame == "base" and self.world_from_base is None:
            msg = ("frame 'base' needs the robot's base: this bundle has no hand-eye calibration "
                   "(run 'binpick calibrate hand-eye BUNDLE'); ask for frame=world")
            raise RequestError(422, msg)
        if frame not in self.frames:
            msg = f"frame {frame!r} is not available; this server answers in {', '.join(self.frames)}"
            raise RequestError(422, msg)
        pose_format = self.pose_format if pose_format is None else pose_format
        if pose_format not in POSE_FORMATS:
            msg = f"pose_format {pose_format!r} is not available; choose {', '.join(POSE_FORMATS)}"
            raise RequestError(422, msg)
        return frame, pose_format

    def express(self, answer: dict, *, frame: str | None = None, pose_format: str | None = None) -> dict:
        """``answer`` (a result's ``to_dict()``) with ``frame``, ``pose_format`` and its grasp's ``pose`` in them."""
        frame, pose_format = self.check(frame, pose_format)
        out = {**answer, "frame": frame, "pose_format": pose_format}
        grasp = answer.get("grasp")
        if grasp and "position_mm" in grasp:
            tcp = self.to_frame(tool_pose(grasp["position_mm"], grasp["approach"], grasp["closing"]), frame)
            if pose_format == "vectors":
                pose = {"position_mm": tcp[:3, 3].tolist(), "approach": tcp[:3, 2].tolist(),
                        "closing": tcp[:3, 1].tolist()}
            else:
                pose = format_pose(tcp, pose_format)  # type: ignore[arg-type]
            out["grasp"] = {**grasp, "pose": {"frame": frame, "format": pose_format, **pose}}
        return out

    def to_frame(self, world_pose: NDArray[np.float64], frame: str) -> NDArray[np.float64]:
        """A 4 × 4 pose in the world expressed in ``frame``."""
        return in_frame(world_pose, frame, world_from_base=self.world_from_base, camera=self.camera)

"""The grasp as a robot controller takes it: the tool's target pose in the robot base frame (and the
world's and the camera's), pre-grasp and retreat poses, the flange pose, in the configured format.

The tool frame is :mod:`binpick.geometry.tool_frame`'s: z along the approach, y along the closing
direction, origin the tool centre point (TCP) midway between the contacts."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.geometry.poses import all_formats, format_pose
from binpick.geometry.tool_frame import approach_offset, flange_pose, tool_pose
from binpick.geometry.transforms import RigidTransform
from binpick.pipeline.config import RobotConfig

__all__ = ["TOOL_FRAME", "as_executed", "in_frame", "robot_targets"]

TOOL_FRAME = {
    "z": "approach, from the hand towards the part",
    "y": "closing, through the contacts",
    "x": "y cross z",
    "origin": "tool centre point, midway between the contacts",
}


def in_frame(
    world_pose: ArrayLike,
    frame: str,
    *,
    world_from_base: ArrayLike | None = None,
    camera: RigidTransform | None = None,
) -> NDArray[np.float64]:
    """A 4 × 4 pose in the world expressed in ``frame``: ``'world'``, ``'base'`` (the robot's, through
    ``world_from_base``; the world's own without it) or ``'camera'`` (through ``camera``'s world-to-camera
    pose).

    Raises
    ------
    ValueError
        ``frame`` is none of those, or ``'camera'`` without a camera.
    """
    pose = np.asarray(world_pose, dtype=np.float64)
    if frame == "world":
        return pose
    if frame == "base":
        return pose if world_from_base is None else np.linalg.inv(np.asarray(world_from_base, float)) @ pose
    if frame == "camera" and camera is not None:
        return camera.matrix() @ pose
    msg = f"cannot express a pose in frame {frame!r}: the frames are world, base and camera (with a camera)"
    raise ValueError(msg)


def robot_targets(
    grasp: dict,
    *,
    world_from_base: ArrayLike | None = None,
    camera: RigidTransform | None = None,
    config: RobotConfig | None = None,
) -> dict:
    """The robot's poses for a grasp (a result's ``grasp``: ``position_mm``, ``approach``, ``closing``).

    Parameters
    ----------
    grasp : dict
    world_from_base : (4, 4) array_like, optional
        The robot base's pose in the world (``calibration.json``'s ``robot.world_from_base``); without it
        the base frame is the world's.
    camera : RigidTransform, optional
        World-to-camera pose of the camera for ``frame='camera'``.
    config : RobotConfig, optional

    Returns
    -------
    dict
        ``tool_frame`` (the convention and ``tcp_offset_mm``), ``base_frame`` (``'robot'`` or
        ``'world'``), ``pose_base``, ``pre_grasp``, ``retreat`` and ``flange_base`` (every format of
        :func:`~binpick.geometry.poses.all_formats`, base frame), ``pose_world``, and ``pose``: the
        configured frame and format.
    """
    cfg = config or RobotConfig()
    tcp_world = tool_pose(grasp["position_mm"], grasp["approach"], grasp["closing"])
    tcp_base = in_frame(tcp_world, "base", world_from_base=world_from_base)
    frame = cfg.frame
    if (frame == "base" and world_from_base is None) or (frame == "camera" and camera is None):
        frame = "world"
    tcp_frame = in_frame(tcp_world, frame, world_from_base=world_from_base, camera=camera)
    return {
        "tool_frame": {**TOOL_FRAME, "tcp_offset_mm": cfg.tcp_offset_mm},
        "base_frame": "robot" if world_from_base is not None else "world",
        "pose_base": all_formats(tcp_base),
        "pre_grasp": all_formats(approach_offset(tcp_base, cfg.pre_grasp_mm)),
        "retreat": all_formats(approach_offset(tcp_base, cfg.retreat_mm)),
        "flange_base": all_formats(flange_pose(tcp_base, cfg.tcp_offset_mm)),
        "pose_world": all_formats(tcp_world),
        "pose": {"frame": frame, "format": cfg.pose_format, **format_pose(tcp_frame, cfg.pose_format)},
    }


def as_executed(grasp: dict, world_from_base: ArrayLike, true_world_from_base: ArrayLike) -> dict:
    """Where a robot whose base truly stands at ``true_world_from_base`` takes a grasp it was given in the
    base frame found by calibration (``world_from_base``): the grasp's ``position_mm``, ``approach`` and
    ``closing`` moved by ``true_world_from_base · world_from_base⁻¹`` (the identity for a perfect
    calibration). A simulated cell executes this, so the hand-eye error reaches the pick."""
    m = np.asarray(true_world_from_base, dtype=np.float64) @ np.linalg.inv(np.asarray(world_from_base, float))
    r, t = m[:3, :3], m[:3, 3]
    out = dict(grasp)
    out["position_mm"] = (r @ np.asarray(grasp["position_mm"], dtype=np.float64) + t).tolist()
    out["approach"] = (r @ np.asarray(grasp["approach"], dtype=np.float64)).tolist()
    out["closing"] = (r @ np.asarray(grasp["closing"], dtype=np.float64)).tolist()
    return out

"""The frames and pose formats a pick can be answered in: the one place a new frame or format plugs in.

``world`` is the bundle's world frame (bin floor z = 0, z up, mm); ``vectors`` is the grasp as
``result.json`` has it (``position_mm``, ``approach``, ``closing``, ``opening_mm``). A robot base frame
and other pose formats join :data:`FRAMES` and :data:`POSE_FORMATS` with their conversion in
:func:`express`.
"""

from __future__ import annotations

from typing import Literal

from binpick.service.errors import RequestError

__all__ = ["FRAMES", "POSE_FORMATS", "Frame", "PoseFormat", "express"]

Frame = Literal["world"]
PoseFormat = Literal["vectors"]
FRAMES: tuple[str, ...] = ("world",)
POSE_FORMATS: tuple[str, ...] = ("vectors",)


def express(answer: dict, *, frame: str = "world", pose_format: str = "vectors") -> dict:
    """``answer`` (a result's ``to_dict()``) with its grasp and pose in ``frame`` and ``pose_format``.

    Raises
    ------
    RequestError
        422 for a frame or format this server cannot give.
    """
    if frame not in FRAMES:
        msg = f"frame {frame!r} is not available; this server answers in {', '.join(FRAMES)}"
        raise RequestError(422, msg)
    if pose_format not in POSE_FORMATS:
        msg = f"pose_format {pose_format!r} is not available; choose {', '.join(POSE_FORMATS)}"
        raise RequestError(422, msg)
    return {**answer, "frame": frame, "pose_format": pose_format}

"""Eye-to-hand calibration: where the robot's base is, from a fixed camera's views of a board the
robot's flange holds, and the flange poses the controller reports.

Per view ``i`` the board corners ``X`` (board frame) are seen at ``C_i = cam_from_base · base_from_flange_i
· flange_from_board · X``, with ``cam_from_base`` and ``flange_from_board`` fixed and unknown. OpenCV's
``calibrateRobotWorldHandEye`` (Shah's closed form) solves ``A_i X = Z B_i`` for both.

Notes
-----
The solution is the closed form. A Levenberg-Marquardt pass over the corners' reprojection error with the
flange poses held exact fits the controller's noise instead (a flange error of 0.1 mm moves a board 700 mm
away by more pixels than the corner noise) and lands farther from the truth on synthetic views.
``docs/experiments/calibration_limits.py`` measures the closed form (15 views, 0.1 px corners, 0.1 mm /
0.01° flange noise: 0.35 mm / 0.023° mean error over 10 seeds).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from binpick.calib.detect import Detection
from binpick.errors import CalibrationError

__all__ = ["MIN_HAND_EYE_VIEWS", "MIN_ROTATION_DEG", "HandEye", "check_rotation_variety", "solve_hand_eye"]

MIN_HAND_EYE_VIEWS = 5
MIN_ROTATION_DEG = 5.0  # relative rotations smaller than this carry little of the rotation's information


@dataclass(frozen=True)
class HandEye:
    """The solved transforms and how well they explain the views.

    Attributes
    ----------
    cam_from_base : (4, 4) ndarray
        Robot base frame to camera frame, mm.
    flange_from_board : (4, 4) ndarray
        Board frame to flange frame, mm.
    position_residual_mm, rotation_residual_deg : (V,) ndarray
        Per view, how far the board pose predicted from the flange pose lies from the one seen.
    rms_px : float
        RMS reprojection error of every corner under the solution (NaN without corners).
    views : list of str
    method : str
        ``'shah'``.
    """

    cam_from_base: NDArray[np.float64]
    flange_from_board: NDArray[np.float64]
    position_residual_mm: NDArray[np.float64]
    rotation_residual_deg: NDArray[np.float64]
    rms_px: float
    views: list[str]
    method: str


def check_rotation_variety(base_from_flange: Sequence[ArrayLike], views: Sequence[str]) -> None:
    """Raise unless the flange poses turn about at least two distinct axes by :data:`MIN_ROTATION_DEG`.

    Raises
    ------
    CalibrationError
        Naming the views: all within ``MIN_ROTATION_DEG`` of the first, or every turn about one axis.
    """
    r = [Rotation.from_matrix(np.asarray(m, dtype=np.float64)[:3, :3]) for m in base_from_flange]
    rel = [(r[0].inv() * ri).as_rotvec() for ri in r[1:]]
    big = [(v, views[i + 1]) for i, v in enumerate(rel) if np.degrees(np.linalg.norm(v)) >= MIN_ROTATION_DEG]
    if not big:
        msg = (
            f"the flange poses of views {', '.join(views)} all lie within {MIN_ROTATION_DEG:g} deg of "
            f"{views[0]}'s rotation; hand-eye calibration needs the board turned, about two or more axes"
        )
        raise CalibrationError(msg)
    axes = np.array([v / np.linalg.norm(v) for v, _ in big])
    spread = np.degrees(np.arccos(np.clip(np.abs(axes @ axes[0]), 0, 1))).max()
    if spread < MIN_ROTATION_DEG:
        msg = (
            f"the flange of views {', '.join(n for _, n in big)} turns about a single axis relative to "
            f"{views[0]} (within {spread:.1f} deg); hand-eye calibration needs turns about two or more axes"
        )
        raise CalibrationError(msg)


def solve_hand_eye(
    cam_from_board: Sequence[ArrayLike],
    base_from_flange: Sequence[ArrayLike],
    *,
    views: Sequence[str] | None = None,
    detections: Sequence[Detection] | None = None,
    K: ArrayLike | None = None,
    distortion: ArrayLike | None = None,
) -> HandEye:
    """Solve the fixed camera's pose in the robot base frame and the board's on the flange.

    Parameters
    ----------
    cam_from_board : sequence of (4, 4) array_like
        The board-to-camera pose seen in each view (mm), e.g. from :func:`~binpick.calib.world.board_pose`.
    base_from_flange : sequence of (4, 4) array_like
        The flange pose the controller reports for each view, in the base frame (mm).
    views : sequence of str, optional
        View names for messages (default ``view0``, ``view1``, ...).
    detections : sequence of Detection, optional
        The corners of each view; with ``K`` (and ``distortion``), the solution's reprojection error is
        reported on them.
    K, distortion : array_like, optional
        The camera's intrinsics.

    Raises
    ------
    CalibrationError
        Fewer than :data:`MIN_HAND_EYE_VIEWS` views, or flange poses without rotation variety (naming
        the views), or OpenCV failing.
    """
    import cv2

    a = [np.asarray(m, dtype=np.float64) for m in cam_from_board]
    b = [np.asarray(m, dtype=np.float64) for m in base_from_flange]
    names = list(views) if views is not None else [f"view{i}" for i in range(len(a))]
    if not len(a) == len(b) == len(names):
        msg = f"{len(a)} board poses, {len(b)} flange poses and {len(names)} view names; give one of each per view"
        raise CalibrationError(msg)
    if len(a) < MIN_HAND_EYE_VIEWS:
        msg = (
            f"hand-eye calibration needs at least {MIN_HAND_EYE_VIEWS} views of the board on the flange, "
            f"got {len(a)} ({', '.join(names) or 'none'}); add views at other flange poses"
        )
        raise CalibrationError(msg)
    check_rotation_variety(b, names)
    # OpenCV's robot-world/hand-eye form cTw wTb = cTg gTb, read with its "world" as our camera, its
    # "camera" as our board and its "gripper" as our flange:
    # board_from_cam cam_from_base = board_from_flange flange_from_base
    p_from_c = [np.linalg.inv(m) for m in a]
    g_from_b = [np.linalg.inv(m) for m in b]
    try:
        r_cb, t_cb, r_pg, t_pg = cv2.calibrateRobotWorldHandEye(
            [m[:3, :3] for m in p_from_c],
            [m[:3, 3].reshape(3, 1) for m in p_from_c],
            [m[:3, :3] for m in g_from_b],
            [m[:3, 3].reshape(3, 1) for m in g_from_b],
            method=cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
        )
    except cv2.error as e:
        msg = f"OpenCV's hand-eye solver failed on views {', '.join(names)}: {e.err}"
        raise CalibrationError(msg) from e
    cam_from_base = np.eye(4)
    cam_from_base[:3, :3], cam_from_base[:3, 3] = r_cb, np.asarray(t_cb).ravel()
    p_from_g = np.eye(4)
    p_from_g[:3, :3], p_from_g[:3, 3] = r_pg, np.asarray(t_pg).ravel()
    flange_from_board = np.linalg.inv(p_from_g)
    rms = float("nan")
    if detections is not None and K is not None:
        rms = _reprojection_rms(cam_from_base, flange_from_board, b, detections, np.asarray(K, np.float64), distortion)
    pos, rot = [], []
    for ai, bi in zip(a, b, strict=True):
        pred = cam_from_base @ bi @ flange_from_board
        d = np.linalg.inv(ai) @ pred
        pos.append(np.linalg.norm(pred[:3, 3] - ai[:3, 3]))
        rot.append(np.degrees(np.linalg.norm(Rotation.from_matrix(d[:3, :3]).as_rotvec())))
    return HandEye(cam_from_base, flange_from_board, np.array(pos), np.array(rot), rms, names, "shah")


def _reprojection_rms(
    cam_from_base: NDArray[np.float64],
    flange_from_board: NDArray[np.float64],
    base_from_flange: list[NDArray[np.float64]],
    detections: Sequence[Detection],
    K: NDArray[np.float64],
    distortion: ArrayLike | None,
) -> float:
    """RMS distance (px) between the corners found and where the solution and the flange poses put them."""
    import cv2

    dist = np.zeros(5) if distortion is None else np.asarray(distortion, dtype=np.float64)
    out = []
    for bf, det in zip(base_from_flange, detections, strict=True):
        m = cam_from_base @ bf @ flange_from_board
        proj, _ = cv2.projectPoints(det.object_points, cv2.Rodrigues(m[:3, :3])[0], m[:3, 3], K, dist)
        out.append(proj.reshape(-1, 2) - det.uv)
    r = np.concatenate(out)
    return float(np.sqrt(np.mean(np.sum(r * r, axis=1))))

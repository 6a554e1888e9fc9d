"""A camera's pose in the world frame from one view of a board whose world pose is known (the board
lying on the bin floor): a perspective-n-point solution refined by Levenberg-Marquardt."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.calib.detect import Detection
from binpick.calib.intrinsics import MIN_CORNERS, OUTLIER_PX
from binpick.errors import CalibrationError

__all__ = ["board_pose", "camera_world_pose"]


def board_pose(
    detection: Detection, K: ArrayLike, distortion: ArrayLike, *, view: str = "view"
) -> tuple[NDArray[np.float64], float]:
    """The board-to-camera pose (4 × 4, mm) seen in one view, and its RMS reprojection error (px).

    Raises
    ------
    CalibrationError
        Fewer than :data:`~binpick.calib.intrinsics.MIN_CORNERS` corners in the view (named ``view``).
    """
    import cv2

    if len(detection) < MIN_CORNERS:
        msg = (
            f"the board is not detected in {view} ({len(detection)} corners, {MIN_CORNERS} needed); "
            "check that the whole board is in view, lit and in focus"
        )
        raise CalibrationError(msg)
    k = np.asarray(K, dtype=np.float64)
    d = np.asarray(distortion, dtype=np.float64)
    obj, uv = detection.object_points, detection.uv
    ok, rvec, tvec = cv2.solvePnP(obj, uv, k, d, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, uv, k, d, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        msg = f"no board pose fits the corners found in {view}"
        raise CalibrationError(msg)
    rvec, tvec = cv2.solvePnPRefineLM(obj, uv, k, d, rvec, tvec)
    err = np.linalg.norm(cv2.projectPoints(obj, rvec, tvec, k, d)[0].reshape(-1, 2) - uv, axis=1)
    keep = err <= max(OUTLIER_PX, 4.0 * 1.4826 * float(np.median(err)))
    if not keep.all() and keep.sum() >= MIN_CORNERS:  # again without corners refined onto a nearby edge
        obj, uv = obj[keep], uv[keep]
        rvec, tvec = cv2.solvePnPRefineLM(obj, uv, k, d, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, d)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - uv) ** 2, axis=1))))
    m = np.eye(4)
    m[:3, :3] = cv2.Rodrigues(rvec)[0]
    m[:3, 3] = tvec.ravel()
    return m, rms


def camera_world_pose(
    detection: Detection,
    K: ArrayLike,
    distortion: ArrayLike,
    board_to_world: ArrayLike,
    *,
    view: str = "view",
) -> tuple[NDArray[np.float64], float]:
    """The camera's world-to-camera pose (4 × 4, mm) from a view of the board at ``board_to_world``.

    Returns
    -------
    world_to_camera : (4, 4) ndarray
    rms_px : float
    """
    cam_from_board, rms = board_pose(detection, K, distortion, view=view)
    return cam_from_board @ np.linalg.inv(np.asarray(board_to_world, dtype=np.float64)), rms

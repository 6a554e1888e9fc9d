"""A camera's pose in the world frame from one view of a board whose world pose is known (the board
lying on the bin floor): a perspective-n-point solution refined by Levenberg-Marquardt."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.calib.detect import Detection
from binpick.calib.intrinsics import MIN_CORNERS, OUTLIER_PX
from binpick.errors import CalibrationError

__all__ = ["board_pose", "camera_world_pose", "rig_world_pose"]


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


def rig_world_pose(
    detections: dict[str, Detection],
    intrinsics: dict[str, tuple[ArrayLike, ArrayLike]],
    cam_from_ref: dict[str, ArrayLike],
    board_to_world: ArrayLike,
) -> tuple[dict[str, NDArray[np.float64]], float]:
    """The world poses of cameras fixed to one another, from each one's view of the same board.

    A single view of a flat board far away fixes a camera's tilt poorly (a small tilt and a sideways
    shift move the corners almost alike); cameras whose relative poses are calibrated see the board from
    different directions and fix it together. The reference camera's pose is found by PnP, then all the
    cameras' corners are fitted at once (scipy ``least_squares``) with the relative poses held.

    Parameters
    ----------
    detections : dict of str to Detection
        Each camera's view of the board, by camera name.
    intrinsics : dict of str to (K, distortion)
    cam_from_ref : dict of str to (4, 4) array_like
        Each camera's pose relative to the reference camera (the identity for the reference itself).
    board_to_world : (4, 4) array_like

    Returns
    -------
    world_to_camera : dict of str to (4, 4) ndarray
    rms_px : float
        Over every corner of every view.

    Raises
    ------
    CalibrationError
        A view where the board is not detected, naming its camera.
    """
    import cv2
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    names = list(detections)
    ref = next(n for n in names if np.allclose(np.asarray(cam_from_ref[n]), np.eye(4)))
    w_from_b = np.asarray(board_to_world, dtype=np.float64)
    b_from_w = np.linalg.inv(w_from_b)
    start = board_pose(detections[ref], *intrinsics[ref], view=f"the floor view of {ref}")[0] @ b_from_w
    for n in names:
        if len(detections[n]) < MIN_CORNERS:
            board_pose(detections[n], *intrinsics[n], view=f"the floor view of {n}")  # raises, naming it
    world_pts = {n: detections[n].object_points @ w_from_b[:3, :3].T + w_from_b[:3, 3] for n in names}

    def poses(x: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        m = np.eye(4)
        m[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
        m[:3, 3] = x[3:]
        return {n: np.asarray(cam_from_ref[n], dtype=np.float64) @ m for n in names}

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        out = []
        for n, m in poses(x).items():
            k, d = (np.asarray(a, dtype=np.float64) for a in intrinsics[n])
            proj, _ = cv2.projectPoints(world_pts[n], cv2.Rodrigues(m[:3, :3])[0], m[:3, 3], k, d)
            out.append((proj.reshape(-1, 2) - detections[n].uv).ravel())
        return np.concatenate(out)

    x0 = np.concatenate([Rotation.from_matrix(start[:3, :3]).as_rotvec(), start[:3, 3]])
    sol = least_squares(residuals, x0, method="lm", x_scale="jac")
    r = sol.fun.reshape(-1, 2)
    return poses(sol.x), float(np.sqrt(np.mean(np.sum(r * r, axis=1))))

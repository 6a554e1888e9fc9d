"""A stereo pair's relative pose from views of a board seen by both cameras (OpenCV's ``stereoCalibrate``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from binpick.calib.detect import Detection
from binpick.calib.intrinsics import MIN_CORNERS, MIN_VIEWS, CameraCalibration
from binpick.errors import CalibrationError

__all__ = ["StereoCalibration", "calibrate_pair"]


@dataclass(frozen=True)
class StereoCalibration:
    """The right camera's pose relative to the left one.

    Attributes
    ----------
    right_from_left : (4, 4) ndarray
        Maps left-camera coordinates to right-camera coordinates (mm).
    rms_px : float
        RMS reprojection error over both images of every pair used, pixels.
    views : list of str
    """

    right_from_left: NDArray[np.float64]
    rms_px: float
    views: list[str]

    @property
    def baseline_mm(self) -> float:
        return float(np.linalg.norm(self.right_from_left[:3, 3]))


def calibrate_pair(
    left: dict[str, Detection],
    right: dict[str, Detection],
    left_camera: CameraCalibration,
    right_camera: CameraCalibration,
    *,
    min_corners: int = MIN_CORNERS,
) -> StereoCalibration:
    """The pair's extrinsics, each camera's intrinsics held as calibrated.

    Parameters
    ----------
    left, right : dict of str to Detection
        Detections by view name; a view counts when both images show ``min_corners`` common corners.
    left_camera, right_camera : CameraCalibration

    Raises
    ------
    CalibrationError
        Fewer than :data:`MIN_VIEWS` views with enough shared corners, or OpenCV failing.
    """
    import cv2

    obj, il, ir, names = [], [], [], []
    for k in left:
        if k not in right:
            continue
        a, b = left[k].common(right[k])
        if len(a) >= min_corners:
            obj.append(a.object_points.astype(np.float32))
            il.append(a.uv.astype(np.float32).reshape(-1, 1, 2))
            ir.append(b.uv.astype(np.float32).reshape(-1, 1, 2))
            names.append(k)
    if len(names) < MIN_VIEWS:
        msg = (
            f"{len(names)} stereo views show at least {min_corners} board corners in both images; "
            f"the pair's calibration needs {MIN_VIEWS} or more; image the board where both cameras see it"
        )
        raise CalibrationError(msg)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    try:
        rms, *_, r, t, _, _ = cv2.stereoCalibrate(
            obj,
            il,
            ir,
            left_camera.K,
            left_camera.distortion,
            right_camera.K,
            right_camera.distortion,
            left_camera.image_size,
            flags=cv2.CALIB_FIX_INTRINSIC,
            criteria=crit,
        )
    except cv2.error as e:
        msg = f"OpenCV could not calibrate the stereo pair from views {', '.join(names)}: {e.err}"
        raise CalibrationError(msg) from e
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, np.asarray(t).ravel()
    return StereoCalibration(m, float(rms), names)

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
    left_K, right_K : (3, 3) ndarray
        The cameras' intrinsics, refined with the pair (as given when they were held).
    left_distortion, right_distortion : (5,) ndarray
    """

    right_from_left: NDArray[np.float64]
    rms_px: float
    views: list[str]
    left_K: NDArray[np.float64]
    left_distortion: NDArray[np.float64]
    right_K: NDArray[np.float64]
    right_distortion: NDArray[np.float64]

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
    refine_intrinsics: bool = True,
) -> StereoCalibration:
    """The pair's extrinsics, and each camera's intrinsics refined with them.

    Parameters
    ----------
    left, right : dict of str to Detection
        Detections by view name; a view counts when both images show ``min_corners`` common corners.
    left_camera, right_camera : CameraCalibration
        Each camera calibrated on its own: the starting point, and the distortion terms estimated.
    refine_intrinsics : bool
        Refine the focal lengths, principal points and the distortion terms each camera estimated
        together with the extrinsics (OpenCV's ``CALIB_USE_INTRINSIC_GUESS``). A board pose seen by
        both cameras is one pose, not two, which fixes the focal lengths better: a focal error moves a
        camera's distance to the floor board alike (0.04 % at 1 m is 0.4 mm), and with the
        intrinsics held it also tilts the pair's extrinsics. False holds them as given.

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
        rms, k1, d1, k2, d2, r, t, _, _ = cv2.stereoCalibrate(
            obj,
            il,
            ir,
            left_camera.K.copy(),
            left_camera.distortion.copy(),
            right_camera.K.copy(),
            right_camera.distortion.copy(),
            left_camera.image_size,
            flags=_flags(left_camera, right_camera) if refine_intrinsics else cv2.CALIB_FIX_INTRINSIC,
            criteria=crit,
        )
    except cv2.error as e:
        msg = f"OpenCV could not calibrate the stereo pair from views {', '.join(names)}: {e.err}"
        raise CalibrationError(msg) from e
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, np.asarray(t).ravel()
    return StereoCalibration(
        m, float(rms), names, np.asarray(k1, np.float64), _five(d1), np.asarray(k2, np.float64), _five(d2)
    )


def _five(d: np.ndarray) -> NDArray[np.float64]:
    out = np.zeros(5)
    out[: min(5, d.size)] = np.asarray(d, dtype=np.float64).ravel()[:5]
    return out


def _flags(left: CameraCalibration, right: CameraCalibration) -> int:
    """stereoCalibrate's flags refining what each camera's own calibration estimated, no more: k1 (and
    k2, k3 when either camera's fit had them nonzero); no tangential terms when both held them at zero."""
    import cv2

    d = np.vstack([left.distortion, right.distortion])
    flags = cv2.CALIB_USE_INTRINSIC_GUESS
    flags |= cv2.CALIB_FIX_K2 if not d[:, 1].any() else 0
    flags |= cv2.CALIB_FIX_K3 if not d[:, 4].any() else 0
    flags |= cv2.CALIB_ZERO_TANGENT_DIST if not d[:, 2:4].any() else 0
    return flags

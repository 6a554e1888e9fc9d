"""A camera's intrinsics and lens distortion from views of a board (OpenCV's ``calibrateCamera``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from binpick.calib.detect import Detection
from binpick.errors import CalibrationError

__all__ = ["MIN_CORNERS", "MIN_VIEWS", "OUTLIER_PX", "CameraCalibration", "calibrate_intrinsics", "usable_views"]

MIN_VIEWS = 4  # fewer views leave the focal length and the distortion poorly fixed
MIN_CORNERS = 8  # a view with fewer corners fixes no pose reliably
OUTLIER_PX = 0.75  # corners this far from the first fit, and beyond four robust sigmas, are left out


@dataclass(frozen=True)
class CameraCalibration:
    """Intrinsics and distortion of one camera.

    Attributes
    ----------
    K : (3, 3) ndarray
        Intrinsic matrix, pixels.
    distortion : (5,) ndarray
        OpenCV ``(k1, k2, p1, p2, k3)``.
    image_size : (int, int)
        ``(width, height)``.
    rms_px : float
        RMS reprojection error over every corner of every view used, pixels.
    view_rms_px : (V,) ndarray
        RMS reprojection error of each view used.
    views : list of str
        Names of the views used, in order.
    board_poses : list of (4, 4) ndarray
        Board-to-camera pose of each view used (mm).
    inliers : dict of str to Detection
        Each view's corners that the fit kept.
    outliers : int
        Corners left out: those the first fit places farther than :data:`OUTLIER_PX` and four robust
        standard deviations from where they were found (a corner refined onto a nearby edge).
    """

    K: NDArray[np.float64]
    distortion: NDArray[np.float64]
    image_size: tuple[int, int]
    rms_px: float
    view_rms_px: NDArray[np.float64]
    views: list[str]
    board_poses: list[NDArray[np.float64]]
    inliers: dict[str, Detection] = field(default_factory=dict)
    outliers: int = 0


def usable_views(detections: dict[str, Detection], *, min_corners: int = MIN_CORNERS) -> dict[str, Detection]:
    """The views whose detection has at least ``min_corners`` corners."""
    return {k: d for k, d in detections.items() if len(d) >= min_corners}


def _pose(rvec: np.ndarray, tvec: np.ndarray) -> NDArray[np.float64]:
    import cv2

    m = np.eye(4)
    m[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    m[:3, 3] = np.asarray(tvec, dtype=np.float64).ravel()
    return m


def calibrate_intrinsics(
    detections: dict[str, Detection],
    *,
    radial_terms: int = 1,
    tangential: bool = False,
    min_corners: int = MIN_CORNERS,
) -> CameraCalibration:
    """Calibrate one camera from the board corners found in several views.

    Parameters
    ----------
    detections : dict of str to Detection
        By view name; views with fewer than ``min_corners`` corners are left out.
    radial_terms : {1, 2, 3}
        Radial coefficients estimated (k1; k1, k2; k1, k2, k3), the others held at zero. One suits the
        narrow lenses over a bin: across a 30° field the higher terms trade off against the focal length.
    tangential : bool
        Also estimate p1 and p2 (decentring), which trade off against the principal point.
    min_corners : int

    Raises
    ------
    CalibrationError
        Fewer than :data:`MIN_VIEWS` usable views (naming the views without enough corners), views of
        different image sizes, or OpenCV failing.
    """
    import cv2

    use = usable_views(detections, min_corners=min_corners)
    if len(use) < MIN_VIEWS:
        few = sorted(set(detections) - set(use))
        msg = (
            f"{len(use)} of {len(detections)} views show the board with at least {min_corners} corners; "
            f"calibration needs {MIN_VIEWS} or more"
            + (f" (too few corners in: {', '.join(few)})" if few else "")
            + "; image the board in more poses, filling the view"
        )
        raise CalibrationError(msg)
    sizes = {d.image_size for d in use.values()}
    if len(sizes) != 1:
        msg = f"the views have different image sizes {sorted(sizes)}; one camera takes one size"
        raise CalibrationError(msg)
    size = sizes.pop()
    names = list(use)
    if radial_terms not in (1, 2, 3):
        msg = f"radial_terms must be 1, 2 or 3, got {radial_terms}"
        raise CalibrationError(msg)
    flags = (0, cv2.CALIB_FIX_K3, cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3)[3 - radial_terms]
    flags |= 0 if tangential else cv2.CALIB_ZERO_TANGENT_DIST
    keep = {k: np.ones(len(use[k]), dtype=bool) for k in names}
    for it in range(3):  # further passes without the corners the previous fit could not explain
        rms, k, dist, rvecs, tvecs, per_view = _calibrate({n: use[n] for n in names}, keep, size, flags)
        res = {
            n: np.linalg.norm(
                cv2.projectPoints(use[n].object_points, r, t, k, dist)[0].reshape(-1, 2) - use[n].uv, axis=1
            )
            for n, r, t in zip(names, rvecs, tvecs, strict=True)
        }
        allres = np.concatenate([res[n][keep[n]] for n in names])
        limit = max(OUTLIER_PX, 4.0 * 1.4826 * float(np.median(allres)))
        new = {n: res[n] <= limit for n in names}
        if it == 2 or all(np.array_equal(new[n], keep[n]) for n in names):
            break
        keep = new
    outliers = sum(int((~keep[n]).sum()) for n in names)
    d = np.zeros(5)
    d[: dist.size] = dist.ravel()[:5]
    return CameraCalibration(
        np.asarray(k, dtype=np.float64),
        d,
        size,
        float(rms),
        np.asarray(per_view, dtype=np.float64).ravel(),
        names,
        [_pose(r, t) for r, t in zip(rvecs, tvecs, strict=True)],
        {n: use[n].subset(keep[n]) for n in names},
        outliers,
    )


def _calibrate(views: dict[str, Detection], keep: dict[str, np.ndarray], size: tuple[int, int], flags: int):
    import cv2

    names = list(views)
    obj = [views[n].object_points[keep[n]].astype(np.float32) for n in names]
    img = [views[n].uv[keep[n]].astype(np.float32).reshape(-1, 1, 2) for n in names]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    try:
        rms, k, dist, rvecs, tvecs, _, _, per_view = cv2.calibrateCameraExtended(
            obj, img, size, None, None, flags=flags, criteria=crit
        )
    except cv2.error as e:
        msg = f"OpenCV could not calibrate from views {', '.join(names)}: {e.err}"
        raise CalibrationError(msg) from e
    return rms, k, dist, rvecs, tvecs, per_view

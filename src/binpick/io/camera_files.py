"""Camera files a user already has: OpenCV's YAML/XML (``cv2.FileStorage``, as ``calibrateCamera``
scripts and ``stereoCalibrate`` write them) and ROS ``CameraInfo`` YAML (``camera_calibration``'s
output, or a ``sensor_msgs/CameraInfo`` message dumped to YAML).

OpenCV keys read (the first present of each): the intrinsic matrix ``camera_matrix`` / ``cameraMatrix``
/ ``K`` / ``M``; distortion ``distortion_coefficients`` / ``dist_coeffs`` / ``distCoeffs`` / ``D``;
size ``image_width`` and ``image_height``, or ``width`` and ``height``, or ``image_size`` /
``imageSize`` ``[w, h]``; optionally a world-to-camera pose as ``R`` (3 × 3 or a rotation vector
``rvec``) and ``T`` / ``tvec`` (mm).

ROS keys: ``image_width``, ``image_height``, ``camera_matrix.data`` (or a message's ``width``,
``height``, ``K``/``k``), ``distortion_coefficients.data`` (or ``D``/``d``) with ``distortion_model``
``plumb_bob`` or ``rational_polynomial`` (its first five terms, the rest must be zero). ROS gives no
world pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from binpick.errors import BundleError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform

__all__ = ["CameraFile", "read_camera_file", "read_opencv_yaml", "read_ros_camera_info", "write_opencv_yaml"]


@dataclass(frozen=True)
class CameraFile:
    """What a camera file says.

    Attributes
    ----------
    width, height : int
    K : (3, 3) ndarray
    distortion : (5,) ndarray
        OpenCV ``(k1, k2, p1, p2, k3)``.
    pose : RigidTransform or None
        World-to-camera, when the file has one.
    source : str
        ``'opencv'`` or ``'ros'``.
    """

    width: int
    height: int
    K: NDArray[np.float64]
    distortion: NDArray[np.float64]
    pose: RigidTransform | None
    source: str

    def camera(self, pose: RigidTransform | None = None) -> Camera:
        """A :class:`Camera`, its pose ``pose`` or the file's (the identity when neither is given)."""
        p = pose or self.pose or RigidTransform.identity()
        k = self.K
        return Camera(self.width, self.height, k[0, 0], k[1, 1], k[0, 2], k[1, 2], p, self.distortion)


def _five(d: NDArray[np.float64], path: Path) -> NDArray[np.float64]:
    d = np.asarray(d, dtype=np.float64).ravel()
    if d.size > 5 and np.any(d[5:] != 0):
        msg = (
            f"{path}: {d.size} distortion coefficients with non-zero terms past k3; binpick takes (k1, k2, p1, p2, k3)"
        )
        raise BundleError(msg)
    out = np.zeros(5)
    out[: min(5, d.size)] = d[:5]
    return out


def _matrix(k: NDArray[np.float64], path: Path) -> NDArray[np.float64]:
    k = np.asarray(k, dtype=np.float64)
    if k.size != 9:
        msg = f"{path}: the camera matrix has {k.size} numbers; it takes 9 (3 x 3)"
        raise BundleError(msg)
    k = k.reshape(3, 3)
    if k[0, 0] <= 0 or k[1, 1] <= 0 or not np.allclose(k[2], [0, 0, 1]):
        msg = f"{path}: {k.tolist()} is not an intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]"
        raise BundleError(msg)
    return k


def read_opencv_yaml(path: str | Path) -> CameraFile:
    """Read an OpenCV ``FileStorage`` file (YAML or XML).

    Raises
    ------
    BundleError
        Unreadable, or without a camera matrix, distortion or image size (naming the key).
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        msg = f"camera file {p} does not exist"
        raise BundleError(msg)
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except cv2.error as e:
        msg = f"{p} is not an OpenCV FileStorage file ({e.err}); give a YAML with camera_matrix and distortion"
        raise BundleError(msg) from e
    try:
        if not fs.isOpened():
            msg = f"OpenCV cannot open {p} as YAML or XML"
            raise BundleError(msg)

        def node(*names: str):
            for n in names:
                nd = fs.getNode(n)
                if not nd.empty():
                    return nd
            return None

        def need(*names: str):
            nd = node(*names)
            if nd is None:
                msg = f"{p} has none of the keys {', '.join(names)}"
                raise BundleError(msg)
            return nd

        k = _matrix(need("camera_matrix", "cameraMatrix", "K", "M").mat(), p)
        dn = node("distortion_coefficients", "dist_coeffs", "distCoeffs", "D")
        d = _five(dn.mat() if dn is not None else np.zeros(5), p)
        w, h = node("image_width", "width"), node("image_height", "height")
        if w is not None and h is not None:
            size = (int(w.real()), int(h.real()))
        else:
            sz = need("image_size", "imageSize")
            v = [sz.at(i).real() for i in range(sz.size())] if sz.isSeq() else np.ravel(sz.mat()).tolist()
            size = (int(v[0]), int(v[1]))
        pose = None
        rn, tn = node("R", "rvec"), node("T", "tvec")
        if rn is not None and tn is not None:
            r = np.asarray(rn.mat(), dtype=np.float64)
            if r.size == 3:
                r = cv2.Rodrigues(r.reshape(3, 1))[0]
            pose = RigidTransform(r.reshape(3, 3), np.asarray(tn.mat(), dtype=np.float64).ravel())
    finally:
        fs.release()
    return CameraFile(size[0], size[1], k, d, pose, "opencv")


def read_ros_camera_info(path: str | Path) -> CameraFile:
    """Read a ROS ``CameraInfo`` YAML (``camera_calibration``'s file or a dumped message).

    Raises
    ------
    BundleError
        Not YAML, a distortion model binpick does not take, or a missing key (named).
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        msg = f"camera file {p} does not exist"
        raise BundleError(msg)
    try:
        doc = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        msg = f"{p} is not valid YAML: {e}"
        raise BundleError(msg) from e
    if not isinstance(doc, dict):
        msg = f"{p} holds no CameraInfo mapping"
        raise BundleError(msg)

    def data(v):
        return v["data"] if isinstance(v, dict) else v

    try:
        w = int(doc.get("image_width", doc.get("width")))
        h = int(doc.get("image_height", doc.get("height")))
    except TypeError:
        msg = f"{p} lacks image_width and image_height (or width and height)"
        raise BundleError(msg) from None
    km = next((doc[k] for k in ("camera_matrix", "K", "k") if k in doc), None)
    if km is None:
        msg = f"{p} lacks camera_matrix (or K)"
        raise BundleError(msg)
    model = doc.get("distortion_model", "plumb_bob")
    if model not in ("plumb_bob", "rational_polynomial", ""):
        msg = f"{p}: distortion_model {model!r}; binpick takes plumb_bob (k1, k2, p1, p2, k3)"
        raise BundleError(msg)
    dm = next((doc[k] for k in ("distortion_coefficients", "D", "d") if k in doc), [])
    return CameraFile(
        w, h, _matrix(np.array(data(km), dtype=np.float64), p), _five(np.array(data(dm) or []), p), None, "ros"
    )


def read_camera_file(path: str | Path) -> CameraFile:
    """Read a camera file, OpenCV's or ROS's, telling them apart by content (``%YAML:1.0`` or XML is
    OpenCV's; plain YAML with ``camera_matrix.data`` or ``K`` is ROS's)."""
    p = Path(path)
    if not p.is_file():
        msg = f"camera file {p} does not exist"
        raise BundleError(msg)
    head = p.read_text(errors="replace")[:200].lstrip()
    if head.startswith("%YAML") or head.startswith("<?xml") or p.suffix.lower() == ".xml":
        return read_opencv_yaml(p)
    return read_ros_camera_info(p)


def write_opencv_yaml(path: str | Path, camera: Camera, *, with_pose: bool = True) -> Path:
    """Write a camera as OpenCV YAML (``camera_matrix``, ``distortion_coefficients``, size, and ``R``,
    ``T`` world-to-camera when ``with_pose``), as :func:`read_opencv_yaml` reads it."""
    import cv2

    p = Path(path)
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    try:
        fs.write("image_width", camera.width)
        fs.write("image_height", camera.height)
        fs.write("camera_matrix", camera.K)
        fs.write("distortion_coefficients", camera.distortion.reshape(1, 5))
        if with_pose:
            fs.write("R", camera.pose.rotation)
            fs.write("T", camera.pose.translation.reshape(3, 1))
    finally:
        fs.release()
    return p

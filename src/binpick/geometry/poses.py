"""Poses in the forms robot controllers take: 4 × 4 matrices in mm, quaternions, rotation vectors,
Euler angles, and the conventions of four robot vendors; every conversion goes through scipy's
:class:`~scipy.spatial.transform.Rotation`.

A pose is the 4 × 4 homogeneous matrix ``T`` (mm) of a frame in a reference frame: its columns are the
frame's axes and origin in reference coordinates, so ``T @ [x, y, z, 1]`` maps frame coordinates to
reference coordinates.

Formats (:data:`POSE_FORMATS`), angles in radians:

- ``matrix``: ``{'matrix': 4 × 4}``;
- ``quaternion``: ``{'position': [x, y, z], 'quaternion_xyzw': [x, y, z, w]}`` (scipy's and ROS's order,
  ``w >= 0``);
- ``rotvec``: ``{'position', 'rotvec': [rx, ry, rz]}``, the axis times the angle;
- ``euler-zyx``: ``{'position', 'euler_zyx': [a, b, c]}``, intrinsic z-y'-x'' angles,
  ``R = Rz(a) Ry(b) Rx(c)``.

Vendors (:data:`VENDORS`), as their controllers show a pose:

- ``ur`` (Universal Robots ``p[x, y, z, rx, ry, rz]``): position in metres, rotation vector in radians;
- ``abb`` (ABB ``robtarget``): ``trans`` in mm, ``rot`` the quaternion ``[q1, q2, q3, q4] = [w, x, y, z]``;
- ``kuka`` (KUKA ``E6POS``): X, Y, Z mm and A, B, C degrees, ``R = Rz(A) Ry(B) Rx(C)``;
- ``fanuc`` (FANUC ``XYZWPR``): X, Y, Z mm and W, P, R degrees about the fixed x, y, z axes,
  ``R = Rz(R) Ry(P) Rx(W)``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from binpick.errors import InputError
from binpick.geometry.transforms import RigidTransform

__all__ = [
    "POSE_FORMATS",
    "VENDORS",
    "PoseFormat",
    "Vendor",
    "all_formats",
    "as_pose_matrix",
    "format_pose",
    "from_vendor",
    "parse_pose",
    "pose_matrix",
    "to_vendor",
]

PoseFormat = Literal["matrix", "quaternion", "rotvec", "euler-zyx"]
Vendor = Literal["ur", "abb", "kuka", "fanuc"]
POSE_FORMATS: tuple[str, ...] = ("matrix", "quaternion", "rotvec", "euler-zyx")
VENDORS: tuple[str, ...] = ("ur", "abb", "kuka", "fanuc")


def pose_matrix(rotation: ArrayLike, position: ArrayLike) -> NDArray[np.float64]:
    """The 4 × 4 matrix of a ``(3, 3)`` rotation and a position (mm)."""
    m = np.eye(4)
    m[:3, :3] = np.asarray(rotation, dtype=np.float64)
    m[:3, 3] = np.asarray(position, dtype=np.float64).reshape(3)
    return m


def as_pose_matrix(pose: ArrayLike | RigidTransform) -> NDArray[np.float64]:
    """A pose as a checked 4 × 4 float matrix (a :class:`RigidTransform` or any 4 × 4 array).

    Raises
    ------
    InputError
        Not 4 × 4, a last row other than ``[0, 0, 0, 1]``, or a rotation part that is not a rotation.
    """
    if isinstance(pose, RigidTransform):
        return pose.matrix()
    m = np.asarray(pose, dtype=np.float64)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        msg = f"a pose is a finite 4x4 matrix, got shape {m.shape}"
        raise InputError(msg)
    if not np.allclose(m[3], [0, 0, 0, 1]):
        msg = f"a pose matrix's last row must be [0, 0, 0, 1], got {m[3].tolist()}"
        raise InputError(msg)
    r = m[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        msg = "a pose matrix's upper-left 3x3 block must be a rotation (orthonormal, determinant +1)"
        raise InputError(msg)
    return m


def _rotation(m: NDArray[np.float64]) -> Rotation:
    return Rotation.from_matrix(m[:3, :3])


def _quat_xyzw(rot: Rotation) -> NDArray[np.float64]:
    q = rot.as_quat()
    return -q if q[3] < 0 else q


def format_pose(pose: ArrayLike | RigidTransform, fmt: PoseFormat = "matrix") -> dict[str, list]:
    """A pose in one of :data:`POSE_FORMATS` (module docstring), as JSON-ready lists.

    Raises
    ------
    InputError
        An unknown format or a matrix that is not a pose.
    """
    m = as_pose_matrix(pose)
    if fmt == "matrix":
        return {"matrix": m.tolist()}
    rot = _rotation(m)
    pos = m[:3, 3].tolist()
    if fmt == "quaternion":
        return {"position": pos, "quaternion_xyzw": _quat_xyzw(rot).tolist()}
    if fmt == "rotvec":
        return {"position": pos, "rotvec": rot.as_rotvec().tolist()}
    if fmt == "euler-zyx":
        return {"position": pos, "euler_zyx": rot.as_euler("ZYX").tolist()}
    msg = f"unknown pose format {fmt!r}; choose one of {', '.join(POSE_FORMATS)}"
    raise InputError(msg)


def all_formats(pose: ArrayLike | RigidTransform) -> dict[str, list]:
    """A pose in every format at once: ``matrix``, ``position``, ``quaternion_xyzw``, ``rotvec``, ``euler_zyx``."""
    out: dict[str, list] = {}
    for fmt in POSE_FORMATS:
        out.update(format_pose(pose, fmt))  # type: ignore[arg-type]
    return out


def parse_pose(d: dict, fmt: PoseFormat | None = None) -> NDArray[np.float64]:
    """The 4 × 4 matrix of a pose written by :func:`format_pose` (``fmt`` guessed from the keys when None).

    Raises
    ------
    InputError
        The keys of no format, or values of the wrong length.
    """
    keys = {"matrix": "matrix", "quaternion": "quaternion_xyzw", "rotvec": "rotvec", "euler-zyx": "euler_zyx"}
    if fmt is None:
        fmt = next((f for f, k in keys.items() if k in d), None)  # type: ignore[assignment]
        if fmt is None:
            msg = f"a pose needs one of the keys {', '.join(keys.values())}; got {', '.join(d) or 'none'}"
            raise InputError(msg)
    if fmt not in keys:
        msg = f"unknown pose format {fmt!r}; choose one of {', '.join(POSE_FORMATS)}"
        raise InputError(msg)
    try:
        if fmt == "matrix":
            return as_pose_matrix(d["matrix"])
        pos = _vector(d["position"], 3, "position")
        v = np.asarray(d[keys[fmt]], dtype=np.float64)
        if fmt == "quaternion":
            rot = Rotation.from_quat(_vector(v, 4, "quaternion_xyzw"))
        elif fmt == "rotvec":
            rot = Rotation.from_rotvec(_vector(v, 3, "rotvec"))
        else:
            rot = Rotation.from_euler("ZYX", _vector(v, 3, "euler_zyx"))
    except KeyError as e:
        msg = f"a {fmt} pose lacks {e.args[0]!r}"
        raise InputError(msg) from None
    return pose_matrix(rot.as_matrix(), pos)


def _vector(v: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64).ravel()
    if a.size != n or not np.isfinite(a).all():
        msg = f"{name} takes {n} finite numbers, got {np.asarray(v).tolist()}"
        raise InputError(msg)
    if name == "quaternion_xyzw" and np.linalg.norm(a) < 1e-12:
        msg = "quaternion_xyzw is zero; a rotation's quaternion has unit length"
        raise InputError(msg)
    return a


def to_vendor(pose: ArrayLike | RigidTransform, vendor: Vendor) -> dict[str, list]:
    """A pose as a vendor's controller writes it (module docstring): UR metres and rotation vector,
    ABB ``trans``/``rot`` (w first), KUKA X Y Z A B C, FANUC X Y Z W P R (degrees).

    Raises
    ------
    InputError
        An unknown vendor or a matrix that is not a pose.
    """
    m = as_pose_matrix(pose)
    rot = _rotation(m)
    p = m[:3, 3]
    if vendor == "ur":
        return {"p": [*(p / 1000.0).tolist(), *rot.as_rotvec().tolist()]}
    if vendor == "abb":
        x, y, z, w = _quat_xyzw(rot)
        return {"trans": p.tolist(), "rot": [float(w), float(x), float(y), float(z)]}
    if vendor == "kuka":
        a, b, c = np.degrees(rot.as_euler("ZYX"))
        return {"X": float(p[0]), "Y": float(p[1]), "Z": float(p[2]), "A": float(a), "B": float(b), "C": float(c)}
    if vendor == "fanuc":
        w, pp, r = np.degrees(rot.as_euler("xyz"))
        return {"X": float(p[0]), "Y": float(p[1]), "Z": float(p[2]), "W": float(w), "P": float(pp), "R": float(r)}
    msg = f"unknown robot vendor {vendor!r}; choose one of {', '.join(VENDORS)}"
    raise InputError(msg)


def from_vendor(d: dict, vendor: Vendor) -> NDArray[np.float64]:
    """The 4 × 4 matrix (mm) of a pose in a vendor's convention, as :func:`to_vendor` writes it.

    Raises
    ------
    InputError
        An unknown vendor, or the vendor's keys missing.
    """
    try:
        if vendor == "ur":
            v = _vector(d["p"], 6, "p")
            return pose_matrix(Rotation.from_rotvec(v[3:]).as_matrix(), v[:3] * 1000.0)
        if vendor == "abb":
            w, x, y, z = _vector(d["rot"], 4, "rot")
            return pose_matrix(Rotation.from_quat([x, y, z, w]).as_matrix(), _vector(d["trans"], 3, "trans"))
        if vendor in ("kuka", "fanuc"):
            p = [float(d[k]) for k in "XYZ"]
            if vendor == "kuka":
                rot = Rotation.from_euler("ZYX", [float(d[k]) for k in "ABC"], degrees=True)
            else:
                rot = Rotation.from_euler("xyz", [float(d[k]) for k in "WPR"], degrees=True)
            return pose_matrix(rot.as_matrix(), p)
    except KeyError as e:
        msg = f"a {vendor} pose lacks {e.args[0]!r}"
        raise InputError(msg) from None
    msg = f"unknown robot vendor {vendor!r}; choose one of {', '.join(VENDORS)}"
    raise InputError(msg)

"""Rigid transforms and rotations.

Rotations are 3×3 matrices acting on column vectors; a pose ``(R, t)`` maps a point ``x`` in the source
frame to ``R @ x + t`` in the target frame. Quaternions are ``(w, x, y, z)``, as MuJoCo stores them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError

__all__ = [
    "RigidTransform",
    "axis_angle",
    "look_at",
    "matrix_to_quat",
    "perpendicular",
    "quat_to_matrix",
    "random_rotation",
    "rotation_angle",
    "rotation_between",
]


def axis_angle(axis: ArrayLike, angle: float) -> NDArray[np.float64]:
    """Rotation matrix of ``angle`` radians about ``axis`` (Rodrigues' formula)."""
    k = np.asarray(axis, dtype=np.float64)
    n = np.linalg.norm(k)
    if n < 1e-12:
        msg = "axis_angle needs a non-zero axis"
        raise InputError(msg)
    k = k / n
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * (kx @ kx)


def rotation_angle(r: ArrayLike) -> float:
    """Angle in radians of a rotation matrix (geodesic distance from the identity)."""
    c = (np.trace(np.asarray(r, dtype=np.float64)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def perpendicular(a: ArrayLike) -> NDArray[np.float64]:
    """A unit vector perpendicular to unit vector ``a``."""
    a = np.asarray(a, dtype=np.float64)
    helper = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    e = helper - np.dot(helper, a) * a
    return e / np.linalg.norm(e)


def rotation_between(u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """The smallest rotation taking unit vector ``u`` to unit vector ``v`` (a half turn about an axis
    perpendicular to ``u`` when they are opposite)."""
    a, b = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = perpendicular(a)
    return axis_angle(axis, float(np.arctan2(s, c)))


def random_rotation(rng: np.random.Generator) -> NDArray[np.float64]:
    """A rotation drawn uniformly from SO(3) (Shoemake's method)."""
    return quat_to_matrix(_random_quat(rng))


def _random_quat(rng: np.random.Generator) -> NDArray[np.float64]:
    u1, u2, u3 = rng.random(3)
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.array(
        [b * np.cos(2 * np.pi * u3), a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2), b * np.sin(2 * np.pi * u3)]
    )


def quat_to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a quaternion ``(w, x, y, z)``; the quaternion need not be unit length."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix."""
    m = np.asarray(r, dtype=np.float64)
    t = np.trace(m)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 1.0, 0.0)) -> NDArray[np.float64]:
    """World-to-camera rotation of an OpenCV camera at ``eye`` looking at ``target``.

    The camera's z axis points from ``eye`` to ``target``; its y axis (image down) is the component of
    ``-up`` perpendicular to z, so ``up`` in the world appears up in the image.
    """
    e, g, u = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = g - e
    z /= np.linalg.norm(z)
    y = -(u - np.dot(u, z) * z)
    if np.linalg.norm(y) < 1e-9:
        msg = "look_at: 'up' is parallel to the viewing direction; choose another up vector"
        raise InputError(msg)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return np.stack([x, y, z])  # rows are camera axes in world coordinates


@dataclass(frozen=True)
class RigidTransform:
    """A rigid motion ``x -> R x + t``.

    Attributes
    ----------
    rotation : (3, 3) ndarray
    translation : (3,) ndarray, mm
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation, dtype=np.float64).reshape(3)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            msg = f"rotation must be a proper 3x3 rotation matrix, got {r!r}"
            raise InputError(msg)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, m: ArrayLike) -> RigidTransform:
        a = np.asarray(m, dtype=np.float64)
        return cls(a[:3, :3], a[:3, 3])

    def matrix(self) -> NDArray[np.float64]:
        """The 4×4 homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.translation
        return m

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Transform ``(..., 3)`` points."""
        p = np.asarray(points, dtype=np.float64)
        return p @ self.rotation.T + self.translation

    def apply_vectors(self, vectors: ArrayLike) -> NDArray[np.float64]:
        """Rotate ``(..., 3)`` direction vectors (no translation)."""
        return np.asarray(vectors, dtype=np.float64) @ self.rotation.T

    def inverse(self) -> RigidTransform:
        return RigidTransform(self.rotation.T, -self.rotation.T @ self.translation)

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        """Compose: ``(a @ b).apply(x) == a.apply(b.apply(x))``."""
        return RigidTransform(self.rotation @ other.rotation, self.rotation @ other.translation + self.translation)

    def to_dict(self) -> dict[str, list]:
        return {"rotation": self.rotation.tolist(), "translation": self.translation.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> RigidTransform:
        return cls(np.array(d["rotation"], dtype=np.float64), np.array(d["translation"], dtype=np.float64))

"""Geometry: camera model, rigid transforms, the geodesic sphere."""

from binpick.geometry.camera import Camera
from binpick.geometry.sphere import GeodesicSphere
from binpick.geometry.transforms import (
    RigidTransform,
    axis_angle,
    look_at,
    matrix_to_quat,
    perpendicular,
    quat_to_matrix,
    random_rotation,
    rotation_angle,
    rotation_between,
)

__all__ = [
    "Camera",
    "GeodesicSphere",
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

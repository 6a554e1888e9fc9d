"""Pinhole camera with OpenCV radial-tangential distortion.

Camera frame: OpenCV's (x right, y down, z forward). Pixel ``(u, v)`` = (column, row); the centre of
the top-left pixel is ``(0, 0)``. Pose: ``x_cam = R x_world + t``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError
from binpick.geometry.transforms import RigidTransform, look_at

__all__ = ["Camera"]


@dataclass(frozen=True)
class Camera:
    """A calibrated camera.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    fx, fy, cx, cy : float
        Intrinsics in pixels.
    pose : RigidTransform
        World-to-camera transform (mm).
    distortion : (5,) ndarray
        OpenCV ``(k1, k2, p1, p2, k3)``; zeros for an ideal pinhole.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    pose: RigidTransform = field(default_factory=RigidTransform.identity)
    distortion: NDArray[np.float64] = field(default_factory=lambda: np.zeros(5))

    def __post_init__(self) -> None:
        d = np.zeros(5)
        given = np.asarray(self.distortion, dtype=np.float64).ravel()
        if given.size > 5:
            msg = f"distortion takes at most 5 coefficients (k1, k2, p1, p2, k3), got {given.size}"
            raise InputError(msg)
        d[: given.size] = given
        object.__setattr__(self, "distortion", d)
        if self.width < 1 or self.height < 1 or self.fx <= 0 or self.fy <= 0:
            msg = (
                "camera needs positive size and focal lengths, "
                f"got {self.width}x{self.height}, f=({self.fx}, {self.fy})"
            )
            raise InputError(msg)

    @classmethod
    def looking_at(
        cls,
        eye: ArrayLike,
        target: ArrayLike,
        *,
        width: int,
        height: int,
        fov_x_deg: float,
        up: ArrayLike = (0.0, 1.0, 0.0),
        distortion: ArrayLike = (0, 0, 0, 0, 0),
    ) -> Camera:
        """A camera at ``eye`` (world, mm) looking at ``target`` with horizontal field of view ``fov_x_deg``."""
        r = look_at(eye, target, up)
        t = -r @ np.asarray(eye, dtype=np.float64)
        f = 0.5 * width / np.tan(np.radians(fov_x_deg) / 2)
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2, RigidTransform(r, t), np.asarray(distortion))

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3×3 intrinsic matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def center(self) -> NDArray[np.float64]:
        """The optical centre in world coordinates (mm)."""
        return self.pose.inverse().translation

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.distortion != 0))

    def with_size(self, width: int, height: int) -> Camera:
        """The same camera resampled to another image size (intrinsics scaled, same field of view)."""
        sx, sy = width / self.width, height / self.height
        return Camera(
            width,
            height,
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
            self.pose,
            self.distortion,
        )

    def world_to_camera(self, points: ArrayLike) -> NDArray[np.float64]:
        """``(..., 3)`` world points (mm) to the camera frame."""
        return self.pose.apply(points)

    def camera_to_world(self, points: ArrayLike) -> NDArray[np.float64]:
        return self.pose.inverse().apply(points)

    def distort(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Apply the distortion model to ``(..., 2)`` normalised image coordinates."""
        xy = np.asarray(xy, dtype=np.float64)
        if not self.has_distortion:
            return xy
        k1, k2, p1, p2, k3 = self.distortion
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def undistort(self, xy_distorted: ArrayLike, iterations: int = 20) -> NDArray[np.float64]:
        """Invert :meth:`distort` by fixed-point iteration (converges for the mild distortion of real lenses)."""
        xd = np.asarray(xy_distorted, dtype=np.float64)
        if not self.has_distortion:
            return xd
        k1, k2, p1, p2, k3 = self.distortion
        xy = xd.copy()
        for _ in range(iterations):
            x, y = xy[..., 0], xy[..., 1]
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            xy = np.stack([(xd[..., 0] - dx) / radial, (xd[..., 1] - dy) / radial], axis=-1)
        return xy

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Project ``(..., 3)`` world points (mm) to ``(..., 2)`` pixels ``(u, v)``; NaN behind the camera."""
        pc = self.world_to_camera(points)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = pc[..., :2] / np.where(z > 0, z, np.nan)[..., None]
        xy = self.distort(xy)
        return np.stack([self.fx * xy[..., 0] + self.cx, self.fy * xy[..., 1] + self.cy], axis=-1)

    def pixel_rays(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Directions in the camera frame, with z = 1, of the rays through ``(..., 2)`` pixels."""
        uv = np.asarray(uv, dtype=np.float64)
        xd = np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy], axis=-1)
        xy = self.undistort(xd)
        return np.concatenate([xy, np.ones((*xy.shape[:-1], 1))], axis=-1)

    def unproject(self, uv: ArrayLike, depth: ArrayLike) -> NDArray[np.float64]:
        """World points (mm) seen at pixels ``(..., 2)`` with camera-frame z-depth ``depth`` (mm)."""
        rays = self.pixel_rays(uv) * np.asarray(depth, dtype=np.float64)[..., None]
        return self.camera_to_world(rays)

    def __getstate__(self) -> dict:
        """Pickled without :meth:`grid_rays`'s cache (megabytes a camera, made again where needed)."""
        return {k: v for k, v in self.__dict__.items() if k != "_rays"}

    def grid_rays(self, frame: str = "camera") -> NDArray[np.float64]:
        """``(H, W, 3)`` ray directions of every pixel: z = 1 in the camera frame (``frame='camera'``) or
        those turned into the world (``'world'``). Made once per camera and read-only: the undistortion
        of a full image is a pipeline stage's worth of time."""
        cache = self.__dict__.setdefault("_rays", {})
        if frame not in cache:
            if frame == "camera":
                rays = self.pixel_rays(self.pixel_grid())
            elif frame == "world":
                rays = self.pose.inverse().apply_vectors(self.grid_rays("camera"))
            else:
                msg = f"frame must be 'camera' or 'world', got {frame!r}"
                raise InputError(msg)
            rays.setflags(write=False)
            cache[frame] = rays
        return cache[frame]

    def pixel_grid(self) -> NDArray[np.float64]:
        """``(H, W, 2)`` array of pixel coordinates ``(u, v)``."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        return np.stack([u, v], axis=-1)

    def to_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "distortion": self.distortion.tolist(),
            "pose": self.pose.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        try:
            return cls(
                int(d["width"]),
                int(d["height"]),
                float(d["fx"]),
                float(d["fy"]),
                float(d["cx"]),
                float(d["cy"]),
                RigidTransform.from_dict(d["pose"]),
                np.asarray(d.get("distortion", [0] * 5), dtype=np.float64),
            )
        except KeyError as e:
            msg = f"camera description lacks {e.args[0]!r}; it needs width, height, fx, fy, cx, cy and pose"
            raise InputError(msg) from None

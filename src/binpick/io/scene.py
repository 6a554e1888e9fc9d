"""The scene: what a bundle holds in memory — cameras, lights, projector, images by role, ground truth."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from binpick.errors import BundleError
from binpick.geometry.camera import Camera

__all__ = ["PHOTOMETRIC_ROLES", "SCHEMA_VERSION", "STEREO_ROLES", "Scene"]

SCHEMA_VERSION = 1
PHOTOMETRIC_ROLES = ("photometric/0", "photometric/1", "photometric/2")
STEREO_ROLES = ("stereo/left", "stereo/right")


@dataclass
class Scene:
    """A scene bundle in memory (docs/architecture.md, "The scene bundle").

    Attributes
    ----------
    cameras : dict of str to Camera
        By name: ``'photometric'``, ``'stereo/left'``, ``'stereo/right'``.
    images : dict of str to (H, W) ndarray
        By role: ``'photometric/0..2'``, ``'stereo/left'``, ``'stereo/right'``,
        ``'calibration/photometric/0..2'``, ``'calibration/stereo/<k>/left'`` and ``.../right``.
        Integer arrays (uint8 or uint16, linear) as the sensor delivers them.
    image_cameras : dict of str to str
        The camera that took each image.
    lights : list of dict
        Photometric lights: ``{'direction': [x, y, z]}`` unit vector in the photometric camera frame
        from the surface towards the light, plus ``'direction_world'`` and ``'irradiance'``.
    projector : dict or None
        The stereo rig's random-texture projector (pose, field of view, seed).
    calibration : dict
        ``{'photometric': {'object': 'sphere', 'center': [x, y, z] world mm, 'radius': mm},
        'stereo': {'heights': [mm, ...]}}`` for the calibration sets present.
    parts : list of dict
        Ground truth, when known: ``{'id': k, 'model': spec, 'pose': {'rotation', 'translation'}}``
        with the object-to-world pose in mm.
    truth : dict of str to ndarray
        Ground-truth arrays (``truth.npz``): e.g. ``'photometric/depth'``, ``'photometric/normals'``.
    meta : dict
        Anything else (seed, bin, renderer settings, settle report).
    """

    cameras: dict[str, Camera] = field(default_factory=dict)
    images: dict[str, np.ndarray] = field(default_factory=dict)
    image_cameras: dict[str, str] = field(default_factory=dict)
    lights: list[dict] = field(default_factory=list)
    projector: dict | None = None
    calibration: dict = field(default_factory=dict)
    parts: list[dict] = field(default_factory=list)
    truth: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def add_image(self, role: str, image: np.ndarray, camera: str) -> None:
        """Add an image, checking it is an integer (H, W) array of its camera's size."""
        if camera not in self.cameras:
            msg = f"image {role!r} names camera {camera!r}, which the scene lacks; add the camera first"
            raise BundleError(msg)
        cam = self.cameras[camera]
        if image.shape != (cam.height, cam.width):
            msg = (
                f"image {role!r} is {image.shape[1]}x{image.shape[0]} but camera {camera!r} is {cam.width}x{cam.height}"
            )
            raise BundleError(msg)
        if image.dtype not in (np.uint8, np.uint16):
            msg = f"image {role!r} has dtype {image.dtype}; bundles hold uint8 or uint16 linear images"
            raise BundleError(msg)
        self.images[role] = image
        self.image_cameras[role] = camera

    def require(self, roles: Iterable[str]) -> None:
        """Raise a BundleError naming the first missing role."""
        for r in roles:
            if r not in self.images:
                have = ", ".join(sorted(self.images)) or "none"
                msg = f"the scene has no {r!r} image (it has: {have}); render or add it"
                raise BundleError(msg)

    def stack(self, roles: Iterable[str]) -> np.ndarray:
        """The images of ``roles`` as one ``(K, H, W)`` array."""
        roles = list(roles)
        self.require(roles)
        return np.stack([self.images[r] for r in roles])

    @property
    def stereo_heights(self) -> list[float]:
        return [float(h) for h in self.calibration.get("stereo", {}).get("heights", [])]

    def plate_pairs(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The stereo calibration set: ``(left, right)`` images of the plate at each height."""
        n = len(self.stereo_heights)
        roles = [f"calibration/stereo/{k}/{s}" for k in range(n) for s in ("left", "right")]
        self.require(roles)
        return [
            (self.images[f"calibration/stereo/{k}/left"], self.images[f"calibration/stereo/{k}/right"])
            for k in range(n)
        ]

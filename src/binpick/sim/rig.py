"""The imaging rig of the paper's Fig. 1 and Fig. 4: one camera under three distant lights, and a
stereo pair under a random-texture projector. All geometry in world mm (bin floor z = 0, z up)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform, axis_angle, look_at

__all__ = ["RigSettings", "light_directions", "photometric_camera", "projector_pose", "stereo_cameras"]


@dataclass(frozen=True)
class RigSettings:
    """Everything that fixes the cameras, lights, projector, materials and sensor.

    Attributes
    ----------
    width, height : int
        Image size of every camera, pixels.
    spp : int
        Path-tracing samples per pixel.
    max_depth : int
        Longest light path (3 or more keeps one bounce of mutual illumination).
    camera_height : float
        Height of the cameras' optical centres above the floor, mm.
    fov_deg : float
        Horizontal field of view of every camera.
    light_elevation_deg : float
        Elevation of the three distant lights above the floor plane. 60° by default, not 45°: under
        45° lights the default bin's 150 mm walls shadow half of the pile in each image.
    light_azimuths_deg : tuple of float
        Azimuths of the lights, degrees from world +x towards +y.
    material : {'matte', 'glossy'}
        Lambertian, or rough plastic (a Lambertian base under a GGX specular coat).
    albedo : float
        Mean albedo of the parts and of the photometric calibration sphere.
    albedo_jitter : float
        Parts' albedos are drawn uniformly from ``albedo * (1 ± albedo_jitter)``.
    roughness : float
        GGX alpha of the glossy coat.
    baseline : float
        Distance between the stereo cameras' centres, mm.
    verge_deg : float
        Each stereo camera turned inwards by this angle (the pair converges).
    misalign_deg : tuple of float
        ``(roll, tilt)`` of the right camera relative to its ideal pose; the pair is then not rectified.
    distortion_k1 : float
        Radial distortion of both stereo cameras (OpenCV k1); 0 for ideal lenses.
    texture_size : tuple of int
        Cells of the projector's random binary texture (width, height).
    bits : {8, 12, 16}
        Sensor bit depth.
    full_well : float
        Electrons at unit radiance; sets the shot noise.
    read_noise : float
        Read noise in electrons (standard deviation).
    noise : bool
        Off gives the noise-free image, quantised.
    calibration_sphere_radius : float
        Radius of the photometric calibration sphere, mm.
    plate_heights : tuple of float
        Heights of the stereo calibration plate, mm.
    projector : {'random', 'dots', 'speckle', 'none'}
        The stereo pair's projector (:mod:`binpick.sim.projector`): the paper's random binary texture,
        sparse laser dots with defocus, laser speckle, or flood light (the surfaces' own texture only).
    projector_focus_mm, projector_aperture_mm : float
        ``dots``: the distance from the projector at which its dots are sharp, and its lens's aperture
        (the defocus disc is ``aperture · |1/z − 1/z_focus|`` radians).
    dot_fill, dot_px : float
        ``dots``: share of the image the dots cover, and a dot's width (FWHM) in image pixels.
    speckle_grain_px : float
        ``speckle``: the speckle grain, image pixels.
    """

    width: int = 640
    height: int = 480
    spp: int = 64
    max_depth: int = 4
    camera_height: float = 1000.0
    fov_deg: float = 30.0
    light_elevation_deg: float = 60.0
    light_azimuths_deg: tuple[float, float, float] = (90.0, 210.0, 330.0)
    material: str = "matte"
    albedo: float = 0.7
    albedo_jitter: float = 0.1
    roughness: float = 0.12
    baseline: float = 150.0
    verge_deg: float = 4.0
    misalign_deg: tuple[float, float] = (0.3, 0.2)
    distortion_k1: float = -0.02
    texture_size: tuple[int, int] = (320, 240)
    bits: int = 16
    full_well: float = 20000.0
    read_noise: float = 4.0
    noise: bool = True
    calibration_sphere_radius: float = 40.0
    plate_heights: tuple[float, ...] = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0)
    # the stereo projector (binpick.sim.projector)
    projector: Literal["random", "dots", "speckle", "none"] = "random"
    projector_focus_mm: float = 900.0
    projector_aperture_mm: float = 20.0
    dot_fill: float = 0.10
    dot_px: float = 2.5
    speckle_grain_px: float = 2.0
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 12:
            msg = f"image size {self.width}x{self.height} is too small; use at least 16x12"
            raise InputError(msg)
        if self.spp < 1:
            msg = f"spp must be at least 1, got {self.spp}"
            raise InputError(msg)
        if self.material not in ("matte", "glossy"):
            msg = f"material must be 'matte' or 'glossy', got {self.material!r}"
            raise InputError(msg)
        if self.bits not in (8, 12, 16):
            msg = f"bits must be 8, 12 or 16, got {self.bits}"
            raise InputError(msg)
        if len(self.light_azimuths_deg) != 3:
            msg = f"photometric stereo takes three lights, got {len(self.light_azimuths_deg)} azimuths"
            raise InputError(msg)
        if self.max_depth < 2:
            msg = f"max_depth must be at least 2 (direct light), got {self.max_depth}"
            raise InputError(msg)
        self._check_projector()

    def _check_projector(self) -> None:
        from binpick.sim.projector import PROJECTORS

        if self.projector not in PROJECTORS:
            msg = f"projector must be one of {', '.join(PROJECTORS)}, got {self.projector!r}"
            raise InputError(msg)
        if not 0 < self.dot_fill < 0.5 or self.dot_px <= 0 or self.speckle_grain_px <= 0:
            msg = (f"dot_fill must lie in (0, 0.5) and dot_px, speckle_grain_px be positive; got {self.dot_fill}, "
                   f"{self.dot_px}, {self.speckle_grain_px}")
            raise InputError(msg)
        if self.projector_focus_mm <= 0 or self.projector_aperture_mm < 0:
            msg = (f"projector_focus_mm must be positive and projector_aperture_mm not negative; got "
                   f"{self.projector_focus_mm}, {self.projector_aperture_mm}")
            raise InputError(msg)

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> RigSettings:
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in cls.__dataclass_fields__}
        return cls(**kw)


def photometric_camera(s: RigSettings) -> Camera:
    """The single camera straight above the bin centre (image up = world +y)."""
    return Camera.looking_at((0, 0, s.camera_height), (0, 0, 0), width=s.width, height=s.height, fov_x_deg=s.fov_deg)


def light_directions(s: RigSettings) -> np.ndarray:
    """``(3, 3)`` unit vectors in the world frame from the surface towards each distant light."""
    el = np.radians(s.light_elevation_deg)
    az = np.radians(np.asarray(s.light_azimuths_deg))
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full(3, np.sin(el))], -1)


def stereo_cameras(s: RigSettings) -> tuple[Camera, Camera]:
    """Left and right cameras ``baseline`` apart along world x, verged, the right one misaligned."""
    b = s.baseline / 2
    verge_target = s.camera_height - b / np.tan(np.radians(s.verge_deg)) if s.verge_deg > 0 else -np.inf
    cams = []
    for sign in (-1, 1):
        eye = np.array([sign * b, 0.0, s.camera_height])
        tgt = np.array([0.0, 0.0, verge_target]) if np.isfinite(verge_target) else eye - [0, 0, 1]
        r = look_at(eye, tgt, (0, 1, 0))
        if sign > 0:
            roll, tilt = np.radians(s.misalign_deg)
            r = axis_angle((0, 0, 1), roll) @ axis_angle((1, 0, 0), tilt) @ r
        f = 0.5 * s.width / np.tan(np.radians(s.fov_deg) / 2)
        cams.append(
            Camera(
                s.width,
                s.height,
                f,
                f,
                (s.width - 1) / 2,
                (s.height - 1) / 2,
                RigidTransform(r, -r @ eye),
                np.array([s.distortion_k1, 0, 0, 0, 0]),
            )
        )
    return cams[0], cams[1]


def projector_pose(s: RigSettings) -> tuple[np.ndarray, np.ndarray, float]:
    """Projector centre (world mm), its target point, and its horizontal field of view (degrees)."""
    return np.array([0.0, 0.0, s.camera_height]), np.zeros(3), s.fov_deg * 1.15

"""The imaging rig of the paper's Fig. 1 and Fig. 4: one camera under three lights, and a stereo pair
under a random-texture projector. All geometry in world mm (bin floor z = 0, z up).

The photometric lights and sensor come in two presets: ``'ideal'`` (distant lights, a linear
sensor, the calibration sphere of the parts' albedo at the bin's centre, imaged at the scene's
exposure) and ``'realistic'`` (:func:`resolve_preset`: near point lamps, vignetting, a response
curve, a calibration set at another exposure and of another albedo, its spheres off-centre).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform, axis_angle, look_at

__all__ = [
    "LIGHTS",
    "PRESETS",
    "RigSettings",
    "light_directions",
    "light_positions",
    "photometric_camera",
    "projector_pose",
    "resolve_preset",
    "sphere_centres",
    "stereo_cameras",
    "vignette",
]

PRESETS = ("ideal", "realistic")
LIGHTS = ("distant", "near")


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

    The photometric lights and sensor of a real rig:

    preset : {'ideal', 'realistic'}
        ``'realistic'`` draws the fields below from the scene's seed (:func:`resolve_preset`).
    preset_seed : int or None
        The seed the realistic draws came from (set by :func:`resolve_preset`).
    lights : {'distant', 'near'}
        Distant lights (parallel, uniform), or point lamps ``light_distances`` from the bin's centre
        along each light's direction, whose direction and inverse-square fall-off vary across the bin.
    light_distances : tuple of float
        Distance of each near lamp from the bin's centre (world origin), mm.
    light_powers : tuple of float
        Each lamp's output relative to the nominal (irradiance π at the bin's centre).
    vignetting : float
        Brightness lost at the image corners, as a fraction (``1 - v r²`` over the image, r = 1 at a corner).
    response_gamma : float
        Camera response: digital value ∝ exposure^(1 / response_gamma) (1 is linear).
    calibration_exposure : float
        Exposure of the photometric calibration images relative to the scene's.
    sphere_albedo_ratio : float
        Albedo of the calibration sphere over the parts' mean albedo.
    sphere_xy : tuple of float
        World ``(x, y)`` of each calibration sphere on the bin's floor, flattened ``(x0, y0, x1, y1, ...)``, mm.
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
    # --- photometric lights and sensor ---
    preset: str = "ideal"
    preset_seed: int | None = None
    lights: str = "distant"
    light_distances: tuple[float, float, float] = (1000.0, 1000.0, 1000.0)
    light_powers: tuple[float, float, float] = (1.0, 1.0, 1.0)
    vignetting: float = 0.0
    response_gamma: float = 1.0
    calibration_exposure: float = 1.0
    sphere_albedo_ratio: float = 1.0
    sphere_xy: tuple[float, ...] = (0.0, 0.0)

    def __post_init__(self) -> None:
        self._check_photometric()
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

    def _check_photometric(self) -> None:
        if self.preset not in PRESETS:
            msg = f"rig.preset must be one of {', '.join(PRESETS)}; got {self.preset!r}"
            raise InputError(msg)
        if self.lights not in LIGHTS:
            msg = f"rig.lights must be one of {', '.join(LIGHTS)}; got {self.lights!r}"
            raise InputError(msg)
        if len(self.light_distances) != 3 or min(self.light_distances) <= self.camera_height * 0.1:
            least = self.camera_height * 0.1
            msg = f"light_distances takes three distances of at least {least:.0f} mm, got {self.light_distances}"
            raise InputError(msg)
        if len(self.light_powers) != 3 or min(self.light_powers) <= 0:
            msg = f"light_powers takes three positive numbers, got {self.light_powers}"
            raise InputError(msg)
        if not 0 <= self.vignetting < 1:
            msg = f"vignetting must be in [0, 1), got {self.vignetting}"
            raise InputError(msg)
        for name in ("response_gamma", "calibration_exposure", "sphere_albedo_ratio"):
            if not getattr(self, name) > 0:
                msg = f"{name} must be positive, got {getattr(self, name)}"
                raise InputError(msg)
        if len(self.sphere_xy) < 2 or len(self.sphere_xy) % 2:
            msg = f"sphere_xy takes (x, y) pairs, flattened; got {self.sphere_xy}"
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
    """``(3, 3)`` unit vectors in the world frame from the bin's centre towards each light."""
    el = np.radians(s.light_elevation_deg)
    az = np.radians(np.asarray(s.light_azimuths_deg))
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full(3, np.sin(el))], -1)


def light_positions(s: RigSettings) -> np.ndarray:
    """``(3, 3)`` world positions of the near lamps, mm: ``light_distances`` along :func:`light_directions`."""
    return light_directions(s) * np.asarray(s.light_distances, dtype=np.float64)[:, None]


def sphere_centres(s: RigSettings) -> np.ndarray:
    """``(S, 3)`` world centres of the calibration spheres, resting on the bin's floor, mm."""
    xy = np.asarray(s.sphere_xy, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([xy, np.full(len(xy), s.calibration_sphere_radius)])


def vignette(s: RigSettings) -> np.ndarray:
    """``(H, W)`` relative brightness of the photometric camera's lens: ``1 - vignetting r²``, r = 1 at a corner."""
    v, u = np.mgrid[0 : s.height, 0 : s.width].astype(np.float64)
    cu, cv = (s.width - 1) / 2, (s.height - 1) / 2
    r2 = ((u - cu) ** 2 + (v - cv) ** 2) / (cu**2 + cv**2)
    return 1.0 - s.vignetting * r2


def resolve_preset(s: RigSettings, seed: int) -> RigSettings:
    """The rig with its preset's random choices drawn; ``'ideal'`` is returned as it is.

    ``'realistic'`` draws, from ``[preset_seed or seed, 11]``: near lamps 500-2000 mm from the bin's
    centre, each light's azimuth and elevation moved by up to 5°, lamp powers 0.9-1.1, vignetting
    0.1-0.3, a response gamma of 1.0-2.2, a calibration exposure 0.9-1.1 times the scene's, a sphere
    albedo 0.85-1.15 times the parts', three calibration spheres on a ring 80-110 mm from the bin's
    centre (beside where the pile lies, clear of the walls' shadows), and an 8- or 12-bit sensor.
    Drawing again from the result gives the same rig.
    """
    if s.preset == "ideal":
        return s
    ps = int(seed if s.preset_seed is None else s.preset_seed)
    rng = np.random.default_rng([ps, 11])
    el = RigSettings.light_elevation_deg + rng.uniform(-5, 5)
    az = tuple(float(a + rng.uniform(-5, 5)) for a in RigSettings.light_azimuths_deg)
    theta = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(3) / 3
    ring = rng.uniform(80, 110, 3)
    xy = np.column_stack([ring * np.cos(theta), 0.75 * ring * np.sin(theta)]).round(1)
    from dataclasses import replace

    return replace(
        s,
        preset_seed=ps,
        lights="near",
        light_elevation_deg=float(el),
        light_azimuths_deg=az,
        light_distances=tuple(float(x) for x in rng.uniform(500, 2000, 3).round(0)),
        light_powers=tuple(float(x) for x in rng.uniform(0.9, 1.1, 3).round(3)),
        vignetting=round(float(rng.uniform(0.1, 0.3)), 3),
        response_gamma=round(float(rng.uniform(1.0, 2.2)), 3),
        calibration_exposure=round(float(rng.uniform(0.9, 1.1)), 3),
        sphere_albedo_ratio=round(float(rng.uniform(0.85, 1.15)), 3),
        sphere_xy=tuple(float(x) for x in xy.ravel()),
        bits=int(rng.choice([8, 12])),
    )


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

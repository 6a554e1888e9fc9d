"""The scene: what a bundle holds in memory — cameras, lights, projector, images by role, ground truth."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from binpick.errors import BundleError
from binpick.geometry.camera import Camera

__all__ = [
    "MAX_IMAGE_SIDE",
    "PHOTOMETRIC_ROLES",
    "SCHEMA_VERSION",
    "STEREO_ROLES",
    "Scene",
    "check_camera",
    "check_relative_file",
    "check_scene_doc",
]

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


# --- scene.json, checked before anything in it is used ----------------------------------------------------

MAX_IMAGE_SIDE = 16384
"""The largest camera width or height a bundle may declare (pixels); larger is refused as a likely error."""

_DISTORTION_SIZES = (0, 4, 5)


def _where(path: str, key: object) -> str:
    return f"{path}.{key}" if isinstance(key, str) else f"{path}[{key}]"


def _kind(v: object) -> str:
    return "null" if v is None else {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(v), type(v).__name__
    )


def _fail(sj: str, where: str, want: str, got: object) -> BundleError:
    shown = repr(got) if isinstance(got, (int, float, str, bool)) or got is None else _kind(got)
    return BundleError(f"{sj}: {where} must be {want}, got {shown[:60]}; fix it in scene.json")


def _object(v: object, sj: str, where: str) -> dict:
    if not isinstance(v, dict):
        raise _fail(sj, where, "an object", v)
    return v


def _array(v: object, sj: str, where: str) -> list:
    if not isinstance(v, list):
        raise _fail(sj, where, "a list", v)
    return v


def _number(v: object, sj: str, where: str, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _fail(sj, where, "a number", v)
    try:
        f = float(v)
    except OverflowError:  # an integer beyond float's range
        raise _fail(sj, where, "a finite number", v) from None
    if not math.isfinite(f):
        raise _fail(sj, where, "a finite number", v)
    if positive and not f > 0:
        raise _fail(sj, where, "a positive number", v)
    return f


def _integer(v: object, sj: str, where: str, lo: int, hi: int) -> int:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail(sj, where, "a whole number", v)
    if not lo <= v <= hi:
        raise _fail(sj, where, f"between {lo} and {hi}", v)
    return v


def _vector(v: object, sj: str, where: str, n: int) -> list[float]:
    a = _array(v, sj, where)
    if len(a) != n:
        raise _fail(sj, where, f"a list of {n} numbers", f"{len(a)} values")
    return [_number(x, sj, _where(where, k)) for k, x in enumerate(a)]


def _pose(v: object, sj: str, where: str) -> None:
    if not isinstance(v, dict):
        raise _fail(sj, where, "an object {rotation: 3x3 list, translation: [x, y, z]}", v)
    for key in ("rotation", "translation"):
        if key not in v:
            msg = f"{sj}: {where} lacks {key!r}; a pose is {{rotation: 3x3 list, translation: [x, y, z] mm}}"
            raise BundleError(msg)
    rows = _array(v["rotation"], sj, f"{where}.rotation")
    if len(rows) != 3:
        raise _fail(sj, f"{where}.rotation", "3 rows of 3 numbers", f"{len(rows)} rows")
    r = np.array([_vector(row, sj, f"{where}.rotation[{k}]", 3) for k, row in enumerate(rows)])
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        msg = f"{sj}: {where}.rotation is not a rotation matrix (orthonormal, determinant +1); fix it in scene.json"
        raise BundleError(msg)
    _vector(v["translation"], sj, f"{where}.translation", 3)


def check_camera(d: object, sj: str, name: str) -> None:
    """Raise a :class:`BundleError` naming the field when a camera entry of scene.json is not usable."""
    where = f"cameras.{name}"
    cam = _object(d, sj, where)
    for key in ("width", "height", "fx", "fy", "cx", "cy", "pose"):
        if key not in cam:
            msg = f"{sj}: camera {name!r} lacks {key!r}; a camera needs width, height, fx, fy, cx, cy and pose"
            raise BundleError(msg)
    for key in ("width", "height"):
        _integer(cam[key], sj, f"{where}.{key}", 1, MAX_IMAGE_SIDE)
    for key in ("fx", "fy"):
        _number(cam[key], sj, f"{where}.{key}", positive=True)
    for key in ("cx", "cy"):
        _number(cam[key], sj, f"{where}.{key}")
    dist = _array(cam.get("distortion", []), sj, f"{where}.distortion")
    if len(dist) not in _DISTORTION_SIZES:
        raise _fail(sj, f"{where}.distortion", "4 or 5 numbers (k1, k2, p1, p2[, k3])", f"{len(dist)} values")
    for k, x in enumerate(dist):
        _number(x, sj, f"{where}.distortion[{k}]")
    _pose(cam["pose"], sj, f"{where}.pose")


def check_scene_doc(doc: object, sj: str) -> None:
    """Check a parsed scene.json before any of it is used: every field's type, size and finiteness.

    Parameters
    ----------
    doc : object
        ``json.loads`` of the file.
    sj : str
        The file's name, for the messages.

    Raises
    ------
    BundleError
        Naming the field (``cameras.photometric.pose``), what it must be and what it was.
    """
    d = _object(doc, sj, "the top level")
    for name, cam in _object(d.get("cameras", {}), sj, "cameras").items():
        check_camera(cam, sj, name)
    for k, light in enumerate(_array(d.get("lights", []), sj, "lights")):
        lt = _object(light, sj, f"lights[{k}]")
        for key in ("direction", "direction_world"):
            if key in lt:
                v = np.array(_vector(lt[key], sj, f"lights[{k}].{key}", 3))
                if not np.linalg.norm(v) > 0:
                    raise _fail(sj, f"lights[{k}].{key}", "a non-zero direction", "[0, 0, 0]")
        if "irradiance" in lt:
            _number(lt["irradiance"], sj, f"lights[{k}].irradiance")
    if d.get("projector") is not None:
        _object(d["projector"], sj, "projector")
    for role, info in _object(d.get("images", {}), sj, "images").items():
        where = f"images.{role}"
        im = _object(info, sj, where)
        for key in ("file", "camera"):
            if not isinstance(im.get(key), str):
                raise _fail(sj, f"{where}.{key}", "a string", im.get(key))
        check_relative_file(im["file"], sj, f"{where}.file")
    cal = _object(d.get("calibration", {}), sj, "calibration")
    if "photometric" in cal:
        ph = _object(cal["photometric"], sj, "calibration.photometric")
        if "center" in ph:
            _vector(ph["center"], sj, "calibration.photometric.center", 3)
        if "radius" in ph:
            _number(ph["radius"], sj, "calibration.photometric.radius", positive=True)
    if "stereo" in cal:
        st = _object(cal["stereo"], sj, "calibration.stereo")
        for k, h in enumerate(_array(st.get("heights", []), sj, "calibration.stereo.heights")):
            _number(h, sj, f"calibration.stereo.heights[{k}]")
    for k, part in enumerate(_array(d.get("parts", []), sj, "parts")):
        p = _object(part, sj, f"parts[{k}]")
        model = _object(p.get("model"), sj, f"parts[{k}].model")
        if not isinstance(model.get("kind"), str):
            raise _fail(sj, f"parts[{k}].model.kind", "a string ('torus', 'cylinder', 'box', 'mesh', ...)",
                        model.get("kind"))
        if "pose" in p:
            _pose(p["pose"], sj, f"parts[{k}].pose")
        if "id" in p:
            _integer(p["id"], sj, f"parts[{k}].id", 0, 2**31 - 1)
    for k, name in enumerate(_array(d.get("truth", []), sj, "truth")):
        if not isinstance(name, str):
            raise _fail(sj, f"truth[{k}]", "a string", name)
    meta = _object(d.get("meta", {}), sj, "meta")
    if meta.get("bin") is not None:
        b = _object(meta["bin"], sj, "meta.bin")
        if "size" not in b:
            msg = f"{sj}: meta.bin lacks 'size' ([x, y, height] mm)"
            raise BundleError(msg)
        for k, v in enumerate(_vector(b["size"], sj, "meta.bin.size", 3)):
            if not v > 0:
                raise _fail(sj, f"meta.bin.size[{k}]", "a positive number", v)
        if "wall" in b:
            _number(b["wall"], sj, "meta.bin.wall")


def check_relative_file(name: str, sj: str, where: str) -> None:
    """Refuse a file name that would reach outside the bundle folder (absolute, ``..``, a drive)."""
    parts = name.replace("\\", "/").split("/")
    if not name or name.startswith(("/", "\\")) or ":" in name or ".." in parts or "\x00" in name:
        msg = f"{sj}: {where} {name[:60]!r} must name a file inside the bundle folder (no '..', no absolute path)"
        raise BundleError(msg)

"""Mitsuba 3 scenes of the bin, its parts, the lights and the projector, and their rendering.

On the CPU (``llvm_ad_rgb`` where LLVM 19 is installed, else ``scalar_rgb``); the path tracer
(``max_depth`` ≥ 3) gives cast shadows and mutual illumination between parts, which photometric
stereo must flag as impossible triples.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform

__all__ = ["LENS_OVERSAMPLING", "PlyCache", "Surface", "camera_to_world_matrix", "render", "render_camera", "write_ply"]

LENS_OVERSAMPLING = 2  # a distorted lens's pixel is integrated over this many sub-pixels a side
DEFAULT_SPP = 64  # path-tracing samples per pixel when a caller gives none

_LLVM_CANDIDATES = ("/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/llvm-19/lib/libLLVM-19.so")


def choose_variant() -> str:
    """The Mitsuba variant to render with.

    ``$BINPICK_MITSUBA_VARIANT`` when set; otherwise ``llvm_ad_rgb`` when Debian's LLVM 19 is installed
    (about twice as fast on these machines; the machine's LLVM 14 and 15 do not work with Dr.Jit),
    else ``scalar_rgb``. Both give images that agree within the path tracer's noise (tested).
    """
    forced = os.environ.get("BINPICK_MITSUBA_VARIANT")
    if forced:
        return forced
    lib = os.environ.get("DRJIT_LIBLLVM_PATH") or next((p for p in _LLVM_CANDIDATES if os.path.exists(p)), None)
    if lib:
        os.environ.setdefault("DRJIT_LIBLLVM_PATH", lib)
        return "llvm_ad_rgb"
    return "scalar_rgb"


def _mi():  # the mitsuba module, its variant set once
    import mitsuba as mi

    if mi.variant() is None:
        variant = choose_variant()
        try:
            mi.set_variant(variant)
        except (ImportError, AttributeError, RuntimeError):
            mi.set_variant("scalar_rgb")
    return mi


@dataclass(frozen=True)
class Surface:
    """A mesh placed in the world with a material.

    Attributes
    ----------
    ply : Path or None
        Mesh file in the object frame (mm), with vertex normals when ``smooth``; None for the square
        ``[-1, 1]²`` in the object's xy plane (Mitsuba's ``rectangle``, texture coordinates
        ``((x + 1) / 2, (y + 1) / 2)`` with ``v`` running down the texture's rows).
    to_world : (4, 4) ndarray
        Object-to-world transform, mm.
    albedo : float
        Diffuse reflectance.
    glossy : bool
        Rough plastic (GGX coat) instead of Lambertian.
    roughness : float
    smooth : bool
        Interpolate vertex normals (curved parts); False shades flat faces (boxes, meshes).
    texture : (h, w) ndarray or None
        Albedo per texel in [0, 1], replacing ``albedo`` (a printed calibration board); a textured
        surface is Lambertian and reflects on both sides.
    """

    ply: Path | None
    to_world: np.ndarray
    albedo: float
    glossy: bool = False
    roughness: float = 0.12
    smooth: bool = True
    texture: np.ndarray | None = None


def write_ply(mesh: trimesh.Trimesh, path: Path, *, normals: bool) -> Path:
    """Binary little-endian PLY with float32 positions (and vertex normals), as Mitsuba reads it."""
    v = np.asarray(mesh.vertices, dtype=np.float32)
    cols = [v]
    props = ["x", "y", "z"]
    if normals:
        cols.append(np.asarray(mesh.vertex_normals, dtype=np.float32))
        props += ["nx", "ny", "nz"]
    f = np.asarray(mesh.faces, dtype=np.int32)
    header = "ply\nformat binary_little_endian 1.0\n"
    header += f"element vertex {len(v)}\n" + "".join(f"property float {p}\n" for p in props)
    header += f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    faces = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"], faces["i"] = 3, f
    with open(path, "wb") as fh:
        fh.write(header.encode())
        fh.write(np.concatenate(cols, axis=1).astype("<f4").tobytes())
        fh.write(faces.tobytes())
    return path


def camera_to_world_matrix(cam: Camera) -> np.ndarray:
    """Mitsuba's camera-to-world matrix for an OpenCV camera: Mitsuba's camera x points left and y up."""
    inv = cam.pose.inverse()
    m = np.eye(4)
    r = inv.rotation
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = -r[:, 0], -r[:, 1], r[:, 2], inv.translation
    return m


def _sensor(cam: Camera, spp: int, seed: int, sampler: str = "independent", blur_px: float = 0.0) -> dict:
    mi = _mi()
    # a box filter integrates each pixel over its area; a Gaussian one stands for a lens's blur as well
    rfilter = {"type": "gaussian", "stddev": float(blur_px)} if blur_px > 0 else {"type": "box"}
    fov = float(np.degrees(2 * np.arctan(cam.width / (2 * cam.fx))))
    return {
        "type": "perspective",
        "fov": fov,
        "fov_axis": "x",
        "principal_point_offset_x": float((cam.cx - (cam.width - 1) / 2) / cam.width),
        "principal_point_offset_y": float((cam.cy - (cam.height - 1) / 2) / cam.height),
        "near_clip": 1.0,
        "far_clip": 1e5,
        "to_world": mi.ScalarTransform4f(camera_to_world_matrix(cam).tolist()),
        "film": {
            "type": "hdrfilm",
            "width": cam.width,
            "height": cam.height,
            "pixel_format": "luminance",
            "rfilter": rfilter,
        },
        "sampler": {"type": sampler, "sample_count": int(spp), "seed": int(seed)},
    }


def _bsdf(s: Surface) -> dict:
    if s.texture is not None:
        mi = _mi()
        tex = mi.Bitmap(np.ascontiguousarray(s.texture, dtype=np.float32))  # one channel: grey albedo
        bitmap = {"type": "bitmap", "bitmap": tex, "raw": True, "filter_type": "bilinear"}
        return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": bitmap}}
    rgb = {"type": "rgb", "value": [s.albedo] * 3}
    if s.glossy:
        return {
            "type": "roughplastic",
            "distribution": "ggx",
            "alpha": s.roughness,
            "int_ior": 1.49,
            "diffuse_reflectance": rgb,
            "nonlinear": False,
        }
    return {"type": "diffuse", "reflectance": rgb}


def render(
    camera: Camera,
    surfaces: Sequence[Surface],
    *,
    lights: np.ndarray | None = None,
    lamps: Sequence[tuple[np.ndarray, float]] = (),
    projector: dict | None = None,
    spp: int = DEFAULT_SPP,
    max_depth: int = 4,
    seed: int = 0,
    sampler: str = "independent",
    blur_px: float = 0.0,
) -> np.ndarray:
    """Path-trace one linear grey image.

    Parameters
    ----------
    camera : Camera
        Pinhole (distortion is applied afterwards by the caller).
    surfaces : sequence of Surface
    lights : (L, 3) ndarray, optional
        Distant lights: unit world directions towards each light; irradiance π (so a Lambertian
        surface of albedo ρ facing the light has radiance ρ).
    lamps : sequence of (position, intensity)
        Point lamps: world position (mm) and radiant intensity; a surface ``d`` mm away facing the lamp
        receives irradiance ``intensity / d²``.
    projector : dict, optional
        ``{'texture': (h, w) float array in [0, 1], 'eye', 'target' (world mm), 'fov_deg'}`` and
        optionally ``'filter'`` (``'nearest'``, the default, or ``'bilinear'``); the irradiance at 1 m on
        axis is 1.
    spp, max_depth, seed : int
    sampler : str
        Mitsuba's sampler: ``'independent'``, or a stratified one (``'multijitter'``, ``'stratified'``,
        ``'ldsampler'``) whose few samples a pixel integrate a sharp edge much as a sensor pixel does.
    blur_px : float
        0 (the default): each pixel integrates the image over its own area (a box filter), with no lens
        blur. Above 0: a Gaussian reconstruction filter of that standard deviation, in pixels, in its
        place, a stand-in for a lens's blur (``docs/experiments/lens_blur.py``; :func:`render_camera`
        scales it to its finer image for a distorted lens, whose pixels then average their areas).

    Returns
    -------
    (H, W) float32 ndarray
        Radiance.
    """
    mi = _mi()
    scene: dict = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": int(max_depth)},
        "sensor": _sensor(camera, spp, seed, sampler, blur_px),
    }
    for k, s in enumerate(surfaces):
        to_world = mi.ScalarTransform4f(np.asarray(s.to_world).tolist())
        if s.ply is None:
            scene[f"shape{k}"] = {"type": "rectangle", "to_world": to_world, "bsdf": _bsdf(s)}
            continue
        scene[f"shape{k}"] = {
            "type": "ply",
            "filename": str(s.ply),
            "face_normals": not s.smooth,
            "to_world": to_world,
            "bsdf": _bsdf(s),
        }
    for k, d in enumerate(np.zeros((0, 3)) if lights is None else lights):
        scene[f"light{k}"] = {
            "type": "directional",
            "direction": (-np.asarray(d)).tolist(),
            "irradiance": {"type": "rgb", "value": float(np.pi)},
        }
    for k, (pos, power) in enumerate(lamps):
        scene[f"lamp{k}"] = {
            "type": "point",
            "position": [float(x) for x in pos],
            "intensity": {"type": "rgb", "value": float(power)},
        }
    if projector is not None:
        tex = np.ascontiguousarray(np.repeat(np.asarray(projector["texture"], dtype=np.float32)[..., None], 3, 2))
        scene["projector"] = {
            "type": "projector",
            "irradiance": {
                "type": "bitmap", "bitmap": mi.Bitmap(tex), "filter_type": projector.get("filter", "nearest"),
                "raw": True,
            },
            "scale": 1e6,
            "fov": float(projector["fov_deg"]),
            "to_world": mi.ScalarTransform4f().look_at(
                origin=list(map(float, projector["eye"])), target=list(map(float, projector["target"])), up=[0, 1, 0]
            ),
        }
    img = np.array(mi.render(mi.load_dict(scene), seed=int(seed)), dtype=np.float32)
    return img[..., 0] if img.ndim == 3 else img


def render_camera(camera: Camera, surfaces: Sequence[Surface], *, spp: int = DEFAULT_SPP, **kw) -> np.ndarray:
    """:func:`render` through ``camera``'s lens.

    A distorted lens is rendered as a pinhole image :data:`LENS_OVERSAMPLING` times finer than the
    lens's pixels (with as many samples in all), and each lens pixel averages that image at points
    spread over its own area, as a sensor pixel integrates its own footprint. Resampled at the lens
    pixels' centres instead, the outer board corners of a lens with k1 = -0.02 were found 0.023 px
    inwards (bilinear) or, refined in a smoothed image, 0.029 px outwards (bicubic) of where the lens
    model puts them; integrated, they lie where an undistorted lens's do (``docs/experiments/lens_pixels.py``).
    """
    if not camera.has_distortion:
        return render(camera, surfaces, spp=spp, **kw)
    if kw.get("blur_px"):  # in the finer pinhole image's pixels
        kw = {**kw, "blur_px": kw["blur_px"] * LENS_OVERSAMPLING}
    import cv2

    n = LENS_OVERSAMPLING
    fine, maps = _lens_maps(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy,
                            tuple(np.asarray(camera.distortion, dtype=float).tolist()))
    img = render(dataclasses.replace(fine, pose=camera.pose), surfaces, spp=max(1, -(-spp // (n * n))), **kw)
    out = np.zeros((camera.height, camera.width), dtype=np.float64)
    for mx, my in maps:
        out += cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return (out / len(maps)).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _lens_maps(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, distortion: tuple[float, ...]
) -> tuple[Camera, list[tuple[np.ndarray, np.ndarray]]]:
    """The pinhole camera :func:`render_camera` renders a distorted lens through (its pose the identity),
    and the remap maps into it from the n x n points of each lens pixel. A lens's every image uses the
    same maps, and undistorting them is a tenth of a second a map at 640 x 480: they are made once."""
    lens = Camera(width, height, fx, fy, cx, cy, RigidTransform.identity(), np.asarray(distortion))
    n = LENS_OVERSAMPLING
    grid = lens.pixel_grid().reshape(-1, 2)
    offsets = (np.arange(n) + 0.5) / n - 0.5
    rays = [lens.pixel_rays(grid + np.array([ox, oy]))[:, :2] for oy in offsets for ox in offsets]
    reach = np.abs(lens.pixel_rays(grid)[:, :2]).max(axis=0)  # the pixel centres' (the +2 px covers the rest)
    half_w, half_h = int(np.ceil(reach[0] * fx)) + 2, int(np.ceil(reach[1] * fy)) + 2
    # the pinhole image's pixel centres at n x n points of each lens-sized pixel
    fine = Camera(
        n * (2 * half_w + 1), n * (2 * half_h + 1), n * fx, n * fy,
        n * half_w + (n - 1) / 2, n * half_h + (n - 1) / 2, RigidTransform.identity(),
    )
    maps = [
        (
            (r[:, 0] * fine.fx + fine.cx).reshape(height, width).astype(np.float32),
            (r[:, 1] * fine.fy + fine.cy).reshape(height, width).astype(np.float32),
        )
        for r in rays
    ]
    return fine, maps


class PlyCache:
    """PLY files of meshes, written once per mesh into a temporary folder that lives with the object."""

    def __init__(self) -> None:
        self._dir = tempfile.TemporaryDirectory(prefix="binpick-ply-")
        self._paths: dict[tuple[int, bool], Path] = {}

    def get(self, mesh: trimesh.Trimesh, *, smooth: bool) -> Path:
        key = (id(mesh), smooth)
        if key not in self._paths:
            self._paths[key] = write_ply(mesh, Path(self._dir.name) / f"m{len(self._paths)}.ply", normals=smooth)
        return self._paths[key]

    def close(self) -> None:
        self._dir.cleanup()

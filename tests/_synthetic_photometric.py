"""Synthetic photometric-stereo scenes for the tests: analytic spheres and a ray-cast torus on a floor.

Everything is orthographic and in binpick's camera frame (x right, y down, z forward); the viewer
is at -z, so normals facing it have n_z < 0 and lights (towards the light) have l_z < 0.
Reflectance: Lambertian ``albedo · max(n·l, 0)``, plus, for glossy scenes, a Blinn-Phong lobe
``specular · max(n·h, 0)^shininess`` on the lit side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from binpick.geometry import Camera, axis_angle
from binpick.objects import torus

SHAPE = (120, 160)  # (H, W)
VIEW = np.array([0.0, 0.0, -1.0])  # towards the viewer


def lights(zenith_deg: float = 30.0, azimuths_deg: tuple[float, ...] = (0.0, 120.0, 240.0)) -> NDArray[np.float64]:
    """Unit light directions, ``zenith_deg`` off the viewing axis, at the given azimuths."""
    z, a = np.radians(zenith_deg), np.radians(azimuths_deg)
    return np.stack([np.sin(z) * np.cos(a), np.sin(z) * np.sin(a), -np.cos(z) * np.ones_like(a)], 1)


LIGHTS = lights()


def shade(
    normals: NDArray[np.float64], light_dirs: NDArray[np.float64], *, albedo: float | NDArray = 1.0,
    specular: float = 0.0, shininess: float = 30.0,
) -> NDArray[np.float64]:
    """``(K, ...)`` brightness of ``(..., 3)`` normals under ``(K, 3)`` lights."""
    out = []
    for li in light_dirs:
        nl = normals @ li
        b = albedo * np.clip(nl, 0, None)
        if specular:
            h = (li + VIEW) / np.linalg.norm(li + VIEW)
            b = b + specular * np.clip(normals @ h, 0, None) ** shininess * (nl > 0)
        out.append(b)
    return np.stack(out)


@dataclass
class Scene:
    images: NDArray[np.float32]  # (3, H, W)
    normals: NDArray[np.float64]  # (H, W, 3), NaN where not on the object
    mask: NDArray[np.bool_]  # pixels wholly on the object
    shadow: NDArray[np.bool_]  # (3, H, W) cast shadow (occluded from light k), not attached
    attached: NDArray[np.bool_]  # (3, H, W) n · l <= 0


def sphere(
    *, center: tuple[float, float] = (80.0, 60.0), radius: float = 52.0, light_dirs: NDArray = LIGHTS,
    albedo: float = 0.8, specular: float = 0.0, shininess: float = 30.0, ambient: float = 0.0,
    background: float = 0.0, noise: float = 0.0, seed: int = 0, shape: tuple[int, int] = SHAPE, aa: int = 4,
) -> Scene:
    """A sphere seen orthographically, anti-aliased by ``aa × aa`` samples per pixel."""
    h, w = shape
    off = (np.arange(aa) + 0.5) / aa - 0.5
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    acc = np.zeros((len(light_dirs), h, w))
    for du in off:
        for dv in off:
            x, y = (u + du - center[0]) / radius, (v + dv - center[1]) / radius
            r2 = x * x + y * y
            n = np.stack([x, y, -np.sqrt(np.clip(1 - r2, 0, None))], -1)
            b = shade(n, light_dirs, albedo=albedo, specular=specular, shininess=shininess) + ambient
            acc += np.where(r2 < 1, b, background)
    images = acc / aa**2
    if noise:
        images = images + np.random.default_rng(seed).normal(0, noise, images.shape)
    x, y = (u - center[0]) / radius, (v - center[1]) / radius
    r2 = x * x + y * y
    mask = np.hypot(u - center[0], v - center[1]) < radius - 0.75
    normals = np.where(mask[..., None], np.stack([x, y, -np.sqrt(np.clip(1 - r2, 0, None))], -1), np.nan)
    attached = np.stack([(normals @ li) <= 0 for li in light_dirs]) & mask
    return Scene(images.astype(np.float32), normals, mask, np.zeros_like(attached), attached)


def torus_on_floor(
    *, tilt_deg: float = 25.0, mm_per_px: float = 0.8, light_dirs: NDArray = LIGHTS, albedo: float = 0.8,
    floor_albedo: float = 0.5, specular: float = 0.0, shininess: float = 30.0, ambient: float = 0.0,
    noise: float = 0.0, seed: int = 0, shape: tuple[int, int] = SHAPE,
) -> Scene:
    """The default torus (R 30 mm, r 10 mm) tilted by ``tilt_deg`` about x, above a floor, ray-cast.

    Normals are the analytic torus normals at the mesh hit points; cast shadows come from rays
    towards each light. The floor faces the camera; ``mask`` is the torus only.
    """
    h, w = shape
    model = torus()
    rot = axis_angle([1.0, 0.0, 0.0], np.radians(tilt_deg))
    centre = np.array([0.0, 0.0, 300.0])
    mesh = model.mesh.copy()
    mesh.apply_transform(_pose(rot, centre))
    floor_z = float(mesh.bounds[1, 2]) + 5.0
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x, y = (u - (w - 1) / 2) * mm_per_px, (v - (h - 1) / 2) * mm_per_px
    origins = np.stack([x.ravel(), y.ravel(), np.zeros(h * w)], 1)
    dirs = np.tile([0.0, 0.0, 1.0], (h * w, 1))
    caster = trimesh.ray.ray_triangle.RayMeshIntersector(mesh) if not trimesh.ray.has_embree else mesh.ray
    loc, ray, _ = caster.intersects_location(origins, dirs, multiple_hits=False)
    points = origins + dirs * floor_z
    normals = np.tile([0.0, 0.0, -1.0], (h * w, 1))
    on = np.zeros(h * w, bool)
    on[ray] = True
    points[ray] = loc
    # The torus's own normal: away from the nearest point of its centre circle.
    pt = (loc - centre) @ rot
    ring = pt.copy()
    ring[:, 2] = 0
    ring *= model.params["major_radius"] / np.linalg.norm(ring, axis=1, keepdims=True)
    nt = pt - ring
    normals[ray] = (nt / np.linalg.norm(nt, axis=1, keepdims=True)) @ rot.T
    alb = np.where(on, albedo, floor_albedo)
    shadow, attached, images = [], [], []
    for li in light_dirs:
        start = points + normals * 1e-3
        hit = caster.intersects_any(start, np.tile(li, (h * w, 1)))
        nl = normals @ li
        b = alb * np.clip(nl, 0, None) * ~hit
        if specular:
            hv = (li + VIEW) / np.linalg.norm(li + VIEW)
            b = b + np.where(on, specular, 0.0) * np.clip(normals @ hv, 0, None) ** shininess * (nl > 0) * ~hit
        images.append((b + ambient).reshape(h, w))
        shadow.append((hit & (nl > 0)).reshape(h, w))
        attached.append((nl <= 0).reshape(h, w))
    imgs = np.stack(images)
    if noise:
        imgs = imgs + np.random.default_rng(seed).normal(0, noise, imgs.shape)
    nmap = normals.reshape(h, w, 3)
    return Scene(imgs.astype(np.float32), nmap, on.reshape(h, w), np.stack(shadow), np.stack(attached))


def _pose(rot: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, t
    return m


def errors_deg(normals: NDArray, truth: NDArray, where: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Angular errors in degrees at ``where`` (NaN where ``normals`` has none)."""
    a, b = normals[where].astype(np.float64), truth[where]
    dot = np.clip((a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1), -1, 1)
    return np.degrees(np.arccos(dot))


def perspective_sphere(
    camera: Camera, centre: NDArray[np.float64], radius: float, *, light_dirs: NDArray = LIGHTS,
    albedo: float = 0.8, aa: int = 4,
) -> Scene:
    """A Lambertian sphere of ``radius`` mm at ``centre`` (camera frame, mm) seen through ``camera``."""
    h, w = camera.height, camera.width
    off = (np.arange(aa) + 0.5) / aa - 0.5
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    c = np.asarray(centre, dtype=np.float64)

    def hit(uu: NDArray, vv: NDArray) -> tuple[NDArray, NDArray]:
        rays = camera.pixel_rays(np.stack([uu, vv], -1))
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        b = rays @ c
        disc = b * b - c @ c + radius * radius
        t = b - np.sqrt(np.clip(disc, 0, None))
        return (t[..., None] * rays - c) / radius, disc > 0

    acc = np.zeros((len(light_dirs), h, w))
    for du in off:
        for dv in off:
            n, on = hit(u + du, v + dv)
            acc += np.where(on, shade(n, light_dirs, albedo=albedo), 0.0)
    n, _ = hit(u, v)
    # Pixels whose whole footprint is on the sphere: all four corners hit it.
    mask = np.ones((h, w), bool)
    for du in (-0.5, 0.5):
        for dv in (-0.5, 0.5):
            mask &= hit(u + du, v + dv)[1]
    normals = np.where(mask[..., None], n, np.nan)
    attached = np.stack([(normals @ li) <= 0 for li in light_dirs]) & mask
    return Scene((acc / aa**2).astype(np.float32), normals, mask, np.zeros_like(attached), attached)

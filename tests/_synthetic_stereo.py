"""Synthetic stereo data with exact ground truth, for the PRISM tests.

* :func:`random_dot_pair` — a random-dot left image and the right image warped by a known smooth
  disparity and vertical-offset field (sub-pixel, cubic interpolation of one continuous texture).
* :func:`plate_case` — a plate pair, its truth and the height table of four other plates.
* :func:`swapped_errors` — how a matcher's maps of the swapped and the mirrored pair agree with its own.
* :func:`background_gains` — what a background gives a matcher on a wide wall, and what a loose one costs.
* :func:`plate_rig` / :func:`render_plate` — two pinhole cameras about 1 m above a flat plate, about
  150 mm apart, slightly verged (optionally rolled and distorted), and a projector throwing a random
  texture onto the plate; each image is rendered analytically (ray ∩ plane z = h, then the projector's
  texture at that point).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from binpick.geometry import Camera, RigidTransform, axis_angle


def _texture(rng: np.random.Generator, shape: tuple[int, int], blur: float) -> np.ndarray:
    t = rng.random(shape)
    t = ndimage.gaussian_filter(t, blur, mode="wrap")
    return (t - t.mean()) / t.std()


def _sample(tex: np.ndarray, x: np.ndarray, y: np.ndarray, scale: float) -> np.ndarray:
    """Texture value at continuous texture coordinates ``(x, y) * scale`` (cubic, wrapping)."""
    return ndimage.map_coordinates(tex, [y * scale, x * scale], order=3, mode="grid-wrap")


def disparity_field(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Smooth left-image disparity ``d(u, v)`` (5 .. 11 px) and vertical offset ``e(u, v)`` (±0.6 px)."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    d = 8.0 + 2.0 * np.sin(2 * np.pi * u / w) * np.cos(np.pi * v / h) + 1.0 * (v / h)
    e = 0.6 * np.sin(np.pi * (u / w + v / h))
    return d, e


def slanted_field(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A plane steeply slanted in depth, like a bin wall seen from above: disparity rising 0.45 px per
    pixel down the image (a 16-pixel patch spans 7 px of disparity), and no vertical offset."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return 4.0 + 0.45 * v + 0.02 * u, np.zeros(shape)


def wall_field(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A floor, a wall steeply slanted in depth, and its rim, like a bin's side wall seen at a grazing
    angle: disparity 30 px left of u = 70, falling 0.8 px per pixel to 6 px at u = 100 (the right image
    shows the wall 1.8 times as wide), then 6 px; no vertical offset."""
    h, w = shape
    u = np.broadcast_to(np.arange(w, dtype=np.float64), (h, w))
    return np.interp(u, [0, 70, 100, w], [30.0, 30.0, 6.0, 6.0]), np.zeros(shape)


def wide_wall_field(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A wall as steep as :func:`wall_field`'s and four times as wide, for a 320-pixel-wide image:
    disparity 72 px left of u = 100, falling 0.8 px per pixel to 8 px at u = 180, then 8 px."""
    h, w = shape
    u = np.broadcast_to(np.arange(w, dtype=np.float64), (h, w))
    return np.interp(u, [0, 100, 180, w], [72.0, 72.0, 8.0, 8.0]), np.zeros(shape)


def random_dot_pair(
    shape: tuple[int, int] = (120, 160), *, seed: int = 0, noise: float = 0.01, vertical: bool = True,
    field: Callable[[tuple[int, int]], tuple[np.ndarray, np.ndarray]] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A random-dot pair and its true left disparity and vertical offset (by default
    :func:`disparity_field`, or ``field(shape)``).

    Left ``(u, v)`` shows texture point ``(u, v)``; right ``(u', v')`` shows the texture point ``(u, v)``
    with ``u' = u - d(u, v)``, ``v' = v + e(u, v)``, found by fixed-point iteration.

    Returns
    -------
    left, right : (H, W) float32 ndarray
    d, e : (H, W) float64 ndarray
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    tex = _texture(rng, (h // 2 + 64, w // 2 + 64), 0.7)
    make = field if field is not None else disparity_field
    true_d, true_e = make(shape)
    at = lambda uu, vv: tuple(  # noqa: E731
        ndimage.map_coordinates(f, [vv, uu], order=1, mode="nearest") for f in (true_d, true_e)
    )
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    left = _sample(tex, u, v, 0.5)
    # For every right pixel find the left pixel (u, v) that lands on it.
    ul, vl = u.copy(), v.copy()
    for _ in range(30):
        d, e = at(ul, vl)
        if not vertical:
            e = np.zeros_like(e)
        ul, vl = u + d, v - e
    right = _sample(tex, ul, vl, 0.5)
    d, e = true_d, true_e
    if not vertical:
        e = np.zeros_like(e)
    left = left + noise * rng.standard_normal(left.shape)
    right = right + noise * rng.standard_normal(right.shape)
    return left.astype(np.float32), right.astype(np.float32), d, e


def bright_box_pair(
    seed: int = 0, *, shape: tuple[int, int] = (120, 160), floor: int = 6, top: int = 16, gain: float = 2.5,
    box: tuple[int, int, int, int] = (40, 80, 60, 110),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A textured floor at disparity ``floor`` and, in front of it, a box ``gain`` times brighter at ``top``.

    ``box`` = rows ``v0 .. v1 - 1`` and columns ``u0 .. u1 - 1`` of the left image. The right image is
    composed exactly: the floor shifted by ``floor`` px, the box by ``top`` px pasted over it (it hides the
    floor it covers). A bright part's contour is what spreads its disparity onto the floor beside it.

    Returns
    -------
    left, right : (H, W) float32 ndarray
    d : (H, W) float64 ndarray
        The true left disparity (the floor's pixels the box hides in the right image included).
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    tex = cv2.GaussianBlur(rng.random((h, w + 2 * top)).astype(np.float32), (0, 0), 0.8)
    v0, v1, u0, u1 = box
    inside = np.zeros(tex.shape, bool)
    inside[v0:v1, u0:u1] = True
    lit = tex * np.where(inside, gain, 1.0).astype(np.float32)
    left = lit[:, :w].copy()
    right = lit[:, floor : floor + w].copy()  # right(u') = left(u' + floor)
    src = np.arange(w) + top
    cover = inside[:, src]
    right[cover] = lit[:, src][cover]
    d = np.full(shape, float(floor))
    d[v0:v1, u0:u1] = top

    def noisy(a: np.ndarray) -> np.ndarray:
        return (a + 0.01 * rng.standard_normal(a.shape)).astype(np.float32)

    return noisy(left), noisy(right), d


@dataclass(frozen=True)
class PlateRig:
    """Two cameras and a projector over a flat plate (world mm, z up, floor z = 0)."""

    left: Camera
    right: Camera
    projector: Camera
    texture: np.ndarray


def plate_rig(
    *,
    width: int = 320,
    height: int = 240,
    baseline: float = 150.0,
    distance: float = 1000.0,
    roll_deg: float = 0.3,
    distortion: float = -0.02,
    seed: int = 0,
) -> PlateRig:
    """Stereo cameras ``distance`` above the floor, verged on the floor's centre, with a projector."""
    rng = np.random.default_rng(seed)
    target = np.array([0.0, 0.0, 0.0])
    up = (0.0, 1.0, 0.0)
    cams = []
    for sign, roll in ((-1, 0.0), (1, roll_deg)):
        eye = np.array([sign * baseline / 2, 0.0, distance])
        k1 = distortion if sign > 0 else 0.5 * distortion
        cam = Camera.looking_at(eye, target, width=width, height=height, fov_x_deg=40.0, up=up,
                                distortion=(k1, 0, 0, 0, 0))
        if roll:
            r = axis_angle((0, 0, 1), np.radians(roll)) @ cam.pose.rotation
            cam = Camera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy,
                         RigidTransform(r, r @ -eye), cam.distortion)
        cams.append(cam)
    projector = Camera.looking_at((0.0, 30.0, distance), target, width=256, height=256, fov_x_deg=45.0, up=up)
    tex = _texture(rng, (256, 256), 0.8)
    return PlateRig(cams[0], cams[1], projector, tex)


def render_plate(rig: PlateRig, z: float, *, seed: int = 0, noise: float = 0.005,
                 supersample: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Left and right images of the plate at height ``z`` (mm) under the projected texture."""
    rng = np.random.default_rng(seed)
    out = []
    for cam in (rig.left, rig.right):
        acc = np.zeros((cam.height, cam.width))
        offs = (np.arange(supersample) + 0.5) / supersample - 0.5
        for oy in offs:
            for ox in offs:
                uv = cam.pixel_grid() + np.array([ox, oy])
                p = plane_points(cam, uv, float(z))
                q = rig.projector.project(p)
                acc += _sample(rig.texture, q[..., 0], q[..., 1], 1.0)
        img = acc / supersample**2 + noise * rng.standard_normal(acc.shape)
        out.append(img.astype(np.float32))
    return out[0], out[1]


def plane_points(cam: Camera, uv: np.ndarray, z: float) -> np.ndarray:
    """World points where the rays through pixels ``(..., 2)`` meet the plane of height ``z``."""
    rays = cam.pixel_rays(uv) @ cam.pose.rotation  # camera-frame direction to world: R^T r
    c = cam.center
    t = (z - c[2]) / rays[..., 2]
    return c + t[..., None] * rays


def plate_disparity(rig: PlateRig, z: float) -> tuple[np.ndarray, np.ndarray]:
    """True left disparity and vertical offset of the plate at height ``z``."""
    uv = rig.left.pixel_grid()
    q = rig.right.project(plane_points(rig.left, uv, z))
    return uv[..., 0] - q[..., 0], q[..., 1] - uv[..., 1]


def plate_case(rig: PlateRig, z: float = 60.0) -> tuple:
    """A plate pair at ``z`` mm, its true disparity and heights, and the height table of four other plates."""
    import binpick as bp

    heights = (0.0, 40.0, 80.0, 120.0)
    pairs = [render_plate(rig, h, seed=k) for k, h in enumerate(heights)]
    table = bp.prism.calibrate_heights(pairs, heights, camera=rig.left, degree=1, vertical_degree=1,
                                       spatial_degree=2)
    left, right = render_plate(rig, z, seed=9)
    td, _ = plate_disparity(rig, z)
    return left, right, td, np.full(td.shape, z), table


def swapped_errors(match: Callable[..., object], left: np.ndarray, right: np.ndarray, dm: object,
                   dmax: int) -> tuple[float, float, float, float, float]:
    """A matcher run on the pair swapped (right as left: negative disparities) and on it swapped and
    mirrored (a normal pair again), read at the right pixel each of ``dm``'s matches lands on.

    Returns
    -------
    found, negated, mirrored, back_median, mirror_median : float
        The share of ``dm``'s matches both runs find; the median of ``|back + d|`` and of ``|mirrored - d|``
        there, px; the two runs' median disparities.
    """
    back = match(right, left, min_disparity=-dmax, max_disparity=0)
    mirror = match(right[:, ::-1], left[:, ::-1], min_disparity=0, max_disparity=dmax)
    mirrored = mirror.disparity[:, ::-1]
    w = left.shape[1]
    v, u = np.nonzero(dm.valid)
    ur = np.rint(u - dm.disparity[v, u]).astype(int)
    inside = (ur >= 0) & (ur < w)
    v, u, ur = v[inside], u[inside], ur[inside]
    d = dm.disparity[v, u]
    neg, pos = back.disparity[v, ur], mirrored[v, ur]
    ok = np.isfinite(neg) & np.isfinite(pos)
    return (float(ok.mean()), float(np.median(np.abs(neg[ok] + d[ok]))), float(np.median(np.abs(pos[ok] - d[ok]))),
            float(np.nanmedian(back.disparity)), float(np.nanmedian(mirror.disparity)))


def background_gains(match: Callable[..., object], seeds: tuple[int, ...] = (0, 1, 2)) -> tuple[list, list]:
    """``match(left, right, background)`` on :func:`wide_wall_field` pairs (240 × 320) without a background,
    with the true field and with it 6 px below: the gain of the wall's pixels within 1 px with the true
    field, and the change of the whole pair's with the loose one, one per seed."""
    gains, loose = [], []
    for seed in seeds:
        left, right, d, _ = random_dot_pair((240, 320), seed=seed, vertical=False, field=wide_wall_field)
        wall = np.zeros(d.shape, bool)
        wall[12:-12, 102:178] = True
        within = {}
        for offset in (None, 0.0, -6.0):
            dm = match(left, right, None if offset is None else d + offset)
            within[offset] = dm.valid & (np.abs(dm.disparity - d) <= 1.0)
        gains.append(float(within[0.0][wall].mean() - within[None][wall].mean()))
        loose.append(float(within[-6.0].mean() - within[None].mean()))
    return gains, loose

"""The calibration sphere: find its image, compute its normals, calibrate a table from it.

Without a camera the sphere is seen orthographically: its image is a circle and the normal at
``(u, v)`` is ``((u - cu) / R, (v - cv) / R, -sqrt(1 - ...))``. With a camera the limb is where the
rays graze the sphere: a circular cone of rays around the direction to the sphere's centre, whose
image is an ellipse, not the orthographic circle, and whose normals follow from intersecting each
pixel's ray with the sphere. Both fits are robust (RANSAC, then least squares on the inliers).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from binpick._validate import as_image_stack
from binpick.errors import CalibrationError, InputError
from binpick.geometry import Camera
from binpick.photometric.images import (
    bilinear,
    check_not_black,
    exposures,
    is_integer,
    pixel_points,
    saturation_level,
    subpixel_points,
)
from binpick.photometric.nearlight import NearLights, fit_near_lights, pixel_maps, point_maps
from binpick.photometric.response import check_response, linear_level, linearise
from binpick.photometric.table import DEFAULT_MAX_BYTES, LookupTable, Mode, table_from_samples

__all__ = ["SphereFit", "calibrate_sphere", "find_sphere", "find_spheres"]

_RANSAC_ITERATIONS = 300
_MIN_RADIUS_PX = 6.0
_MIN_INLIERS = 0.5  # share of the blob's outline on the fitted limb
_MIN_FILL = 0.8  # share of the fitted disc covered by the blob
_MIN_SECTORS = 10  # of 16 angular sectors holding limb inliers


@dataclass(frozen=True)
class SphereFit:
    """Where the calibration sphere is in the image.

    Attributes
    ----------
    center : (2,) float64 ndarray
        Image of the sphere's centre ``(u, v)``, pixels (with a camera: the projection of ``direction``).
    radius : float
        Radius of the image circle, pixels (with a camera: ``fx · tan(half_angle)``, approximate).
    inlier_fraction : float
        Share of the outline points within the fit's threshold of the limb.
    direction : (3,) float64 ndarray or None
        With a camera, the unit direction from the optical centre to the sphere's centre (camera frame).
    half_angle : float or None
        With a camera, the half-angle of the cone of rays grazing the sphere, radians.
    camera : Camera or None
    """

    center: NDArray[np.float64]
    radius: float
    inlier_fraction: float
    direction: NDArray[np.float64] | None = None
    half_angle: float | None = None
    camera: Camera | None = None

    def normals_at(self, uv: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Unit normals (camera frame, facing the camera) of the sphere at ``(N, 2)`` pixel points.

        Returns ``(normals (N, 3), on_sphere (N,))``; normals are NaN off the sphere.
        """
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if self.camera is None:
            x = (p[:, 0] - self.center[0]) / self.radius
            y = (p[:, 1] - self.center[1]) / self.radius
            rho2 = x * x + y * y
            on = rho2 < 1
            z = -np.sqrt(np.clip(1 - rho2, 0, None))
            n = np.stack([x, y, z], 1)
        else:
            rays = self.camera.pixel_rays(p)
            rays /= np.linalg.norm(rays, axis=1, keepdims=True)
            # Sphere centre at unit distance along `direction`, radius sin(half_angle).
            b = rays @ self.direction
            disc = b * b - np.cos(self.half_angle) ** 2
            on = disc > 0
            t = b - np.sqrt(np.clip(disc, 0, None))
            n = (t[:, None] * rays - self.direction) / np.sin(self.half_angle)
        n[~on] = np.nan
        return n, on

    def inner_mask(self, shape: tuple[int, int], *, margin: float = 1.5) -> NDArray[np.bool_]:
        """``(H, W)`` pixels at least ``margin`` pixels inside the limb (their footprint on the sphere)."""
        h, w = shape
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        if self.camera is None:
            return np.hypot(u - self.center[0], v - self.center[1]) <= self.radius - margin
        rays = self.camera.pixel_rays(np.stack([u, v], -1))
        ang = np.arccos(np.clip((rays / np.linalg.norm(rays, axis=-1, keepdims=True)) @ self.direction, -1, 1))
        return ang <= self.half_angle - margin / self.camera.fx

    def normal_map(self, shape: tuple[int, int]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """``(H, W, 3)`` normals at pixel centres and the ``(H, W)`` on-sphere mask."""
        h, w = shape
        n, on = self.normals_at(pixel_points(np.ones(shape, bool)))
        return n.reshape(h, w, 3), on.reshape(h, w)


def find_sphere(images: ArrayLike | Sequence[ArrayLike], *, camera: Camera | None = None) -> SphereFit:
    """Find the calibration sphere's image: the brightest blob's outline, fitted by a circle.

    Parameters
    ----------
    images : (K, H, W) array_like
        The sphere under the lights, seen against a darker background.
    camera : Camera, optional
        With it, the limb is fitted as a cone of rays (perspective); without, as an image circle.

    Raises
    ------
    InputError
        All-black images, or a camera of another image size.
    CalibrationError
        No sphere-like blob: too small, its outline not a circle, or cut by the image border.
    """
    return find_spheres(images, camera=camera, count=1)[0]


def find_spheres(
    images: ArrayLike | Sequence[ArrayLike], *, camera: Camera | None = None, count: int | None = None
) -> list[SphereFit]:
    """Find every calibration sphere in the images: the bright blobs whose outlines fit circles.

    The largest blob must be a sphere (as in :func:`find_sphere`); other blobs of at least a quarter
    of its area are kept when they pass the same tests, largest first.

    Parameters
    ----------
    images : (K, H, W) array_like
    camera : Camera, optional
    count : int, optional
        At most this many spheres.

    Raises
    ------
    InputError, CalibrationError
        As :func:`find_sphere`, for the largest blob.
    """
    imgs = as_image_stack(images)
    h, w = imgs.shape[1:]
    check_not_black(imgs, None)
    if camera is not None and (camera.width, camera.height) != (w, h):
        msg = f"camera is {camera.width}x{camera.height} but the images are {w}x{h}; give the camera of these images"
        raise InputError(msg)
    brightest = imgs.max(0)
    blobs, background = _bright_blobs(brightest)
    fits: list[SphereFit] = []
    for i, blob in enumerate(blobs[: count if count is not None else len(blobs)]):
        try:
            fits.append(_fit_blob(brightest, blob, background, camera))
        except CalibrationError:
            if i == 0:
                raise
    return fits


def _fit_blob(brightest: NDArray[np.float32], blob: NDArray[np.bool_], background: float,
              camera: Camera | None) -> SphereFit:
    outline = _outline(blob)
    if outline.shape[0] < 20:
        msg = _refusal("the brightest blob is too small to be a sphere (outline of fewer than 20 points)")
        raise CalibrationError(msg)
    fit = _fit_circle(outline) if camera is None else _fit_cone(outline, camera)
    _check_sphere_like(fit, outline, blob)
    limb = _limb_points(brightest, fit, background)
    if len(limb) >= 20:
        fit = _fit_circle(limb) if camera is None else _fit_cone(limb, camera)
    return fit


def calibrate_sphere(
    images: ArrayLike | Sequence[ArrayLike],
    *,
    camera: Camera | None = None,
    mode: Mode = "brightness",
    bins: int | None = None,
    dark: float | ArrayLike | None = None,
    saturation: float | ArrayLike | None = None,
    tolerance: float | None = None,
    supersample: int = 2,
    margin: float = 1.5,
    max_bytes: int = DEFAULT_MAX_BYTES,
    sphere_radius: float | None = None,
    near: bool | None = None,
    response_gamma: float = 1.0,
    white_level: float | None = None,
    exposure: float | ArrayLike | None = None,
) -> LookupTable:
    """A lookup table from images of a sphere, which is found in the images (Ikeuchi et al. 1986, sec. 2.1).

    With the sphere at two or more places (several spheres in the images, a camera with its pose and
    the spheres' radius), the lamps are fitted as near point lights and every triple, of the spheres
    and of the scenes, is carried to one reference point before indexing
    (:mod:`binpick.photometric.nearlight`).

    Parameters
    ----------
    images : (3, H, W) array_like, any integer or float dtype
        Spheres of the parts' material under the three lights, against a darker background.
    camera : Camera, optional
        The camera's intrinsics make the normals perspective-correct, in that camera's frame;
        without it the view is taken as orthographic.
    mode, bins, dark, saturation, tolerance, max_bytes, response_gamma, white_level, exposure
        As for :func:`binpick.photometric.calibrate`.
    supersample : int
        ``supersample²`` samples per pixel, brightness interpolated bilinearly and normals exact.
    margin : float
        Pixels within ``margin`` of the limb are left out (they mix sphere and background).
    sphere_radius : float, optional
        The spheres' radius, mm: with a camera, it places them in space (near lights need it).
    near : bool, optional
        Fit near lights (True), assume distant lights and use the largest sphere only (False), or
        fit near lights when two or more spheres, a camera and ``sphere_radius`` are there (None).

    Returns
    -------
    LookupTable
        Its ``provenance['sphere']`` records the fit (``provenance['spheres']`` every sphere's), and
        ``provenance['near_lights']`` the lamps.

    Raises
    ------
    InputError
        Not three images, non-finite values, an all-black image; near lights asked for without a
        camera or a sphere radius.
    CalibrationError
        No sphere-like blob in the images, too few pixels lit by all three lights, or near lights
        asked for with only one sphere.
    """
    gamma, white = check_response(response_gamma, white_level)
    imgs = linearise(as_image_stack(images, count=3), gamma, white, integer=is_integer(images))
    if near and (camera is None or sphere_radius is None):
        msg = "near lights need the camera (with its pose) and sphere_radius (mm) to place the spheres in space"
        raise InputError(msg)
    fits = find_spheres(imgs, camera=camera)
    if near and len(fits) < 2:
        msg = f"near lights need the calibration sphere at two or more places; found {len(fits)} sphere"
        raise CalibrationError(msg)
    use_near = bool(near) or (near is None and len(fits) >= 2 and camera is not None and sphere_radius is not None)
    if not use_near:
        fits = fits[:1]
    h, w = imgs.shape[1:]
    union = np.zeros((h, w), bool)
    parts: list[tuple] = []
    for fit in fits:
        inner = fit.inner_mask((h, w), margin=margin)
        points = pixel_points(inner) if supersample == 1 else subpixel_points(inner, supersample)
        normals, on = fit.normals_at(points)
        px_normals, px_on = fit.normals_at(pixel_points(inner))
        union |= inner
        parts.append((fit, inner, points[on], normals[on], px_normals[px_on], pixel_points(inner)[px_on]))
    sat = linear_level(saturation_level(images, saturation), gamma, white)
    source: dict = {"source": "calibrate_sphere", "supersample": supersample, "sphere": _fit_record(fits[0], camera)}
    if len(fits) > 1:
        source["spheres"] = [_fit_record(f, camera) for f in fits]
    raw, mapped, nrm, px_mapped, px_nrm = [], [], [], [], []
    transform = None
    lights = _near_lights(imgs, parts, camera, sphere_radius) if use_near else None
    for fit, _inner, points, normals, pxn, pxp in parts:
        tri = bilinear(imgs, points)
        tri_px = bilinear(imgs, pxp)
        raw.append(tri)
        nrm.append(normals)
        px_nrm.append(pxn)
        if lights is None:
            mapped.append(tri)
            px_mapped.append(tri_px)
        else:
            centre = _centre_mm(fit, sphere_radius)
            mapped.append(np.einsum("nij,nj->ni", point_maps(lights, centre + sphere_radius * normals), tri))
            px_mapped.append(np.einsum("nij,nj->ni", point_maps(lights, centre + sphere_radius * pxn), tri_px))
    if lights is not None:
        transform = pixel_maps(lights, camera)
        source["near_lights"] = {**lights.to_dict(), "camera": camera.to_dict()}
    return table_from_samples(
        imgs, union, np.concatenate(mapped), np.concatenate(nrm), mode=mode, bins=bins, dark=dark,
        saturation=sat, tolerance=tolerance, max_bytes=max_bytes, source=source,
        scatter=(np.concatenate(px_mapped), np.concatenate(px_nrm)), raw_triples=np.concatenate(raw),
        transform=transform, response=(gamma, white), exposure=exposures(exposure),
    )


def _fit_record(fit: SphereFit, camera: Camera | None) -> dict:
    return {"center": fit.center.tolist(), "radius_px": fit.radius, "inlier_fraction": fit.inlier_fraction,
            "perspective": camera is not None}


def _centre_mm(fit: SphereFit, radius: float) -> NDArray[np.float64]:
    """The sphere's centre in the camera frame, mm: along its direction, where the cone's half-angle fits ``radius``."""
    return fit.direction * (radius / np.sin(fit.half_angle))


def _near_lights(imgs: NDArray[np.float32], parts: list[tuple], camera: Camera, radius: float) -> NearLights:
    """Lamps fitted to the light vectors each sphere measures at its centre."""
    from binpick.photometric.lstsq import estimate_lights

    h, w = imgs.shape[1:]
    centres, vectors, shading = [], [], []
    for fit, inner, *_, px_normals, px_points in parts:
        nmap, on = fit.normal_map((h, w))
        est = estimate_lights(imgs, normals=np.where(on[..., None], nmap, 0.0), mask=inner & on)
        centres.append(_centre_mm(fit, radius))
        vectors.append(est.vectors)
        shading.append((px_normals, bilinear(imgs, px_points)))
    return fit_near_lights(np.array(centres), np.array(vectors), plane_normal=camera.pose.rotation[:, 2],
                           shading=shading, radius=radius)


def _refusal(why: str) -> str:
    return (
        f"no sphere-like blob found in the calibration images: {why}; give images of a whole sphere, "
        f"fully inside the frame, against a darker background"
    )


def _bright_blobs(b: NDArray[np.float32]) -> tuple[list[NDArray[np.bool_]], float]:
    """The connected regions clearly brighter than the background (holes filled), largest first, those of
    at least a quarter of the largest's area; and the background level."""
    from skimage.filters import threshold_otsu

    if float(b.max()) <= float(b.min()):
        msg = _refusal("the images are uniform")
        raise CalibrationError(msg)
    t = threshold_otsu(b)
    bg, fg = b[b <= t], b[b > t]
    bg_level = float(np.median(bg))
    bg_noise = 1.4826 * float(np.median(np.abs(bg - bg_level)))
    # Low, so that the dim rim of the sphere (lit at grazing angles) stays in the blob.
    thr = bg_level + max(6 * bg_noise, 0.15 * (float(np.median(fg)) - bg_level))
    fgm = ndimage.binary_opening(b > thr, structure=np.ones((3, 3), bool))
    labels, n = ndimage.label(fgm)
    if n == 0:
        msg = _refusal("nothing stands out from the background")
        raise CalibrationError(msg)
    sizes = np.bincount(labels.ravel())[1:]
    order = np.argsort(-sizes, kind="stable")
    keep = [int(i) for i in order if sizes[i] >= 0.25 * sizes[order[0]]]
    return [ndimage.binary_fill_holes(labels == (1 + i)) for i in keep], bg_level


def _outline(blob: NDArray[np.bool_]) -> NDArray[np.float64]:
    """``(N, 2)`` points ``(u, v)`` on the blob's outer boundary, half-way between in and out pixels."""
    from skimage.measure import find_contours

    padded = np.pad(blob.astype(np.float64), 1)
    contours = find_contours(padded, 0.5)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=len) - 1.0
    return np.stack([c[:, 1], c[:, 0]], 1)


def _limb_points(b: NDArray[np.float32], fit: SphereFit, background: float) -> NDArray[np.float64]:
    """Sub-pixel limb points: where each radial profile crosses half-way from the rim to the background.

    The blob's outline sits where brightness crosses a low threshold, which puts it outside the
    limb by up to half a pixel (an anti-aliased pixel counts as in when a small part of it is on
    the sphere). Half-way between the brightness just inside the limb and the background's is
    where half of a pixel is covered, i.e. the limb itself.
    """
    n = int(np.clip(4 * np.pi * fit.radius, 64, 2048))
    theta = 2 * np.pi * np.arange(n) / n
    direction = np.stack([np.cos(theta), np.sin(theta)], 1)
    radii = fit.radius + np.arange(-2.5, 2.5001, 0.05)
    pts = fit.center + radii[None, :, None] * direction[:, None, :]
    prof = bilinear(b[None], pts.reshape(-1, 2)).reshape(n, len(radii))
    # The brightness at the limb, extrapolated from two fully covered points (shading varies fast there).
    inner = bilinear(b[None], fit.center + (fit.radius - 2.5) * direction)[:, 0]
    rim = bilinear(b[None], fit.center + (fit.radius - 1.5) * direction)[:, 0]
    rim = np.maximum(rim + 1.5 * (rim - inner), 0.5 * rim)
    level = 0.5 * (rim + background)
    above = prof >= level[:, None]
    # The last radius still above the level, then the linear crossing to the next.
    last = len(radii) - 1 - np.argmax(above[:, ::-1], axis=1)
    ok = above.any(1) & (last < len(radii) - 1) & (rim - background > 0)
    i = np.arange(n)[ok]
    j = last[ok]
    p0, p1 = prof[i, j], prof[i, j + 1]
    frac = np.clip((p0 - level[i]) / np.maximum(p0 - p1, 1e-12), 0, 1)
    r = radii[j] + frac * (radii[1] - radii[0])
    return fit.center + r[:, None] * direction[i]


def _circle_through(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
    """Algebraic (Kåsa) circle through ``(M, 2)`` points, M >= 3; None when degenerate."""
    a = np.column_stack([2 * p, np.ones(len(p))])
    rhs = (p * p).sum(1)
    sol, *_ = np.linalg.lstsq(a, rhs, rcond=None)
    r2 = sol[2] + sol[0] ** 2 + sol[1] ** 2
    if not np.isfinite(r2) or r2 <= 0:
        return None
    return sol[:2], float(np.sqrt(r2))


def _fit_circle(pts: NDArray[np.float64]) -> SphereFit:
    rng = np.random.default_rng(0)
    best, best_in = None, np.zeros(len(pts), bool)
    for _ in range(_RANSAC_ITERATIONS):
        c = _circle_through(pts[rng.choice(len(pts), 3, replace=False)])
        if c is None:
            continue
        inl = np.abs(np.hypot(*(pts - c[0]).T) - c[1]) < 1.0
        if inl.sum() > best_in.sum():
            best, best_in = c, inl
    if best is None:
        msg = _refusal("its outline fits no circle")
        raise CalibrationError(msg)
    centre, radius = best
    for _ in range(3):
        centre, radius = _geometric_circle(pts[best_in], centre, radius)
        best_in = np.abs(np.hypot(*(pts - centre).T) - radius) < 1.0
    return SphereFit(np.asarray(centre, float), float(radius), float(best_in.mean()))


def _geometric_circle(
    p: NDArray[np.float64], centre: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.float64], float]:
    """Gauss-Newton on the distances of points to the circle (the algebraic fit is biased for arcs)."""
    x = np.array([centre[0], centre[1], radius], dtype=np.float64)
    for _ in range(10):
        d = p - x[:2]
        rho = np.maximum(np.hypot(*d.T), 1e-12)
        jac = np.column_stack([-d[:, 0] / rho, -d[:, 1] / rho, -np.ones(len(p))])
        dx, *_ = np.linalg.lstsq(jac, -(rho - x[2]), rcond=None)
        x += dx
        if np.abs(dx).max() < 1e-6:
            break
    return x[:2], float(x[2])


def _fit_cone(pts: NDArray[np.float64], camera: Camera) -> SphereFit:
    """Rays grazing a sphere form a circular cone: find unit d, angle α with ``ray · d = cos α``."""
    rays = camera.pixel_rays(pts)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    thr = 1.0 / camera.fx  # one pixel, as an angle near the optical axis
    rng = np.random.default_rng(0)

    def solve(r: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
        # r · w = 1 with w = d / cos α, linear in w.
        wv, *_ = np.linalg.lstsq(r, np.ones(len(r)), rcond=None)
        nw = float(np.linalg.norm(wv))
        if not np.isfinite(nw) or nw < 1:
            return None
        return wv / nw, float(np.arccos(1 / nw))

    def inliers(c: tuple[NDArray[np.float64], float]) -> NDArray[np.bool_]:
        return np.abs(np.arccos(np.clip(rays @ c[0], -1, 1)) - c[1]) < thr

    best, best_in = None, np.zeros(len(pts), bool)
    for _ in range(_RANSAC_ITERATIONS):
        c = solve(rays[rng.choice(len(rays), 3, replace=False)])
        if c is None:
            continue
        inl = inliers(c)
        if inl.sum() > best_in.sum():
            best, best_in = c, inl
    if best is None:
        msg = _refusal("its outline fits no cone of rays")
        raise CalibrationError(msg)
    for _ in range(3):
        c = solve(rays[best_in])
        if c is None:
            break
        best, best_in = c, inliers(c)
    d, alpha = best
    centre = camera.K @ (d / d[2])
    return SphereFit(centre[:2].astype(float), float(camera.fx * np.tan(alpha)), float(best_in.mean()),
                     direction=d, half_angle=alpha, camera=camera)


def _check_sphere_like(fit: SphereFit, outline: NDArray[np.float64], blob: NDArray[np.bool_]) -> None:
    h, w = blob.shape
    if fit.radius < _MIN_RADIUS_PX:
        msg = _refusal(f"the best circle has a radius of {fit.radius:.1f} px (need {_MIN_RADIUS_PX:.0f})")
        raise CalibrationError(msg)
    if fit.inlier_fraction < _MIN_INLIERS:
        msg = _refusal(f"only {fit.inlier_fraction:.0%} of the blob's outline lies on a circle "
                       f"(need {_MIN_INLIERS:.0%})")
        raise CalibrationError(msg)
    on = fit.inner_mask((h, w), margin=1.0)
    fill = float(blob[on].mean()) if on.any() else 0.0
    if fill < _MIN_FILL:
        msg = _refusal(f"the blob covers {fill:.0%} of its best circle (need {_MIN_FILL:.0%})")
        raise CalibrationError(msg)
    cu, cv = fit.center
    if cu - fit.radius < 0 or cv - fit.radius < 0 or cu + fit.radius > w - 1 or cv + fit.radius > h - 1:
        msg = _refusal("the sphere is cut by the image border")
        raise CalibrationError(msg)
    ang = np.arctan2(outline[:, 1] - cv, outline[:, 0] - cu)
    rho = np.hypot(outline[:, 0] - cu, outline[:, 1] - cv)
    near = np.abs(rho - fit.radius) < max(1.5, 0.02 * fit.radius)
    sectors = np.unique(((ang[near] + np.pi) / (2 * np.pi) * 16).astype(int) % 16).size
    if sectors < _MIN_SECTORS:
        msg = _refusal(f"the outline follows a circle over only {sectors} of 16 sectors (need {_MIN_SECTORS})")
        raise CalibrationError(msg)

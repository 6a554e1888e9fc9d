"""Near lights: point lamps fitted from calibration spheres at several places, and the per-pixel map that
undoes the change of their direction and fall-off across the bin.

A lamp at ``P`` of power ``Φ`` gives a point ``X`` the light vector ``s(X) = Φ (P - X) / |P - X|³``
(towards the lamp, scaled by the inverse-square law). A Lambertian surface of normal ``n`` and albedo
``ρ`` then has the triple ``I(X) = ρ S(X) n``, ``S`` the three light vectors as rows; the triple the same
surface would give at a reference point ``X₀`` is ``S(X₀) S(X)⁻¹ I(X)``. The lookup table is built in that
reference frame, and each pixel's triple is carried into it by the pixel's 3 × 3 map, for the point
where the pixel's ray meets a plane at the parts' height (the calibration spheres' centres, parallel
to the floor). An error of the height mostly scales all three channels alike, which the albedo-free
table ignores.

Each sphere gives the three light vectors at its centre (:func:`binpick.photometric.estimate_lights`,
the specular highlight left out); :func:`fit_near_lights` finds the lamps' positions and powers that
explain them, with a gain per sphere (vignetting and albedo differ between the spheres' places).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize

from binpick.errors import CalibrationError
from binpick.geometry import Camera

__all__ = ["NearLights", "fit_near_lights", "pixel_maps", "point_maps", "points_at_heights"]

_FAR_MM = 1e6  # a lamp this far behaves as a distant light; the fit is kept within it


@dataclass(frozen=True)
class NearLights:
    """Three point lamps and the plane the parts are taken to lie on, in the camera frame (mm).

    Attributes
    ----------
    positions : (3, 3) float64 ndarray
        Lamp positions, camera frame (OpenCV), mm.
    powers : (3,) float64 ndarray
        ``Φ`` per lamp: the light vector's length at 1 mm, image units × mm².
    plane_point, plane_normal : (3,) float64 ndarray
        The plane of the parts (a point on it and its unit normal, camera frame).
    reference : (3,) float64 ndarray
        The point of the plane on the optical axis: the lookup table's triples are those seen there.
    residual_deg : float
        Root-mean-square angle between the spheres' measured light directions and the fitted lamps'.
    """

    positions: NDArray[np.float64]
    powers: NDArray[np.float64]
    plane_point: NDArray[np.float64]
    plane_normal: NDArray[np.float64]
    reference: NDArray[np.float64]
    residual_deg: float

    def vectors(self, points: ArrayLike) -> NDArray[np.float64]:
        """``(N, 3, 3)`` light vectors (rows) at ``(N, 3)`` camera-frame points."""
        x = np.asarray(points, dtype=np.float64).reshape(-1, 1, 3)
        d = self.positions[None] - x
        r = np.linalg.norm(d, axis=-1, keepdims=True)
        return self.powers[None, :, None] * d / r**3

    def to_dict(self) -> dict:
        return {
            "positions": self.positions.tolist(), "powers": self.powers.tolist(),
            "plane_point": self.plane_point.tolist(), "plane_normal": self.plane_normal.tolist(),
            "reference": self.reference.tolist(), "residual_deg": self.residual_deg,
        }

    @classmethod
    def from_dict(cls, d: dict) -> NearLights:
        arr = {k: np.asarray(d[k], dtype=np.float64) for k in ("positions", "powers", "plane_point",
                                                                "plane_normal", "reference")}
        return cls(**arr, residual_deg=float(d.get("residual_deg", 0.0)))


def fit_near_lights(
    centres: ArrayLike,
    vectors: ArrayLike,
    *,
    plane_normal: ArrayLike,
    shading: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
    radius: float | None = None,
) -> NearLights:
    """Point lamps from the light vectors measured at two or more sphere centres.

    Parameters
    ----------
    centres : (S, 3) array_like
        Sphere centres, camera frame, mm; S >= 2.
    vectors : (S, 3, 3) array_like
        Per sphere, the three light vectors (rows) measured there, image units.
    plane_normal : (3,) array_like
        Normal of the plane the parts lie on (the floor's), camera frame; the plane passes through
        the centres' mean.
    shading : sequence of ((N, 3), (N, 3)) ndarray pairs, optional
        Per sphere, its pixels' normals and triples: each lamp is then refined on the spheres' shading
        itself (a lamp's direction and distance change across a sphere, which one light vector per
        sphere averages away).
    radius : float, optional
        The spheres' radius, mm (with ``shading``).

    Returns
    -------
    NearLights

    Raises
    ------
    CalibrationError
        Fewer than two spheres, or a fit that does not converge.

    Notes
    -----
    Directions are triangulated first (the point nearest to the rays back along each measured
    direction), then positions, powers and a gain per sphere (the first fixed at 1) are refined by
    least squares on the unit directions and the logarithm of the lengths.
    """
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(vectors, dtype=np.float64).reshape(len(c), 3, 3)
    s = len(c)
    if s < 2:
        msg = f"near lights need the calibration sphere at two or more places, got {s}"
        raise CalibrationError(msg)
    length = np.linalg.norm(v, axis=-1)
    u = v / length[..., None]
    p0 = np.array([_triangulate(c, u[:, k]) for k in range(3)])
    logphi0 = np.log(np.median(length * np.linalg.norm(p0[None] - c[:, None], axis=-1) ** 2, axis=0))
    x0 = np.concatenate([p0.ravel(), logphi0, np.zeros(s - 1)])

    def unpack(x: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
        return x[:9].reshape(3, 3), x[9:12], np.concatenate([[0.0], x[12:]])

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        p, logphi, gain = unpack(x)
        d = p[None] - c[:, None]  # (S, 3 lamps, 3)
        r = np.linalg.norm(d, axis=-1)
        dir_res = (d / r[..., None] - u).ravel()
        len_res = (np.log(length) - (logphi[None] - 2 * np.log(r) + gain[:, None])).ravel()
        return np.concatenate([dir_res, len_res])

    sol = optimize.least_squares(residuals, x0, method="lm", max_nfev=2000)
    if not np.isfinite(sol.x).all():
        msg = "the near-light fit did not converge; check that every sphere is lit by all three lamps"
        raise CalibrationError(msg)
    p, logphi, gain = unpack(sol.x)
    if shading is not None and radius is not None:
        for k in range(3):
            p[k], logphi[k] = _refine_lamp(p[k], logphi[k], gain, c, shading, radius, k)
    far = np.linalg.norm(p - c.mean(0), axis=1) > _FAR_MM
    if far.any():  # ill-conditioned: the lamp is as good as distant
        dirs = u.mean(0)[far]
        p[far] = c.mean(0) + _FAR_MM * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    d = p[None] - c[:, None]
    cos = np.clip((d / np.linalg.norm(d, axis=-1, keepdims=True) * u).sum(-1), -1, 1)
    n = np.asarray(plane_normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    point = c.mean(0)
    # The plane's point on the optical axis (the camera looks along +z).
    reference = np.array([0.0, 0.0, float(n @ point) / n[2]]) if abs(n[2]) > 1e-6 else point
    rms_deg = float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))
    return NearLights(p, np.exp(logphi), point, n, reference, rms_deg)


def _refine_lamp(
    position: NDArray[np.float64],
    logphi: float,
    gain: NDArray[np.float64],
    centres: NDArray[np.float64],
    shading: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]],
    radius: float,
    k: int,
) -> tuple[NDArray[np.float64], float]:
    """Lamp ``k``'s position and log power that best explain the spheres' pixels under it.

    Each pixel ``X = c + R n`` has the brightness ``e^g Φ max(n · (P - X), 0) / |P - X|³``; pixels well
    lit by the lamp's first estimate take part, each sphere's residuals relative to its median
    brightness, with a robust loss that leaves the specular highlight out.
    """
    xs, ns, ys, gs, ws = [], [], [], [], []
    for (normals, triples), c, g in zip(shading, centres, gain, strict=True):
        x = c + radius * normals
        d = position - x
        cos = (normals * d).sum(1) / np.linalg.norm(d, axis=1)
        use = (cos > 0.2) & (triples[:, k] > 0)
        if use.sum() < 10:
            continue
        xs.append(x[use])
        ns.append(normals[use])
        ys.append(triples[use, k])
        gs.append(np.full(int(use.sum()), g))
        ws.append(np.full(int(use.sum()), 1.0 / float(np.median(triples[use, k]))))
    if len(xs) < 2:
        return position, logphi
    x, n, y, g, w = (np.concatenate(a) for a in (xs, ns, ys, gs, ws))

    def residuals(q: NDArray[np.float64]) -> NDArray[np.float64]:
        d = q[:3] - x
        r = np.linalg.norm(d, axis=1)
        model = np.exp(g + q[3]) * np.clip((n * d).sum(1), 0, None) / r**3
        return (y - model) * w

    sol = optimize.least_squares(residuals, np.concatenate([position, [logphi]]), loss="soft_l1", f_scale=0.02,
                                 x_scale="jac", max_nfev=200)
    if not np.isfinite(sol.x).all() or np.linalg.norm(sol.x[:3] - centres.mean(0)) > _FAR_MM:
        return position, logphi
    return sol.x[:3], float(sol.x[3])


def point_maps(lights: NearLights, points: ArrayLike) -> NDArray[np.float64]:
    """``(N, 3, 3)`` maps ``S(X₀) S(X)⁻¹`` carrying a triple seen at each ``(N, 3)`` point to the reference."""
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    s0 = lights.vectors(lights.reference[None])[0]
    # component by component over the points, the inverse by cross products (its columns are those of
    # the rows, over the determinant): many times faster than batched (N, 3, 3) products and inverses
    rows = []
    for k in range(3):
        d = [lights.positions[k, j] - x[:, j] for j in range(3)]
        scale = lights.powers[k] / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) ** 1.5
        rows.append([dj * scale for dj in d])
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = rows
    cols = [  # b × c, c × a, a × b
        (b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0),
        (c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0),
        (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0),
    ]
    inv_det = 1.0 / (a0 * cols[0][0] + a1 * cols[0][1] + a2 * cols[0][2])
    out = np.empty((len(x), 3, 3))
    for i in range(3):
        for k in range(3):
            out[:, i, k] = (s0[i, 0] * cols[k][0] + s0[i, 1] * cols[k][1] + s0[i, 2] * cols[k][2]) * inv_det
    return out


def pixel_maps(lights: NearLights, camera: Camera) -> NDArray[np.float32]:
    """``(9, H · W)`` per-pixel maps at the points where the pixels' rays meet the plane: row ``3 i + j`` holds
    element ``(i, j)`` of every pixel's 3 × 3 map (planar, so that the lookup reads each as a stream)."""
    rays = camera.pixel_rays(camera.pixel_grid().reshape(-1, 2))
    t = float(lights.plane_normal @ lights.plane_point) / (rays @ lights.plane_normal)
    # a ray that misses the plane (or meets it behind the camera) keeps the reference's map
    t = np.where(t > 0, t, float(lights.plane_normal @ lights.plane_point) / lights.plane_normal[2])
    m = point_maps(lights, rays * t[:, None])
    return np.ascontiguousarray(m.reshape(-1, 9).T, dtype=np.float32)


def points_at_heights(camera: Camera, heights: ArrayLike) -> NDArray[np.float64]:
    """``(H, W, 3)`` camera-frame points (mm) where each pixel's ray meets the world height ``heights``.

    Parameters
    ----------
    camera : Camera
        With its pose (world z up).
    heights : (H, W) array_like
        World height (mm) of the surface each pixel sees, e.g. from stereo; NaN where unknown (the
        point is then NaN too).
    """
    h = np.asarray(heights, dtype=np.float64)
    rays = camera.pixel_rays(camera.pixel_grid())
    to_world = camera.pose.inverse()
    centre = to_world.apply(np.zeros(3))
    up = to_world.apply_vectors(rays)[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (h - centre[2]) / up
    return np.where((t > 0)[..., None], rays * t[..., None], np.nan)


def _triangulate(origins: NDArray[np.float64], directions: NDArray[np.float64]) -> NDArray[np.float64]:
    """The point nearest (least squares) to the rays ``origins + t · directions``; far along them if parallel."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for o, d in zip(origins, directions, strict=True):
        proj = np.eye(3) - np.outer(d, d)
        a += proj
        b += proj @ o
    w = np.linalg.eigvalsh(a)
    mean_dir = directions.mean(0) / np.linalg.norm(directions.mean(0))
    if w[0] < 1e-6 * w[-1]:
        return origins.mean(0) + 1e4 * mean_dir
    p = np.linalg.solve(a, b)
    # the lamp is on the lit side of the spheres
    if (p - origins.mean(0)) @ mean_dir <= 0:
        return origins.mean(0) + 1e4 * mean_dir
    return p

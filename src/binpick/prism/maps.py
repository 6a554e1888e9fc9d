"""Results of PRISM stereo: the disparity map, the elevation map, and what is read off them.

* :class:`DisparityMap`, :class:`ElevationMap`; :class:`Level`, one scale's matches inside a method.
* :func:`surface_normals`: the stereo surface's normals, seen from another camera (the photometric one,
  where a light is shadowed).
* A disparity map's last steps, each a kernel beside its numpy twin: :func:`speckle_codes` (for
  ``cv2.filterSpeckles``, :func:`speckle_mask`), :func:`masked_maps` (the map's arrays, NaN or 0 where
  invalid, in one pass) and :func:`cell_sums` (the coarse grid's sums, :func:`coarse_grid`).
* :func:`ray_heights`: where each of a camera's rays meets an elevation map; :func:`finite_points` and
  :func:`cell_means`, an elevation map's grid from world points. Kernels beside their numpy twins.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from binpick._validate import check_shape
from binpick.errors import InputError
from binpick.geometry.camera import Camera

__all__ = [
    "NO_CODE",
    "DisparityMap",
    "ElevationMap",
    "Level",
    "cell_means",
    "cell_means_numba",
    "cell_means_numpy",
    "cell_sums",
    "cell_sums_numba",
    "cell_sums_numpy",
    "coarse_grid",
    "finite_points",
    "finite_points_numba",
    "finite_points_numpy",
    "masked_maps",
    "masked_maps_numba",
    "masked_maps_numpy",
    "ray_heights",
    "ray_heights_numba",
    "ray_heights_numpy",
    "speckle_codes",
    "speckle_codes_numba",
    "speckle_codes_numpy",
    "speckle_mask",
    "surface_normals",
    "taken",
]


@dataclass(frozen=True)
class DisparityMap:
    """Dense correspondence of the left image in the right one.

    A left pixel ``(u, v)`` matches the right pixel ``(u - disparity, v + vertical)``.

    Attributes
    ----------
    disparity : (H, W) float32 ndarray
        Horizontal disparity in pixels (positive for a standard left/right pair); NaN where invalid.
    vertical : (H, W) float32 ndarray
        Vertical offset in pixels (the images need not be rectified); NaN where invalid.
    quality : (H, W) float32 ndarray
        Match quality in [0, 1] (peak sign agreement and its distinctiveness).
    valid : (H, W) bool ndarray
    reason : str
        Empty, or why the map is all invalid (e.g. a textureless pair).
    grid : dict
        The paper-style coarse grid output (e.g. 36 × 26 cells): ``{'u', 'v', 'disparity', 'quality'}``.
    distinctiveness : (H, W) float32 ndarray or None
        Peak agreement minus the agreement of the best other peak, in [0, 1]; NaN where invalid.
    """

    disparity: NDArray[np.float32]
    vertical: NDArray[np.float32]
    quality: NDArray[np.float32]
    valid: NDArray[np.bool_]
    reason: str = ""
    grid: dict = field(default_factory=dict)
    distinctiveness: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        check_shape(self.disparity, ["H", "W"], name="disparity")
        h, w = self.disparity.shape
        for name in ("vertical", "quality", "valid"):
            check_shape(getattr(self, name), [h, w], name=name)
        if self.distinctiveness is not None:
            check_shape(self.distinctiveness, [h, w], name="distinctiveness")

    @property
    def shape(self) -> tuple[int, int]:
        return self.disparity.shape


@dataclass(frozen=True)
class ElevationMap:
    """World heights (z, mm, floor = 0) measured by stereo.

    Attributes
    ----------
    grid : (Ny, Nx) float32 ndarray
        Height on a regular world XY grid; NaN where nothing was measured. Cell ``(i, j)`` is centred
        at ``x = origin[0] + j * step``, ``y = origin[1] + i * step``.
    origin : (2,) ndarray
        World ``(x, y)`` of cell ``(0, 0)``'s centre, mm.
    step : float
        Grid spacing, mm.
    height : (H, W) float32 ndarray or None
        World z per pixel of the left stereo camera (NaN where unknown).
    points : (H, W, 3) float32 ndarray or None
        World XYZ per pixel of the left stereo camera.
    frame : {'world', 'pixel'}
        ``'world'``: the grid is on world XY (mm). ``'pixel'``: no camera was known, so the grid is the
        per-pixel height on the left image (x = u, y = v, step 1 pixel).
    """

    grid: NDArray[np.float32]
    origin: NDArray[np.float64]
    step: float
    height: NDArray[np.float32] | None = None
    points: NDArray[np.float32] | None = None
    frame: str = "world"

    def __post_init__(self) -> None:
        check_shape(self.grid, ["Ny", "Nx"], name="grid")
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=np.float64).reshape(2))

    @classmethod
    def from_grid(cls, grid: ArrayLike, origin: ArrayLike, step: float) -> ElevationMap:
        """An elevation map from a height grid alone (constructed scenes, tests)."""
        return cls(np.asarray(grid, dtype=np.float32), np.asarray(origin, dtype=np.float64), float(step))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the cell centres, mm."""
        ny, nx = self.grid.shape
        return (self.origin[0], self.origin[0] + (nx - 1) * self.step,
                self.origin[1], self.origin[1] + (ny - 1) * self.step)

    def cell_of(self, xy: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Nearest cell ``(i, j)`` of ``(..., 2)`` world points; may fall outside the grid."""
        p = np.asarray(xy, dtype=np.float64)
        j = np.rint((p[..., 0] - self.origin[0]) / self.step).astype(np.int64)
        i = np.rint((p[..., 1] - self.origin[1]) / self.step).astype(np.int64)
        return i, j

    def sample(self, xy: ArrayLike) -> NDArray[np.float32]:
        """Height at ``(..., 2)`` world points (nearest cell); NaN outside the grid or where unknown."""
        i, j = self.cell_of(xy)
        ny, nx = self.grid.shape
        inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
        out = np.full(i.shape, np.nan, dtype=np.float32)
        out[inside] = self.grid[i[inside], j[inside]]
        return out


@dataclass(frozen=True)
class Level:
    """One scale's result, in that level's pixels."""

    disparity: NDArray[np.float32]  # sub-pixel, NaN where invalid
    vertical: NDArray[np.float32]
    agreement: NDArray[np.float32]  # peak agreement fraction, 0.5 = chance
    distinctiveness: NDArray[np.float32]
    valid: NDArray[np.bool_]
    signs: NDArray[np.bool_] | None = None  # the left ∇²G signs at full resolution, if made
    consistent: NDArray[np.bool_] | None = None  # the left-right check, once made

    @property
    def checked(self) -> NDArray[np.bool_]:
        """Valid and, once the left-right check is made, consistent."""
        return self.valid if self.consistent is None else self.valid & self.consistent


def speckle_mask(disparity: NDArray[np.float32], valid: NDArray[np.bool_], size: int) -> NDArray[np.bool_]:
    """Valid pixels in 4-connected islands (steps of at most 1 px) of fewer than ``size`` pixels."""
    fixed = speckle_codes(disparity, valid)
    cv2.filterSpeckles(fixed, NO_CODE, size, 16)
    return valid & (fixed == NO_CODE)


def coarse_grid(
    disparity: NDArray[np.float32], quality: NDArray[np.float32], valid: NDArray[np.bool_],
    grid_shape: tuple[int, int],
) -> dict:
    """The paper-style output: mean disparity and mean quality of the valid pixels of each cell."""
    h, w = disparity.shape
    nx, ny = (int(x) for x in grid_shape)
    nx, ny = max(1, min(nx, w)), max(1, min(ny, h))
    ue, ve = np.linspace(0, w, nx + 1), np.linspace(0, h, ny + 1)
    n, sd, sq = cell_sums(disparity, quality, valid, nx, ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        gd = np.where(n > 0, sd / n, np.nan).astype(np.float32)
        gq = np.where(n > 0, sq / n, 0.0).astype(np.float32)
    return {
        "u": (0.5 * (ue[:-1] + ue[1:]) - 0.5).astype(np.float32),
        "v": (0.5 * (ve[:-1] + ve[1:]) - 0.5).astype(np.float32),
        "disparity": gd, "quality": gq,
    }


_F32 = NDArray[np.float32]


NO_CODE = np.iinfo(np.int16).min  # the code of a pixel without a disparity


def speckle_codes_numpy(disparity: _F32, valid: NDArray[np.bool_]) -> NDArray[np.int16]:
    """Disparity in 1/16 px as int16 (clipped to ±32000), :data:`NO_CODE` where not valid.

    Parameters
    ----------
    disparity : (H, W) float32 ndarray
        Pixels; may be NaN where not valid.
    valid : (H, W) bool ndarray

    Returns
    -------
    (H, W) int16 ndarray
    """
    scaled = np.clip(np.nan_to_num(disparity).astype(np.float32) * np.float32(16), -32000, 32000)
    return np.where(valid, np.rint(scaled), NO_CODE).astype(np.int16)


@njit(cache=True, nogil=True, parallel=False)
def _speckle_codes(disparity, valid, out):  # pragma: no cover - compiled
    h, w = disparity.shape
    for v in range(h):
        for u in range(w):
            x = disparity[v, u]
            x = np.float32(0.0) if np.isnan(x) else x * np.float32(16)
            x = min(max(x, np.float32(-32000)), np.float32(32000))
            out[v, u] = np.int16(np.rint(x)) if valid[v, u] else np.int16(NO_CODE)


def speckle_codes_numba(disparity: _F32, valid: NDArray[np.bool_]) -> NDArray[np.int16]:
    """The compiled twin of :func:`speckle_codes_numpy` (same signature, same result)."""
    out = np.empty(disparity.shape, np.int16)
    c = np.ascontiguousarray
    _speckle_codes(c(disparity, dtype=np.float32), c(valid, dtype=np.bool_), out)
    return out


speckle_codes = speckle_codes_numba


def masked_maps_numpy(
    disparity: _F32, vertical: _F32, agreement: _F32, distinct: _F32, valid: NDArray[np.bool_]
) -> tuple[_F32, _F32, _F32, _F32]:
    """The map's arrays where ``valid``: disparity, vertical and distinctiveness NaN elsewhere, quality 0.

    Parameters
    ----------
    disparity, vertical : (H, W) float32 ndarray
        Pixels.
    agreement, distinct : (H, W) float32 ndarray
        Peak agreement fraction and distinctiveness.
    valid : (H, W) bool ndarray

    Returns
    -------
    disparity, vertical, quality, distinctiveness : (H, W) float32 ndarray
        Quality is ``2 agreement - 1`` clipped to ``[0, 1]``.
    """
    nan = np.float32(np.nan)
    quality = np.clip(np.float32(2) * agreement.astype(np.float32) - np.float32(1), 0, 1)
    return (
        np.where(valid, disparity, nan).astype(np.float32), np.where(valid, vertical, nan).astype(np.float32),
        np.where(valid, quality, 0).astype(np.float32), np.where(valid, distinct, nan).astype(np.float32),
    )


@njit(cache=True, nogil=True, parallel=False)
def _masked_maps(disparity, vertical, agreement, distinct, valid, o_d, o_e, o_q, o_s):  # pragma: no cover
    h, w = disparity.shape
    nan = np.float32(np.nan)
    for v in range(h):
        for u in range(w):  # every select of values loaded before it: a load in a branch stays scalar on AVX2
            ok, d, e, s = valid[v, u], disparity[v, u], vertical[v, u], distinct[v, u]
            q = min(max(np.float32(2) * agreement[v, u] - np.float32(1), np.float32(0)), np.float32(1))
            o_d[v, u] = d if ok else nan
            o_e[v, u] = e if ok else nan
            o_q[v, u] = q if ok else np.float32(0)
            o_s[v, u] = s if ok else nan


def masked_maps_numba(
    disparity: _F32, vertical: _F32, agreement: _F32, distinct: _F32, valid: NDArray[np.bool_]
) -> tuple[_F32, _F32, _F32, _F32]:
    """The compiled twin of :func:`masked_maps_numpy` (same signature, same result)."""
    outs = [np.empty(disparity.shape, np.float32) for _ in range(4)]
    c = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    _masked_maps(
        c(disparity), c(vertical), c(agreement), c(distinct), np.ascontiguousarray(valid, dtype=np.bool_), *outs
    )
    return outs[0], outs[1], outs[2], outs[3]


masked_maps = masked_maps_numba


def cell_sums_numpy(
    disparity: _F32, quality: _F32, valid: NDArray[np.bool_], nx: int, ny: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Count, disparity sum and quality sum of the valid pixels of each of ``nx × ny`` cells.

    Parameters
    ----------
    disparity, quality : (H, W) float32 ndarray
    valid : (H, W) bool ndarray
    nx, ny : int
        Cells across and down, ``1 <= nx <= W``, ``1 <= ny <= H``; pixel column ``u`` is in cell
        column ``u nx // W``, row ``v`` in cell row ``v ny // H``.

    Returns
    -------
    n, disparity_sum, quality_sum : (ny, nx) float64 ndarray
    """
    h, w = disparity.shape
    cu = np.minimum((np.arange(w) * nx) // w, nx - 1)
    cv = np.minimum((np.arange(h) * ny) // h, ny - 1)
    cell = (cv[:, None] * nx + cu[None, :])[valid]
    sums = [
        np.bincount(cell, weights=None if x is None else x[valid].astype(np.float64), minlength=nx * ny)
        for x in (None, disparity, quality)
    ]
    return tuple(s.astype(np.float64).reshape(ny, nx) for s in sums)  # type: ignore[return-value]


@njit(cache=True, nogil=True, parallel=False)
def _cell_sums(disparity, quality, valid, nx, ny, n, sd, sq):  # pragma: no cover - compiled
    h, w = disparity.shape
    starts = np.empty(nx + 1, np.int64)  # cell column c holds pixel columns starts[c] .. starts[c + 1] - 1
    c = 0
    for u in range(w):
        while c <= min((u * nx) // w, nx - 1):
            starts[c] = u
            c += 1
    while c <= nx:
        starts[c] = w
        c += 1
    for cv in range(ny):  # a row of cells is its own: each cell's pixels are added in the twin's order
        for v in range(h):
            if min((v * ny) // h, ny - 1) != cv:
                continue
            dv, qv, ok = disparity[v], quality[v], valid[v]
            for c in range(nx):  # a cell's sums in registers along its run of the row (0.30 -> 0.18 ms, 640 x 480)
                a_n, a_d, a_q = n[cv, c], sd[cv, c], sq[cv, c]
                for u in range(starts[c], starts[c + 1]):
                    if ok[u]:
                        a_n += 1.0
                        a_d += np.float64(dv[u])
                        a_q += np.float64(qv[u])
                n[cv, c], sd[cv, c], sq[cv, c] = a_n, a_d, a_q


def cell_sums_numba(
    disparity: _F32, quality: _F32, valid: NDArray[np.bool_], nx: int, ny: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The compiled twin of :func:`cell_sums_numpy` (same signature, same sums: pixels added in the same order)."""
    outs = [np.zeros((ny, nx), np.float64) for _ in range(3)]
    c = np.ascontiguousarray
    _cell_sums(c(disparity), c(quality), c(valid, dtype=np.bool_), int(nx), int(ny), *outs)
    return outs[0], outs[1], outs[2]


cell_sums = cell_sums_numba


def _smooth_points(points: NDArray[np.float32], sigma: float, min_support: float) -> NDArray[np.float32]:
    """NaN-aware Gaussian smoothing of a per-pixel point image (normalised convolution)."""
    known = np.isfinite(points).all(axis=-1)
    weight = known.astype(np.float32)
    blur = lambda a: cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)  # noqa: E731
    support = blur(weight)
    out = np.empty_like(points, dtype=np.float32)
    for c in range(3):
        out[..., c] = blur(np.where(known, points[..., c], 0.0).astype(np.float32))
    with np.errstate(invalid="ignore", divide="ignore"):
        out /= support[..., None]
    out[~(known & (support >= min_support))] = np.nan
    return out


def surface_normals(
    elevation: ElevationMap,
    camera: Camera,
    *,
    sigma: float = 2.0,
    max_gap: float = 3.0,
) -> NDArray[np.float32]:
    """Unit normals of the stereo-measured surface at every pixel of ``camera``.

    The left camera's world points are smoothed (a NaN-aware Gaussian of ``sigma`` left pixels), their
    normals taken from central differences, and splatted into ``camera``'s image with a depth test, so
    that each pixel gets the normal of the nearest surface point landing on it; pixels between splats
    take the mean of their 3 × 3 neighbours'.

    Parameters
    ----------
    elevation : ElevationMap
        With per-pixel ``points`` (made with a camera, :meth:`HeightTable.elevation`).
    camera : Camera
        The camera whose image the normals are wanted in (the photometric camera), world-to-camera pose, mm.
    sigma : float
        Smoothing of the stereo points, left-image pixels.
    max_gap : float
        Neighbouring points farther apart than this, mm, straddle a step (one part over another): no
        normal there.

    Returns
    -------
    (H, W, 3) float32 ndarray
        Unit normals in ``camera``'s frame (OpenCV), facing it (n_z < 0); NaN where stereo saw nothing.

    Raises
    ------
    InputError
        The elevation map has no per-pixel points.
    """
    if elevation.points is None:
        msg = "the elevation map has no per-pixel points; make it with HeightTable.elevation(disp, camera=left)"
        raise InputError(msg)
    p = _smooth_points(np.asarray(elevation.points, dtype=np.float32), float(sigma), 0.5)
    du = np.full_like(p, np.nan)
    dv = np.full_like(p, np.nan)
    du[:, 1:-1] = p[:, 2:] - p[:, :-2]
    dv[1:-1] = p[2:] - p[:-2]
    n = np.cross(du, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        gap = np.maximum(np.linalg.norm(du, axis=-1), np.linalg.norm(dv, axis=-1)) > 2.0 * max_gap
    n[gap] = np.nan
    ok = np.isfinite(n).all(axis=-1) & np.isfinite(p).all(axis=-1)
    pts, nrm = p[ok].astype(np.float64), n[ok].astype(np.float64)
    # into the target camera's frame, facing it
    r = camera.pose.rotation
    nc = nrm @ r.T
    pc = camera.world_to_camera(pts)
    facing = np.einsum("ij,ij->i", nc, pc)
    nc = np.where((facing > 0)[:, None], -nc, nc)
    uv = camera.project(pts)
    h, w = camera.height, camera.width
    u = np.rint(uv[:, 0])
    v = np.rint(uv[:, 1])
    inside = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    idx = (v[inside] * w + u[inside]).astype(np.int64)
    depth = pc[inside, 2]
    nc = nc[inside]
    out = np.full((h * w, 3), np.nan, dtype=np.float32)
    if idx.size:
        order = np.lexsort((depth, idx))  # by pixel, nearest first
        first = np.ones(order.size, dtype=bool)
        first[1:] = idx[order][1:] != idx[order][:-1]
        keep = order[first]
        out[idx[keep]] = nc[keep]
    out = out.reshape(h, w, 3)
    return _fill_holes(out)


def _fill_holes(normals: NDArray[np.float32]) -> NDArray[np.float32]:
    """Pixels without a normal but with at least three of their 3 × 3 neighbours take the neighbours' mean."""
    known = np.isfinite(normals).all(axis=-1)
    k = np.ones((3, 3), np.float32)
    count = cv2.filter2D(known.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
    total = np.stack(
        [
            cv2.filter2D(
                np.where(known, normals[..., c], 0.0).astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT
            )
            for c in range(3)
        ],
        axis=-1,
    )
    fill = ~known & (count >= 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / np.linalg.norm(total, axis=-1, keepdims=True)
    out = normals.copy()
    out[fill] = mean[fill]
    return out


def taken(
    lev: Level,
    where: NDArray[np.bool_],
    disparity: NDArray[np.float32],
    vertical: NDArray[np.float32],
    agreement: NDArray[np.float32],
    distinctiveness: NDArray[np.float32],
) -> Level:
    """A level with other matches taken at ``where``: valid and left-right consistent there."""

    def take(new: NDArray[np.float32], old: NDArray[np.float32]) -> NDArray[np.float32]:
        return np.where(where, new, old).astype(np.float32)

    return replace(
        lev, disparity=take(disparity, lev.disparity), vertical=take(vertical, lev.vertical),
        agreement=take(agreement, lev.agreement), distinctiveness=take(distinctiveness, lev.distinctiveness),
        valid=lev.valid | where, consistent=None if lev.consistent is None else lev.consistent | where,
    )


def ray_heights_numpy(
    elevation: ElevationMap, centre: ArrayLike, rays: NDArray[np.float64], start: float, iterations: int = 3
) -> NDArray[np.float32]:
    """World height where each ray from ``centre`` meets the elevation surface (nearest cell).

    Fixed-point iteration from the height ``start``: the ray's world ``(x, y)`` at height ``z``, the
    elevation there, again; a ray over an unknown cell keeps its last height.

    Parameters
    ----------
    elevation : ElevationMap
    centre : (3,) array_like
        The rays' common origin (a camera's optical centre), world mm.
    rays : (H, W, 3) float64 ndarray
        World directions (any length, z not 0).
    start : float
        The height the iteration starts from, mm.
    iterations : int

    Returns
    -------
    (H, W) float32 ndarray
        NaN where the last step found no known cell.
    """
    c = np.asarray(centre, dtype=np.float64)
    z = np.full(rays.shape[:2], float(start))
    h = np.full(rays.shape[:2], np.nan, dtype=np.float32)
    for _ in range(iterations):
        with np.errstate(divide="ignore", invalid="ignore"):  # a level ray meets no cell
            s = (z - c[2]) / rays[..., 2]
            h = elevation.sample(c[:2] + s[..., None] * rays[..., :2])
        z = np.where(np.isfinite(h), h, z)
    return np.where(np.isfinite(h), z, np.nan).astype(np.float32)


@njit(cache=True, nogil=True, parallel=False, error_model="numpy")  # a level ray divides by 0: no hit
def _ray_heights(grid, ox, oy, step, c, rays, start, iterations, out):  # pragma: no cover - compiled
    ny, nx = grid.shape
    h, w = out.shape
    for v in range(h):
        for u in range(w):
            z = start
            found = np.nan
            for _ in range(iterations):
                s = (z - c[2]) / rays[v, u, 2]
                j = np.rint((c[0] + s * rays[v, u, 0] - ox) / step)
                i = np.rint((c[1] + s * rays[v, u, 1] - oy) / step)
                found = np.nan
                if 0 <= i < ny and 0 <= j < nx:
                    found = np.float64(grid[int(i), int(j)])
                if np.isfinite(found):
                    z = found
            out[v, u] = np.float32(z) if np.isfinite(found) else np.float32(np.nan)


def ray_heights_numba(
    elevation: ElevationMap, centre: ArrayLike, rays: NDArray[np.float64], start: float, iterations: int = 3
) -> NDArray[np.float32]:
    """The compiled twin of :func:`ray_heights_numpy` (same signature, same result)."""
    out = np.empty(rays.shape[:2], np.float32)
    _ray_heights(
        np.ascontiguousarray(elevation.grid, dtype=np.float32), float(elevation.origin[0]),
        float(elevation.origin[1]), float(elevation.step), np.asarray(centre, dtype=np.float64),
        np.ascontiguousarray(rays, dtype=np.float64), float(start), int(iterations), out,
    )
    return out


ray_heights = ray_heights_numba


def finite_points_numpy(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The ``(N, 3)`` rows of ``(..., 3)`` points whose three coordinates are all finite, in order."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p[np.isfinite(p).all(axis=1)]


@njit(cache=True, nogil=True)
def _finite_points(p, out):  # pragma: no cover - compiled
    n = 0
    for r in range(p.shape[0]):
        x, y, z = p[r, 0], p[r, 1], p[r, 2]
        if np.isfinite(x) and np.isfinite(y) and np.isfinite(z):
            out[n, 0], out[n, 1], out[n, 2] = x, y, z
            n += 1
    return n


def finite_points_numba(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The compiled twin of :func:`finite_points_numpy` (same signature, same result)."""
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.empty_like(p)
    return out[: _finite_points(p, out)]


finite_points = finite_points_numba


def cell_means_numpy(
    points: NDArray[np.float64], origin: tuple[float, float], step: float, shape: tuple[int, int]
) -> NDArray[np.float32]:
    """Mean ``z`` of the ``(N, 3)`` points in each cell of a grid (nearest cell centre); NaN where none.

    Parameters
    ----------
    points : (N, 3) float64 ndarray
        Finite world points, mm.
    origin : (float, float)
        World ``(x, y)`` of the first cell's centre, mm.
    step : float
        Cell size, mm.
    shape : (int, int)
        ``(Ny, Nx)``; points outside are left out.
    """
    ny, nx = shape
    j = np.rint((points[:, 0] - origin[0]) / step).astype(np.int64)
    i = np.rint((points[:, 1] - origin[1]) / step).astype(np.int64)
    inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
    cell = i[inside] * nx + j[inside]
    n = np.bincount(cell, minlength=nx * ny)
    s = np.bincount(cell, weights=points[inside, 2], minlength=nx * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / n, np.nan).reshape(ny, nx).astype(np.float32)


@njit(cache=True, nogil=True)
def _cell_means(points, x0, y0, step, n, s, out):  # pragma: no cover - compiled
    ny, nx = out.shape
    for r in range(points.shape[0]):
        j = np.rint((points[r, 0] - x0) / step)
        i = np.rint((points[r, 1] - y0) / step)
        if 0 <= i < ny and 0 <= j < nx:
            n[int(i), int(j)] += 1
            s[int(i), int(j)] += points[r, 2]
    for i in range(ny):
        for j in range(nx):
            out[i, j] = np.float32(s[i, j] / n[i, j]) if n[i, j] > 0 else np.float32(np.nan)


def cell_means_numba(
    points: NDArray[np.float64], origin: tuple[float, float], step: float, shape: tuple[int, int]
) -> NDArray[np.float32]:
    """The compiled twin of :func:`cell_means_numpy` (same signature, same result)."""
    ny, nx = shape
    out = np.empty((ny, nx), np.float32)
    _cell_means(np.ascontiguousarray(points, dtype=np.float64), float(origin[0]), float(origin[1]), float(step),
                np.zeros((ny, nx), np.int64), np.zeros((ny, nx), np.float64), out)
    return out


cell_means = cell_means_numba

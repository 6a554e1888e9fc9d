"""Height calibration tables: disparity to height, and vertical disparity, by position in the image.

Ikeuchi et al. 1986, sec. 2.2: "Two conversion tables are used. One gives absolute elevation as a
function of horizontal disparity. The other table gives vertical disparity as a function of horizontal
disparity. Together they allow cameras with large, but stable, geometric distortion to be used. Both
mappings depend on position in the image." Both are measured here from images of a flat textured plate
at known heights (:func:`calibrate_heights`); :class:`VerticalGuide` gives the matchers the vertical
offset a table predicts. :func:`plane_points` and :func:`polyval` are compiled kernels beside their
numpy twins.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from binpick._validate import as_image
from binpick.errors import CalibrationError, InputError
from binpick.geometry import Camera
from binpick.prism.maps import DisparityMap, ElevationMap, cell_means, finite_points

__all__ = [
    "DEFAULT_PLATE_HEIGHTS", "HeightTable", "VerticalGuide", "calibrate_heights", "checked_vertical_guide",
    "load_heights", "plane_points", "plane_points_numba", "plane_points_numpy", "polyval", "polyval_numba",
    "polyval_numpy", "search_range",
]

DEFAULT_PLATE_HEIGHTS = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0)


def search_range(lo: float, hi: float) -> tuple[int, int]:
    """The whole-pixel disparity range to search around a calibrated one ``lo .. hi`` (px): 4 px below
    it (a surface a little under the lowest plate) and 8 above (parts standing above the highest)."""
    return int(np.floor(lo)) - 4, int(np.ceil(hi)) + 8


_FORMAT = 1


_GRIDS_KEPT = 8  # spatial grids a table keeps (2.5 MB a polynomial term at 640 × 480)


def _monomials(degree: int) -> list[tuple[int, int]]:
    return [(i, k - i) for k in range(degree + 1) for i in range(k + 1)]


@dataclass(frozen=True)
class HeightTable:
    """Per-position tables of height vs disparity and vertical disparity vs disparity.

    At left pixel ``(u, v)`` and horizontal disparity ``d`` (``t = (d - d_center) / d_scale``)::

        height(u, v, d)   = (a_0 + a_1 t + ... + a_n t^n) / (1 + b t)          (mm, world z)
        vertical(u, v, d) =  c_0 + c_1 t + ... + c_m t^m                        (pixels)

    where every coefficient ``a_j``, ``b``, ``c_j`` is a 2-D polynomial of degree ``spatial_degree``
    in the normalised image position. A pinhole pair maps height to disparity by a ratio of linear
    functions at each pixel, so ``n = 1`` with ``b`` is exact without distortion; ``n = 2`` absorbs
    lens distortion.

    Attributes
    ----------
    image_shape : (int, int)
        ``(H, W)`` of the images the tables were measured on.
    d_center, d_scale : float
        Disparity normalisation, pixels.
    height_coef : (n + 1, P) ndarray
        Numerator coefficients of each power of ``t``, over the ``P`` spatial monomials.
    denom_coef : (P,) ndarray
        ``b``; zeros for a polynomial (not rational) table.
    vertical_coef : (m + 1, P) ndarray
    spatial_degree : int
    camera : Camera or None
        The left camera (world-to-camera pose, mm); needed for world XY.
    plate_heights : (K,) ndarray
        Heights of the calibration plates, mm.
    disparity_range : (float, float)
        Disparities seen on the plates (0.5 to 99.5 percentiles of each plate's matches that the fit kept);
        outside it the tables extrapolate.
    residuals : dict
        Fit statistics per plate: ``'median_mm'``, ``'p95_mm'``, ``'valid_pct'`` lists.
    """

    image_shape: tuple[int, int]
    d_center: float
    d_scale: float
    height_coef: NDArray[np.float64]
    denom_coef: NDArray[np.float64]
    vertical_coef: NDArray[np.float64]
    spatial_degree: int
    camera: Camera | None = None
    plate_heights: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    disparity_range: tuple[float, float] = (0.0, 0.0)
    residuals: dict = field(default_factory=dict)
    # The spatial polynomials evaluated on pixel grids, by (table, grid): matching evaluates the vertical
    # table on the same few grids (each scale's pixels) every call, and the rig does not move.
    _grids: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_grids"}

    def __setstate__(self, state: dict) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, "_grids", {})

    @property
    def search_range(self) -> tuple[int, int]:
        """``(min_disparity, max_disparity)`` for :func:`binpick.prism.match`: :func:`search_range` of the
        plates' disparity range."""
        return search_range(*self.disparity_range)

    # -- evaluation ------------------------------------------------------------------------------

    def _basis(self, u: NDArray, v: NDArray) -> NDArray[np.float64]:
        x, y = self._normalised(u, v)
        return np.stack([x**i * y**k for i, k in _monomials(self.spatial_degree)], axis=-1)

    def _normalised(self, u: ArrayLike, v: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        h, w = self.image_shape
        x = (np.asarray(u, dtype=np.float64) - (w - 1) / 2) / (w / 2)
        y = (np.asarray(v, dtype=np.float64) - (h - 1) / 2) / (h / 2)
        return x, y

    def _spatial(
        self, coef: NDArray[np.float64], shape: tuple[int, ...], u: ArrayLike | None, v: ArrayLike | None
    ) -> NDArray[np.float64]:
        """The 2-D polynomials ``coef`` ``(R, P)`` at the pixels ``(u, v)`` of a ``shape`` array: ``(R, *shape)``.

        Positions on a grid — none given (every pixel of the calibrated image), or a row of ``u`` and a
        column of ``v`` — are evaluated separably, ``V_y C V_x^T``, without the per-pixel monomials.
        """
        coef = np.asarray(coef, dtype=np.float64).reshape(-1, len(_monomials(self.spatial_degree)))
        if u is None or v is None:
            if tuple(shape) != tuple(self.image_shape):
                msg = (
                    f"disparity of shape {shape} needs pixel positions u, v, or the calibrated "
                    f"image shape {tuple(self.image_shape)}"
                )
                raise InputError(msg)
            grid = (np.arange(shape[1], dtype=np.float64), np.arange(shape[0], dtype=np.float64))
        else:
            grid = _grid_axes(shape, u, v)
        if grid is not None:
            key = (coef.tobytes(), grid[0].tobytes(), grid[1].tobytes())
            if (cached := self._grids.get(key)) is not None:
                return cached
            x, y = self._normalised(*grid)
            powers = np.arange(self.spatial_degree + 1)
            vx, vy = x[:, None] ** powers, y[:, None] ** powers
            c = np.zeros((coef.shape[0], powers.size, powers.size))
            for m, (i, k) in enumerate(_monomials(self.spatial_degree)):
                c[:, k, i] = coef[:, m]
            # einsum's own loops: OpenBLAS threads crawl on a loaded machine for products this thin
            out = np.einsum("hk,rkw->rhw", vy, np.einsum("rki,wi->rkw", c, vx))
            out.setflags(write=False)
            if len(self._grids) >= _GRIDS_KEPT:
                self._grids.clear()
            self._grids[key] = out
            return out
        uu = np.broadcast_to(np.asarray(u, np.float64), shape)
        vv = np.broadcast_to(np.asarray(v, np.float64), shape)
        return np.moveaxis(self._basis(uu, vv) @ coef.T, -1, 0)

    def height(
        self, disparity: ArrayLike, u: ArrayLike | None = None, v: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Height (world z, mm) of disparity ``d`` seen at left pixels ``(u, v)`` (default: every pixel)."""
        d = np.asarray(disparity, dtype=np.float64)
        num_c = self._spatial(self.height_coef, d.shape, u, v)
        den_c = self._spatial(self.denom_coef, d.shape, u, v)[0]
        t = (d - self.d_center) / self.d_scale
        num = np.zeros(d.shape)
        for j in range(num_c.shape[0] - 1, -1, -1):
            num *= t
            num += num_c[j]
        den = 1.0 + t * den_c
        with np.errstate(divide="ignore", invalid="ignore"):
            return num / den

    def vertical(
        self, disparity: ArrayLike, u: ArrayLike | None = None, v: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Predicted vertical disparity (pixels) of disparity ``d`` at left pixels ``(u, v)``."""
        d = np.asarray(disparity, dtype=np.float64)
        coef = self._spatial(self.vertical_coef, d.shape, u, v)
        evaluate = polyval if d.ndim == 2 else polyval_numpy
        return evaluate(coef, d, self.d_center, self.d_scale)

    def elevation(
        self,
        disp: DisparityMap,
        *,
        grid_step: float = 2.0,
        bounds: tuple[float, float, float, float] | None = None,
        camera: Camera | None = None,
    ) -> ElevationMap:
        """The elevation map of a disparity map.

        Parameters
        ----------
        disp : DisparityMap
            Of the calibrated image size.
        grid_step : float
            World XY grid spacing, mm.
        bounds : (x_min, x_max, y_min, y_max), optional
            World extent of the grid, mm; by default that of the measured points (0.5 to 99.5 percentiles).
        camera : Camera, optional
            The left camera (world-to-camera pose, mm); by default the one given at calibration.

        Returns
        -------
        ElevationMap
            ``height``: world z per left pixel (NaN where not valid). With a camera, ``points`` holds the
            world XYZ of every pixel (its ray, undistorted, meets the plane ``z = height``) and ``grid``
            the mean height of the points in each ``grid_step`` cell (NaN where none). Without one,
            ``grid`` is the per-pixel height itself, ``frame`` is ``'pixel'`` (x = u, y = v, step 1).

        Raises
        ------
        InputError
            The disparity map is not of the calibrated size, or ``grid_step`` is not positive.
        """
        if tuple(disp.shape) != tuple(self.image_shape):
            msg = f"disparity map is {disp.shape}; these tables were calibrated on {tuple(self.image_shape)} images"
            raise InputError(msg)
        if not grid_step > 0:
            msg = f"grid_step must be positive (mm), got {grid_step}"
            raise InputError(msg)
        d = np.where(disp.valid, disp.disparity, np.nan)
        height = self.height(d).astype(np.float32)
        cam = camera if camera is not None else self.camera
        if cam is None:
            return ElevationMap(height.copy(), np.zeros(2), 1.0, height, None, frame="pixel")
        if (cam.height, cam.width) != tuple(self.image_shape):
            cam = cam.with_size(self.image_shape[1], self.image_shape[0])
        points = plane_points(cam, height)
        return ElevationMap(*_rasterise(points, grid_step, bounds), height, points.astype(np.float32))

    # -- files -----------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike) -> None:
        """Write the tables to an ``.npz`` file."""
        np.savez(
            path, format=_FORMAT, image_shape=np.asarray(self.image_shape), d_center=self.d_center,
            d_scale=self.d_scale, height_coef=self.height_coef, denom_coef=self.denom_coef,
            vertical_coef=self.vertical_coef, spatial_degree=self.spatial_degree,
            camera=json.dumps(self.camera.to_dict() if self.camera is not None else None),
            plate_heights=self.plate_heights, disparity_range=np.asarray(self.disparity_range),
            residuals=json.dumps(self.residuals),
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> HeightTable:
        """Read tables written by :meth:`save`."""
        try:
            with np.load(path, allow_pickle=False) as z:
                f: dict[str, Any] = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            msg = f"cannot read height tables from {os.fspath(path)!r}: {e}"
            raise CalibrationError(msg) from None
        if int(f.get("format", -1)) != _FORMAT:
            msg = f"{os.fspath(path)!r} is not a binpick height-table file (format {f.get('format')})"
            raise CalibrationError(msg)
        cam = json.loads(str(f["camera"]))
        return cls(
            tuple(int(x) for x in f["image_shape"]), float(f["d_center"]), float(f["d_scale"]),
            f["height_coef"], f["denom_coef"], f["vertical_coef"], int(f["spatial_degree"]),
            Camera.from_dict(cam) if cam is not None else None, f["plate_heights"],
            tuple(float(x) for x in f["disparity_range"]), json.loads(str(f["residuals"])),
        )


def load_heights(path: str | os.PathLike) -> HeightTable:
    """Read height tables saved by :meth:`HeightTable.save`."""
    return HeightTable.load(path)


def _grid_axes(
    shape: tuple[int, ...], u: ArrayLike | None, v: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``(u, v)`` as the axes of a grid, when ``u`` is a row ``(W,)``/``(1, W)`` and ``v`` a column ``(H, 1)``."""
    if u is None or v is None or len(shape) != 2:
        return None
    ua, va = np.asarray(u), np.asarray(v)
    h, w = shape
    if ua.shape in ((w,), (1, w)) and va.shape == (h, 1):
        return ua.astype(np.float64).ravel(), va.astype(np.float64).ravel()
    return None


def _rasterise(
    points: NDArray[np.float64], step: float, bounds: tuple[float, float, float, float] | None
) -> tuple[NDArray[np.float32], NDArray[np.float64], float]:
    """Mean height of the points in each cell of a regular world XY grid."""
    p = finite_points(points)
    if bounds is None:
        if p.size == 0:
            return np.full((1, 1), np.nan, np.float32), np.zeros(2), float(step)
        # Robust extent: a few stray matches must not blow the grid up.
        (xa, xb), (ya, yb) = np.percentile(p[:, 0], [0.5, 99.5]), np.percentile(p[:, 1], [0.5, 99.5])
        bounds = (xa, max(xb, xa + step), ya, max(yb, ya + step))
    x0, x1, y0, y1 = (float(b) for b in bounds)
    if not (x1 > x0 and y1 > y0):
        msg = f"bounds must be (x_min, x_max, y_min, y_max) with min < max, got {bounds}"
        raise InputError(msg)
    nx, ny = int(np.floor((x1 - x0) / step)) + 1, int(np.floor((y1 - y0) / step)) + 1
    return cell_means(p, (x0, y0), step, (ny, nx)), np.array([x0, y0]), float(step)


def calibrate_heights(
    plate_pairs: Sequence[tuple[ArrayLike, ArrayLike]],
    plate_heights: Sequence[float] = DEFAULT_PLATE_HEIGHTS,
    *,
    camera: Camera | None = None,
    min_disparity: int | None = None,
    max_disparity: int | None = None,
    vertical_range: int = 8,
    degree: int = 2,
    vertical_degree: int = 2,
    spatial_degree: int = 4,
    rational: bool = True,
    sample_step: int = 4,
    match_options: dict | None = None,
) -> HeightTable:
    """Measure the height and vertical-disparity tables from a flat textured plate at known heights.

    Parameters
    ----------
    plate_pairs : sequence of K (left, right) image pairs
        The plate under the projected texture at each height; all images of one size.
    plate_heights : sequence of K floats
        World z of the plate's surface in each pair, mm (by default 0, 30, ..., 150).
    camera : Camera, optional
        The left camera (world-to-camera pose, OpenCV frame, mm); kept in the table for world XY.
    min_disparity, max_disparity : int, optional
        Disparity range searched on the plates; by default a quarter of the image width either way.
    vertical_range : int
        Vertical offsets searched on the plates, pixels (verged or rolled cameras need several).
    degree : int
        Degree in disparity of the height table's numerator.
    vertical_degree : int
        Degree in disparity of the vertical-disparity table.
    spatial_degree : int
        Degree of the 2-D polynomials over the image that carry every coefficient.
    rational : bool
        Divide by ``1 + b t`` (exact for a pinhole pair); False for a plain polynomial in disparity.
    sample_step : int
        Use every ``sample_step``-th pixel in each direction of each plate for the fit.
    match_options : dict, optional
        More keyword arguments for :func:`binpick.prism.match`.

    Returns
    -------
    HeightTable

    Raises
    ------
    CalibrationError
        Fewer plates or distinct heights than the tables have unknowns, a plate with too few matches,
        or a degenerate fit.
    InputError
        Images of different sizes or bad pixel values.
    """
    from binpick.prism.matching import match  # matching reads the tables: imported when first called

    pairs = list(plate_pairs)
    heights = np.asarray(plate_heights, dtype=np.float64).ravel()
    if len(pairs) != heights.size:
        msg = f"got {len(pairs)} plate pairs but {heights.size} plate heights; give one height per pair"
        raise CalibrationError(msg)
    unknowns = degree + 1 + int(rational)
    if np.unique(heights).size < max(unknowns, vertical_degree + 1):
        msg = (
            f"{np.unique(heights).size} distinct plate heights cannot fix a table of degree {degree}"
            f"{' (rational)' if rational else ''}; give at least {max(unknowns, vertical_degree + 1)} "
            "or lower the degree"
        )
        raise CalibrationError(msg)
    if not np.isfinite(heights).all():
        msg = "plate heights must be finite numbers (mm)"
        raise CalibrationError(msg)
    shape: tuple[int, int] | None = None
    samples = []
    valid_pct = []
    opts = dict(match_options or {})
    for k, pair in enumerate(pairs):
        try:
            left, right = pair
        except (TypeError, ValueError):
            msg = f"plate pair {k} must be a (left, right) pair of images"
            raise CalibrationError(msg) from None
        lf, rf = as_image(left, name=f"plate {k} left"), as_image(right, name=f"plate {k} right")
        if shape is None:
            shape = lf.shape
        if lf.shape != shape or rf.shape != shape:
            msg = f"plate {k} images are {lf.shape} and {rf.shape}; all plates must be {shape}"
            raise InputError(msg)
        w = shape[1]
        lo = -(w // 4) if min_disparity is None else int(min_disparity)
        hi = w // 4 if max_disparity is None else int(max_disparity)
        # the plates' tables from the rounds matcher: a flat plate under the random texture is its best case
        dm = match(
            lf, rf, min_disparity=lo, max_disparity=hi, vertical_range=vertical_range, **{"method": "rounds", **opts}
        )
        sub = np.zeros(shape, bool)
        sub[::sample_step, ::sample_step] = True
        m = dm.valid & sub
        valid_pct.append(100.0 * float(dm.valid.mean()))
        if dm.valid.mean() < 0.1:
            msg = (
                f"plate {k} (height {heights[k]} mm): only {100 * dm.valid.mean():.1f}% of pixels matched "
                f"({dm.reason or 'check the texture and the disparity range'})"
            )
            raise CalibrationError(msg)
        vv, uu = np.nonzero(m)
        samples.append((uu, vv, dm.disparity[m].astype(np.float64), dm.vertical[m].astype(np.float64),
                        np.full(uu.size, heights[k])))
    assert shape is not None
    u, v, d, e, h = (np.concatenate(x) for x in zip(*samples, strict=True))
    d_lo, d_hi = float(np.percentile(d, 0.5)), float(np.percentile(d, 99.5))
    d_center, d_scale = 0.5 * (d_lo + d_hi), max(0.5 * (d_hi - d_lo), 1e-3)
    table = HeightTable(
        shape, d_center, d_scale, np.zeros((degree + 1, 0)), np.zeros(0), np.zeros((vertical_degree + 1, 0)),
        int(spatial_degree), camera, heights, (float(d.min()), float(d.max())),
    )
    b = table._basis(u, v)
    t = (d - d_center) / d_scale
    hc, dc = _fit_height(b, t, h, degree, rational)
    vc = _fit_vertical(b, t, e, vertical_degree)
    table = HeightTable(
        shape, d_center, d_scale, hc, dc, vc, int(spatial_degree), camera, heights,
        (float(d.min()), float(d.max())),
    )
    res = table.height(d, u, v) - h
    # The range of the plates' disparities, without the few mismatches that the fit rejects: it bounds the
    # search of every later match, so one stray plate match must not widen it.
    # A far mismatch can land on a plate's height by the rational function's other branch, so the range
    # is each plate's 0.5 to 99.5 percentiles of the matches that fit, over all plates.
    fits = np.abs(res) <= max(4.0 * 1.4826 * float(np.median(np.abs(res))), 1.0)
    ends = [np.percentile(d[fits & (h == z)], [0.5, 99.5]) for z in heights if (fits & (h == z)).any()]
    seen = (float(d.min()), float(d.max()))
    if ends:
        seen = (float(min(e[0] for e in ends)), float(max(e[1] for e in ends)))
    med, p95 = [], []
    for k in range(len(pairs)):
        r = res[h == heights[k]]
        med.append(float(np.median(r)))
        p95.append(float(np.percentile(np.abs(r), 95)))
    return HeightTable(
        shape, d_center, d_scale, hc, dc, vc, int(spatial_degree), camera, heights,
        seen, {"median_mm": med, "p95_mm": p95, "valid_pct": valid_pct},
    )


def _fit_height(
    b: NDArray[np.float64], t: NDArray[np.float64], h: NDArray[np.float64], degree: int, rational: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least squares of ``h (1 + B t) = N(t)``, reweighted to height residuals, with outliers dropped."""
    p = b.shape[1]
    cols = [b * (t**j)[:, None] for j in range(degree + 1)]
    if rational:
        cols.append(-b * (h * t)[:, None])
    a = np.concatenate(cols, axis=1)
    keep = np.ones(h.size, bool)
    weight = np.ones(h.size)
    coef = np.zeros(a.shape[1])
    for _ in range(4):
        sol, _, rank, _ = np.linalg.lstsq(a[keep] * weight[keep, None], h[keep] * weight[keep], rcond=None)
        if rank < a.shape[1]:
            msg = "height-table fit is degenerate; give plates that fill the image and distinct heights"
            raise CalibrationError(msg)
        coef = sol
        den = 1.0 + t * (b @ coef[(degree + 1) * p :]) if rational else np.ones(h.size)
        weight = 1.0 / np.maximum(np.abs(den), 1e-3)
        r = (a @ coef - h) * weight
        mad = 1.4826 * np.median(np.abs(r[keep])) + 1e-9
        keep = np.abs(r) < max(4.0 * mad, 1e-6)
    hc = coef[: (degree + 1) * p].reshape(degree + 1, p)
    dc = coef[(degree + 1) * p :] if rational else np.zeros(p)
    return hc, dc


def _fit_vertical(
    b: NDArray[np.float64], t: NDArray[np.float64], e: NDArray[np.float64], degree: int
) -> NDArray[np.float64]:
    p = b.shape[1]
    a = np.concatenate([b * (t**j)[:, None] for j in range(degree + 1)], axis=1)
    keep = np.isfinite(e)
    coef = np.zeros(a.shape[1])
    for _ in range(3):
        coef = np.linalg.lstsq(a[keep], e[keep], rcond=None)[0]
        r = a @ coef - e
        mad = 1.4826 * np.median(np.abs(r[keep])) + 1e-9
        keep = np.isfinite(e) & (np.abs(r) < 4.0 * mad)
    return coef.reshape(degree + 1, p)


def plane_points_numpy(camera: Camera, height: NDArray[np.float32]) -> NDArray[np.float64]:
    """World points where the camera's pixel rays meet the planes ``z = height``.

    Parameters
    ----------
    camera : Camera
        Of the image size of ``height``; its rays (undistorted, turned into the world) are
        :meth:`Camera.grid_rays`, made once per camera.
    height : (H, W) float32 ndarray
        World z of each pixel's plane, mm; NaN where unknown.

    Returns
    -------
    (H, W, 3) float64 ndarray
        World XYZ, mm; NaN where the height is unknown.
    """
    world_dirs = camera.grid_rays("world")
    c = camera.center
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height.astype(np.float64) - c[2]) / world_dirs[..., 2]
    return c + t[..., None] * world_dirs


@njit(cache=True, nogil=True)
def _plane_points_numba(height, dirs, c, out):  # pragma: no cover - compiled
    h, w = height.shape
    for v in range(h):
        for u in range(w):
            t = (np.float64(height[v, u]) - c[2]) / dirs[v, u, 2]  # NaN where the height is
            for k in range(3):
                out[v, u, k] = c[k] + t * dirs[v, u, k]


def plane_points_numba(camera: Camera, height: NDArray[np.float32]) -> NDArray[np.float64]:
    """The compiled twin of :func:`plane_points_numpy` (same signature, same result)."""
    h, w = height.shape
    out = np.empty((h, w, 3), dtype=np.float64)
    _plane_points_numba(
        np.ascontiguousarray(height, dtype=np.float32), camera.grid_rays("world"),
        np.ascontiguousarray(camera.center, dtype=np.float64), out,
    )
    return out


plane_points = plane_points_numba


def polyval_numpy(
    coef: NDArray[np.float64], d: NDArray[np.float64], center: float, scale: float
) -> NDArray[np.float64]:
    """``sum_j coef[j] t^j`` at every pixel, ``t = (d - center) / scale`` (0 where ``d`` is not finite).

    Parameters
    ----------
    coef : (R, H, W) float64 ndarray
        Each pixel's coefficients, constant term first.
    d : (H, W) float64 ndarray
        Disparity, px.
    center, scale : float
        The normalisation of ``d``.

    Returns
    -------
    (H, W) float64 ndarray
        By Horner's rule, highest power first.
    """
    t = np.nan_to_num((d - center) / scale)
    out = np.zeros(d.shape)
    for j in range(coef.shape[0] - 1, -1, -1):
        out *= t
        out += coef[j]
    return out


@njit(cache=True, nogil=True, parallel=True)
def _polyval_numba(coef, d, center, scale, chunks, out):  # pragma: no cover - compiled
    """Horner's rule a row at a time, each step over the whole row: a loop over the coefficients inside the
    one over the pixels stays scalar (0.70 against 0.23 ms at 640 x 480)."""
    r, h, w = coef.shape
    big = 1.7976931348623157e308
    for c in prange(chunks):
        t = np.empty(w, np.float64)
        for v in range(c * h // chunks, (c + 1) * h // chunks):
            dv, acc = d[v], out[v]
            for u in range(w):  # nan_to_num's: NaN to 0, infinities to the largest floats
                x = (dv[u] - center) / scale
                x = x if np.isfinite(x) else (0.0 if np.isnan(x) else (big if x > 0 else -big))
                t[u] = x
                acc[u] = 0.0
            for j in range(r - 1, -1, -1):
                cj = coef[j, v]
                for u in range(w):
                    acc[u] = acc[u] * t[u] + cj[u]


def polyval_numba(
    coef: NDArray[np.float64], d: NDArray[np.float64], center: float, scale: float
) -> NDArray[np.float64]:
    """The compiled twin of :func:`polyval_numpy` (same signature, same result)."""
    out = np.empty(d.shape, np.float64)
    _polyval_numba(
        np.ascontiguousarray(coef, dtype=np.float64), np.ascontiguousarray(d, dtype=np.float64), float(center),
        float(scale), max(1, min(8, d.shape[0])), out,
    )
    return out


polyval = polyval_numba


@dataclass(frozen=True)
class VerticalGuide:
    """Vertical offset predicted by a height table from full-resolution disparity and position."""

    table: HeightTable

    def predict(self, disparity: NDArray, factor: int) -> NDArray[np.float32]:
        """Full-resolution vertical offset at each pixel of a level reduced by ``factor``."""
        h, w = disparity.shape
        u = (np.arange(w, dtype=np.float64) + 0.5) * factor - 0.5  # a row and a column: a grid
        v = (np.arange(h, dtype=np.float64)[:, None] + 0.5) * factor - 0.5
        return self.table.vertical(disparity, u, v).astype(np.float32)


def checked_vertical_guide(table: HeightTable, shape: tuple[int, int]) -> VerticalGuide:
    if tuple(table.image_shape) != tuple(shape):
        msg = f"height table was calibrated on {tuple(table.image_shape)} images, the pair is {shape}"
        raise InputError(msg)
    return VerticalGuide(table)

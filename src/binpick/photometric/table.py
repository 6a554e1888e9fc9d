"""The calibrated lookup table of photometric stereo (Ikeuchi et al. 1986, sec. 2.1 and sec. 2.4 step 5).

Images of a calibration object of known shape, taken under the three lights, give pairs
(brightness triple, surface normal). The table quantises brightness space on a regular grid and
stores in each cell the normal of the calibration samples nearest to the cell, or marks the cell
*impossible* when no sample lies within a tolerance: a triple no orientation of this material
produces under these lights (shadow edges, mutual illumination). Applying the table is one
quantisation and one gather per pixel.

Two modes:

``'brightness'``
    A 3-D table indexed by the triple itself, as in the paper. It assumes the part has the
    calibration object's material and albedo; a triple off the calibration surface is impossible,
    which is what flags mutual illumination.
``'albedo_free'``
    A 2-D table indexed by the normalised triple ``(a, b) / (a + b + c)`` (coordinates on the
    simplex), for parts of the same kind of reflectance but another albedo. It also returns the
    relative albedo, the triple's sum over the calibration object's sum at that cell.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.spatial import cKDTree

from binpick._validate import as_image_stack, check_shape
from binpick.errors import CalibrationError, InputError
from binpick.photometric._kernels import MapCodes, lookup_numba, map_codes
from binpick.photometric.images import (
    as_mask,
    bilinear,
    check_not_black,
    dark_level,
    exposures,
    is_integer,
    laplacian_noise,
    per_channel,
    pixel_points,
    saturation_level,
    subpixel_points,
)
from binpick.photometric.needle import NeedleMap, Reason
from binpick.photometric.response import check_response, linear_level, linearise

__all__ = ["DEFAULT_MAX_BYTES", "MODES", "TABLE_VERSION", "LookupTable", "calibrate", "table_from_samples"]

Mode = Literal["brightness", "albedo_free"]
MODES: tuple[str, ...] = ("brightness", "albedo_free")
TABLE_VERSION = 2
DEFAULT_MAX_BYTES = 64 * 2**20
_MIN_SAMPLES = 50
_SCATTER_NEIGHBOURS = 8
_SCATTER_PERCENTILE = 99.5
_RESOLUTION_MEDIANS = 3.0
_OUTLIER_MEDIANS = 4.0
_NEIGHBOURS = 8
_BANDWIDTH_SIGMAS = 1.0
_CELLS_PER_TOLERANCE = 1.0  # default cell edge = the tolerance; the fine table's is a third
# The 2-D albedo-free table is small, so its cells can be finer than the resolution scale: a quarter
# of it takes the quantisation error below the noise.
_CELLS_PER_TOLERANCE_SIMPLEX = 4.0
# At most this many cells a coordinate in 2-D: a 256² int32 index (256 kB) stays in a core's L2, where
# the lookup is as fast as least squares; a cell is then about 0.003 in simplex units (a few tenths of a
# degree), below the noise of 8- to 16-bit images. The detailed pass's table may be twice as fine.
_MAX_BINS_2D = 256
# The fine tables of refine: three times finer in 3-D; in 2-D half as fine again as the (already fine)
# default, since cells below about a sixth of the tolerance gain nothing and slow the build.
_FINE_CELLS_PER_TOLERANCE = {"brightness": 3.0, "albedo_free": 6.0}
_CHUNK = 200_000


@dataclass(frozen=True, eq=False)
class LookupTable:
    """A photometric-stereo lookup table: brightness triple -> unit normal or impossible.

    Made by :func:`calibrate` or :func:`binpick.photometric.calibrate_sphere`; use :meth:`apply`.

    Attributes
    ----------
    mode : {'brightness', 'albedo_free'}
        What indexes the table (see the module docstring).
    index : (B0, B1, B2) or (B0, B1) int32 ndarray
        Per cell, a row of ``normals``, or -1 for an impossible cell.
    normals : (P, 3) float32 ndarray
        Unit normals of the filled cells, camera frame (OpenCV), facing the camera.
    magnitude : (P,) float32 ndarray
        The calibration object's brightness at each filled cell: the triple's length
        (``'brightness'``) or sum (``'albedo_free'``), in image units.
    lo, step : (C,) float64 ndarray
        Grid origin and cell size per index coordinate (image units, or simplex units).
    tolerance : float
        Largest distance, in index units, from a cell's centre to its nearest calibration sample
        for the cell to be filled (beyond the half-diagonal of a cell).
    dark, saturation : (3,) float32 ndarray
        Per channel, brightness below ``dark`` is shadow and at or above ``saturation`` is saturated.
    noise : (C,) float64 ndarray
        Standard deviation of the calibration images' noise per index coordinate.
    image_shape : (int, int)
        ``(H, W)`` of the calibration images; :meth:`apply` requires the same.
    samples, sample_normals : (N, 3) float32 ndarray
        The calibration samples (triples and normals) that :meth:`refine` rebuilds from.
    provenance : dict
        JSON-serialisable record of how the table was made (source, version, settings).
    transform : (9, H · W) float32 ndarray or None
        Per pixel, the 3 × 3 map that carries a triple into the table's reference frame (near lights,
        :func:`binpick.photometric.nearlight.pixel_maps`; row ``3 i + j`` holds element ``(i, j)``); None
        under distant lights.
    response_gamma, white_level : float
        The camera's response curve (:mod:`binpick.photometric.response`); images are linearised
        before the lookup. ``(1, 0)`` for a linear camera, units kept.
    exposure : (3,) float64 ndarray or None
        The calibration images' exposures, when given; :meth:`apply` then takes the scene's.
    fine : LookupTable or None
        The finer table of the detailed pass, prepared at calibration (:meth:`refine` returns it).
    """

    mode: str
    index: NDArray[np.int32]
    normals: NDArray[np.float32]
    magnitude: NDArray[np.float32]
    lo: NDArray[np.float64]
    step: NDArray[np.float64]
    tolerance: float
    dark: NDArray[np.float32]
    saturation: NDArray[np.float32]
    noise: NDArray[np.float64]
    image_shape: tuple[int, int]
    samples: NDArray[np.float32]
    sample_normals: NDArray[np.float32]
    provenance: dict = field(default_factory=dict)
    transform: NDArray[np.float32] | None = field(default=None, repr=False)
    response_gamma: float = 1.0
    white_level: float = 0.0
    exposure: NDArray[np.float64] | None = None
    fine: LookupTable | None = field(default=None, repr=False)
    _cells: NDArray[np.float32] = field(init=False, repr=False)
    _lo32: NDArray[np.float32] = field(init=False, repr=False)
    _inv_step32: NDArray[np.float32] = field(init=False, repr=False)
    _codes: MapCodes | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Normal and reciprocal magnitude side by side: the lookup then reads one cache line per pixel,
        # not two, and multiplies instead of dividing.
        with np.errstate(divide="ignore"):
            rcp = 1.0 / self.magnitude.astype(np.float64)
        cells = np.concatenate([self.normals, rcp[:, None]], axis=1).astype(np.float32)
        object.__setattr__(self, "_cells", np.ascontiguousarray(cells))
        object.__setattr__(self, "_lo32", self.lo.astype(np.float32))
        object.__setattr__(self, "_inv_step32", (1.0 / self.step).astype(np.float32))
        # the near-light maps as the lookup reads them: 16-bit codes, half the memory traffic of float32
        object.__setattr__(self, "_codes", None if self.transform is None else map_codes(self.transform))

    @property
    def bins(self) -> tuple[int, ...]:
        """Cells per index coordinate."""
        return tuple(int(b) for b in self.index.shape)

    @property
    def nbytes(self) -> int:
        """Memory the lookup needs (index plus the filled cells), bytes."""
        return int(self.index.nbytes + self.normals.nbytes + self.magnitude.nbytes)

    @property
    def filled_fraction(self) -> float:
        """Share of cells holding a normal."""
        return float(self.normals.shape[0] / self.index.size)

    def apply(
        self,
        images: ArrayLike | Sequence[ArrayLike],
        mask: ArrayLike | None = None,
        *,
        exposure: float | ArrayLike | None = None,
        points: ArrayLike | None = None,
    ) -> NeedleMap:
        """The needle map of a scene: one quantisation and one table lookup per pixel.

        Parameters
        ----------
        images : (3, H, W) array_like, any integer or float dtype
            The scene under the calibration's three lights, in the calibration's units and order.
        mask : (H, W) array_like of bool, optional
            Pixels to look up; the rest get ``Reason.MASKED``. Use it with a :meth:`refine` table
            for the detailed pass inside a target region.
        exposure : float or (3,) array_like, optional
            The scene images' exposures, in the units of the calibration's ``exposure``; the images
            are scaled by the calibration's over these. Without it, an exposure difference is a
            common gain, which ``'albedo_free'`` tables ignore.
        points : (H, W, 3) array_like, optional
            Under near lights, the surface point each pixel sees (camera frame, mm; e.g. stereo's heights
            through :func:`binpick.photometric.nearlight.points_at_heights`): the pixel's triple is carried
            to the table's reference from there, not from the plane of the calibration spheres' centres.
            NaN where unknown (the plane's point is taken). Ignored under distant lights.

        Returns
        -------
        NeedleMap
            Normals in the camera frame; ``albedo`` relative to the calibration object;
            ``reason`` is SATURATED (a channel at the sensor's ceiling), SHADOW (a channel below
            the dark level) or IMPOSSIBLE (no calibrated orientation gives this triple).

        Raises
        ------
        InputError
            Not three images, non-finite values, another image size than the calibration's, a
            mask of another size, an all-black image, an exposure the table cannot compare
            (not one or three positive numbers, or a table calibrated without one), or points not
            ``(H, W, 3)``.
        """
        h, w = self.image_shape
        imgs, saturation, m, win = self._linear(images, exposure, mask)
        # a mask's bounding box only (the detailed pass's target): its pixels linearised, mapped and looked up
        mc = m[win] if m.size else m
        transform = self._maps(points, mc, win)
        n, v, a, r = lookup_numba(
            np.ascontiguousarray(imgs), np.ascontiguousarray(mc), self.index.reshape(-1), self._cells, self._lo32,
            self._inv_step32, np.asarray(self.index.shape, dtype=np.int64), self.dark, saturation,
            self.mode == "albedo_free", transform,
        )
        if not v.any():
            # Only when nothing was found is it worth the pass that tells a black image apart.
            check_not_black(imgs, mc if mc.size else None)
        if imgs.shape[1:] == (h, w):
            return NeedleMap(n, v, a, r)
        full = NeedleMap(np.full((h, w, 3), np.nan, np.float32), np.zeros((h, w), bool),
                         np.full((h, w), np.nan, np.float32), np.full((h, w), np.uint8(Reason.MASKED)))
        full.normals[win], full.valid[win], full.albedo[win], full.reason[win] = n, v, a, r
        return full

    def _maps(
        self, points: ArrayLike | None, mask: NDArray[np.bool_], win: tuple[slice, slice]
    ) -> NDArray[np.float32] | MapCodes | None:
        """The per-pixel maps of the window ``win``: the plane's, as 16-bit codes; or, when some of its
        pixels (inside ``mask``, the window's) have a known surface point, float32 maps taken at those
        points and the plane's codes decoded at the rest (so that those pixels look up as without points)."""
        h, w = self.image_shape
        if points is not None:
            p = np.asarray(points, dtype=np.float64)
            check_shape(p, [h, w, 3], name="points")
        codes = self._window_codes(win)
        if codes is None or points is None:
            return codes
        from binpick.photometric.nearlight import NearLights, point_maps

        q = np.ascontiguousarray(p[win[0], win[1]]).reshape(-1, 3)
        # a sum is NaN or infinite when a coordinate is (one pass, not a reduction over an axis of 3)
        known = np.isfinite(q[:, 0] + q[:, 1] + q[:, 2]) & (q[:, 2] > 0)
        if mask.size:
            known &= mask.reshape(-1)
        flat = np.flatnonzero(known)
        if not flat.size:
            return codes
        maps = codes.decoded()
        lights = NearLights.from_dict(self.provenance["near_lights"])
        maps[:, flat] = point_maps(lights, q[flat]).reshape(-1, 9).T
        return maps

    def _window_codes(self, win: tuple[slice, slice]) -> MapCodes | None:
        """The plane's maps of the window ``win`` as 16-bit codes (None under distant lights)."""
        h, w = self.image_shape
        codes = self._codes
        if codes is None or (win[0].stop - win[0].start, win[1].stop - win[1].start) == (h, w):
            return codes
        window = np.ascontiguousarray(codes.codes.reshape(9, h, w)[:, win[0], win[1]]).reshape(9, -1)
        return MapCodes(window, codes.lo, codes.scale)

    def _linear(
        self, images: ArrayLike | Sequence[ArrayLike], exposure: float | ArrayLike | None,
        mask: ArrayLike | None = None, *, name: str = "mask",
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], tuple[slice, slice]]:
        """The images checked; the window of the mask's bounding box (the whole image without a mask, or
        with an empty one) linearised and brought to the calibration's exposure; the saturation level;
        the mask checked (``(0, 0)`` for none); the window."""
        imgs = as_image_stack(images, count=3)
        h, w = imgs.shape[1:]
        if (h, w) != tuple(self.image_shape):
            ch, cw = self.image_shape
            msg = (
                f"images are {w}x{h} but this table was calibrated on {cw}x{ch} images; a table belongs "
                f"to one camera and lighting set-up: calibrate again with images of the same size"
            )
            raise InputError(msg)
        m = np.zeros((0, 0), dtype=bool) if mask is None else as_mask(mask, (h, w), name=name)
        win = (slice(0, h), slice(0, w))
        if m.any():
            rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
            win = (slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1))
            imgs = imgs[:, win[0], win[1]]
        imgs = linearise(imgs, self.response_gamma, self.white_level, integer=is_integer(images))
        if exposure is None:
            return imgs, self.saturation, m, win
        e = np.asarray(exposure, dtype=np.float64)
        e = np.full(3, float(e)) if e.ndim == 0 else e
        if e.shape != (3,) or not (np.isfinite(e).all() and (e > 0).all()):
            msg = f"exposure must be a positive number or three (one per image), got {exposure!r}"
            raise InputError(msg)
        if self.exposure is None:
            msg = (
                "the scene's exposure is given but this table was calibrated without one; calibrate with "
                "exposure=... (the calibration images' exposures), or leave the scene's out"
            )
            raise InputError(msg)
        gain = (self.exposure / e).astype(np.float32)
        return imgs * gain[:, None, None], self.saturation * gain, m, win

    def refine(
        self,
        images: ArrayLike | Sequence[ArrayLike],
        region: ArrayLike,
        *,
        bins: int | None = None,
        max_bytes: int = DEFAULT_MAX_BYTES,
    ) -> LookupTable:
        """A finer table for the detailed pass inside ``region`` (Ikeuchi et al. 1986, sec. 2.4 step 5).

        The table prepared at calibration (``fine``) when there is one; else a new table that spans
        only the brightness range met inside the region, with as many cells as the memory budget
        allows, so its cells are finer than this table's. Apply it with ``fine.apply(images, mask=region)``.

        Parameters
        ----------
        images : (3, H, W) array_like
            The scene images the region comes from.
        region : (H, W) array_like of bool
            The target region.
        bins : int, optional
            Cells per index coordinate; by default three times finer than the default of
            :func:`calibrate` (1.5 times in ``'albedo_free'`` mode, whose default is already fine), within
            ``max_bytes``.
        max_bytes : int
            Memory budget of the new table, bytes.

        Raises
        ------
        InputError
            Bad images or region, or a region with no lit, unsaturated pixel.
        """
        imgs, saturation, reg, win = self._linear(images, None, region, name="region")
        rc = reg[win]
        tri = imgs[:, rc].T
        lit = (tri >= self.dark).all(1) & (tri < saturation).all(1)
        if not lit.any():
            msg = "region has no pixel lit in all three images and unsaturated; give a region on the part"
            raise InputError(msg)
        if self.fine is not None and bins is None:
            return self.fine
        if (codes := self._window_codes(win)) is not None:
            maps = codes.decoded()[:, rc.reshape(-1)]
            tri = np.einsum("nij,nj->ni", maps.T.reshape(-1, 3, 3), tri)
        coords = _index_coordinates(tri[lit].astype(np.float64), self.mode)
        reach = self.tolerance + 0.5 * float(np.linalg.norm(self.step))
        hi_parent = self.lo + self.step * np.asarray(self.index.shape)
        lo = np.maximum(coords.min(0) - reach, self.lo)
        hi = np.minimum(coords.max(0) + reach, hi_parent)
        if np.any(hi <= lo):
            msg = "the region's brightness lies outside this table's range: nothing to refine"
            raise InputError(msg)
        resolution = float(self.provenance.get("resolution", self.tolerance))
        nb = bins if bins is not None else _default_bins(
            hi - lo, resolution, max_bytes, per_tolerance=_FINE_CELLS_PER_TOLERANCE[self.mode]
        )
        fine = _build(
            _index_coordinates(self.samples.astype(np.float64), self.mode),
            self.sample_normals.astype(np.float64),
            _magnitude(self.samples.astype(np.float64), self.mode),
            lo, hi, _check_bins(nb, len(lo), max_bytes), self.tolerance, _bandwidth(self.noise),
        )
        prov = {**self.provenance, "refined": {"bins": list(fine[0].shape), "region_pixels": int(reg.sum())}}
        return replace(self, index=fine[0], normals=fine[1], magnitude=fine[2], lo=lo, step=fine[3], provenance=prov,
                       fine=None)

    def save(self, path: str | Path) -> Path:
        """Write the table and its provenance to a ``.npz`` file; returns the path written."""
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_suffix(p.suffix + ".npz")
        fine = {} if self.fine is None else {
            "fine_index": self.fine.index, "fine_normals": self.fine.normals, "fine_magnitude": self.fine.magnitude,
            "fine_lo": self.fine.lo, "fine_step": self.fine.step,
        }
        np.savez_compressed(
            p, index=self.index, normals=self.normals, magnitude=self.magnitude, lo=self.lo, step=self.step,
            dark=self.dark, saturation=self.saturation, noise=self.noise, samples=self.samples,
            sample_normals=self.sample_normals, provenance=np.array(json.dumps(self._header())), **fine,
        )
        return p

    @classmethod
    def load(cls, path: str | Path) -> LookupTable:
        """Read a table written by :meth:`save`.

        Raises
        ------
        CalibrationError
            The file is not a binpick lookup table, or of a newer version than this binpick reads.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            msg = f"cannot read lookup table {p}: {e}"
            raise CalibrationError(msg) from None
        need = {"index", "normals", "magnitude", "lo", "step", "dark", "saturation", "noise", "samples",
                "sample_normals", "provenance"}
        if missing := need - set(arrays):
            msg = f"{p} is not a binpick lookup table: it lacks {sorted(missing)}"
            raise CalibrationError(msg)
        head = json.loads(str(arrays.pop("provenance")))
        if int(head.get("version", 0)) > TABLE_VERSION:
            msg = f"{p} is a version {head['version']} table; this binpick reads up to {TABLE_VERSION}: upgrade"
            raise CalibrationError(msg)
        fine = {k.removeprefix("fine_"): arrays.pop(k) for k in list(arrays) if k.startswith("fine_")}
        prov = head["provenance"]
        table = cls(
            mode=head["mode"], tolerance=float(head["tolerance"]), image_shape=tuple(head["image_shape"]),
            provenance=prov, transform=_transform_of(prov),
            response_gamma=float(head.get("response_gamma", 1.0)), white_level=float(head.get("white_level", 0.0)),
            exposure=None if head.get("exposure") is None else np.asarray(head["exposure"], dtype=np.float64),
            **arrays,
        )
        if fine:
            object.__setattr__(table, "fine", replace(table, **fine))
        return table

    def _header(self) -> dict:
        return {
            "version": TABLE_VERSION, "mode": self.mode, "tolerance": self.tolerance,
            "image_shape": list(self.image_shape), "provenance": self.provenance,
            "response_gamma": self.response_gamma, "white_level": self.white_level,
            "exposure": None if self.exposure is None else self.exposure.tolist(),
        }


def calibrate(
    images: ArrayLike | Sequence[ArrayLike],
    normals: ArrayLike,
    mask: ArrayLike,
    *,
    mode: Mode = "brightness",
    bins: int | None = None,
    dark: float | ArrayLike | None = None,
    saturation: float | ArrayLike | None = None,
    tolerance: float | None = None,
    supersample: int = 1,
    max_bytes: int = DEFAULT_MAX_BYTES,
    response_gamma: float = 1.0,
    white_level: float | None = None,
    exposure: float | ArrayLike | None = None,
) -> LookupTable:
    """A lookup table from images of any object of known shape (Ikeuchi et al. 1986, sec. 2.1).

    Parameters
    ----------
    images : (3, H, W) array_like, any integer or float dtype
        The calibration object under the three lights.
    normals : (H, W, 3) array_like
        Its unit normals, camera frame (OpenCV: x right, y down, z forward), facing the camera
        (n_z < 0); read only inside ``mask``.
    mask : (H, W) array_like of bool
        The pixels on the object with known normals.
    mode : {'brightness', 'albedo_free'}
        Index by the triple (same albedo as the calibration object) or by the normalised triple.
    bins : int, optional
        Cells per index coordinate; by default cells as wide as the resolution scale (three median
        scatters of the calibration set, see ``tolerance``) in ``'brightness'`` mode (finer 3-D cells
        cost memory and speed: see :meth:`LookupTable.refine` for the fine pass) and a quarter of it
        in ``'albedo_free'`` mode, at most 256 a coordinate (the index then stays in a core's L2), and
        no more than fit in ``max_bytes``. An albedo-free table built with the default also prepares
        the detailed pass's table (``fine``).
    dark : float or (3,) array_like, optional
        Shadow level per channel. By default the calibration object's darkest level (its attached
        shadows) plus three times its noise, or 2 % of its range if that is larger.
    saturation : float or (3,) array_like, optional
        Sensor ceiling; by default the integer dtype's maximum, none for float images.
    tolerance : float, optional
        Fill radius in index units; by default the calibration set's own scatter: the 99.5th
        percentile of each pixel's distance, in index units, from the median of the pixels of nearly
        the same normal (noise, quantisation, texture and model error alike), or the samples'
        95th-percentile spacing, whichever is larger. Samples further than four median scatters from
        their neighbours are left out of the table either way.
    supersample : int
        Take ``supersample²`` samples per pixel, images and normals bilinearly interpolated, so
        that the samples lie densely on the calibration surface.
    max_bytes : int
        Memory budget of the table, bytes (default 64 MiB).
    response_gamma, white_level : float
        The camera's response curve (:mod:`binpick.photometric.response`): images are linearised
        as ``(v / white_level)^response_gamma`` here and in :meth:`LookupTable.apply`.
    exposure : float or (3,) array_like, optional
        The calibration images' exposures (any unit), for scenes whose exposures are known
        (``LookupTable.apply(..., exposure=...)``).

    Returns
    -------
    LookupTable

    Raises
    ------
    InputError
        Not three images; normals or mask of another size; normals not unit, not finite, or
        facing away from the camera inside the mask; an all-black image.
    CalibrationError
        Too few pixels lit in all three images to calibrate from.
    """
    gamma, white = check_response(response_gamma, white_level)
    imgs = linearise(as_image_stack(images, count=3), gamma, white, integer=is_integer(images))
    h, w = imgs.shape[1:]
    msk = as_mask(mask, (h, w), name="mask")
    nrm = np.asarray(normals, dtype=np.float64)
    check_shape(nrm, [h, w, 3], name="normals")
    inside = nrm[msk]
    length = np.linalg.norm(inside, axis=1)
    bad = ~np.isfinite(length) | (np.abs(length - 1) > 0.05)
    if bad.any():
        msg = (
            f"normals has {int(bad.sum())} pixels inside the mask that are not unit vectors (or not finite); "
            f"give unit normals there or leave those pixels out of the mask"
        )
        raise InputError(msg)
    if np.mean(inside[:, 2] < 0) < 0.5:
        msg = (
            "most normals inside the mask face away from the camera (n_z > 0); binpick's normals are in the "
            "OpenCV camera frame (x right, y down, z forward) facing the camera: from a y-up, z-towards-viewer "
            "frame multiply them by (1, -1, -1)"
        )
        raise InputError(msg)
    if supersample == 1:
        points = pixel_points(msk)
        tri = imgs[:, msk].T.astype(np.float64)
        pn = inside / length[:, None]
    else:
        points = subpixel_points(msk, supersample)
        tri = bilinear(imgs, points)
        pn = bilinear(np.moveaxis(nrm, -1, 0), points)
        pn /= np.linalg.norm(pn, axis=1, keepdims=True)
    return table_from_samples(
        imgs, msk, tri, pn, mode=mode, bins=bins, dark=dark,
        saturation=linear_level(saturation_level(images, saturation), gamma, white),
        tolerance=tolerance, max_bytes=max_bytes, source={"source": "calibrate", "supersample": supersample},
        scatter=(imgs[:, msk].T.astype(np.float64), inside / length[:, None]),
        response=(gamma, white), exposure=exposures(exposure),
    )


# --------------------------------------------------------------------------------------------------
# Shared with calibrate_sphere


def table_from_samples(
    imgs: NDArray[np.float32],
    pixel_mask: NDArray[np.bool_],
    triples: NDArray[np.float64],
    normals: NDArray[np.float64],
    *,
    mode: str,
    bins: int | None,
    dark: float | ArrayLike | None,
    saturation: NDArray[np.float32],
    tolerance: float | None,
    max_bytes: int,
    source: dict,
    scatter: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    raw_triples: NDArray[np.float64] | None = None,
    transform: NDArray[np.float32] | None = None,
    response: tuple[float, float] = (1.0, 0.0),
    exposure: NDArray[np.float64] | None = None,
) -> LookupTable:
    """Build a table from calibration samples (triples and normals at sample points).

    ``imgs`` are linear; ``triples`` are in the table's reference frame (mapped, under near lights),
    ``raw_triples`` as measured (for the shadow and saturation tests; default ``triples``);
    ``scatter`` holds one triple (reference frame) and normal per pixel for the tolerance.
    """
    if mode not in MODES:
        msg = f"mode must be one of {MODES}, got {mode!r}"
        raise InputError(msg)
    if not pixel_mask.any():
        msg = "the calibration mask is empty; give the pixels of the calibration object"
        raise InputError(msg)
    check_not_black(imgs, pixel_mask)
    noise_raw = laplacian_noise(imgs, pixel_mask)
    dk = dark_level(imgs, pixel_mask, noise_raw) if dark is None else per_channel(dark, "dark")
    raw = triples if raw_triples is None else raw_triples
    lit = (raw >= dk).all(1) & (raw < saturation).all(1)
    if mode == "albedo_free":
        lit &= triples.sum(1) > 0
    if lit.sum() < _MIN_SAMPLES:
        msg = (
            f"only {int(lit.sum())} calibration samples are lit in all three images (need {_MIN_SAMPLES}); "
            f"check that each light reaches the calibration object, or lower dark (now {dk.tolist()})"
        )
        raise CalibrationError(msg)
    tri, nrm = triples[lit], normals[lit]
    coords = _index_coordinates(tri, mode)
    if mode == "brightness":
        noise = noise_raw.astype(np.float64)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            lit_px = pixel_mask & (imgs >= dk[:, None, None]).all(0)
            sums = imgs.sum(0)
            noise = laplacian_noise((imgs[:2] / np.where(lit_px, sums, 1)).astype(np.float32), lit_px)
    st, sn = (tri, nrm) if scatter is None else scatter
    keep = (st >= dk).all(1) & (st < saturation).all(1) & (st.sum(1) > 0)
    inliers, scatter_tol, resolution = _scatter(coords, nrm, _index_coordinates(st[keep], mode), sn[keep])
    if inliers.sum() >= _MIN_SAMPLES:
        tri, nrm, coords = tri[inliers], nrm[inliers], coords[inliers]
    tol = scatter_tol if tolerance is None else float(tolerance)
    if tolerance is not None:
        resolution = tol
    if not np.isfinite(tol) or tol < 0:
        msg = f"tolerance must be a non-negative number of index units, got {tolerance}"
        raise InputError(msg)
    c = coords.shape[1]
    if mode == "brightness":
        # Below the dark level a pixel is shadow before any lookup, so the grid starts there; under
        # near lights the mapped triples may lie below it.
        lo = dk.astype(np.float64)
        if transform is not None:
            lo = np.minimum(lo, coords.min(0) - tol)
        hi = coords.max(0) + tol + 1e-6 * (coords.max(0) - lo + 1)
    else:
        lo = np.maximum(coords.min(0) - tol, 0.0)
        hi = np.minimum(coords.max(0) + tol, 1.0) + 1e-9
    per_tol = _cells_per_tolerance(mode)
    nb = bins if bins is not None else _default_bins(hi - lo, resolution, max_bytes, per_tolerance=per_tol)
    nb = _check_bins(nb, c, max_bytes)
    mag = _magnitude(tri, mode)
    index, pal_n, pal_m, step = _build(coords, nrm, mag, lo, hi, nb, tol, _bandwidth(noise))
    h, w = imgs.shape[1:]
    prov = {
        **source, "mode": mode, "image_shape": [h, w], "sample_count": int(lit.sum()),
        "dark": dk.tolist(), "saturation": [None if not np.isfinite(s) else float(s) for s in saturation],
        "tolerance": tol, "resolution": resolution, "noise": noise.tolist(), "bins": list(index.shape),
        "version": TABLE_VERSION,
    }
    table = LookupTable(
        mode=mode, index=index, normals=pal_n, magnitude=pal_m, lo=lo, step=step, tolerance=tol,
        dark=dk.astype(np.float32), saturation=saturation.astype(np.float32), noise=noise, image_shape=(h, w),
        samples=tri.astype(np.float32), sample_normals=nrm.astype(np.float32), provenance=prov,
        transform=transform, response_gamma=response[0], white_level=response[1], exposure=exposure,
    )
    if mode == "albedo_free" and bins is None:
        # the detailed pass's table, prepared now: the 2-D table is small enough to be fine everywhere
        fb = _check_bins(_default_bins(hi - lo, resolution, max_bytes, per_tolerance=_FINE_CELLS_PER_TOLERANCE[mode]),
                         c, max_bytes)
        fi, fn, fm, fs = _build(coords, nrm, mag, lo, hi, fb, tol, _bandwidth(noise))
        fine_prov = {**prov, "refined": {"bins": list(fi.shape), "prepared": True}}
        object.__setattr__(table, "fine", replace(table, index=fi, normals=fn, magnitude=fm, step=fs,
                                                  provenance=fine_prov))
    return table




def _transform_of(provenance: dict) -> NDArray[np.float32] | None:
    """The per-pixel near-light maps a saved table's provenance describes (None under distant lights)."""
    near = provenance.get("near_lights")
    if not near:
        return None
    from binpick.geometry import Camera
    from binpick.photometric.nearlight import NearLights, pixel_maps

    return pixel_maps(NearLights.from_dict(near), Camera.from_dict(near["camera"]))


def _build(
    coords: NDArray[np.float64],
    normals: NDArray[np.float64],
    magnitude: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    bins: int,
    tolerance: float,
    bandwidth: float,
) -> tuple[NDArray[np.int32], NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]]:
    """Fill the grid over ``[lo, hi)`` from samples; returns (index, normals, magnitude, step).

    Samples are first pooled per cell (mean normal, mean magnitude, count); every cell whose centre
    lies within a few cells and the bandwidth of a pooled sample gets the normalised, count- and
    Gaussian-distance-weighted (``bandwidth``) mean normal of its nearest pooled samples, each carried
    from its place to the cell's centre by as much as a Lambertian model fitted to all the samples
    turns there (:func:`_lambertian_model`: a local linear fit, so that a cell at the edge of the
    samples is not pulled towards their inside); the cells beyond, up to ``tolerance`` plus half a
    cell's diagonal, take the nearest of those cells' values (a Euclidean distance transform over the
    grid).
    """
    c = coords.shape[1]
    dims = (bins,) * c
    step = (hi - lo) / bins
    q = np.floor((coords - lo) / step).astype(np.int64)
    keep = ((q >= 0) & (q < bins)).all(1)
    q, normals, magnitude, coords = q[keep], normals[keep], magnitude[keep], coords[keep]
    index = np.full(dims, -1, dtype=np.int32)
    if q.shape[0] == 0:
        return index, np.zeros((0, 3), np.float32), np.zeros(0, np.float32), step
    flat = np.ravel_multi_index(tuple(q.T), dims)
    cells, inv, counts = np.unique(flat, return_inverse=True, return_counts=True)
    pooled = lambda x: np.bincount(inv, weights=x, minlength=cells.size)  # noqa: E731
    centroid = np.stack([pooled(coords[:, k]) for k in range(c)], 1) / counts[:, None]
    nsum = np.stack([pooled(normals[:, k]) for k in range(3)], 1)
    msum = pooled(magnitude)
    half_diag = 0.5 * float(np.linalg.norm(step))
    outer = tolerance + half_diag
    reach = min(outer, 3 * half_diag + bandwidth)
    # Candidate cells: those near an occupied cell, found by offsetting the occupied cells.
    r = np.ceil(reach / step).astype(np.int64)
    grids = np.meshgrid(*[np.arange(-k, k + 1) for k in r], indexing="ij")
    offsets = np.stack([g.ravel() for g in grids], 1)
    # A centroid lies within half a diagonal of its cell's centre.
    offsets = offsets[np.linalg.norm(offsets * step, axis=1) <= reach + half_diag]
    occupied = np.stack(np.unravel_index(cells, dims), 1)
    candidate = np.zeros(index.size, dtype=bool)
    for off in offsets:
        t = occupied + off
        ok = ((t >= 0) & (t < bins)).all(1)
        candidate[np.ravel_multi_index(tuple(t[ok].T), dims)] = True
    cand = np.flatnonzero(candidate)
    centres = (np.stack(np.unravel_index(cand, dims), 1) + 0.5) * step + lo
    tree = cKDTree(centroid)
    d1, _ = tree.query(centres, k=1, distance_upper_bound=reach)
    cand, centres = cand[np.isfinite(d1)], centres[np.isfinite(d1)]
    k = min(_NEIGHBOURS, cells.size)
    model = _lambertian_model(coords, normals, magnitude)
    m_cent = model(centroid) if model is not None else None
    # Gaussian weights over the noise scale make the cell's normal the local mean of the samples
    # (what a noisy calibration supports); measured from the nearest, so that none underflows.
    b = max(bandwidth, half_diag)
    n = np.zeros((len(cand), 3))
    wm = np.zeros(len(cand))
    wc = np.zeros(len(cand))
    for lo_i in range(0, len(cand), _CHUNK):
        sl = slice(lo_i, lo_i + _CHUNK)
        d, j = tree.query(centres[sl], k=k, distance_upper_bound=reach + 3 * b)
        d, j = d.reshape(-1, k), j.reshape(-1, k)
        near = np.isfinite(d)
        js = np.where(near, j, 0)
        dd = np.where(near, d, 0.0)
        wgt = np.where(near, np.exp(-0.5 * (dd * dd - dd[:, :1] ** 2) / (b * b)), 0.0)
        n[sl] = np.einsum("mk,mkc->mc", wgt, nsum[js])
        wm[sl] = (wgt * msum[js]).sum(1)
        wc[sl] = (wgt * counts[js]).sum(1)
        if model is not None:
            # each sample's normal carried from its place to the cell's centre as the model turns
            n[sl] += wc[sl, None] * model(centres[sl]) - np.einsum("mk,mkc->mc", wgt * counts[js], m_cent[js])
    length = np.linalg.norm(n, axis=1)
    # Opposite normals cancelling out means the cell is ambiguous, not a direction.
    filled = length > 1e-6 * wc
    n = n[filled] / length[filled, None]
    mag = wm[filled] / wc[filled]
    index.reshape(-1)[cand[filled]] = np.arange(int(filled.sum()), dtype=np.int32)
    if outer > reach and filled.any():
        dist, near = ndimage.distance_transform_edt(index < 0, sampling=step, return_indices=True)
        # a cell's nearest sample lies about `reach` beyond the edge of the cells filled so far
        grow = (index < 0) & (dist <= outer - reach + half_diag)
        index[grow] = index[tuple(k[grow] for k in near)]
    return index, n.astype(np.float32), mag.astype(np.float32), step


def _lambertian_model(
    coords: NDArray[np.float64], normals: NDArray[np.float64], magnitude: NDArray[np.float64]
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]] | None:
    """The unit normal, as a function of ``(N, C)`` index coordinates, that a 3 × 3 light matrix fitted to
    the samples (``triple = L n``, least squares) gives; None when the fit is singular. Only its change
    between nearby coordinates is used, so a glossy material's misfit matters little."""
    tri = coords if coords.shape[1] == 3 else np.column_stack([coords, 1 - coords.sum(1)]) * magnitude[:, None]
    lt, *_ = np.linalg.lstsq(normals, tri, rcond=None)
    if not np.isfinite(lt).all() or np.linalg.cond(lt) > 1e6:
        return None
    inv_t = np.linalg.inv(lt.T).T

    def model(c: NDArray[np.float64]) -> NDArray[np.float64]:
        t = c if c.shape[1] == 3 else np.column_stack([c, 1 - c.sum(1)])
        g = t @ inv_t
        return g / np.linalg.norm(g, axis=1, keepdims=True)

    return model


def _cells_per_tolerance(mode: str) -> float:
    """Default cells across the tolerance: one in the 3-D table, more in the small 2-D one."""
    return _CELLS_PER_TOLERANCE if mode == "brightness" else _CELLS_PER_TOLERANCE_SIMPLEX


def _bandwidth(noise: NDArray[np.float64]) -> float:
    return _BANDWIDTH_SIGMAS * float(np.sqrt(np.sum(noise**2)))


def _index_coordinates(triples: NDArray[np.float64], mode: str) -> NDArray[np.float64]:
    """``(N, 3)`` triples to the table's ``(N, C)`` index coordinates."""
    if mode == "brightness":
        return triples
    return triples[:, :2] / triples.sum(1, keepdims=True)


def _magnitude(triples: NDArray[np.float64], mode: str) -> NDArray[np.float64]:
    return np.linalg.norm(triples, axis=1) if mode == "brightness" else triples.sum(1)


def _default_bins(extent: NDArray[np.float64], tolerance: float, max_bytes: int, *, per_tolerance: float) -> int:
    """Cells per coordinate: ``per_tolerance`` cells across the tolerance, within the memory budget.

    Cells much finer than the tolerance (which is at least the noise) buy no accuracy, only
    memory and build time.
    """
    c = len(extent)
    # The int32 index takes 3/4 of the budget; the filled cells' normals and magnitudes the rest.
    budget = int(np.floor((0.75 * max_bytes / 4) ** (1.0 / c)))
    if c == 2:
        budget = min(budget, int(_MAX_BINS_2D * per_tolerance / _CELLS_PER_TOLERANCE_SIMPLEX))
    wanted = int(np.ceil(float(np.max(extent)) * per_tolerance / max(tolerance, 1e-12)))
    return max(16, min(budget, wanted))


def _check_bins(bins: int, c: int, max_bytes: int) -> int:
    b = int(bins)
    if b < 2 or b != bins:
        msg = f"bins must be an integer >= 2, got {bins}"
        raise InputError(msg)
    if 4 * b**c > max_bytes:
        msg = (
            f"a table of {b}^{c} cells needs {4 * b**c / 2**20:.0f} MiB, over max_bytes "
            f"({max_bytes / 2**20:.0f} MiB); lower bins or raise max_bytes"
        )
        raise InputError(msg)
    return b


def _scatter(
    coords: NDArray[np.float64],
    normals: NDArray[np.float64],
    pixel_coords: NDArray[np.float64],
    pixel_normals: NDArray[np.float64],
) -> tuple[NDArray[np.bool_], float, float]:
    """The calibration set's own scatter: which samples to keep, the tolerance and the resolution scale.

    Each pixel's index coordinates are compared with the median of its nearest pixels in normal
    (their orientations differ by about a pixel's worth, so they differ from the pixel's only by its
    scatter). Samples further than ``_OUTLIER_MEDIANS`` median scatters from the median of their
    nearest pixels are dropped (cast shadows and mutual illumination on the calibration object, its
    blemishes). The tolerance is the 99.5th percentile of the kept pixels' scatter (what a triple of a
    calibrated orientation can stray by), at least the samples' 95th-percentile spacing; the resolution
    scale, which sets the cells' size, three times the median (about 3.5 noise standard deviations
    for Gaussian noise in 2-D).
    """
    rng = np.random.default_rng(0)
    probe = coords if len(coords) <= 20000 else coords[rng.choice(len(coords), 20000, replace=False)]
    d, _ = cKDTree(coords).query(probe, k=2)
    spacing = float(np.percentile(d[:, 1], 95))
    k = _SCATTER_NEIGHBOURS
    keep = np.ones(len(coords), bool)
    if len(pixel_coords) <= k:
        return keep, spacing, spacing
    tree = cKDTree(pixel_normals)
    _, j = tree.query(pixel_normals, k=k + 1)
    r = np.linalg.norm(pixel_coords - np.median(pixel_coords[j[:, 1:]], axis=1), axis=1)
    scale = float(np.median(r))
    # at least twice the spacing: without noise, the curvature between neighbours is all the scatter
    limit = max(_OUTLIER_MEDIANS * scale, 2 * spacing)
    _, js = tree.query(normals, k=k)
    keep = np.linalg.norm(coords - np.median(pixel_coords[js], axis=1), axis=1) <= limit
    tol = max(spacing, float(np.percentile(r[r <= limit], _SCATTER_PERCENTILE)))
    return keep, tol, max(spacing, _RESOLUTION_MEDIANS * scale)










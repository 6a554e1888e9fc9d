"""The lookup of a needle map: quantise each brightness triple, gather one table cell.

Two implementations with the same signature (STYLE.md rule 4): :func:`lookup_numpy`, the plain
reference, and :func:`lookup_numba`, the single-threaded compiled kernel that ``LookupTable.apply``
uses. ``tests/test_photometric_kernels.py`` checks that they agree on random input. The compiled one
works on blocks of pixels in passes: the maps (near lights), each pixel's cell or the reason it has
none, without branches so that it compiles to vector code, then the gather of the cells.

Arguments of both
-----------------
images : (3, H, W) float32 ndarray
    Brightness, already checked finite.
mask : (H, W) bool ndarray, or (0, 0) when every pixel is wanted
index : (B0 * B1 * B2,) or (B0 * B1,) int32 ndarray
    The table, flattened C-order: a row of ``normals`` per cell, -1 for an impossible cell.
cells : (P, 4) float32 ndarray
    Per filled cell, its unit normal and the reciprocal of the calibration object's brightness there
    (1 / |triple| or 1 / the triple's sum), side by side so that one cache line serves a pixel.
lo, inv_step : (C,) float32 ndarray
    Grid origin and reciprocal cell size per index coordinate (C = 3 or 2).
bins : (C,) int64 ndarray
    Cells per index coordinate.
dark, saturation : (3,) float32 ndarray
    A channel below ``dark`` is shadow, one at or above ``saturation`` is saturated.
albedo_free : bool
    Index by the triple itself (False) or by its normalised coordinates ``(a, b) / (a + b + c)`` (True).
transform : (9, H * W) float32 ndarray or MapCodes, optional
    Per pixel, a 3 × 3 map applied to the triple after the shadow and saturation checks and before
    indexing (the near-light maps of :mod:`binpick.photometric.nearlight`), planar: row ``3 i + j`` holds
    element ``(i, j)`` of every pixel's map; or the same maps as 16-bit codes (:func:`map_codes`). None or
    (9, 0): none.

Returns
-------
normals : (H, W, 3) float32, NaN where not valid
valid : (H, W) bool
albedo : (H, W) float32, NaN where not valid
reason : (H, W) uint8, :class:`binpick.photometric.needle.Reason` codes

Arithmetic is float32 throughout, in the same order in both, so that both pick the same cell on a
boundary; a product by a reciprocal stands in for each division.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.photometric.needle import Reason

__all__ = ["MapCodes", "lookup_numba", "lookup_numpy", "map_codes"]

_OK, _MASKED, _SHADOW, _SATURATED, _IMPOSSIBLE = (
    int(Reason.OK), int(Reason.MASKED), int(Reason.SHADOW), int(Reason.SATURATED), int(Reason.IMPOSSIBLE),
)

_NO_MAP = np.zeros((9, 0), dtype=np.float32)
_CODE_MAX = 65535
_BLOCK = 2048  # pixels a block: its cells and codes stay in L1 between the passes
LookupResult = tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32], NDArray[np.uint8]]


class MapCodes(NamedTuple):
    """Per-pixel 3 × 3 maps as 16-bit codes: element ``e`` of pixel ``p`` is ``lo[e] + scale[e] * codes[e, p]``.

    Half the bytes of float32 maps. The lookup reads the maps as nine streams, and that pass is bound by
    memory, not arithmetic; a code's step is its element's range over the image over 65535, some 1e-5 of
    the element, far below a table cell.
    """

    codes: NDArray[np.uint16]
    lo: NDArray[np.float32]
    scale: NDArray[np.float32]

    def decoded(self) -> NDArray[np.float32]:
        """The ``(9, N)`` float32 maps the codes stand for, in the kernel's order of operations."""
        return self.lo[:, None] + self.scale[:, None] * self.codes.astype(np.float32)


_NO_MAP_CODES = MapCodes(np.zeros((9, 0), dtype=np.uint16), np.zeros(9, np.float32), np.ones(9, np.float32))


def map_codes(maps: ArrayLike) -> MapCodes:
    """The ``(9, N)`` maps (planar, as ``transform``) as :class:`MapCodes`, each element over its own range."""
    m = np.asarray(maps, dtype=np.float64)
    if m.shape[1] == 0:
        return _NO_MAP_CODES
    lo = m.min(axis=1).astype(np.float32)
    span = m.max(axis=1) - lo
    scale = np.where(span > 0, span / _CODE_MAX, 1.0).astype(np.float32)
    codes = np.rint((m - lo[:, None]) / scale[:, None].astype(np.float64))
    return MapCodes(np.clip(codes, 0, _CODE_MAX).astype(np.uint16), lo, scale)


def _cell_coordinates(
    images: NDArray[np.float32], albedo_free: bool
) -> tuple[list[NDArray[np.float32]], NDArray[np.float32]]:
    a, b, c = (images[k] for k in range(3))
    if not albedo_free:
        return [a, b, c], np.sqrt(a * a + b * b + c * c)
    s = a + b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.float32(1.0) / s
        return [a * inv, b * inv], s


def lookup_numpy(
    images: NDArray[np.float32],
    mask: NDArray[np.bool_],
    index: NDArray[np.int32],
    cells: NDArray[np.float32],
    lo: NDArray[np.float32],
    inv_step: NDArray[np.float32],
    bins: NDArray[np.int64],
    dark: NDArray[np.float32],
    saturation: NDArray[np.float32],
    albedo_free: bool,
    transform: NDArray[np.float32] | MapCodes | None = None,
) -> LookupResult:
    """The reference lookup in plain numpy (see the module docstring for the arguments)."""
    images = np.asarray(images, dtype=np.float32)
    lo, inv_step = np.asarray(lo, dtype=np.float32), np.asarray(inv_step, dtype=np.float32)
    _, h, w = images.shape
    reason = np.full((h, w), _OK, dtype=np.uint8)
    mapped = images
    if isinstance(transform, MapCodes):
        transform = transform.decoded()
    if transform is not None and transform.shape[1]:
        t = np.asarray(transform, dtype=np.float32).reshape(9, h, w)
        a, b, c = images
        # the kernel's order of operations, so that both round alike
        mapped = np.stack([(t[3 * i] * a + t[3 * i + 1] * b) + t[3 * i + 2] * c for i in range(3)])
    coords, mag = _cell_coordinates(mapped, albedo_free)
    flat = np.zeros((h, w), dtype=np.int64)
    inside = np.ones((h, w), dtype=bool)
    for k, x in enumerate(coords):
        with np.errstate(invalid="ignore"):
            q = np.floor((x - lo[k]) * inv_step[k])  # float32, as the kernel
        inside &= (q >= 0) & (q < bins[k])
        flat = flat * bins[k] + np.clip(np.nan_to_num(q), 0, bins[k] - 1).astype(np.int64)
    cell = np.where(inside, index[flat], -1)
    reason[cell < 0] = _IMPOSSIBLE
    reason[~(mag > 0)] = _IMPOSSIBLE
    reason[(images < dark[:, None, None]).any(0)] = _SHADOW
    reason[(images >= saturation[:, None, None]).any(0)] = _SATURATED
    if mask.size:
        reason[~mask] = _MASKED
    valid = reason == _OK
    out_n = np.full((h, w, 3), np.nan, dtype=np.float32)
    out_a = np.full((h, w), np.nan, dtype=np.float32)
    out_n[valid] = cells[cell[valid], :3]
    out_a[valid] = mag[valid] * cells[cell[valid], 3]
    return out_n, valid, out_a, reason


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block_codes(
    r0, r1, r2, a, b, c, albedo_free, lo, inv_step, bins, dark, saturation, flat, mag,
):  # pragma: no cover - compiled
    """Pass 1 over a block: each pixel's cell (``flat``), or minus the reason it has none.

    ``r*`` are the triples as measured (for the shadow and saturation tests), ``a, b, c`` as indexed
    (mapped under near lights; the same arrays otherwise). Each mode is its own loop without branches,
    so that it compiles to vector code.
    """
    zero = np.float32(0.0)
    one = np.float32(1.0)
    d0, d1, d2 = dark[0], dark[1], dark[2]
    t0, t1, t2 = saturation[0], saturation[1], saturation[2]
    l0, l1 = lo[0], lo[1]
    s0, s1 = inv_step[0], inv_step[1]
    b1 = np.int32(bins[1])
    f0, f1 = np.float32(bins[0]), np.float32(bins[1])
    m0, m1 = np.float32(bins[0] - 1), np.float32(bins[1] - 1)
    impossible, shadow, saturated = np.int32(-_IMPOSSIBLE), np.int32(-_SHADOW), np.int32(-_SATURATED)
    n = flat.shape[0]
    if albedo_free:
        for i in range(n):
            m = a[i] + b[i] + c[i]
            inv = one / m
            x0 = (a[i] * inv - l0) * s0
            x1 = (b[i] * inv - l1) * s1
            inside = (m > zero) & (x0 >= zero) & (x1 >= zero) & (x0 < f0) & (x1 < f1)
            # clamped first, so that no NaN or out-of-range value is converted to an integer
            q = np.int32(min(max(x0, zero), m0)) * b1 + np.int32(min(max(x1, zero), m1))
            code = saturated if (r0[i] >= t0) | (r1[i] >= t1) | (r2[i] >= t2) else (
                shadow if (r0[i] < d0) | (r1[i] < d1) | (r2[i] < d2) else impossible)
            flat[i] = q if inside & (code == impossible) else code
            mag[i] = m
    else:
        l2, s2 = lo[2], inv_step[2]
        b2, f2, m2 = np.int32(bins[2]), np.float32(bins[2]), np.float32(bins[2] - 1)
        for i in range(n):
            m = np.sqrt(a[i] * a[i] + b[i] * b[i] + c[i] * c[i])
            x0 = (a[i] - l0) * s0
            x1 = (b[i] - l1) * s1
            x2 = (c[i] - l2) * s2
            inside = (m > zero) & (x0 >= zero) & (x1 >= zero) & (x2 >= zero) & (x0 < f0) & (x1 < f1) & (x2 < f2)
            q = (np.int32(min(max(x0, zero), m0)) * b1 + np.int32(min(max(x1, zero), m1))) * b2 + np.int32(
                min(max(x2, zero), m2))
            code = saturated if (r0[i] >= t0) | (r1[i] >= t1) | (r2[i] >= t2) else (
                shadow if (r0[i] < d0) | (r1[i] < d1) | (r2[i] < d2) else impossible)
            flat[i] = q if inside & (code == impossible) else code
            mag[i] = m


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block_map(transform, k, start, size, r0, r1, r2, out):  # pragma: no cover - compiled
    """Row ``k // 3`` of each pixel's map applied to its triple, over a block (one loop: vector code)."""
    ta, tb, tc = transform[k, start:start + size], transform[k + 1, start:start + size], transform[
        k + 2, start:start + size]
    for i in range(size):
        out[i] = (ta[i] * r0[i] + tb[i] * r1[i]) + tc[i] * r2[i]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block_map_codes(codes, lo, scale, k, start, size, r0, r1, r2, out):  # pragma: no cover - compiled
    """:func:`_block_map` with the maps as 16-bit codes, decoded as :meth:`MapCodes.decoded` does."""
    ca, cb, cc = codes[k, start:start + size], codes[k + 1, start:start + size], codes[k + 2, start:start + size]
    la, lb, lc = lo[k], lo[k + 1], lo[k + 2]
    sa, sb, sc = scale[k], scale[k + 1], scale[k + 2]
    for i in range(size):
        out[i] = ((la + sa * np.float32(ca[i])) * r0[i] + (lb + sb * np.float32(cb[i])) * r1[i]) + (
            lc + sc * np.float32(cc[i])) * r2[i]


# error_model="numpy": no zero-division check per pixel (a lit triple's sum is positive)
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _lookup_kernel(
    images, mask, index, cells, lo, inv_step, bins, dark, saturation, albedo_free, transform, codes, code_lo,
    code_scale, out_n, out_v, out_a, out_r,
):  # pragma: no cover - compiled; agreement with lookup_numpy is tested
    _, h, w = images.shape
    n = h * w
    # blocks of pixels, three passes each: cells and codes, the mask, the gather
    im = images.reshape(3, n)
    on, ov, oa, orr = out_n.reshape(n * 3), out_v.reshape(n), out_a.reshape(n), out_r.reshape(n)
    use_mask = mask.shape[0] > 0
    mk = mask.reshape(-1)
    use_map = transform.shape[1] > 0
    use_codes = codes.shape[1] > 0
    nan = np.float32(np.nan)
    masked = np.int32(-_MASKED)
    flat = np.empty(_BLOCK, np.int32)
    mag = np.empty(_BLOCK, np.float32)
    mapped_a, mapped_b, mapped_c = np.empty(_BLOCK, np.float32), np.empty(_BLOCK, np.float32), np.empty(
        _BLOCK, np.float32)
    for start in range(0, n, _BLOCK):
        size = min(_BLOCK, n - start)
        r0, r1, r2 = im[0, start:start + size], im[1, start:start + size], im[2, start:start + size]
        if use_map or use_codes:
            x, y, z = mapped_a[:size], mapped_b[:size], mapped_c[:size]
            if use_codes:
                _block_map_codes(codes, code_lo, code_scale, 0, start, size, r0, r1, r2, x)
                _block_map_codes(codes, code_lo, code_scale, 3, start, size, r0, r1, r2, y)
                _block_map_codes(codes, code_lo, code_scale, 6, start, size, r0, r1, r2, z)
            else:
                _block_map(transform, 0, start, size, r0, r1, r2, x)
                _block_map(transform, 3, start, size, r0, r1, r2, y)
                _block_map(transform, 6, start, size, r0, r1, r2, z)
            _block_codes(r0, r1, r2, x, y, z, albedo_free, lo, inv_step, bins, dark, saturation, flat[:size],
                         mag[:size])
        else:
            _block_codes(r0, r1, r2, r0, r1, r2, albedo_free, lo, inv_step, bins, dark, saturation, flat[:size],
                         mag[:size])
        if use_mask:
            for i in range(size):
                if not mk[start + i]:
                    flat[i] = masked
        for i in range(size):
            p = start + i
            f = flat[i]
            cell = index[f] if f >= 0 else np.int32(-1)
            if cell >= 0:
                on[3 * p] = cells[cell, 0]
                on[3 * p + 1] = cells[cell, 1]
                on[3 * p + 2] = cells[cell, 2]
                oa[p] = mag[i] * cells[cell, 3]
                ov[p] = True
                orr[p] = _OK
            else:
                on[3 * p] = nan
                on[3 * p + 1] = nan
                on[3 * p + 2] = nan
                oa[p] = nan
                ov[p] = False
                orr[p] = _IMPOSSIBLE if f >= 0 else -f


def lookup_numba(
    images: NDArray[np.float32],
    mask: NDArray[np.bool_],
    index: NDArray[np.int32],
    cells: NDArray[np.float32],
    lo: NDArray[np.float32],
    inv_step: NDArray[np.float32],
    bins: NDArray[np.int64],
    dark: NDArray[np.float32],
    saturation: NDArray[np.float32],
    albedo_free: bool,
    transform: NDArray[np.float32] | MapCodes | None = None,
) -> LookupResult:
    """The compiled lookup, one core (see the module docstring for the arguments)."""
    _, h, w = images.shape
    out_n = np.empty((h, w, 3), dtype=np.float32)
    out_v = np.empty((h, w), dtype=np.bool_)
    out_a = np.empty((h, w), dtype=np.float32)
    out_r = np.empty((h, w), dtype=np.uint8)
    codes = transform if isinstance(transform, MapCodes) else _NO_MAP_CODES
    maps = _NO_MAP if transform is None or isinstance(transform, MapCodes) else transform
    _lookup_kernel(
        np.ascontiguousarray(images, dtype=np.float32), np.ascontiguousarray(mask, dtype=np.bool_), index, cells,
        np.asarray(lo, dtype=np.float32), np.asarray(inv_step, dtype=np.float32), bins, dark, saturation,
        bool(albedo_free), np.ascontiguousarray(maps, dtype=np.float32), np.ascontiguousarray(codes.codes),
        codes.lo, codes.scale, out_n, out_v, out_a, out_r,
    )
    return out_n, out_v, out_a, out_r

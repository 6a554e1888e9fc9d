"""The lookup of a needle map: quantise each brightness triple, gather one table cell.

Two implementations with the same signature (STYLE.md rule 4): :func:`lookup_numpy`, the plain
reference, and :func:`lookup_numba`, the single-threaded compiled kernel that ``LookupTable.apply``
uses. ``tests/test_photometric_kernels.py`` checks that they agree on random input.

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

Arithmetic is float32 throughout, in the same order in both, so that both pick the same cell on a
boundary; a product by a reciprocal stands in for each division.
bins : (C,) int64 ndarray
    Cells per index coordinate.
dark, saturation : (3,) float32 ndarray
    A channel below ``dark`` is shadow, one at or above ``saturation`` is saturated.
albedo_free : bool
    Index by the triple itself (False) or by its normalised coordinates ``(a, b) / (a + b + c)`` (True).
transform : (H * W, 9) float32 ndarray, optional
    Per pixel, a row-major 3 × 3 map applied to the triple after the shadow and saturation checks and
    before indexing (the near-light maps of :mod:`binpick.photometric.nearlight`); None or (0, 9): none.

Returns
-------
normals : (H, W, 3) float32, NaN where not valid
valid : (H, W) bool
albedo : (H, W) float32, NaN where not valid
reason : (H, W) uint8, :class:`binpick.photometric.needle.Reason` codes
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from binpick.photometric.needle import Reason

__all__ = ["lookup_numba", "lookup_numpy"]

_OK, _MASKED, _SHADOW, _SATURATED, _IMPOSSIBLE = (
    int(Reason.OK), int(Reason.MASKED), int(Reason.SHADOW), int(Reason.SATURATED), int(Reason.IMPOSSIBLE),
)

_NO_MAP = np.zeros((0, 9), dtype=np.float32)
LookupResult = tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32], NDArray[np.uint8]]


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
    transform: NDArray[np.float32] | None = None,
) -> LookupResult:
    """The reference lookup in plain numpy (see the module docstring for the arguments)."""
    images = np.asarray(images, dtype=np.float32)
    lo, inv_step = np.asarray(lo, dtype=np.float32), np.asarray(inv_step, dtype=np.float32)
    _, h, w = images.shape
    reason = np.full((h, w), _OK, dtype=np.uint8)
    mapped = images
    if transform is not None and transform.shape[0]:
        t = np.asarray(transform, dtype=np.float32).reshape(h, w, 9)
        a, b, c = images
        # the kernel's order of operations, so that both round alike
        mapped = np.stack([(t[..., 3 * i] * a + t[..., 3 * i + 1] * b) + t[..., 3 * i + 2] * c for i in range(3)])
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


# error_model="numpy": no zero-division check per pixel (a lit triple's sum is positive)
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _lookup_kernel(
    images, mask, index, cells, lo, inv_step, bins, dark, saturation, albedo_free, transform,
    out_n, out_v, out_a, out_r,
):  # pragma: no cover - compiled; agreement with lookup_numpy is tested
    _, h, w = images.shape
    n = h * w
    # one flat loop over pixels and scalars hoisted out of it: the loop body is all the work
    im = images.reshape(3, n)
    on, ov, oa, orr = out_n.reshape(n, 3), out_v.reshape(n), out_a.reshape(n), out_r.reshape(n)
    use_mask = mask.shape[0] > 0
    mk = mask.reshape(-1)
    use_map = transform.shape[0] > 0
    zero = np.float32(0.0)
    nan = np.float32(np.nan)
    one = np.float32(1.0)
    three = bins.shape[0] == 3
    b0, b1 = bins[0], bins[1]
    b2 = bins[2] if three else 1
    l0, l1 = lo[0], lo[1]
    l2 = lo[2] if three else np.float32(0.0)
    s0, s1 = inv_step[0], inv_step[1]
    s2 = inv_step[2] if three else np.float32(0.0)
    d0, d1, d2 = dark[0], dark[1], dark[2]
    t0, t1, t2 = saturation[0], saturation[1], saturation[2]
    for p in range(n):
        a = im[0, p]
        b = im[1, p]
        c = im[2, p]
        r = _OK
        if use_mask and not mk[p]:
            r = _MASKED
        elif a >= t0 or b >= t1 or c >= t2:
            r = _SATURATED
        elif a < d0 or b < d1 or c < d2:
            r = _SHADOW
        else:
            if use_map:
                tp = transform[p]
                a, b, c = (
                    (tp[0] * a + tp[1] * b) + tp[2] * c,
                    (tp[3] * a + tp[4] * b) + tp[5] * c,
                    (tp[6] * a + tp[7] * b) + tp[8] * c,
                )
            if albedo_free:
                m = a + b + c
                if not m > zero:
                    m = zero
                inv = one / m
                x0 = (a * inv - l0) * s0
                x1 = (b * inv - l1) * s1
                x2 = np.float32(0.0)
            else:
                m = np.sqrt(a * a + b * b + c * c)
                x0 = (a - l0) * s0
                x1 = (b - l1) * s1
                x2 = (c - l2) * s2
            if not (m > zero) or x0 < 0 or x1 < 0 or x2 < 0 or x0 >= b0 or x1 >= b1 or x2 >= b2:
                r = _IMPOSSIBLE
            else:
                cell = index[(int(x0) * b1 + int(x1)) * b2 + int(x2)]
                if cell < 0:
                    r = _IMPOSSIBLE
                else:
                    on[p, 0] = cells[cell, 0]
                    on[p, 1] = cells[cell, 1]
                    on[p, 2] = cells[cell, 2]
                    oa[p] = m * cells[cell, 3]
                    ov[p] = True
                    orr[p] = _OK
                    continue
        on[p, 0] = nan
        on[p, 1] = nan
        on[p, 2] = nan
        oa[p] = nan
        ov[p] = False
        orr[p] = r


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
    transform: NDArray[np.float32] | None = None,
) -> LookupResult:
    """The compiled lookup, one core (see the module docstring for the arguments)."""
    _, h, w = images.shape
    out_n = np.empty((h, w, 3), dtype=np.float32)
    out_v = np.empty((h, w), dtype=np.bool_)
    out_a = np.empty((h, w), dtype=np.float32)
    out_r = np.empty((h, w), dtype=np.uint8)
    _lookup_kernel(
        np.ascontiguousarray(images, dtype=np.float32), np.ascontiguousarray(mask, dtype=np.bool_), index, cells,
        np.asarray(lo, dtype=np.float32), np.asarray(inv_step, dtype=np.float32), bins, dark, saturation,
        bool(albedo_free), _NO_MAP if transform is None else np.ascontiguousarray(transform, dtype=np.float32),
        out_n, out_v, out_a, out_r,
    )
    return out_n, out_v, out_a, out_r

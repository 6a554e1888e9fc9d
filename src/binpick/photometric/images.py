"""Checks and samplings of photometric images shared by the lookup table, the sphere calibration and least
squares: masks, per-image levels (noise, dark, saturation, exposure), and pixel and sub-pixel sample points."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from binpick._validate import check_shape
from binpick.errors import InputError

__all__ = [
    "as_mask",
    "bilinear",
    "check_not_black",
    "dark_level",
    "exposures",
    "is_integer",
    "laplacian_noise",
    "per_channel",
    "pixel_points",
    "saturation_level",
    "subpixel_points",
]


def laplacian_noise(images: NDArray[np.float32], mask: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per-channel noise σ from the residual of each pixel against its four neighbours' mean.

    For independent noise of σ the residual has σ·√(5/4); the median absolute deviation keeps edges
    and highlights from inflating it.
    """
    inner = ndimage.binary_erosion(mask, structure=ndimage.generate_binary_structure(2, 1))
    out = np.zeros(images.shape[0])
    if inner.sum() < 10:
        return out
    for k, im in enumerate(images.astype(np.float64)):
        nb = (np.roll(im, 1, 0) + np.roll(im, -1, 0) + np.roll(im, 1, 1) + np.roll(im, -1, 1)) / 4
        r = (im - nb)[inner]
        out[k] = 1.4826 * np.median(np.abs(r - np.median(r))) / np.sqrt(1.25)
    return out

def dark_level(
    imgs: NDArray[np.float32], mask: NDArray[np.bool_], noise: NDArray[np.float64]
) -> NDArray[np.float32]:
    """The calibration object's attached-shadow level plus a margin, per channel."""
    v = imgs[:, mask].astype(np.float64)
    p1, p99 = np.percentile(v, 1, axis=1), np.percentile(v, 99, axis=1)
    return (p1 + np.maximum(3 * noise, 0.02 * (p99 - p1))).astype(np.float32)

def per_channel(x: float | ArrayLike, name: str) -> NDArray[np.float32]:
    """``x`` as three float32 numbers, one per image (a single number is repeated)."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,) or np.isnan(a).any():
        msg = f"{name} must be a number or 3 numbers (one per image), got {x!r}"
        raise InputError(msg)
    return a.astype(np.float32)

def saturation_level(images: object, saturation: float | ArrayLike | None) -> NDArray[np.float32]:
    """The level at which each image saturates: ``saturation``, else its integer dtype's top (inf for floats)."""
    if saturation is not None:
        return per_channel(saturation, "saturation")
    first = images[0] if isinstance(images, (list, tuple)) else images
    dtype = np.asarray(first).dtype
    top = float(np.iinfo(dtype).max) if np.issubdtype(dtype, np.integer) else np.inf
    return np.full(3, top, dtype=np.float32)

def as_mask(mask: ArrayLike, shape: tuple[int, int], *, name: str) -> NDArray[np.bool_]:
    """``mask`` as a contiguous bool array of ``shape`` (non-zero numbers are True)."""
    m = np.asarray(mask)
    if m.ndim == 3 and m.shape[-1] in (3, 4):
        msg = f"{name} has shape {m.shape}; give one channel, e.g. {name}[..., 0] > 0"
        raise InputError(msg)
    check_shape(m, list(shape), name=name)
    if m.dtype != bool:
        if not (np.issubdtype(m.dtype, np.integer) or np.issubdtype(m.dtype, np.floating)):
            msg = f"{name} has dtype {m.dtype}; give a bool array"
            raise InputError(msg)
        m = m > 0
    return np.ascontiguousarray(m)

def check_not_black(imgs: NDArray[np.float32], mask: NDArray[np.bool_] | None) -> None:
    """Refuse an image with no light in it (inside ``mask`` when given), naming the image."""
    for k in range(imgs.shape[0]):
        top = float(imgs[k][mask].max()) if mask is not None and mask.any() else float(imgs[k].max())
        if top <= 0:
            where = " inside the mask" if mask is not None else ""
            msg = f"image {k} is all black{where}; check that light {k} was on and the exposure"
            raise InputError(msg)

def pixel_points(mask: NDArray[np.bool_]) -> NDArray[np.float64]:
    """``(N, 2)`` pixel centres ``(u, v)`` of the mask, in the order of ``image[mask]``."""
    v, u = np.nonzero(mask)
    return np.stack([u, v], 1).astype(np.float64)

def subpixel_points(mask: NDArray[np.bool_], s: int) -> NDArray[np.float64]:
    """``s × s`` points tiling each pixel whose 3×3 neighbourhood is in the mask, ``(N, 2)`` ``(u, v)``."""
    if s < 1 or int(s) != s:
        msg = f"supersample must be a positive integer, got {s}"
        raise InputError(msg)
    inner = ndimage.binary_erosion(mask, structure=np.ones((3, 3), bool))
    centres = pixel_points(inner)
    off = (np.arange(s) + 0.5) / s - 0.5
    ou, ov = np.meshgrid(off, off)
    return (centres[:, None, :] + np.stack([ou.ravel(), ov.ravel()], 1)[None]).reshape(-1, 2)

def bilinear(stack: NDArray, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sample a ``(C, H, W)`` stack at ``(N, 2)`` points ``(u, v)``; returns ``(N, C)``."""
    _, h, w = stack.shape
    u = np.clip(points[:, 0], 0, w - 1.000001)
    v = np.clip(points[:, 1], 0, h - 1.000001)
    u0, v0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = (u - u0)[:, None], (v - v0)[:, None]
    s = np.moveaxis(stack, 0, -1).astype(np.float64)
    return (
        s[v0, u0] * (1 - fu) * (1 - fv) + s[v0, u0 + 1] * fu * (1 - fv)
        + s[v0 + 1, u0] * (1 - fu) * fv + s[v0 + 1, u0 + 1] * fu * fv
    )

def exposures(exposure: float | ArrayLike | None) -> NDArray[np.float64] | None:
    """Three positive exposures (one per image) from ``exposure``, or None."""
    if exposure is None:
        return None
    e = np.asarray(exposure, dtype=np.float64)
    e = np.full(3, float(e)) if e.ndim == 0 else e
    if e.shape != (3,) or not (np.isfinite(e).all() and (e > 0).all()):
        msg = f"exposure must be a positive number or three (one per image), got {exposure!r}"
        raise InputError(msg)
    return e

def is_integer(images: object) -> bool:
    """True when the images are of an integer dtype (8- or 16-bit camera images)."""
    first = images[0] if isinstance(images, (list, tuple)) else images
    return bool(np.issubdtype(np.asarray(first).dtype, np.integer))

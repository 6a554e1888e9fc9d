"""Input conversion and checks, done once at the public boundary (STYLE.md rule 3)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError

__all__ = ["as_image", "as_image_stack", "as_unit_vectors", "check_shape", "image_as_read"]


def _to_float(a: np.ndarray, name: str) -> NDArray[np.float32]:
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        msg = f"{name} has dtype {a.dtype}; give integer or float pixel values"
        raise InputError(msg)
    out = a.astype(np.float32, copy=False)
    if np.issubdtype(a.dtype, np.floating) and not np.isfinite(out).all():
        bad = int((~np.isfinite(out)).sum())
        msg = f"{name} has {bad} non-finite pixels (NaN or inf); replace them (e.g. with 0) or mask them out"
        raise InputError(msg)
    return out


def as_image(image: ArrayLike, *, name: str = "image") -> NDArray[np.float32]:
    """Return a single image as a finite ``(H, W)`` float32 array.

    Parameters
    ----------
    image : (H, W) array_like of any integer or float dtype
        Pixel values, kept as they are (no rescaling).
    name : str
        Used in error messages.

    Raises
    ------
    InputError
        Wrong number of axes, a non-numeric dtype, or non-finite values.
    """
    return _to_float(_two_dimensional(image, name), name)


def image_as_read(image: ArrayLike, *, name: str = "image") -> NDArray:
    """:func:`as_image`'s checks, an 8- or 16-bit unsigned image returned as it is (every value exact in float32)
    and any other as :func:`as_image` returns it: for kernels that read either without a float copy."""
    a = _two_dimensional(image, name)
    if a.dtype in (np.uint8, np.uint16):
        return a
    return _to_float(a, name)


def _two_dimensional(image: ArrayLike, name: str) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 2:
        msg = f"{name} must be a (H, W) array, got shape {a.shape}"
        if a.ndim == 3 and a.shape[-1] in (3, 4):
            msg += "; convert colour to grey first (e.g. image[..., :3].mean(-1))"
        raise InputError(msg)
    if min(a.shape) < 2:
        msg = f"{name} has shape {a.shape}; need at least 2 x 2 pixels"
        raise InputError(msg)
    return a


def as_image_stack(
    images: ArrayLike | Sequence[ArrayLike], *, count: int | None = None, name: str = "images"
) -> NDArray[np.float32]:
    """Return a stack of same-size images as a finite ``(K, H, W)`` float32 array.

    Parameters
    ----------
    images : (K, H, W) array_like, or a sequence of K (H, W) arrays
        Any integer or float dtype; values are kept as they are.
    count : int, optional
        The number of images required (3 for photometric stereo).
    name : str
        Used in error messages.

    Raises
    ------
    InputError
        Wrong count, mismatched sizes, non-numeric dtype or non-finite values.
    """
    if isinstance(images, (list, tuple)):
        shapes = [np.shape(im) for im in images]
        if len(set(shapes)) > 1:
            msg = f"{name} have different shapes {shapes}; all images must be the same size"
            raise InputError(msg)
    a = np.asarray(images)
    if a.ndim != 3:
        msg = f"{name} must be a (K, H, W) stack, got shape {a.shape}"
        raise InputError(msg)
    if count is not None and a.shape[0] != count:
        msg = f"{name} must hold {count} images, got {a.shape[0]} (shape {a.shape})"
        raise InputError(msg)
    return _to_float(a, name)


def as_unit_vectors(v: ArrayLike, *, name: str = "vectors", count: int | None = None) -> NDArray[np.float64]:
    """Return ``(N, 3)`` float64 unit vectors; refuse zero-length or non-finite rows."""
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 3:
        msg = f"{name} must be (N, 3), got shape {a.shape}"
        raise InputError(msg)
    if count is not None and a.shape[0] != count:
        msg = f"{name} must hold {count} vectors, got {a.shape[0]}"
        raise InputError(msg)
    n = np.linalg.norm(a, axis=1)
    if not np.all(np.isfinite(n)) or np.any(n < 1e-12):
        msg = f"{name} has zero-length or non-finite rows; give non-zero directions"
        raise InputError(msg)
    return a / n[:, None]


def check_shape(a: np.ndarray, axes: Sequence[str | int], *, name: str) -> None:
    """Check ``a.shape`` against named axes, e.g. ``["H", "W", 3]``; names bind consistently.

    Raises
    ------
    InputError
        Naming the axes expected and the shape found.
    """
    want = "(" + ", ".join(str(x) for x in axes) + ")"
    if a.ndim != len(axes):
        msg = f"{name} must have shape {want}, got {a.shape}"
        raise InputError(msg)
    bound: dict[str, int] = {}
    for ax, n in zip(axes, a.shape, strict=True):
        if isinstance(ax, int):
            if n != ax:
                msg = f"{name} must have shape {want}, got {a.shape}"
                raise InputError(msg)
        elif bound.setdefault(ax, n) != n:
            msg = f"{name} must have shape {want} with equal {ax} axes, got {a.shape}"
            raise InputError(msg)

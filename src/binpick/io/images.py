"""Reading and writing the bundle's images: PNG (8- or 16-bit, lossless) and TIFF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from binpick.errors import BundleError

__all__ = ["read_image", "write_image"]


def write_image(path: Path, image: np.ndarray) -> None:
    """Write a uint8 or uint16 ``(H, W)`` image losslessly (PNG or TIFF by suffix)."""
    import imageio.v3 as iio

    if image.dtype not in (np.uint8, np.uint16) or image.ndim != 2:
        msg = f"{path.name}: bundle images are (H, W) uint8 or uint16, got {image.dtype} {image.shape}"
        raise BundleError(msg)
    iio.imwrite(path, image)


def read_image(path: Path) -> np.ndarray:
    """Read a grey image; colour images are averaged to grey, keeping the integer dtype."""
    import imageio.v3 as iio

    if not path.is_file():
        msg = f"image file {path} is missing; the bundle's scene.json lists it"
        raise BundleError(msg)
    try:
        a = iio.imread(path)
    except Exception as e:
        msg = f"cannot read image {path}: {e}; re-export it as PNG or TIFF"
        raise BundleError(msg) from e
    if a.ndim == 3:
        a = a[..., :3].mean(-1).round().astype(a.dtype)
    if a.ndim != 2:
        msg = f"image {path} has shape {a.shape}; expected a grey (H, W) image"
        raise BundleError(msg)
    return a

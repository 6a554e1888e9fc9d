"""A pick request's images: PNG or TIFF files (8 or 16 bit) or one ``.npz``, decoded and checked.

Every check runs before any pixel is decompressed: the image's size is read from its header and must be
its camera's, so a huge or truncated file is refused without allocating its pixels.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from binpick.io.scene import PHOTOMETRIC_ROLES, STEREO_ROLES
from binpick.service.errors import RequestError

__all__ = ["PICK_ROLES", "ImageSpec", "decode_image", "decode_npz", "field_role"]

PICK_ROLES = PHOTOMETRIC_ROLES + STEREO_ROLES
"""The five images of a pick, by role."""

_MODES_16 = ("I;16", "I;16L", "I;16B", "I;16N")
_FORMATS = ("PNG", "TIFF")


@dataclass(frozen=True)
class ImageSpec:
    """What the server's calibration expects of one role's image: its camera's size and the sensor's dtype."""

    role: str
    width: int
    height: int
    dtype: str

    def check(self, shape: tuple[int, ...], dtype: np.dtype | str, source: str) -> None:
        """Raise a 422 naming ``source`` when ``shape`` or ``dtype`` is not this spec's."""
        if tuple(shape) != (self.height, self.width):
            size = "x".join(str(s) for s in reversed(tuple(shape))) if len(shape) == 2 else f"shape {tuple(shape)}"
            msg = (
                f"{source} ({self.role}) is {size} but the server's {self.role} camera is "
                f"{self.width}x{self.height}; send the camera's full image"
            )
            raise RequestError(422, msg)
        if np.dtype(dtype) != np.dtype(self.dtype):
            msg = (
                f"{source} ({self.role}) is {np.dtype(dtype)} but the server's calibration was made with "
                f"{self.dtype} images; send the sensor's {np.dtype(self.dtype).itemsize * 8}-bit image as it is"
            )
            raise RequestError(422, msg)


def field_role(name: str) -> str | None:
    """The role a form field or npz key names: ``photometric_0`` or ``photometric/0`` -> ``photometric/0``."""
    key = name.strip().replace("-", "_").replace("/", "_")
    for role in PICK_ROLES:
        if key == role.replace("/", "_"):
            return role
    return None


def _known_fields() -> str:
    return ", ".join(r.replace("/", "_") for r in PICK_ROLES)


def decode_image(data: bytes, spec: ImageSpec, *, source: str) -> np.ndarray:
    """One PNG or TIFF file's bytes as a ``(H, W)`` uint8 or uint16 array.

    Parameters
    ----------
    data : bytes
        The file as uploaded.
    spec : ImageSpec
        The size and dtype the role must have (checked from the header, before decoding).
    source : str
        Names the upload in error messages (the form field).

    Raises
    ------
    RequestError
        415 not PNG or TIFF or an unsupported pixel format, 400 truncated or corrupt, 422 wrong size or
        bit depth.
    """
    from PIL import Image, UnidentifiedImageError

    if not data:
        msg = f"{source} is empty; send the {spec.role} image as PNG or TIFF"
        raise RequestError(400, msg)
    try:
        im = Image.open(io.BytesIO(data))
    except UnidentifiedImageError:
        msg = f"{source} is not a PNG or TIFF image; send the {spec.role} image as 8- or 16-bit grey PNG or TIFF"
        raise RequestError(415, msg) from None
    except Exception as e:  # PIL raises many types on a broken header
        msg = f"{source}: cannot read the image header ({type(e).__name__}: {e}); the file may be truncated"
        raise RequestError(400, msg) from None
    with im:
        if im.format not in _FORMATS:
            msg = f"{source} is {im.format}; send PNG or TIFF (lossless, 8 or 16 bit)"
            raise RequestError(415, msg)
        w, h = im.size
        if im.mode == "P":
            msg = f"{source} is a palette image; send the sensor's grey values (mode L or I;16)"
            raise RequestError(415, msg)
        dtype = np.uint8 if im.mode in ("L", "RGB", "RGBA") else np.uint16 if im.mode in _MODES_16 else None
        if dtype is None:
            msg = f"{source} has pixel mode {im.mode!r}; send an 8-bit (L) or 16-bit (I;16) grey image"
            raise RequestError(415, msg)
        spec.check((h, w), dtype, source)
        if getattr(im, "n_frames", 1) != 1:
            msg = f"{source} holds {im.n_frames} frames; send one image per field"
            raise RequestError(422, msg)
        try:
            im.load()
            a = np.asarray(im)
        except Exception as e:  # truncated or corrupt pixel data
            msg = f"{source}: the image data is truncated or corrupt ({type(e).__name__}); send the whole file"
            raise RequestError(400, msg) from None
    if a.ndim == 3:
        a = a[..., :3].mean(-1).round().astype(np.uint8)  # as io.images.read_image: colour averaged to grey
    a = a.astype(dtype, copy=False)
    spec.check(a.shape, a.dtype, source)
    return np.ascontiguousarray(a)


def decode_npz(data: bytes, specs: Mapping[str, ImageSpec], *, source: str = "the .npz") -> dict[str, np.ndarray]:
    """A ``.npz`` holding the five images by role (``photometric_0`` ... ``stereo_right``).

    Each member's header is read first (shape, dtype) and checked against ``specs``; its data is read
    only then, and must be exactly as long as the header says.

    Raises
    ------
    RequestError
        400 not a zip or a member is not an array or is truncated, 422 unknown, missing, mis-sized or
        mis-typed arrays.
    """
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, ValueError, OSError):
        msg = f"{source} is not a .npz (zip) file; write it with numpy.savez"
        raise RequestError(400, msg) from None
    out: dict[str, np.ndarray] = {}
    with zf:
        names = zf.namelist()
        if len(names) > 2 * len(PICK_ROLES):
            msg = f"{source} holds {len(names)} members; send the five images only ({_known_fields()})"
            raise RequestError(422, msg)
        for name in names:
            key = name[:-4] if name.endswith(".npy") else name
            role = field_role(key)
            if role is None:
                msg = f"{source} has an array {key!r}; the arrays are named {_known_fields()}"
                raise RequestError(422, msg)
            if role in out:
                msg = f"{source} holds {role} twice"
                raise RequestError(422, msg)
            out[role] = _read_member(zf, name, specs[role], f"{source}[{key}]")
    missing = [r for r in PICK_ROLES if r not in out]
    if missing:
        msg = f"{source} lacks {', '.join(r.replace('/', '_') for r in missing)}; send all five images"
        raise RequestError(422, msg)
    return out


def _read_member(zf: zipfile.ZipFile, name: str, spec: ImageSpec, source: str) -> np.ndarray:
    from numpy.lib import format as npy

    try:
        with zf.open(name) as f:
            version = npy.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = npy.read_array_header_1_0(f)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = npy.read_array_header_2_0(f)
            else:
                msg = f"{source}: unsupported .npy version {version}"
                raise RequestError(400, msg)
            if dtype.hasobject:
                msg = f"{source} holds Python objects; send a uint8 or uint16 array"
                raise RequestError(422, msg)
            if dtype.kind not in "ui":
                msg = f"{source} is {dtype}; send the sensor's uint8 or uint16 image"
                raise RequestError(422, msg)
            spec.check(tuple(shape), dtype.newbyteorder("="), source)
            want = int(np.prod(shape)) * dtype.itemsize
            raw = f.read(want + 1)
    except RequestError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as e:
        msg = f"{source} is not a valid .npy array ({type(e).__name__}: {e}); write it with numpy.savez"
        raise RequestError(400, msg) from None
    if len(raw) != want:
        msg = f"{source} holds {len(raw)} bytes of data where its header says {want}; the file is truncated"
        raise RequestError(400, msg)
    a = np.frombuffer(raw, dtype=dtype).reshape(shape, order="F" if fortran else "C")
    return np.ascontiguousarray(a.astype(dtype.newbyteorder("="), copy=False))

"""Read an object of the DiLiGenT photometric stereo benchmark into binpick's conventions.

DiLiGenT (Shi et al., CVPR 2016 / TPAMI 2019, doi:10.1109/TPAMI.2018.2799222) gives, per object
folder (``ballPNG``, ``catPNG``, ...): 96 RGB PNG images, ``light_directions.txt`` (unit vectors,
DiLiGenT's camera frame: x right, y up, z towards the camera), ``light_intensities.txt`` (r g b per
light), ``filenames.txt``, ``mask.png`` and ``Normal_gt.mat`` (key ``Normal_gt``, same frame as the
lights). binpick's camera frame is OpenCV's (x right, y down, z forward), so both lights and normals
are multiplied by (1, -1, -1): a normal facing the camera then has n_z < 0, as binpick expects.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError

__all__ = ["DILIGENT_TO_CAMERA", "DiligentObject", "load_diligent"]

DILIGENT_TO_CAMERA = np.array([1.0, -1.0, -1.0])
"""Multiply a DiLiGenT vector by this to get it in binpick's (OpenCV) camera frame."""


@dataclass(frozen=True)
class DiligentObject:
    """One DiLiGenT object under a few of its lights, in binpick's conventions.

    Attributes
    ----------
    name : str
        The folder name, e.g. ``'catPNG'``.
    images : (K, H, W) float32 ndarray
        Each image divided by its light's r g b intensity, then averaged over r g b.
    lights : (K, 3) float64 ndarray
        Unit directions towards the lights, camera frame (OpenCV).
    mask : (H, W) bool ndarray
    normals : (H, W, 3) float32 ndarray
        Ground-truth unit normals, camera frame, facing the camera; NaN outside ``mask``.
    indices : tuple of int
        Rows of the light files used (counted from 0).
    files : tuple of str
        The image files read.
    """

    name: str
    images: NDArray[np.float32]
    lights: NDArray[np.float64]
    mask: NDArray[np.bool_]
    normals: NDArray[np.float32]
    indices: tuple[int, ...]
    files: tuple[str, ...]


def load_diligent(folder: str | Path, *, indices: Sequence[int] = (47, 48, 95)) -> DiligentObject:
    """Read one DiLiGenT object folder.

    Parameters
    ----------
    folder : str or Path
        An object folder, e.g. ``.../diligent/catPNG``.
    indices : sequence of int
        Rows of ``light_directions.txt`` (from 0) to read; the default is the best-conditioned
        triple (images 048, 049 and 096).

    Returns
    -------
    DiligentObject

    Raises
    ------
    InputError
        The folder or one of its files is missing, or an index is out of range.
    """
    import imageio.v3 as iio
    import scipy.io

    d = Path(folder)
    if not d.is_dir():
        msg = f"DiLiGenT folder {d} does not exist; give an object folder such as .../diligent/catPNG"
        raise InputError(msg)
    need = ["light_directions.txt", "light_intensities.txt", "filenames.txt", "mask.png", "Normal_gt.mat"]
    if missing := [f for f in need if not (d / f).is_file()]:
        msg = f"DiLiGenT folder {d} lacks {', '.join(missing)}"
        raise InputError(msg)
    dirs = np.loadtxt(d / "light_directions.txt", ndmin=2)
    ints = np.loadtxt(d / "light_intensities.txt", ndmin=2)
    names = (d / "filenames.txt").read_text().split()
    idx = tuple(int(i) for i in indices)
    if bad := [i for i in idx if not 0 <= i < min(len(dirs), len(ints), len(names))]:
        msg = f"indices {bad} are out of range for {d} ({len(names)} images, counted from 0)"
        raise InputError(msg)
    files = tuple(names[i] for i in idx)
    if missing := [f for f in files if not (d / f).is_file()]:
        msg = f"DiLiGenT folder {d} lacks the images {', '.join(missing)} (indices {list(idx)})"
        raise InputError(msg)
    images = np.stack([
        (np.atleast_3d(iio.imread(d / f)).astype(np.float64)[..., :3] / ints[i]).mean(2)
        for i, f in zip(idx, files, strict=True)
    ]).astype(np.float32)
    m = iio.imread(d / "mask.png")
    mask = (m if m.ndim == 2 else m[..., 0]) > 0
    normals = scipy.io.loadmat(d / "Normal_gt.mat")["Normal_gt"].astype(np.float64) * DILIGENT_TO_CAMERA
    normals[~mask] = np.nan
    return DiligentObject(
        name=d.name, images=images, lights=dirs[list(idx)] * DILIGENT_TO_CAMERA, mask=mask,
        normals=normals.astype(np.float32), indices=idx, files=files,
    )

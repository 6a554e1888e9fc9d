"""Pictures of needle maps: the needle diagram (Ikeuchi et al. 1986, Fig. 3) and the normal-map picture.

Functions take arrays and return a matplotlib ``Figure``, saving it too when given a path. The
figures are built on ``matplotlib.figure.Figure`` directly, which renders with the Agg canvas, never
through pyplot: no window opens, and the caller's choice of backend is left alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from binpick._validate import check_shape
from binpick.errors import InputError

__all__ = ["needle_diagram", "normal_map_figure", "normal_map_rgb"]


def _normals_and_valid(normals: ArrayLike, valid: ArrayLike | None) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    n = np.asarray(normals, dtype=np.float64)
    check_shape(n, ["H", "W", 3], name="normals")
    v = np.isfinite(n).all(-1)
    if valid is not None:
        vv = np.asarray(valid, dtype=bool)
        check_shape(vv, list(n.shape[:2]), name="valid")
        v &= vv
    return n, v


def normal_map_rgb(normals: ArrayLike, valid: ArrayLike | None = None, *, background: int = 0) -> NDArray[np.uint8]:
    """The usual normal-map colours of camera-frame normals, ``(H, W, 3)`` uint8 RGB.

    Red is x right, green y up, blue z towards the viewer, each mapped from [-1, 1] to [0, 255].
    binpick's normals are in the OpenCV frame (y down, z forward), so green is ``-n_y`` and blue
    ``-n_z``: a surface facing the camera is blue-violet (128, 128, 255).

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Unit normals, camera frame; NaN where unknown.
    valid : (H, W) array_like of bool, optional
    background : int
        Grey level of pixels without a normal.
    """
    n, v = _normals_and_valid(normals, valid)
    shown = np.stack([n[..., 0], -n[..., 1], -n[..., 2]], -1)
    rgb = np.clip(np.round((np.nan_to_num(shown) + 1) * 127.5), 0, 255).astype(np.uint8)
    rgb[~v] = background
    return rgb


def normal_map_figure(
    normals: ArrayLike,
    valid: ArrayLike | None = None,
    *,
    title: str | None = None,
    path: str | Path | None = None,
    dpi: int = 100,
) -> Figure:
    """The normal-map picture (:func:`normal_map_rgb`) as a figure, one image pixel per figure pixel."""
    rgb = normal_map_rgb(normals, valid)
    h, w = rgb.shape[:2]
    fig = Figure(figsize=(w / dpi, h / dpi + (0.3 if title else 0)), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, h / (h + (0.3 * dpi if title else 0))))
    ax.imshow(rgb, interpolation="nearest")
    ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=9)
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig


def needle_diagram(
    normals: ArrayLike,
    valid: ArrayLike | None = None,
    *,
    step: int = 8,
    image: ArrayLike | None = None,
    length: float | None = None,
    title: str | None = None,
    path: str | Path | None = None,
    dpi: int = 100,
) -> Figure:
    """The needle diagram: a short needle at every ``step``-th pixel (Ikeuchi et al. 1986, Fig. 3).

    Each needle is the image of a stick standing on the surface along its normal: it starts at the
    pixel and runs along ``(n_x, n_y)`` in the image (x right, y down), so its length grows with
    the surface's slant, ``sin(slant) = |(n_x, n_y)|``, and it points down the steepest slope
    away from the viewer. A dot marks each needle's foot, so that a surface facing the camera
    squarely (a needle of no length) still shows.

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Unit normals, camera frame (OpenCV); NaN where unknown.
    valid : (H, W) array_like of bool, optional
    step : int
        Grid spacing of the needles, pixels.
    image : (H, W) array_like, optional
        Shown in grey underneath (e.g. one of the three images).
    length : float, optional
        Image length of a needle lying in the image plane, pixels (default ``0.9 * step``).
    title, path, dpi
        Figure title, a file to save to, resolution.
    """
    n, v = _normals_and_valid(normals, valid)
    h, w = v.shape
    if step < 1:
        msg = f"step must be a positive number of pixels, got {step}"
        raise InputError(msg)
    scale = 0.9 * step if length is None else float(length)
    rows, cols = np.mgrid[step // 2 : h : step, step // 2 : w : step]
    keep = v[rows, cols]
    r, c = rows[keep], cols[keep]
    nx, ny = n[r, c, 0], n[r, c, 1]
    segments = np.stack([np.stack([c, r], -1), np.stack([c + scale * nx, r + scale * ny], -1)], 1)
    size = max(w, h) / dpi
    fig = Figure(figsize=(size * w / max(w, h) * 1.5, size * h / max(w, h) * 1.5), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    if image is not None:
        im = np.asarray(image, dtype=np.float64)
        check_shape(im, [h, w], name="image")
        ax.imshow(im, cmap="gray", interpolation="nearest")
    ax.add_collection(LineCollection(segments, colors="tab:red" if image is not None else "black", linewidths=0.8))
    ax.plot(c, r, ".", markersize=1.5, color="tab:blue")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig

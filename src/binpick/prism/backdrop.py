"""The disparity of what lies behind everything in a stereo pair: a calibrated bin's floor, walls and rim.

Nothing in a bin lies behind its floor or walls, and their disparity follows from the bin's pose and the
two cameras. :func:`binpick.prism.match` takes it as ``background``: a scale's guide and the rounds'
warps are raised to the bin's disparity wherever they lie behind it, so the bin's walls — seen at a steep
slant, the hardest surfaces in a pile for square patches — are followed from the first round.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError
from binpick.geometry import Camera

__all__ = ["bin_disparity"]


def bin_disparity(left: Camera, right: Camera, bin_spec: Mapping) -> NDArray[np.float32]:
    """Disparity of the bin's floor, inner walls and rim at each pixel of the left camera.

    Parameters
    ----------
    left, right : Camera
        The stereo pair's cameras (world-to-camera poses in mm, world z up); ``left`` is the reference.
    bin_spec : mapping
        The bundle's ``meta['bin']``: ``size`` = inner ``(x, y, height)`` in mm of a box centred on the
        world origin with its floor at ``z = 0``, and ``wall`` = wall thickness, mm (the rim's width).

    Returns
    -------
    (H, W) float32 ndarray
        ``u_left - u_right`` of the first bin face each left pixel's ray meets, pixels (raw, distorted
        image coordinates, as :func:`binpick.prism.match` measures disparity); NaN where the ray misses
        the bin or the point falls outside the right image.

    Raises
    ------
    InputError
        ``bin_spec`` lacks ``size`` or ``wall``, or they are not positive.
    """
    try:
        lx, ly, height = (float(v) for v in bin_spec["size"])
        wall = float(bin_spec["wall"])
    except (KeyError, TypeError, ValueError) as exc:
        msg = f"bin_spec must give 'size' = (x, y, height) and 'wall' in mm, got {bin_spec!r}"
        raise InputError(msg) from exc
    if min(lx, ly, height) <= 0 or wall < 0:
        msg = f"the bin's size must be positive and its wall not negative, got size {bin_spec['size']}, wall {wall}"
        raise InputError(msg)
    ax, ay = lx / 2, ly / 2
    uv = left.pixel_grid()
    rays = left.pixel_rays(uv) @ left.pose.rotation  # world directions of the left pixels' rays
    c = left.center
    first = np.full(uv.shape[:2], np.inf)
    points = np.full((*uv.shape[:2], 3), np.nan)

    def on_floor(p: NDArray) -> NDArray[np.bool_]:
        return (np.abs(p[..., 0]) <= ax) & (np.abs(p[..., 1]) <= ay)

    def on_wall_x(p: NDArray) -> NDArray[np.bool_]:
        return (np.abs(p[..., 1]) <= ay) & (p[..., 2] >= 0) & (p[..., 2] <= height)

    def on_wall_y(p: NDArray) -> NDArray[np.bool_]:
        return (np.abs(p[..., 0]) <= ax) & (p[..., 2] >= 0) & (p[..., 2] <= height)

    def on_rim(p: NDArray) -> NDArray[np.bool_]:
        return (np.abs(p[..., 0]) <= ax + wall) & (np.abs(p[..., 1]) <= ay + wall) & ~on_floor(p)

    faces = [(2, 0.0, on_floor), (0, -ax, on_wall_x), (0, ax, on_wall_x), (1, -ay, on_wall_y), (1, ay, on_wall_y),
             (2, height, on_rim)]
    for axis, value, inside in faces:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (value - c[axis]) / rays[..., axis]
        p = c + t[..., None] * rays
        nearer = (t > 0) & (t < first) & inside(p)
        first = np.where(nearer, t, first)
        points[nearer] = p[nearer]
    ur = right.project(points)
    seen = (ur[..., 0] >= 0) & (ur[..., 0] <= right.width - 1) & (ur[..., 1] >= 0) & (ur[..., 1] <= right.height - 1)
    return np.where(seen, uv[..., 0] - ur[..., 0], np.nan).astype(np.float32)

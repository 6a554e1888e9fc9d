"""The disparity of what lies behind everything in a stereo pair: a calibrated bin's floor, walls and rim.

Nothing in a bin lies behind its floor or walls, and their disparity follows from the bin's pose and the
two cameras. :func:`binpick.prism.match` takes it as ``background``: a scale's guide and the rounds'
warps are raised to the bin's disparity wherever they lie behind it, so the bin's walls — seen at a steep
slant, the hardest surfaces in a pile for square patches — are followed from the first round.
"""

from __future__ import annotations

import json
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
    # The bin's disparity depends on the rig alone, which does not move between picks, and a ray cast
    # through every (undistorted) pixel takes a few tenths of a second: one per rig, read only.
    key = (json.dumps([left.to_dict(), right.to_dict()], sort_keys=True), (lx, ly, height, wall))
    if key not in _CACHE:
        if len(_CACHE) >= 4:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _bin_disparity(left, right, lx, ly, height, wall)
    return _CACHE[key]


_CACHE: dict[tuple, NDArray[np.float32]] = {}


def _bin_disparity(
    left: Camera, right: Camera, lx: float, ly: float, height: float, wall: float
) -> NDArray[np.float32]:
    ax, ay = lx / 2, ly / 2
    uv = left.pixel_grid()
    rays = left.pixel_rays(uv) @ left.pose.rotation  # world directions of the left pixels' rays
    c = left.center
    first = np.full(uv.shape[:2], np.inf)

    def coords(t: NDArray, axis: int) -> NDArray:
        return c[axis] + t * rays[..., axis]

    def on_floor(t: NDArray) -> NDArray[np.bool_]:
        return (np.abs(coords(t, 0)) <= ax) & (np.abs(coords(t, 1)) <= ay)

    def on_wall(t: NDArray, along: int, half: float) -> NDArray[np.bool_]:
        z = coords(t, 2)
        return (np.abs(coords(t, along)) <= half) & (z >= 0) & (z <= height)

    def on_rim(t: NDArray) -> NDArray[np.bool_]:
        x, y = np.abs(coords(t, 0)), np.abs(coords(t, 1))
        return (x <= ax + wall) & (y <= ay + wall) & ((x > ax) | (y > ay))

    faces = [
        (2, 0.0, on_floor), (0, -ax, lambda t: on_wall(t, 1, ay)), (0, ax, lambda t: on_wall(t, 1, ay)),
        (1, -ay, lambda t: on_wall(t, 0, ax)), (1, ay, lambda t: on_wall(t, 0, ax)), (2, height, on_rim),
    ]
    for axis, value, inside in faces:  # the nearest face each ray meets
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (value - c[axis]) / rays[..., axis]
        first = np.where((t > 0) & (t < first) & inside(t), t, first)
    hit = np.isfinite(first)
    points = np.where(hit[..., None], c + np.where(hit, first, 0)[..., None] * rays, np.nan)
    ur = right.project(points)
    seen = (ur[..., 0] >= 0) & (ur[..., 0] <= right.width - 1) & (ur[..., 1] >= 0) & (ur[..., 1] <= right.height - 1)
    out = np.where(seen, uv[..., 0] - ur[..., 0], np.nan).astype(np.float32)
    out.setflags(write=False)
    return out

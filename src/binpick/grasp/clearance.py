"""Finger clearance against an elevation map (Ikeuchi et al. 1986, sec. 3.3, Fig. 15).

Each finger sweeps a rectangular prism along the approach. Its bottom face, the fingertip, lies in the
gripper work plane ``a(x - x0) + b(y - y0) + c(z - z0) = 0`` through the grasp points, with
``(-a, -b, -c)`` the approach direction; the face is ``finger_thickness`` by ``finger_width`` and
starts ``clearance_margin`` beyond its grasp point, away from the part. An elevation point above the
plane inside a footprint means a collision. The finger clearance is the distance from the plane down
to the highest obstacle point in the footprints: positive when the configuration is collision-free,
and the best configuration is the one whose highest obstacle point is lowest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from binpick.errors import InputError
from binpick.grasp.configurations import Configurations
from binpick.grasp.gripper import Gripper
from binpick.prism.maps import ElevationMap

__all__ = [
    "FingerLattice",
    "fill_unknown",
    "finger_clearance",
    "finger_footprints",
    "hand_clearance",
    "highest_obstacle",
    "highest_obstacle_numpy",
    "palm_gaps",
    "palm_gaps_numba",
    "palm_gaps_numpy",
]

_MAX_LEVELS = 256


def fill_unknown(grid: ArrayLike) -> NDArray[np.float64]:
    """Replace unknown heights (NaN) by the highest known height nearby.

    Unknown cells are filled ring by ring from their known neighbours (a 3 x 3 maximum, repeated), so
    a hole in the map becomes an obstacle as tall as the tallest thing at its rim, never free space.

    Parameters
    ----------
    grid : (Ny, Nx) array_like
        World heights, mm; NaN (or inf) where unknown.

    Returns
    -------
    (Ny, Nx) float64 ndarray
        With every cell finite.

    Raises
    ------
    InputError
        No cell is known.

    Examples
    --------
    >>> fill_unknown([[0.0, np.nan, 5.0]]).tolist()
    [[0.0, 5.0, 5.0]]
    """
    g = np.array(grid, dtype=np.float64)
    if g.ndim != 2:
        msg = f"elevation grid must be (Ny, Nx), got shape {g.shape}"
        raise InputError(msg)
    unknown = ~np.isfinite(g)
    if unknown.all():
        msg = "the elevation map has no known height; check the stereo result (all NaN)"
        raise InputError(msg)
    if not unknown.any():
        return g
    g[unknown] = -np.inf
    while unknown.any():
        grown = ndimage.maximum_filter(g, size=3, mode="nearest")
        newly = unknown & np.isfinite(grown)
        g[newly] = grown[newly]
        unknown &= ~newly
    return g


@dataclass(frozen=True)
class FingerLattice:
    """Where the footprint of one finger is sampled, relative to its grasp point.

    Attributes
    ----------
    c : (Nc,) ndarray
        Offsets along the closing direction beyond the grasp point, mm (from ``clearance_margin`` to
        ``clearance_margin + finger_thickness``).
    w : (Nw,) ndarray
        Offsets along the width direction, mm (``-finger_width / 2`` to ``finger_width / 2``).
    """

    c: NDArray[np.float64]
    w: NDArray[np.float64]

    @classmethod
    def for_grid(cls, gripper: Gripper, step: float) -> FingerLattice:
        """Samples no more than ``step / sqrt(2)`` apart, so that every grid cell under a footprint
        of any orientation holds at least one sample."""
        spacing = step / np.sqrt(2)
        nc = int(np.ceil(gripper.finger_thickness / spacing)) + 1
        nw = int(np.ceil(gripper.finger_width / spacing)) + 1
        c = gripper.clearance_margin + np.linspace(0.0, gripper.finger_thickness, nc)
        w = np.linspace(-gripper.finger_width / 2, gripper.finger_width / 2, nw)
        return cls(c, w)


def _levels(approach: NDArray[np.float64], reach: float, step: float) -> NDArray[np.int64]:
    """Samples along each finger line: enough that the line's ground track crosses at most one cell
    between samples; 1 for a vertical approach."""
    horiz = np.linalg.norm(approach[:, :2], axis=1)
    k = np.ceil(2 * reach * horiz * np.sqrt(2) / step).astype(np.int64)
    return np.clip(k, 1, _MAX_LEVELS)


def highest_obstacle_numpy(
    heights: NDArray[np.float64],
    origin: NDArray[np.float64],
    step: float,
    position: NDArray[np.float64],
    approach: NDArray[np.float64],
    closing: NDArray[np.float64],
    opening: NDArray[np.float64],
    lattice_c: NDArray[np.float64],
    lattice_w: NDArray[np.float64],
    reach: float,
    levels: NDArray[np.int64],
) -> NDArray[np.float64]:
    """Highest obstacle point above the work plane in both footprints; plain numpy reference.

    Every lattice point q of a fingertip face starts a line ``q + t N`` with ``N = -approach``
    (towards the hand), ``t`` in ``[-reach, reach]`` cut into ``levels[m]`` equal pieces. Each piece
    looks up the height ``h`` of the grid cell under its centre; the solid below the elevation map
    fills the line where ``t <= (h - q_z) / N_z``, so the piece contributes the highest such ``t``
    within it. The result is the largest ``t`` over all pieces, lines and both fingers, clipped below
    at ``-reach``: the paper's largest value of ``a(x - x0) + b(y - y0) + c(z - z0)``.

    Parameters
    ----------
    heights : (Ny, Nx) float64 ndarray
        World heights, all finite (see :func:`fill_unknown`). Outside the grid the nearest edge cell
        is used.
    origin : (2,) ndarray
        World ``(x, y)`` of cell ``(0, 0)``, mm.
    step : float
        Cell size, mm.
    position, approach, closing : (M, 3) float64 ndarray
        World frame; ``approach`` must point downward (``approach[:, 2] < 0``).
    opening : (M,) float64 ndarray
        Contact distance, mm.
    lattice_c, lattice_w : (Nc,), (Nw,) float64 ndarray
        See :class:`FingerLattice`.
    reach : float
        mm; the result lies in ``[-reach, reach]``.
    levels : (M,) int64 ndarray
        Pieces per line.

    Returns
    -------
    (M,) float64 ndarray
        mm; the finger clearance is its negative.
    """
    m_total = len(opening)
    out = np.full(m_total, -reach)
    ny, nx = heights.shape
    for k in np.unique(levels):
        sel = np.flatnonzero(levels == k)
        for chunk in np.array_split(sel, max(1, len(sel) * len(lattice_c) * len(lattice_w) * int(k) // 2_000_000)):
            n = -approach[chunk]
            cl, op, pos = closing[chunk], opening[chunk], position[chunk]
            wd = np.cross(approach[chunk], cl)
            dt = 2 * reach / k
            t = reach - (np.arange(k) + 0.5) * dt  # (K,), top first
            best = np.full(len(chunk), -reach)
            for side in (-1.0, 1.0):
                cc = side * (op[:, None] / 2 + lattice_c[None, :])  # (m, Nc)
                q = (pos[:, None, None, :] + cc[:, :, None, None] * cl[:, None, None, :]
                     + lattice_w[None, None, :, None] * wd[:, None, None, :])  # (m, Nc, Nw, 3)
                xy = q[..., None, :2] + t[:, None] * n[:, None, None, None, :2]  # (m, Nc, Nw, K, 2)
                j = np.clip(np.rint((xy[..., 0] - origin[0]) / step), 0, nx - 1).astype(np.int64)
                i = np.clip(np.rint((xy[..., 1] - origin[1]) / step), 0, ny - 1).astype(np.int64)
                h = heights[i, j]
                tstar = (h - q[..., None, 2]) / n[:, None, None, None, 2]
                val = np.where(tstar >= t - dt / 2, np.minimum(tstar, t + dt / 2), -np.inf)
                best = np.maximum(best, val.reshape(len(chunk), -1).max(axis=1))
            out[chunk] = best
    return out


_BLOCK = 8  # cells per side of the coarse maximum grid that bounds where a line can meet the solid


def _block_max(heights: NDArray[np.float64]) -> NDArray[np.float64]:
    ny, nx = heights.shape
    by, bx = -(-ny // _BLOCK), -(-nx // _BLOCK)
    pad = np.full((by * _BLOCK, bx * _BLOCK), -np.inf)
    pad[:ny, :nx] = heights
    return pad.reshape(by, _BLOCK, bx, _BLOCK).max(axis=(1, 3))


@numba.njit(cache=True, nogil=True, parallel=True)
def _highest_numba(heights, coarse, origin, step, position, approach, closing, opening, lattice_c, lattice_w,
                   reach, levels):  # pragma: no cover - compiled
    m_total = opening.shape[0]
    ny, nx = heights.shape
    out = np.empty(m_total)
    c_hi = lattice_c[lattice_c.shape[0] - 1]
    w_hi = max(abs(lattice_w[0]), abs(lattice_w[lattice_w.shape[0] - 1]))
    for m in numba.prange(m_total):  # each configuration is its own walk: the cores share them
        ax, ay, az = approach[m, 0], approach[m, 1], approach[m, 2]
        cx, cy, cz = closing[m, 0], closing[m, 1], closing[m, 2]
        wx, wy, wz = ay * cz - az * cy, az * cx - ax * cz, ax * cy - ay * cx
        nxv, nyv, nzv = -ax, -ay, -az
        k = levels[m]
        dt = 2.0 * reach / k
        best = -reach
        # The highest cell any line of this configuration can pass over bounds where its walk starts.
        ext = opening[m] / 2.0 + c_hi
        rx = ext * abs(cx) + w_hi * abs(wx) + reach * abs(nxv) + step
        ry = ext * abs(cy) + w_hi * abs(wy) + reach * abs(nyv) + step
        j0 = min(max(int(np.floor((position[m, 0] - rx - origin[0]) / step)), 0), nx - 1) // _BLOCK
        j1 = min(max(int(np.ceil((position[m, 0] + rx - origin[0]) / step)), 0), nx - 1) // _BLOCK
        i0 = min(max(int(np.floor((position[m, 1] - ry - origin[1]) / step)), 0), ny - 1) // _BLOCK
        i1 = min(max(int(np.ceil((position[m, 1] + ry - origin[1]) / step)), 0), ny - 1) // _BLOCK
        hmax = -np.inf
        for bi in range(i0, i1 + 1):
            for bj in range(j0, j1 + 1):
                hmax = max(hmax, coarse[bi, bj])
        for side in (-1.0, 1.0):
            for ci in range(lattice_c.shape[0]):
                co = side * (opening[m] / 2.0 + lattice_c[ci])
                for wi in range(lattice_w.shape[0]):
                    wo = lattice_w[wi]
                    qx = position[m, 0] + co * cx + wo * wx
                    qy = position[m, 1] + co * cy + wo * wy
                    qz = position[m, 2] + co * cz + wo * wz
                    # Pieces wholly above the highest cell of the map cannot be solid: skip them.
                    s0 = int(np.floor((reach - (hmax - qz) / nzv) / dt))
                    for s in range(max(s0, 0), k):
                        t = reach - (s + 0.5) * dt
                        if t + dt / 2.0 <= best:
                            break
                        j = int(np.rint((qx + t * nxv - origin[0]) / step))
                        i = int(np.rint((qy + t * nyv - origin[1]) / step))
                        j = min(max(j, 0), nx - 1)
                        i = min(max(i, 0), ny - 1)
                        tstar = (heights[i, j] - qz) / nzv
                        if tstar >= t - dt / 2.0:
                            v = min(tstar, t + dt / 2.0)
                            if v > best:
                                best = v
                            break
        out[m] = best
    return out


def highest_obstacle(
    heights: NDArray[np.float64],
    origin: NDArray[np.float64],
    step: float,
    position: NDArray[np.float64],
    approach: NDArray[np.float64],
    closing: NDArray[np.float64],
    opening: NDArray[np.float64],
    lattice_c: NDArray[np.float64],
    lattice_w: NDArray[np.float64],
    reach: float,
    levels: NDArray[np.int64],
) -> NDArray[np.float64]:
    """Compiled (numba) :func:`highest_obstacle_numpy`, same arguments and result.

    Each line is walked from the top down, starting at the highest cell in the configuration's reach
    (looked up on a coarse grid of 8 x 8 cell maxima), and stops at its first solid piece or as soon
    as it cannot beat the highest point found so far.
    """
    h = np.ascontiguousarray(heights, dtype=np.float64)
    return _highest_numba(
        h, _block_max(h), np.asarray(origin, dtype=np.float64), float(step),
        np.ascontiguousarray(position, dtype=np.float64), np.ascontiguousarray(approach, dtype=np.float64),
        np.ascontiguousarray(closing, dtype=np.float64), np.ascontiguousarray(opening, dtype=np.float64),
        np.ascontiguousarray(lattice_c, dtype=np.float64), np.ascontiguousarray(lattice_w, dtype=np.float64),
        float(reach), np.ascontiguousarray(levels, dtype=np.int64),
    )


def _check_downward(configs: Configurations) -> None:
    if len(configs) and np.any(configs.approach[:, 2] >= -1e-6):
        bad = int(np.sum(configs.approach[:, 2] >= -1e-6))
        msg = (
            f"{bad} configurations approach horizontally or from below (approach z >= 0); the "
            "elevation map only describes what lies below a hand coming from above. Drop them first"
        )
        raise InputError(msg)


def finger_clearance(
    configs: Configurations,
    elevation: ElevationMap,
    gripper: Gripper,
    *,
    backend: str = "numba",
    filled: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Finger clearance of every configuration against an elevation map (sec. 3.3).

    Parameters
    ----------
    configs : Configurations
        M configurations in the world frame, approaching from above.
    elevation : ElevationMap
        World heights; NaN cells count as obstacles as tall as the highest known height next to them.
    gripper : Gripper
    backend : {'numba', 'numpy'}
        The compiled kernel or its plain numpy reference (same result).
    filled : (Ny, Nx) ndarray, optional
        ``fill_unknown(elevation.grid)``, when the caller has it already.

    Returns
    -------
    (M,) float64 ndarray
        Distance, mm, from the work plane down to the highest obstacle point in the two finger
        footprints, along the approach. Positive means collision-free; negative is how far the
        obstacle reaches above the fingertips. Clipped to ``[-finger_length, finger_length]``.

    Raises
    ------
    InputError
        A configuration does not approach from above, or the map is all unknown.
    """
    if backend not in ("numba", "numpy"):
        msg = f"backend must be 'numba' or 'numpy', got {backend!r}"
        raise InputError(msg)
    _check_downward(configs)
    if len(configs) == 0:
        return np.zeros(0)
    heights = fill_unknown(elevation.grid) if filled is None else filled
    lat = FingerLattice.for_grid(gripper, elevation.step)
    reach = gripper.finger_length
    levels = _levels(configs.approach, reach, elevation.step)
    fn = highest_obstacle if backend == "numba" else highest_obstacle_numpy
    hi = fn(heights, elevation.origin, elevation.step, configs.position, configs.approach, configs.closing,
            configs.opening, lat.c, lat.w, reach, levels)
    return -hi


def finger_footprints(configs: Configurations, gripper: Gripper) -> NDArray[np.float64]:
    """Corners of both fingertip faces in the work plane, world frame.

    Returns
    -------
    (M, 2, 4, 3) float64 ndarray
        For each configuration, finger 0 (on the first contact's side) and finger 1, four corners in
        order around the rectangle, mm.
    """
    wd = configs.width_direction
    c0 = gripper.clearance_margin
    c1 = c0 + gripper.finger_thickness
    hw = gripper.finger_width / 2
    out = np.empty((len(configs), 2, 4, 3))
    for f, side in enumerate((-1.0, 1.0)):
        for k, (c, w) in enumerate(((c0, -hw), (c1, -hw), (c1, hw), (c0, hw))):
            off = side * (configs.opening / 2 + c)
            out[:, f, k] = configs.position + off[:, None] * configs.closing + w * wd
    return out


def hand_clearance(
    configs: Configurations,
    heights: NDArray[np.float64],
    origin: NDArray[np.float64],
    step: float,
    gripper: Gripper,
    *,
    sweep: float = 100.0,
    palm_height: float = 20.0,
    samples: tuple[int, int, int] = (9, 3, 16),
) -> NDArray[np.float64]:
    """Smallest height gap between the hand above the fingers and the elevation map along its approach.

    The paper checks the fingers' footprints; a real hand also has a palm and comes in from afar. The
    palm is a box over both fingers (across the widest opening, a little wider than a finger), from
    ``finger_length`` above the work plane up ``palm_height``, swept back ``sweep`` mm along the
    approach: the path from where the motion starts. A tilted approach near a bin wall meets the wall
    with the palm long before the fingers do.

    The swept palm is sampled on a lattice, and each sample is checked against the highest cell within
    half the lattice's widest spacing of it (a max filter of the map), so that an edge of the
    palm between samples cannot pass through a wall's top unseen (a palm corner clipped the top of a bin
    wall at the start of an evaluation pick that the samples alone had passed).

    Parameters
    ----------
    configs : Configurations
        World frame, approaching from above.
    heights : (Ny, Nx) ndarray
        World heights, every cell finite (:func:`fill_unknown`).
    origin, step
        Of the height grid, mm.
    gripper : Gripper
    sweep : float
        Distance the hand travels along the approach before the fingertips reach the grasp, mm.
    palm_height : float
        Palm size along the approach, mm.
    samples : (int, int, int)
        Sample counts across the closing direction, across the width, and along the approach.

    Returns
    -------
    (M,) float64 ndarray
        mm; negative where some part of the swept hand lies below the elevation surface.
    """
    if len(configs) == 0:
        return np.zeros(0)
    nu, nv, nt = samples
    # the palm spans the fully opened jaws whatever the grasp's opening
    half_c = np.full((len(configs), 1), gripper.max_opening / 2 + gripper.finger_thickness)
    u = np.linspace(-1, 1, nu)[None, :] * half_c  # (M, nu)
    v = np.linspace(-1, 1, nv) * (gripper.finger_width / 2 + 2.0)
    t = np.linspace(gripper.finger_length, gripper.finger_length + palm_height + sweep, nt)
    spacing = max(np.ptp(u[0]) / max(nu - 1, 1), np.ptp(v) / max(nv - 1, 1), np.ptp(t) / max(nt - 1, 1))
    reach = int(np.ceil(0.5 * spacing / step - 0.5))  # cells beyond the sample's own that it stands for
    if reach > 0:
        heights = ndimage.maximum_filter(heights, size=2 * reach + 1, mode="nearest")
    frames = (configs.position, configs.closing, configs.width_direction, -configs.approach)
    return palm_gaps(*frames, u, v, t, heights, np.asarray(origin, dtype=np.float64), float(step))


def palm_gaps_numpy(
    position: NDArray[np.float64],
    closing: NDArray[np.float64],
    width: NDArray[np.float64],
    back: NDArray[np.float64],
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    t: NDArray[np.float64],
    heights: NDArray[np.float64],
    origin: NDArray[np.float64],
    step: float,
) -> NDArray[np.float64]:
    """Each configuration's smallest height of its palm samples over the height grid (nearest cell).

    Parameters
    ----------
    position, closing, width, back : (M, 3) ndarray
        Each configuration's grasp point and its closing, width and backwards (against the approach)
        directions.
    u : (M, nu) ndarray
        Sample offsets along the closing direction, per configuration, mm.
    v, t : (nv,) and (nt,) ndarray
        Sample offsets along the width and backwards, mm.
    heights : (Ny, Nx) ndarray
        World heights, every cell finite.
    origin, step
        Of the height grid, mm.

    Returns
    -------
    (M,) float64 ndarray
        The smallest ``z`` of a sample minus the height of the cell under it, mm.
    """
    ny, nx = heights.shape
    p = (position[:, None, None, None, :] + u[:, :, None, None, None] * closing[:, None, None, None, :]
         + v[None, None, :, None, None] * width[:, None, None, None, :]
         + t[None, None, None, :, None] * back[:, None, None, None, :])  # (M, nu, nv, nt, 3)
    j = np.clip(np.rint((p[..., 0] - origin[0]) / step), 0, nx - 1).astype(np.int64)
    i = np.clip(np.rint((p[..., 1] - origin[1]) / step), 0, ny - 1).astype(np.int64)
    gap = p[..., 2] - heights[i, j]
    return gap.reshape(len(position), -1).min(axis=1)


@numba.njit(cache=True, nogil=True)
def _palm_gaps(position, closing, width, back, u, v, t, heights, origin, step, out):  # pragma: no cover
    ny, nx = heights.shape
    for m in range(position.shape[0]):
        best = np.inf
        for a in range(u.shape[1]):
            for b in range(v.shape[0]):
                for c in range(t.shape[0]):
                    x = position[m, 0] + u[m, a] * closing[m, 0] + v[b] * width[m, 0] + t[c] * back[m, 0]
                    y = position[m, 1] + u[m, a] * closing[m, 1] + v[b] * width[m, 1] + t[c] * back[m, 1]
                    z = position[m, 2] + u[m, a] * closing[m, 2] + v[b] * width[m, 2] + t[c] * back[m, 2]
                    j = min(max(np.rint((x - origin[0]) / step), 0.0), nx - 1.0)
                    i = min(max(np.rint((y - origin[1]) / step), 0.0), ny - 1.0)
                    best = min(best, z - heights[int(i), int(j)])
        out[m] = best


def palm_gaps_numba(
    position: NDArray[np.float64],
    closing: NDArray[np.float64],
    width: NDArray[np.float64],
    back: NDArray[np.float64],
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    t: NDArray[np.float64],
    heights: NDArray[np.float64],
    origin: NDArray[np.float64],
    step: float,
) -> NDArray[np.float64]:
    """The compiled twin of :func:`palm_gaps_numpy` (same signature, same result)."""
    c = np.ascontiguousarray
    out = np.empty(len(position))
    arrays = (position, closing, width, back, u, v, t, heights, origin)
    _palm_gaps(*(c(a, dtype=np.float64) for a in arrays), float(step), out)
    return out


palm_gaps = palm_gaps_numba

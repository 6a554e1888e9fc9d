"""Attitude hypotheses settled by the stereo surface: a short point-to-plane ICP of the part's mesh on
the target region's measured points from each hypothesis, the best fit kept.

An EGI cannot tell a plate from its flip, or a block from its half turn, when both show the same
normals; the measured surface can, where the part's shape differs between them (the bracket's upright,
a hole, a hub on one face).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache

import cv2
import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from binpick.egi._fit_kernels import free_space
from binpick.egi.icp import icp, shift_to_surface
from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import axis_angle
from binpick.objects.distance_grid import distance_grid
from binpick.objects.model import PartModel

__all__ = ["SurfaceFit", "ambiguous_turns", "fit_surface", "hypotheses"]


@dataclass(frozen=True)
class SurfaceFit:
    """The best of the hypotheses after ICP.

    Attributes
    ----------
    rotation : (3, 3) ndarray
        Object-to-camera rotation.
    translation : (3,) ndarray
        Object-to-camera translation (the part's centre of mass in the camera frame), mm.
    cost : float
        Mean squared distance of the points from the part's surface (capped), mm², plus the free-space
        penalty.
    rms : float
        Root mean square point-to-plane distance of the inliers, mm.
    index : int
        Which hypothesis it started from.
    costs : tuple of float
        Every hypothesis's cost, in the order given (then those of the retry, if there was one).
    reason : str
        Empty, or why nothing was fitted (then the object is falsy).
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    cost: float
    rms: float
    index: int
    costs: tuple[float, ...] = field(default_factory=tuple)
    reason: str = ""

    def __bool__(self) -> bool:
        return not self.reason


@cache
def _samples(mesh_key: str, mesh: trimesh.Trimesh, n: int) -> tuple[NDArray, NDArray]:
    pts, faces = trimesh.sample.sample_surface_even(mesh, n, seed=np.random.default_rng(0))
    normals = np.asarray(mesh.face_normals)[faces]
    return np.asarray(pts), normals


def _model_samples(model: PartModel, n: int) -> tuple[NDArray, NDArray]:
    return _samples(model.mesh_hash, model.mesh, n)


def ambiguous_turns(model: PartModel) -> list[NDArray[np.float64]]:
    """Object-frame half turns about the part's principal axes of inertia, then about the axes of its own
    frame: the turns that keep an EGI nearly unchanged for plates and blocks (a flip, a half turn) but
    not, in general, the part. A part from CAD is drawn with its faces along its frame's axes, and an
    L's principal axes lean off them, and on rendered bracket piles a half turn about a frame axis is
    often the start near the truth."""
    _, vecs = np.linalg.eigh(model.mesh.moment_inertia)
    return [axis_angle(vecs[:, k], np.pi) for k in range(3)] + [axis_angle(np.eye(3)[k], np.pi) for k in range(3)]


def hypotheses(
    rotations: Sequence[NDArray[np.float64]], model: PartModel, viewer: ArrayLike, *, min_angle: float = 0.09
) -> list[NDArray[np.float64]]:
    """The EGI's best attitudes, each also half turned by :func:`ambiguous_turns` and rolled half a turn
    about the viewing direction; those within ``min_angle`` (modulo symmetry) of one listed dropped.

    Parameters
    ----------
    rotations : sequence of (3, 3) ndarray
        Object-to-camera rotations, best first.
    model : PartModel
    viewer : (3,) array_like
        Unit direction from the part towards the camera, camera frame.
    min_angle : float
        Radians.
    """
    v = np.asarray(viewer, dtype=np.float64)
    roll = axis_angle(v / np.linalg.norm(v), np.pi)
    turns = ambiguous_turns(model)
    out: list[NDArray[np.float64]] = []
    for r in rotations:
        for h in (r, roll @ r, *(r @ t for t in turns)):
            if not out or bool(np.all(model.symmetry.attitude_errors(h, np.stack(out)) > min_angle)):
                out.append(h)
    return out


def _visible(pc: NDArray, nrm_c: NDArray, view: NDArray, cell: float) -> NDArray:
    """The samples (camera frame, about the origin) a viewer along ``view`` sees: facing it and nearest to
    it in their ``cell``-sized patch of the view plane (a z-buffer)."""
    facing = nrm_c @ view > 0
    p = pc[facing]
    if len(p) == 0:
        return p
    e1 = np.cross(view, [1.0, 0, 0] if abs(view[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(view, e1)
    ij = np.floor(np.stack([p @ e1, p @ e2], 1) / cell).astype(np.int64)
    ij -= ij.min(axis=0)
    key = ij[:, 0] * (ij[:, 1].max() + 1) + ij[:, 1]
    height = p @ view
    top = np.full(key.max() + 1, -np.inf)
    np.maximum.at(top, key, height)
    return p[height >= top[key] - cell]


_MOVED = np.radians(10.0)  # a retry's best this far from the best before it is another attitude
_GRID = np.stack(np.meshgrid(*[np.array([-3.0, 0.0, 3.0])] * 3, indexing="ij"), -1).reshape(-1, 3)


@cache
def _cube_rotations() -> list[NDArray[np.float64]]:
    """The 24 rotations of the cube (signed permutation matrices of determinant 1), identity first."""
    import itertools

    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    out.sort(key=lambda m: -np.trace(m))
    return out


def _free_space(
    r: NDArray, ts: NDArray, pts: NDArray, nrm: NDArray, camera: Camera, depth: NDArray, margin: float,
    seen: NDArray | None = None, cos_max: float = 1.0, apart: NDArray | None = None,
) -> NDArray:
    """For the model turned by ``r`` and placed at each of the ``(K, 3)`` translations ``ts``: the share
    of its camera-facing surface (as the image sees it) that stands in front of the measured surface by
    more than ``margin`` (the camera would have seen it, and saw something further away). With the
    measured normals ``seen`` ((H, W, 3), NaN unknown), a sample whose pixel shows its normal (within the
    angle whose cosine is ``cos_max``) was seen whatever the depth says: stereo loses thin walls and
    edges that photometric stereo sees. On the ``apart`` pixels ((H, W) bool: a hole of the part's
    region) a sample is free space unless something stands in front of it."""
    intrinsics = np.array([camera.fx, camera.fy, camera.cx, camera.cy], dtype=np.float64)
    distortion = np.asarray(camera.distortion, dtype=np.float64)  # five coefficients, zeros for a pinhole
    normals = np.zeros((0, 0, 3)) if seen is None else seen
    holes = np.zeros((0, 0), dtype=bool) if apart is None else apart
    return free_space(np.ascontiguousarray(pts @ r.T), np.ascontiguousarray(nrm @ r.T),
                      np.ascontiguousarray(ts, dtype=np.float64), intrinsics, distortion, depth, margin, normals,
                      cos_max, holes)


def fit_surface(
    model: PartModel,
    rotations: Sequence[NDArray[np.float64]],
    points: NDArray[np.float64],
    *,
    camera: Camera | None = None,
    depth: NDArray[np.float64] | None = None,
    iterations: int = 20,
    n_samples: int = 4000,
    trim: float = 0.8,
    cap: float = 3.0,
    margin: float = 3.0,
    max_points: int = 800,
    n_best: int = 3,
    retry_cost: float | None = 1.4,
    seen: NDArray[np.float64] | None = None,
    seen_angle: float = 0.6,
    apart: NDArray[np.bool_] | None = None,
) -> SurfaceFit:
    """ICP of the part's mesh on measured surface points from each hypothesis; the best fit.

    Parameters
    ----------
    model : PartModel
    rotations : sequence of (3, 3) ndarray
        Object-to-camera hypotheses (e.g. :func:`hypotheses` of the EGI's best).
    points : (N, 3) ndarray
        The target region's measured surface points, camera frame, mm (stereo).
    camera, depth : Camera and (H, W) ndarray, optional
        The camera the points were seen by and the measured camera-frame depth of every pixel (NaN
        unknown): a fit that puts the part in front of what the camera saw is penalised.
    iterations : int
        ICP steps for each of the ``n_best`` hypotheses that fit best after four steps.
    n_samples : int
        Surface samples of the mesh for the free-space test and the starts' visible centres (distances
        to the surface come from the part's :func:`~binpick.objects.distance_grid.distance_grid`).
    trim : float
        Share of the nearest point pairs each step solves with.
    cap : float
        Distance (mm) at which a point's squared error stops growing in the cost.
    margin : float
        mm in front of the measured surface that counts as free space.
    max_points : int
        Observed points used at most (evenly thinned).
    n_best : int
        Hypotheses taken on after the first four steps (on rendered brackets the winner was always among
        the first three).
    retry_cost : float or None
        When the best cost exceeds this (mm²), the search is run again from the best fit turned by each of
        the cube's 24 rotations, in the object frame and in the camera frame: none of the hypotheses was
        near. Once more if that moved the best to another attitude (a second search from the turns of the
        same attitude would be the same search) and it still costs more. On rendered bracket piles right
        fits cost 0.68-2.42 mm², and fits that settle on a wrong attitude 1.31 mm² and more
        (docs/experiments/retry_cost.py).
    seen : (H, W, 3) ndarray, optional
        The camera's measured normals (photometric stereo; NaN unknown): a model sample in front of the
        measured ``depth`` is not counted as free space where its pixel shows the sample's normal within
        ``seen_angle`` (radians).
    apart : (H, W) bool ndarray, optional
        Pixels known not to show the part: the holes of its region, where the camera sees through the
        part (a bracket's bolt holes). A model sample that falls there is free space unless the measured
        surface stands more than ``margin`` in front of it. Stereo fills small holes, so without this a
        plate seen from below fits as well turned end for end, its holes where the region has none.

    Returns
    -------
    SurfaceFit
        Falsy when there are fewer than 20 points or no hypotheses.

    Raises
    ------
    InputError
        ``points`` not (N, 3).
    """
    obs = np.asarray(points, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != 3:
        msg = f"points must be (N, 3) camera-frame surface points, got shape {obs.shape}"
        raise InputError(msg)
    obs = obs[np.isfinite(obs).all(axis=1)]
    nan3 = np.full((3, 3), np.nan)
    if len(obs) < 20 or len(rotations) == 0:
        why = "fewer than 20 measured points on the target" if len(obs) < 20 else "no attitude hypotheses"
        return SurfaceFit(nan3, np.full(3, np.nan), np.inf, np.inf, -1, (), why)
    if len(obs) > max_points:
        obs = obs[:: int(np.ceil(len(obs) / max_points))]
    pts, nrm = _model_samples(model, n_samples)
    grid = distance_grid(model)
    if depth is not None:
        # the nearest surface seen within a pixel: a sample that projects onto the part's silhouette edge
        # is not free space in front of the floor
        near = cv2.erode(np.where(np.isfinite(depth), depth, np.inf), np.ones((3, 3), np.uint8),
                         borderType=cv2.BORDER_REPLICATE)
        depth = np.where(np.isfinite(near), near, np.nan)
    if seen is not None:
        seen = np.asarray(seen, dtype=np.float64)
        if depth is None or seen.shape != (*depth.shape, 3):
            msg = f"seen must be (H, W, 3) normals beside a depth of (H, W), got {seen.shape}"
            raise InputError(msg)
    if apart is not None:
        apart = np.asarray(apart, dtype=bool)
        if depth is None or apart.shape != depth.shape:
            msg = f"apart must be an (H, W) mask beside a depth of (H, W), got {apart.shape}"
            raise InputError(msg)
    cos_seen = float(np.cos(seen_angle))
    centre = np.median(obs, axis=0)
    view = -centre / np.linalg.norm(centre)
    cell = np.sqrt(model.mesh.area / n_samples) * 2
    def point_costs(rs: NDArray, ts: NDArray) -> NDArray:
        # the points' capped mean squared distance from the part at each of the (K, 3, 3), (K, 3) poses
        d, _ = grid.query(((obs[None] - ts[:, None]) @ rs).reshape(-1, 3))
        return np.mean(np.minimum(np.nan_to_num(np.abs(d), nan=cap), cap).reshape(len(ts), -1) ** 2, axis=1)

    def costs_of(r: NDArray, ts: NDArray) -> NDArray:
        # the whole cost of the part turned by r at each of the (K, 3) translations ts
        c = point_costs(np.broadcast_to(r, (len(ts), 3, 3)), ts)
        if camera is not None and depth is not None:
            c = c + cap**2 * _free_space(r, ts, pts, nrm, camera, depth, margin, seen, cos_seen, apart)
        return c

    def search(starts_r: Sequence[NDArray]) -> tuple[list[float], tuple]:
        # a few steps from every hypothesis, then the best few to the end
        rs = np.stack([np.asarray(r0, dtype=np.float64) for r0 in starts_r])
        ts = np.empty((len(rs), 3))
        for i, r0 in enumerate(rs):
            vis = _visible(pts @ r0.T, nrm @ r0.T, view, cell)
            ts[i] = centre - (np.median(vis, axis=0) if len(vis) else np.zeros(3))
        ts = shift_to_surface(obs, rs, ts, grid)
        rs, ts, _ = icp(obs, rs, ts, grid, iterations=min(4, iterations), trim=trim)
        # ranked by the points alone: four steps leave a right start a few mm off, which the free-space
        # term punishes more than a wrong start that fits
        costs = [float(c) for c in point_costs(rs, ts)]
        order = np.argsort(costs)[:n_best]
        rb, tb, _ = icp(obs, rs[order], ts[order], grid, iterations=iterations, trim=trim)
        # ICP on flat faces and smoothed heights stops a few mm off along them: the best of a grid of
        # shifts by the whole cost (free space included), then ICP again
        for j in range(len(order)):
            shifts = tb[j] + _GRID
            tb[j] = shifts[int(np.argmin(costs_of(rb[j], shifts)))]
        rb, tb, rms = icp(obs, rb, tb, grid, iterations=iterations, trim=trim)
        best = None
        for j, k in enumerate(order):
            c = float(costs_of(rb[j], tb[j][None])[0])
            costs[k] = c
            if best is None or c < best[2]:
                best = (rb[j], tb[j], c, float(rms[j]), int(k))
        return costs, best

    costs, best = search(rotations)
    for _ in range(2 if retry_cost is not None else 0):
        if best[2] <= retry_cost:
            break
        r_b = best[0]
        cube = _cube_rotations()
        more = [r_b @ g for g in cube[1:]] + [g @ r_b for g in cube[1:]]
        more_costs, again = search(more)
        costs = costs + more_costs
        if again[2] >= best[2]:
            break
        # a second search from the turns of the same attitude would be the same search
        moved = model.symmetry.attitude_error(again[0], best[0]) > _MOVED
        best = (*again[:4], len(rotations) + again[4])
        if not moved:
            break
    r, t, cost, rms, k = best
    return SurfaceFit(r, t, cost, rms, k, tuple(costs))

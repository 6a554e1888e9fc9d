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

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import minimum_filter
from scipy.spatial import cKDTree

from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import axis_angle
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
        Mean squared point distance (capped), mm², plus the free-space penalty.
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
def _samples(mesh_key: str, mesh: trimesh.Trimesh, n: int) -> tuple[NDArray, NDArray, cKDTree]:
    pts, faces = trimesh.sample.sample_surface_even(mesh, n, seed=np.random.default_rng(0))
    normals = np.asarray(mesh.face_normals)[faces]
    return np.asarray(pts), normals, cKDTree(pts)


def _model_samples(model: PartModel, n: int) -> tuple[NDArray, NDArray, cKDTree]:
    return _samples(model.mesh_hash, model.mesh, n)


def ambiguous_turns(model: PartModel) -> list[NDArray[np.float64]]:
    """Object-frame half turns about the part's principal axes of inertia: the turns that keep an EGI
    nearly unchanged for plates and blocks (a flip, a half turn) but not, in general, the part."""
    _, vecs = np.linalg.eigh(model.mesh.moment_inertia)
    return [axis_angle(vecs[:, k], np.pi) for k in range(3)]


def hypotheses(
    rotations: Sequence[NDArray[np.float64]], model: PartModel, viewer: ArrayLike, *, min_angle: float = 0.09
) -> list[NDArray[np.float64]]:
    """The EGI's best attitudes, each also half turned about the part's principal axes and rolled half a
    turn about the viewing direction; those within ``min_angle`` (modulo symmetry) of one listed dropped.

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
            if all(model.symmetry.attitude_error(h, o) > min_angle for o in out):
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


def _shift(obs: NDArray, r: NDArray, t: NDArray, pts: NDArray, tree: cKDTree, steps: int = 5,
           reach: float = 15.0) -> NDArray:
    """The translation moved by the median offset of the observed points from their nearest samples, a few
    times: point-to-point pairs pull along flat faces too, where point-to-plane pairs let the part slide."""
    for _ in range(steps):
        q = (obs - t) @ r
        d, j = tree.query(q, distance_upper_bound=reach)
        near = np.isfinite(d)
        if near.sum() < 20:
            break
        step = np.median((q[near] - pts[j[near]]) @ r.T, axis=0)
        t = t + step
        if np.linalg.norm(step) < 0.05:
            break
    return t


def _icp(
    obs: NDArray, r: NDArray, t: NDArray, pts: NDArray, nrm: NDArray, tree: cKDTree, iterations: int, trim: float,
    reach: float = 15.0,
) -> tuple[NDArray, NDArray, float]:
    """Point-to-plane ICP of the observed points ``obs`` (camera frame) on the model's samples; points
    further than ``reach`` mm from every sample are left out (and the tree's search stops there)."""
    rms = np.inf
    r_prev, t_prev = r, t
    for _ in range(iterations):
        q = (obs - t) @ r  # observed points in the object frame
        d, j = tree.query(q, distance_upper_bound=reach)
        near = np.isfinite(d)
        if near.sum() < 20:
            break
        keep = near & (d <= np.quantile(d[near], trim))
        qk, pk, nk = q[keep], pts[j[keep]], nrm[j[keep]]
        res = np.einsum("ij,ij->i", qk - pk, nk)
        err = float(np.sqrt(np.mean(res**2)))
        if err > rms:  # the last step made the fit worse (a plane sliding, a wrong match): undo it, stop
            r, t = r_prev, t_prev
            break
        rms = err
        jac = np.concatenate([np.cross(qk, nk), nk], axis=1)
        try:
            x = np.linalg.solve(jac.T @ jac + 1e-3 * len(res) * np.eye(6), -jac.T @ res)
        except np.linalg.LinAlgError:
            break
        rd = axis_angle(x[:3], np.linalg.norm(x[:3])) if np.linalg.norm(x[:3]) > 1e-12 else np.eye(3)
        # object-frame update q' = Rd q + v of the observed points: the part turns the other way
        r_prev, t_prev = r, t
        r_new = r @ rd.T
        t = t - r_new @ x[3:]
        r = r_new
        if np.linalg.norm(x[:3]) < 1e-4 and np.linalg.norm(x[3:]) < 1e-3:
            break
    return r, t, rms


def _project(camera: Camera, pc: NDArray) -> NDArray:
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = pc[:, :2] / pc[:, 2:3]
    xy = camera.distort(xy)
    return np.stack([camera.fx * xy[:, 0] + camera.cx, camera.fy * xy[:, 1] + camera.cy], axis=1)


def _free_space(
    r: NDArray, t: NDArray, pts: NDArray, nrm: NDArray, camera: Camera, depth: NDArray, margin: float,
    seen: NDArray | None = None, cos_max: float = 1.0,
) -> float:
    """Share of the placed model's camera-facing samples that stand in front of the measured surface by
    more than ``margin``: the camera would have seen them, and saw something further away. With the
    measured normals ``seen`` ((H, W, 3), NaN unknown), a sample whose pixel shows its normal (within the
    angle whose cosine is ``cos_max``) was seen whatever the depth says: stereo loses thin walls and
    edges that photometric stereo sees."""
    pc = pts @ r.T + t
    nc = nrm @ r.T
    facing = np.einsum("ij,ij->i", nc, pc) < 0
    pc, nc = pc[facing], nc[facing]
    if len(pc) == 0:
        return 1.0
    uv = np.rint(_project(camera, pc)).astype(np.int64)
    h, w = depth.shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    z = np.full(len(pc), np.nan)
    z[inside] = depth[uv[inside, 1], uv[inside, 0]]
    known = np.isfinite(z)
    if not known.any():
        return 0.0
    ahead = known & (pc[:, 2] < z - margin)
    if seen is not None and ahead.any():
        n_seen = seen[uv[ahead, 1], uv[ahead, 0]]
        ahead[ahead] = ~(np.einsum("ij,ij->i", n_seen, nc[ahead]) >= cos_max)
    return float(np.sum(ahead) / np.sum(known))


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
    n_best: int = 5,
    retry_cost: float | None = 1.0,
    seen: NDArray[np.float64] | None = None,
    seen_angle: float = 0.6,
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
        Surface samples of the mesh.
    trim : float
        Share of the nearest point pairs each step solves with.
    cap : float
        Distance (mm) at which a point's squared error stops growing in the cost.
    margin : float
        mm in front of the measured surface that counts as free space.
    max_points : int
        Observed points used at most (evenly thinned).
    n_best : int
        Hypotheses taken on after the first four steps.
    retry_cost : float or None
        When the best cost exceeds this (mm²; a right fit under 0.5 mm of noise costs about 0.3-0.5), the
        search is run again (twice at most) from the best fit turned by each of the cube's 24 rotations, in the
        object frame and in the camera frame: none of the hypotheses was near.
    seen : (H, W, 3) ndarray, optional
        The camera's measured normals (photometric stereo; NaN unknown): a model sample in front of the
        measured ``depth`` is not counted as free space where its pixel shows the sample's normal within
        ``seen_angle`` (radians).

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
    pts, nrm, tree = _model_samples(model, n_samples)
    if depth is not None:
        # the nearest surface seen within a pixel: a sample that projects onto the part's silhouette edge
        # is not free space in front of the floor
        near = minimum_filter(np.where(np.isfinite(depth), depth, np.inf), size=3)
        depth = np.where(np.isfinite(near), near, np.nan)
    if seen is not None:
        seen = np.asarray(seen, dtype=np.float64)
        if depth is None or seen.shape != (*depth.shape, 3):
            msg = f"seen must be (H, W, 3) normals beside a depth of (H, W), got {seen.shape}"
            raise InputError(msg)
    cos_seen = float(np.cos(seen_angle))
    centre = np.median(obs, axis=0)
    view = -centre / np.linalg.norm(centre)
    cell = np.sqrt(model.mesh.area / n_samples) * 2
    def cost_of(r: NDArray, t: NDArray, free: bool = True) -> float:
        d, _ = tree.query((obs - t) @ r, distance_upper_bound=cap)
        c = float(np.mean(np.minimum(d, cap) ** 2))
        if free and camera is not None and depth is not None:
            c += cap**2 * _free_space(r, t, pts, nrm, camera, depth, margin, seen, cos_seen)
        return c

    def search(starts_r: Sequence[NDArray]) -> tuple[list[float], tuple]:
        # a few steps from every hypothesis, then the best few to the end
        starts = []
        for r0 in starts_r:
            r0 = np.asarray(r0, dtype=np.float64)
            seen = _visible(pts @ r0.T, nrm @ r0.T, view, cell)
            t0 = centre - (np.median(seen, axis=0) if len(seen) else np.zeros(3))
            t0 = _shift(obs, r0, t0, pts, tree)
            r, t, _ = _icp(obs, r0, t0, pts, nrm, tree, min(4, iterations), trim)
            # ranked by the points alone: four steps leave a right start a few mm off, which the free-space
            # term punishes more than a wrong start that fits
            starts.append((r, t, cost_of(r, t, free=False)))
        costs = [c for *_, c in starts]
        best = None
        for k in np.argsort(costs)[:n_best]:
            r, t, rms = _icp(obs, starts[k][0], starts[k][1], pts, nrm, tree, iterations, trim)
            # ICP on flat faces and smoothed heights stops a few mm off along them: the best of a grid of
            # shifts by the whole cost (free space included), then ICP again
            shifts = [t + d for d in _GRID]
            t = shifts[int(np.argmin([cost_of(r, x) for x in shifts]))]
            r, t, rms = _icp(obs, r, t, pts, nrm, tree, iterations, trim)
            c = cost_of(r, t)
            costs[k] = c
            if best is None or c < best[2]:
                best = (r, t, c, rms, int(k))
        return costs, best

    costs, best = search(rotations)
    for _ in range(2 if retry_cost is not None else 0):
        if best[2] <= retry_cost:
            break
        r_b = best[0]
        cube = _cube_rotations()
        more = [r_b @ g for g in cube[1:]] + [g @ r_b for g in cube[1:]]
        more_costs, again = search(more)
        if again[2] < best[2]:
            best = (*again[:4], len(rotations) + again[4])
        costs = costs + more_costs
    r, t, cost, rms, k = best
    return SurfaceFit(r, t, cost, rms, k, tuple(costs))

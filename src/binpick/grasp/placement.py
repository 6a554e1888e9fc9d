"""Placing the part model in the world from the vision results (Ikeuchi et al. 1986, sec. 4).

The attitude (EGI matching) gives the rotation, the target region's centroid gives a line of sight,
and the elevation map (PRISM) gives how far along that line the part lies.
"""

from __future__ import annotations

import numpy as np
import trimesh
from numpy.typing import NDArray

from binpick.egi.attitude import Attitude
from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform
from binpick.objects.model import PartModel
from binpick.prism.maps import ElevationMap
from binpick.segment.regions import Region

__all__ = ["exclude_target", "explained", "locate", "model_heights", "part_surfaces"]


def _cell_centres(origin: NDArray, step: float, shape: tuple[int, int]) -> tuple[NDArray, NDArray]:
    ny, nx = shape
    return origin[0] + np.arange(nx) * step, origin[1] + np.arange(ny) * step


def part_surfaces(
    mesh: trimesh.Trimesh,
    origin: NDArray,
    step: float,
    shape: tuple[int, int],
    pose: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Top and bottom surface heights of a mesh over a grid.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        In the world frame, or in its own frame placed at ``pose``.
    origin, step, shape
        The grid: its first cell's centre (world x, y, mm), its spacing (mm), ``(Ny, Nx)``.
    pose : (4, 4) ndarray, optional
        The mesh's object-to-world pose. The rays are cast in the mesh's own frame, so that a part
        model's mesh is placed without a transformed copy (a copy builds its own ray-casting structure).

    Returns
    -------
    top, bottom : (Ny, Nx) float64 ndarray
        World z of the highest and lowest surface point above each cell centre, mm; NaN where the
        mesh is not over the cell.
    """
    origin = np.asarray(origin, dtype=np.float64)
    m = np.eye(4) if pose is None else np.asarray(pose, dtype=np.float64)
    rot, shift = m[:3, :3], m[:3, 3]
    xs, ys = _cell_centres(origin, step, shape)
    world = mesh.vertices @ rot.T + shift if pose is not None else mesh.vertices
    lo, hi = world.min(axis=0), world.max(axis=0)
    jj = np.flatnonzero((xs >= lo[0] - step) & (xs <= hi[0] + step))
    ii = np.flatnonzero((ys >= lo[1] - step) & (ys <= hi[1] + step))
    top = np.full(shape, np.nan)
    bottom = np.full(shape, np.nan)
    if len(ii) == 0 or len(jj) == 0:
        return top, bottom
    gi, gj = (a.ravel() for a in np.meshgrid(ii, jj, indexing="ij"))
    n = len(gi)
    above = np.column_stack([xs[gj], ys[gi], np.full(n, hi[2] + 1.0)])
    below = np.column_stack([xs[gj], ys[gi], np.full(n, lo[2] - 1.0)])
    for start, d, out in ((above, -1.0, top), (below, 1.0, bottom)):
        # world to object frame, row-wise: R^T (x - t)
        starts, ray = (start - shift) @ rot, np.array([0.0, 0.0, d]) @ rot
        locs, idx, _ = mesh.ray.intersects_location(starts, np.tile(ray, (n, 1)), multiple_hits=False)
        out[gi[idx], gj[idx]] = (locs @ rot.T + shift)[:, 2]
    return top, bottom


def exclude_target(
    heights: NDArray[np.float64],
    elevation: ElevationMap,
    model: PartModel,
    pose: RigidTransform,
    *,
    tol: float = 3.0,
) -> NDArray[np.float64]:
    """Heights with the target's own top surface replaced by its underside.

    An elevation map is a height field: everything below a measured surface counts as solid. For
    the target that is wrong where its shape is known: a finger may pass beside it and under its
    overhangs (the inner finger of a tilted grasp goes through the doughnut's hole and under the
    inner lip, Fig. 24). Cells whose height the placed model explains (within ``tol`` of its top
    surface) therefore take the height of the model's underside instead; what lies below the
    underside stays unknown and so solid. The part's own body is kept out of the fingers' way by the
    legal grasp configurations, not by this test.

    Parameters
    ----------
    heights : (Ny, Nx) ndarray
        Finite world heights on ``elevation``'s grid (:func:`binpick.grasp.fill_unknown`), mm.
    elevation : ElevationMap
        For the grid's origin and step.
    model : PartModel
    pose : RigidTransform
        The target's object-to-world pose.
    tol : float
        mm.

    Returns
    -------
    (Ny, Nx) float64 ndarray
    """
    top, bottom = part_surfaces(model.mesh, elevation.origin, elevation.step, heights.shape, pose=pose.matrix())
    own = np.isfinite(top) & np.isfinite(bottom) & (np.abs(heights - top) <= tol)
    out = np.array(heights, dtype=np.float64)
    out[own] = np.minimum(out[own], bottom[own])
    return out


def model_heights(model: PartModel, rotation: NDArray[np.float64], xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Height of the part's top surface above its centre, seen from above, at horizontal offsets.

    Parameters
    ----------
    model : PartModel
    rotation : (3, 3) ndarray
        Object-to-world rotation.
    xy : (N, 2) ndarray
        World ``(x, y)`` offsets from the part's centre, mm.

    Returns
    -------
    (N,) float64 ndarray
        ``z`` of the topmost surface point above each offset, relative to the centre, mm; NaN where
        the part is not under that offset.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    top = model.bounding_radius + 1.0
    # Rays in the object frame: the world's downward rays rotated back.
    origins_w = np.column_stack([xy, np.full(len(xy), top)])
    origins = origins_w @ rotation  # R^T x, row-wise
    down = np.array([0.0, 0.0, -1.0]) @ rotation
    out = np.full(len(xy), np.nan)
    if len(xy) == 0:
        return out
    locs, idx, _ = model.mesh.ray.intersects_location(origins, np.tile(down, (len(xy), 1)), multiple_hits=False)
    if len(idx):
        out[idx] = (locs @ rotation.T)[:, 2]
    return out


def _region_cells(region: Region, elevation: ElevationMap, camera: Camera) -> tuple[NDArray, NDArray]:
    """World points ``(x, y, z)`` of the elevation cells that the camera sees inside the region."""
    g = elevation.grid
    ii, jj = np.nonzero(np.isfinite(g))
    pts = np.column_stack([elevation.origin[0] + jj * elevation.step, elevation.origin[1] + ii * elevation.step,
                           g[ii, jj]])
    uv = camera.project(pts)
    ok = np.all(np.isfinite(uv), axis=1)
    safe = np.where(ok[:, None], uv, -1.0)  # points behind the camera fall outside the image, not into a cast
    u = np.rint(safe[:, 0]).astype(np.int64)
    v = np.rint(safe[:, 1]).astype(np.int64)
    h, w = region.mask.shape
    ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
    inside = np.zeros(len(pts), dtype=bool)
    inside[ok] = region.mask[v[ok], u[ok]]
    return pts[inside], inside


def locate(
    target: Region,
    attitude: Attitude,
    elevation: ElevationMap,
    model: PartModel,
    camera: Camera,
    *,
    iterations: int = 4,
    refine: bool = True,
    search: bool = True,
) -> RigidTransform:
    """The target's object-to-world pose from its region, attitude and the elevation map.

    The world rotation is ``camera.pose.rotation.T @ attitude.rotation`` (the attitude is
    object-to-camera). The part's centre lies on the line of sight through the region's centroid;
    its height is where the model, so rotated, best explains the elevation over the region: the
    median, over the elevation cells the camera sees inside the region, of the measured height minus
    the model's top-surface height above its centre at that cell. The centre moves along the line of
    sight as its height changes, so the two are found together in a few rounds.

    Parameters
    ----------
    target : Region
        The target region in ``camera``'s image.
    attitude : Attitude
    elevation : ElevationMap
    model : PartModel
    camera : Camera
        The camera the region and attitude refer to (the photometric one).
    iterations : int
        Rounds of the height / line-of-sight update.
    refine : bool
        Then fit the placed model to the elevation points over the region (robust least squares of the
        points' distances to its surface, over the centre and a small rotation): a partly hidden part's
        visible centroid is not the image of its centre, and the stereo points say where it is.
    search : bool
        When the part so placed explains less than 60 % of the region's points (the region holds a
        neighbour too), place it instead where it explains the most (a search over centres in the region).

    Returns
    -------
    RigidTransform
        Object-to-world, mm.

    Raises
    ------
    InputError
        The attitude is a failed one, the region's mask does not match the camera, or no elevation
        cell with a known height falls inside the region.

    Notes
    -----
    The paper takes the elevation at the pickup point. For a part of revolution such as the torus the
    centroid of its silhouette is the image of its centre, so the line of sight is exact; for other
    parts it is an approximation.
    """
    if not attitude:
        msg = f"cannot place the target: the attitude is a failed one ({attitude.reason})"
        raise InputError(msg)
    if target.mask.shape != (camera.height, camera.width):
        msg = f"region mask has shape {target.mask.shape} but the camera is {camera.height}x{camera.width}"
        raise InputError(msg)
    rot = camera.pose.rotation.T @ np.asarray(attitude.rotation, dtype=np.float64)
    left, _, right = np.linalg.svd(rot)
    rot = left @ right
    pts, _ = _region_cells(target, elevation, camera)
    if len(pts) == 0:
        msg = "no elevation cell with a known height lies inside the target region; check the stereo map covers it"
        raise InputError(msg)
    eye = camera.center
    ray = camera.pose.rotation.T @ camera.pixel_rays(np.asarray(target.centroid, dtype=np.float64))
    if abs(ray[2]) < 1e-9:
        msg = "the line of sight through the region centroid is horizontal; the height cannot place the part"
        raise InputError(msg)
    z_top = float(np.percentile(pts[:, 2], 95))
    extent = float(np.max((model.mesh.vertices @ rot.T)[:, 2]))
    zc = z_top - extent
    for _ in range(iterations):
        centre = eye + ray * (zc - eye[2]) / ray[2]
        rel = model_heights(model, rot, pts[:, :2] - centre[:2])
        ok = np.isfinite(rel)
        if ok.sum() < 3:
            break
        zc = float(np.median(pts[ok, 2] - rel[ok]))
    centre = eye + ray * (zc - eye[2]) / ray[2]
    if search:
        centre, pts = _best_explained(model, rot, centre, pts)
    if refine and len(pts) >= 12:
        rot, centre = fit_to_points(model, rot, centre, pts)
    return RigidTransform(rot, centre)


def explained(model: PartModel, rotation: NDArray[np.float64], centre: NDArray[np.float64],
              points: NDArray[np.float64], *, tol: float = 2.0) -> NDArray[np.bool_]:
    """Which measured points (world, mm) the placed part's top surface explains: within ``tol`` mm of its height."""
    rel = model_heights(model, rotation, points[:, :2] - np.asarray(centre)[:2])
    return np.isfinite(rel) & (np.abs(points[:, 2] - (centre[2] + rel)) <= tol)


def _best_explained(
    model: PartModel, rot: NDArray[np.float64], centre: NDArray[np.float64], pts: NDArray[np.float64], *,
    min_share: float = 0.6, tol: float = 2.0, max_points: int = 400,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The centre that explains most of the region's points, and the points near it.

    The centroid's line of sight places a part whose region is the part alone. A region that also holds
    a neighbour lying against it (two doughnuts flat side by side, one region) has its centroid between
    them, where the model explains little of what was measured and a grasp closes on air. Then the
    centres of a lattice over the region (a quarter of the part's radius apart) are tried, each at the
    height that best explains the points (as :func:`locate`), and the one that explains the most points
    is kept if it explains clearly more; the points it does not explain are left out of the fit.
    """
    rng = np.random.default_rng(0)
    sample = pts if len(pts) <= max_points else pts[rng.choice(len(pts), max_points, replace=False)]
    here = explained(model, rot, centre, sample, tol=tol)
    if here.mean() >= min_share:
        return centre, pts
    step = model.bounding_radius / 4
    lo, hi = sample[:, :2].min(axis=0), sample[:, :2].max(axis=0)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + step, step), np.arange(lo[1], hi[1] + step, step))
    cands = np.column_stack([gx.ravel(), gy.ravel()])
    # every candidate's offsets to every point in one ray cast: (C, P)
    rel = model_heights(model, rot, (sample[None, :, :2] - cands[:, None, :]).reshape(-1, 2)).reshape(len(cands), -1)
    resid = sample[None, :, 2] - rel
    ok = np.isfinite(rel)
    enough = ok.sum(axis=1) >= 12
    z = np.zeros(len(cands))
    z[enough] = np.nanmedian(np.where(ok, resid, np.nan)[enough], axis=1)
    n = np.where(enough, np.sum(ok & (np.abs(resid - z[:, None]) <= tol), axis=1), 0)
    k = int(np.argmax(n))
    best, best_n = centre, int(here.sum())
    if n[k] > best_n:
        best, best_n = np.array([cands[k, 0], cands[k, 1], z[k]]), int(n[k])
    if best is centre or best_n < 1.2 * here.sum():
        return centre, pts
    near = np.linalg.norm(pts[:, :2] - best[:2], axis=1) <= model.bounding_radius + tol
    return best, pts[near]


def fit_to_points(
    model: PartModel,
    rotation: NDArray[np.float64],
    centre: NDArray[np.float64],
    points: NDArray[np.float64],
    *,
    max_points: int = 600,
    scale: float = 1.5,
    max_tilt: float = np.radians(10.0),
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Refine a part's pose so that its surface passes through measured points (world mm).

    Minimises the soft-L1 loss (scale ``scale`` mm) of the points' signed distances to the surface over
    the centre and a rotation vector; a rotation further than ``max_tilt`` from the start is refused,
    since the points see only the top of the part and the EGI's attitude is the better guide there.
    """
    from scipy.optimize import least_squares

    from binpick.geometry.transforms import axis_angle
    from binpick.objects.distance import surface_distance

    pts = points
    if len(pts) > max_points:
        pts = pts[np.random.default_rng(0).choice(len(pts), max_points, replace=False)]
    # a part of revolution does not change when spun about its axis: fit only the two tilts across it
    axis = model.symmetry.axis
    if axis is not None:
        a = rotation @ axis
        e1 = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        tilt_basis = np.stack([e1, np.cross(a, e1)])
    else:
        tilt_basis = np.eye(3)

    def rot_of(w: NDArray[np.float64]) -> NDArray[np.float64]:
        v = w @ tilt_basis
        ang = float(np.linalg.norm(v))
        return rotation if ang < 1e-12 else axis_angle(v / ang, ang) @ rotation

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return surface_distance(model, (pts - (centre + x[:3])) @ rot_of(x[3:]))

    n = 3 + len(tilt_basis)
    sol = least_squares(residual, np.zeros(n), loss="soft_l1", f_scale=scale, x_scale=[5.0] * 3 + [0.05] * (n - 3))
    if not sol.success or np.linalg.norm(sol.x[3:]) > max_tilt or np.linalg.norm(sol.x[:3]) > model.bounding_radius:
        return rotation, centre
    return rot_of(sol.x[3:]), centre + sol.x[:3]

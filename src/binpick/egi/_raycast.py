"""Ray casting of part meshes (trimesh, embree where available): the prototypes' visible surfaces and the
synthetic normal maps that tests and the benchmark use while no renderer is wired in."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform
from binpick.objects.model import PartModel

__all__ = ["NormalImage", "first_hits", "orthographic_view", "render_normals", "shading_mesh"]

_SMOOTH: dict[str, trimesh.Trimesh] = {}


def shading_mesh(model: PartModel) -> trimesh.Trimesh:
    """The part's mesh with vertices split along sharp edges (> 30°), so that interpolated vertex normals
    are smooth on curved surfaces and exact on flat faces; cached by ``model.mesh_hash``."""
    key = model.mesh_hash
    if key not in _SMOOTH:
        _SMOOTH[key] = trimesh.graph.smooth_shade(model.mesh, angle=np.radians(30.0))
    return _SMOOTH[key]


def first_hits(
    mesh: trimesh.Trimesh, origins: NDArray[np.float64], directions: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """First intersections of rays with ``mesh`` and the interpolated (shading) normals there.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        With per-vertex normals (see :func:`shading_mesh`).
    origins, directions : (N, 3) ndarray
        Rays in the mesh's frame; directions need not be unit length.

    Returns
    -------
    ray : (M,) int ndarray
        Indices of the rays that hit.
    tri : (M,) int ndarray
        The triangle hit first by each.
    points : (M, 3) ndarray
        The hit points (mesh frame, mm).
    normals : (M, 3) ndarray
        Unit normals at the hits, turned to face the ray's origin.
    """
    loc, ray, tri = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
    ray, tri = np.asarray(ray, dtype=np.int64), np.asarray(tri, dtype=np.int64)
    if len(ray) == 0:
        return ray, tri, np.zeros((0, 3)), np.zeros((0, 3))
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[tri], loc)
    vn = mesh.vertex_normals[mesh.faces[tri]]
    n = np.einsum("mk,mkj->mj", bary, vn)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    back = np.einsum("ij,ij->i", n, directions[ray]) > 0
    n[back] *= -1
    return ray, tri, np.asarray(loc, dtype=np.float64), n


@dataclass(frozen=True)
class NormalImage:
    """A ray-cast image of parts seen by a camera.

    Attributes
    ----------
    normals : (H, W, 3) float32 ndarray
        Unit normals, camera frame, facing the camera (n_z < 0); NaN on the background.
    ids : (H, W) int32 ndarray
        Instance per pixel: 1..N in the order the parts were given, 0 on the background.
    depth : (H, W) float32 ndarray
        Camera-frame z of the surface (mm); NaN on the background.
    """

    normals: NDArray[np.float32]
    ids: NDArray[np.int32]
    depth: NDArray[np.float32]


def render_normals(parts: Sequence[tuple[PartModel, RigidTransform]], camera: Camera) -> NormalImage:
    """Ray-cast parts placed in the camera frame (camera at the origin, OpenCV axes).

    Parameters
    ----------
    parts : sequence of (PartModel, RigidTransform)
        Each part with its object-to-camera pose (mm).
    camera : Camera
        Intrinsics and distortion are used; the camera's world pose is not.

    Returns
    -------
    NormalImage
    """
    if len(parts) == 0:
        msg = "render_normals needs at least one (model, pose) pair"
        raise InputError(msg)
    verts, faces, normals, owner = [], [], [], []
    offset = 0
    for k, (model, pose) in enumerate(parts):
        m = shading_mesh(model)
        verts.append(pose.apply(m.vertices))
        normals.append(pose.apply_vectors(m.vertex_normals))
        faces.append(m.faces + offset)
        owner.append(np.full(len(m.faces), k + 1, dtype=np.int32))
        offset += len(m.vertices)
    scene = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
    scene.vertex_normals = np.concatenate(normals)
    h, w = camera.height, camera.width
    rays = camera.pixel_rays(camera.pixel_grid()).reshape(-1, 3)
    dirs = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    ray, tri, pts, n = first_hits(scene, np.zeros_like(dirs), dirs)
    out_n = np.full((h * w, 3), np.nan, dtype=np.float32)
    out_id = np.zeros(h * w, dtype=np.int32)
    out_d = np.full(h * w, np.nan, dtype=np.float32)
    out_n[ray], out_id[ray], out_d[ray] = n, np.concatenate(owner)[tri], pts[:, 2]
    return NormalImage(out_n.reshape(h, w, 3), out_id.reshape(h, w), out_d.reshape(h, w))


def orthographic_view(
    model: PartModel, view: ArrayLike, *, n_rays: int = 128
) -> tuple[NDArray[np.float64], float]:
    """Normals of the part's surface visible from direction ``view`` under parallel projection.

    Parameters
    ----------
    model : PartModel
    view : (3,) array_like
        Direction from the part towards the viewer, object frame.
    n_rays : int
        Rays across the part's bounding diameter (the grid is ``n_rays × n_rays``).

    Returns
    -------
    normals : (M, 3) ndarray
        Unit normals (object frame) of the first hits, facing the viewer; self-occlusion included.
    pixel_area : float
        Cross-section (mm²) each ray stands for.
    """
    d = np.asarray(view, dtype=np.float64)
    d = d / np.linalg.norm(d)
    helper = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    radius = model.bounding_radius * 1.01
    s = (np.arange(n_rays) + 0.5) / n_rays * 2 - 1
    a, b = np.meshgrid(s * radius, s * radius, indexing="ij")
    keep = a**2 + b**2 <= radius**2
    origins = (a[keep, None] * e1 + b[keep, None] * e2) + 2 * radius * d
    dirs = np.broadcast_to(-d, origins.shape).copy()
    _, _, _, n = first_hits(shading_mesh(model), origins, dirs)
    return n, float((2 * radius / n_rays) ** 2)

"""The pile as world-frame geometry: one triangle soup for ground-truth ray casting and the same meshes
as Mitsuba surfaces, so the truth and the images describe identical geometry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from binpick.geometry.camera import Camera
from binpick.sim.mjcf import Bin

__all__ = ["RayHits", "WorldGeometry", "bin_meshes"]

BIN_ALBEDO = 0.12  # a dark bin, as industrial totes often are; a light one floods parts with reflected light


def bin_meshes(b: Bin) -> list[trimesh.Trimesh]:
    """Floor (top face at z = 0) and four walls, world mm."""
    lx, ly, h = b.size
    t = b.wall
    boxes = [
        ((0, 0, -t / 2), (lx + 2 * t, ly + 2 * t, t)),
        ((lx / 2 + t / 2, 0, h / 2), (t, ly + 2 * t, h)),
        ((-lx / 2 - t / 2, 0, h / 2), (t, ly + 2 * t, h)),
        ((0, ly / 2 + t / 2, h / 2), (lx, t, h)),
        ((0, -ly / 2 - t / 2, h / 2), (lx, t, h)),
    ]
    out = []
    for c, e in boxes:
        m = trimesh.creation.box(extents=e)
        m.apply_translation(c)
        out.append(m)
    return out


@dataclass(frozen=True)
class RayHits:
    """First hits of rays.

    Attributes
    ----------
    hit : (N,) bool
    point : (N, 3) world mm (NaN where no hit)
    distance : (N,) mm along the ray (inf where no hit)
    normal : (N, 3) unit world normals of the shading surface, facing the ray's origin
    instance : (N,) int32: 0 bin or nothing, k + 1 for part k, -1 for no hit
    """

    hit: np.ndarray
    point: np.ndarray
    distance: np.ndarray
    normal: np.ndarray
    instance: np.ndarray


class WorldGeometry:
    """All surfaces of a scene in the world frame, with per-face instance ids and shading normals.

    Parameters
    ----------
    meshes : list of (trimesh.Trimesh, int, bool)
        World-frame meshes, their instance id (0 for the bin, k + 1 for part k) and whether they
        are shaded smooth (vertex normals interpolated) or flat.
    """

    def __init__(self, meshes: list[tuple[trimesh.Trimesh, int, bool]]) -> None:
        verts, faces, inst, smooth, vnorm = [], [], [], [], []
        off = 0
        for m, iid, sm in meshes:
            verts.append(np.asarray(m.vertices))
            faces.append(np.asarray(m.faces) + off)
            vnorm.append(np.asarray(m.vertex_normals))
            inst.append(np.full(len(m.faces), iid, dtype=np.int32))
            smooth.append(np.full(len(m.faces), sm))
            off += len(m.vertices)
        self.mesh = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
        self.vertex_normals = np.concatenate(vnorm)
        self.face_instance = np.concatenate(inst)
        self.face_smooth = np.concatenate(smooth)
        self.face_normals = np.asarray(self.mesh.face_normals)
        self._ray = self.mesh.ray

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """First hit of each ray (``(N, 3)`` world origins and unit directions)."""
        n = len(origins)
        tri = self._ray.intersects_first(origins, directions)
        hit = tri >= 0
        point = np.full((n, 3), np.nan)
        normal = np.full((n, 3), np.nan)
        dist = np.full(n, np.inf)
        inst = np.full(n, -1, dtype=np.int32)
        if hit.any():
            t = tri[hit]
            o, d = origins[hit], directions[hit]
            tris = self.mesh.triangles[t]
            # exact ray-plane distance of the hit triangle (embree returns only the triangle index here)
            fn = self.face_normals[t]
            s = np.einsum("ij,ij->i", tris[:, 0] - o, fn) / np.einsum("ij,ij->i", d, fn)
            p = o + s[:, None] * d
            nrm = fn.copy()
            sm = self.face_smooth[t]
            if sm.any():
                bary = trimesh.triangles.points_to_barycentric(tris[sm], p[sm])
                vn = self.vertex_normals[self.mesh.faces[t[sm]]]
                ns = np.einsum("ij,ijk->ik", bary, vn)
                nrm[sm] = ns / np.linalg.norm(ns, axis=1, keepdims=True)
            flip = np.einsum("ij,ij->i", nrm, d) > 0
            nrm[flip] *= -1
            point[hit], normal[hit], dist[hit], inst[hit] = p, nrm, s, self.face_instance[t]
        return RayHits(hit, point, dist, normal, inst)

    def occluded(
        self, points: np.ndarray, directions: np.ndarray, *, normals: np.ndarray, eps: float = 0.05
    ) -> np.ndarray:
        """Whether anything lies between each point and infinity along ``directions`` (a shadow ray)."""
        o = points + eps * normals + 1e-3 * directions
        return self._ray.intersects_any(o, directions)

    def camera_view(self, camera: Camera) -> dict[str, np.ndarray]:
        """Ground truth seen through ``camera``: z-depth (mm), world points, camera-frame normals
        facing the camera, and instance ids, each ``(H, W, ...)``; NaN / -1 where nothing is hit."""
        uv = camera.pixel_grid().reshape(-1, 2)
        rays_c = camera.pixel_rays(uv)
        inv = camera.pose.inverse()
        d = inv.apply_vectors(rays_c / np.linalg.norm(rays_c, axis=1, keepdims=True))
        o = np.broadcast_to(camera.center, d.shape).copy()
        h = self.cast(o, d)
        shape = (camera.height, camera.width)
        pc = camera.world_to_camera(h.point)
        n_cam = h.normal @ camera.pose.rotation.T
        return {
            "depth": pc[:, 2].reshape(shape).astype(np.float32),
            "points": h.point.reshape(*shape, 3).astype(np.float32),
            "normals": n_cam.reshape(*shape, 3).astype(np.float32),
            "instances": h.instance.reshape(shape),
            "_world_normals": h.normal.reshape(*shape, 3),
        }

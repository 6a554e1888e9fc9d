"""Self-intersections of a triangle mesh: pairs of triangles whose interiors cross."""

from __future__ import annotations

import numpy as np
import trimesh
from numpy.typing import NDArray

__all__ = ["segments_cross_triangles", "self_intersections"]


def segments_cross_triangles(
    a: NDArray[np.float64], b: NDArray[np.float64], tri: NDArray[np.float64], *, eps: float = 1e-9
) -> NDArray[np.bool_]:
    """Whether each segment ``a[i] b[i]`` crosses the interior of triangle ``tri[i]`` (Möller–Trumbore).

    Parameters
    ----------
    a, b : (N, 3) ndarray
        Segment ends.
    tri : (N, 3, 3) ndarray
        Triangles' corners.
    eps : float
        Relative margin: touching at an edge, a corner or a segment's end does not count.

    Returns
    -------
    (N,) bool ndarray
    """
    d = b - a
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    scale = np.linalg.norm(d, axis=1) * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)  # segment parallel to the plane: no crossing
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = a - tri[:, 0]
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    return ok & (u > eps) & (v > eps) & (u + v < 1 - eps) & (t > eps) & (t < 1 - eps)


def self_intersections(mesh: trimesh.Trimesh, *, max_pairs: int = 2_000_000) -> NDArray[np.int64]:
    """Pairs of triangles that cross each other, ``(K, 2)`` face indices.

    Candidate pairs are those whose bounding boxes overlap (trimesh's R-tree) and that share no vertex;
    a pair crosses when an edge of one passes through the interior of the other. Coplanar overlaps are
    not detected.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    max_pairs : int
        Candidate pairs tested at most (the first ones); a bound on time for huge meshes.

    Returns
    -------
    (K, 2) int ndarray
    """
    tris = np.asarray(mesh.triangles, dtype=np.float64)
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    pad = 1e-9 * float(mesh.scale)
    tree = mesh.triangles_tree
    ids, counts = tree.intersection_v(lo - pad, hi + pad)
    first = np.repeat(np.arange(len(tris)), np.asarray(counts, dtype=np.int64))
    pairs = np.stack([first, np.asarray(ids, dtype=np.int64)], axis=1)
    pairs = pairs[pairs[:, 0] < pairs[:, 1]][:max_pairs]
    faces = np.asarray(mesh.faces)
    fa, fb = faces[pairs[:, 0]], faces[pairs[:, 1]]
    shared = (fa[:, :, None] == fb[:, None, :]).any(axis=(1, 2))
    pairs = pairs[~shared]
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    hit = np.zeros(len(pairs), dtype=bool)
    for i, j in ((0, 1), (1, 0)):
        ta, tb = tris[pairs[:, i]], tris[pairs[:, j]]
        for k in range(3):
            hit |= segments_cross_triangles(ta[:, k], ta[:, (k + 1) % 3], tb)
    return pairs[hit]

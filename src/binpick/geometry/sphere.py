"""The geodesic sphere: a subdivided icosahedron whose triangular faces are the cells of the discrete
Gaussian sphere on which orientation histograms (EGIs) are accumulated (Ikeuchi 1983; Horn 1984)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from binpick.errors import InputError

__all__ = ["GeodesicSphere"]


def _icosahedron() -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    p = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, p, 0],
            [1, p, 0],
            [-1, -p, 0],
            [1, -p, 0],
            [0, -1, p],
            [0, 1, p],
            [0, -1, -p],
            [0, 1, -p],
            [p, 0, -1],
            [p, 0, 1],
            [-p, 0, -1],
            [-p, 0, 1],
        ],
        dtype=np.float64,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        dtype=np.int64,
    )
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


def _subdivide(v: NDArray[np.float64], f: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    mid = v[uniq[:, 0]] + v[uniq[:, 1]]
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    m = inv.reshape(3, -1).T + len(v)  # midpoints of edges (0,1), (1,2), (2,0) per face
    a, b, c = f.T
    ab, bc, ca = m.T
    nf = np.concatenate(
        [np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1), np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)]
    )
    return np.concatenate([v, mid]), nf


def _solid_angle(a: NDArray, b: NDArray, c: NDArray) -> NDArray[np.float64]:
    """Solid angle of spherical triangles (Van Oosterom and Strackee 1983)."""
    num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    den = 1 + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, c) + np.einsum("ij,ij->i", c, a)
    return 2 * np.arctan2(num, den)


@dataclass(frozen=True)
class GeodesicSphere:
    """Unit sphere tessellated by ``level`` subdivisions of an icosahedron: ``20 * 4**level`` cells.

    Attributes
    ----------
    level : int
        0 gives 20 cells, 2 gives 320 (about 11° apart), 3 gives 1280 (about 5.6°), 4 gives 5120.
    """

    level: int = 3
    _mesh: tuple[NDArray[np.float64], NDArray[np.int64]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not 0 <= self.level <= 6:
            msg = f"GeodesicSphere level must be between 0 and 6, got {self.level}"
            raise InputError(msg)
        v, f = _icosahedron()
        for _ in range(self.level):
            v, f = _subdivide(v, f)
        object.__setattr__(self, "_mesh", (v, f))

    @property
    def vertices(self) -> NDArray[np.float64]:
        """(V, 3) vertices on the unit sphere."""
        return self._mesh[0]

    @property
    def faces(self) -> NDArray[np.int64]:
        """(C, 3) vertex indices of each cell."""
        return self._mesh[1]

    @property
    def n_cells(self) -> int:
        return len(self.faces)

    @cached_property
    def centers(self) -> NDArray[np.float64]:
        """(C, 3) unit vectors at the cells' centroids."""
        c = self.vertices[self.faces].mean(axis=1)
        return c / np.linalg.norm(c, axis=1, keepdims=True)

    @cached_property
    def areas(self) -> NDArray[np.float64]:
        """(C,) solid angle of each cell in steradians; they sum to 4π."""
        v = self.vertices[self.faces]
        return _solid_angle(v[:, 0], v[:, 1], v[:, 2])

    @cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.centers)

    @cached_property
    def spacing(self) -> float:
        """Mean angle in radians between neighbouring cell centres."""
        d, _ = self._tree.query(self.centers, k=2)
        return float(np.mean(2 * np.arcsin(d[:, 1] / 2)))

    def cell(self, directions: ArrayLike) -> NDArray[np.int64]:
        """Index of the cell holding each of ``(..., 3)`` directions (need not be unit length)."""
        d = np.asarray(directions, dtype=np.float64)
        if d.shape[-1] != 3:
            msg = f"directions must have shape (..., 3), got {d.shape}"
            raise InputError(msg)
        flat = d.reshape(-1, 3)
        n = np.linalg.norm(flat, axis=1, keepdims=True)
        if np.any(~np.isfinite(n)) or np.any(n == 0):
            msg = "directions must be finite and non-zero; mask invalid normals before looking up cells"
            raise InputError(msg)
        _, idx = self._tree.query(flat / n)
        return idx.reshape(d.shape[:-1]).astype(np.int64)

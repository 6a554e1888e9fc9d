"""Results on disk: the pick result as JSON, the elevation map as a PLY mesh."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from binpick.prism.maps import ElevationMap

__all__ = ["elevation_mesh", "write_ply", "write_result_json"]


def elevation_mesh(elevation: ElevationMap) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
    """Vertices and triangles of an elevation map.

    Every cell with a known height gives a vertex at its centre, ``(x, y, height)``; every square of
    four neighbouring known cells gives two triangles, wound counter-clockwise seen from above (normals
    up, towards a camera over the bin).

    Parameters
    ----------
    elevation : ElevationMap
        NaN cells are skipped.

    Returns
    -------
    vertices : (V, 3) float32 ndarray
        World mm (or ``(u, v, height)`` when the map's frame is ``'pixel'``), row by row.
    faces : (F, 3) int32 ndarray
        Indices into ``vertices``.

    Examples
    --------
    >>> e = ElevationMap.from_grid([[0, 1, np.nan], [2, 3, 4]], origin=(0, 0), step=10)
    >>> v, f = elevation_mesh(e)
    >>> v.shape, f.shape
    ((5, 3), (2, 3))
    """
    g = np.asarray(elevation.grid, dtype=np.float64)
    known = np.isfinite(g)
    index = np.full(g.shape, -1, dtype=np.int64)
    index[known] = np.arange(int(known.sum()))
    i, j = np.nonzero(known)
    vertices = np.stack(
        [elevation.origin[0] + j * elevation.step, elevation.origin[1] + i * elevation.step, g[known]], axis=-1
    ).astype(np.float32)
    a, b = index[:-1, :-1], index[:-1, 1:]  # (i, j), (i, j + 1)
    c, d = index[1:, 1:], index[1:, :-1]  # (i + 1, j + 1), (i + 1, j)
    full = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    a, b, c, d = a[full], b[full], c[full], d[full]
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).astype(np.int32)
    return vertices, faces


def write_ply(elevation: ElevationMap, path: str | os.PathLike, *, mesh: bool = True) -> Path:
    """Write an elevation map as a binary PLY that Open3D, MeshLab and trimesh open.

    Parameters
    ----------
    elevation : ElevationMap
    path : path-like
    mesh : bool
        Triangles over the cells whose four corners are known (:func:`elevation_mesh`); False writes the
        vertices alone, a point cloud.

    Returns
    -------
    Path
        ``path``.

    Notes
    -----
    Vertices carry a colour by height (viridis over the 1st to 99th percentile) so that the mesh reads
    without a shader.
    """
    from matplotlib import colormaps

    vertices, faces = elevation_mesh(elevation)
    if not mesh:
        faces = np.zeros((0, 3), dtype=np.int32)
    z = vertices[:, 2].astype(np.float64)
    lo, hi = (np.percentile(z, [1, 99]) if z.size else (0.0, 1.0))
    rgb = (colormaps["viridis"](np.clip((z - lo) / max(hi - lo, 1e-9), 0, 1))[:, :3] * 255).round().astype(np.uint8)
    unit = "mm" if elevation.frame == "world" else "pixels (x = u, y = v), height mm"
    header = "\n".join([
        "ply",
        "format binary_little_endian 1.0",
        f"comment binpick elevation map, world frame, z up, units {unit}, grid step {elevation.step:g}",
        f"element vertex {len(vertices)}",
        "property float x",
        "property float y",
        "property float z",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        f"element face {len(faces)}",
        "property list uchar int vertex_indices",
        "end_header",
        "",
    ])
    vtype = np.dtype([("xyz", "<f4", 3), ("rgb", "u1", 3)])
    vrec = np.empty(len(vertices), dtype=vtype)
    vrec["xyz"], vrec["rgb"] = vertices, rgb
    ftype = np.dtype([("n", "u1"), ("idx", "<i4", 3)])
    frec = np.empty(len(faces), dtype=ftype)
    frec["n"], frec["idx"] = 3, faces
    p = Path(path)
    with p.open("wb") as f:
        f.write(header.encode("ascii"))
        f.write(vrec.tobytes())
        f.write(frec.tobytes())
    return p


def write_result_json(result: Any, path: str | os.PathLike) -> Path:
    """Write a :class:`~binpick.pipeline.PickResult` as JSON (``result.to_json()``, NaN as null).

    Returns
    -------
    Path
        ``path``.
    """
    p = Path(path)
    p.write_text(result.to_json() + "\n", encoding="utf-8")
    return p

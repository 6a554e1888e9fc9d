"""Viewer-direction-dependent prototype EGIs of a part: the EGI lookup table of Ikeuchi et al. 1986,
sec. 2.3 (after Ikeuchi 1983), built by ray casting the part's mesh."""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from binpick._cache import cache_dir, save_npz
from binpick.egi._raycast import orthographic_view
from binpick.egi.gaussian_image import EGI, egi_from_samples, foreshortening_weights
from binpick.errors import InputError
from binpick.geometry.sphere import GeodesicSphere
from binpick.geometry.transforms import perpendicular, rotation_between
from binpick.objects.model import PartModel
from binpick.objects.symmetry import Symmetry

__all__ = ["PrototypeTable", "fibonacci_sphere", "fold_views", "prototypes"]

log = logging.getLogger(__name__)

_FORMAT = 1  # bump when the table's contents change meaning, to invalidate caches
_DEFAULT_SPHERE = GeodesicSphere(3)

ViewKind = Literal["revolution", "spherical", "general"]


def fibonacci_sphere(n: int) -> NDArray[np.float64]:
    """``(n, 3)`` nearly evenly spread unit vectors (the golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    phi = np.pi * (3 - np.sqrt(5)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


@dataclass(frozen=True, eq=False)
class PrototypeTable:
    """Prototype EGIs of one part, one per viewing direction, in the object frame.

    Attributes
    ----------
    model_name : str
    mesh_hash : str
        :attr:`PartModel.mesh_hash` of the part the table was built from.
    symmetry : Symmetry
    kind : {'revolution', 'spherical', 'general'}
        How the views cover the sphere: along one meridian of the axis of revolution (0..90° with the
        up/down flip, else 0..180°), a single view, or spread over the whole sphere.
    sphere : GeodesicSphere
    views : (V, 3) ndarray
        Unit directions from the part towards the viewer (the visible navel), object frame.
    masses : (V, C) ndarray
        Normalised EGI masses seen from each view (self-occlusion included).
    cell_normals : (V, C, 3) ndarray
        Mean normal per cell, as :attr:`EGI.cell_normals`.
    heights : (V,) ndarray
        Mass-centre height above the visible hemisphere's base: apparent / actual area.
    mass_centers : (V, 3) ndarray
    axes : (V, 3, 3) ndarray
        As :attr:`EGI.axes`, object frame.
    inertia : (V, 2) ndarray
    total_areas : (V,) ndarray
        Visible surface area (mm²).
    params : dict
        The build parameters (part of the cache key).
    """

    model_name: str
    mesh_hash: str
    symmetry: Symmetry
    kind: ViewKind
    sphere: GeodesicSphere
    views: NDArray[np.float64]
    masses: NDArray[np.float64]
    cell_normals: NDArray[np.float64]
    heights: NDArray[np.float64]
    mass_centers: NDArray[np.float64]
    axes: NDArray[np.float64]
    inertia: NDArray[np.float64]
    total_areas: NDArray[np.float64]
    params: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.views)

    def egi(self, i: int) -> EGI:
        """The prototype EGI seen from view ``i`` (object frame)."""
        return EGI(
            masses=self.masses[i],
            cell_normals=self.cell_normals[i].astype(np.float64),
            sphere=self.sphere,
            viewer=self.views[i],
            mass_center=self.mass_centers[i],
            height=float(self.heights[i]),
            axes=self.axes[i],
            inertia=self.inertia[i],
            total_area=float(self.total_areas[i]),
            n_samples=0,
        )

    @cached_property
    def _axis_frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        a = np.asarray(
            self.symmetry.axis if self.symmetry.axis is not None else [0, 0, 1.0], dtype=np.float64
        )
        a = a / np.linalg.norm(a)
        e = perpendicular(a)
        return a, e, np.cross(a, e)

    def canonical(self, directions: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """The stored view nearest to each direction, modulo the part's symmetry.

        Parameters
        ----------
        directions : (B, 3) ndarray
            Unit directions towards the viewer, object frame.

        Returns
        -------
        index : (B,) int ndarray
            Into :attr:`views`.
        symmetry : (B, 3, 3) ndarray
            Rotations ``S`` (symmetries of the part) with ``S @ views[index] ≈ directions``: the EGI seen
            from ``directions`` is that of view ``index`` rotated by ``S``.
        """
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        b = len(d)
        if self.kind == "general":
            group = np.stack(self.symmetry.group)  # (G, 3, 3)
            if len(group) == 1:
                return np.argmax(d @ self.views.T, axis=1), np.broadcast_to(np.eye(3), (b, 3, 3)).copy()
            # the view seen from d is a stored one (folded into the group's fundamental domain) turned by g:
            # d = g v, v = gᵀ d; the nearest over every g wins
            back = np.einsum("gji,bj->bgi", group, d)  # (B, G, 3): gᵀ d
            dots = back @ self.views.T  # (B, G, V)
            flat = dots.reshape(b, -1).argmax(axis=1)
            gi, vi = np.divmod(flat, len(self.views))
            return vi.astype(np.int64), group[gi].copy()
        if self.kind == "spherical":
            s = np.stack([rotation_between(self.views[0], x) for x in d]) if b else np.zeros((0, 3, 3))
            return np.zeros(b, dtype=np.int64), s
        a, e, f = self._axis_frame
        s1 = np.broadcast_to(np.eye(3), (b, 3, 3)).copy()
        if len(self.symmetry.group) > 1:
            flip = d @ a < 0
            g = self.symmetry.group[1]
            s1[flip] = g
            d = np.where(flip[:, None], d @ g.T, d)  # g is an involution: g⁻¹ = g
        phi = np.arctan2(d @ f, d @ e)
        theta = np.arccos(np.clip(d @ a, -1, 1))
        angles = np.arccos(np.clip(self.views @ a, -1, 1))
        idx = np.argmin(np.abs(theta[:, None] - angles[None]), axis=1)
        s2 = _rotations_about(a, phi)
        return idx, s1 @ s2


def _rotations_about(a: NDArray[np.float64], angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(B, 3, 3)`` rotations by ``angles`` about unit axis ``a``."""
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _views(model: PartModel, n_views: int | None) -> tuple[ViewKind, NDArray[np.float64]]:
    sym = model.symmetry
    if sym.spherical:
        return "spherical", np.array([[0.0, 0.0, 1.0]])
    if sym.axis is not None:
        a = np.asarray(sym.axis, dtype=np.float64)
        a = a / np.linalg.norm(a)
        e = perpendicular(a)
        top = np.pi / 2 if len(sym.group) > 1 else np.pi
        n = 31 if n_views is None else n_views
        th = np.linspace(0, top, n)
        return "revolution", np.cos(th)[:, None] * a + np.sin(th)[:, None] * e
    n = 320 if n_views is None else n_views
    if len(sym.group) == 1:
        return "general", fibonacci_sphere(n)
    return "general", fold_views(fibonacci_sphere(n * len(sym.group)), sym.group)


_REF = np.array([0.2673, 0.5345, 0.8018])  # a direction on no symmetry axis of a common part


def fold_views(views: NDArray[np.float64], group: tuple[NDArray[np.float64], ...]) -> NDArray[np.float64]:
    """The views inside the group's fundamental domain: those that, of their orbit ``{g v}``, lie nearest
    to a fixed reference direction (a Dirichlet domain). Every direction is a symmetry's image of one."""
    g = np.stack(group)
    orbit = np.einsum("gij,vj->vgi", g, views) @ _REF  # (V, G)
    ident = int(np.argmin([np.abs(x - np.eye(3)).max() for x in group]))
    return views[orbit.argmax(axis=1) == ident]


@lru_cache(maxsize=32)
def _read_table(path: str, mtime_ns: int, size: int) -> dict[str, NDArray]:
    """A cached table's arrays, read once a process while the file is unchanged (a pick reads its parts'
    tables every time; decompressing them took 12 ms of a bracket's pick). Read-only: the tables share them."""
    with np.load(Path(path)) as z:
        arrays = {k: z[k] for k in z.files}
    for a in arrays.values():
        a.flags.writeable = False
    return arrays


def prototypes(
    model: PartModel,
    *,
    sphere: GeodesicSphere = _DEFAULT_SPHERE,
    n_views: int | None = None,
    n_rays: int = 128,
    min_cos: float = 0.1,
    cache: bool = True,
) -> PrototypeTable:
    """The part's viewer-direction-dependent EGIs (the EGI lookup table), cached on disk.

    For each viewing direction the mesh is ray cast under parallel projection, so that only the surface
    the viewer sees (self-occlusion included) enters that view's EGI; each ray's normal is weighted by
    the surface area it stands for, exactly as :func:`histogram` weights a pixel.

    Parameters
    ----------
    model : PartModel
    sphere : GeodesicSphere
        Cells; must be the same as the observed EGIs'.
    n_views : int, optional
        Viewing directions. A part with an axis of revolution needs them only along one meridian
        (default 31, every 3° over 0..90° with the up/down flip); a sphere needs one; any other part
        gets ``n_views`` (default 320, about 11° apart) spread over the sphere, folded into the
        fundamental domain of its finite symmetry group: ``n_views × order`` directions spread over the
        sphere, of which those in the domain (about ``n_views``) are kept.
    n_rays : int
        Rays across the part's bounding diameter per view.
    min_cos : float
        As in :func:`histogram`.
    cache : bool
        Read and write ``cache_dir('egi')``, keyed by the mesh hash and these parameters.

    Returns
    -------
    PrototypeTable

    Raises
    ------
    InputError
        ``n_views`` or ``n_rays`` too small.
    """
    if n_views is not None and n_views < 2:
        msg = f"n_views must be at least 2, got {n_views}"
        raise InputError(msg)
    if n_rays < 8:
        msg = f"n_rays must be at least 8, got {n_rays}"
        raise InputError(msg)
    kind, views = _views(model, n_views)
    params = {
        "level": sphere.level,
        "n_views": len(views),
        "kind": kind,
        "n_rays": n_rays,
        "min_cos": min_cos,
        "format": _FORMAT,
    }
    if kind == "general" and len(model.symmetry.group) > 1:  # the folded views depend on the group
        params["symmetry"] = hashlib.sha256(json.dumps(model.symmetry.to_dict()).encode()).hexdigest()[:8]
    key = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:12]
    path = cache_dir("egi") / f"{model.name}_{model.mesh_hash}_{key}.npz" if cache else None
    if path is not None and path.exists():
        stat = path.stat()
        arrays = _read_table(str(path), stat.st_mtime_ns, stat.st_size)
        return PrototypeTable(
            model.name, model.mesh_hash, model.symmetry, kind, sphere, params=params, **arrays
        )
    egis = []
    for d in views:
        n, px = orthographic_view(model, d, n_rays=n_rays)
        w = foreshortening_weights(n @ d, min_cos) * px
        egis.append(egi_from_samples(n, w, d, sphere, apparent=len(n) * px))
    arrays = {
        "views": views,
        "masses": np.stack([e.masses for e in egis]),
        "cell_normals": np.stack([e.cell_normals for e in egis]).astype(np.float32),
        "heights": np.array([e.height for e in egis]),
        "mass_centers": np.stack([e.mass_center for e in egis]),
        "axes": np.stack([e.axes for e in egis]),
        "inertia": np.stack([e.inertia for e in egis]),
        "total_areas": np.array([e.total_area for e in egis]),
    }
    if path is not None and save_npz(path, arrays, compressed=True):
        log.info("EGI prototypes for %s written to %s", model.name, path)
    return PrototypeTable(model.name, model.mesh_hash, model.symmetry, kind, sphere, params=params, **arrays)

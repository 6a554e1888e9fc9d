"""A part's rotational symmetry found from its mesh: the finite rotation group and any axis of revolution."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from binpick._cache import cache_dir, save_text
from binpick.geometry.transforms import axis_angle, perpendicular
from binpick.objects.model import mesh_hash
from binpick.objects.symmetry import Symmetry

__all__ = ["find_symmetry", "rotation_misfit"]

_FORMAT = 1  # bump when the search changes its answers, to invalidate caches
_GENERIC = (0.1234567, 0.3819660)  # turns (fractions of 2π) no finite order up to max_order reaches


def _samples(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=rng)
    return np.asarray(pts, dtype=np.float64)


class _Fit:
    """Surface samples of the mesh and a denser reference set: how far a rotated copy lies off the surface."""

    def __init__(self, mesh: trimesh.Trimesh, n_samples: int, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.center = np.asarray(mesh.center_mass, dtype=np.float64)
        self.probe = _samples(mesh, n_samples, rng) - self.center
        self.tree = cKDTree(_samples(mesh, 8 * n_samples, rng) - self.center)
        self.baseline = self.misfit(np.eye(3))

    def misfit(self, r: NDArray[np.float64], q: float = 99.0) -> float:
        d, _ = self.tree.query(self.probe @ r.T)
        return float(np.percentile(d, q))

    def within(self, r: NDArray[np.float64], limit: float) -> bool:
        """``misfit(r) <= limit``, most turns that are no symmetry refused on a tenth of the probes; the
        tree's search stops at ``limit`` (a far point costs as much as a near one)."""
        bound = 1.001 * limit
        d, _ = self.tree.query(self.probe[:: 10] @ r.T, distance_upper_bound=bound)
        if np.mean(d > limit) > 0.2:  # the 80th percentile beyond the limit
            return False
        d, _ = self.tree.query(self.probe @ r.T, distance_upper_bound=bound)
        return bool(np.mean(d > limit) <= 0.01)  # the 99th percentile within it


def rotation_misfit(mesh: trimesh.Trimesh, rotation: NDArray[np.float64], *, n_samples: int = 3000,
                    seed: int = 0) -> float:
    """99th percentile distance (mesh units) of the surface turned by ``rotation`` about the centre of mass
    from the surface itself, less that of the unturned surface (the sampling's own spread)."""
    fit = _Fit(mesh, n_samples, seed)
    return fit.misfit(np.asarray(rotation, dtype=np.float64)) - fit.baseline


def _unique_axes(axes: list[NDArray[np.float64]], tol: float = 1e-3) -> list[NDArray[np.float64]]:
    out: list[NDArray[np.float64]] = []
    for a in axes:
        n = float(np.linalg.norm(a))
        if n < 1e-9:
            continue
        a = a / n
        if all(abs(abs(float(a @ b)) - 1) > tol for b in out):
            out.append(a)
    return out


def _candidate_axes(mesh: trimesh.Trimesh, n_normals: int) -> tuple[list[NDArray[np.float64]], NDArray, NDArray]:
    """Principal axes of inertia, then the directions of the largest flat areas (face normals pooled)."""
    evals, evecs = np.linalg.eigh(mesh.moment_inertia)
    axes = [evecs[:, k] for k in range(3)]
    n = np.asarray(mesh.face_normals)
    n = np.where((n[:, [2]] < 0) | ((n[:, [2]] == 0) & (n[:, [1]] < 0)), -n, n)  # a direction up to sign
    _, inv = np.unique(np.round(n, 3), axis=0, return_inverse=True)
    inv = inv.ravel()
    area = np.bincount(inv, weights=mesh.area_faces)
    # each pooled direction is its faces' area-weighted mean normal: exact for a flat face
    mean = np.stack([np.bincount(inv, weights=mesh.area_faces * n[:, k]) for k in range(3)], 1)
    for k in np.argsort(-area)[:n_normals]:
        axes.append(mean[k])
    cands = _unique_axes(axes)
    pairs = [np.cross(a, b) for i, a in enumerate(cands[:8]) for b in cands[i + 1 : 8]]
    pairs += [a + s * b for i, a in enumerate(cands[:6]) for b in cands[i + 1 : 6] for s in (1, -1)]
    return _unique_axes(cands + pairs), evals, evecs


def _close(generators: list[NDArray[np.float64]], max_order: int) -> list[NDArray[np.float64]]:
    """The finite group the generators span (products until nothing new; rotations equal within 1e-4)."""
    group = np.eye(3)[None]

    def add(ms: NDArray[np.float64]) -> NDArray[np.float64]:
        nonlocal group
        fresh = []
        for m in ms:
            u, _, vt = np.linalg.svd(m)  # re-orthonormalise: products drift
            m = u @ vt
            if np.abs(group - m).max(axis=(1, 2)).min() >= 1e-4:
                group = np.concatenate([group, m[None]])
                fresh.append(m)
        return np.asarray(fresh).reshape(-1, 3, 3)

    frontier = add(np.asarray(generators).reshape(-1, 3, 3))
    while len(frontier) and len(group) <= max_order:
        frontier = add(np.einsum("aij,bjk->abik", frontier, np.asarray(generators)).reshape(-1, 3, 3))
    return list(group)


def find_symmetry(
    mesh: trimesh.Trimesh,
    *,
    tol: float = 0.01,
    max_order: int = 12,
    n_samples: int = 3000,
    n_normals: int = 24,
    seed: int = 0,
    cache: bool = True,
) -> Symmetry:
    """The rotations about the centre of mass that map the mesh onto itself within ``tol``.

    Candidate axes are the principal axes of inertia, the normals of the largest flat areas and their
    cross products and bisectors. About each, turns of ``2π / n`` (``n = 2 .. max_order``) are tried; a
    turn is a symmetry when the 99th percentile distance of the turned surface samples from the surface
    exceeds that of the unturned ones by at most ``tol`` times the part's bounding diagonal. An axis
    that also passes two turns of no finite order is an axis of revolution. The group is the closure of
    the turns found.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Watertight, in the object frame (the rotations are about its centre of mass, which
        :func:`~binpick.objects.from_mesh` puts at the origin).
    tol : float
        Tolerance as a share of the bounding diagonal.
    max_order : int
        Highest finite order tried about an axis.
    n_samples : int
        Surface samples turned; the reference set has eight times as many.
    n_normals : int
        Flat-area directions added to the candidate axes.
    seed : int
    cache : bool
        Read and write ``cache_dir('symmetry')``, keyed by the mesh hash and these parameters.

    Returns
    -------
    Symmetry
        ``spherical`` for a ball; ``axis`` with ``group = (I, flip)`` or ``(I,)`` for a part of revolution
        (a flip is a half turn about an axis perpendicular to it); otherwise the finite ``group``.
    """
    params = {"tol": tol, "max_order": max_order, "n_samples": n_samples, "n_normals": n_normals, "seed": seed,
              "format": _FORMAT}
    path = None
    if cache:
        key = f"{mesh_hash(mesh)}_{hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:10]}"
        path = cache_dir("symmetry") / f"{key}.json"
        if path.exists():
            return _from_json(json.loads(path.read_text()))
    sym = _search(mesh, tol=tol, max_order=max_order, n_samples=n_samples, n_normals=n_normals, seed=seed)
    if path is not None:
        save_text(path, json.dumps(sym.to_dict()))
    return sym


def _from_json(d: dict) -> Symmetry:
    axis = None if d["axis"] is None else np.asarray(d["axis"], dtype=np.float64)
    return Symmetry(axis=axis, group=tuple(np.asarray(g, dtype=np.float64) for g in d["group"]),
                    spherical=bool(d["spherical"]))


def _search(mesh: trimesh.Trimesh, *, tol: float, max_order: int, n_samples: int, n_normals: int,
            seed: int) -> Symmetry:
    fit = _Fit(mesh, n_samples, seed)
    limit = fit.baseline + tol * float(np.linalg.norm(mesh.extents))
    axes, _, _ = _candidate_axes(mesh, n_normals)

    def passes(a: NDArray[np.float64], angle: float) -> bool:
        return fit.within(axis_angle(a, angle), limit)

    # an axis of revolution is a principal axis of inertia (the first three candidates)
    revolution = [a for a in axes[:3] if all(passes(a, 2 * np.pi * t) for t in _GENERIC)]
    if len(revolution) >= 2:
        return Symmetry.sphere()
    if revolution:
        a = revolution[0]
        # any half turn about a perpendicular axis would do; try a few, the part's own axes first
        perps = [x - (x @ a) * a for x in axes]
        perps = _unique_axes([p for p in perps if np.linalg.norm(p) > 1e-3] + [perpendicular(a)])
        flip = next((axis_angle(p, np.pi) for p in perps[:8] if passes(p, np.pi)), None)
        group = (np.eye(3),) if flip is None else (np.eye(3), flip)
        return Symmetry(axis=a, group=group)
    generators: list[NDArray[np.float64]] = []
    group = [np.eye(3)]
    for a in axes:
        if any(np.abs(axis_angle(a, 2 * np.pi / n) - g).max() < 1e-4 for g in group for n in (2, 3)):
            continue  # a turn the group found already holds
        if not any(passes(a, 2 * np.pi / p) for p in (2, 3, 5, 7, 11)):
            continue  # every order up to 12 has one of these primes as a factor
        order = next((n for n in range(max_order, 1, -1) if passes(a, 2 * np.pi / n)), None)
        if order is None:
            continue
        grown = _close([*generators, axis_angle(a, 2 * np.pi / order)], 120)
        # a turn about an axis a little off passes alone but spans rotations that do not: keep it only
        # when the whole group it spans passes
        if len(grown) <= 120 and all(fit.within(g, limit) for g in grown[len(group):]):
            generators.append(axis_angle(a, 2 * np.pi / order))
            group = grown
    return Symmetry(group=tuple(group))

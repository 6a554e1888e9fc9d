"""Attitude by EGI matching (Ikeuchi et al. 1986, sec. 2.3, sec. 2.4 step 6): constrained and brute force."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from binpick.egi._kernels import correlation
from binpick.egi.attitude import Attitude
from binpick.egi.gaussian_image import EGI
from binpick.egi.table import PrototypeTable
from binpick.errors import InputError

__all__ = ["Classification", "classify", "match", "match_brute_force", "polish", "super_fibonacci"]

# (sphere level of the point sets, kernel concentration) for ranking candidates and for refining them.
_COARSE = (1, 12.0)
_FINE = (2, 60.0)

# A table's pooled views, keyed by what they are made of, its masses and cell normals (by id, the arrays kept
# beside them so that the ids are not reused): prototypes() makes a new table a pick, but every table read
# from one cached file shares those arrays, so the views are pooled once a process.
_TABLE_POINTS: dict[tuple[int, int, int, float], tuple[NDArray, NDArray, list]] = {}
_TABLE_POINTS_KEPT = 64


def _aggregate(masses: NDArray, cell_normals: NDArray, level: int) -> tuple[NDArray, NDArray]:
    """Masses on the cells of a geodesic sphere pooled into its ancestors at ``level``.

    The subdivision lists the four children of face ``k`` at ``k + j F`` (``j = 0..3``), so a cell's
    ancestor ``L`` levels up is its index modulo the ancestors' count. Each pooled point sits at the
    mass-weighted mean direction of its children, keeping the sub-cell position of the mass.
    """
    n_to = 20 * 4**level
    parent = np.arange(len(masses)) % n_to
    m = np.bincount(parent, weights=masses, minlength=n_to)
    s = np.stack(
        [np.bincount(parent, weights=masses * cell_normals[:, k], minlength=n_to) for k in range(3)], 1
    )
    norm = np.linalg.norm(s, axis=1)
    keep = (m > 0) & (norm > 0)
    return s[keep] / norm[keep, None], m[keep]


@dataclass(frozen=True)
class _PointSet:
    points: NDArray[np.float64]
    weights: NDArray[np.float64]
    self_k: float


def _point_set(masses: NDArray, cell_normals: NDArray, level: int, kappa: float) -> _PointSet:
    p, w = _aggregate(masses, cell_normals, level)
    k = float(correlation(p, w, p, w, np.eye(3)[None], kappa)[0]) if len(p) else 0.0
    return _PointSet(p, w, k)


def _table_points(table: PrototypeTable, level: int, kappa: float) -> list[_PointSet]:
    key = (id(table.masses), id(table.cell_normals), level, kappa)
    held = _TABLE_POINTS.get(key)
    if held is None or held[0] is not table.masses or held[1] is not table.cell_normals:
        points = [
            _point_set(table.masses[i], table.cell_normals[i].astype(np.float64), level, kappa)
            for i in range(len(table))
        ]
        if len(_TABLE_POINTS) >= _TABLE_POINTS_KEPT:
            _TABLE_POINTS.pop(next(iter(_TABLE_POINTS)), None)
        held = _TABLE_POINTS[key] = (table.masses, table.cell_normals, points)
    return held[2]


def _scores(proto: _PointSet, obs: _PointSet, rotations: NDArray, kappa: float) -> NDArray[np.float64]:
    """Normalised correlation in [0, 1] of the observation and the prototype turned by each rotation."""
    if proto.self_k <= 0 or obs.self_k <= 0:
        return np.zeros(len(rotations))
    k = correlation(proto.points, proto.weights, obs.points, obs.weights, rotations, kappa)
    return k / np.sqrt(proto.self_k * obs.self_k)


def _rodrigues(x: NDArray[np.float64]) -> NDArray[np.float64]:
    th = float(np.linalg.norm(x))
    if th < 1e-12:
        return np.eye(3)
    k = x / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * (kx @ kx)


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _frame(axis: NDArray[np.float64], viewer: NDArray[np.float64]) -> NDArray[np.float64]:
    """Columns: ``axis`` (⟂ viewer), ``viewer × axis``, ``viewer``."""
    return np.stack([axis, _cross(viewer, axis), viewer], 1)


def _check(egi: EGI, table: PrototypeTable) -> None:
    if not isinstance(egi, EGI):
        msg = f"match needs an EGI from binpick.egi.histogram(needle, mask), got {type(egi).__name__}"
        raise InputError(msg)
    if not isinstance(table, PrototypeTable):
        msg = f"match needs a PrototypeTable from binpick.egi.prototypes(model), got {type(table).__name__}"
        raise InputError(msg)
    if egi.sphere.level != table.sphere.level:
        msg = (
            f"the EGI is on a level-{egi.sphere.level} sphere, the prototypes on level {table.sphere.level}; "
            "build both on the same GeodesicSphere"
        )
        raise InputError(msg)


def _failed(reason: str) -> Attitude:
    return Attitude(np.full((3, 3), np.nan), 0.0, (), reason)


@dataclass
class _Candidate:
    view: int
    rotation: NDArray[np.float64]
    score: float = 0.0


def _refine(
    cand: _Candidate,
    table: PrototypeTable,
    obs: _PointSet,
    level: int,
    kappa: float,
    max_evals: int,
    step: float,
) -> _Candidate:
    """Nelder–Mead over a rotation vector that perturbs the candidate's rotation in the camera frame."""
    proto = _table_points(table, level, kappa)[cand.view]
    if proto.self_k <= 0 or obs.self_k <= 0:
        return cand
    norm = np.sqrt(proto.self_k * obs.self_k)
    r0 = cand.rotation

    def cost(x: NDArray[np.float64]) -> float:
        r = (_rodrigues(x) @ r0)[None]
        return -float(correlation(proto.points, proto.weights, obs.points, obs.weights, r, kappa)[0]) / norm

    simplex = np.vstack([np.zeros(3), step * np.eye(3)])
    res = minimize(
        cost,
        np.zeros(3),
        method="Nelder-Mead",
        options={"initial_simplex": simplex, "maxfev": max_evals, "xatol": 2e-3, "fatol": 2e-5},
    )
    return _Candidate(cand.view, _rodrigues(res.x) @ r0, -float(res.fun))


def _finish(
    ranked: list[_Candidate],
    egi: EGI,
    table: PrototypeTable,
    obs_fine: _PointSet,
    *,
    n_refine: int,
    max_evals: int,
    step: float,
) -> Attitude:
    level, kappa = _FINE
    refined = sorted(
        (_refine(c, table, obs_fine, level, kappa, max_evals, step) for c in ranked[:n_refine]),
        key=lambda c: -c.score,
    )
    best = refined[0]
    # The refined rotation may look at the part from nearer another stored view: switch and polish.
    idx, s = table.canonical((best.rotation.T @ egi.viewer)[None])
    if int(idx[0]) != best.view:
        polished = _refine(
            _Candidate(int(idx[0]), best.rotation @ s[0]),
            table,
            obs_fine,
            level,
            kappa,
            max_evals // 2,
            step / 3,
        )
        best = polished if polished.score >= best.score else best
    others = tuple((c.rotation, c.score) for c in refined[1:])
    return Attitude(best.rotation, float(best.score), others)


def _observed(egi: EGI) -> tuple[_PointSet, _PointSet]:
    return (
        _point_set(egi.masses, egi.cell_normals, *_COARSE),
        _point_set(egi.masses, egi.cell_normals, *_FINE),
    )


def _rank(cands: list[_Candidate], table: PrototypeTable, obs: _PointSet) -> list[_Candidate]:
    level, kappa = _COARSE
    protos = _table_points(table, level, kappa)
    by_view: dict[int, list[int]] = {}
    for k, c in enumerate(cands):
        by_view.setdefault(c.view, []).append(k)
    for v, ks in by_view.items():
        s = _scores(protos[v], obs, np.stack([cands[k].rotation for k in ks]), kappa)
        for k, sk in zip(ks, s, strict=True):
            cands[k].score = float(sk)
    return sorted(cands, key=lambda c: -c.score)


def match(
    egi: EGI,
    prototypes: PrototypeTable,
    *,
    height_tol: float = 0.05,
    min_views: int = 4,
    min_anisotropy: float = 0.15,
    n_roll: int = 12,
    n_refine: int = 2,
    max_evals: int = 120,
) -> Attitude:
    """The part's attitude by constrained EGI matching.

    1. The observed EGI's mass-centre height (apparent / actual area) restricts the visible navel to the
       stored views whose height lies within ``height_tol`` (at least the ``min_views`` nearest).
    2. For each such view, the least-inertia axes perpendicular to the navel (observed and prototype)
       fix the roll about the viewing direction, with both signs; when either EGI is nearly isotropic
       about its navel (``anisotropy < min_anisotropy``) ``n_roll`` evenly spaced rolls are tried.
    3. The candidates are ranked by a coarse correlation score and the best ``n_refine`` refined by
       Nelder–Mead over the three rotation parameters against a finer score.

    Parameters
    ----------
    egi : EGI
        The observed EGI (camera frame), from :func:`histogram`.
    prototypes : PrototypeTable
        From :func:`prototypes`, on the same sphere.
    height_tol : float
        Tolerance on the mass-centre height.
    min_views, min_anisotropy, n_roll, n_refine, max_evals : int or float
        Search sizes; ``max_evals`` bounds each Nelder–Mead run.

    Returns
    -------
    Attitude
        Object-to-camera rotation (OpenCV frame) and the score in [0, 1] (normalised von Mises–Fisher
        correlation of the observed and rotated prototype EGIs); falsy with the reason when ``egi`` is.

    Raises
    ------
    InputError
        Not an EGI / PrototypeTable, or different spheres.

    Notes
    -----
    The paper compares cell masses; here each cell's mass sits at its mean normal and the two EGIs are
    compared through a smooth kernel, so that a local refinement can reach a fraction of a cell.
    Symmetry: a part of revolution stores views along one meridian only; any viewing direction maps to
    it by a rotation about the axis (and the flip), which leaves the part unchanged.
    """
    _check(egi, prototypes)
    if not egi:
        return _failed(egi.reason)
    table = prototypes
    coarse, fine = _observed(egi)
    if table.kind == "spherical":
        return Attitude(
            np.eye(3), float(_scores(_table_points(table, *_FINE)[0], fine, np.eye(3)[None], _FINE[1])[0])
        )
    dh = np.abs(table.heights - egi.height)
    views = np.flatnonzero(dh <= height_tol)
    if len(views) < min_views:
        views = np.argsort(dh)[:min_views]
    a_obs, v = egi.axes[0], egi.viewer
    cands = []
    for i in views:
        a_p, d = table.axes[i, 0], table.views[i]
        f_p = _frame(a_p, d)
        iso = egi.anisotropy < min_anisotropy or _anisotropy(table.inertia[i]) < min_anisotropy
        rolls = np.arange(n_roll) * (2 * np.pi / n_roll) if iso else np.array([0.0, np.pi])
        for psi in rolls:
            a = np.cos(psi) * a_obs + np.sin(psi) * _cross(v, a_obs)
            cands.append(_Candidate(int(i), _frame(a, v) @ f_p.T))
    ranked = _rank(cands, table, coarse)
    return _finish(ranked, egi, table, fine, n_refine=n_refine, max_evals=max_evals, step=0.08)


def polish(egi: EGI, prototypes: PrototypeTable, rotation: NDArray[np.float64], *, max_evals: int = 80,
           step: float = 0.03) -> Attitude:
    """The EGI match refined from a given attitude (e.g. the stereo surface's): Nelder–Mead over the
    rotation against the fine score, starting at ``rotation`` with a small simplex (``step`` radians), so
    that it stays in that attitude's basin.

    Returns
    -------
    Attitude
        Falsy with the reason when ``egi`` is.
    """
    _check(egi, prototypes)
    if not egi:
        return _failed(egi.reason)
    r0 = np.asarray(rotation, dtype=np.float64)
    idx, s = prototypes.canonical((r0.T @ egi.viewer)[None])
    _, fine = _observed(egi)
    level, kappa = _FINE
    c = _refine(_Candidate(int(idx[0]), r0 @ s[0]), prototypes, fine, level, kappa, max_evals, step)
    return Attitude(c.rotation, float(c.score), ())


def _anisotropy(inertia: NDArray) -> float:
    s = float(inertia.sum())
    return float((inertia[1] - inertia[0]) / s) if s > 0 else 0.0


def super_fibonacci(n: int) -> NDArray[np.float64]:
    """``(n, 3, 3)`` rotations spread evenly over SO(3) (super-Fibonacci spirals, Alexa 2022)."""
    phi, psi = np.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(n) + 0.5
    r, big_r = np.sqrt(s / n), np.sqrt(1 - s / n)
    alpha, beta = 2 * np.pi * s / phi, 2 * np.pi * s / psi
    q = np.stack([r * np.sin(alpha), r * np.cos(alpha), big_r * np.sin(beta), big_r * np.cos(beta)], 1)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        1,
    )


def match_brute_force(
    egi: EGI,
    prototypes: PrototypeTable,
    *,
    n_rotations: int = 20000,
    n_refine: int = 2,
    max_evals: int = 120,
) -> Attitude:
    """The baseline: score ``n_rotations`` evenly sampled rotations, then refine the best as :func:`match`.

    Each sampled rotation picks the stored view nearest to the viewing direction it implies (modulo the
    part's symmetry); nothing else constrains the search. ``n_rotations = 20000`` samples SO(3) about
    every 9° (the mean nearest-neighbour angle).

    Parameters
    ----------
    egi : EGI
    prototypes : PrototypeTable
    n_rotations, n_refine, max_evals : int

    Returns
    -------
    Attitude
    """
    _check(egi, prototypes)
    if not egi:
        return _failed(egi.reason)
    table = prototypes
    coarse, fine = _observed(egi)
    rots = super_fibonacci(n_rotations)
    idx, s = table.canonical(np.einsum("bji,j->bi", rots, egi.viewer))
    eff = rots @ s
    cands = [_Candidate(int(i), r) for i, r in zip(idx, eff, strict=True)]
    ranked = _rank(cands, table, coarse)
    return _finish(ranked, egi, table, fine, n_refine=n_refine, max_evals=max_evals, step=0.08)


@dataclass(frozen=True)
class Classification:
    """The catalogue entry whose prototypes match an EGI best (the 1983 system's recognition step).

    Attributes
    ----------
    name : str
        The best model's name; empty when nothing was matched.
    attitude : Attitude
        Its attitude.
    scores : dict
        Match score of every model, by name.
    reason : str
        Empty, or why nothing was classified (then the object is falsy).
    """

    name: str
    attitude: Attitude
    scores: dict = field(default_factory=dict)
    reason: str = ""

    def __bool__(self) -> bool:
        return not self.reason


def classify(
    egi: EGI, catalogue: Mapping[str, PrototypeTable] | Sequence[PrototypeTable], **match_options: float
) -> Classification:
    """The model of ``catalogue`` whose prototype EGIs match ``egi`` best, with its attitude.

    Parameters
    ----------
    egi : EGI
    catalogue : mapping of name to PrototypeTable, or sequence of PrototypeTable
        A sequence is keyed by each table's ``model_name``.
    **match_options
        Passed to :func:`match`.

    Returns
    -------
    Classification
        Falsy with the reason when ``egi`` is, or the catalogue is empty.
    """
    tables = dict(catalogue) if isinstance(catalogue, Mapping) else {t.model_name: t for t in catalogue}
    if not tables:
        return Classification("", _failed("empty catalogue"), {}, "empty catalogue")
    if not egi:
        return Classification("", _failed(egi.reason), {}, egi.reason)
    results = {name: match(egi, t, **match_options) for name, t in tables.items()}
    scores = {name: a.score for name, a in results.items()}
    best = max(scores, key=scores.__getitem__)
    return Classification(best, results[best], scores)

"""Legal grasp configurations from the part's shape (Ikeuchi et al. 1986, secs. 3.1, 3.2, 4.2, 4.3).

A legal grasp configuration of a parallel-jaw gripper is a pair of contact points whose surface
normals lie on the line between them (within the friction angle), plus a legal rotation of the
gripper about that line. Here each configuration is stored the way the collision test uses it: the
point midway between the contacts, the closing direction (along the contact line), the approach
direction (perpendicular to it, from the hand towards the part) and the opening (contact distance).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError, MeshError
from binpick.geometry.transforms import RigidTransform
from binpick.grasp.gripper import Gripper

__all__ = ["Configurations", "fingers_enter_part", "mesh_configurations", "torus_configurations"]


@dataclass(frozen=True)
class Configurations:
    """A set of M grasp configurations in one frame (the object's, or the world after placement).

    Attributes
    ----------
    position : (M, 3) ndarray
        Point midway between the two contacts, mm.
    approach : (M, 3) ndarray
        Unit approach direction, from the hand towards the part (the paper's ``(-a, -b, -c)``).
    closing : (M, 3) ndarray
        Unit closing direction, along the line through the contacts (the paper's gripper normal).
    opening : (M,) ndarray
        Distance between the contacts, mm.
    params : dict of str to (M,) ndarray
        The configurations' parameters: ``alpha`` and ``beta`` (radians) and ``grasp_class`` (1 or 2)
        for the torus; ``pair`` and ``theta`` (the legal rotation, radians) for a mesh.
    """

    position: NDArray[np.float64]
    approach: NDArray[np.float64]
    closing: NDArray[np.float64]
    opening: NDArray[np.float64]
    params: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        m = len(np.asarray(self.opening))
        for name in ("position", "approach", "closing"):
            a = np.asarray(getattr(self, name), dtype=np.float64).reshape(m, 3)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "opening", np.asarray(self.opening, dtype=np.float64).reshape(m))
        params = {k: np.asarray(v, dtype=np.float64).reshape(m) for k, v in self.params.items()}
        object.__setattr__(self, "params", params)

    def __len__(self) -> int:
        return len(self.opening)

    @property
    def width_direction(self) -> NDArray[np.float64]:
        """(M, 3) unit vectors ``approach x closing``: the fingers' breadth runs along these."""
        return np.cross(self.approach, self.closing)

    @property
    def contacts(self) -> NDArray[np.float64]:
        """(M, 2, 3) the two grasp points, mm: ``position -/+ opening / 2 * closing``."""
        h = (self.opening / 2)[:, None] * self.closing
        return np.stack([self.position - h, self.position + h], axis=1)

    def transformed(self, pose: RigidTransform) -> Configurations:
        """The same configurations moved by ``pose`` (e.g. object-to-world)."""
        return Configurations(
            pose.apply(self.position), pose.apply_vectors(self.approach), pose.apply_vectors(self.closing),
            self.opening, self.params,
        )

    def subset(self, index: ArrayLike) -> Configurations:
        """The configurations picked by a boolean mask or an index array."""
        i = np.asarray(index)
        return Configurations(
            self.position[i], self.approach[i], self.closing[i], self.opening[i],
            {k: v[i] for k, v in self.params.items()},
        )

    @classmethod
    def empty(cls, params: tuple[str, ...] = ()) -> Configurations:
        z = np.zeros((0, 3))
        return cls(z, z, z, np.zeros(0), {k: np.zeros(0) for k in params})


def torus_configurations(
    major_radius: float,
    minor_radius: float,
    gripper: Gripper,
    *,
    n_alpha: int = 72,
    betas: ArrayLike = (0.0,),
    classes: tuple[int, ...] = (1, 2),
) -> Configurations:
    """The doughnut's legal grasp configurations, analytically, in the object frame (axis z).

    Class 1 grips across the outer diameter (Fig. 17a); class 2 across the tube at the rim (Fig. 17b).
    In the axial plane at angle ``alpha`` about the ring axis, the tube's cross-section is a circle
    centred at ``R e_alpha`` of radius r; every diameter of it is a legal grasp. ``beta`` is the angle
    between that diameter (the closing direction) and the doughnut plane (Figs. 24, 25); the approach
    lies in the axial plane too, at ``beta`` from the ring axis. ``beta = 0`` is the 2D model of
    Example 2 (Fig. 18): approach along ``-z``, closing towards the ring's centre.

    Parameters
    ----------
    major_radius, minor_radius : float
        R and r, mm.
    gripper : Gripper
        Configurations whose width does not fit are left out.
    n_alpha : int
        Number of axial planes, evenly spaced over the full turn (class 1 uses the half turn, since
        ``alpha`` and ``alpha + pi`` give the same grasp).
    betas : (B,) array_like
        Tilts of the class 2 grasps, radians, within (-pi/2, pi/2). ``(0,)`` gives the 2D model.
    classes : tuple of {1, 2}

    Returns
    -------
    Configurations
        In the object frame, the approach coming from the ``+z`` side of the ring; ``params`` holds
        ``alpha``, ``beta`` and ``grasp_class``. Empty when nothing fits the gripper.

    Examples
    --------
    >>> c = torus_configurations(30.0, 10.0, Gripper(), n_alpha=8)
    >>> len(c), sorted(set(c.params["grasp_class"].tolist()))
    (8, [2.0])
    """
    r_big, r = float(major_radius), float(minor_radius)
    if not (0 < r < r_big):
        msg = f"torus needs 0 < minor_radius < major_radius, got R={major_radius}, r={minor_radius}"
        raise InputError(msg)
    if n_alpha < 1:
        msg = f"n_alpha must be at least 1, got {n_alpha}"
        raise InputError(msg)
    b = np.atleast_1d(np.asarray(betas, dtype=np.float64))
    if b.ndim != 1 or not np.all(np.abs(b) < np.pi / 2):
        msg = f"betas must be a 1-D list of angles within (-pi/2, pi/2) radians, got {betas!r}"
        raise InputError(msg)
    parts: list[Configurations] = []
    z = np.array([0.0, 0.0, 1.0])
    if 1 in classes and gripper.fits(2 * (r_big + r)):
        al = np.linspace(0, np.pi, max(n_alpha // 2, 1), endpoint=False)
        e = np.stack([np.cos(al), np.sin(al), np.zeros_like(al)], -1)
        n = len(al)
        parts.append(Configurations(
            np.zeros((n, 3)), np.tile(-z, (n, 1)), e, np.full(n, 2 * (r_big + r)),
            {"alpha": al, "beta": np.zeros(n), "grasp_class": np.ones(n)},
        ))
    if 2 in classes and gripper.fits(2 * r):
        al = np.linspace(0, 2 * np.pi, n_alpha, endpoint=False)
        aa, bb = (x.ravel() for x in np.meshgrid(al, b, indexing="ij"))
        e = np.stack([np.cos(aa), np.sin(aa), np.zeros_like(aa)], -1)
        cb, sb = np.cos(bb)[:, None], np.sin(bb)[:, None]
        closing = cb * e + sb * z
        approach = sb * e - cb * z
        n = len(aa)
        parts.append(Configurations(
            r_big * e, approach, closing, np.full(n, 2 * r),
            {"alpha": aa, "beta": bb, "grasp_class": np.full(n, 2.0)},
        ))
    if not parts:
        return Configurations.empty(("alpha", "beta", "grasp_class"))
    return Configurations(
        np.concatenate([p.position for p in parts]), np.concatenate([p.approach for p in parts]),
        np.concatenate([p.closing for p in parts]), np.concatenate([p.opening for p in parts]),
        {k: np.concatenate([p.params[k] for p in parts]) for k in ("alpha", "beta", "grasp_class")},
    )


def _smooth_normals(mesh: trimesh.Trimesh, points: NDArray, faces: NDArray, sharp: float) -> NDArray[np.float64]:
    """Normals at surface points: vertex normals interpolated over smooth faces, face normals at creases."""
    tri = mesh.triangles[faces]
    bary = trimesh.triangles.points_to_barycentric(tri, points)
    vn = mesh.vertex_normals[mesh.faces[faces]]  # (N, 3 vertices, 3)
    fn = mesh.face_normals[faces]
    n = np.einsum("nk,nkj->nj", bary, vn)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    crease = np.min(np.einsum("nkj,nj->nk", vn, fn), axis=1) < np.cos(sharp)
    n[crease] = fn[crease]
    return n


def mesh_configurations(
    mesh: trimesh.Trimesh,
    gripper: Gripper,
    *,
    friction: float = 0.0,
    collinearity_tol: float = np.radians(2.0),
    n_points: int = 3000,
    n_rotations: int = 12,
    seed: int | np.random.Generator = 0,
) -> Configurations:
    """Legal grasp configurations of any watertight mesh, by the paper's search (sec. 3.2).

    From surface points P (sampled evenly by area) a ray goes along ``-n(P)``; each point Q where it
    leaves the part (the far side, or a bore's wall on the way) makes a pair with P. The pair is kept
    when both normals lie on the line PQ within the friction angle ``arctan(friction)`` (or within
    ``collinearity_tol`` when friction is 0 or smaller than it: the paper's conservative rule for
    unknown friction) and its width fits the gripper. For each pair, ``n_rotations`` approaches about
    the line PQ are tried and the legal rotations kept: those where neither finger,
    swept over its length towards the hand, enters the part itself.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Watertight, outward normals, object frame, mm (e.g. ``PartModel.mesh``).
    gripper : Gripper
    friction : float
        Coefficient of friction; 0 asks for collinear normals.
    collinearity_tol : float
        Angle tolerance in radians for "collinear" on a faceted mesh.
    n_points : int
        Surface samples P.
    n_rotations : int
        Approach directions tried per pair, evenly over the full turn about PQ.
    seed : int or numpy.random.Generator

    Returns
    -------
    Configurations
        Object frame; ``params`` holds ``pair`` (index of the contact pair) and ``theta`` (the legal
        rotation about PQ, radians, from a fixed reference perpendicular).

    Raises
    ------
    MeshError
        The mesh is not watertight.
    InputError
        Non-positive sample counts or a negative friction coefficient.

    Notes
    -----
    Normals at P and Q are the vertex normals interpolated over the face (the smooth surface the mesh
    approximates), except on faces at a crease (a vertex normal more than 30° from the face normal),
    where the face normal is used: the paper's remark that a crease can be a Q but not a P is thereby
    honoured only approximately.
    """
    if not mesh.is_watertight:
        msg = "mesh_configurations needs a watertight mesh; repair it (trimesh.repair.fill_holes) first"
        raise MeshError(msg)
    if n_points < 1 or n_rotations < 1:
        msg = f"n_points and n_rotations must be positive, got {n_points} and {n_rotations}"
        raise InputError(msg)
    if not np.isfinite(friction) or friction < 0:
        msg = f"friction must be a non-negative coefficient, got {friction}"
        raise InputError(msg)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    tol = max(float(np.arctan(friction)), float(collinearity_tol))
    sharp = np.radians(30.0)

    # Area-weighted surface samples P with their normals.
    areas = mesh.area_faces
    f_p = rng.choice(len(areas), size=n_points, p=areas / areas.sum())
    uv = rng.random((n_points, 2))
    flip = uv.sum(1) > 1
    uv[flip] = 1 - uv[flip]
    tri = mesh.triangles[f_p]
    p = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
    n_p = _smooth_normals(mesh, p, f_p, sharp)

    # Rays from just inside P along -n; every point where a ray leaves the part is a candidate Q. The
    # first exit alone would pair a hollow part's outside with its bore wall and never with the far
    # outside: a gear blank or a nut would have no grasp across its diameter.
    eps = 1e-4 * float(mesh.scale)
    locs, ray_idx, f_q = mesh.ray.intersects_location(p - eps * n_p, -n_p, multiple_hits=True)
    if len(ray_idx) == 0:
        return Configurations.empty(("pair", "theta"))
    p, n_p, q = p[ray_idx], n_p[ray_idx], locs
    n_q = _smooth_normals(mesh, q, f_q, sharp)
    d = q - p
    width = np.linalg.norm(d, axis=1)
    ok = width > 10 * eps
    d[ok] /= width[ok, None]
    cos_tol = np.cos(tol)
    ok &= (np.einsum("ij,ij->i", -n_p, d) >= cos_tol) & (np.einsum("ij,ij->i", n_q, d) >= cos_tol)
    ok &= np.asarray(gripper.fits(width), dtype=bool)
    p, d, width = p[ok], d[ok], width[ok]
    if len(p) == 0:
        return Configurations.empty(("pair", "theta"))

    # Legal rotations about PQ: approaches perpendicular to d, fingers swept back along -approach.
    ref = np.where(np.abs(d[:, [0]]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = np.cross(d, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(d, e1)
    th = np.linspace(0, 2 * np.pi, n_rotations, endpoint=False)
    n_pair = len(p)
    pair = np.repeat(np.arange(n_pair), n_rotations)
    theta = np.tile(th, n_pair)
    approach = np.cos(theta)[:, None] * e1[pair] + np.sin(theta)[:, None] * e2[pair]
    closing = d[pair]
    mid = (p + 0.5 * width[:, None] * d)[pair]
    opening = width[pair]
    cand = Configurations(mid, approach, closing, opening, {"pair": pair.astype(np.float64), "theta": theta})
    return cand.subset(~fingers_enter_part(mesh, cand, gripper))


def fingers_enter_part(mesh: trimesh.Trimesh, configs: Configurations, gripper: Gripper) -> NDArray[np.bool_]:
    """Whether either finger, swept back over its length from the fingertips, enters the part.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The part, watertight, in the configurations' frame.
    configs : Configurations
    gripper : Gripper

    Returns
    -------
    (M,) bool ndarray
        True where some of the 3 x 3 x 4 samples of a finger's volume (thickness, width, length), or of
        the samples every 2 mm along its middle line, lie inside the mesh.
    """
    mid, approach, closing, opening = configs.position, configs.approach, configs.closing, configs.opening
    if len(mid) == 0:
        return np.zeros(0, dtype=bool)
    wdir = np.cross(approach, closing)
    c = np.array([0.0, 0.5, 1.0]) * gripper.finger_thickness + gripper.clearance_margin
    w = np.array([-0.5, 0.0, 0.5]) * gripper.finger_width
    t = np.linspace(0.0, 1.0, 4) * gripper.finger_length
    cc, ww, tt = (x.ravel() for x in np.meshgrid(c, w, t, indexing="ij"))
    # and the finger's middle line every 2 mm: the lattice's 13 mm steps along the finger pass through a
    # thin wall (a tube's, over a finger in its bore) without a sample inside it
    line = np.linspace(0.0, gripper.finger_length, int(np.ceil(gripper.finger_length / 2.0)) + 1)
    cc = np.concatenate([cc, np.full(len(line), c[1])])
    ww = np.concatenate([ww, np.zeros(len(line))])
    tt = np.concatenate([tt, line])
    hits = np.zeros(len(mid), dtype=bool)
    for side in (-1.0, 1.0):
        off = side * (opening[:, None] / 2 + cc[None, :])  # (M, S)
        pts = (mid[:, None, :] + off[..., None] * closing[:, None, :] + ww[None, :, None] * wdir[:, None, :]
               - tt[None, :, None] * approach[:, None, :])
        inside = mesh.contains(pts.reshape(-1, 3)).reshape(len(mid), -1)
        hits |= inside.any(axis=1)
    return hits

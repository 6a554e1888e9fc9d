"""Analytic part models: the paper's doughnut (torus), cylinder, box, sphere."""

from __future__ import annotations

import numpy as np
import trimesh

from binpick.errors import InputError
from binpick.geometry.transforms import axis_angle, matrix_to_quat
from binpick.objects.model import CollisionGeom, PartModel
from binpick.objects.symmetry import Symmetry

__all__ = ["box", "cylinder", "sphere", "torus", "torus_mesh"]


def _positive(**kw: float) -> None:
    for k, v in kw.items():
        if not np.isfinite(v) or v <= 0:
            msg = f"{k} must be a positive length in mm, got {v}"
            raise InputError(msg)


def torus_mesh(major_radius: float, minor_radius: float, *, n_major: int = 72, n_minor: int = 36) -> trimesh.Trimesh:
    """Watertight torus about object z, ``2 * n_major * n_minor`` triangles, outward normals."""
    th, ph = np.meshgrid(
        np.linspace(0, 2 * np.pi, n_major, endpoint=False),
        np.linspace(0, 2 * np.pi, n_minor, endpoint=False),
        indexing="ij",
    )
    rho = major_radius + minor_radius * np.cos(ph)
    v = np.stack([rho * np.cos(th), rho * np.sin(th), minor_radius * np.sin(ph)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    a = i * n_minor + j
    b = ((i + 1) % n_major) * n_minor + j
    c = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor
    d = i * n_minor + (j + 1) % n_minor
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return trimesh.Trimesh(v, f, process=False)


def torus(major_radius: float = 30.0, minor_radius: float = 10.0, *, n_capsules: int = 16) -> PartModel:
    """The paper's doughnut: a torus about object z (default R = 30 mm, r = 10 mm).

    Its collision shape is a closed ring of ``n_capsules`` capsules of radius r whose axes form a
    polygon with vertices slightly outside radius R, so that the tube's centre line is matched on
    average (within ``R (1 - cos(π/n)) / 2``, 0.29 mm for the default).
    """
    _positive(major_radius=major_radius, minor_radius=minor_radius)
    if minor_radius >= major_radius:
        msg = f"torus needs minor_radius < major_radius (a ring with a hole), got r={minor_radius}, R={major_radius}"
        raise InputError(msg)
    n = int(n_capsules)
    rv = major_radius * 2 / (1 + np.cos(np.pi / n))
    ang = 2 * np.pi * np.arange(n) / n
    pts = np.stack([rv * np.cos(ang), rv * np.sin(ang), np.zeros(n)], -1)
    geoms = []
    for k in range(n):
        p, q = pts[k], pts[(k + 1) % n]
        d = q - p
        half = np.linalg.norm(d) / 2
        z = np.array([0.0, 0.0, 1.0])
        axis = np.cross(z, d / (2 * half))
        rot = axis_angle(axis, np.pi / 2)
        geoms.append(CollisionGeom("capsule", np.array([minor_radius, half, 0.0]), (p + q) / 2, matrix_to_quat(rot)))
    return PartModel(
        "torus",
        {"major_radius": float(major_radius), "minor_radius": float(minor_radius)},
        torus_mesh(major_radius, minor_radius),
        Symmetry.revolution(flip=True),
        tuple(geoms),
        euler_number=0,
    )


def cylinder(radius: float = 15.0, height: float = 40.0) -> PartModel:
    """A solid cylinder about object z, centred at the origin."""
    _positive(radius=radius, height=height)
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=64)
    geom = CollisionGeom("cylinder", np.array([radius, height / 2, 0.0]))
    return PartModel(
        "cylinder", {"radius": float(radius), "height": float(height)}, mesh, Symmetry.revolution(flip=True), (geom,)
    )


def box(extents: tuple[float, float, float] = (50.0, 30.0, 20.0)) -> PartModel:
    """A rectangular block with the given side lengths along object x, y, z."""
    e = np.asarray(extents, dtype=np.float64)
    if e.shape != (3,):
        msg = f"box extents must be three side lengths, got {extents!r}"
        raise InputError(msg)
    _positive(x=e[0], y=e[1], z=e[2])
    mesh = trimesh.creation.box(extents=e)
    return PartModel("box", {"extents": e.tolist()}, mesh, Symmetry.box(e), (CollisionGeom("box", e / 2),))


def sphere(radius: float = 20.0) -> PartModel:
    """A ball (also the photometric calibration object)."""
    _positive(radius=radius)
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    return PartModel(
        "sphere",
        {"radius": float(radius)},
        mesh,
        Symmetry.sphere(),
        (CollisionGeom("sphere", np.array([radius, 0, 0.0])),),
    )

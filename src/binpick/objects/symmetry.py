"""Symmetry of a part, used to compare attitudes modulo the rotations that leave the part unchanged."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Symmetry"]


def _proper_signed_permutations() -> list[NDArray[np.float64]]:
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


@dataclass(frozen=True)
class Symmetry:
    """The rotations (in the object frame) that map the part onto itself.

    Attributes
    ----------
    axis : (3,) ndarray or None
        Axis of continuous rotational symmetry (object frame), e.g. the torus axis z.
    group : tuple of (3, 3) ndarray
        The finite part of the group, identity included. For a part with ``axis``, only elements that
        reverse or keep the axis matter (e.g. the torus's up/down flip).
    spherical : bool
        Every rotation is a symmetry (a sphere): attitudes are all equal.
    """

    axis: NDArray[np.float64] | None = None
    group: tuple[NDArray[np.float64], ...] = field(default_factory=lambda: (np.eye(3),))
    spherical: bool = False

    @classmethod
    def none(cls) -> Symmetry:
        return cls()

    @classmethod
    def revolution(cls, *, flip: bool) -> Symmetry:
        """Continuous symmetry about object z, with the up/down flip when ``flip``."""
        g = (np.eye(3), np.diag([1.0, -1.0, -1.0])) if flip else (np.eye(3),)
        return cls(axis=np.array([0.0, 0.0, 1.0]), group=g)

    @classmethod
    def box(cls, extents: ArrayLike, tol: float = 1e-6) -> Symmetry:
        """The rotations among the 24 of the cube that keep the box's extents (4, 8 or 24 elements)."""
        e = np.asarray(extents, dtype=np.float64)
        keep = [m for m in _proper_signed_permutations() if np.allclose(np.abs(m) @ e, e, atol=tol * e.max())]
        return cls(group=tuple(keep))

    @classmethod
    def sphere(cls) -> Symmetry:
        return cls(spherical=True)

    @property
    def order(self) -> float:
        """Number of symmetries (inf for continuous)."""
        return float("inf") if self.axis is not None or self.spherical else float(len(self.group))

    def attitude_error(self, r_true: ArrayLike, r_est: ArrayLike) -> float:
        """Smallest rotation angle (radians) between two attitudes (object-to-camera) modulo symmetry.

        For a part with an axis of revolution this is the angle between the two axes, modulo the flip
        when the part has one: the free rotation about the axis carries no information.
        """
        return float(self.attitude_errors(r_true, np.asarray(r_est, dtype=np.float64)[None])[0])

    def attitude_errors(self, r: ArrayLike, others: ArrayLike) -> NDArray[np.float64]:
        """:meth:`attitude_error` of ``r`` against each of the ``(K, 3, 3)`` ``others``, radians: ``(K,)``."""
        a = np.asarray(r, dtype=np.float64)
        b = np.asarray(others, dtype=np.float64).reshape(-1, 3, 3)
        if self.spherical or len(b) == 0:
            return np.zeros(len(b))
        if self.axis is not None:
            c = (b @ self.axis) @ (a @ self.axis)
            if len(self.group) > 1:
                c = np.abs(c)
            return np.arccos(np.clip(c, -1.0, 1.0))
        # trace(a.T b g) for every other and group element; the largest trace is the smallest angle
        traces = np.einsum("kmij,ij->km", b[:, None] @ np.stack(self.group)[None], a)
        return np.arccos(np.clip((traces.max(axis=1) - 1.0) / 2.0, -1.0, 1.0))

    def to_dict(self) -> dict:
        return {
            "axis": None if self.axis is None else self.axis.tolist(),
            "group": [g.tolist() for g in self.group],
            "spherical": self.spherical,
        }

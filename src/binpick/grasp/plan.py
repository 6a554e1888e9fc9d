"""Choosing a collision-free grasp: the paper's three strategies and one for any mesh (sec. 4)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from binpick.egi.attitude import Attitude
from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform
from binpick.grasp.clearance import fill_unknown, finger_clearance, hand_clearance
from binpick.grasp.configurations import (
    Configurations,
    fingers_enter_part,
    torus_configurations,
)
from binpick.grasp.exclusion import near_grasps
from binpick.grasp.gripper import Gripper
from binpick.grasp.placement import exclude_target, locate
from binpick.grasp.support import closing_support
from binpick.objects.legal_grasps import legal_grasps
from binpick.objects.model import PartModel
from binpick.prism.maps import ElevationMap
from binpick.segment.regions import Region

__all__ = ["STRATEGIES", "Grasp", "GraspPlan", "Scored", "plan"]

Strategy = Literal["simple", "ring2d", "ring3d", "antipodal"]
STRATEGIES: tuple[str, ...] = ("simple", "ring2d", "ring3d", "antipodal")
_FLIP = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Grasp:
    """One grasp configuration placed in the world, with its finger clearance.

    Attributes
    ----------
    position : (3,) ndarray
        World point midway between the two contacts, mm.
    approach : (3,) ndarray
        Unit world direction from the hand towards the part (usually downward).
    closing : (3,) ndarray
        Unit world direction along the line through the contacts.
    opening : float
        Distance between the contacts, mm.
    clearance : float
        Finger clearance, mm; positive when collision-free.
    strategy : str
    params : dict of str to float
        The configuration's parameters: ``alpha``, ``beta`` (radians) and ``grasp_class`` for the
        torus, ``pair`` and ``theta`` for a mesh.
    """

    position: NDArray[np.float64]
    approach: NDArray[np.float64]
    closing: NDArray[np.float64]
    opening: float
    clearance: float
    strategy: str
    params: dict[str, float] = field(default_factory=dict)

    @property
    def collision_free(self) -> bool:
        return self.clearance > 0

    @property
    def contacts(self) -> NDArray[np.float64]:
        """(2, 3) the two grasp points, world, mm."""
        h = self.opening / 2 * self.closing
        return np.stack([self.position - h, self.position + h])

    def to_dict(self) -> dict:
        """The grasp as ``result.json`` holds it (world mm)."""
        return {
            "position_mm": np.asarray(self.position).tolist(), "approach": np.asarray(self.approach).tolist(),
            "closing": np.asarray(self.closing).tolist(), "opening_mm": float(self.opening),
            "clearance_mm": float(self.clearance), "strategy": self.strategy,
            "params": {k: float(v) for k, v in self.params.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> Grasp:
        """The grasp of :meth:`to_dict` (a ``result.json``'s ``grasp``); a missing clearance is unknown (inf).

        Raises
        ------
        InputError
            A key is missing or holds a value of the wrong kind.
        """
        try:
            return cls(
                np.asarray(d["position_mm"], dtype=np.float64), np.asarray(d["approach"], dtype=np.float64),
                np.asarray(d["closing"], dtype=np.float64), float(d["opening_mm"]),
                float(np.inf if d.get("clearance_mm") is None else d["clearance_mm"]),
                str(d.get("strategy", "")), {str(k): float(v) for k, v in dict(d.get("params", {})).items()},
            )
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            msg = (
                f"grasp dict lacks a usable {e}; it needs 'position_mm', 'approach', 'closing' and 'opening_mm' "
                "as Grasp.to_dict() writes them"
            )
            raise InputError(msg) from e


@dataclass(frozen=True)
class Scored:
    """Every configuration a strategy considered, in the world, with its finger clearance.

    Attributes
    ----------
    configurations : Configurations
        M configurations, world frame.
    clearance : (M,) ndarray
        mm; positive when collision-free.
    strategy : str
    support : (M,) ndarray or None
        Share of each closing segment under the measured surface, on its worse side
        (:func:`binpick.grasp.support.closing_support`); None when not checked.
    """

    configurations: Configurations
    clearance: NDArray[np.float64]
    strategy: str
    support: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return len(self.clearance)

    def grasp(self, index: int) -> Grasp:
        c = self.configurations
        return Grasp(
            c.position[index].copy(), c.approach[index].copy(), c.closing[index].copy(), float(c.opening[index]),
            float(self.clearance[index]), self.strategy, {k: float(v[index]) for k, v in c.params.items()},
        )

    def to_dict(self) -> dict:
        c = self.configurations
        return {
            "position_mm": c.position.tolist(), "approach": c.approach.tolist(), "closing": c.closing.tolist(),
            "opening_mm": c.opening.tolist(), "clearance_mm": self.clearance.tolist(),
            "params": {k: v.tolist() for k, v in c.params.items()},
            **({} if self.support is None else {"support": self.support.tolist()}),
        }


@dataclass(frozen=True)
class GraspPlan:
    """The result of :func:`plan`: the best collision-free grasp and everything scored.

    Falsy, with ``best`` None and a ``reason``, when no collision-free grasp exists.

    Attributes
    ----------
    best : Grasp or None
    scored : Scored
    reason : str
        Empty on success.
    pose : RigidTransform or None
        The target's object-to-world pose used.
    gripper : Gripper or None
    """

    best: Grasp | None
    scored: Scored
    reason: str = ""
    pose: RigidTransform | None = None
    gripper: Gripper | None = None

    def __bool__(self) -> bool:
        return self.best is not None

    def to_dict(self, *, include_scored: bool = True) -> dict:
        d: dict = {
            "best": None if self.best is None else self.best.to_dict(),
            "reason": self.reason,
            "strategy": self.scored.strategy,
            "n_scored": len(self.scored),
            "pose": None if self.pose is None else self.pose.to_dict(),
            "gripper": None if self.gripper is None else self.gripper.to_dict(),
        }
        if include_scored:
            d["scored"] = self.scored.to_dict()
        return d


def _is_torus(model: PartModel) -> bool:
    return model.name == "torus" and {"major_radius", "minor_radius"} <= set(model.params)


def _object_configurations(
    model: PartModel, gripper: Gripper, strategy: str, n_alpha: int, betas: NDArray | None, friction: float,
    seed: int,
) -> Configurations:
    if strategy == "antipodal" or (strategy == "simple" and not _is_torus(model)):
        return legal_grasps(model, gripper, friction=friction, seed=seed)  # mesh_configurations, cached
    if not _is_torus(model):
        msg = f"strategy {strategy!r} models the part as a doughnut; {model.name!r} is not a torus: use 'antipodal'"
        raise InputError(msg)
    b = None if betas is None else tuple(float(x) for x in np.asarray(betas, dtype=np.float64).ravel())
    key = (json.dumps(model.spec(), sort_keys=True, default=str), gripper, strategy, n_alpha, b)
    if key not in _TORUS_CONFIGURATIONS:
        if len(_TORUS_CONFIGURATIONS) >= 32:
            _TORUS_CONFIGURATIONS.pop(next(iter(_TORUS_CONFIGURATIONS)))
        _TORUS_CONFIGURATIONS[key] = _torus_configurations(model, gripper, strategy, n_alpha, b)
    return _TORUS_CONFIGURATIONS[key]


# the torus's legal configurations in its own frame by (part, hand, strategy, sampling): the same for
# every pick of one part and hand, so made once (the finger-in-part test is a tenth of a pick otherwise)
_TORUS_CONFIGURATIONS: dict[tuple, Configurations] = {}


def _torus_configurations(
    model: PartModel, gripper: Gripper, strategy: str, n_alpha: int, betas: tuple[float, ...] | None
) -> Configurations:
    """The torus's legal configurations in its own frame, their arrays read-only (they are shared)."""
    r_big, r = model.params["major_radius"], model.params["minor_radius"]
    if strategy == "simple":
        c = torus_configurations(r_big, r, gripper, n_alpha=n_alpha, classes=(2,))
    elif strategy == "ring2d":
        c = torus_configurations(r_big, r, gripper, n_alpha=n_alpha)
    else:
        b = np.radians(np.arange(-60.0, 60.1, 7.5)) if betas is None else np.asarray(betas, dtype=np.float64)
        c = torus_configurations(r_big, r, gripper, n_alpha=n_alpha, betas=b)
    # The legal rotation is limited by the part's shape: a finger must not enter the doughnut itself
    # (a wide inner finger does not fit in the hole).
    c = c.subset(~fingers_enter_part(model.mesh, c, gripper))
    for a in (c.position, c.approach, c.closing, c.opening, *c.params.values()):
        a.setflags(write=False)
    return c


def _best_index(clearance: NDArray[np.float64], approach: NDArray[np.float64]) -> int:
    """Greatest clearance; among equal ones (e.g. all at the reach) the most nearly vertical approach."""
    top = clearance.max()
    tied = np.flatnonzero(clearance >= top - 1e-9)
    return int(tied[np.argmin(approach[tied, 2])])


def plan(
    target: Region | None,
    attitude: Attitude | None,
    elevation: ElevationMap,
    model: PartModel,
    gripper: Gripper | None = None,
    *,
    strategy: Strategy = "ring3d",
    camera: Camera | None = None,
    pose: RigidTransform | None = None,
    n_alpha: int = 72,
    betas: NDArray[np.float64] | None = None,
    max_tilt: float = np.radians(60.0),
    friction: float = 0.0,
    seed: int = 0,
    backend: str = "numba",
    exclude_own: bool = True,
    hand_sweep: float = 100.0,
    palm_height: float = 20.0,
    exclude: Sequence[Grasp] = (),
    exclude_radius: float = 6.0,
    exclude_angle: float = np.radians(25.0),
    min_support: float = 0.5,
    floor: float | None = 0.0,
    floor_tol: float = 5.0,
) -> GraspPlan:
    """A collision-free grasp of the target with the greatest finger clearance.

    Parameters
    ----------
    target : Region or None
        The target region (in ``camera``'s image). Not needed when ``pose`` is given.
    attitude : Attitude or None
        Object-to-camera rotation from EGI matching. Not needed when ``pose`` is given.
    elevation : ElevationMap
        World heights; NaN is an obstacle as tall as the highest known height around it.
    model : PartModel
    gripper : Gripper, optional
        Defaults to ``Gripper()``.
    strategy : {'simple', 'ring2d', 'ring3d', 'antipodal'}
        ``'simple'`` grips at the highest point of the target (Example 1: for the torus, the class 2
        grasp whose tube centre is highest) and only checks that one configuration. ``'ring2d'``
        searches the 2D ring model's configurations over ``alpha`` (Example 2), ``'ring3d'`` the 3D
        model's over ``alpha`` and ``beta`` (Example 3). ``'antipodal'`` searches the legal
        configurations found on the mesh (any part).
    camera : Camera, optional
        Needed with ``target`` and ``attitude`` to place the part (:func:`locate`).
    pose : RigidTransform, optional
        The target's object-to-world pose, given directly (constructed scenes, tests, ground truth).
    n_alpha : int
        Axial planes of the torus models (72 = every 5°).
    betas : (B,) ndarray, optional
        Tilts of the 3D model, radians; default every 7.5° from -60° to 60°.
    max_tilt : float
        Largest angle between the approach and straight down, radians; steeper configurations are
        not considered.
    friction : float
        Friction coefficient for the antipodal search; 0 demands collinear normals.
    seed : int
        Seeds the antipodal surface sampling.
    backend : {'numba', 'numpy'}
        Clearance kernel.
    exclude_own : bool
        Let the fingers pass beside and under the target where its placed model explains the
        elevation map (:func:`binpick.grasp.exclude_target`), instead of taking the height field
        below its surface as solid.
    hand_sweep, palm_height : float
        The hand above the fingers, swept back along the approach this far, must stay above the
        elevation map too (:func:`binpick.grasp.hand_clearance`), mm; ``hand_sweep=0`` checks the
        fingers alone, as the paper did.
    exclude : sequence of Grasp
        Grasps that failed on this pile: they and their neighbours (within ``exclude_radius`` mm and
        ``exclude_angle`` radians, :func:`binpick.grasp.exclusion.near_grasps`) are not considered, so a
        plan after a miss is another grasp or none.
    min_support : float
        Share of the closing segment, on each side of the grasp point, that must lie under the measured
        surface (:func:`binpick.grasp.support.closing_support`): a grasp whose closing line leaves the
        part as the elevation map shows it would close on air. 0 turns the check off.
    floor, floor_tol : float
        World height of the bin floor, mm: a pose whose part reaches more than ``floor_tol`` below it is
        refused (a region of the floor or a wall, placed as a part sunk into it). None turns this off.

    Returns
    -------
    GraspPlan
        Truthy with ``best`` when a collision-free configuration exists; falsy with ``reason``
        otherwise. ``scored`` holds every configuration considered with its clearance.

    Raises
    ------
    InputError
        Unknown strategy, a doughnut strategy for a part that is not a torus, no pose and no means to
        find one, or an elevation map with no known height.

    Notes
    -----
    For the torus the pose is first turned by the part's up/down symmetry so that its axis points up
    in the world; ``beta > 0`` then tilts the hand to come from above the hole, the inner finger
    going down through it (Fig. 24). Class 1 grasps are offered only to grippers that open wide
    enough; with the default gripper they are discarded, as in the paper.
    """
    if strategy not in STRATEGIES:
        msg = f"unknown strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}"
        raise InputError(msg)
    gripper = Gripper() if gripper is None else gripper
    if not isinstance(gripper, Gripper):
        msg = f"gripper must be a binpick.grasp.Gripper, got {type(gripper).__name__}"
        raise InputError(msg)
    if not isinstance(elevation, ElevationMap):
        msg = f"elevation must be an ElevationMap, got {type(elevation).__name__}; use ElevationMap.from_grid"
        raise InputError(msg)
    if not isinstance(model, PartModel):
        msg = f"model must be a PartModel (binpick.objects.torus(), ...), got {type(model).__name__}"
        raise InputError(msg)
    if not 0 < max_tilt <= np.pi / 2:
        msg = f"max_tilt must be in (0, pi/2] radians, got {max_tilt}"
        raise InputError(msg)
    if pose is None:
        if target is None or attitude is None or camera is None:
            msg = "plan needs either pose=RigidTransform(...) or target, attitude and camera to locate the part"
            raise InputError(msg)
        pose = locate(target, attitude, elevation, model, camera)
    if floor is not None:
        lowest = float(np.min(pose.apply(model.mesh.vertices)[:, 2]))
        if lowest < floor - floor_tol:
            msg = (
                f"the part placed here would reach {floor - lowest:.0f} mm below the bin floor: the target region "
                "is not a part lying on it"
            )
            return GraspPlan(None, Scored(Configurations.empty(), np.zeros(0), strategy), msg, pose, gripper)
    if _is_torus(model) and (pose.rotation @ [0.0, 0.0, 1.0])[2] < 0:
        pose = RigidTransform(pose.rotation @ _FLIP, pose.translation)
    filled = fill_unknown(elevation.grid)
    if exclude_own:
        filled = exclude_target(filled, elevation, model, pose)

    obj = _object_configurations(model, gripper, strategy, n_alpha, betas, friction, seed)
    world = obj.transformed(pose)
    empty = Scored(world.subset(np.zeros(0, dtype=np.int64)), np.zeros(0), strategy)
    if len(world) == 0:
        msg = (
            f"no legal grasp configuration of the {model.name} fits the gripper "
            f"(openings {gripper.min_opening:g}-{gripper.max_opening:g} mm "
            f"with a {gripper.clearance_margin:g} mm margin)"
        )
        return GraspPlan(None, empty, msg, pose, gripper)
    world = world.subset(world.approach[:, 2] <= -np.cos(max_tilt))
    if len(world) == 0:
        msg = f"no legal grasp configuration approaches from above within {np.degrees(max_tilt):.0f}° of vertical"
        return GraspPlan(None, empty, msg, pose, gripper)
    if len(exclude):
        world = world.subset(~near_grasps(world, exclude, radius=exclude_radius, angle=exclude_angle))
        if len(world) == 0:
            msg = f"every configuration is one of the {len(exclude)} grasps that failed here or their neighbours"
            return GraspPlan(None, empty, msg, pose, gripper)
    if strategy == "simple":
        z = np.round(world.position[:, 2], 9)
        world = world.subset(np.array([int(np.argmax(z))]))
    clearance = finger_clearance(world, elevation, gripper, backend=backend, filled=filled)
    if hand_sweep > 0:
        hand = hand_clearance(world, filled, elevation.origin, elevation.step, gripper, sweep=hand_sweep,
                              palm_height=palm_height)
        # a hand that would hit something on its way in collides, however free its fingertips are
        clearance = np.where(hand < 0, np.minimum(clearance, hand), clearance)
    support = closing_support(world, elevation)
    held = support >= min_support
    scored = Scored(world, clearance, strategy, support)
    free = clearance > 0
    if free.any() and not (free & held).any():
        msg = (
            f"the closing line of each of the {int(free.sum())} collision-free configurations leaves the measured "
            f"surface (at most {support[free].max():.0%} of a side under it, {min_support:.0%} needed): the part "
            "is not where its model was placed"
        )
        return GraspPlan(None, scored, msg, pose, gripper)
    i = _best_index(np.where(held, clearance, -np.inf) if held.any() else clearance, world.approach)
    if clearance[i] <= 0:
        g = scored.grasp(i)
        angles = [(k, v) for k, v in g.params.items() if k in ("alpha", "beta", "theta")]
        where = ", ".join(f"{k}={np.degrees(v):.1f}°" for k, v in angles)
        msg = (
            f"all {len(world)} configurations collide; the best reaches {-clearance[i]:.1f} mm into an "
            f"obstacle ({where})"
        )
        return GraspPlan(None, scored, msg, pose, gripper)
    return GraspPlan(scored.grasp(i), scored, "", pose, gripper)

"""``binpick bench grasp``: finger-clearance scoring speed, and grasp success on constructed piles.

Cases
-----
``speed/10000``
    Seconds to score 10,000 ring3d configurations of one target in a pile: the compiled kernel
    (``binpick``), its vectorised numpy reference (``numpy``) and a naive Python loop over the
    configurations (``python_loop``), all in this run.
``sim/pile``
    Piles of 10 tori dropped at random onto a 260 mm bin floor (:func:`binpick.grasp.synthetic.drop_pile`),
    until the renderer-made piles are wired in. Each strategy plans on an *estimated* elevation map
    (the true height field sampled every 2 mm, 0.5 mm noise, 3 % of cells and half of the cells just
    before a rise of more than 8 mm along the stereo baseline, x, unknown) with a perturbed pose
    (2° and 1 mm), and its chosen grasp is then checked against the TRUE 1 mm height field:
    ``collision_free_pct`` is the share of visible targets whose chosen grasp is collision-free on
    the truth, ``clearance_mm`` the mean true finger clearance of the grasps chosen, ``found_pct``
    the share of targets given a grasp at all.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from binpick.bench import record
from binpick.geometry.transforms import RigidTransform, axis_angle
from binpick.grasp.clearance import (
    FingerLattice,
    _levels,
    fill_unknown,
    finger_clearance,
    highest_obstacle_numpy,
)
from binpick.grasp.configurations import Configurations, torus_configurations
from binpick.grasp.gripper import Gripper
from binpick.grasp.placement import exclude_target
from binpick.grasp.plan import plan
from binpick.grasp.synthetic import drop_pile
from binpick.objects import PartModel, torus
from binpick.prism.maps import ElevationMap

__all__ = ["TargetOutcome", "estimate_elevation", "evaluate_target", "records"]

BENCH = "grasp"
SIZE = 260.0  # mm, the bin floor


@dataclass(frozen=True)
class TargetOutcome:
    """What one strategy did for one target.

    Attributes
    ----------
    found : bool
        The planner returned a grasp (collision-free on the estimated map).
    collision_free : bool
        That grasp is collision-free on the true height field.
    clearance : float
        Its finger clearance on the true height field, mm (NaN when nothing was found).
    """

    found: bool
    collision_free: bool
    clearance: float


def evaluate_target(
    true_heights: NDArray[np.float64],
    origin: NDArray[np.float64],
    step: float,
    estimated: ElevationMap,
    true_pose: RigidTransform,
    model: PartModel,
    gripper: Gripper,
    strategy: str,
    *,
    planning_pose: RigidTransform | None = None,
) -> TargetOutcome:
    """Plan on the estimated map and check the chosen grasp against the true height field.

    Parameters
    ----------
    true_heights : (Ny, Nx) ndarray
        The TRUE world height grid, mm (finite).
    origin : (2,) ndarray
        World ``(x, y)`` of its cell ``(0, 0)``, mm.
    step : float
        Its cell size, mm.
    estimated : ElevationMap
        What the planner sees.
    true_pose : RigidTransform
        The target's true object-to-world pose.
    model : PartModel
    gripper : Gripper
    strategy : str
    planning_pose : RigidTransform, optional
        The pose the planner is given (the estimate); defaults to ``true_pose``.
    """
    p = plan(None, None, estimated, model, gripper, strategy=strategy,
             pose=true_pose if planning_pose is None else planning_pose)
    if not p:
        return TargetOutcome(False, False, float("nan"))
    b = p.best
    conf = Configurations(b.position[None], b.approach[None], b.closing[None], np.array([b.opening]))
    truth = ElevationMap.from_grid(true_heights, origin, step)
    heights = exclude_target(np.asarray(true_heights, dtype=np.float64), truth, model, true_pose)
    c = float(finger_clearance(conf, truth, gripper, filled=heights)[0])
    return TargetOutcome(True, c > 0, c)


def estimate_elevation(truth: ElevationMap, rng: np.random.Generator, *, every: int = 2, noise: float = 0.5,
                       dropout: float = 0.03) -> ElevationMap:
    """A stereo-like estimate of a true height field: coarser, noisy, with unknown cells (NaN)."""
    g = np.asarray(truth.grid, dtype=np.float64)[::every, ::every].copy()
    # Stereo with a baseline along x loses the low cells just before a rise in +x (occlusion).
    steep = np.zeros(g.shape, dtype=bool)
    steep[:, :-1] = np.diff(g, axis=1) > 8.0
    g += rng.normal(0.0, noise, g.shape)
    g[(rng.random(g.shape) < dropout) | (steep & (rng.random(g.shape) < 0.5))] = np.nan
    return ElevationMap.from_grid(g, truth.origin, truth.step * every)


def _perturb(pose: RigidTransform, rng: np.random.Generator, deg: float, mm: float) -> RigidTransform:
    axis = rng.normal(size=3)
    d = rng.normal(size=3)
    rot = axis_angle(axis, np.radians(deg)) @ pose.rotation
    return RigidTransform(rot, pose.translation + mm * d / np.linalg.norm(d))


def _naive_loop(heights, origin, step, configs: Configurations, gripper: Gripper) -> NDArray:
    """The baseline: the numpy reference called once per configuration, in a Python loop."""
    lat = FingerLattice.for_grid(gripper, step)
    reach = gripper.finger_length
    out = np.empty(len(configs))
    for m in range(len(configs)):
        one = slice(m, m + 1)
        out[m] = -highest_obstacle_numpy(
            heights, origin, step, configs.position[one], configs.approach[one], configs.closing[one],
            configs.opening[one], lat.c, lat.w, reach, _levels(configs.approach[one], reach, step),
        )[0]
    return out


def _speed_records(quick: bool) -> Iterator[dict]:
    model = torus()
    gripper = Gripper()
    pile = drop_pile(model, 10, seed=7, size=SIZE, step=1.0)
    tilts = [np.degrees(np.arccos(abs(p.rotation[2, 2]))) for p in pile.poses]
    k = int(np.argmin(np.where(pile.visible > 0.5, tilts, np.inf)))
    pose = pile.poses[k]
    if pose.rotation[2, 2] < 0:
        pose = RigidTransform(pose.rotation @ np.diag([1.0, -1.0, -1.0]), pose.translation)
    elev = estimate_elevation(pile.elevation, np.random.default_rng(0))
    configs = torus_configurations(30.0, 10.0, gripper, n_alpha=400, betas=np.radians(np.linspace(-60, 60, 25)),
                                   classes=(2,)).transformed(pose)
    configs = configs.subset(np.flatnonzero(configs.approach[:, 2] < -1e-6)[:10_000])
    case = f"speed/{len(configs)}"
    filled = fill_unknown(elev.grid)
    finger_clearance(configs.subset(np.arange(10)), elev, gripper, filled=filled)  # compile outside the timing

    def best_of(fn, n):
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    t_numba, a = best_of(lambda: finger_clearance(configs, elev, gripper, filled=filled), 5)
    yield record(BENCH, case, "binpick", "seconds", t_numba)
    t_np, b = best_of(
        lambda: finger_clearance(configs, elev, gripper, backend="numpy", filled=filled), 1 if quick else 3
    )
    yield record(BENCH, case, "numpy", "seconds", t_np)
    t_loop, c = best_of(lambda: _naive_loop(filled, elev.origin, elev.step, configs, gripper), 1)
    yield record(BENCH, case, "python_loop", "seconds", t_loop)
    if not (np.allclose(a, b) and np.allclose(a, c)):
        msg = "the clearance kernels disagree; the speed figures are not comparable"
        raise RuntimeError(msg)


def _pile_records(quick: bool) -> Iterator[dict]:
    model = torus()
    gripper = Gripper()
    strategies = ("simple", "ring2d", "ring3d")
    outcomes: dict[str, list[TargetOutcome]] = {s: [] for s in strategies}
    n_piles = 2 if quick else 10
    for seed in range(n_piles):
        rng = np.random.default_rng(1000 + seed)
        pile = drop_pile(model, 10, seed=rng, size=SIZE, step=1.0)
        est = estimate_elevation(pile.elevation, rng)
        truth = np.asarray(pile.elevation.grid, dtype=np.float64)
        for k, pose in enumerate(pile.poses):
            if pile.visible[k] < 0.6:
                continue
            guess = _perturb(pose, rng, 2.0, 1.0)
            for s in strategies:
                outcomes[s].append(evaluate_target(truth, pile.elevation.origin, pile.elevation.step, est, pose,
                                                   model, gripper, s, planning_pose=guess))
    for s in strategies:
        o = outcomes[s]
        n = max(len(o), 1)
        found = [x for x in o if x.found]
        yield record(BENCH, "sim/pile", s, "collision_free_pct", 100.0 * sum(x.collision_free for x in o) / n)
        yield record(BENCH, "sim/pile", s, "found_pct", 100.0 * len(found) / n)
        yield record(BENCH, "sim/pile", s, "clearance_mm",
                     float(np.mean([x.clearance for x in found])) if found else float("nan"))


def records(*, quick: bool = False) -> Iterator[dict]:
    """The grasp benchmark's figures (see the module docstring)."""
    yield from _speed_records(quick)
    yield from _pile_records(quick)

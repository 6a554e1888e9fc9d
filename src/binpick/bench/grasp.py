"""``binpick bench grasp``: finger-clearance scoring speed, and grasp success on constructed piles.

Cases
-----
``speed/10000``
    Seconds to score 10,000 ring3d configurations of one target in a pile: the compiled kernel
    (``binpick``), its vectorised numpy reference (``numpy``) and a naive Python loop over the
    configurations (``python_loop``), all in this run.
``sim/pile/constructed``
    Piles of 10 tori dropped at random onto a 260 mm bin floor (:func:`binpick.bench.constructed_piles.drop_pile`),
    no rendering. Each strategy plans on an *estimated* elevation map
    (the true height field sampled every 2 mm, 0.5 mm noise, 3 % of cells and half of the cells just
    before a rise of more than 8 mm along the stereo baseline, x, unknown) with a perturbed pose
    (2° and 1 mm), and its chosen grasp is then checked against the TRUE 1 mm height field:
    ``collision_free_pct`` is the share of visible targets whose chosen grasp is collision-free on
    the truth, ``clearance_mm`` the mean true finger clearance of the grasps chosen, ``found_pct``
    the share of targets given a grasp at all.
``sim/pile``
    :func:`scene_records` on the rendered piles of :mod:`binpick.bench.scenes`: the pipeline
    (:func:`binpick.pipeline.run`, default configuration) gives the target, its estimated pose and the
    PRISM elevation map; each strategy plans on that map with that pose and its chosen grasp is checked
    against the TRUE world height grid of the scene (:func:`true_height_grid`: the parts and the bin ray
    cast straight down every 1 mm). One target per pile, counted only when the pipeline's target region
    is one real part (at least 95 % of its pixels) and it has a pose; ``targets`` is how many were counted.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from binpick.bench import record
from binpick.bench.constructed_piles import drop_pile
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
from binpick.io.scene import Scene
from binpick.objects import PartModel, torus
from binpick.prism.maps import ElevationMap

__all__ = ["TargetOutcome", "estimate_elevation", "evaluate_target", "records", "scene_records", "true_height_grid"]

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
    yield from _outcome_records("sim/pile/constructed", outcomes)


def _outcome_records(case: str, outcomes: dict[str, list[TargetOutcome]]) -> Iterator[dict]:
    for s, o in outcomes.items():
        n = max(len(o), 1)
        found = [x for x in o if x.found]
        yield record(BENCH, case, s, "collision_free_pct", 100.0 * sum(x.collision_free for x in o) / n)
        yield record(BENCH, case, s, "found_pct", 100.0 * len(found) / n)
        yield record(BENCH, case, s, "clearance_mm",
                     float(np.mean([x.clearance for x in found])) if found else float("nan"))


def true_height_grid(scene: Scene, *, step: float = 1.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The TRUE world height grid of a simulated scene: its parts and bin ray cast straight down.

    Parameters
    ----------
    scene : Scene
        With ground-truth ``parts`` and ``meta['bin']``.
    step : float
        Cell size, mm.

    Returns
    -------
    heights : (Ny, Nx) ndarray
        Highest surface z in each cell centre's vertical line, mm, over the bin and its walls (finite).
    origin : (2,) ndarray
        World ``(x, y)`` of cell ``(0, 0)``, mm (rows run along y).
    """
    from binpick.objects import from_spec
    from binpick.sim import Bin
    from binpick.sim.world import WorldGeometry, bin_meshes

    b = Bin.from_dict(scene.meta["bin"])
    geo = [(m, 0, False) for m in bin_meshes(b)]
    for p in scene.parts:
        mesh = from_spec(p["model"]).mesh.copy()
        mesh.apply_transform(RigidTransform.from_dict(p["pose"]).matrix())
        geo.append((mesh, int(p["id"]), False))
    world = WorldGeometry(geo)
    lx, ly, h = b.size
    half = np.array([lx / 2 + b.wall, ly / 2 + b.wall])
    xs = np.arange(-half[0], half[0] + 1e-9, step)
    ys = np.arange(-half[1], half[1] + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, h + 1000.0)], 1)  # far above walls and parts
    hits = world.cast(origins, np.broadcast_to([0.0, 0.0, -1.0], origins.shape).copy())
    z = np.where(hits.hit, hits.point[:, 2], 0.0).reshape(gx.shape)
    return z, np.array([xs[0], ys[0]])


def scene_records(
    rendered: list[Scene],
    *,
    case: str = "sim/pile",
    strategies: tuple[str, ...] = ("simple", "ring2d", "ring3d"),
) -> Iterator[dict]:
    """Per strategy, the grasp chosen on the pipeline's estimate, checked on the true height grid.

    Parameters
    ----------
    rendered : list of Scene
        Rendered piles with ground truth (:func:`binpick.sim.make_scene`).
    case : str
    strategies : tuple of str

    Yields
    ------
    dict
        ``collision_free_pct``, ``found_pct`` and ``clearance_mm`` per strategy (see
        :func:`evaluate_target`), and ``targets`` (method ``binpick``): how many targets were scored.
    """
    from binpick.eval import pick_errors
    from binpick.objects import from_spec
    from binpick.pipeline import Config
    from binpick.pipeline import run as run_pipeline

    cfg = Config()
    gripper = Gripper(cfg.grasp.finger_width, cfg.grasp.finger_thickness, cfg.grasp.finger_length,
                      cfg.grasp.min_opening, cfg.grasp.max_opening, cfg.grasp.clearance_margin)
    outcomes: dict[str, list[TargetOutcome]] = {s: [] for s in strategies}
    for scene in rendered:
        result = run_pipeline(scene, cfg)
        errors = pick_errors(result, scene)
        k = int(errors.get("target_part", 0))
        if k <= 0 or errors.get("target_purity_pct", 0.0) < 95.0 or result.pose is None:
            continue
        part = next(p for p in scene.parts if int(p["id"]) == k)
        model = from_spec(part["model"])
        true_pose = RigidTransform.from_dict(part["pose"])
        guess = RigidTransform.from_dict(result.pose)
        heights, origin = true_height_grid(scene)
        for s in strategies:
            outcomes[s].append(evaluate_target(heights, origin, 1.0, result.intermediates.elevation, true_pose,
                                               model, gripper, s, planning_pose=guess))
    yield record(BENCH, case, "binpick", "targets", len(next(iter(outcomes.values()))))
    yield from _outcome_records(case, outcomes)


def records(*, quick: bool = False) -> Iterator[dict]:
    """The grasp benchmark's figures (see the module docstring)."""
    from binpick.bench.scenes import scenes

    yield from _speed_records(quick)
    yield from _pile_records(quick)
    yield from scene_records([sc for _, sc in scenes(quick=quick, kind="pile")])

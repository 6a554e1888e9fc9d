"""One evaluation task: a simulated pile, the pipeline for each strategy, and the pick executed in MuJoCo."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Attempt",
    "EvalSpec",
    "clear_bin",
    "evaluate_scene",
    "moved_to",
    "options_text",
    "pick_attempt",
    "pile_from_state",
    "pile_state",
    "replay",
    "setup_key",
]


def options_text(options: dict) -> str:
    """Pipeline options as one sorted ``key=value,...`` string, as the results files record them."""
    return ",".join(f"{k}={v}" for k, v in sorted(options.items()))


def setup_key(spec: EvalSpec) -> str:
    """Fingerprint of everything a run's rows depend on but the seed and the strategy.

    The part model, the rendering and the *whole* pipeline configuration — binpick's defaults with the
    run's options applied — so that a results file made before a default changed is not resumed as if
    it were the same run (the ``options`` column records only what was set).

    Returns
    -------
    str
        12 hexadecimal digits.
    """
    from binpick.pipeline import Config

    config = Config().replace(**spec.options).to_dict()
    config.get("grasp", {}).pop("strategy", None)  # each row's own
    setup = {"model": spec.model, "rig": spec.rig_kwargs(), "config": config}
    if spec.calibrated:  # only then, so that the fingerprints of runs with the simulator's cameras stand
        setup["calibrated"] = True
    text = json.dumps(setup, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class EvalSpec:
    """What one evaluation run covers.

    Attributes
    ----------
    strategies : tuple of str
        Grasp strategies compared on every scene (``simple``, ``ring2d``, ``ring3d``, ``antipodal``).
    model : str
        Part model of the piles.
    width, height, spp : int
        Rendering; the default is the demo's size with fewer samples per pixel.
    rig : dict
        Other :class:`~binpick.sim.RigSettings` fields.
    options : dict
        Pipeline options by dotted name, applied to every strategy.
    """

    strategies: tuple[str, ...] = ("simple", "ring2d", "ring3d")
    model: str = "torus"
    width: int = 640
    height: int = 480
    spp: int = 16
    rig: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    """Pipeline options by dotted name (``{"segment.max_targets": 1}``), as ``binpick run`` flags."""
    calibrated: bool = False
    """Plan with cameras calibrated from each pile's rendered boards and the robot base from its hand-eye
    views, and execute as the robot takes the grasp (:mod:`binpick.eval.calibrated`)."""

    def __post_init__(self) -> None:
        # an unknown part is refused here, before any scene runs (each would record the same error)
        from binpick.objects import get
        from binpick.sim.scene import expand_mix

        mix = expand_mix(self.model)
        for name in dict.fromkeys([mix] if isinstance(mix, str) else mix):
            get(name)

    def rig_kwargs(self) -> dict:
        return {"width": self.width, "height": self.height, "spp": self.spp, **self.rig}


def evaluate_scene(seed: int, n_objects: int, spec: EvalSpec) -> list[dict]:
    """Generate the scene of ``seed``, plan with every strategy, execute each plan; one row per strategy.

    Each row holds the scene (seed, objects), the strategy, whether a target and a grasp were found,
    the pick's outcome in physics (lifted, collided before closing), the errors against ground truth
    (the pipeline's, ``err_*``, and the executed grasp's, :func:`~binpick.eval.attempt.attempt_errors`,
    with ``why`` it failed) and the stage times. Plain values only, so rows go straight into a table.
    """
    from binpick.eval.attempt import attempt_errors, explain
    from binpick.eval.calibrated import view_columns
    from binpick.eval.metrics import pick_errors
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
    from binpick.sim import execute, make_scene

    t0 = time.perf_counter()
    scene = make_scene(
        seed, n_objects, spec.model, interreflection=False, boards=spec.calibrated, **spec.rig_kwargs()
    )
    render_s = time.perf_counter() - t0
    cfg0 = Config().replace(**spec.options) if spec.options else Config()
    # --calibrated: the pipeline sees the cameras a real cell would have; the truth stays the simulator's
    view, cell = _first_view(scene, spec)
    cal = cell.calibration if cell else None
    seen = view_columns(scene, cal)
    tables = Tables(calibrate_photometric(view, cfg0), calibrate_stereo(view))
    setup = setup_key(spec)
    rows = []
    for strategy in spec.strategies:
        cfg = cfg0.replace(**{"grasp.strategy": strategy})
        result = run(view, cfg, tables=tables, calibration=cal)
        errors = pick_errors(result, scene)
        row: dict = {
            "seed": seed,
            "objects": n_objects,
            "strategy": strategy,
            "model": spec.model,
            "target_found": result.target is not None,
            "grasp_found": bool(result.ok),
            "reason": result.reason,
            "render_s": render_s,
            "options": options_text(spec.options),
            "rig": options_text(spec.rig),
            "setup": setup,
            **seen,
        }
        row.update({f"err_{k}": float(v) for k, v in errors.items()})
        row.update({f"t_{k}": float(v) for k, v in result.timings.items()})
        if result.ok:
            plan = result.intermediates.plan
            target_id = int(errors.get("target_part", 0)) or None
            grasp = cell.executed(plan.best) if cell else plan.best  # misplaced by a calibrated robot base's error
            out = execute(scene, grasp, gripper=plan.gripper, target_id=target_id, seed=seed)
            row.update(
                lifted=bool(out.lifted),
                collided=bool(out.collided_before_close),
                picked_part=int(out.target_id),
                pick_reason=out.reason,
                clearance_mm=float(plan.best.clearance),
            )
            more = attempt_errors(grasp, scene, out, plan.gripper, target_part=int(errors.get("target_part", 0)))
            row.update({k: v for k, v in more.items() if k != "picked_part"})
        else:
            row.update(lifted=False, collided=False, picked_part=0, pick_reason="no grasp", clearance_mm=np.nan)
        row["why"] = explain({**row, "reason": row["pick_reason"]})
        rows.append(row)
    return rows


def pile_state(pile) -> dict:
    """A pile as JSON: its bin, part models, parts' poses, seed and settle report (:func:`pile_from_state`)."""
    return {
        "bin": pile.bin.to_dict(),
        "models": [m.spec() for m in pile.models],
        "parts": [p.to_dict() for p in pile.parts],
        "seed": int(pile.seed),
        "settle": pile.settle.to_dict(),
    }


def pile_from_state(state: dict):
    """The pile :func:`pile_state` wrote."""
    from binpick.objects import from_spec
    from binpick.sim.mjcf import Bin
    from binpick.sim.pile import Pile, PlacedPart, SettleReport

    return Pile(
        Bin.from_dict(state["bin"]), tuple(from_spec(m) for m in state["models"]),
        tuple(PlacedPart.from_dict(p) for p in state["parts"]), int(state["seed"]), SettleReport(**state["settle"]),
    )


def moved_to(pile, outcome):
    """The pile with every part where a pick (:class:`~binpick.sim.PickOutcome`) left it, none removed."""
    from binpick.sim.pile import Pile, PlacedPart

    poses = outcome.part_poses
    parts = tuple(PlacedPart(p.model, poses.get(k + 1, p.pose)) for k, p in enumerate(pile.parts))
    return Pile(pile.bin, pile.models, parts, pile.seed, pile.settle)


@dataclass
class Attempt:
    """One pick of a clearing run: the view of the bin, the pipeline's result, the execution and its row."""

    scene: object
    result: object
    outcome: object | None
    row: dict


def pick_attempt(
    pile, scene, tables, cfg, *, attempt: int, seed: int, excluded: tuple = (), render: bool = False, cell=None
) -> Attempt:
    """Plan on the images of ``pile``, execute the grasp on it, measure both against the truth.

    ``excluded`` are grasps that failed on this pile: the planner leaves them and their neighbours
    out (:func:`binpick.grasp.plan`'s ``exclude``). The row holds ``attempt``, ``parts_left``,
    ``lifted``, ``collided`` (before closing), ``part`` (the part the hand went for, 0 without a
    grasp), ``clearance_mm``, ``reason`` (why it failed: the pick's outcome, or the pipeline's when it
    found no grasp; empty when lifted), ``excluded`` (how many failed grasps the plan avoided), the
    pipeline's errors against the truth (``err_*``, :func:`~binpick.eval.metrics.pick_errors`), the
    execution's (:func:`~binpick.eval.attempt.attempt_errors`) and ``why`` (the failure the columns
    explain, :func:`~binpick.eval.attempt.explain`).

    ``cell`` (a :class:`~binpick.eval.calibrated.CalibratedCell`, with ``scene`` its view): the pipeline
    plans with its calibration and the grasp is executed where its robot takes it.
    """
    from binpick.eval.attempt import attempt_errors, explain
    from binpick.eval.metrics import pick_errors
    from binpick.pipeline import run
    from binpick.sim import execute

    result = run(scene, cfg, tables=tables, exclude=excluded, calibration=cell.calibration if cell else None)
    row: dict = {"attempt": attempt, "parts_left": len(pile.parts), "excluded": len(excluded)}
    errors = pick_errors(result, scene)
    outcome = None
    if result.ok:
        gp = result.intermediates.plan
        grasp = cell.executed(gp.best) if cell else gp.best
        # judged on the part the target region is (the truth's): the hand's centre between the contacts can
        # lie nearer a neighbour's surface than the target's (a cylinder gripped across its diameter)
        target_id = int(errors.get("target_part", 0)) or None
        outcome = execute(pile, grasp, gripper=gp.gripper, target_id=target_id, seed=seed, render=render)
        row.update(
            lifted=bool(outcome.lifted), collided=bool(outcome.collided_before_close), part=int(outcome.target_id),
            clearance_mm=float(gp.best.clearance), reason=outcome.reason,
        )
        more = attempt_errors(grasp, scene, outcome, gp.gripper, target_part=int(errors.get("target_part", 0)))
    else:
        row.update(lifted=False, collided=False, part=0, clearance_mm=np.nan, reason=result.reason or "no grasp")
        more = {}
    row.update({f"err_{k}": float(v) for k, v in errors.items()})
    row.update(more)
    row["why"] = explain(row)
    return Attempt(scene, result, outcome, row)


def clear_bin(
    seed: int,
    n_objects: int,
    spec: EvalSpec,
    *,
    strategy: str = "ring3d",
    max_failures: int = 3,
    stop_before: int | None = None,
) -> dict:
    """Pick until the bin is empty or ``max_failures`` picks in a row fail; re-image after every pick.

    A lifted part leaves the bin; the rest stay where the physics left them. The calibration sets are
    rendered once: the rig does not move. A grasp that fails is not sent again: until a part is lifted
    (the pile changes), the planner leaves every failed grasp and its neighbours out. With
    ``spec.calibrated`` the first view also renders the board sets; the cell is calibrated from them once
    (:class:`~binpick.eval.calibrated.CalibratedCell`) and every view is planned with that calibration.

    Parameters
    ----------
    stop_before : int, optional
        Stop before this attempt (its pile state is still recorded): the start of a replay.

    Returns
    -------
    dict
        ``picked`` parts, ``attempts``, ``clearing_pct`` (share of the parts removed), ``log``, one row
        per attempt (:func:`pick_attempt`), and ``states``, the pile before each attempt
        (:func:`pile_state`, with ``attempt``, ``render_seed`` and the ``excluded`` grasps) from which
        :func:`replay` repeats that attempt.
    """
    from binpick.eval.calibrated import view_columns
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo
    from binpick.sim import RigSettings, make_pile, remove_part, render_pile

    settings = RigSettings.from_dict({**RigSettings().to_dict(), **spec.rig_kwargs()})
    pile = make_pile(n_objects, spec.model, seed=seed)
    scene, cell = _first_view(render_pile(pile, settings, seed=seed, interreflection=False, **_boards(spec)), spec)
    seen = view_columns(scene, cell.calibration) if cell else {}
    tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))
    cfg = Config().replace(**{**spec.options, "grasp.strategy": strategy})
    attempts, states, picked, failures, k = [], [], 0, 0, 0
    failed: list = []  # grasps that missed on the pile as it is now
    while pile.parts and failures < max_failures:
        states.append({"attempt": k, "render_seed": seed + k, "excluded": [g.to_dict() for g in failed],
                       **pile_state(pile)})
        if stop_before is not None and k >= stop_before:
            break
        done = pick_attempt(pile, scene, tables, cfg, attempt=k, seed=seed + k, excluded=tuple(failed), cell=cell)
        lifted = bool(done.row["lifted"])
        attempts.append({**done.row, **seen})
        if lifted:
            pile = remove_part(pile, done.outcome.target_id, outcome=done.outcome)
            failed = []
        elif done.outcome is not None:
            # a real cell's pile is where the failed pick left it; the grasp is not sent again
            pile = moved_to(pile, done.outcome)
            failed.append(done.result.intermediates.plan.best)
        picked += lifted
        failures = 0 if lifted else failures + 1
        k += 1
        if pile.parts:
            scene = render_pile(pile, settings, seed=seed + k, calibration=False, interreflection=False)
            scene = cell.view(scene) if cell else scene
    return {
        "seed": seed,
        "objects": n_objects,
        "strategy": strategy,
        "model": spec.model,
        "options": options_text(spec.options),
        "rig": options_text(spec.rig),
        "setup": setup_key(spec),
        "picked": picked,
        "attempts": len(attempts),
        "clearing_pct": 100.0 * picked / n_objects,
        "log": attempts,
        "states": states,
    }


def replay(seed: int, n_objects: int, spec: EvalSpec, state: dict, *, strategy: str = "ring3d",
           render: bool = True) -> Attempt:
    """Repeat one attempt of a clearing run from the pile state recorded before it.

    The calibration is rendered again from the bin's first view (seed ``seed``), as the run did; the
    attempt's view from ``state`` with its ``render_seed``; the plan avoids the grasps that had failed
    before it (``state['excluded']``). The same machine and versions give the same attempt.

    Parameters
    ----------
    state : dict
        One of :func:`clear_bin`'s ``states``.
    render : bool
        Render the execution's frames for the report.
    """
    from binpick.grasp import Grasp
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo
    from binpick.sim import RigSettings, make_pile, render_pile

    settings = RigSettings.from_dict({**RigSettings().to_dict(), **spec.rig_kwargs()})
    first, cell = _first_view(render_pile(make_pile(n_objects, spec.model, seed=seed), settings, seed=seed,
                                          interreflection=False, **_boards(spec)), spec)
    tables = Tables(calibrate_photometric(first), calibrate_stereo(first))
    pile = pile_from_state(state)
    k = int(state["attempt"])
    scene = first if k == 0 else render_pile(pile, settings, seed=int(state["render_seed"]), calibration=False,
                                             interreflection=False)
    scene = cell.view(scene) if cell and k else scene
    cfg = Config().replace(**{**spec.options, "grasp.strategy": strategy})
    excluded = tuple(Grasp.from_dict(g) for g in state.get("excluded", []))
    return pick_attempt(pile, scene, tables, cfg, attempt=k, seed=seed + k, excluded=excluded, render=render,
                        cell=cell)


def _boards(spec: EvalSpec) -> dict:
    # asked only when calibrated, so that a run without boards renders as it always has
    return {"boards": True} if spec.calibrated else {}


def _first_view(scene, spec: EvalSpec):
    """A bin's first view as the pipeline sees it, and the calibrated cell (None unless ``spec.calibrated``)."""
    from binpick.eval.calibrated import CalibratedCell

    return CalibratedCell.from_scene(scene) if spec.calibrated else (scene, None)

"""One evaluation task: a simulated pile, the pipeline for each strategy, and the pick executed in MuJoCo."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["EvalSpec", "clear_bin", "evaluate_scene", "options_text", "setup_key"]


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
    text = json.dumps({"model": spec.model, "rig": spec.rig_kwargs(), "config": config}, sort_keys=True, default=str)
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

    def rig_kwargs(self) -> dict:
        return {"width": self.width, "height": self.height, "spp": self.spp, **self.rig}


def evaluate_scene(seed: int, n_objects: int, spec: EvalSpec) -> list[dict]:
    """Generate the scene of ``seed``, plan with every strategy, execute each plan; one row per strategy.

    Each row holds the scene (seed, objects), the strategy, whether a target and a grasp were found,
    the pick's outcome in physics (lifted, collided before closing), the errors against ground truth
    and the stage times. Plain values only, so rows go straight into a table.
    """
    from binpick.eval.metrics import pick_errors
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
    from binpick.sim import execute, make_scene

    t0 = time.perf_counter()
    scene = make_scene(seed, n_objects, spec.model, interreflection=False, **spec.rig_kwargs())
    render_s = time.perf_counter() - t0
    cfg0 = Config().replace(**spec.options) if spec.options else Config()
    tables = Tables(calibrate_photometric(scene, cfg0), calibrate_stereo(scene))
    setup = setup_key(spec)
    rows = []
    for strategy in spec.strategies:
        cfg = cfg0.replace(**{"grasp.strategy": strategy})
        result = run(scene, cfg, tables=tables)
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
            "setup": setup,
        }
        row.update({f"err_{k}": float(v) for k, v in errors.items()})
        row.update({f"t_{k}": float(v) for k, v in result.timings.items()})
        if result.ok:
            plan = result.intermediates.plan
            target_id = int(errors.get("target_part", 0)) or None
            out = execute(scene, plan, target_id=target_id, seed=seed)
            row.update(
                lifted=bool(out.lifted),
                collided=bool(out.collided_before_close),
                picked_part=int(out.target_id),
                pick_reason=out.reason,
                clearance_mm=float(result.grasp.clearance),
            )
        else:
            row.update(lifted=False, collided=False, picked_part=0, pick_reason="no grasp", clearance_mm=np.nan)
        rows.append(row)
    return rows


def clear_bin(seed: int, n_objects: int, spec: EvalSpec, *, strategy: str = "ring3d", max_failures: int = 3) -> dict:
    """Pick until the bin is empty or ``max_failures`` picks in a row fail; re-image after every pick.

    A lifted part leaves the bin; the rest stay where the physics left them. The calibration sets are
    rendered once: the rig does not move.

    Returns
    -------
    dict
        ``picked`` parts, ``attempts``, ``clearing_pct`` (share of the parts removed) and ``log``, one dict
        per attempt: ``attempt`` (from 0), ``parts_left`` (in the bin before it), ``lifted``, ``collided``
        (before closing), ``part`` (the part picked, 0 without a grasp), ``clearance_mm`` and ``reason``
        (why it failed: the pick's outcome, or the pipeline's when it found no grasp; empty when lifted).
    """
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
    from binpick.sim import RigSettings, execute, make_pile, remove_part, render_pile

    settings = RigSettings.from_dict({**RigSettings().to_dict(), **spec.rig_kwargs()})
    pile = make_pile(n_objects, spec.model, seed=seed)
    scene = render_pile(pile, settings, seed=seed, interreflection=False)
    tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))
    cfg = Config().replace(**{**spec.options, "grasp.strategy": strategy})
    attempts, picked, failures, k = [], 0, 0, 0
    while pile.parts and failures < max_failures:
        result = run(scene, cfg, tables=tables)
        lifted = False
        row = {"attempt": k, "parts_left": len(pile.parts)}
        if result.ok:
            out = execute(pile, result.intermediates.plan, seed=seed + k)
            lifted = bool(out.lifted)
            row.update(
                lifted=lifted, collided=bool(out.collided_before_close), part=int(out.target_id),
                clearance_mm=float(result.grasp.clearance), reason=out.reason,
            )
            pile = remove_part(pile, out.target_id, outcome=out) if lifted else pile
        else:
            row.update(lifted=False, collided=False, part=0, clearance_mm=np.nan, reason=result.reason or "no grasp")
        attempts.append(row)
        picked += lifted
        failures = 0 if lifted else failures + 1
        k += 1
        if pile.parts:
            scene = render_pile(pile, settings, seed=seed + k, calibration=False, interreflection=False)
    return {
        "seed": seed,
        "objects": n_objects,
        "strategy": strategy,
        "model": spec.model,
        "options": options_text(spec.options),
        "setup": setup_key(spec),
        "picked": picked,
        "attempts": len(attempts),
        "clearing_pct": 100.0 * picked / n_objects,
        "log": attempts,
    }

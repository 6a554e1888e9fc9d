"""Do PRISM's remaining errors cost picks? The evaluation's "no grasp" piles planned again on a truer map.

Run: ``.venv/bin/python docs/experiments/stereo_in_picks.py`` (renders each pile, about a minute each).

For each pile where the evaluation found no collision-free grasp — ``ring2d`` in the paper's configuration
(one target, photometric stereo alone; ``eval/piles10-paper``) and ``ring2d`` seed 116 with binpick's
defaults (``eval/piles10``) — it runs the pipeline as the evaluation does, then plans the grasp of the
same target, with the same attitude, on the elevation map made from the *true* disparity through the
same height tables (and the same bin walls): what a perfect matcher would have given the planner.
"""

from __future__ import annotations

import numpy as np

from binpick import grasp
from binpick.bench.stereo import true_disparity
from binpick.eval import EvalSpec
from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
from binpick.pipeline.run import _gripper, _strategy, with_bin_walls
from binpick.prism import DisparityMap
from binpick.sim import make_scene

PAPER = {"segment.max_targets": 1, "segment.stereo_normals": False}
CASES = [(seed, PAPER, "the paper's configuration") for seed in (18, 19, 22, 27, 62)] + [(116, {}, "defaults")]


def main() -> None:
    spec = EvalSpec()
    for seed, options, label in CASES:
        scene = make_scene(seed, 10, spec.model, interreflection=False, **spec.rig_kwargs())  # as evaluate_scene
        cfg = Config().replace(**{**options, "grasp.strategy": "ring2d"})
        tables = Tables(calibrate_photometric(scene, cfg), calibrate_stereo(scene))
        result = run(scene, cfg, tables=tables)
        inter = result.intermediates
        target, attitude = inter.target, inter.attitude
        print(f"seed {seed} ({label}): {result.reason or 'a grasp'}")
        if target is None or not attitude:
            continue
        disp = inter.disparity
        td = true_disparity(scene).astype(np.float32)
        truth = DisparityMap(
            np.nan_to_num(td), disp.vertical, disp.quality, np.isfinite(td), "", disp.grid, disp.distinctiveness
        )
        bin_spec = scene.meta.get("bin")
        maps = {
            "PRISM's map": with_bin_walls(inter.elevation, bin_spec),
            "map of the true disparity": with_bin_walls(
                tables.heights.elevation(truth, grid_step=cfg.stereo.grid_step, camera=scene.cameras["stereo/left"]),
                bin_spec,
            ),
        }
        model = inter.model
        for name, elevation in maps.items():
            plan = grasp.plan(
                target, attitude, elevation, model, _gripper(cfg), strategy=_strategy(cfg, model),
                camera=inter.camera, friction=cfg.grasp.friction,
            )
            print(f"  first target on {name:26s} {'collision-free grasp' if plan else plan.reason}")


if __name__ == "__main__":
    main()

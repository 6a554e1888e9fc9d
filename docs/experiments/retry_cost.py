"""What a right surface fit and a wrong one cost on rendered brackets: the surface fit's ``retry_cost``.

Question: the surface fit (:func:`binpick.egi.fit_surface`) searches again from the cube's 24 rotations when
its best fit costs more than ``retry_cost`` mm². The threshold should sit above what a fit that settled
on the true attitude costs and below what one that settled on a wrong attitude costs. What do they cost
on rendered piles, with the pipeline's own target, stereo points and free-space test?

Command: ``PYTHONPATH=src python docs/experiments/retry_cost.py`` (five piles of eight brackets, seeds 1-5,
640 × 480 at 8 samples a pixel, as ``binpick sim --model bracket --objects 8 --spp 8``). For each pile the
pipeline picks its target; the target part's true pose is turned by each of the cube's 24 rotations and
fitted from there alone (no retry). A fit within 10° of the truth (modulo the part's symmetry) is right.
Printed: each pile's right fits' costs and the cheapest wrong one, then the ranges over all piles.

Answer (this machine, one run): the fits that settle right cost 0.68-2.42 mm² (1, 1, 1, 2 and 3 of the 24
starts on seeds 1-5: 1.19; 0.80; 1.96; 0.68 and 1.85; 2.39-2.42); the cheapest wrong settling on each pile
costs 1.31, 1.55, 3.43, 1.65 and 3.04 mm². Right and wrong overlap between 1.31 and 2.42: no threshold
separates them on every pile, and 1.4 (the default) retries the right fits of seeds 3 and 5 needlessly and
keeps a wrong settling of seed 1 without a retry. docs/parts.md quotes these figures.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from binpick.egi import fit_surface
from binpick.eval.metrics import pick_errors
from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
from binpick.pipeline.bin_walls import wall_pixels
from binpick.pipeline.part_fit import camera_points, grow_to_part, part_points
from binpick.pipeline.run import height_steps
from binpick.sim import make_scene

SEEDS = range(1, 6)
RIGHT_DEG = 10.0


def fits_from_turns(seed: int) -> tuple[list[float], list[float]] | None:
    """Costs of the fits started from the true pose turned by each cube rotation: (right, wrong)."""
    scene = make_scene(seed, 8, "bracket", spp=8)
    cfg = Config(model="bracket")
    result = run(scene, cfg, tables=Tables(calibrate_photometric(scene), calibrate_stereo(scene)))
    inter = result.intermediates
    if inter.target is None or not inter.target:
        return None
    model, cam, heights = inter.model, inter.camera, inter.pixel_heights
    k = int(pick_errors(result, scene).get("target_part", 0))
    part = next(p for p in scene.parts if p["id"] == k)
    truth = cam.pose.rotation @ np.asarray(part["pose"]["rotation"])
    background = (heights < cfg.segment.floor_height) | height_steps(heights, cfg.segment.max_height_step)
    walls = wall_pixels(cam, inter.elevation, scene.meta.get("bin"))
    foreground = ~(background | walls) & np.isfinite(heights)
    grown = grow_to_part(inter.target, inter.regions, heights, model, cam, max_step=cfg.attitude.max_step)
    wide = grow_to_part(grown, inter.regions, heights, model, cam, max_step=cfg.attitude.max_step,
                        foreground=foreground)
    pts = camera_points(cam, heights)
    obs = pts[part_points(wide.mask, foreground, heights, floor_height=cfg.segment.floor_height, walls=walls)]
    obs = obs[np.isfinite(obs).all(axis=1)]
    needle = inter.needle_completed if inter.needle_completed is not None else inter.needle  # as the pipeline
    seen = np.where(needle.valid[..., None], needle.normals, np.nan)
    right, wrong = [], []
    for turn in Rotation.create_group("O").as_matrix():
        fit = fit_surface(model, [truth @ turn], obs, camera=cam, depth=pts[..., 2], seen=seen, retry_cost=None)
        if not fit:
            continue
        err = np.degrees(model.symmetry.attitude_error(truth, fit.rotation))
        (right if err <= RIGHT_DEG else wrong).append(float(fit.cost))
    return right, wrong


def main() -> None:
    all_right, all_wrong = [], []
    for seed in SEEDS:
        got = fits_from_turns(seed)
        if got is None:
            print(f"seed {seed}: no target")
            continue
        right, wrong = got
        all_right += right
        all_wrong += wrong
        lo = f"{min(wrong):.2f}" if wrong else "-"
        print(f"seed {seed}: {len(right)} right fits, {min(right, default=np.nan):.2f}-{max(right, default=np.nan):.2f}"
              f" mm²; {len(wrong)} wrong, the cheapest {lo} mm²")
    print(f"all: right {min(all_right):.2f}-{max(all_right):.2f} mm², wrong from {min(all_wrong):.2f} mm²")


if __name__ == "__main__":
    main()

"""Why shaft picks failed: the target grew over the touching shafts beside it.

Question: in ``binpick eval --scenes 40 --objects 10 --strategy antipodal --model shaft`` four piles of 40
failed (seeds 9, 14, 20, 31): fitted end for end (170°, 26 mm off), 35 mm off onto a neighbour, 16° off,
and 3° off with the fingers closing beside the part. What did the surface fit see?

Command: ``PYTHONPATH=src python docs/experiments/shaft_growth.py`` (the evaluation's piles of those seeds
and four that lifted, 0, 2, 4, 6, rendered as ``binpick eval`` renders them: 640 × 480, 16 samples a pixel,
no interreflection; a few minutes). For each pile the pipeline picks its target; printed is the share of
the target grown by regions (``grow_to_part``, the EGI's pixels) that lies on the target part, the share of
the part's visible pixels it covers, and the share on the part of the target grown on through the
foreground (the fit's points), with the width rule (``PartModel.narrow_width``) and without it (the
bounding sphere alone), then the pick's attitude and centre errors.

Answer (this machine, one run): a shaft lying flat shows its three diameters as three regions behind
steps of 6 and 4 mm, so the target region is its widest section alone (45 % of the part's pixels on seed
0). Without the width rule, on the four failed piles the growth took in the touching shafts beside it,
whose heights run on across the line where they touch, and the part was fitted to their points: the
target grown by regions lay 13.9, 39.5 and 21.5 % on the target part on seeds 9, 14 and 20, and on seed
31 the foreground pass took it to 46.2 %; on the piles that lifted, 100, 99.9, 59.4 and 99.8 % (through
the foreground 87.0, 99.9, 50.4, 94.4 %). A union of two shafts side by side fits inside one shaft's
bounding sphere (94 mm across) but not across its narrowest direction (28 mm). With the rule the four
failed piles' targets lie 99.1, 68.4, 99.2 and 99.8 % on their part, and their fits come within 1.1° and
1.4 mm (seed 9: 0.68°, 1.09 mm, from 169.77° and 26.04 mm; 14: 0.23°, 1.02 mm; 20: 0.92°, 0.99 mm;
31: 1.02°, 1.36 mm); seed 4's target is 99.6 % on its part (0.24°, 0.26 mm, from 0.28° and 0.68 mm), and
seeds 0, 2 and 6 are unchanged. docs/parts.md and docs/EVALUATION.md give the 40-pile figures.
"""

from __future__ import annotations

import numpy as np

from binpick.eval.metrics import pick_errors
from binpick.io.scene import Scene
from binpick.objects.model import PartModel
from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, part_fit, run
from binpick.segment import Region
from binpick.sim import make_scene

SEEDS = (9, 14, 20, 31, 0, 2, 4, 6)


def grown_on_part(seed: int, scene: Scene, tables: Tables, *, width_rule: bool) -> str:
    """One pile's grown target against the truth, and the pick's errors, as a line."""
    grown: list[np.ndarray] = []
    original = part_fit.grow_to_part

    def recording(*args: object, **kwargs: object) -> Region:
        out = original(*args, **kwargs)
        grown.append(out.mask)  # by regions, then through the foreground (the fit's points)
        return out

    saved = PartModel.narrow_width
    part_fit.grow_to_part = recording
    if not width_rule:
        PartModel.narrow_width = property(lambda self: float("inf"))  # type: ignore[method-assign,assignment]
    try:
        result = run(scene, Config(model="shaft"), tables=tables)
    finally:
        part_fit.grow_to_part = original
        PartModel.narrow_width = saved  # type: ignore[method-assign]
    errors = pick_errors(result, scene)
    part = np.asarray(scene.truth["photometric/instances"]) == int(errors["target_part"])
    shares = [(100 * float(np.mean(part[m])), 100 * float((part & m).sum() / part.sum())) for m in grown[:2]]
    (on, covered), (on_wide, _) = shares
    return (f"seed {seed:2d} {'with' if width_rule else 'without'} the rule: grown {on:5.1f} % on the part, "
            f"{covered:5.1f} % of it (through the foreground {on_wide:5.1f} % on it); "
            f"attitude {errors['attitude_deg']:6.2f}°, centre {errors['position_mm']:5.2f} mm")


def main() -> None:
    for seed in SEEDS:
        scene = make_scene(seed, 10, "shaft", interreflection=False, width=640, height=480, spp=16)
        tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))
        for rule in (False, True):
            print(grown_on_part(seed, scene, tables, width_rule=rule))


if __name__ == "__main__":
    main()

"""A ring standing on edge among lying ones: what PRISM measures of it, with and without the hole search and the
bring-forward.

Run: ``.venv/bin/python docs/experiments/stereo_standing.py`` (renders the two evaluation piles, seeds 79
and 176 of ``binpick eval``, a minute or two each).

On both piles a torus stands on its rim, its top 60-90 mm above the parts around it: a strip some 26 px
tall in the left image. The coarse scales' patches (64 and 32 px) see the lying rings and the floor around
it, so the finest scale's bands never reach its disparity; in the evaluation the hand met it (seed 176's
palm, seed 79's finger, before the pick there succeeded by another grasp). ``binpick.prism.match``
searches the pixels left without a consistent match over the whole range at the finest scale
(``hole_search=``, switched off here for one row), then brings forward the matches behind a
neighbour's near a step where a small window of the intensities says so (``bring_forward=``,
switched off for another: patches straddling the top's edges match what lies behind). For each pile it
prints, over the standing ring's pixels that both cameras see, the share within 2 px of the true
disparity, without an estimate, and more than 2 px behind the truth (matched to what lies behind it), and
bad-2 over the whole pile; PRISM is given the bin, as the pipeline gives it.
"""

from __future__ import annotations

import numpy as np

from binpick.bench.stereo import bad2_pct, true_disparity
from binpick.eval.scenario import EvalSpec
from binpick.pipeline import calibrate_stereo
from binpick.prism import bin_disparity, match
from binpick.sim import make_scene

PILES = {79: 3, 176: 8}  # evaluation seed: the standing ring's part id


def main() -> None:
    spec = EvalSpec()
    for seed, part in PILES.items():
        sc = make_scene(seed, 10, spec.model, interreflection=False, **spec.rig_kwargs())
        table = calibrate_stereo(sc)
        td = true_disparity(sc)
        ring = (np.asarray(sc.truth["stereo/left/instances"]) == part) & np.isfinite(td)
        bin_d = bin_disparity(sc.cameras["stereo/left"], sc.cameras["stereo/right"], sc.meta["bin"])
        lo, hi = table.search_range
        for searched, forward in ((False, False), (True, False), (True, True)):
            dm = match(sc.images["stereo/left"], sc.images["stereo/right"], min_disparity=lo, max_disparity=hi,
                       heights=table, background=bin_d, hole_search=searched, bring_forward=forward)
            d = np.where(dm.valid, dm.disparity, np.nan)
            err = d[ring] - td[ring]
            print(
                f"seed {seed:3d}, {'with' if searched else 'without'} the hole search, "
                f"{'with' if forward else 'without'} the bring-forward: of the standing ring's "
                f"{ring.sum()} px {np.mean(np.abs(err) <= 2) * 100:5.1f} % within 2 px, "
                f"{np.mean(np.isnan(err)) * 100:5.1f} % unknown, {np.mean(err < -2) * 100:5.1f} % behind; "
                f"the pile's bad-2 {bad2_pct(d, td, np.isfinite(td)):.2f} %"
            )


if __name__ == "__main__":
    main()

"""PRISM's settings on eight simulated piles the defaults were not tuned on (seeds 10–17).

Run: ``.venv/bin/python docs/experiments/stereo_heldout.py`` (four matte and four glossy piles of ten tori,
rendered and cached by ``binpick.bench.scenes`` on first use, about two minutes each). For each setting it
prints bad-2 on every pile (no estimate counts as bad) and the mean: the defaults, the last version's
(eight rounds at the finest scale, none on the middle scale), more or fewer rounds, and the bin of
``meta['bin']`` as the backdrop (:func:`binpick.prism.bin_disparity`, the pipeline's ``stereo.bin_backdrop``)
with its default rounds, with fewer and with more.
"""

from __future__ import annotations

import numpy as np

from binpick.bench.scenes import SceneSpec, load
from binpick.bench.stereo import bad2_pct, true_disparity
from binpick.pipeline import calibrate_stereo
from binpick.prism import bin_disparity, match

PILES = tuple(SceneSpec("pile", "matte" if seed % 2 == 0 else "glossy", seed) for seed in range(10, 18))
SETTINGS = {
    "defaults": {},
    "no middle-scale rounds, 8 rounds (the last version)": {"guide_rounds": 0, "rounds": 8},
    "4 rounds": {"rounds": 4},
    "8 rounds": {"rounds": 8},
    "the bin as backdrop (its defaults: 2 rounds, none on the middle scale)": {"bin": True},
    "the bin as backdrop, 1 round": {"bin": True, "rounds": 1},
    "the bin as backdrop, 3 rounds, 2 on the middle scale": {"bin": True, "rounds": 3, "guide_rounds": 2},
    "the bin as backdrop, 5 rounds, 8 on the middle scale": {"bin": True, "rounds": 5, "guide_rounds": 8},
}


def main() -> None:
    piles = []
    for spec in PILES:
        sc = load(spec)
        table = calibrate_stereo(sc)
        td = true_disparity(sc)
        bin_d = bin_disparity(sc.cameras["stereo/left"], sc.cameras["stereo/right"], sc.meta["bin"])
        piles.append((sc.images["stereo/left"], sc.images["stereo/right"], td, table, bin_d))
    print("bad-2 % on " + ", ".join(s.name for s in PILES))
    for name, opts in SETTINGS.items():
        rates = []
        kwargs = {k: v for k, v in opts.items() if k != "bin"}
        for left, right, td, table, bin_d in piles:
            lo, hi = table.search_range
            dm = match(
                left, right, min_disparity=lo, max_disparity=hi, vertical_range=1, heights=table,
                background=bin_d if opts.get("bin") else None, **kwargs,
            )
            rates.append(bad2_pct(np.where(dm.valid, dm.disparity, np.nan), td, np.isfinite(td)))
        print(f"{name:72s} mean {np.mean(rates):5.2f}  " + " ".join(f"{r:5.2f}" for r in rates))


if __name__ == "__main__":
    main()

"""How far from zero a ∇²G value must be for the semi-global matcher to give it a sign.

Question: a sign within the noise of zero is the noise's, different in the two images; a flat surface under
flood light (a bin's floor, a part's smooth shading) is nothing but such signs, and the binary descriptor
makes a surface of them. A ternary descriptor leaves the values within ``noise_threshold`` standard
deviations of the noise's ∇²G unsigned (``SemiGlobal.noise_threshold``; the noise is Immerkær's estimate
over the pair, :func:`binpick.prism.filters.image_noise`). How far?

Command: ``PYTHONPATH=src python docs/experiments/stereo_noise.py`` (the cases of ``stereo_paths.py``: the
Middlebury pairs when ``BINPICK_DATA`` holds them, the bench's speed pair, and the bench's first matte
pile under each projector, without and with the bin as ``background``; bad-2 in %, and on the piles the
median height error in mm); with ``--picks``, the whole pipeline on the nine 200 × 150 piles of three tori of
seeds 5-13 (tests/conftest.py's ``served_bundle`` is seed 12) at each threshold, whether it picks.

Answer (this machine, one run): every threshold from 1 to 3 lowers bad-2 against 0 (the binary census) on both
Middlebury pairs and on every pile without the bin; given the bin the patterns' piles stay at 0.48-0.63 %, the
median height error at 0.28-0.29 mm. The synthetic speed pair, a noiseless texture, moves little (4.76, 4.85,
4.94, 4.38 % with 0, 1, 2, 3). Without the bin, under the random texture, laser dots, speckle and flood light:
11.6 / 11.4 / 11.3 / 69.0 % with 0, 10.5 / 10.8 / 10.5 / 63.7 % with 2, 10.9 / 11.0 / 11.2 / 60.9 % with 3;
flood light given the bin 48.8, 44.7, 39.8 %; tsukuba 3.77, 3.55, 3.49 %, venus 2.79, 2.13, 2.19 %. 3 is the
best under flood light, but at low resolution the estimate reads a projected texture of a pixel's grain as
noise too (at 200 × 150 half the positions are left unsigned at 3), and the pipeline on the 200 × 150 piles of
seeds 5-13 (tests/conftest.py's ``served_bundle``) picked in 4 of 9 with 0 and with 2, in 3 with 1, in 1 with
3. 2 became the default.
"""

from __future__ import annotations

import sys
from dataclasses import replace

from stereo_paths import table

import binpick as bp
from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo
from binpick.prism import SemiGlobal

ROWS: list[tuple[str, dict]] = [
    (f"noise_threshold={t:g}" + (" (default)" if t == SemiGlobal().noise_threshold else ""),
     {"semiglobal": replace(SemiGlobal(), noise_threshold=t)})
    for t in (0.0, 1.0, 2.0, 3.0)
]


def picks() -> None:
    """Which of the small piles the pipeline picks at each threshold."""
    from binpick.prism import matching

    accurate, refine = matching.PRESETS["accurate"]
    scenes = [bp.sim.make_scene(seed=s, n_objects=3, width=200, height=150, spp=16, noise=False) for s in range(5, 14)]
    tables = [Tables(calibrate_photometric(s), calibrate_stereo(s)) for s in scenes]
    for label, options in ROWS:
        # the pipeline asks for the accurate preset: its thresholds are the ones swapped here
        matching.PRESETS = {**matching.PRESETS, "accurate": (options["semiglobal"], refine)}
        ok = [seed for seed, scene, t in zip(range(5, 14), scenes, tables, strict=True)
              if bp.pipeline.run(scene, Config(), tables=t).ok]
        print(f"{label}: picks in seeds {ok} ({len(ok)} of {len(scenes)})")
    matching.PRESETS = {**matching.PRESETS, "accurate": (accurate, refine)}


if __name__ == "__main__":
    picks() if "--picks" in sys.argv else table(ROWS)

"""What ``binpick.prism.match_fast``'s choices give: passes per scale, residual band, agreement asked on warped pairs.

Run: ``.venv/bin/python docs/experiments/stereo_fast.py`` (the five bench piles of ``binpick.bench.scenes``,
rendered and cached on first use, the benchmark's 640 × 480 pair with 128 disparities, and pairs of
unrelated textures).

Each row is ``match_fast`` with its defaults but one setting, and prints: its time over StereoBM's on the
640 × 480 pair (best of seven rounds, timed as ``binpick bench stereo`` times them: each call after a pause,
the rounds forward and backward), that pair's bad-2, the five piles'
mean bad-2 and median height error (raw pairs with their height tables, as the bench runs ``prism_fast``),
the same given the bin as ``background`` (``prism_fast_bin``), and the share of pixels matched on two
unrelated blurred textures (160 × 120; every match there is false).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

import binpick.prism.fast as fast
from binpick.bench.scenes import scenes
from binpick.bench.stereo import _speed_pair, _timed_together, bad2_pct, opencv_bm, true_disparity
from binpick.pipeline import calibrate_stereo
from binpick.prism import bin_disparity, keep_freed_memory, match_fast

ROWS: list[tuple[str, dict, dict]] = [  # name, match_fast options, binpick.prism.fast's constants
    ("defaults", {}, {}),
    ("refine=False", {"refine": False}, {}),
    ("passes (3, 3, 1), band 6: the defaults before", {"passes": (3, 3, 1), "band": 6}, {}),
    ("passes (1, 1, 1)", {"passes": (1, 1, 1)}, {}),
    ("passes (2, 1, 1)", {"passes": (2, 1, 1)}, {}),
    ("passes (4, 1, 1)", {"passes": (4, 1, 1)}, {}),
    ("passes (3, 2, 1)", {"passes": (3, 2, 1)}, {}),
    ("passes (3, 1, 2)", {"passes": (3, 1, 2)}, {}),
    ("band 8", {"band": 8}, {}),
    ("band 9", {"band": 9}, {}),
    ("band 12", {"band": 12}, {}),
    ("follow_band 3", {"follow_band": 3}, {}),
    ("follow_band 6", {"follow_band": 6}, {}),
    ("warped agreement +0", {}, {"_WARPED_AGREEMENT": 0.0}),
    ("warped agreement +0.05", {}, {"_WARPED_AGREEMENT": 0.05}),
    ("warped agreement +0.15", {}, {"_WARPED_AGREEMENT": 0.15}),
    ("refinement window two 7-px boxes", {}, {"_WINDOW_BOX": 7}),
    ("refinement window two 4-px boxes", {}, {"_WINDOW_BOX": 4}),
]


def _unrelated() -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(7)
    out = []
    for blur in (0.7, 1.5):
        a, b = (ndimage.zoom(rng.standard_normal((70, 90)), 2, order=3)[:120, :160] for _ in range(2))
        out.append(tuple(ndimage.gaussian_filter(x, blur) for x in (a, b)))
    return out


def main() -> None:
    keep_freed_memory()  # as the command line does (binpick._allocator)
    piles = []
    for _, scene in scenes(kind="pile"):
        seen = np.asarray(scene.truth["stereo/visible_right"], dtype=bool)
        height = np.where(seen, np.asarray(scene.truth["stereo/left/points"])[..., 2], np.nan)
        bin_d = bin_disparity(scene.cameras["stereo/left"], scene.cameras["stereo/right"], scene.meta["bin"])
        piles.append((scene.images["stereo/left"], scene.images["stereo/right"], true_disparity(scene), height,
                      calibrate_stereo(scene), bin_d))
    left, right, truth = _speed_pair(640, 480, 128)
    unrelated = _unrelated()
    print("| match_fast | time ÷ StereoBM's | 640 × 480 bad-2 | five piles bad-2 | height error median "
          "| given the bin: bad-2, median | unrelated textures matched |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    defaults = {name: getattr(fast, name) for _, _, constants in ROWS for name in constants}
    for name, options, constants in ROWS:
        for constant, value in {**defaults, **constants}.items():
            setattr(fast, constant, value)
        run = lambda: match_fast(left, right, min_disparity=0, max_disparity=128, **options)  # noqa: B023, E731
        bm = lambda: opencv_bm(left, right, min_disparity=0, max_disparity=128)  # noqa: E731
        timed = _timed_together({"fast": run, "bm": bm}, 7)
        (dm, t_fast), (_, t_bm) = timed["fast"], timed["bm"]
        speed_bad = bad2_pct(dm.disparity, truth, np.isfinite(truth))
        bad: dict[bool, list[float]] = {False: [], True: []}
        herr: dict[bool, list[float]] = {False: [], True: []}
        for pl, pr, td, th, table, bin_d in piles:
            lo, hi = table.search_range
            for given in (False, True):
                d = match_fast(pl, pr, min_disparity=lo, max_disparity=hi, heights=table,
                               background=bin_d if given else None, **options).disparity
                bad[given].append(bad2_pct(d, td, np.isfinite(td)))
                err = np.abs(table.height(d) - th)
                herr[given].append(np.median(err[np.isfinite(err)]))
        false = np.mean([match_fast(a, b, min_disparity=0, max_disparity=16, **options).valid.mean()
                         for a, b in unrelated])
        ratio = f"{t_fast / t_bm:.2f} ({1e3 * t_fast:.1f} ms, StereoBM {1e3 * t_bm:.1f})"
        print(f"| {name} | {ratio} | {speed_bad:.2f} % | {np.mean(bad[False]):.1f} % | {np.mean(herr[False]):.2f} mm "
              f"| {np.mean(bad[True]):.1f} %, {np.mean(herr[True]):.2f} mm | {100 * false:.0f} % |", flush=True)
    for constant, value in defaults.items():
        setattr(fast, constant, value)


if __name__ == "__main__":
    main()

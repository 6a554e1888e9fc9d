"""What PRISM's rounds of the warped match cost and give: bad-2 and time against ``rounds`` and ``guide_rounds``.

Run: ``.venv/bin/python docs/experiments/stereo_rounds.py`` (the five piles of ``binpick.bench.scenes``,
rendered first if not cached), matched without the bin (with it, the rounds are left the parts: see
``stereo_settle.py``). For each setting — the finest scale's ``rounds``, with the middle scale's
``guide_rounds`` at the default and at 0 — it prints the mean bad-2 over the five piles (no estimate counts
as bad) and the best of seven calls on the first pile, with StereoBM's time on the same raw pair as the
yardstick; the calls of the different settings are interleaved, so a busy machine slows them alike.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from binpick.bench.scenes import scenes
from binpick.bench.stereo import bad2_pct, true_disparity
from binpick.pipeline import calibrate_stereo
from binpick.prism import match

# (guide_rounds, rounds)
SETTINGS = tuple((g, r) for g in (8, 0) for r in (1, 2, 3, 5, 8))
REPEATS = 7


def main() -> None:
    piles = []
    for _, sc in scenes(kind="pile"):
        table = calibrate_stereo(sc)
        td = true_disparity(sc)
        piles.append((sc.images["stereo/left"], sc.images["stereo/right"], td, table))

    def run(k: int, setting: tuple[int, int]) -> np.ndarray:
        left, right, _, table = piles[k]
        lo, hi = table.search_range
        guide_rounds, rounds = setting
        dm = match(
            left, right, min_disparity=lo, max_disparity=hi, vertical_range=1, heights=table, rounds=rounds,
            guide_rounds=guide_rounds,
        )
        return np.where(dm.valid, dm.disparity, np.nan)

    bad = {}
    for setting in SETTINGS:
        rates = [bad2_pct(run(k, setting), td, np.isfinite(td)) for k, (_, _, td, *_) in enumerate(piles)]
        bad[setting] = float(np.mean(rates))
    left, right = (np.asarray(im, np.float32) for im in piles[0][:2])
    lo8, ro8 = (cv2.normalize(im, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8) for im in (left, right))
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=15)
    seconds: dict[object, list[float]] = {s: [] for s in (*SETTINGS, "bm")}
    for _ in range(REPEATS):
        for setting in SETTINGS:
            t0 = time.perf_counter()
            run(0, setting)
            seconds[setting].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        bm.compute(lo8, ro8)
        seconds["bm"].append(time.perf_counter() - t0)
    t_bm = min(seconds["bm"])
    print(f"StereoBM on the first pile's raw pair: {1e3 * t_bm:.1f} ms")
    print("guide_rounds  rounds  mean bad-2 (five piles)  first pile, s  × StereoBM")
    for setting in SETTINGS:
        t = min(seconds[setting])
        print(
            f"{setting[0]:12d}  {setting[1]:6d}  {bad[setting]:22.2f} %"
            f"  {t:13.3f}  {t / t_bm:9.0f}"
        )


if __name__ == "__main__":
    main()

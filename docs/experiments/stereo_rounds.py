"""What PRISM's rounds of the warped match cost and give: bad-2 and time against ``rounds``.

Run: ``.venv/bin/python docs/experiments/stereo_rounds.py`` (the five piles of ``binpick.bench.scenes``,
rendered first if not cached). For each ``rounds`` it prints the mean bad-2 over the five piles (no
estimate counts as bad) and the best of three calls on the first pile, with StereoBM's time on the same
raw pair as the yardstick; the calls of the different settings are interleaved, so a busy machine slows
them alike.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from binpick.bench.scenes import scenes
from binpick.bench.stereo import bad2_pct
from binpick.pipeline import calibrate_stereo
from binpick.prism import match

ROUNDS = (1, 2, 3, 5, 8, 12)
REPEATS = 3


def main() -> None:
    piles = []
    for _, sc in scenes(kind="pile"):
        table = calibrate_stereo(sc)
        t = sc.truth
        td = np.where(np.asarray(t["stereo/visible_right"], bool), t["stereo/disparity"], np.nan)
        piles.append((sc.images["stereo/left"], sc.images["stereo/right"], td, table))

    def run(k: int, rounds: int) -> np.ndarray:
        left, right, _, table = piles[k]
        lo, hi = table.search_range
        dm = match(left, right, min_disparity=lo, max_disparity=hi, vertical_range=1, heights=table, rounds=rounds)
        return np.where(dm.valid, dm.disparity, np.nan)

    bad = {}
    for rounds in ROUNDS:
        rates = [bad2_pct(run(k, rounds), td, np.isfinite(td)) for k, (*_, td, _) in enumerate(piles)]
        bad[rounds] = float(np.mean(rates))
    left, right = (np.asarray(im, np.float32) for im in piles[0][:2])
    lo8, ro8 = (cv2.normalize(im, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8) for im in (left, right))
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=15)
    seconds: dict[object, list[float]] = {r: [] for r in (*ROUNDS, "bm")}
    for _ in range(REPEATS):
        for rounds in ROUNDS:
            t0 = time.perf_counter()
            run(0, rounds)
            seconds[rounds].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        bm.compute(lo8, ro8)
        seconds["bm"].append(time.perf_counter() - t0)
    t_bm = min(seconds["bm"])
    print(f"StereoBM on the first pile's raw pair: {1e3 * t_bm:.1f} ms")
    print("rounds  mean bad-2 (five piles)  first pile, s  × StereoBM")
    for rounds in ROUNDS:
        t = min(seconds[rounds])
        print(f"{rounds:6d}  {bad[rounds]:22.2f} %  {t:13.3f}  {t / t_bm:9.0f}")


if __name__ == "__main__":
    main()

"""The bin's pixels settled before the rounds: what it gives by class of pixel, and what rounds are left.

Run: ``.venv/bin/python docs/experiments/stereo_settle.py`` (the five bench piles of
``binpick.bench.scenes``, rendered and cached on first use).

With a ``background`` (the pile's bin seen through the two cameras, :func:`binpick.prism.bin_disparity`),
``binpick.prism.match`` first matches every pixel of the finest scale on the right image warped by it and
settles those whose match lies on it; the rounds are left the parts; last, a match in front of the bin
falls back to it where a small window of the intensities says it lies on it (the floor beside a part;
switched off here for one row by making ``binpick.prism.backdrop._FRONT`` infinite). For each setting it
prints bad-2 (no estimate counts as bad) over the five piles and on the floor, the bin's walls and the
parts, the share of the matched pixels more than 1 px off, and the mean time per pile beside StereoBM's
on the same piles (rectified from the true cameras, rectification included) in the same run, interleaved, best of three.
"""

from __future__ import annotations

import time

import numpy as np

import binpick.prism.backdrop as backdrop
from binpick.bench.scenes import bench_specs, load
from binpick.bench.stereo import Rectification, _rectified, bad2_pct, opencv_bm, true_disparity
from binpick.pipeline import calibrate_stereo
from binpick.prism import bin_disparity, match, search_range

SETTINGS = {
    "no bin (defaults: 5 rounds, 8 on the middle scale)": {},
    "no bin, 2 rounds, none on the middle scale": {"guide_rounds": 0, "rounds": 2},
    "bin (defaults: 2 rounds, none on the middle scale)": {"bin": True},
    "bin, without the fall-back beside the parts": {"bin": True, "no_fall_back": True},
    "bin, 1 round": {"bin": True, "rounds": 1},
    "bin, 3 rounds, 2 on the middle scale": {"bin": True, "rounds": 3, "guide_rounds": 2},
    "bin, 5 rounds, 8 on the middle scale": {"bin": True, "rounds": 5, "guide_rounds": 8},
}
REPEATS = 3
FRONT = backdrop._FRONT


def main() -> None:
    piles = []
    for spec in (s for s in bench_specs() if s.kind == "pile"):
        sc = load(spec)
        table = calibrate_stereo(sc)
        left_cam, right_cam = sc.cameras["stereo/left"], sc.cameras["stereo/right"]
        inst = np.asarray(sc.truth["stereo/left/instances"])
        floor = (inst == 0) & (np.abs(np.asarray(sc.truth["stereo/left/points"])[..., 2]) < 1)
        classes = {"floor": floor, "walls": (inst == 0) & ~floor, "parts": inst > 0}
        rect = Rectification(left_cam, right_cam)
        piles.append((sc, table, true_disparity(sc), bin_disparity(left_cam, right_cam, sc.meta["bin"]), classes,
                      rect, search_range(*rect.disparity_range(table.plate_heights))))
    times: dict[str, list[float]] = {name: [] for name in (*SETTINGS, "StereoBM")}
    maps: dict[str, list[np.ndarray]] = {name: [] for name in SETTINGS}
    for sc, table, _, bin_d, _, rect, (rlo, rhi) in piles:
        left, right = sc.images["stereo/left"], sc.images["stereo/right"]
        lo, hi = table.search_range
        best = dict.fromkeys(times, np.inf)
        for rep in range(REPEATS + 1):  # the first call compiles and fills caches
            for name, opts in SETTINGS.items():
                kwargs = {k: v for k, v in opts.items() if k not in ("bin", "no_fall_back")}
                backdrop._FRONT = np.inf if opts.get("no_fall_back") else FRONT
                t0 = time.perf_counter()
                dm = match(left, right, min_disparity=lo, max_disparity=hi, heights=table,
                           background=bin_d if opts.get("bin") else None, **kwargs)
                if rep:
                    best[name] = min(best[name], time.perf_counter() - t0)
                if rep == REPEATS:
                    maps[name].append(np.where(dm.valid, dm.disparity, np.nan))
            backdrop._FRONT = FRONT
            t0 = time.perf_counter()
            _rectified(opencv_bm, rect)(left, right, min_disparity=rlo, max_disparity=rhi)
            if rep:
                best["StereoBM"] = min(best["StereoBM"], time.perf_counter() - t0)
        for name in times:
            times[name].append(best[name])
    bm = float(np.mean(times["StereoBM"]))
    print(f"five bench piles; StereoBM {bm * 1e3:.1f} ms a pile in the same run")
    for name in SETTINGS:
        rows = []
        for d, (_, _, td, _, classes, _, _) in zip(maps[name], piles, strict=True):
            known = np.isfinite(td)
            matched = known & np.isfinite(d)
            rows.append([bad2_pct(d, td, known), *(bad2_pct(d, td, m & known) for m in classes.values()),
                         100 * float(np.mean(np.abs(d - td)[matched] > 1))])
        r = np.mean(rows, axis=0)
        t = float(np.mean(times[name]))
        print(f"{name:52s} bad-2 {r[0]:.2f} % (floor {r[1]:.2f}, walls {r[2]:.2f}, parts {r[3]:.2f}; "
              f"matched >1 px off {r[4]:.2f} %)  {t:.3f} s, {t / bm:.1f}× StereoBM")


if __name__ == "__main__":
    main()

"""Where the semi-global matcher stands against the rounds matcher and StereoSGBM, on the bin's pixels and
the parts' apart.

Question: ``match(method='semiglobal')`` (∇²G sign descriptors, eight-path aggregation inside the band
each finer scale searches, finer scales on the right ∇²G warped by the coarser answer) is ahead of SGBM on
the Middlebury pairs; on the simulated piles, where is it behind the rounds matcher, and why?

Command: ``PYTHONPATH=src python docs/experiments/stereo_semiglobal.py [random,dots,speckle,none]`` (the
bench's first matte pile under each projector, :func:`binpick.bench.stereo.projector_scenes`, rendered and
cached on first use; PRISM on the raw pair with the scene's height tables, SGBM on the rectified pair as the
bench runs it). Prints bad-2 / no-estimate % over all pixels with a true disparity, the bin's and the
parts', the median and 95th-percentile height error, and seconds (one call after a warming one).

Current answer (``binpick bench stereo``, ``docs/bench/stereo.jsonl``): given the bin, bad-2 is 0.77 %
(semiglobal, which settles the bin's pixels on it and lets them fall back to it as the rounds matcher does)
against 0.86 % (rounds) on the random texture, 0.92 against 1.06 % under laser dots and 0.82 against 0.87 %
under speckle; SGBM 20.90, 19.57 and 22.47 %. Without the bin the semi-global matcher's coarsest scale
misses the bin's steep walls (18.62, 18.69 and 18.84 %; rounds 3.65, 3.65 and 3.88 %).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from binpick.bench.stereo import Rectification, _rectified, bad2_pct, opencv_sgbm, projector_scenes, true_disparity
from binpick.pipeline import calibrate_stereo
from binpick.prism import bin_disparity, match, search_range


def main(kinds: list[str]) -> None:
    for kind, scene in projector_scenes():
        if kind in kinds:
            _measure(kind, scene)


def _measure(kind: str, scene) -> None:
    table = calibrate_stereo(scene)
    td = true_disparity(scene)
    known = np.isfinite(td)
    seen = np.asarray(scene.truth["stereo/visible_right"], bool)
    th = np.where(seen, np.asarray(scene.truth["stereo/left/points"])[..., 2], np.nan)
    inst = np.asarray(scene.truth["stereo/left/instances"])
    lo, hi = table.search_range
    cams = (scene.cameras["stereo/left"], scene.cameras["stereo/right"])
    backdrop = bin_disparity(*cams, scene.meta["bin"])
    left, right = scene.images["stereo/left"], scene.images["stereo/right"]
    rect = Rectification(*cams)
    rlo, rhi = search_range(*rect.disparity_range(table.plate_heights))
    runs = {
        f"{m}{'_bin' if b is not None else ''}": (
            lambda m=m, b=b: match(left, right, min_disparity=lo, max_disparity=hi, heights=table, method=m,
                                   background=b)
        )
        for m in ("rounds", "semiglobal") for b in (None, backdrop)
    }
    runs["sgbm"] = lambda: _rectified(opencv_sgbm, rect)(left, right, min_disparity=rlo, max_disparity=rhi)
    for name, run in runs.items():
        run()
        t0 = time.perf_counter()
        out = run()
        sec = time.perf_counter() - t0
        if name == "sgbm":
            d, height = rect.to_raw(out)
        else:
            d = np.where(out.valid, out.disparity, np.nan)
            height = table.height(d)
        parts = [f"{kind:8s} {name:15s}"]
        for label, m in (("all", known), ("bin", known & (inst == 0)), ("parts", known & (inst > 0))):
            parts.append(f"{label} {bad2_pct(d, td, m):5.2f} / {100 * np.mean(~np.isfinite(d[m])):5.2f}")
        err = np.abs(height - th)
        ok = np.isfinite(err)
        parts.append(f"height {np.median(err[ok]):.3f} / {np.percentile(err[ok], 95):.2f} mm, {sec:.3f} s")
        print(" | ".join(parts), flush=True)


if __name__ == "__main__":
    main(sys.argv[1].split(",") if len(sys.argv) > 1 else ["random", "dots"])

"""Where PRISM's wrong matches lie on the five bench piles: beside depth edges, and nearer than the truth.

Run: ``.venv/bin/python docs/experiments/stereo_edges.py`` (the five piles of ``binpick.bench.scenes``,
rendered first if not cached). For each pile it prints the share of the pixels with a true disparity whose
estimate is off by more than 2 px ("wrong"), and of those the share within 4 px of a depth edge — a jump of
more than 2 px in the true disparity between neighbours, or the border of the pixels without one — and the
share whose estimate is nearer (larger) than the truth: a part's disparity carried onto the floor beside it.
"""

from __future__ import annotations

import cv2
import numpy as np

from binpick.bench.scenes import scenes
from binpick.bench.stereo import true_disparity
from binpick.pipeline import calibrate_stereo
from binpick.prism import match


def main() -> None:
    print("pile                   wrong   near an edge   nearer than the truth")
    for spec, sc in scenes(kind="pile"):
        table = calibrate_stereo(sc)
        td = true_disparity(sc)
        lo, hi = table.search_range
        dm = match(
            sc.images["stereo/left"], sc.images["stereo/right"], min_disparity=lo, max_disparity=hi,
            vertical_range=1, heights=table,
        )
        d = np.where(dm.valid, dm.disparity, np.nan)
        known = np.isfinite(td)
        z = np.where(known, td, -100.0)  # pixels without a truth differ from every neighbour with one
        jump = (np.abs(np.diff(z, axis=1, prepend=z[:, :1])) > 2) | (np.abs(np.diff(z, axis=0, prepend=z[:1])) > 2)
        dist = cv2.distanceTransform((~jump).astype(np.uint8), cv2.DIST_L2, 3)
        wrong = known & np.isfinite(d) & (np.abs(d - td) > 2)
        n = max(int(wrong.sum()), 1)
        print(
            f"{spec.material:6s} seed {spec.seed:<10d} {100 * wrong.sum() / known.sum():5.2f} %"
            f"   {100 * (wrong & (dist <= 4)).sum() / n:8.0f} %   {100 * (wrong & (d > td)).sum() / n:14.0f} %"
        )


if __name__ == "__main__":
    main()

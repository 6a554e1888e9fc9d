"""Where PRISM and SGBM go wrong on a simulated pile: floor, bin walls, parts, depth edges, steep surfaces.

Run: ``.venv/bin/python docs/experiments/stereo_errors.py`` (the first matte bench pile of
``binpick.bench.scenes``, rendered first if not cached). For each class of left-image pixel with a true
disparity it prints the class's share of the pixels, the points of bad-2 it contributes as no estimate
("invalid") and as an estimate off by more than 2 px ("wrong"), and the bad rate within the class. PRISM runs
on the raw pair with its height tables: one round of the warped match at the finest scale and none on the
middle scale (``rounds=1, guide_rounds=0``), one round after the middle scale's (``rounds=1``), and its
defaults; SGBM on the pair rectified from the true cameras, mapped back.
"""

from __future__ import annotations

import cv2
import numpy as np

from binpick.bench.scenes import bench_specs, load
from binpick.bench.stereo import Rectification, _rectified, opencv_sgbm, true_disparity
from binpick.pipeline import calibrate_stereo
from binpick.prism import match, search_range


def _report(name: str, d: np.ndarray, td: np.ndarray, classes: dict[str, np.ndarray]) -> None:
    m = np.isfinite(td)
    tot = m.sum()
    invalid = m & ~np.isfinite(d)
    wrong = m & np.isfinite(d) & (np.abs(d - td) > 2)
    print(f"{name}: bad-2 {100 * (invalid | wrong).sum() / tot:.1f} % "
          f"(invalid {100 * invalid.sum() / tot:.1f}, wrong {100 * wrong.sum() / tot:.1f})")
    for cname, c in classes.items():
        cm = c & m
        print(f"  {cname:20s} share {100 * cm.sum() / tot:5.1f} %  invalid {100 * (invalid & c).sum() / tot:5.1f}"
              f"  wrong {100 * (wrong & c).sum() / tot:5.1f}  bad rate in class "
              f"{100 * ((invalid | wrong) & c).sum() / max(cm.sum(), 1):5.1f} %")


def main() -> None:
    spec = next(s for s in bench_specs() if s.kind == "pile" and s.material == "matte")
    sc = load(spec)
    table = calibrate_stereo(sc)
    t = sc.truth
    td = true_disparity(sc)
    inst = np.asarray(t["stereo/left/instances"])
    z = np.asarray(t["stereo/left/points"])[..., 2]
    nz = np.asarray(t["stereo/left/normals"])[..., 2]
    floor = (inst == 0) & (np.abs(z) < 1)
    jump = cv2.morphologyEx(np.nan_to_num(td).astype(np.float32), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 2
    near_edge = cv2.dilate(jump.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    classes = {
        "floor": floor, "bin walls": (inst == 0) & ~floor, "parts": inst > 0,
        "near a depth edge": near_edge, "steep (|n_z| < 0.5)": np.abs(nz) < 0.5,
    }
    lo, hi = table.search_range
    settings = (
        ("PRISM, one round of the warped match, none on the middle scale", dict(rounds=1, guide_rounds=0)),
        ("PRISM, one round of the warped match", dict(rounds=1)),
        ("PRISM (defaults)", {}),
    )
    for name, opts in settings:
        dm = match(sc.images["stereo/left"], sc.images["stereo/right"], min_disparity=lo,
                   max_disparity=hi, vertical_range=1, heights=table, **opts)
        _report(name, np.where(dm.valid, dm.disparity, np.nan), td, classes)
    rect = Rectification(sc.cameras["stereo/left"], sc.cameras["stereo/right"])
    rlo, rhi = search_range(*rect.disparity_range(table.plate_heights))
    dr = _rectified(opencv_sgbm, rect)(sc.images["stereo/left"], sc.images["stereo/right"],
                                       min_disparity=rlo, max_disparity=rhi)
    _report("OpenCV SGBM", rect.to_raw(dr)[0], td, classes)


if __name__ == "__main__":
    main()

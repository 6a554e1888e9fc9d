"""How much of the "bad pixel" truth impossible-triple flags can reach (README, photometric benchmark).

Run: ``.venv/bin/python docs/experiments/impossible_triples.py`` (uses the cached bench scenes of
``binpick.bench.scenes``; renders them first if absent). For the matte piles (seeds 0, 2) and glossy piles
(seeds 3, 4) it prints precision, recall and F1 against shadow-or-10 %-interreflection over the parts'
pixels for: the pipeline's table's flags (:func:`binpick.pipeline.calibrate_photometric`, albedo-free,
its tolerance from the calibration set's scatter); the true shadow mask alone (an oracle); and the
table's flags plus a spatial test, relative albedo above ``ratio`` times its ``win`` × ``win``
neighbourhood mean.
"""

from __future__ import annotations

import cv2
import numpy as np

from binpick.bench.scenes import bench_specs, load
from binpick.io.scene import PHOTOMETRIC_ROLES
from binpick.photometric.needle import Reason
from binpick.pipeline import calibrate_photometric


def _score(flag: np.ndarray, bad: np.ndarray, where: np.ndarray, name: str) -> None:
    tp = (flag & bad & where).sum()
    p = tp / max((flag & where).sum(), 1)
    r = tp / max((bad & where).sum(), 1)
    print(f"  {name:34s} precision {p:.3f}  recall {r:.3f}  F1 {2 * p * r / max(p + r, 1e-9):.3f}")


def main() -> None:
    specs = [s for s in bench_specs() if s.kind == "pile" and s.seed in (0, 2, 3, 4)]
    for spec in specs:
        s = load(spec)
        t = s.truth
        table = calibrate_photometric(s)
        nm = table.apply(s.stack(PHOTOMETRIC_ROLES))
        where = t["photometric/instances"] > 0
        shadow = np.asarray(t["photometric/shadow"], bool).any(0)
        bad = shadow | (np.asarray(t["photometric/indirect_fraction"], np.float32) > 0.1).any(0)
        flags = np.isin(nm.reason, [Reason.SHADOW, Reason.IMPOSSIBLE, Reason.SATURATED])
        print(f"{spec.material} pile seed {spec.seed}: bad {100 * (bad & where).sum() / where.sum():.0f} % "
              f"of part pixels, true shadow {100 * (shadow & where).sum() / where.sum():.0f} %")
        _score(flags, bad, where, "table flags")
        _score(shadow, bad, where, "true shadow alone (oracle)")
        albedo = np.where(nm.valid, nm.albedo, 0).astype(np.float32)
        known = nm.valid.astype(np.float32)
        for win in (31, 61):
            total = cv2.boxFilter(albedo, -1, (win, win), normalize=False)
            mean = total / np.maximum(cv2.boxFilter(known, -1, (win, win), normalize=False), 1)
            for ratio in (1.05, 1.1, 1.15):
                _score(flags | (nm.valid & (albedo > ratio * mean)), bad, where, f"+ albedo > {ratio} x mean {win}")


if __name__ == "__main__":
    main()

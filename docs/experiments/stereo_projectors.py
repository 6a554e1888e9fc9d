"""The pictures of docs/stereo.md: one pile's left stereo image under each simulated projector.

Question: what does each projector of ``RigSettings.projector`` look like in the stereo camera?
Command: ``PYTHONPATH=src python docs/experiments/stereo_projectors.py`` (640 × 480, spp 16, seed 0,
ten tori; writes ``docs/img/projector_<kind>.png``: the whole left image at half size beside a 160 × 120
crop at full size, each on its own 1st-99th percentile grey scale).
"""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np

from binpick.sim import make_scene
from binpick.sim.projector import PROJECTORS

OUT = Path(__file__).resolve().parents[1] / "img"


def _grey(a: np.ndarray) -> np.ndarray:
    lo, hi = np.percentile(a, (1, 99))
    return (np.clip((a - lo) / max(hi - lo, 1e-9), 0, 1) * 255).astype(np.uint8)


def main() -> None:
    for kind in PROJECTORS:
        scene = make_scene(0, 10, "torus", spp=16, projector=kind, calibration=False, interreflection=False)
        left = scene.images["stereo/left"].astype(np.float64)
        half = left.reshape(240, 2, 320, 2).mean((1, 3))
        crop = left[200:320, 260:420]
        crop = np.kron(crop, np.ones((2, 2)))  # 2x: the dots and grains are a few pixels wide
        pic = np.full((240, 320 + 8 + 320), 255, np.uint8)
        pic[:, :320] = _grey(half)
        pic[:, 328:] = _grey(crop)
        iio.imwrite(OUT / f"projector_{kind}.png", pic)
        print(f"wrote {OUT / f'projector_{kind}.png'}")


if __name__ == "__main__":
    main()

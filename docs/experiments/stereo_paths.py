"""How many path directions the semi-global matcher aggregates, and what its fast preset gives up.

Question: Hirschmüller's eight paths (the rows, the columns and the two diagonals, both ways) or the rows
and the columns alone? The aggregation is a third of the matcher's time on a 640 × 480 pile, and each
path costs the same.

Command: ``PYTHONPATH=src python docs/experiments/stereo_paths.py`` (the Middlebury pairs when
``BINPICK_DATA`` holds them, the bench's speed pair, and the bench's first matte pile under each projector,
:func:`binpick.bench.stereo.projector_scenes`, rendered and cached on first use). Each row is ``match``
with its defaults but one setting; it prints bad-2 (%, pixels without an estimate counted bad), and on the
piles the median height error (mm), without and with the bin as ``background``.

Answer (this machine, one run, with the ternary descriptors of ``stereo_noise.py``): four paths are as good
given the bin and better without it. Bad-2 without the bin is 10.5 / 10.8 / 10.5 % under the random
texture, laser dots and speckle with four, against 15.3 / 15.5 / 15.3 % with eight; given the bin 0.50 /
0.60 / 0.49 against 0.49 / 0.61 / 0.49 %, the median height error 0.28 mm both. On Middlebury tsukuba 3.55
against 3.86 %, venus 2.13 against 2.05 % (StereoSGBM 4.0 and 5.9). Four are the default
(``SemiGlobal.paths``). The fast preset (``preset='fast'``) gives the bin's pixels as well (0.47-0.50 %) but
misses more without the bin (13.3-20.1 %) and on venus (3.32 %), and without the gradient refinement its
median height error is 0.34-0.41 mm given the bin, 0.78-0.83 mm without it. Its time is not in
``binpick bench stereo``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from binpick.bench import stereo as bs
from binpick.pipeline import calibrate_stereo
from binpick.prism import SemiGlobal, bin_disparity, match

ROWS: list[tuple[str, dict]] = [
    ("paths=8", {"semiglobal": replace(SemiGlobal(), paths=8)}),
    ("paths=4 (default)", {}),
    ("preset='fast'", {"preset": "fast"}),
]


def _pairs() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]]:
    out = []
    root = bs.find_data("middlebury2001", needs=("tsukuba", "venus"))
    if root is not None:
        for name in ("tsukuba", "venus"):
            left, right, gt, mask, levels = bs._middlebury(root, name)
            out.append((name, left, right, gt, mask, levels if name == "tsukuba" else 20))  # as the bench
    left, right, truth = bs._speed_pair(640, 480, 128)
    out.append(("speed/640x480/d128", left, right, truth, np.isfinite(truth), 128))
    return out


def main() -> None:
    table(ROWS)


def table(rows: list[tuple[str, dict]]) -> None:
    """Print one row of figures for each ``(label, match options)``."""
    pairs = _pairs()
    piles = list(bs.projector_scenes())
    print("| setting | " + " | ".join(p[0] for p in pairs) + " | " + " | ".join(k for k, _ in piles) + " |")
    for label, options in rows:
        cells = []
        for _, left, right, truth, mask, dmax in pairs:
            dm = match(left, right, min_disparity=0, max_disparity=dmax, vertical_range=0, **options)
            cells.append(f"{bs.bad2_pct(np.where(dm.valid, dm.disparity, np.nan), truth, mask):.2f}")
        for _, scene in piles:
            cells.append(_pile(scene, options))
        print(f"| {label} | " + " | ".join(cells) + " |")


def _pile(scene, options: dict) -> str:
    table = calibrate_stereo(scene)
    lo, hi = table.search_range
    td = bs.true_disparity(scene)
    seen = np.asarray(scene.truth["stereo/visible_right"], bool)
    th = np.where(seen, np.asarray(scene.truth["stereo/left/points"])[..., 2], np.nan)
    cams = (scene.cameras["stereo/left"], scene.cameras["stereo/right"])
    out = []
    for background in (None, bin_disparity(*cams, scene.meta["bin"])):
        dm = match(scene.images["stereo/left"], scene.images["stereo/right"], min_disparity=lo, max_disparity=hi,
                   heights=table, background=background, **options)
        d = np.where(dm.valid, dm.disparity, np.nan)
        err = np.abs(table.height(d) - th)
        out.append(f"{bs.bad2_pct(d, td, np.isfinite(td)):.2f} % / {np.nanmedian(err):.2f} mm")
    return ", bin ".join(out)


if __name__ == "__main__":
    main()

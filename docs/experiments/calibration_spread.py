"""How far from the truth do the cameras and the robot base come over many board sets? (docs/calibration.md)

Run: ``.venv/bin/python docs/experiments/calibration_spread.py 7400 20`` (the board sets of seeds
7400-7419, those ``binpick eval --calibrated --first-seed 7400`` renders for its piles, without the piles;
some 3 min a seed on one core, two seeds at a time).

Question: ``binpick calibrate cameras`` and ``hand-eye`` on the board sets of one cell met the aims (world
poses within 0.5 mm and 0.05°), but over the 50 board sets of the calibrated evaluation a camera lay more
than 0.5 mm off in 9, up to 1.00 mm. What is the spread now, camera by camera?

Answer, seeds 7400-7419, with the ChArUco detector's own corner refinement (``corner_window.py`` adds a
second one since; docs/calibration.md, section 5, has all 50 board sets calibrated with it): the photometric
camera's world pose lies 0.34 mm from the truth at the median, 0.47 mm at the 90th percentile, 0.50 mm at
worst (within 0.022°); the worse stereo camera's 0.37, 0.48 and 0.54 mm (within 0.021°); the robot base 0.19
mm at the median, 0.32 mm / 0.029° at worst; focal lengths within 0.057 %, the baseline within 0.036 mm. A
camera lies over 0.5 mm in 2 of the 20 board sets (7411, 7412). The evaluation's run, before the two changes
below, had on the same 20 seeds 0.25, 0.44 and 0.63 mm (photometric), 0.27, 0.54 and 0.71 mm (worse stereo
camera) and 3 over 0.5 mm: the tail is narrower, the median higher. The tail had two causes, found on the
evaluation's worst board sets (seeds 7444 and 7400). The distorted stereo lenses were rendered by resampling
a pinhole image at the lens pixels' centres, and their outer corners were found 0.023 px inwards of where
the lens model puts them, which the calibration takes as a shorter focal length; each lens pixel now
integrates its own footprint (``binpick.sim.mitsuba_scene.render_camera``, ``lens_pixels.py``). And on the
sharp rendered images the corner refinement locked onto the pixel grid, 0.085 px RMS on the floor board,
which moved a camera sideways by up to 1 mm; the corners are now refined in a smoothed image
(``corner_smoothing.py``).
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from binpick.pipeline.cameras import calibrate_cameras, calibrate_hand_eye, calibration_errors
from binpick.sim.boards import board_sets_scene
from binpick.sim.rig import RigSettings, resolve_preset

CAMERAS = ("photometric", "stereo/left", "stereo/right")


def errors(seed: int) -> dict:
    # the board sets make_scene(seed, boards=True) renders for a pile, without the pile
    scene = board_sets_scene(resolve_preset(RigSettings(), seed), seed=seed)
    doc = calibrate_cameras(scene)
    doc["robot"] = calibrate_hand_eye(scene, doc)
    err = calibration_errors(scene.cameras, doc, truth_arrays=scene.truth)
    return {"seed": seed, **{n: err[n] for n in CAMERAS}, "base_mm": err["base_position_mm"],
            "base_deg": err["base_rotation_deg"], "baseline_mm": err["baseline_mm"]}


def main(first: int, count: int) -> None:
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(errors, range(first, first + count)))
    for r in rows:
        cells = ", ".join(f"{n} {r[n]['position_mm']:.2f} mm / {r[n]['rotation_deg']:.3f}° "
                          f"(focal {r[n]['focal_pct']:.3f} %)" for n in CAMERAS)
        print(f"{r['seed']}: {cells}, base {r['base_mm']:.2f} mm / {r['base_deg']:.3f}°", flush=True)
    for n in CAMERAS:
        mm = np.array([r[n]["position_mm"] for r in rows])
        deg = np.array([r[n]["rotation_deg"] for r in rows])
        focal = np.array([r[n]["focal_pct"] for r in rows])
        print(f"{n}: median {np.median(mm):.2f} mm, p90 {np.percentile(mm, 90):.2f}, worst {mm.max():.2f} mm, "
              f"within {deg.max():.3f}°, focal within {focal.max():.3f} %")
    base = np.array([r["base_mm"] for r in rows])
    print(f"robot base: median {np.median(base):.2f} mm, worst {base.max():.2f} mm / "
          f"{max(r['base_deg'] for r in rows):.3f}°; baseline within {max(r['baseline_mm'] for r in rows):.3f} mm")
    over = [r["seed"] for r in rows if max(r[n]["position_mm"] for n in CAMERAS) > 0.5]
    print(f"a camera over 0.5 mm in {len(over)} of {len(rows)} board sets {over}")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))

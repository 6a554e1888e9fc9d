"""Does tying the photometric camera to the stereo pair fix its world pose? (docs/calibration.md, section 1)

Run (the four simulated cells, some 90 s each to render, then some 20 s a cell here):
``for K in 0 1 2 3; do binpick sim --boards --spp 8 --objects 3 --seed $K --out cell$K; done`` and
``.venv/bin/python docs/experiments/calibration_joint.py cell0 cell1 cell2 cell3``.

Question: `binpick calibrate cameras` calibrates the photometric camera against the left stereo camera on
the stereo board poses all three cameras saw (``calibration/board/stereo/<k>/photometric``) and fits the
three floor views together. How far does each camera's world pose lie from the simulator's truth with
those shared views, and without them (the same bundle, the shared images left out: the photometric
camera from its own views and its floor view alone)?

Answer (20 views a camera, the default; the simulator integrating each distorted lens pixel over its
footprint and the corners refined in a smoothed image): with the shared views every camera lies within
0.41 mm / 0.023° of the truth (photometric 0.40, 0.25, 0.34 and 0.40 mm; left 0.34, 0.28, 0.29, 0.38;
right 0.41, 0.33, 0.33, 0.41), its focal lengths within 0.040 %, principal points within 0.19 px, floor
points within 0.11 mm. Without them the photometric camera lies 0.50, 0.30, 0.32 and 0.39 mm off (focal
length up to 0.051 % off) and its floor points within 0.02 mm: alone, a camera bends its pose to its own
focal error, which keeps the floor in place and moves the camera. Since the lenses and the corners were
mended the tie matters little: it brings the photometric camera from 0.50 to 0.40 mm on cell 0 and
leaves the others within 0.05 mm of where they lay alone. (Before, with the corners refined in the sharp
image, the photometric camera alone lay up to 0.86 mm off and the tie brought it to 0.46 mm.)
"""

from __future__ import annotations

import re
import sys

from binpick.io import load_bundle
from binpick.io.scene import Scene
from binpick.pipeline.cameras import CAMERAS, calibrate_cameras, calibration_errors

SHARED = re.compile(r"calibration/board/stereo/\d+/photometric")


def without_shared(scene: Scene) -> Scene:
    """The bundle without the photometric camera's views of the stereo poses."""
    images = {r: im for r, im in scene.images.items() if not SHARED.fullmatch(r)}
    return Scene(cameras=dict(scene.cameras), images=images, image_cameras=dict(scene.image_cameras),
                 calibration=scene.calibration)


def main(folders: list[str]) -> None:
    for folder in folders:
        scene = load_bundle(folder)
        for label, view in (("shared views", scene), ("alone", without_shared(scene))):
            err = calibration_errors(scene.cameras, calibrate_cameras(view))
            cells = ", ".join(
                f"{n} {err[n]['position_mm']:.2f} mm / {err[n]['rotation_deg']:.3f}° "
                f"(focal {err[n]['focal_pct']:.3f} %, principal point {err[n]['principal_px']:.2f} px, "
                f"floor {err[n]['floor_mm']:.2f} mm)"
                for n in CAMERAS
            )
            print(f"{folder} {label}: {cells}")


if __name__ == "__main__":
    main(sys.argv[1:])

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
footprint, the corners refined in a smoothed image and refined there again, ``corner_window.py``): with
the shared views every camera lies within 0.29 mm / 0.022° of the truth (photometric 0.27, 0.25, 0.26 and
0.28 mm; left 0.27, 0.27, 0.27, 0.28; right 0.25, 0.25, 0.25, 0.29), its focal lengths within 0.020 %,
principal points within 0.21 px, floor points within 0.08 mm. Without them the photometric camera lies
0.09, 0.17, 0.26 and 0.06 mm off (focal length within 0.018 %) and its floor points within 0.01 mm. The
tie now costs the photometric camera more than it brings: the whole rig lies 0.19-0.28 mm off along
world x in every cell, an error the left camera's floor view carries (with its true intrinsics its pose
from the floor board is 0.24-0.29 mm off along x on cells 0 and 1), and the tie hands it to the
photometric camera. (With the ChArUco detector's own corners the tie brought the photometric camera from
0.50 to 0.40 mm on cell 0; before the corners were refined in a smoothed image, from 0.86 to 0.46 mm.)
"""

from __future__ import annotations

import re
import sys

from binpick.geometry.camera import Camera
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
            doc = calibrate_cameras(view)
            err = calibration_errors(scene.cameras, doc)
            # the optical centre's offset along world x, which every camera shares (the floor board's pull)
            dx = {n: Camera.from_dict(doc["cameras"][n]).center[0] - scene.cameras[n].center[0] for n in CAMERAS}
            cells = ", ".join(
                f"{n} {err[n]['position_mm']:.2f} mm / {err[n]['rotation_deg']:.3f}° (x {dx[n]:+.2f} mm, "
                f"focal {err[n]['focal_pct']:.3f} %, principal point {err[n]['principal_px']:.2f} px, "
                f"floor {err[n]['floor_mm']:.2f} mm)"
                for n in CAMERAS
            )
            print(f"{folder} {label}: {cells}")


if __name__ == "__main__":
    main(sys.argv[1:])

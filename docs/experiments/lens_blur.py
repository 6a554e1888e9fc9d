"""Would a lens's blur in the simulator weaken the pixel grid's pull on the floor board's corners?
(docs/calibration.md, section 1)

Run: ``.venv/bin/python docs/experiments/lens_blur.py`` (the default board on the floor through the
three 640 x 480 cameras, no bin around it, 16 spp, no sensor noise, two seeds; some 2 min).

Question: the simulator's pixels integrate the print over their own area and nothing else, so an edge
is as sharp as a pixel allows, and the corners ``detect_board`` finds on the floor board are pulled
towards the pixel grid (``corner_window.py``): the left camera's pose from the floor board alone, with
its true intrinsics, lies some 0.25 mm off along x in every cell. A real lens blurs an edge over
about a pixel. With a Gaussian reconstruction filter of 0.5 and 0.7 px in place of the box
(``render(blur_px=...)``; for a distorted lens in its twice finer pinhole image, whose 2 x 2 points each
lens pixel then averages), how far do the corners lie from their true place, how large is the pull
(the spread of the board columns' mean error along u) and how far is each camera's pose from the floor
board alone, with its true intrinsics?

Answer (mean of seeds 5 and 6):

| filter | camera | corners RMS | column pull (spread) | centre off along x / y |
| --- | --- | --- | --- | --- |
| box | photometric | 0.025 px | 0.046 px | +0.04 / +0.04 mm |
| box | stereo/left | 0.025 px | 0.045 px | +0.21 / -0.03 mm |
| box | stereo/right | 0.027 px | 0.011 px | +0.03 / -0.24 mm |
| Gaussian 0.5 px | photometric | 0.024 px | 0.042 px | +0.03 / -0.01 mm |
| Gaussian 0.5 px | stereo/left | 0.016 px | 0.026 px | +0.12 / +0.01 mm |
| Gaussian 0.5 px | stereo/right | 0.019 px | 0.012 px | -0.00 / -0.15 mm |
| Gaussian 0.7 px | photometric | 0.016 px | 0.027 px | +0.05 / +0.00 mm |
| Gaussian 0.7 px | stereo/left | 0.015 px | 0.023 px | +0.07 / +0.03 mm |
| Gaussian 0.7 px | stereo/right | 0.017 px | 0.009 px | -0.01 / -0.16 mm |

A blur of 0.7 px halves the pull on the photometric and the left camera and takes the left camera from
0.21 to 0.07 mm along x; 0.5 px does it on the distorted (stereo) lenses, whose blur adds to their
pixels' averaging, but hardly on the pinhole one, where it only replaces the box. The right camera's
0.15-0.24 mm along y is not the pull (its columns fall near phase 0.5, where there is none). A blur
changes every image the simulator makes and every figure from them; the renderer has the option
(``blur_px``), the rig does not use it yet.
"""

from __future__ import annotations

import numpy as np

from binpick.calib import camera_world_pose, detect_board
from binpick.sim.boards import CEILING_LIGHT, BoardSettings, board_surface, floor_board_pose
from binpick.sim.mitsuba_scene import render_camera
from binpick.sim.rig import RigSettings, photometric_camera, stereo_cameras

BLURS = (0.0, 0.5, 0.7)
SEEDS = (5, 6)


def main() -> None:
    s = BoardSettings()
    rig = RigSettings()
    left, right = stereo_cameras(rig)
    cameras = {"photometric": photometric_camera(rig), "stereo/left": left, "stereo/right": right}
    pose = floor_board_pose(s.board, s.floor_z_mm)
    surfaces = [board_surface(s.board, pose)]
    for blur in BLURS:
        for name, cam in cameras.items():
            rms, pull, off = [], [], []
            for seed in SEEDS:
                img = render_camera(cam, surfaces, lights=CEILING_LIGHT, spp=16, max_depth=2, seed=seed,
                                    sampler=s.sampler, blur_px=blur)
                det = detect_board(img, s.board)
                err = det.uv - cam.project(det.object_points @ pose[:3, :3].T + pose[:3, 3])
                col = np.round(det.object_points[:, 0] / s.board.square_mm).astype(int)
                rms.append(np.sqrt(np.mean(np.sum(err**2, axis=1))))
                pull.append(np.ptp([err[col == c, 0].mean() for c in np.unique(col)]))
                m, _ = camera_world_pose(det, cam.K, cam.distortion, pose, view=name)
                off.append(np.linalg.inv(m)[:3, 3] - cam.center)
            dx, dy = np.mean(off, axis=0)[:2]
            label = "box" if blur == 0 else f"Gaussian {blur} px"
            print(f"| {label} | {name} | {np.mean(rms):.3f} px | {np.mean(pull):.3f} px | {dx:+.2f} / {dy:+.2f} mm |",
                  flush=True)


if __name__ == "__main__":
    main()

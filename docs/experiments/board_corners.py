"""Where a rendered floor board's world-pose error comes from: the renderer's pixel sampling, the corner
refinement, the number of frames (docs/calibration.md, section 1).

Run: ``.venv/bin/python docs/experiments/board_corners.py`` (renders the default board on the floor
through the 640 × 480 photometric camera, no bin around it, 16 spp with the sensor's noise; about a
minute).

Question: how far is the photometric camera's world pose, found with its true intrinsics from the floor
board's corners, from the truth, for each sampler, with OpenCV's default corner refinement (its last step
0.1 px) and binpick's (0.01 px), from one frame and from the mean of four?

Current answer (three draws each, mean; the corners refined in the image smoothed by 1.4 px and refined
there again, as ``detect_board`` does by default): independent samples, one frame, 0.1 px refinement:
1.02 mm / 0.058°; multijitter, one frame: 0.21 mm / 0.012°; refined to 0.01 px: 0.15 mm / 0.008°; four
frames: 0.08 mm / 0.004°. The sampler matters most: independent samples leave each pixel on the print's
edges a Monte Carlo error of several per cent of the contrast, which moves the corners by some 0.1 px.
In the smoothed image what is left is mostly each frame's own noise, so the mean of four frames halves
it; refined in the sharp image the corner error was the same in every frame (the refinement locking onto
the pixel grid, ``corner_smoothing.py``) and more frames did not help.
"""

from __future__ import annotations

import numpy as np

from binpick.calib import ChArUcoBoard, camera_world_pose, detect_board, mean_of_frames
from binpick.geometry.transforms import rotation_angle
from binpick.sim.boards import BOARD_WHITE_LEVEL, CEILING_LIGHT, board_surface, floor_board_pose
from binpick.sim.mitsuba_scene import render_camera
from binpick.sim.rig import RigSettings, photometric_camera
from binpick.sim.sensor import expose


def frame(cam, board, floor, sampler: str, seed: int, rig: RigSettings) -> np.ndarray:
    img = render_camera(
        cam, [board_surface(board, floor)], lights=CEILING_LIGHT, spp=16, max_depth=2, seed=seed, sampler=sampler
    )
    return expose(
        img, white=BOARD_WHITE_LEVEL, bits=rig.bits, full_well=rig.full_well, read_noise=rig.read_noise,
        rng=np.random.default_rng(seed),
    )


def pose_error(cam, board, floor, frames: list[np.ndarray], refine_px: float) -> tuple[float, float]:
    det = mean_of_frames([detect_board(f, board, refine_px=refine_px) for f in frames])
    m, _ = camera_world_pose(det, cam.K, cam.distortion, floor)
    centre = -m[:3, :3].T @ m[:3, 3]
    turn = rotation_angle(m[:3, :3] @ cam.pose.rotation.T)
    return float(np.linalg.norm(centre - cam.center)), float(np.degrees(turn))


def main() -> None:
    rig = RigSettings()
    cam = photometric_camera(rig)
    board = ChArUcoBoard()
    floor = floor_board_pose(board, 0.2)
    cases = [("independent", 1, 0.1), ("multijitter", 1, 0.1), ("multijitter", 1, 0.01), ("multijitter", 4, 0.01)]
    for sampler, n, refine in cases:
        errs = []
        for draw in range(3):
            frames = [frame(cam, board, floor, sampler, 1000 + 10 * draw + k, rig) for k in range(n)]
            errs.append(pose_error(cam, board, floor, frames, refine))
        e = np.mean(errs, axis=0)
        print(f"{sampler}, {n} frame(s), refined to {refine} px: {e[0]:.2f} mm / {e[1]:.3f} deg (mean of 3)")


if __name__ == "__main__":
    main()

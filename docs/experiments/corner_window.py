"""How near their true place does a second corner refinement bring the board corners, and what does it do
to the focal lengths? (docs/calibration.md, section 1)

Run (the four simulated cells of ``calibration_joint.py``, each made with ``--seed K``):
``for K in 0 1 2 3; do binpick sim --boards --spp 8 --objects 3 --seed $K --out cell$K; done`` and
``.venv/bin/python docs/experiments/corner_window.py cell0 0 cell1 1`` (folder and seed pairs; some
4 min a cell on one core).

Question: ``detect_board`` finds the corners in the image smoothed by ``SMOOTH_PX``; the ChArUco
detector refines them in its 8-bit copy of that image, in a window of its own choosing. Refined again in
the smoothed image itself (OpenCV's ``cornerSubPix``) in a window of half-size 3-7 px, how far do the
corners lie from the board's corners projected through the true camera, for the floor board (some 1 m
away), the held boards (600-820 mm, tilted 10-40°) and the hand-eye views? And the focal lengths
calibrated from the held views alone, with the detector's corners and with ``detect_board``'s default
(the window ``WINDOW_PER_MARGIN`` of the markers' margin, 5 px on the floor board, 5-6 px held)? The
held boards' true poses are drawn again from the cell's seed as ``binpick.sim.boards`` drew them.

Answer (cells 0 and 1; RMS px):

| views | detector's own | 3 px | 4 px | 5 px | 6 px | 7 px |
| --- | --- | --- | --- | --- | --- | --- |
| floor board | 0.034 | 0.037 | 0.029 | 0.027 | 0.028 | 0.034 |
| held boards | 0.031 | 0.027 | 0.023 | 0.020 | 0.019 | 0.023 |
| hand-eye views | 0.039 | 0.029 | 0.024 | 0.021 | 0.019 | 0.019 |

The focal lengths from the detector's corners were short on both cells: photometric 0.051 % and
0.028-0.032 %, left 0.025-0.028 % and 0.023-0.024 %, where the corners' noise alone (the true projections
with 0.03 px of Gaussian noise, the same views) spreads them by some 0.018 %, either sign. Refined again
(``detect_board``'s default) they are within 0.013 %: +0.006/+0.007 % and -0.009/-0.004 % (photometric),
+0.001/-0.002 % and +0.013/+0.009 % (left). A window over 6 px reaches the markers on the floor board,
and one of 3 px is worse than the detector's own there, so ``detect_board`` keeps the detector's corners
when its window would be under ``MIN_WINDOW_PX`` (4 px).

What is left on the floor board is the pixel grid's pull, smaller but there: a column's corners err along
u by some 0.024 px times sin(2 pi phase), the phase being where they fall within a pixel (cell 0's
photometric camera: +0.022, +0.006, -0.021, -0.014, +0.013, +0.023, -0.006, -0.022 px at phases 0.27,
0.05, 0.83, 0.61, 0.39, 0.17, 0.95, 0.73; its right camera, whose columns all fall near phase 0.5, within
0.009 px). The floor board lies square to every camera's pixel grid, so a column's corners share one
phase and the pull does not average out over the board; it is the same in every cell. On the left
camera's phases (its columns err by -0.024 to +0.021 px) it puts the camera 0.29 mm off along x with
its true intrinsics on cell 0 (0.24 mm on cell 1). The rendered pixels integrate the print with no lens blur, which a
real lens would add and which would weaken the pull.
"""

from __future__ import annotations

import sys

import numpy as np

from binpick.calib import (
    ChArUcoBoard,
    Detection,
    calibrate_intrinsics,
    camera_world_pose,
    detect_board,
    mean_of_frames,
)
from binpick.calib.detect import refine_corners, smoothing_sigma, square_px
from binpick.io import load_bundle
from binpick.io.scene import Scene
from binpick.sim.boards import CAMERAS, BoardSettings, held_board_poses

HALF_SIZES = (3, 4, 5, 6, 7)


def refined(image: np.ndarray, det: Detection, board: ChArUcoBoard, half: int) -> np.ndarray:
    """The detector's corners refined again in the smoothed image, in a ``2 half + 1`` px window."""
    import cv2

    sigma = smoothing_sigma(square_px(det, board))
    return refine_corners(cv2.GaussianBlur(np.asarray(image, dtype=np.float32), (0, 0), sigma), det.uv, half)


def views(scene: Scene, seed: int) -> list[tuple[str, str, str, np.ndarray]]:
    """(kind, role, camera, board-to-world) of every board view whose true pose is known."""
    s = BoardSettings()
    rng = np.random.default_rng([seed, 33])  # as add_board_sets draws the held poses
    photo, left, right = (scene.cameras[k] for k in CAMERAS)
    own = held_board_poses([photo], s, s.camera_views, rng)
    pair = held_board_poses([left, right, photo], s, s.stereo_views, rng)
    out = [("held", f"calibration/board/photometric/{k}", "photometric", m) for k, m in enumerate(own)]
    for k, m in enumerate(pair):
        out += [("held", f"calibration/board/stereo/{k}/{c.split('/')[-1]}", c, m) for c in CAMERAS]
    floor = np.asarray(scene.calibration["cameras"]["floor"]["board_to_world"], dtype=np.float64)
    out += [("floor", r, scene.image_cameras[r], floor) for r in sorted(scene.images) if "/board/floor/" in r]
    held = scene.truth["calibration/world_from_board"]
    out += [("hand-eye", f"calibration/hand_eye/{k}", "photometric", m) for k, m in enumerate(held)]
    return out


def floor_phases(scene: Scene, folder: str) -> None:
    """What is left on the floor board: each camera's mean error along u of the corners of each board
    column (the frames averaged), beside those corners' sub-pixel phase (0 at a pixel's centre)."""
    board = ChArUcoBoard.from_dict(scene.calibration["cameras"]["board"])
    floor = np.asarray(scene.calibration["cameras"]["floor"]["board_to_world"], dtype=np.float64)
    for cam in CAMERAS:
        roles = [r for r in sorted(scene.images) if r.startswith(f"calibration/board/floor/{cam}/")]
        det = mean_of_frames([detect_board(scene.images[r], board) for r in roles])
        true = scene.cameras[cam].project(det.object_points @ floor[:3, :3].T + floor[:3, 3])
        col = np.round(det.object_points[:, 0] / board.square_mm).astype(int)
        cols = np.unique(col)
        du = " ".join(f"{np.mean(det.uv[col == c, 0] - true[col == c, 0]):+.3f}" for c in cols)
        phase = " ".join(f"{np.mean(true[col == c, 0] % 1.0):.2f}" for c in cols)
        c = scene.cameras[cam]
        pose, _ = camera_world_pose(det, c.K, c.distortion, floor, view=cam)  # with the true intrinsics
        off = np.linalg.inv(pose)[:3, 3] - c.center
        print(
            f"{folder} floor {cam}: error along u by column {du} px; phase {phase}; "
            f"centre from the floor board alone, true intrinsics, off by {np.round(off, 2)} mm (world)"
        )


def main(pairs: list[str]) -> None:
    sq: dict[tuple[str, object], list[np.ndarray]] = {}
    for folder, seed in zip(pairs[::2], map(int, pairs[1::2]), strict=True):
        scene = load_bundle(folder)
        floor_phases(scene, folder)
        board = ChArUcoBoard.from_dict(scene.calibration["cameras"]["board"])
        found: dict[str, dict[str, dict[str, Detection]]] = {"photometric": {}, "stereo/left": {}}
        for kind, role, cam, pose in views(scene, seed):
            det = detect_board(scene.images[role], board, window_per_margin=0)
            true = scene.cameras[cam].project(det.object_points @ pose[:3, :3].T + pose[:3, 3])
            sq.setdefault((kind, "own"), []).append(np.sum((det.uv - true) ** 2, axis=1))
            for h in HALF_SIZES:
                uv = refined(scene.images[role], det, board, h)
                sq.setdefault((kind, h), []).append(np.sum((uv - true) ** 2, axis=1))
            own_views = role.startswith("calibration/board/photometric/") or role.endswith("/left")
            if kind == "held" and cam in found and own_views:
                found[cam].setdefault("own", {})[role] = det
                found[cam].setdefault("default", {})[role] = detect_board(scene.images[role], board)
        for cam, sets in found.items():
            t = scene.cameras[cam]
            cells = []
            for label, dets in sets.items():
                k = calibrate_intrinsics(dets).K
                cells.append(f"{label}: fx {100 * (k[0, 0] / t.fx - 1):+.3f} %, fy {100 * (k[1, 1] / t.fy - 1):+.3f} %")
            print(f"{folder} {cam} focal from {len(sets['own'])} held views: " + "; ".join(cells), flush=True)
    for kind in ("floor", "held", "hand-eye"):
        cells = [f"{h}: {np.sqrt(np.mean(np.concatenate(sq[(kind, h)]))):.3f}" for h in ("own", *HALF_SIZES)]
        print(f"{kind} RMS px, detector's own and by half-size: " + ", ".join(cells))


if __name__ == "__main__":
    main(sys.argv[1:])

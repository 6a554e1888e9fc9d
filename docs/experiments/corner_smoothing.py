"""How far from their true place are the board corners found, with and without smoothing? (docs/calibration.md)

Run (the four simulated cells of ``calibration_joint.py``):
``for K in 0 1 2 3; do binpick sim --boards --spp 8 --objects 3 --seed K --out cellK; done`` and
``.venv/bin/python docs/experiments/corner_smoothing.py cell0 cell1 cell2 cell3``.

Question: the board's images in the simulator integrate the print over each pixel with no lens blur,
and a camera calibrated from them lay up to 1 mm from its true place. Where are the corners
:func:`binpick.calib.detect_board` finds in the views whose true board pose the bundle records (the
floor board's frames, some 1 m from each camera, and the hand-eye views, 600-820 mm from the
photometric camera), against the board's corners projected through the true camera, as the image is
smoothed by a Gaussian of sigma 0 (OpenCV's refinement on the image as it is), 0.7, 1.4 and 2 px
before the corners are refined?

Answer (cells 0-3): unsmoothed, the refinement locks onto the pixel grid: the floor board's corners lie
0.082-0.089 px (RMS) from their true place in every camera, and alike in every frame (more samples per
pixel do not change it: 16, 64 and 256 gave 0.088, 0.086 and 0.086 px in one view), and the hand-eye
views' 0.064-0.077 px. Smoothed by 1.4 px the floor views' corners lie 0.031-0.039 px off and the
hand-eye views' 0.035-0.044 px; by 2 px the hand-eye views are worse again (0.038-0.047 px) and so is the
photometric camera's floor view (0.036-0.041 px). ``SMOOTH_PX`` is 1.4, and at most 3 % of a square's
size in the image (``SMOOTH_PER_SQUARE``) so that a small board keeps its markers' bits apart; a corner
found only in the sharp image keeps its sharp position. (The corners here are the ChArUco detector's
own refinement, ``window_per_margin=0``; ``detect_board`` now refines them again in the smoothed image,
``corner_window.py``.)
"""

from __future__ import annotations

import re
import sys

import numpy as np

from binpick.calib import ChArUcoBoard, Detection, detect_board
from binpick.geometry.camera import Camera
from binpick.io import load_bundle
from binpick.io.scene import Scene

SIGMAS = (0.0, 0.7, 1.4, 2.0)


def rms_off(det: Detection, camera: Camera, world_from_board: np.ndarray) -> float:
    """RMS distance (px) of the corners found from the board's corners projected through ``camera``."""
    true = camera.project(det.object_points @ world_from_board[:3, :3].T + world_from_board[:3, 3])
    return float(np.sqrt(np.mean(np.sum((det.uv - true) ** 2, axis=1))))


def views(scene: Scene) -> list[tuple[str, str, np.ndarray]]:
    """(role, camera, board-to-world) of every view whose true board pose the bundle records."""
    floor = np.asarray(scene.calibration["cameras"]["floor"]["board_to_world"], dtype=np.float64)
    out = [(r, scene.image_cameras[r], floor) for r in sorted(scene.images) if r.startswith("calibration/board/floor/")]
    held = scene.truth["calibration/world_from_board"]
    rx = re.compile(r"calibration/hand_eye/(\d+)")
    out += [(r, "photometric", held[int(m.group(1))]) for r in sorted(scene.images) if (m := rx.fullmatch(r))]
    return out


def samples_per_pixel() -> None:
    """The floor board through the 640 x 480 photometric camera (no bin around it) at 16, 64 and 256 spp,
    its corners refined in the sharp image: Monte Carlo noise falls with the samples, locking does not."""
    from binpick.sim.boards import CEILING_LIGHT, BoardSettings, board_surface, floor_board_pose
    from binpick.sim.mitsuba_scene import render_camera
    from binpick.sim.rig import RigSettings, photometric_camera

    settings = BoardSettings()
    cam = photometric_camera(RigSettings())
    pose = floor_board_pose(settings.board, settings.floor_z_mm)
    for spp in (16, 64, 256):
        img = render_camera(cam, [board_surface(settings.board, pose)], lights=CEILING_LIGHT, spp=spp, max_depth=2,
                            seed=5, sampler=settings.sampler)
        off = rms_off(detect_board(img, settings.board, smooth_px=0, window_per_margin=0), cam, pose)
        print(f"floor board, {spp} spp, refined sharp: {off:.3f} px")


def main(folders: list[str]) -> None:
    samples_per_pixel()
    for folder in folders:
        scene = load_bundle(folder)
        board = ChArUcoBoard.from_dict(scene.calibration["cameras"]["board"])
        groups: dict[str, list[list[float]]] = {}
        for role, cam, pose in views(scene):
            group = "hand-eye" if role.startswith("calibration/hand_eye/") else f"floor {cam}"
            found = [detect_board(scene.images[role], board, smooth_px=s, window_per_margin=0) for s in SIGMAS]
            errs = [rms_off(det, scene.cameras[cam], pose) for det in found]
            groups.setdefault(group, []).append(errs)
        for group, rows in groups.items():
            a = np.array(rows)
            cells = ", ".join(f"sigma {s:g}: {np.sqrt(np.mean(a[:, k] ** 2)):.3f} px" for k, s in enumerate(SIGMAS))
            print(f"{folder} {group} ({len(rows)} views): {cells}")


if __name__ == "__main__":
    main(sys.argv[1:])

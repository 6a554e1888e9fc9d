"""Do the simulator's distorted lenses draw the board where the lens model says? (docs/calibration.md, section 1)

Run: ``.venv/bin/python docs/experiments/lens_pixels.py`` (eight board views through the 640 x 480 left
stereo camera, k1 = -0.02, 16 spp, each rendered four ways; about a minute).

Question: a distorted lens is rendered through a pinhole image. Where do the board corners found in the
lens's image lie against the board's corners projected through the lens model, radially (positive
outwards), when the lens image is (a) the pinhole image of lens-sized pixels resampled bilinearly at the
lens pixels' centres (how the simulator rendered a distorted lens before), (b) the same resampled
bicubically, (c) each lens pixel averaging a pinhole image twice as fine at 2 x 2 points of its own
footprint (``render_camera`` now), and (d) the same camera without distortion, rendered directly; with
the corners refined in the image as it is and in the image smoothed by ``SMOOTH_PX``?

Answer (mean radial error of the corners 60-100 % of the farthest one's radius out, about 300 px at the
far end, ± its standard error of some 0.002-0.005 px):

| lens image | refined sharp | refined smoothed |
| --- | --- | --- |
| (a) resampled, bilinear | -0.023 px | -0.005 px |
| (b) resampled, bicubic | -0.000 px | +0.029 px |
| (c) lens pixels integrated | +0.006 px | +0.004 px |
| (d) no distortion | +0.002 px | +0.003 px |

Only (c) draws the corners where (d) does with either refinement: a resampled image's error depends on
how the detector meets its interpolation, which no choice of interpolation removes. With the old
rendering and the old (sharp) refinement the outer corners lay 0.023 px inwards, which the calibration
takes as a stronger barrel distortion and a shorter focal length. (The corners are the ChArUco
detector's own refinement, ``window_per_margin=0``, as when this was measured; ``corner_window.py``
measures the refinement ``detect_board`` adds.)
"""

from __future__ import annotations

import numpy as np

from binpick.calib import detect_board
from binpick.calib.detect import SMOOTH_PX, radial_offsets
from binpick.geometry.camera import Camera
from binpick.sim.boards import CEILING_LIGHT, BoardSettings, board_surface, held_board_poses
from binpick.sim.mitsuba_scene import render, render_camera
from binpick.sim.rig import RigSettings, stereo_cameras

SPP = 16


def resampled(camera: Camera, surfaces: list, interpolation: int, seed: int) -> np.ndarray:
    """The lens image as the pinhole image of lens-sized pixels resampled at the lens pixels' centres."""
    import cv2

    xy = camera.pixel_rays(camera.pixel_grid().reshape(-1, 2))[:, :2]
    half_w = int(np.ceil(np.abs(xy[:, 0]).max() * camera.fx)) + 2
    half_h = int(np.ceil(np.abs(xy[:, 1]).max() * camera.fy)) + 2
    wide = Camera(2 * half_w + 1, 2 * half_h + 1, camera.fx, camera.fy, half_w, half_h, camera.pose)
    img = render(wide, surfaces, lights=CEILING_LIGHT, spp=SPP, max_depth=2, seed=seed, sampler="multijitter")
    mx = (xy[:, 0] * camera.fx + half_w).reshape(camera.height, camera.width).astype(np.float32)
    my = (xy[:, 1] * camera.fy + half_h).reshape(camera.height, camera.width).astype(np.float32)
    return cv2.remap(img, mx, my, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def main() -> None:
    import cv2

    left, _ = stereo_cameras(RigSettings())
    pinhole = Camera.from_dict({**left.to_dict(), "distortion": [0.0] * 5})
    settings = BoardSettings()
    poses = held_board_poses([left], settings, 8, np.random.default_rng(1))
    ways = {
        "(a) resampled, bilinear": (left, lambda s, k: resampled(left, s, cv2.INTER_LINEAR, k)),
        "(b) resampled, bicubic": (left, lambda s, k: resampled(left, s, cv2.INTER_CUBIC, k)),
        "(c) lens pixels integrated": (left, lambda s, k: render_camera(
            left, s, lights=CEILING_LIGHT, spp=SPP, max_depth=2, seed=k, sampler="multijitter")),
        "(d) no distortion": (pinhole, lambda s, k: render_camera(
            pinhole, s, lights=CEILING_LIGHT, spp=SPP, max_depth=2, seed=k, sampler="multijitter")),
    }
    for label, (cam, draw) in ways.items():
        images = [draw([board_surface(settings.board, wb)], k) for k, wb in enumerate(poses)]
        for smooth in (0.0, SMOOTH_PX):
            found = [radial_offsets(detect_board(img, settings.board, smooth_px=smooth, window_per_margin=0), cam, wb)
                     for img, wb in zip(images, poses, strict=True)]
            r, e = (np.concatenate(a) for a in zip(*found, strict=True))
            outer = r > 0.6 * r.max()
            print(f"{label}, corners refined {'smoothed' if smooth else 'sharp'}: outer corners "
                  f"{e[outer].mean():+.4f} px (± {e[outer].std() / np.sqrt(outer.sum()):.4f}, {outer.sum()} corners "
                  f"out to {r.max():.0f} px)", flush=True)

if __name__ == "__main__":
    main()

"""How many held views the photometric camera needs for its world pose (docs/calibration.md, section 1).

Run: ``.venv/bin/python docs/experiments/calibration_views.py`` (projected corners, no rendering; some
seconds).

Question: the photometric camera is calibrated alone, so its focal length's error moves its distance to
the floor board alike (0.04 % at 1 m is 0.4 mm). With 15 or 20 held views of the default board
(BoardSettings' poses, corners with 0.035 px of noise a coordinate, as precise as the rendered boards'),
and the floor board's corners averaged over 4 frames, how far are the focal length and the world pose
from the truth?

Current answer (12 draws): 15 views, focal 0.035 % median (0.086 % worst), world pose 0.44 mm median
(0.91 mm worst); 20 views, 0.019 % (0.035 %) and 0.30 mm (0.51 mm).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from binpick.calib import Detection, calibrate_intrinsics, camera_world_pose
from binpick.sim.boards import BoardSettings, floor_board_pose, held_board_poses
from binpick.sim.rig import RigSettings, photometric_camera

NOISE_PX = 0.035


def seen(cam, world_from_board, board, rng) -> Detection:
    c = board.corners()
    uv = cam.project(c @ world_from_board[:3, :3].T + world_from_board[:3, 3])
    ok = np.isfinite(uv).all(1) & (uv >= 2).all(1) & (uv[:, 0] < cam.width - 2) & (uv[:, 1] < cam.height - 2)
    ids = np.flatnonzero(ok).astype(np.int32)
    return Detection(ids, uv[ok] + rng.normal(0, NOISE_PX, (len(ids), 2)), c[ok], (cam.width, cam.height))


def draw(views: int, rng: np.random.Generator) -> tuple[float, float]:
    s = replace(BoardSettings(), camera_views=views)
    cam = photometric_camera(RigSettings())
    floor = floor_board_pose(s.board, s.floor_z_mm)
    held = held_board_poses([cam], s, views, rng)
    cal = calibrate_intrinsics({f"v{k}": seen(cam, m, s.board, rng) for k, m in enumerate(held)})
    frames = [seen(cam, floor, s.board, rng) for _ in range(4)]
    det = Detection(frames[0].ids, np.mean([f.uv for f in frames], axis=0), frames[0].object_points, (640, 480))
    m, _ = camera_world_pose(det, cal.K, cal.distortion, floor)
    focal = 100 * max(abs(cal.K[0, 0] / cam.fx - 1), abs(cal.K[1, 1] / cam.fy - 1))
    return focal, float(np.linalg.norm(-m[:3, :3].T @ m[:3, 3] - cam.center))


def main() -> None:
    for views in (15, 20):
        e = np.array([draw(views, np.random.default_rng([33, k])) for k in range(12)])
        print(
            f"{views} views: focal {np.median(e[:, 0]):.3f} % median ({e[:, 0].max():.3f} % worst), "
            f"world pose {np.median(e[:, 1]):.2f} mm median ({e[:, 1].max():.2f} mm worst)"
        )


if __name__ == "__main__":
    main()

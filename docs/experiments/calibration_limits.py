"""What one floor-board view and fifteen hand-eye views can fix (docs/calibration.md).

Run: ``.venv/bin/python docs/experiments/calibration_limits.py`` (synthetic corners, no rendering; a few
seconds).

1. A camera's world pose from one view of the default board (9 × 7 squares of 40 mm) lying on the floor,
   1 m below the 640 × 480, 30° photometric camera, with the true intrinsics and Gaussian corner noise,
   50 draws each. Current answer: mean error 0.92 mm / 0.052° at 0.05 px, 1.94 mm / 0.110° at 0.1 px,
   3.44 mm / 0.196° at 0.2 px: a flat board far away fixes the tilt poorly (a small tilt and a sideways
   shift move its corners almost alike), so 0.5 mm / 0.05° asks for corners better than 0.05 px.
2. Eye-to-hand (:func:`binpick.calib.solve_hand_eye`) on 15 views of the board on the flange, corners with
   0.1 px noise, flange poses reported with 0.1 mm / 0.01° noise, 10 seeds. Current answer: camera-from-
   base error mean 0.35 mm / 0.023°, worst 0.96 mm / 0.054°.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from binpick.calib import Detection, board_pose, camera_world_pose, solve_hand_eye
from binpick.geometry.transforms import rotation_angle
from binpick.sim.boards import BoardSettings, floor_board_pose, held_board_poses, reported_flange_poses
from binpick.sim.rig import RigSettings, photometric_camera


def floor_view() -> None:
    s = BoardSettings()
    cam = photometric_camera(RigSettings())
    floor = floor_board_pose(s.board, s.floor_z_mm)
    c = s.board.corners()
    uv = cam.project(c @ floor[:3, :3].T + floor[:3, 3])
    rng = np.random.default_rng(0)
    for sigma in (0.05, 0.1, 0.2):
        err = []
        for _ in range(50):
            d = Detection(np.arange(len(c), dtype=np.int32), uv + rng.normal(0, sigma, uv.shape), c, (640, 480))
            m, _ = camera_world_pose(d, cam.K, cam.distortion, floor)
            centre = -m[:3, :3].T @ m[:3, 3]
            err.append(
                (np.linalg.norm(centre - cam.center), np.degrees(rotation_angle(m[:3, :3] @ cam.pose.rotation.T)))
            )
        e = np.mean(err, axis=0)
        print(f"floor view, corner noise {sigma:.2f} px: world pose {e[0]:.2f} mm / {e[1]:.3f} deg (mean of 50)")


def hand_eye() -> None:
    s = BoardSettings()
    cam = photometric_camera(RigSettings())
    errs = []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        held = held_board_poses([cam], s, 15, rng)
        _, reported = reported_flange_poses(held, s, rng)
        seen = []
        for wb in held:
            c = s.board.corners()
            uv = cam.project(c @ wb[:3, :3].T + wb[:3, 3])
            ok = np.isfinite(uv).all(1) & (uv[:, 0] > 0) & (uv[:, 0] < 639) & (uv[:, 1] > 0) & (uv[:, 1] < 479)
            d = Detection(
                np.flatnonzero(ok).astype(np.int32), uv[ok] + rng.normal(0, 0.1, (ok.sum(), 2)), c[ok], (640, 480)
            )
            seen.append(board_pose(d, cam.K, cam.distortion)[0])
        sol = solve_hand_eye(seen, reported)
        true = cam.pose.matrix() @ s.world_from_base()
        r = Rotation.from_matrix(sol.cam_from_base[:3, :3] @ true[:3, :3].T).magnitude()
        errs.append((np.linalg.norm(sol.cam_from_base[:3, 3] - true[:3, 3]), np.degrees(r)))
    e = np.array(errs)
    print(
        f"hand-eye, 15 views, 10 seeds: camera from base {e[:, 0].mean():.2f} mm / {e[:, 1].mean():.3f} deg mean, "
        f"{e[:, 0].max():.2f} mm / {e[:, 1].max():.3f} deg worst"
    )


if __name__ == "__main__":
    floor_view()
    hand_eye()

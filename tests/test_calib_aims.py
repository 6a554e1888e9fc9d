"""The calibration chain (intrinsics, stereo pair, world poses) meets the issue's aims on the full-size
cell's geometry, from corners as precise as the rendered boards' (0.035 px a coordinate): projected
corners, no rendering (tests/test_calib_cameras.py renders small boards)."""

import numpy as np

from binpick.calib import Detection, calibrate_intrinsics, calibrate_pair, camera_world_pose, rig_world_pose
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform, rotation_angle
from binpick.sim.boards import BoardSettings, floor_board_pose, held_board_poses
from binpick.sim.rig import RigSettings, photometric_camera, stereo_cameras

NOISE_PX = 0.035  # the rendered boards' corners: RMS reprojection 0.04-0.05 px (docs/calibration.md)
FRAMES = 4  # of the floor board, averaged


def _seen(cam: Camera, world_from_board: np.ndarray, s: BoardSettings, rng, sigma: float) -> Detection:
    c = s.board.corners()
    uv = cam.project(c @ world_from_board[:3, :3].T + world_from_board[:3, 3])
    ok = np.isfinite(uv).all(1) & (uv >= 2).all(1) & (uv[:, 0] < cam.width - 2) & (uv[:, 1] < cam.height - 2)
    ids = np.flatnonzero(ok).astype(np.int32)
    return Detection(ids, uv[ok] + rng.normal(0, sigma, (len(ids), 2)), c[ok], (cam.width, cam.height))


def _error(cam: Camera, k, dist, world_to_cam) -> dict:
    est = Camera(cam.width, cam.height, k[0, 0], k[1, 1], k[0, 2], k[1, 2], RigidTransform.from_matrix(world_to_cam),
                 dist)
    return {
        "focal_pct": 100 * max(abs(est.fx / cam.fx - 1), abs(est.fy / cam.fy - 1)),
        "principal_px": float(np.hypot(est.cx - cam.cx, est.cy - cam.cy)),
        "position_mm": float(np.linalg.norm(est.center - cam.center)),
        "rotation_deg": float(np.degrees(rotation_angle(est.pose.rotation @ cam.pose.rotation.T))),
    }


def _chain(rng) -> dict:
    """One draw: every camera's errors, and the baseline's."""
    rig, s = RigSettings(), BoardSettings()
    photometric = photometric_camera(rig)
    left, right = stereo_cameras(rig)
    floor = floor_board_pose(s.board, s.floor_z_mm)

    def floor_view(cam):
        frames = [_seen(cam, floor, s, rng, NOISE_PX) for _ in range(FRAMES)]
        return Detection(frames[0].ids, np.mean([f.uv for f in frames], axis=0), frames[0].object_points,
                         frames[0].image_size)

    held = held_board_poses([photometric], s, s.camera_views, rng)
    cal_p = calibrate_intrinsics({f"v{k}": _seen(photometric, m, s, rng, NOISE_PX) for k, m in enumerate(held)})
    assert cal_p.rms_px <= 0.3
    pose_p, _ = camera_world_pose(floor_view(photometric), cal_p.K, cal_p.distortion, floor)
    errors = {"photometric": _error(photometric, cal_p.K, cal_p.distortion, pose_p)}

    pairs = held_board_poses([left, right], s, s.stereo_views, rng)
    dl = {f"v{k}": _seen(left, m, s, rng, NOISE_PX) for k, m in enumerate(pairs)}
    dr = {f"v{k}": _seen(right, m, s, rng, NOISE_PX) for k, m in enumerate(pairs)}
    cal_l, cal_r = calibrate_intrinsics(dl), calibrate_intrinsics(dr)
    st = calibrate_pair(dl, dr, cal_l, cal_r)
    errors["baseline_mm"] = abs(st.baseline_mm - np.linalg.norm(left.center - right.center))
    errors["rms_px"] = max(cal_p.rms_px, cal_l.rms_px, cal_r.rms_px)
    poses, _ = rig_world_pose(
        {"stereo/left": floor_view(left), "stereo/right": floor_view(right)},
        {"stereo/left": (st.left_K, st.left_distortion), "stereo/right": (st.right_K, st.right_distortion)},
        {"stereo/left": np.eye(4), "stereo/right": st.right_from_left},
        floor,
    )
    errors["stereo/left"] = _error(left, st.left_K, st.left_distortion, poses["stereo/left"])
    errors["stereo/right"] = _error(right, st.right_K, st.right_distortion, poses["stereo/right"])
    return errors


AIMS = {"focal_pct": 0.2, "principal_px": 1.0, "position_mm": 0.5, "rotation_deg": 0.05}


def test_the_calibration_chain_meets_the_aims_on_the_cells_geometry():
    # eight draws: the median within the aims, every draw within twice them (the world pose's
    # spread is wide: one view of a flat board, see docs/experiments/calibration_limits.py)
    draws = [_chain(np.random.default_rng([33, k])) for k in range(8)]
    assert max(d["rms_px"] for d in draws) <= 0.3
    assert np.median([d["baseline_mm"] for d in draws]) <= 0.2
    for name in ("photometric", "stereo/left", "stereo/right"):
        for key, aim in AIMS.items():
            values = [d[name][key] for d in draws]
            assert np.median(values) <= aim, (name, key, np.round(values, 3))
            assert max(values) <= 2 * aim, (name, key, np.round(values, 3))

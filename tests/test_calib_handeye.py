"""Eye-to-hand calibration on synthetic views: known transforms recovered, bad input named."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from binpick.calib import ChArUcoBoard, Detection, board_pose, solve_hand_eye
from binpick.errors import CalibrationError
from binpick.geometry.poses import pose_matrix
from binpick.sim.boards import BoardSettings, held_board_poses, reported_flange_poses
from binpick.sim.rig import RigSettings, photometric_camera


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(Rotation.from_matrix(a[:3, :3] @ b[:3, :3].T).as_rotvec())))


def _views(n: int, *, pixel_noise: float = 0.1, seed: int = 0):
    """Corners of the board on the flange projected through the photometric camera, with pixel noise."""
    s = BoardSettings()
    cam = photometric_camera(RigSettings())
    rng = np.random.default_rng(seed)
    held = held_board_poses([cam], s, n, rng)
    _, reported = reported_flange_poses(held, s, rng)
    corners = s.board.corners()
    dets = []
    for wb in held:
        uv = cam.project(corners @ wb[:3, :3].T + wb[:3, 3])
        ok = np.isfinite(uv).all(1) & (uv[:, 0] > 0) & (uv[:, 0] < cam.width - 1) & (uv[:, 1] > 0)
        ok &= uv[:, 1] < cam.height - 1
        uv = uv + rng.normal(0, pixel_noise, uv.shape)
        ids = np.flatnonzero(ok).astype(np.int32)
        dets.append(Detection(ids, uv[ok], corners[ok], (cam.width, cam.height)))
    seen = [board_pose(d, cam.K, cam.distortion, view=f"v{k}")[0] for k, d in enumerate(dets)]
    true_cam_from_base = cam.pose.matrix() @ s.world_from_base()
    return s, cam, seen, reported, dets, true_cam_from_base


def test_hand_eye_recovers_a_known_transform():
    s, cam, seen, reported, dets, truth = _views(15)
    sol = solve_hand_eye(seen, reported, detections=dets, K=cam.K, distortion=cam.distortion)
    # the aim: within 1 mm and 0.1 degree at 0.1 mm / 0.01 degree flange noise
    assert np.linalg.norm(sol.cam_from_base[:3, 3] - truth[:3, 3]) < 1.0
    assert _angle_deg(sol.cam_from_base, truth) < 0.1
    fb = s.flange_from_board_matrix()
    assert np.linalg.norm(sol.flange_from_board[:3, 3] - fb[:3, 3]) < 1.0
    assert sol.rms_px < 0.6 and sol.position_residual_mm.max() < 2.0
    assert np.isnan(solve_hand_eye(seen, reported).rms_px)  # without the corners, no reprojection error


def test_hand_eye_bad_input_names_the_views():
    _, cam, seen, reported, _, _ = _views(6)
    with pytest.raises(CalibrationError, match="at least 5 views"):
        solve_hand_eye(seen[:3], reported[:3], views=["a", "b", "c"])
    same = [pose_matrix(reported[0][:3, :3], reported[0][:3, 3] + [10.0 * k, 0, 0]) for k in range(6)]
    with pytest.raises(CalibrationError, match="within 5 deg of view0"):
        solve_hand_eye(seen, same)
    one_axis = [
        pose_matrix(Rotation.from_euler("z", 12.0 * k, degrees=True).as_matrix() @ reported[0][:3, :3], [0, 0, 0])
        for k in range(6)
    ]
    with pytest.raises(CalibrationError, match="single axis"):
        solve_hand_eye(seen, [reported[0] @ np.linalg.inv(reported[0]) @ m for m in one_axis])
    empty = Detection(np.zeros(0, np.int32), np.zeros((0, 2)), np.zeros((0, 3)), (640, 480))
    with pytest.raises(CalibrationError, match="not detected in calibration/hand_eye/3"):
        board_pose(empty, cam.K, cam.distortion, view="calibration/hand_eye/3")


def test_board_model_round_trips():
    b = ChArUcoBoard(5, 4, 50.0, 37.0, "5X5_100")
    assert ChArUcoBoard.from_dict(b.to_dict()) == b
    assert b.corners().shape == (b.n_corners, 3)
    assert b.image(2.0).shape == (400, 500)
    with pytest.raises(Exception, match="marker_mm"):
        ChArUcoBoard(5, 4, 50.0, 60.0)

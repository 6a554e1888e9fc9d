"""Camera calibration on small rendered ChArUco boards: detection, intrinsics, stereo, world poses,
the bundle's calibration.json and the CLI."""

import json
import re

import numpy as np
import pytest

from binpick.calib import ChArUcoBoard, Detection, detect_board, mean_of_frames
from binpick.calib.detect import SMOOTH_PX, WINDOW_PER_MARGIN
from binpick.errors import InputError
from binpick.io.scene import Scene
from binpick.sim.boards import CAMERAS, BoardSettings, board_sets_scene
from binpick.sim.rig import RigSettings

# a board with big squares, so that 320 x 240 images resolve its markers (about 3 px per marker bit)
SMALL = BoardSettings(
    board=ChArUcoBoard(7, 5, 50.0, 38.0),
    camera_views=7,
    stereo_views=7,
    hand_eye_views=5,
    distance_mm=(650.0, 820.0),
    spp=4,
    floor_frames=2,
)


@pytest.fixture(scope="module")
def board_scene() -> Scene:
    scene = board_sets_scene(RigSettings(width=320, height=240), SMALL, seed=5, in_bin=False)
    scene.meta = {"generator": "binpick.sim"}
    return scene


def test_board_is_detected_where_it_was_rendered(board_scene):
    cam = board_scene.cameras["photometric"]
    floor = np.asarray(board_scene.calibration["cameras"]["floor"]["board_to_world"])
    det = detect_board(board_scene.images["calibration/board/floor/photometric/0"], SMALL.board)
    assert len(det) == SMALL.board.n_corners  # the whole board, at 320 x 240
    world = det.object_points @ floor[:3, :3].T + floor[:3, 3]
    err = np.linalg.norm(det.uv - cam.project(world), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.3


def test_corners_refined_in_the_smoothed_image_lie_nearer_their_true_place(board_scene):
    """On a sharp image the corner refinement locks onto the pixel grid; refined in the smoothed image the
    corners of the floor frames and the hand-eye views lie nearer where the true cameras project them, and
    the board's small size in a 320 x 240 image costs no corner found in the sharp one."""
    floor = np.asarray(board_scene.calibration["cameras"]["floor"]["board_to_world"])
    views = [(f"calibration/board/floor/{c}/{k}", c, floor) for c in CAMERAS for k in range(SMALL.floor_frames)]
    held = board_scene.truth["calibration/world_from_board"]
    views += [(f"calibration/hand_eye/{k}", "photometric", m) for k, m in enumerate(held)]
    off: dict[float, list[np.ndarray]] = {0.0: [], SMOOTH_PX: []}
    for role, cam, pose in views:
        sharp, smooth = (detect_board(board_scene.images[role], SMALL.board, smooth_px=s) for s in off)
        assert np.isin(sharp.ids, smooth.ids).all(), role
        for s, det in zip(off, sharp.common(smooth), strict=True):
            true = board_scene.cameras[cam].project(det.object_points @ pose[:3, :3].T + pose[:3, 3])
            off[s].append(np.linalg.norm(det.uv - true, axis=1))
    rms = {s: float(np.sqrt(np.mean(np.concatenate(e) ** 2))) for s, e in off.items()}
    assert rms[SMOOTH_PX] < 0.9 * rms[0.0], rms


def tilted_board_image(board: ChArUcoBoard, cam_from_board: np.ndarray, f: float = 1194.0) -> np.ndarray:
    """A 640 x 480 pinhole image of the print at ``cam_from_board``: the print warped onto a 4x finer
    pixel grid and each pixel averaged over its 4 x 4 sub-pixels, with a little sensor noise."""
    import cv2

    ppm, s = 8.0, 4
    texels = board.image(ppm).astype(np.float32) / 255.0 * 0.8 + 0.1
    fine = np.array([[f * s, 0, 320.0 * s - 0.5], [0, f * s, 240.0 * s - 0.5], [0, 0, 1]])
    print_to_mm = np.array([[1 / ppm, 0, 0.5 / ppm], [0, 1 / ppm, 0.5 / ppm], [0, 0, 1]])
    r, t = cam_from_board[:3, :3], cam_from_board[:3, 3]
    h = fine @ np.column_stack([r[:, 0], r[:, 1], t]) @ print_to_mm
    big = cv2.warpPerspective(texels, h, (640 * s, 480 * s), flags=cv2.INTER_LINEAR, borderValue=0.3)
    img = cv2.resize(big, (640, 480), interpolation=cv2.INTER_AREA)
    return img + np.random.default_rng(0).normal(0, 0.003, img.shape).astype(np.float32)


def test_corners_refined_again_unquantised_lie_nearer_than_the_detectors_own():
    """The ChArUco detector refines in its 8-bit copy of the smoothed image, in its own window; refined
    again in the smoothed image itself, in a window scaled to the markers' margin, the corners of boards
    tilted 10-40° at 650-800 mm lie nearer their true place (on rendered boards this removed a 0.03-0.05 %
    shortfall of the focal lengths, docs/experiments/corner_window.py)."""
    from scipy.spatial.transform import Rotation

    board = ChArUcoBoard()
    w, h = board.size_mm
    rng = np.random.default_rng(1)
    err: dict[float, list[np.ndarray]] = {0.0: [], WINDOW_PER_MARGIN: []}
    for _ in range(6):
        a = rng.uniform(0, 2 * np.pi)
        tilt = Rotation.from_rotvec(np.radians(rng.uniform(10, 40)) * np.array([np.cos(a), np.sin(a), 0.0]))
        r = tilt.as_matrix() @ Rotation.from_rotvec([0, 0, rng.uniform(-0.7, 0.7)]).as_matrix()
        m = np.eye(4)
        m[:3, :3] = r
        m[:3, 3] = [rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(650, 800)] - r @ [w / 2, h / 2, 0]
        img = tilted_board_image(board, m)
        for wpm, out in err.items():
            det = detect_board(img, board, window_per_margin=wpm)
            p = det.object_points @ r.T + m[:3, 3]
            out.append(det.uv - (p[:, :2] / p[:, 2:] * 1194.0 + [319.5, 239.5]))
    rms = {k: float(np.sqrt(np.mean(np.sum(np.concatenate(e) ** 2, axis=1)))) for k, e in err.items()}
    assert len(np.concatenate(err[0.0])) >= 150
    assert rms[WINDOW_PER_MARGIN] < 0.85 * rms[0.0], rms


def test_cameras_are_calibrated_from_the_boards(board_scene):
    from binpick.pipeline.cameras import calibrate_cameras, calibration_errors

    doc = calibrate_cameras(board_scene)
    err = calibration_errors(board_scene.cameras, doc)
    for name in ("photometric", "stereo/left", "stereo/right"):
        e = err[name]
        # 7 views at 320 x 240; docs/calibration.md gives the figures for 15 views at 640 x 480
        assert e["focal_pct"] < 1.0, (name, e)
        assert e["principal_px"] < 5.0, (name, e)
        assert e["rms_px"] <= 0.3, (name, e)
        # where a pixel lands on the floor, from the calibrated camera's world pose: 7 views at 320 x 240 fix
        # it to 1-2 mm (1.2-1.7 mm for the photometric camera as the corners' refinement changed)
        assert e["floor_mm"] < 2.0, (name, e)
    assert err["baseline_mm"] < 1.5  # the baseline scales with the focal lengths: 1 % of 150 mm
    for name in ("stereo/left", "stereo/right"):
        # the stereo lenses' barrel k1 = -0.02: 7 views at 320 x 240 fix it to some 0.02 (docs/calibration.md has
        # the full-size figures)
        assert -0.045 < doc["cameras"][name]["distortion"][0] < 0.0, name


def test_the_photometric_camera_is_tied_to_the_stereo_pair_by_the_views_it_shares(board_scene):
    from binpick.geometry.transforms import rotation_angle
    from binpick.pipeline.cameras import calibrate_cameras

    assert "calibration/board/stereo/0/photometric" in board_scene.images
    boards = [r for r in board_scene.images if r.startswith(("calibration/board/", "calibration/hand_eye/"))]
    assert len(boards) == SMALL.n_images() == 7 + 3 * 7 + 3 * 2 + 5
    doc = calibrate_cameras(board_scene)
    tied = doc["photometric_from_left"]
    assert tied["views"] >= 4 and tied["rms_px"] <= 0.3
    photo, left = board_scene.cameras["photometric"], board_scene.cameras["stereo/left"]
    true = photo.pose.matrix() @ left.pose.inverse().matrix()
    est = np.asarray(tied["matrix"])
    # 7 views at 320 x 240, the distance along the optical axes least fixed (docs/calibration.md has the
    # full-size figures); the cameras are 75 mm apart
    assert np.linalg.norm(est[:3, 3] - true[:3, 3]) < 6.0
    assert np.degrees(rotation_angle(est[:3, :3] @ true[:3, :3].T)) < 0.3
    # the three world poses come from one fit of the floor views, the relative poses held
    assert doc["cameras"]["photometric"]["world_rms_px"] == doc["cameras"]["stereo/left"]["world_rms_px"]
    shared = re.compile(r"calibration/board/stereo/\d+/photometric")
    apart = Scene(
        cameras=dict(board_scene.cameras),
        images={r: im for r, im in board_scene.images.items() if not shared.fullmatch(r)},
        image_cameras=dict(board_scene.image_cameras),
        calibration=board_scene.calibration,
    )
    alone = calibrate_cameras(apart)
    assert "photometric_from_left" not in alone
    assert alone["cameras"]["photometric"]["world_rms_px"] != alone["cameras"]["stereo/left"]["world_rms_px"]


def test_world_pose_from_the_floor_board(board_scene):
    from binpick.calib import camera_world_pose, rig_world_pose
    from binpick.geometry import Camera, RigidTransform
    from binpick.geometry.transforms import rotation_angle

    floor = np.asarray(board_scene.calibration["cameras"]["floor"]["board_to_world"])
    dets, poses = {}, {}
    for name, cam in board_scene.cameras.items():
        frames = [board_scene.images[f"calibration/board/floor/{name}/{k}"] for k in range(SMALL.floor_frames)]
        dets[name] = mean_of_frames([detect_board(f, SMALL.board) for f in frames])
        poses[name], rms = camera_world_pose(dets[name], cam.K, cam.distortion, floor, view=name)
        assert rms < 0.3
    left, right = board_scene.cameras["stereo/left"], board_scene.cameras["stereo/right"]
    pair = ("stereo/left", "stereo/right")
    rel = {"stereo/left": np.eye(4), "stereo/right": right.pose.matrix() @ left.pose.inverse().matrix()}
    joint, _ = rig_world_pose(
        {n: dets[n] for n in pair},
        {n: (board_scene.cameras[n].K, board_scene.cameras[n].distortion) for n in pair},
        rel,
        floor,
    )
    poses.update(joint)
    grid = np.array([[x, y, 0.0] for x in (-150, 0, 150) for y in (-100, 0, 100)])
    for name, cam in board_scene.cameras.items():
        m = poses[name]
        # one view of a flat board 1 m away fixes the tilt poorly (0.1 px of corner noise gives some 0.4 deg at
        # 320 x 240), but the tilt and the shift it brings map the floor alike: the floor is where it should be
        uv = cam.project(grid)
        est = Camera(
            cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, RigidTransform.from_matrix(m), cam.distortion
        )
        np.testing.assert_allclose(est.project(grid), uv, atol=0.3, err_msg=name)
        assert np.degrees(rotation_angle(m[:3, :3] @ cam.pose.rotation.T)) < 1.0, name


def test_frames_of_a_still_board_are_averaged_corner_by_corner():
    board = ChArUcoBoard()
    obj = board.corners()
    ids = np.arange(len(obj), dtype=np.int32)
    uv = np.column_stack([ids * 2.0, ids * 3.0])
    a = Detection(ids, uv + 0.2, obj, (640, 480))
    b = Detection(ids[1:], uv[1:] - 0.1, obj[1:], (640, 480))  # corner 0 not found in this frame
    m = mean_of_frames([a, b])
    np.testing.assert_array_equal(m.ids, ids[1:])
    np.testing.assert_allclose(m.uv, uv[1:] + 0.05)
    np.testing.assert_allclose(m.object_points, obj[1:])
    with pytest.raises(InputError):
        mean_of_frames([a, Detection(ids, uv, obj, (320, 240))])


def test_calibrate_cli_writes_calibration_json_that_run_reads(board_scene, tmp_path, capsys):
    from binpick.cli import main
    from binpick.io import load_bundle, save_bundle
    from binpick.pipeline.cameras import apply_calibration, load_calibration

    bundle = save_bundle(board_scene, tmp_path / "cell")
    assert main(["calibrate", "hand-eye", str(bundle)]) == 2  # cameras first
    assert "calibrate cameras" in capsys.readouterr().err
    assert main(["calibrate", "cameras", str(bundle)]) == 0
    out = capsys.readouterr().out
    assert "stereo: baseline" in out and "against the simulator's truth" in out
    assert main(["calibrate", "hand-eye", str(bundle)]) == 0
    assert "robot base" in capsys.readouterr().out
    doc = load_calibration(bundle)
    assert set(doc["cameras"]) == {"photometric", "stereo/left", "stereo/right"} and "robot" in doc
    base = np.asarray(doc["robot"]["world_from_base"])
    true = SMALL.world_from_base()
    assert np.linalg.norm(base[:3, 3] - true[:3, 3]) < 10.0  # through a 320 x 240 camera's world pose
    scene = apply_calibration(load_bundle(bundle), doc)
    assert scene.cameras["photometric"].fx == doc["cameras"]["photometric"]["fx"]
    (bundle / "calibration.json").write_text(json.dumps({"schema": "other"}))
    assert main(["calibrate", "hand-eye", str(bundle)]) == 2
    assert "schema" in capsys.readouterr().err


def _blanked(board_scene: Scene, role: str, folder):
    """The board scene saved to ``folder`` with the image of ``role`` black (no board in it)."""
    from binpick.io import save_bundle

    scene = Scene(
        cameras=dict(board_scene.cameras),
        images=dict(board_scene.images),
        image_cameras=dict(board_scene.image_cameras),
        calibration=json.loads(json.dumps(board_scene.calibration)),
    )
    scene.images[role] = np.zeros_like(scene.images[role])
    return save_bundle(scene, folder)


def test_hand_eye_names_a_view_without_the_board(board_scene, tmp_path, capsys):
    from binpick.cli import main

    bundle = _blanked(board_scene, "calibration/hand_eye/2", tmp_path / "cell")
    assert main(["calibrate", "cameras", str(bundle)]) == 0
    capsys.readouterr()
    assert main(["calibrate", "hand-eye", str(bundle)]) == 2
    assert "not detected in calibration/hand_eye/2" in capsys.readouterr().err


def test_a_floor_frame_without_the_board_is_named(board_scene, tmp_path, capsys):
    from binpick.cli import main

    role = "calibration/board/floor/stereo/right/1"
    bundle = _blanked(board_scene, role, tmp_path / "cell")
    assert main(["calibrate", "cameras", str(bundle)]) == 2
    assert f"not detected in {role}" in capsys.readouterr().err

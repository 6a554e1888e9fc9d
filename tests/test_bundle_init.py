"""A bundle from a user's own files: OpenCV and ROS camera files, ``bundle init`` and ``bundle check``."""

import json
import shutil

import numpy as np
import pytest
import yaml

import binpick as bp
from binpick.errors import BundleError
from binpick.io.assemble import image_role, init_bundle
from binpick.io.camera_files import read_camera_file, read_opencv_yaml, read_ros_camera_info, write_opencv_yaml


def _ros_yaml(path, cam) -> None:
    doc = {
        "image_width": cam.width,
        "image_height": cam.height,
        "camera_name": "left",
        "camera_matrix": {"rows": 3, "cols": 3, "data": cam.K.ravel().tolist()},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": cam.distortion.tolist()},
    }
    path.write_text(yaml.safe_dump(doc))


def test_camera_files_round_trip(tmp_path):
    cam = bp.geometry.Camera.looking_at((30, -20, 900), (0, 0, 0), width=160, height=120, fov_x_deg=35)
    cam = bp.geometry.Camera(160, 120, 150.5, 151.0, 80.2, 59.7, cam.pose, np.array([-0.1, 0.02, 0.001, 0, 0]))
    cf = read_opencv_yaml(write_opencv_yaml(tmp_path / "c.yaml", cam))
    np.testing.assert_allclose(cf.K, cam.K)
    np.testing.assert_allclose(cf.distortion, cam.distortion)
    np.testing.assert_allclose(cf.pose.matrix(), cam.pose.matrix(), atol=1e-12)
    assert (cf.width, cf.height, cf.source) == (160, 120, "opencv")
    _ros_yaml(tmp_path / "r.yaml", cam)
    rf = read_camera_file(tmp_path / "r.yaml")
    assert rf.source == "ros" and rf.pose is None
    np.testing.assert_allclose(rf.K, cam.K)
    (tmp_path / "bad.yaml").write_text("image_width: 10\nimage_height: 10\n")
    with pytest.raises(BundleError, match="camera_matrix"):
        read_ros_camera_info(tmp_path / "bad.yaml")
    (tmp_path / "fish.yaml").write_text(
        "image_width: 10\nimage_height: 10\ncamera_matrix: {data: [5, 0, 5, 0, 5, 5, 0, 0, 1]}\n"
        "distortion_model: equidistant\n"
    )
    with pytest.raises(BundleError, match="plumb_bob"):
        read_ros_camera_info(tmp_path / "fish.yaml")


def test_image_roles_from_file_names():
    assert image_role("photometric_2") == ("photometric/2", "photometric")
    assert image_role("calibration_stereo_4_right") == ("calibration/stereo/4/right", "stereo/right")
    assert image_role("calibration_board_floor_stereo_left") == ("calibration/board/floor/stereo/left", "stereo/left")
    assert image_role("calibration_board_stereo_3_photometric") == (
        "calibration/board/stereo/3/photometric", "photometric"
    )
    assert image_role("calibration_board_floor_stereo_right_3") == (
        "calibration/board/floor/stereo/right/3", "stereo/right"
    )
    assert image_role("calibration_board_floor_photometric_0") == (
        "calibration/board/floor/photometric/0", "photometric"
    )
    assert image_role("calibration_hand_eye_12") == ("calibration/hand_eye/12", "photometric")
    assert image_role("holiday_photo") is None


def test_bundle_init_on_a_stripped_sim_bundle_gives_the_same_pick(lone_torus_640, tmp_path, capsys):
    from binpick.cli import main

    original = bp.io.save_bundle(lone_torus_640, tmp_path / "original")
    mine = tmp_path / "mycell"
    mine.mkdir()
    for f in original.glob("*.png"):  # only the images: no scene.json, no truth
        shutil.copy(f, mine / f.name)
    cams = lone_torus_640.cameras
    write_opencv_yaml(mine / "photometric.yaml", cams["photometric"])
    write_opencv_yaml(mine / "stereo_right.xml", cams["stereo/right"])
    _ros_yaml(mine / "stereo_left.yaml", cams["stereo/left"])  # ROS: no pose in the file
    cell = {
        "lights": lone_torus_640.lights,
        "projector": lone_torus_640.projector,
        "calibration": lone_torus_640.calibration,
        "poses": {"stereo/left": cams["stereo/left"].pose.to_dict()},
        "meta": {"bin": lone_torus_640.meta["bin"]},
    }
    (mine / "cell.json").write_text(json.dumps(cell))
    assert main(["bundle", "check", str(mine)]) == 2  # no scene.json yet: a one-line error
    assert "scene.json" in capsys.readouterr().err
    assert main(["bundle", "init", str(mine)]) == 0
    out = capsys.readouterr().out
    assert "3 cameras" in out and "ready for 'binpick run'" in out
    with pytest.raises(BundleError, match="already exists"):
        init_bundle(mine)
    a = bp.pipeline.run(original)
    b = bp.pipeline.run(mine)
    assert a.ok and b.ok
    ga, gb = a.to_dict()["grasp"], b.to_dict()["grasp"]
    np.testing.assert_allclose(gb["position_mm"], ga["position_mm"], atol=1e-3)
    np.testing.assert_allclose(gb["approach"], ga["approach"], atol=1e-6)
    # no hand-eye calibration: the grasp's base frame is the world's, and says so
    assert gb["base_frame"] == "world" and gb["pose"]["frame"] == "world"
    np.testing.assert_allclose(gb["pose_base"]["position"], gb["position_mm"], atol=1e-9)
    np.testing.assert_allclose(np.asarray(gb["pose_base"]["matrix"])[:3, 2], gb["approach"], atol=1e-9)
    back = bp.pipeline.PickResult.from_dict(json.loads(b.to_json()))
    assert back.robot["pose_base"] == b.robot["pose_base"] and back.grasp.opening == b.grasp.opening


def test_bundle_init_names_what_is_wrong(tmp_path, capsys):
    from binpick.cli import main

    d = tmp_path / "cell"
    d.mkdir()
    bp.io.images.write_image(d / "photometric_0.png", np.zeros((120, 160), np.uint16))
    with pytest.raises(BundleError, match=r"no photometric\.yaml"):
        init_bundle(d)
    cam = bp.geometry.Camera.looking_at((0, 0, 900), (0, 0, 0), width=320, height=240, fov_x_deg=35)
    write_opencv_yaml(d / "photometric.yaml", cam, with_pose=False)
    with pytest.raises(BundleError, match="160x120 but its camera file says 320x240"):
        init_bundle(d)
    write_opencv_yaml(d / "photometric.yaml", cam.with_size(160, 120), with_pose=False)
    assert main(["bundle", "init", str(d)]) == 0
    out = capsys.readouterr().out
    assert "no world pose" in out and "missing" in out and "not ready" in out
    assert main(["bundle", "check", str(d)]) == 1

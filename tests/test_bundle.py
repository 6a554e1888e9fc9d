import json
import shutil

import numpy as np
import pytest

import binpick as bp
from binpick.errors import BundleError


def test_round_trip_is_exact(small_scene, tmp_path):
    p = bp.io.save_bundle(small_scene, tmp_path / "b")
    back = bp.io.load_bundle(p)
    assert back.images.keys() == small_scene.images.keys()
    for k, im in small_scene.images.items():
        assert back.images[k].dtype == im.dtype
        np.testing.assert_array_equal(back.images[k], im)
    assert back.truth.keys() == small_scene.truth.keys()
    for k, v in small_scene.truth.items():
        np.testing.assert_array_equal(back.truth[k], v)
    for name, cam in small_scene.cameras.items():
        np.testing.assert_array_equal(back.cameras[name].pose.matrix(), cam.pose.matrix())
        np.testing.assert_array_equal(back.cameras[name].distortion, cam.distortion)
        assert back.cameras[name].fx == cam.fx
    assert back.parts == json.loads(json.dumps(small_scene.parts))
    assert back.lights == small_scene.lights
    assert back.calibration == small_scene.calibration


@pytest.fixture
def bundle(small_scene, tmp_path):
    return bp.io.save_bundle(small_scene, tmp_path / "b")


def _edit(bundle, fn):
    sj = bundle / "scene.json"
    doc = json.loads(sj.read_text())
    fn(doc)
    sj.write_text(json.dumps(doc))


def test_missing_image_is_named(bundle):
    (bundle / "stereo_left.png").unlink()
    with pytest.raises(BundleError, match=r"stereo_left\.png is missing"):
        bp.io.load_bundle(bundle)


def test_wrong_image_size_is_named(bundle):
    import imageio.v3 as iio

    iio.imwrite(bundle / "photometric_1.png", np.zeros((60, 80), np.uint16))
    with pytest.raises(
        BundleError, match=r"photometric_1.png \(photometric/1\) is 80x60 but camera 'photometric' is 160x120"
    ):
        bp.io.load_bundle(bundle)


def test_missing_camera_is_named(bundle):
    _edit(bundle, lambda d: d["cameras"].pop("stereo/right"))
    with pytest.raises(BundleError, match="names camera 'stereo/right'"):
        bp.io.load_bundle(bundle)


def test_unknown_schema_version(bundle):
    _edit(bundle, lambda d: d.update(schema_version=99))
    with pytest.raises(BundleError, match="schema_version 99 is not supported"):
        bp.io.load_bundle(bundle)


def test_no_bundle_and_broken_json(tmp_path, bundle):
    with pytest.raises(BundleError, match="does not exist"):
        bp.io.load_bundle(tmp_path / "nothing")
    with pytest.raises(BundleError, match="is a file, not a bundle folder"):
        bp.io.load_bundle(bundle / "scene.json")
    (bundle / "scene.json").write_text("{ not json")
    with pytest.raises(BundleError, match="not valid JSON"):
        bp.io.load_bundle(bundle)


def test_missing_truth_file(bundle):
    (bundle / "truth.npz").unlink()
    with pytest.raises(BundleError, match=r"truth\.npz is missing"):
        bp.io.load_bundle(bundle)


def test_bundle_without_truth_is_valid(bundle):
    (bundle / "truth.npz").unlink()
    _edit(bundle, lambda d: d.update(truth=[], parts=[]))
    scene = bp.io.load_bundle(bundle)
    assert not scene.truth and len(scene.images) == 20


def test_failed_save_leaves_nothing(small_scene, tmp_path):
    bad = bp.io.Scene(
        cameras=dict(small_scene.cameras),
        images=dict(small_scene.images),
        image_cameras=dict(small_scene.image_cameras),
    )
    bad.images["stereo/left"] = bad.images["stereo/left"].astype(np.float32)
    with pytest.raises(BundleError, match="uint8 or uint16"):
        bp.io.save_bundle(bad, tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_existing_folder_is_not_overwritten(bundle, small_scene):
    with pytest.raises(BundleError, match="already exists"):
        bp.io.save_bundle(small_scene, bundle)
    shutil.rmtree(bundle)

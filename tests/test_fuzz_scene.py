"""Malformed bundles (issue 34): every broken scene.json, image or truth.npz is a BundleError naming the part.

Hypothesis mutates a small valid bundle (8 x 6 images) -- a value replaced by any JSON value (NaN and
infinities included), a key deleted, the file truncated -- and :func:`binpick.io.load_bundle` must either
load it or raise :class:`~binpick.errors.BundleError`; nothing else. Examples are bounded and seeded.
"""

from __future__ import annotations

import json
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import binpick as bp
from binpick.errors import BundleError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform
from binpick.io.scene import PHOTOMETRIC_ROLES, STEREO_ROLES, Scene

FUZZ = settings(max_examples=60, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _tiny_bundle(path: Path) -> Path:
    pose = RigidTransform(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 1000.0]))
    cams = {name: Camera(8, 6, 50.0, 50.0, 3.5, 2.5, pose) for name in ("photometric", "stereo/left", "stereo/right")}
    scene = Scene(cameras=cams, lights=[{"direction": [0.0, 0.0, -1.0]}] * 3,
                  calibration={"stereo": {"heights": [0.0, 20.0]}},
                  parts=[{"id": 1, "model": {"kind": "torus"}, "pose": pose.to_dict()}],
                  meta={"bin": {"size": [400.0, 300.0, 150.0], "wall": 10.0}})
    rng = np.random.default_rng(0)
    for role in PHOTOMETRIC_ROLES + STEREO_ROLES:
        cam = "photometric" if role.startswith("photometric") else role
        scene.add_image(role, rng.integers(0, 65535, (6, 8), dtype=np.uint16), cam)
    scene.truth = {"photometric/depth": np.zeros((6, 8), np.float32)}
    return bp.io.save_bundle(scene, path)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    return _tiny_bundle(tmp_path_factory.mktemp("fuzz") / "tiny")


@pytest.fixture(scope="module")
def work(bundle, tmp_path_factory):
    """A copy of the bundle whose scene.json each example rewrites (its images stay as they are)."""
    root = tmp_path_factory.mktemp("fuzz-work") / "b"
    shutil.copytree(bundle, root)
    return root


def _paths(node, prefix=()):
    """Every place in a JSON document: the key paths to its values."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for k, v in enumerate(node):
            yield from _paths(v, (*prefix, k))


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12) | st.sampled_from(["../../etc/passwd", "/etc/passwd", "C:\\x.png", ""]),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids, max_size=4),
    max_leaves=10,
)


def _load_or_refuse(root: Path) -> None:
    try:
        scene = bp.io.load_bundle(root)
    except BundleError as e:
        assert str(e) and "\n" not in str(e)
        return
    for cam in scene.cameras.values():  # what loads is usable
        assert np.isfinite(cam.distortion).all() and np.isfinite(cam.pose.translation).all()
        assert 1 <= cam.width <= bp.io.scene.MAX_IMAGE_SIDE


@FUZZ
@given(data=st.data())
def test_a_value_replaced_by_anything_is_loaded_or_refused(bundle, work, data):
    doc = json.loads((bundle / "scene.json").read_text())
    path = data.draw(st.sampled_from(sorted((p for p in _paths(doc) if p), key=str)))
    node = doc
    for k in path[:-1]:
        node = node[k]
    if data.draw(st.booleans()) and isinstance(node, dict):
        del node[path[-1]]
    else:
        node[path[-1]] = data.draw(json_values)
    (work / "scene.json").write_text(json.dumps(doc))
    _load_or_refuse(work)


@FUZZ
@given(cut=st.floats(0.0, 1.0), junk=st.binary(max_size=16))
def test_a_truncated_or_garbled_scene_json_is_refused(bundle, work, cut, junk):
    text = (bundle / "scene.json").read_bytes()
    (work / "scene.json").write_bytes(text[: int(cut * len(text))] + junk)
    _load_or_refuse(work)


@FUZZ
@given(doc=json_values)
def test_any_json_document_is_refused(work, doc):
    (work / "scene.json").write_text(json.dumps(doc))
    with pytest.raises(BundleError):
        bp.io.load_bundle(work)


def _png_header_only(width: int, height: int) -> bytes:
    """A PNG whose header claims ``width`` x ``height`` 16-bit grey and whose data is a few bytes."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0))
    return b"\x89PNG\r\n\x1a\n" + ihdr + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


@settings(max_examples=40, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    which=st.sampled_from(["photometric_0.png", "stereo_right.png", "truth.npz"]),
    cut=st.floats(0.0, 0.99),
)
def test_truncated_images_and_truth_are_refused_or_read_whole(bundle, work, which, cut):
    shutil.copy(bundle / "scene.json", work / "scene.json")
    data = (bundle / which).read_bytes()
    try:
        (work / which).write_bytes(data[: int(cut * len(data))])
        try:
            scene = bp.io.load_bundle(work)
        except BundleError:
            return
        # a cut past the pixel data (into PNG's end marker) leaves every pixel: the same bundle
        original = bp.io.load_bundle(bundle)
        assert all(np.array_equal(scene.images[r], original.images[r]) for r in original.images)
        assert all(np.array_equal(scene.truth[k], original.truth[k]) for k in original.truth)
    finally:
        shutil.copy(bundle / which, work / which)


@pytest.mark.parametrize("size", [(100_000, 100_000), (2**31 - 1, 1), (9, 6)])
def test_an_image_claiming_a_huge_size_is_refused_before_decoding(bundle, tmp_path, size):
    root = tmp_path / "b"
    shutil.copytree(bundle, root)
    (root / "stereo_left.png").write_bytes(_png_header_only(*size))
    with pytest.raises(BundleError, match="stereo/left"):
        bp.io.load_bundle(root)


def _edited(bundle: Path, tmp_path: Path, edit) -> Path:
    root = tmp_path / "b"
    shutil.copytree(bundle, root)
    doc = json.loads((root / "scene.json").read_text())
    edit(doc)
    (root / "scene.json").write_text(json.dumps(doc))
    return root


def test_the_issues_two_cases_are_named(bundle, tmp_path):
    def pose_as_list(doc):
        doc["cameras"]["photometric"]["pose"] = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]

    def nan_distortion(doc):
        doc["cameras"]["stereo/left"]["distortion"] = [float("nan")] * 5

    with pytest.raises(BundleError, match=r"cameras\.photometric\.pose must be an object \{rotation"):
        bp.io.load_bundle(_edited(bundle, tmp_path / "a", pose_as_list))
    with pytest.raises(BundleError, match=r"cameras\.stereo/left\.distortion\[0\] must be a finite number"):
        bp.io.load_bundle(_edited(bundle, tmp_path / "b", nan_distortion))


def test_run_on_a_malformed_bundle_is_one_line_and_writes_nothing(bundle, tmp_path, capsys):
    from binpick.cli import main

    def traversal(doc):
        doc["images"]["photometric/0"]["file"] = "../../../etc/passwd"

    root = _edited(bundle, tmp_path, traversal)
    assert main(["run", str(root), "--out", str(tmp_path / "pick")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "inside the bundle folder" in err[0]
    assert not (tmp_path / "pick").exists() and not list(tmp_path.glob(".pick*"))

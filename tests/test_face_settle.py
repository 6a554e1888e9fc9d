"""A fitted pose settled on the flat face the target region shows (egi.face_settle)."""

import numpy as np
import pytest

import binpick as bp
from binpick.egi._raycast import render_normals
from binpick.errors import InputError
from binpick.geometry import Camera, RigidTransform, axis_angle

CAM = Camera(160, 120, 600.0, 600.0, 79.5, 59.5)  # a nut 24 mm across flats is some 55 pixels at 260 mm
FACE_UP = np.diag([1.0, -1.0, -1.0])  # object z towards the camera


def _face_view(model, r, t, seed=0, noise=0.01, face=(0.0, 0.0, 1.0)):
    """The region of the face whose normal is the object's ``face`` direction (the face the camera sees face
    on), and the measured normals: the rendered ones with noise."""
    img = render_normals([(model, RigidTransform(r, t))], CAM)
    top = r @ np.asarray(face)
    region = (img.ids == 1) & (np.nan_to_num(img.normals) @ top > np.cos(np.radians(3)))
    rng = np.random.default_rng(seed)
    n = img.normals + rng.normal(0, noise, img.normals.shape)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return region, np.where(region[..., None], n, np.nan)


def _error(model, a, b):
    return float(np.degrees(model.symmetry.attitude_error(a, b)))


def test_a_nut_face_up_gets_its_turn_and_tilt_back():
    nut = bp.objects.get("nut")
    r = axis_angle((0, 0, 1), np.radians(17)) @ FACE_UP
    r = axis_angle((1, 0.5, 0), np.radians(6)) @ r
    t = np.array([3.0, -2.0, 260.0])
    region, normals = _face_view(nut, r, t)
    # the fit's start: turned 8° about the nut's axis and its axis tilted 3°, as a fit on planar points leaves it
    start = axis_angle((0, 1, 0), np.radians(3)) @ r @ axis_angle((0, 0, 1), np.radians(8))
    assert _error(nut, r, start) > 8.0
    out = bp.egi.settle_on_face(nut, start, t, region, normals, CAM)
    assert out, out.reason
    assert _error(nut, r, out.rotation) < 1.0
    assert 2.0 < out.tilt < 4.0 and abs(out.turn + 8.0) < 1.5
    assert np.linalg.norm(out.translation - t) < 1.0
    assert out.overlap > 0.8
    # a fit on the top face's points may stop anywhere within the hexagon's 60° period: the search spans it
    far = r @ axis_angle((0, 0, 1), np.radians(26))
    assert _error(nut, r, far) > 25.0
    assert _error(nut, r, bp.egi.settle_on_face(nut, far, t, region, normals, CAM).rotation) < 1.0
    assert _error(nut, r, bp.egi.settle_on_face(nut, far, t, region, normals, CAM, turn_range=15).rotation) > 10


def test_a_bracket_fitted_far_off_its_base_is_settled_on_it():
    # the base seen from below, its two bolt holes in the region; the fit 12° off its tilt and 6° off its turn
    bracket = bp.objects.get("bracket")
    r = axis_angle((0.3, 1, 0), np.radians(8)) @ axis_angle((0, 0, 1), 0.7)
    t = np.array([-20.0, 0.0, 300.0])
    region, normals = _face_view(bracket, r, t, face=(0.0, 0.0, -1.0))
    # turned about the base's centre, where the stereo points hold the face
    off = axis_angle((1, 0, 0), np.radians(12)) @ r @ axis_angle((0, 0, 1), np.radians(6)) @ r.T
    m = bracket.mesh
    base = np.asarray(m.face_normals)[:, 2] < -0.999
    centre = (m.triangles_center[base] * m.area_faces[base][:, None]).sum(axis=0) / m.area_faces[base].sum()
    pivot = r @ centre + t
    start, t_start = off @ r, off @ (t - pivot) + pivot
    assert _error(bracket, r, start) > 12.0
    out = bp.egi.settle_on_face(bracket, start, t_start, region, normals, CAM)
    assert out, out.reason
    assert _error(bracket, r, out.rotation) < 1.5
    assert out.tilt > 10.0
    assert np.linalg.norm(out.translation - t) < 1.0


def test_a_round_face_is_tilted_but_not_turned():
    gear = bp.objects.get("gear")
    r = axis_angle((1, 0, 0), np.radians(5)) @ FACE_UP
    t = np.array([-2.0, 1.0, 280.0])
    region, normals = _face_view(gear, r, t)
    start = axis_angle((0, 1, 0), np.radians(2.5)) @ r
    out = bp.egi.settle_on_face(gear, start, t, region, normals, CAM)
    assert out, out.reason
    assert out.turn == 0.0
    assert _error(gear, r, out.rotation) < 0.5 < _error(gear, r, start)


def test_a_region_that_is_no_flat_face_leaves_the_pose():
    tee = bp.objects.get("tee")
    r = axis_angle((0, 0, 1), 0.3) @ axis_angle((1, 0, 0), np.pi / 2)  # the run's tube across the view
    t = np.array([0.0, 0.0, 300.0])
    img = render_normals([(tee, RigidTransform(r, t))], CAM)
    region = img.ids == 1
    out = bp.egi.settle_on_face(tee, r, t, region, np.where(region[..., None], img.normals, np.nan), CAM)
    assert not out and out.reason
    np.testing.assert_array_equal(out.rotation, r)
    np.testing.assert_array_equal(out.translation, t)


def test_bad_input_is_named():
    nut = bp.objects.get("nut")
    region = np.zeros((120, 160), bool)
    with pytest.raises(InputError, match="normals"):
        bp.egi.settle_on_face(nut, np.eye(3), np.zeros(3), region, np.zeros((120, 161, 3)), CAM)
    with pytest.raises(InputError, match="pose"):
        bp.egi.settle_on_face(nut, np.eye(2), np.zeros(3), region, np.zeros((120, 160, 3)), CAM)
    with pytest.raises(InputError, match="supersample"):
        bp.egi.settle_on_face(nut, np.eye(3), np.zeros(3), region, np.zeros((120, 160, 3)), CAM, supersample=0)
    assert not bp.egi.settle_on_face(nut, np.eye(3), np.zeros(3), region, np.zeros((120, 160, 3)), CAM)

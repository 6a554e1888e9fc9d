"""Attitude hypotheses settled by the stereo surface (ICP of the mesh on the region's points)."""

import numpy as np
import pytest

import binpick as bp
from binpick.egi._raycast import render_normals
from binpick.errors import InputError
from binpick.geometry import Camera, RigidTransform, axis_angle, random_rotation
from binpick.photometric import NeedleMap

CAM = Camera(160, 120, 250.0, 250.0, 79.5, 59.5)


def _view(model, r, t, seed=0):
    img = render_normals([(model, RigidTransform(r, t))], CAM)
    mask = img.ids == 1
    rng = np.random.default_rng(seed)
    z = img.depth[mask] + rng.normal(0, 0.3, int(mask.sum()))  # stereo-like noise
    points = CAM.pixel_rays(CAM.pixel_grid()[mask]) * z[:, None]
    depth = np.where(mask, img.depth, t[2] + 200.0)  # the bin floor far behind
    return img, mask, points, depth


@pytest.fixture(scope="module")
def bracket():
    return bp.objects.get("bracket")


def test_the_flip_an_egi_cannot_see_is_settled_by_the_surface(bracket):
    r = axis_angle((1, 0.3, 0), 2.6) @ axis_angle((0, 0, 1), 0.4)
    t = np.array([4.0, -3.0, 250.0])
    _, _, points, depth = _view(bracket, r, t)
    near = axis_angle((0.2, 1, 0.1), np.radians(6)) @ r  # the right attitude, 6° off
    turns = [r @ g for g in bp.egi.surface_fit.ambiguous_turns(bracket)]  # its flips and half turns
    fit = bp.egi.fit_surface(bracket, [*turns, near], points, camera=CAM, depth=depth)
    assert fit.index == 3
    assert np.degrees(bracket.symmetry.attitude_error(r, fit.rotation)) < 1.0
    assert np.linalg.norm(fit.translation - t) < 1.5  # a pixel here is 1 mm across
    assert fit.cost < min(c for k, c in enumerate(fit.costs) if k != 3) / 2


def test_attitude_of_a_known_view_is_recovered_modulo_symmetry():
    nut = bp.objects.get("nut")  # D6: twelve attitudes look the same
    table = bp.egi.prototypes(nut, n_views=100, n_rays=48)
    r = random_rotation(np.random.default_rng(5))
    t = np.array([0.0, 2.0, 220.0])
    img, mask, points, depth = _view(nut, r, t, seed=1)
    egi = bp.egi.histogram(NeedleMap.from_normals(img.normals), mask, camera=CAM)
    att = bp.egi.match(egi, table, n_refine=4)
    hyps = bp.egi.hypotheses([att.rotation] + [c[0] for c in att.candidates], nut, egi.viewer)
    fit = bp.egi.fit_surface(nut, hyps, points, camera=CAM, depth=depth)
    assert np.degrees(nut.symmetry.attitude_error(r, fit.rotation)) < 2.0
    assert np.linalg.norm(fit.translation - t) < 1.0
    # a sixth of a turn about the nut's axis is the same attitude
    assert nut.symmetry.attitude_error(r, fit.rotation @ axis_angle((0, 0, 1), np.pi / 3)) < np.radians(2.0)


def test_too_few_points_or_bad_shapes():
    box = bp.objects.box()
    fit = bp.egi.fit_surface(box, [np.eye(3)], np.zeros((5, 3)))
    assert not fit and "fewer than 20" in fit.reason
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        bp.egi.fit_surface(box, [np.eye(3)], np.zeros((5, 2)))

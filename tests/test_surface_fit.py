"""Attitude hypotheses settled by the stereo surface (ICP of the mesh on the region's points)."""

import numpy as np
import pytest
import trimesh
from scipy.ndimage import binary_fill_holes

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
    k = len(turns)
    assert fit.index == k
    assert np.degrees(bracket.symmetry.attitude_error(r, fit.rotation)) < 1.0
    assert np.linalg.norm(fit.translation - t) < 1.5  # a pixel here is 1 mm across
    assert fit.cost < min(c for j, c in enumerate(fit.costs) if j != k) / 2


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


def test_the_retry_rescues_a_turned_over_start(bracket):
    r = axis_angle((1, 0.3, 0), 2.6) @ axis_angle((0, 0, 1), 0.4)
    t = np.array([4.0, -3.0, 250.0])
    _, _, points, depth = _view(bracket, r, t)
    start = r @ axis_angle((1, 0, 0), np.pi)  # turned over about the object's x axis
    stuck = bp.egi.fit_surface(bracket, [start], points, camera=CAM, depth=depth, retry_cost=None)
    assert np.degrees(bracket.symmetry.attitude_error(r, stuck.rotation)) > 90
    fit = bp.egi.fit_surface(bracket, [start], points, camera=CAM, depth=depth)
    assert np.degrees(bracket.symmetry.attitude_error(r, fit.rotation)) < 1.0
    assert np.linalg.norm(fit.translation - t) < 1.0
    assert fit.index > 0 and len(fit.costs) == 1 + 46  # the start, then its 23 + 23 cube turns


def test_batched_icp_runs_every_start_as_if_alone(bracket):
    from binpick.egi.icp import icp, shift_to_surface
    from binpick.objects.distance_grid import distance_grid

    grid = distance_grid(bracket)
    rng = np.random.default_rng(3)
    r, t = random_rotation(rng), np.array([3.0, -2.0, 250.0])
    on, _ = trimesh.sample.sample_surface(bracket.mesh, 500, seed=rng)
    obs = on @ r.T + t + rng.normal(0, 0.3, on.shape)
    rs = np.stack([axis_angle(rng.normal(size=3), a) @ r for a in np.linspace(0.05, 2.5, 8)])
    ts = t + rng.normal(0, 3, (8, 3))
    ts = shift_to_surface(obs, rs, ts, grid)
    for k in range(8):
        np.testing.assert_allclose(shift_to_surface(obs, rs[k : k + 1], ts[k : k + 1], grid)[0],
                                   shift_to_surface(obs, rs, ts, grid)[k], atol=1e-9)
    r_all, t_all, e_all = icp(obs, rs, ts, grid, iterations=20, trim=0.8)
    for k in range(8):
        r1, t1, e1 = icp(obs, rs[k : k + 1], ts[k : k + 1], grid, iterations=20, trim=0.8)
        np.testing.assert_allclose(r1[0], r_all[k], atol=1e-9)
        np.testing.assert_allclose(t1[0], t_all[k], atol=1e-9)
        assert e1[0] == pytest.approx(e_all[k])
    assert np.degrees(bracket.symmetry.attitude_error(r, r_all[0])) < 0.5  # the nearest start converges


def test_free_space_kernel_agrees_with_numpy_reference(bracket):
    from binpick.egi._fit_kernels import free_space, free_space_numpy

    cam = Camera(160, 120, 250.0, 250.0, 79.5, 59.5, distortion=np.array([-0.1, 0.02, 0.001, -0.001, 0.0]))
    r = axis_angle((1, 0.3, 0), 2.6)
    t = np.array([4.0, -3.0, 250.0])
    img = render_normals([(bracket, RigidTransform(r, t))], cam)
    depth = np.where(img.ids == 1, img.depth, 450.0)
    depth[:10] = np.nan
    seen = np.where(img.ids[..., None] == 1, img.normals, np.nan)
    rng = np.random.default_rng(0)
    pts, _ = trimesh.sample.sample_surface(bracket.mesh, 3000, seed=rng)
    nrm = bracket.mesh.face_normals[bracket.mesh.nearest.on_surface(pts)[2]]
    intrinsics = np.array([cam.fx, cam.fy, cam.cx, cam.cy])
    holes = binary_fill_holes(img.ids == 1) & (img.ids != 1)
    assert holes.any()
    for turn in (r, axis_angle((0, 1, 0), np.pi) @ r):
        ts = t + rng.normal(0, 5, (27, 3))
        for normals in (seen, np.zeros((0, 0, 3))):
            for apart in (holes, np.zeros((0, 0), dtype=bool)):
                args = (pts @ turn.T, nrm @ turn.T, ts, intrinsics, cam.distortion, depth, 3.0, normals, 0.8, apart)
                fast, ref = free_space(*args), free_space_numpy(*args)
                np.testing.assert_allclose(fast, ref, atol=1e-12)
                assert (ref > 0).any() and (ref < 1).any()  # not all one way


def test_free_space_counts_each_sample_by_its_foreshortening():
    from binpick.egi._fit_kernels import free_space, free_space_numpy

    # one sample faces the camera, the other is seen nearly edge on (cosine 0.1); the measured surface is
    # far behind the first and at the second
    pc = np.array([[0.0, 0.0, 250.0], [25.0, 0.0, 250.0]])
    ray = pc[1] / np.linalg.norm(pc[1])
    across = np.cross(ray, (0.0, 1.0, 0.0))
    nc = np.array([[0.0, 0.0, -1.0], -0.1 * ray + np.sqrt(1 - 0.01) * across])
    intrinsics = np.array([10.0, 10.0, 1.0, 1.0])  # the samples fall on pixels (1, 1) and (2, 1)
    depth = np.array([[300.0, 300.0, 250.0]] * 3)
    none_n, none_m = np.zeros((0, 0, 3)), np.zeros((0, 0), dtype=bool)
    for fn in (free_space, free_space_numpy):
        share = fn(pc, nc, np.zeros((1, 3)), intrinsics, np.zeros(5), depth, 3.0, none_n, 1.0, none_m)
        assert share[0] == pytest.approx(1 / 1.1)  # by count it would be one half


def test_a_plate_seen_from_below_is_not_turned_end_for_end_over_its_holes(bracket):
    # the bracket's base turned to the camera: its outline is the same turned end for end about its own
    # axis, and only the bolt holes tell; stereo fills them (the depth there is the plate's)
    r = axis_angle((1, 0.2, 0), 0.15) @ axis_angle((0, 0, 1), 0.5)
    t = np.array([2.0, -1.0, 250.0])
    img, mask, points, depth = _view(bracket, r, t)
    holes = binary_fill_holes(mask) & ~mask
    assert holes.sum() > 30
    vv, uu = np.nonzero(mask)
    coef, *_ = np.linalg.lstsq(np.column_stack([uu, vv, np.ones_like(uu)]), img.depth[mask], rcond=None)
    hv, hu = np.nonzero(holes)
    depth[holes] = coef[0] * hu + coef[1] * hv + coef[2]
    turned = r @ axis_angle((0, 0, 1), np.pi)
    margin = {}
    for key, apart in (("without", None), ("with", holes)):
        right = bp.egi.fit_surface(bracket, [r], points, camera=CAM, depth=depth, retry_cost=None, apart=apart)
        wrong = bp.egi.fit_surface(bracket, [turned], points, camera=CAM, depth=depth, retry_cost=None, apart=apart)
        assert np.degrees(bracket.symmetry.attitude_error(r, wrong.rotation)) > 170  # it stays turned
        margin[key] = wrong.cost - right.cost
    # the turned fit's plate over the holes is free space: its cost rises by the holes' share of the view
    assert margin["with"] > margin["without"] + 0.2
    fit = bp.egi.fit_surface(bracket, [turned, r], points, camera=CAM, depth=depth, retry_cost=None, apart=holes)
    assert fit.index == 1
    with pytest.raises(InputError, match="apart"):
        bp.egi.fit_surface(bracket, [r], points, camera=CAM, depth=depth, apart=holes[:10])

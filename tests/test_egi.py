"""binpick.egi: orientation histograms, prototype tables, constrained and brute-force matching."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

import binpick as bp
from _synthetic_parts import CAMERA, single
from binpick.egi._kernels import correlation, correlation_numpy
from binpick.egi.matching import super_fibonacci
from binpick.errors import InputError
from binpick.geometry import GeodesicSphere, axis_angle, random_rotation
from binpick.objects import box, cylinder, torus
from binpick.photometric import NeedleMap

TORUS, BOX, CYLINDER = torus(), box(), cylinder()


@pytest.fixture(scope="module")
def tables():
    return {m.name: bp.egi.prototypes(m) for m in (TORUS, BOX, CYLINDER)}


def _egi(model, r):
    needle, mask = single(model, r)
    return bp.egi.histogram(needle, mask, camera=CAMERA)


def _deg(model, r_true, r_est):
    return float(np.degrees(model.symmetry.attitude_error(r_true, r_est)))


# --- histogram -----------------------------------------------------------------------------------------


def test_plane_facing_the_camera_is_one_cell_of_height_one():
    n = np.zeros((10, 12, 3))
    n[..., 2] = -1
    egi = bp.egi.histogram(n)
    assert egi and egi.n_samples == 120
    assert egi.masses.sum() == pytest.approx(1.0)
    assert egi.masses.max() == pytest.approx(1.0)
    assert egi.height == pytest.approx(1.0)
    np.testing.assert_allclose(egi.mass_center, [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("tilt_deg", [20.0, 50.0, 70.0])
def test_foreshortening_weight_makes_height_the_area_ratio(tilt_deg):
    t = np.radians(tilt_deg)
    n = np.broadcast_to([np.sin(t), 0, -np.cos(t)], (8, 8, 3))
    egi = bp.egi.histogram(n)  # orthographic: apparent / actual = cos(tilt)
    assert egi.height == pytest.approx(np.cos(t))
    assert egi.total_area == pytest.approx(64 / np.cos(t))


def test_histogram_shapes_and_frames():
    egi = _egi(TORUS, axis_angle([1, 0, 0], 2.6))
    c = GeodesicSphere(3).n_cells
    assert egi.masses.shape == (c,) and egi.cell_normals.shape == (c, 3) and egi.axes.shape == (3, 3)
    np.testing.assert_allclose(egi.axes @ egi.axes.T, np.eye(3), atol=1e-9)
    assert egi.viewer[2] < -0.99  # towards the camera: -z
    assert egi.mass_center[2] < 0  # normals face the camera
    assert 0 < egi.height < 1
    assert egi.inertia[0] <= egi.inertia[1]


def test_empty_mask_gives_falsy_egi():
    needle, mask = single(TORUS, np.eye(3))
    egi = bp.egi.histogram(needle, np.zeros_like(mask))
    assert not egi and "empty" in egi.reason


def test_histogram_bad_input():
    needle, mask = single(TORUS, np.eye(3))
    with pytest.raises(InputError, match="mask"):
        bp.egi.histogram(needle, mask[:10])
    with pytest.raises(InputError, match="boolean"):
        bp.egi.histogram(needle, mask.astype(np.uint8))
    with pytest.raises(InputError, match="with_size"):
        bp.egi.histogram(needle, mask, camera=CAMERA.with_size(80, 60))
    with pytest.raises(InputError, match="needle"):
        bp.egi.histogram(np.zeros((4, 4)))
    with pytest.raises(InputError, match="min_cos"):
        bp.egi.histogram(needle, mask, min_cos=0)


# --- prototypes ---------------------------------------------------------------------------------------


def test_torus_prototypes_cover_one_meridian_and_face_up_height_is_two_over_pi(tables):
    t = tables["torus"]
    assert t.kind == "revolution" and len(t) == 31
    np.testing.assert_allclose(t.views[0], [0, 0, 1])
    assert t.views[-1] @ [0, 0, 1] == pytest.approx(0, abs=1e-12)
    # face up: projected ring 4πRr over visible surface 2π²Rr
    assert t.heights[0] == pytest.approx(2 / np.pi, abs=0.02)
    assert t.heights[-1] < t.heights[0] - 0.15  # edge on shows less of its area
    np.testing.assert_allclose(t.masses.sum(1), 1.0)


def test_box_prototype_is_three_faces_in_proportion_to_their_projected_area(tables):
    b = tables["box"]
    assert b.kind == "general" and abs(len(b) - 320) <= 16  # 4 x 320 views folded by the 4 half turns
    i = int(np.argmax(b.views @ np.array([1, 1, 1]) / np.sqrt(3)))
    d = b.views[i]
    top = np.sort(b.masses[i])[::-1]
    assert top[:3].sum() > 0.99  # a convex box seen obliquely: three faces
    e = np.array(BOX.params["extents"])
    areas = np.array([e[1] * e[2], e[0] * e[2], e[0] * e[1]]) * (np.abs(d) > 1e-9)
    np.testing.assert_allclose(np.sort(top[:3]), np.sort(areas / areas.sum()), atol=0.01)


def test_prototypes_are_cached_on_disk(tables):
    folder = bp._cache.cache_dir("egi")
    assert any(TORUS.mesh_hash in p.name for p in folder.iterdir())
    again = bp.egi.prototypes(TORUS)
    np.testing.assert_array_equal(again.masses, tables["torus"].masses)
    assert os.environ["BINPICK_CACHE"] in str(folder)
    # read once a process while the file stays as it is, and shared read-only
    assert np.shares_memory(bp.egi.prototypes(TORUS).masses, again.masses)
    assert not again.masses.flags.writeable
    for path in folder.glob(f"torus_{TORUS.mesh_hash}_*.npz"):  # rewritten, as a newer binpick would
        os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 1_000_000))
    fresh = bp.egi.prototypes(TORUS)
    assert not np.shares_memory(fresh.masses, again.masses)
    np.testing.assert_array_equal(fresh.masses, again.masses)


def test_matching_pools_a_cached_table_once_for_every_table_read_from_it(tables):
    from binpick.egi.matching import _table_points

    first, second = bp.egi.prototypes(BOX), bp.egi.prototypes(BOX)
    assert first is not second  # a pick makes a new table from the same file
    assert _table_points(first, 2, 60.0) is _table_points(second, 2, 60.0)
    # a table of other masses or cell normals (here copies) is pooled on its own, to the same points
    for field in ("masses", "cell_normals"):
        copy = dataclasses.replace(first, **{field: getattr(first, field).copy()})
        assert _table_points(copy, 2, 60.0) is not _table_points(first, 2, 60.0)
        for a, b in zip(_table_points(copy, 2, 60.0), _table_points(first, 2, 60.0), strict=True):
            np.testing.assert_array_equal(a.points, b.points)
    r = axis_angle([0.3, 0.5, 0.8], 0.7)
    np.testing.assert_array_equal(bp.egi.match(_egi(BOX, r), second).rotation,
                                  bp.egi.match(_egi(BOX, r), first).rotation)


@pytest.mark.parametrize("name", ["torus", "box"])
def test_canonical_view_maps_back_by_a_symmetry(tables, name):
    t = tables[name]
    d = np.random.default_rng(0).normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    idx, s = t.canonical(d)
    got = np.einsum("bij,bj->bi", s, t.views[idx])
    tol = np.cos(np.radians(1.6 if name == "torus" else 12))  # half the view spacing
    assert np.all(np.einsum("ij,ij->i", got, d) > tol)
    model = TORUS if name == "torus" else BOX
    for si in s[:5]:  # each S is a symmetry of the part
        assert model.symmetry.attitude_error(np.eye(3), si) < 1e-9


def test_prototype_bad_input():
    with pytest.raises(InputError, match="n_views"):
        bp.egi.prototypes(TORUS, n_views=1)
    with pytest.raises(InputError, match="n_rays"):
        bp.egi.prototypes(TORUS, n_rays=2)


# --- matching -----------------------------------------------------------------------------------------


def test_kernel_agrees_with_numpy_reference():
    rng = np.random.default_rng(1)
    p, q = rng.normal(size=(40, 3)), rng.normal(size=(30, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, o = rng.random(40), rng.random(30)
    rots = super_fibonacci(7)
    for kappa in (5.0, 60.0):
        fast, ref = correlation(p, w, q, o, rots, kappa), correlation_numpy(p, w, q, o, rots, kappa)
        np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)


def test_super_fibonacci_rotations_are_proper():
    r = super_fibonacci(64)
    rrt = np.einsum("bij,bkj->bik", r, r)
    np.testing.assert_allclose(rrt, np.broadcast_to(np.eye(3), r.shape), atol=1e-9)
    assert np.allclose(np.linalg.det(r), 1)


@pytest.mark.parametrize("name", ["torus", "box", "cylinder"])
def test_known_attitudes_are_recovered(tables, name):
    model = {"torus": TORUS, "box": BOX, "cylinder": CYLINDER}[name]
    rng = np.random.default_rng({"torus": 10, "box": 11, "cylinder": 12}[name])
    errors = []
    for _ in range(4):
        r = random_rotation(rng)
        att = bp.egi.match(_egi(model, r), tables[name])
        assert att and 0 < att.score <= 1 + 1e-9
        errors.append(_deg(model, r, att.rotation))
    assert max(errors) < 3.0, errors


def test_rotating_about_the_view_axis_rotates_the_answer(tables):
    r = random_rotation(np.random.default_rng(5))
    base = bp.egi.match(_egi(BOX, r), tables["box"]).rotation
    for alpha in (0.7, -2.0):
        spin = axis_angle([0, 0, 1], alpha)
        turned = bp.egi.match(_egi(BOX, spin @ r), tables["box"]).rotation
        assert _deg(BOX, spin @ base, turned) < 2.0


def test_brute_force_agrees_with_constrained(tables):
    r = random_rotation(np.random.default_rng(6))
    egi = _egi(TORUS, r)
    a = bp.egi.match(egi, tables["torus"])
    b = bp.egi.match_brute_force(egi, tables["torus"], n_rotations=4000)
    assert _deg(TORUS, r, b.rotation) < 3.0
    assert _deg(TORUS, a.rotation, b.rotation) < 3.0


def test_classify_names_the_part(tables):
    rng = np.random.default_rng(7)
    for model in (TORUS, BOX, CYLINDER):
        r = random_rotation(rng)
        c = bp.egi.classify(_egi(model, r), tables)
        assert c and c.name == model.name, c.scores
        assert _deg(model, r, c.attitude.rotation) < 3.0
    assert not bp.egi.classify(_egi(TORUS, np.eye(3)), {})


def test_match_bad_input(tables):
    egi = _egi(TORUS, np.eye(3))
    with pytest.raises(InputError, match="PrototypeTable"):
        bp.egi.match(egi, TORUS)
    with pytest.raises(InputError, match="EGI"):
        bp.egi.match(np.zeros(1280), tables["torus"])
    needle, mask = single(TORUS, np.eye(3))
    coarse = bp.egi.histogram(needle, mask, sphere=GeodesicSphere(2))
    with pytest.raises(InputError, match="level"):
        bp.egi.match(coarse, tables["torus"])


def test_raycast_two_parts_give_two_instances_facing_the_camera():
    from _synthetic_parts import view

    needle, ids = view([(TORUS, np.eye(3), (-40.0, 0, 260)), (BOX, np.eye(3), (45.0, 0, 300))])
    assert isinstance(needle, NeedleMap)
    assert set(np.unique(ids)) == {0, 1, 2}
    rays = CAMERA.pixel_rays(CAMERA.pixel_grid())
    assert np.all(np.einsum("ijk,ijk->ij", needle.normals, rays)[needle.valid] < 0)
    np.testing.assert_array_equal(needle.valid, ids > 0)


def test_egi_figure_draws_on_the_sphere(tmp_path):
    from binpick.report.egi import egi_figure

    fig = egi_figure(_egi(TORUS, axis_angle([1, 0, 0], 2.5)), title="torus")
    fig.savefig(tmp_path / "egi.png", dpi=60)
    assert (tmp_path / "egi.png").stat().st_size > 1000
    assert "no valid" in egi_figure(bp.egi.histogram(np.full((4, 4, 3), np.nan))).axes[0].get_title()

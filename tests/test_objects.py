import numpy as np
import pytest
import trimesh

import binpick as bp
from binpick.errors import InputError, MeshError
from binpick.geometry import axis_angle, random_rotation


def test_torus_defaults_are_the_papers_doughnut():
    t = bp.objects.torus()
    assert t.params == {"major_radius": 30.0, "minor_radius": 10.0}
    assert t.mesh.is_watertight and t.mesh.euler_number == 0 and t.euler_number == 0
    assert np.isclose(t.mesh.volume, 2 * np.pi**2 * 30 * 10**2, rtol=0.01)
    ext = t.mesh.bounds[1] - t.mesh.bounds[0]
    np.testing.assert_allclose(ext, [80, 80, 20], atol=0.1)


def test_torus_capsules_follow_the_tube():
    t = bp.objects.torus()
    assert len(t.collision) == 16 and all(g.kind == "capsule" for g in t.collision)
    # the capsule axes stay within 0.3 mm of the tube's centre circle
    for g in t.collision:
        r = bp.geometry.quat_to_matrix(g.quat)
        ends = g.pos + np.outer([-1, 0, 1], r[:, 2] * g.size[1])
        rho = np.linalg.norm(ends[:, :2], axis=1)
        assert np.all(np.abs(rho - 30) < 0.3) and np.allclose(ends[:, 2], 0)
        assert g.size[0] == 10


def test_symmetry_attitude_error():
    t = bp.objects.torus()
    rng = np.random.default_rng(0)
    r = random_rotation(rng)
    spin = axis_angle((0, 0, 1), 1.1)  # about the torus axis: no change
    flip = axis_angle((1, 0, 0), np.pi)  # upside down: no change
    assert t.symmetry.attitude_error(r, r @ spin) < 1e-9
    assert t.symmetry.attitude_error(r, r @ flip) < 1e-7
    assert np.isclose(t.symmetry.attitude_error(r, r @ axis_angle((1, 0, 0), 0.3)), 0.3)
    b = bp.objects.box((50, 30, 20))
    assert b.symmetry.attitude_error(r, r @ axis_angle((0, 0, 1), np.pi)) < 1e-7
    assert np.isclose(b.symmetry.attitude_error(r, r @ axis_angle((0, 0, 1), np.pi / 2)), np.pi / 2)
    assert bp.objects.sphere().symmetry.attitude_error(r, np.eye(3)) == 0


def test_symmetry_attitude_errors_match_one_by_one():
    rng = np.random.default_rng(3)
    syms = [bp.objects.torus().symmetry, bp.objects.box((10, 20, 30)).symmetry, bp.objects.box((10, 10, 10)).symmetry,
            bp.objects.cylinder(5, 20).symmetry, bp.objects.sphere().symmetry]
    for sym in syms:
        for _ in range(10):
            r = random_rotation(rng)
            others = np.stack([random_rotation(rng) for _ in range(6)] + [r @ g for g in sym.group])
            got = sym.attitude_errors(r, others)
            assert got.shape == (len(others),)
            assert np.allclose(got, [sym.attitude_error(r, o) for o in others], atol=1e-6)
            assert np.all(got[6:] < 1e-6)  # the symmetries of r are r
        assert sym.attitude_errors(np.eye(3), np.zeros((0, 3, 3))).shape == (0,)


def test_narrow_width_bounds_every_view_across_some_direction():
    b = bp.objects.box((50, 30, 20))
    assert np.isclose(b.narrow_width, np.hypot(30, 20), rtol=1e-6)
    rng = np.random.default_rng(1)
    for _ in range(20):
        # a view's outline across the direction at right angles to the long side and the view is at most that
        r = random_rotation(rng)
        view = r.T @ np.array([0.0, 0.0, 1.0])  # the viewing direction in the box's frame
        across = np.cross(view, [1.0, 0.0, 0.0])
        if np.linalg.norm(across) < 1e-6:
            continue
        across /= np.linalg.norm(across)
        span = np.ptp(b.mesh.vertices @ across)
        assert span <= b.narrow_width + 1e-9


def test_primitives_and_specs_round_trip():
    for name in ("torus", "cylinder", "box", "sphere"):
        m = bp.objects.get(name)
        assert m.mesh.is_watertight
        again = bp.objects.from_spec(m.spec())
        assert again.mesh_hash == m.mesh_hash


def test_bad_dimensions():
    with pytest.raises(InputError, match="minor_radius < major_radius"):
        bp.objects.torus(10, 20)
    with pytest.raises(InputError, match="positive"):
        bp.objects.cylinder(-1, 5)
    with pytest.raises(InputError, match="unknown part model"):
        bp.objects.get("doughnut")


def test_mesh_file_is_loaded_and_decomposed(tmp_path):
    m = trimesh.creation.annulus(r_min=8, r_max=20, height=12, sections=24)
    p = tmp_path / "washer.stl"
    m.export(p)
    part = bp.objects.from_file(p)
    assert part.name == "washer" and len(part.collision) >= 3  # a ring is not convex
    assert all(g.kind == "mesh" and len(g.vertices) >= 4 for g in part.collision)
    np.testing.assert_allclose(part.mesh.center_mass, 0, atol=1e-6)


def test_mesh_with_a_hole_is_refused(tmp_path):
    m = trimesh.creation.box(extents=(10, 10, 10))
    m.update_faces(np.arange(len(m.faces)) != 0)
    p = tmp_path / "open.ply"
    m.export(p)
    with pytest.raises(MeshError, match="not watertight: 3 open edges"):
        bp.objects.from_file(p)


def test_degenerate_and_missing_meshes_are_refused(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 0]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [0, 1, 4]])
    with pytest.raises(MeshError, match="degenerate"):
        bp.objects.check_mesh(trimesh.Trimesh(v, f, process=False))
    with pytest.raises(MeshError, match="does not exist"):
        bp.objects.from_file(tmp_path / "nope.stl")
    (tmp_path / "junk.stl").write_bytes(b"not a mesh at all")
    with pytest.raises(MeshError):
        bp.objects.from_file(tmp_path / "junk.stl")

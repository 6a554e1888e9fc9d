import numpy as np
import pytest

from binpick.errors import InputError
from binpick.geometry import (
    Camera,
    GeodesicSphere,
    RigidTransform,
    axis_angle,
    matrix_to_quat,
    quat_to_matrix,
    random_rotation,
    rotation_angle,
)


def _camera(distortion=(0, 0, 0, 0, 0)) -> Camera:
    return Camera.looking_at((30, -20, 900), (0, 0, 0), width=160, height=120, fov_x_deg=35, distortion=distortion)


@pytest.mark.parametrize("dist", [(0, 0, 0, 0, 0), (-0.08, 0.01, 0.001, -0.0005, 0.0)])
def test_project_unproject_round_trip(dist):
    cam = _camera(dist)
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [159, 119], (500, 2))
    depth = rng.uniform(700, 1000, 500)
    pts = cam.unproject(uv, depth)
    np.testing.assert_allclose(cam.project(pts), uv, atol=1e-6)
    np.testing.assert_allclose(cam.world_to_camera(pts)[:, 2], depth, rtol=1e-9)


def test_opencv_frame_and_look_at():
    cam = Camera.looking_at((0, 0, 1000), (0, 0, 0), width=160, height=120, fov_x_deg=30)
    u, v = cam.project(np.array([[100.0, 0, 0], [0, 100.0, 0], [0, 0, 0]])).T
    assert u[0] > cam.cx and abs(v[0] - cam.cy) < 1e-9  # world +x is image right
    assert v[1] < cam.cy  # world +y is image up (camera y points down)
    np.testing.assert_allclose([u[2], v[2]], [cam.cx, cam.cy])
    np.testing.assert_allclose(cam.center, [0, 0, 1000], atol=1e-9)


def test_distortion_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    cam = _camera((-0.1, 0.02, 0.001, 0.002, 0.003))
    pts = np.random.default_rng(1).uniform([-100, -80, 0], [100, 80, 50], (50, 3))
    rvec, _ = cv2.Rodrigues(cam.pose.rotation)
    ref, _ = cv2.projectPoints(pts, rvec, cam.pose.translation, cam.K, cam.distortion)
    np.testing.assert_allclose(cam.project(pts), ref[:, 0], atol=1e-6)


def test_with_size_keeps_the_field_of_view():
    cam = _camera()
    big = cam.with_size(320, 240)
    p = np.array([[10.0, 20.0, 5.0]])
    np.testing.assert_allclose((big.project(p) + 0.5) / 2 - 0.5, cam.project(p), atol=1e-9)


def test_rotations_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(20):
        r = random_rotation(rng)
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1)
        np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(r)), r, atol=1e-12)
    assert np.isclose(rotation_angle(axis_angle((1, 2, 3), 0.7)), 0.7)


def test_rigid_transform_compose_and_inverse():
    rng = np.random.default_rng(3)
    a = RigidTransform(random_rotation(rng), rng.normal(size=3))
    b = RigidTransform(random_rotation(rng), rng.normal(size=3))
    x = rng.normal(size=(5, 3))
    np.testing.assert_allclose((a @ b).apply(x), a.apply(b.apply(x)))
    np.testing.assert_allclose(a.inverse().apply(a.apply(x)), x, atol=1e-12)
    np.testing.assert_allclose(RigidTransform.from_dict(a.to_dict()).matrix(), a.matrix())
    with pytest.raises(InputError, match="rotation"):
        RigidTransform(np.diag([1.0, 1.0, -1.0]), np.zeros(3))


@pytest.mark.parametrize("level", [0, 2, 3])
def test_geodesic_sphere(level):
    s = GeodesicSphere(level)
    assert s.n_cells == 20 * 4**level
    assert np.isclose(s.areas.sum(), 4 * np.pi)
    np.testing.assert_array_equal(s.cell(s.centers), np.arange(s.n_cells))
    # a direction near a cell centre falls in that cell; scale does not matter
    rng = np.random.default_rng(level)
    k = rng.integers(0, s.n_cells, 50)
    d = s.centers[k] + 0.05 * s.spacing * rng.normal(size=(50, 3))
    np.testing.assert_array_equal(s.cell(7.0 * d), k)


def test_geodesic_sphere_bad_input():
    with pytest.raises(InputError, match="level"):
        GeodesicSphere(9)
    with pytest.raises(InputError, match="non-zero"):
        GeodesicSphere(1).cell(np.zeros((2, 3)))


def test_grid_rays_are_the_pixel_rays_made_once_read_only_and_not_pickled():
    import pickle

    from binpick.geometry.camera import Camera

    cam = Camera.looking_at((10, 0, 700), (0, 0, 0), width=40, height=30, fov_x_deg=45,
                            distortion=(0.05, -0.01, 0.001, 0.0, 0.0))
    world = cam.grid_rays("world")
    np.testing.assert_allclose(world, cam.pose.inverse().apply_vectors(cam.pixel_rays(cam.pixel_grid())))
    np.testing.assert_allclose(cam.grid_rays(), cam.pixel_rays(cam.pixel_grid()))
    assert cam.grid_rays("world") is world and not world.flags.writeable
    back = pickle.loads(pickle.dumps(cam))
    assert "_rays" not in back.__dict__ and back.to_dict() == cam.to_dict()
    with pytest.raises(InputError, match="frame"):
        cam.grid_rays("robot")


def test_rotation_between_takes_one_direction_to_the_other():
    from binpick.geometry import rotation_angle, rotation_between

    rng = np.random.default_rng(4)
    for u, v in [rng.normal(size=(2, 3)) for _ in range(5)]:
        u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
        r = rotation_between(u, v)
        np.testing.assert_allclose(r @ u, v, atol=1e-12)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.isclose(rotation_angle(r), np.arccos(u @ v))  # the smallest: about u x v
    z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(rotation_between(z, z), np.eye(3))
    np.testing.assert_allclose(rotation_between(z, -z) @ z, -z, atol=1e-12)  # opposite: a half turn
    x = np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(rotation_between(x, -x) @ x, -x, atol=1e-12)  # the other helper axis


def test_perpendicular_is_a_unit_vector_at_right_angles():
    from binpick.geometry import perpendicular

    rng = np.random.default_rng(5)
    for a in [*rng.normal(size=(5, 3)), [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]:
        a = np.asarray(a) / np.linalg.norm(a)
        e = perpendicular(a)
        assert abs(e @ a) < 1e-12 and np.isclose(np.linalg.norm(e), 1.0)

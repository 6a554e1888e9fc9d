"""Grasp planning on constructed elevation maps (Ikeuchi et al. 1986, secs. 3, 4)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import binpick as bp
from _synthetic_piles import (
    CENTRE,
    add_block,
    elevation,
    fig19_scene,
    fig23_scene,
    torus_grid,
    torus_pose,
)
from binpick.errors import InputError, MeshError
from binpick.geometry import Camera, RigidTransform, axis_angle
from binpick.grasp import (
    Configurations,
    Gripper,
    fill_unknown,
    finger_clearance,
    hand_clearance,
    mesh_configurations,
    plan,
    torus_configurations,
)
from binpick.grasp.clearance import FingerLattice, _levels, highest_obstacle, highest_obstacle_numpy

TORUS = bp.objects.torus()


def _deg(a: float) -> float:
    return float(np.degrees(a)) % 360


# --- the gripper and the legal configurations -------------------------------------------------------


def test_default_gripper_fits_the_tube_not_the_outer_diameter():
    g = Gripper()
    assert g.fits(20.0) and not g.fits(80.0)
    assert list(g.fits(np.array([1.0, 20.0, 47.0]))) == [False, True, False]


@pytest.mark.parametrize("kw", [{"finger_width": 0}, {"max_opening": -1}, {"min_opening": 40, "max_opening": 41},
                                {"clearance_margin": np.nan}])
def test_bad_gripper_is_refused(kw):
    with pytest.raises(InputError):
        Gripper(**kw)


def test_torus_configurations_class2_geometry():
    c = torus_configurations(30.0, 10.0, Gripper(), n_alpha=36, betas=np.radians([-30.0, 0.0, 45.0]))
    assert len(c) == 36 * 3 and set(c.params["grasp_class"]) == {2.0}
    # Contacts lie on the torus surface and the normals there lie along the closing line (antipodal).
    p = c.contacts.reshape(-1, 3)
    rho = np.hypot(p[:, 0], p[:, 1])
    assert np.allclose(np.hypot(rho - 30.0, p[:, 2]), 10.0)
    centre = np.column_stack([30.0 * p[:, 0] / rho, 30.0 * p[:, 1] / rho, np.zeros(len(p))])
    normal = (p - centre) / 10.0
    closing = np.repeat(c.closing, 2, axis=0)
    assert np.allclose(np.abs(np.einsum("ij,ij->i", normal, closing)), 1.0)
    assert np.allclose(np.einsum("ij,ij->i", c.approach, c.closing), 0.0)
    assert np.all(c.approach[c.params["beta"] == 0] == [0, 0, -1.0])


def test_class1_only_for_a_gripper_that_opens_wide_enough():
    wide = Gripper(max_opening=100.0)
    c = torus_configurations(30.0, 10.0, wide, n_alpha=36)
    assert np.sum(c.params["grasp_class"] == 1) == 18 and np.all(c.opening[c.params["grasp_class"] == 1] == 80)
    assert np.all(torus_configurations(30.0, 10.0, Gripper(), n_alpha=36).params["grasp_class"] == 2)


def test_mesh_configurations_satisfy_the_antipodal_condition():
    g = Gripper()
    c = mesh_configurations(TORUS.mesh, g, n_points=600, n_rotations=8, seed=1)
    assert len(c) > 100
    # On the torus the true normal at a surface point p is (p - tube centre) / r.
    for p in c.contacts.reshape(-1, 3)[::7]:
        rho = np.hypot(p[0], p[1])
        n = (p - np.array([30 * p[0] / rho, 30 * p[1] / rho, 0.0])) / 10.0
        assert np.isclose(np.linalg.norm(n), 1.0, atol=0.01)  # on the surface
    pts = c.contacts
    rho = np.hypot(pts[..., 0], pts[..., 1])
    n = pts - np.stack([30 * pts[..., 0] / rho, 30 * pts[..., 1] / rho, np.zeros_like(rho)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    along = np.abs(np.einsum("mkj,mj->mk", n, c.closing))
    assert np.all(along >= np.cos(np.radians(2.0)))  # the default collinearity tolerance
    assert np.all(g.fits(c.opening))
    # The legal rotation is limited by the shape: approaching along the ring (tangentially) the inner
    # finger would run into the tube across the hole, so not every rotation survives.
    assert len(c) < len(np.unique(c.params["pair"])) * 8


def test_mesh_configurations_box_and_friction():
    box = bp.objects.box((40.0, 30.0, 20.0))
    c = mesh_configurations(box.mesh, Gripper(), n_points=400, n_rotations=4, seed=0)
    # Collinear normals on a box: the closing direction is a face normal, the opening a side length.
    assert np.allclose(np.max(np.abs(c.closing), axis=1), 1.0, atol=1e-6)
    assert set(np.round(c.opening, 6)) == {40.0, 30.0, 20.0}
    # A gripper opening to 40 mm cannot take the 40 mm side with its 2 mm margins.
    narrow = mesh_configurations(box.mesh, Gripper(max_opening=40.0), n_points=400, n_rotations=4, seed=0)
    assert set(np.round(narrow.opening, 6)) == {30.0, 20.0}
    with pytest.raises(InputError):
        mesh_configurations(box.mesh, Gripper(), friction=-1.0)
    broken = box.mesh.copy()
    broken.faces = broken.faces[:-1]
    with pytest.raises(MeshError):
        mesh_configurations(broken, Gripper())


def test_mesh_configurations_grip_a_hollow_part_across_its_outside():
    # Every ray from a gear blank's rim passes the axis and meets the bore first; the pair across the
    # 40 mm rim is the ray's last exit.
    gear = bp.objects.get("gear").mesh
    c = mesh_configurations(gear, Gripper(), n_points=600, n_rotations=8, seed=0)
    across = (c.opening > 39.5) & (np.abs(c.closing[:, 2]) < 0.02)
    assert across.any()
    # Approached along the bore's axis, as a gear lying flat is taken from above.
    assert np.any(across & (np.abs(c.approach[:, 2]) > 0.99))
    # Both contacts on the rim (20 mm from the axis), not on the bore's wall (5 mm).
    assert np.all(np.hypot(c.contacts[across, :, 0], c.contacts[across, :, 1]) > 19.5)


def test_a_finger_through_a_thin_wall_enters_the_part():
    # A tube lying along x (22 mm outside, 14 mm bore). Pinching its 4 mm side wall from above puts the
    # inner finger in the bore, and its length up through the tube's top wall (z 7 to 11 mm over the tips).
    import trimesh

    from binpick.grasp.configurations import fingers_enter_part

    outer = trimesh.creation.cylinder(radius=11.0, height=60.0, sections=64)
    bore = trimesh.creation.cylinder(radius=7.0, height=70.0, sections=64)
    tube = outer.difference(bore)
    tube.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    down, across = np.array([[0.0, 0.0, -1.0]]), np.array([[0.0, 1.0, 0.0]])
    wall = Configurations(np.array([[0.0, 9.0, 0.0]]), down, across, np.array([4.0]))
    assert fingers_enter_part(tube, wall, Gripper()).tolist() == [True]
    # across the whole tube from above, both fingers stay outside it
    whole = Configurations(np.array([[0.0, 0.0, 0.0]]), down, across, np.array([22.0]))
    assert fingers_enter_part(tube, whole, Gripper()).tolist() == [False]


# --- the clearance kernel ---------------------------------------------------------------------------


def _random_configs(rng: np.random.Generator, m: int) -> Configurations:
    pos = np.column_stack([rng.uniform(20, 180, m), rng.uniform(20, 180, m), rng.uniform(20, 80, m)])
    tilt = rng.uniform(0, np.radians(60), m)
    az = rng.uniform(0, 2 * np.pi, m)
    approach = np.column_stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
    ref = rng.normal(size=(m, 3))
    closing = np.cross(approach, ref)
    closing /= np.linalg.norm(closing, axis=1, keepdims=True)
    return Configurations(pos, approach, closing, rng.uniform(5, 40, m))


def test_numba_kernel_agrees_with_numpy_reference():
    rng = np.random.default_rng(3)
    grid = rng.uniform(0, 30, (60, 70))
    grid[rng.random(grid.shape) < 0.2] += 25.0
    e = bp.prism.maps.ElevationMap.from_grid(grid, [10.0, 15.0], 3.0)
    c = _random_configs(rng, 400)
    g = Gripper()
    a = finger_clearance(c, e, g, backend="numba")
    b = finger_clearance(c, e, g, backend="numpy")
    assert np.allclose(a, b, atol=1e-9)
    assert (a > 0).any() and (a < 0).any()
    lat = FingerLattice.for_grid(g, 3.0)
    lv = _levels(c.approach, g.finger_length, 3.0)
    args = (grid, e.origin, 3.0, c.position, c.approach, c.closing, c.opening, lat.c, lat.w, 40.0, lv)
    assert np.allclose(highest_obstacle(*args), highest_obstacle_numpy(*args))


def test_vertical_clearance_is_the_height_gap_to_the_highest_point_in_the_footprints():
    grid = np.zeros((101, 101))
    grid[:, 60:] = 7.0  # a step beyond x = 60 mm
    e = bp.prism.maps.ElevationMap.from_grid(grid, [0.0, 0.0], 1.0)
    g = Gripper()
    down = np.array([[0.0, 0.0, -1.0]])
    x_ = np.array([[1.0, 0.0, 0.0]])
    # Contacts at x = 40 and 60, z = 12; the right finger starts 2 mm beyond x = 60, over the step.
    c = Configurations(np.array([[50.0, 50.0, 12.0]]), down, x_, np.array([20.0]))
    assert np.isclose(finger_clearance(c, e, g)[0], 5.0)
    # Lowered to z = 4 the finger is 3 mm into the step.
    c = Configurations(np.array([[50.0, 50.0, 4.0]]), down, x_, np.array([20.0]))
    assert np.isclose(finger_clearance(c, e, g)[0], -3.0)
    # Closing along y keeps both fingers off the step: only the floor remains.
    c = Configurations(np.array([[50.0, 50.0, 4.0]]), down, np.array([[0.0, 1.0, 0.0]]), np.array([20.0]))
    assert np.isclose(finger_clearance(c, e, g)[0], 4.0)


def test_tilted_approach_sees_the_solid_below_the_surface():
    # A tall narrow post beside the fingertip: straight down misses it, but a hand tilted towards it
    # sweeps its finger through the post's column.
    grid = np.zeros((101, 101))
    grid[30:71, 75:78] = 30.0  # x in [75, 77], y in [30, 70]
    e = bp.prism.maps.ElevationMap.from_grid(grid, [0.0, 0.0], 1.0)
    g = Gripper()
    y_ = np.array([[0.0, 1.0, 0.0]])
    straight = Configurations(np.array([[65.0, 50.0, 10.0]]), np.array([[0.0, 0.0, -1.0]]), y_, np.array([20.0]))
    assert finger_clearance(straight, e, g)[0] > 9.9
    t = np.radians(45)
    tilted = Configurations(np.array([[65.0, 50.0, 10.0]]), np.array([[-np.sin(t), 0.0, -np.cos(t)]]), y_,
                            np.array([20.0]))
    assert finger_clearance(tilted, e, g)[0] < 0


def test_the_palm_cannot_pass_a_thin_wall_between_its_samples():
    # A hand straight down, closing along x: the palm spans x = 50 ± 31 mm and is sampled every 7.75 mm
    # across it. A 1-mm ridge (one 1-mm cell) 150 mm tall under it, midway between two samples, is
    # seen; one 5 mm beyond the palm's side, not.
    g = Gripper()
    c = Configurations(np.array([[50.0, 50.0, 10.0]]), np.array([[0.0, 0.0, -1.0]]), np.array([[1.0, 0.0, 0.0]]),
                       np.array([20.0]))
    between = np.zeros((101, 121))
    between[:, 50 + 27] = 150.0  # samples at x = 50 + 23.25 and 50 + 31
    assert hand_clearance(c, between, np.zeros(2), 1.0, g)[0] < 0
    beyond = np.zeros((101, 121))
    beyond[:, 50 + 31 + 5] = 150.0
    assert hand_clearance(c, beyond, np.zeros(2), 1.0, g)[0] > 0


def test_fill_unknown_never_makes_free_space():
    grid = np.zeros((20, 20))
    grid[5:8, 5:8] = 9.0
    grid[8:12, 5:12] = np.nan
    filled = fill_unknown(grid)
    assert np.isfinite(filled).all()
    assert np.all(filled[8, 5:8] == 9.0)  # the rim next to the block is the block's height
    assert filled.min() == 0.0
    with pytest.raises(InputError):
        fill_unknown(np.full((4, 4), np.nan))


def test_configurations_from_below_are_refused():
    e = elevation(np.zeros((201, 201)))
    c = Configurations(np.array([[50.0, 50.0, 5.0]]), np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0, 0]]),
                       np.array([20.0]))
    with pytest.raises(InputError, match="from below"):
        finger_clearance(c, e, Gripper())
    with pytest.raises(InputError):
        finger_clearance(c, e, Gripper(), backend="cuda")


# --- planning ---------------------------------------------------------------------------------------


def test_lone_flat_torus_grips_across_the_tube():
    pose = torus_pose()
    p = plan(None, None, elevation(torus_grid(pose)), TORUS, strategy="ring2d", pose=pose)
    assert p and p.reason == ""
    assert np.isclose(p.best.clearance, 10.0)  # the mid-plane is 10 mm above the floor
    assert np.isclose(p.best.opening, 20.0)
    assert np.allclose(p.best.approach, [0, 0, -1])
    assert np.isclose(np.linalg.norm(p.best.position[:2] - CENTRE), 30.0)
    json.dumps(p.to_dict())


def test_obstacle_blocking_some_alpha_leaves_the_freest_alpha():
    pose = torus_pose()
    cx, cy = CENTRE
    # A 30 mm block beside the rim towards +x: alpha near 0 is blocked; a lower one towards +y.
    grid = add_block(torus_grid(pose), cx + 41.0, cx + 70.0, cy - 25.0, cy + 25.0, 30.0)
    grid = add_block(grid, cx - 20.0, cx + 20.0, cy + 41.0, cy + 70.0, 6.0)
    p = plan(None, None, elevation(grid), TORUS, strategy="ring2d", pose=pose)
    assert p
    alpha = p.scored.configurations.params["alpha"]
    clear = p.scored.clearance
    blocked = np.abs(np.angle(np.exp(1j * alpha))) < np.radians(20)
    assert np.all(clear[blocked] < 0)
    a_best = np.angle(np.exp(1j * p.best.params["alpha"]))
    assert abs(a_best) > np.radians(30) and abs(a_best - np.pi / 2) > np.radians(20)
    assert np.isclose(p.best.clearance, clear.max()) and p.best.clearance > 9.9
    assert np.isclose(clear[np.argmin(np.abs(alpha - np.pi / 2))], 4.0)  # over the 6 mm block


def test_fig19_simple_collides_ring2d_does_not():
    e, pose = fig19_scene()
    simple = plan(None, None, e, TORUS, strategy="simple", pose=pose)
    assert not simple and simple.best is None and "collide" in simple.reason
    assert len(simple.scored) == 1 and simple.scored.clearance[0] < 0
    # The simple strategy gripped at the highest rim, towards -x (alpha = 180°).
    assert abs(_deg(simple.scored.configurations.params["alpha"][0]) - 180) < 1e-6
    ring = plan(None, None, e, TORUS, strategy="ring2d", pose=pose)
    assert ring and ring.best.clearance > 0
    assert abs(_deg(ring.best.params["alpha"]) - 180) > 30


def test_fig23_ring2d_finds_nothing_ring3d_succeeds():
    e, pose = fig23_scene()
    ring2d = plan(None, None, e, TORUS, strategy="ring2d", pose=pose)
    assert not ring2d and np.all(ring2d.scored.clearance < 0)
    ring3d = plan(None, None, e, TORUS, strategy="ring3d", pose=pose)
    assert ring3d and ring3d.best.clearance > 0
    assert ring3d.best.params["beta"] > 0  # tilted to come from above the hole (Fig. 24)
    assert np.all(ring3d.scored.clearance[ring3d.scored.configurations.params["beta"] == 0] < 0)
    # What limits the tilt: the inner finger, going down through the hole, nears the floor.
    assert ring3d.best.clearance < 3.0


def test_exclude_target_opens_only_the_space_under_the_target():
    from binpick.grasp.placement import exclude_target

    pose = torus_pose(30.0)
    pose = RigidTransform(pose.rotation, pose.translation + np.array([0.0, 0.0, 15.0]))  # resting on something
    grid = add_block(torus_grid(pose), 0.0, 30.0, 0.0, 30.0, 50.0)
    out = exclude_target(grid, elevation(grid), TORUS, pose)
    changed = out != grid
    assert changed.sum() > 1000
    assert np.all(out <= grid)
    assert np.all(out[:31, :31] == 50.0)  # a neighbour stays an obstacle
    # The changed cells drop to the torus's underside, which is above the floor it floats over.
    assert np.all(out[changed] > 14.0)


def test_part_surfaces_of_a_placed_mesh_match_a_transformed_copy():
    """Rays cast in the mesh's own frame give the surfaces a world-frame copy of the mesh gives."""
    from binpick.grasp.placement import part_surfaces

    pose = RigidTransform(axis_angle([1.0, 0.4, 0.0], np.radians(35.0)), [4.0, -3.0, 22.0]).matrix()
    copy = TORUS.mesh.copy()
    copy.apply_transform(pose)
    origin, step, shape = np.array([-40.0, -40.0]), 1.0, (81, 81)
    placed = part_surfaces(TORUS.mesh, origin, step, shape, pose=pose)
    world = part_surfaces(copy, origin, step, shape)
    for a, b in zip(placed, world, strict=True):
        assert np.array_equal(np.isfinite(a), np.isfinite(b))
        assert np.isfinite(a).sum() > 1000
        assert np.allclose(a[np.isfinite(a)], b[np.isfinite(b)], atol=1e-6)


def test_flipped_attitude_gives_the_same_plan():
    e, pose = fig19_scene()
    flipped = RigidTransform(pose.rotation @ np.diag([1.0, -1.0, -1.0]), pose.translation)
    a = plan(None, None, e, TORUS, strategy="ring2d", pose=pose)
    b = plan(None, None, e, TORUS, strategy="ring2d", pose=flipped)
    assert np.isclose(a.best.clearance, b.best.clearance)
    assert np.allclose(a.best.position, b.best.position)


def test_a_grasp_wider_than_the_gripper_is_never_chosen():
    pose = torus_pose()
    e = elevation(torus_grid(pose))
    narrow = Gripper(max_opening=22.0)  # 20 mm tube + 2 x 2 mm margin does not fit
    p = plan(None, None, e, TORUS, narrow, strategy="ring3d", pose=pose)
    assert not p and len(p.scored) == 0 and "fits the gripper" in p.reason
    for g in (Gripper(), Gripper(max_opening=79.0), Gripper(max_opening=100.0, finger_width=8.0)):
        for s in ("ring2d", "ring3d", "antipodal"):
            q = plan(None, None, e, TORUS, g, strategy=s, pose=pose)
            assert np.all(q.scored.configurations.opening + 2 * g.clearance_margin <= g.max_opening + 1e-9)
            assert np.all(q.scored.configurations.opening >= g.min_opening)
            if q:
                assert q.best.opening + 2 * g.clearance_margin <= g.max_opening + 1e-9


def test_nan_elevation_is_never_free():
    pose = torus_pose()
    cx, cy = CENTRE
    grid = torus_grid(pose)
    # Unknown cells beside the rim towards +x, with a 25 mm block at the far edge of the hole in the data.
    grid = add_block(grid, cx + 55.0, cx + 60.0, cy - 30.0, cy + 30.0, 25.0)
    holey = grid.copy()
    x, y = np.meshgrid(np.arange(201.0), np.arange(201.0))
    holey[(x > cx + 40) & (x < cx + 55) & (np.abs(y - cy) < 30)] = np.nan
    free = plan(None, None, elevation(grid), TORUS, strategy="ring2d", pose=pose)
    p = plan(None, None, elevation(holey), TORUS, strategy="ring2d", pose=pose)
    alpha = np.angle(np.exp(1j * p.scored.configurations.params["alpha"]))
    near = np.abs(alpha) < np.radians(10)
    assert np.all(free.scored.clearance[near] > 0)  # the block is beyond the fingers' reach
    assert np.all(p.scored.clearance[near] < 0)  # but the unknown cells next to it are as tall
    # Nothing known but the target itself: every finger lands in the unknown.
    only_target = np.where(torus_grid(pose) > 0, torus_grid(pose), np.nan)
    q = plan(None, None, elevation(only_target), TORUS, strategy="ring3d", pose=pose)
    assert not q


def test_antipodal_on_a_lone_box():
    box = bp.objects.box((40.0, 30.0, 20.0))
    pose = RigidTransform(axis_angle([0, 0, 1.0], 0.3), [100.0, 100.0, 10.0])
    mesh = box.mesh.copy()
    mesh.apply_transform(pose.matrix())
    from binpick.bench.constructed_piles import render_heights

    e = elevation(render_heights([mesh], np.zeros(2), 1.0, (201, 201)))
    p = plan(None, None, e, box, strategy="antipodal", pose=pose)
    assert p and p.best.clearance > 0
    assert p.best.approach[2] < -0.5
    simple = plan(None, None, e, box, strategy="simple", pose=pose)
    assert simple and len(simple.scored) == 1


def test_locate_from_region_attitude_and_elevation():
    tilt = torus_pose(20.0, axis=(1.0, 0.0, 0.0))
    grid = torus_grid(tilt)
    cam = Camera.looking_at([100.0, 100.0, 600.0], [100.0, 100.0, 0.0], width=320, height=240, fov_x_deg=40)
    # Region: the torus's projection; centroid of its silhouette.
    pts = TORUS.mesh.vertices @ tilt.rotation.T + tilt.translation
    uv = cam.project(pts)
    mask = np.zeros((240, 320), dtype=bool)
    ys, xs = np.mgrid[0:201, 0:201]
    cells = np.column_stack([xs.ravel(), ys.ravel(), grid.ravel()])[grid.ravel() > 0]
    cuv = np.rint(cam.project(cells)).astype(int)
    mask[cuv[:, 1], cuv[:, 0]] = True
    region = bp.segment.regions.Region(1, mask, int(mask.sum()), 0, uv.mean(axis=0), np.array([0, 0, 319, 239]))
    att = bp.egi.attitude.Attitude(cam.pose.rotation @ tilt.rotation, 1.0)
    kept = bp.grasp.locate(region, att, elevation(grid), TORUS, cam, refine=False)
    assert np.allclose(kept.rotation, tilt.rotation, atol=1e-9)
    assert np.linalg.norm(kept.translation - tilt.translation) < 1.5
    # the fit to the elevation points may tilt the axis a little, and places the centre better
    located = bp.grasp.locate(region, att, elevation(grid), TORUS, cam)
    assert bp.geometry.rotation_angle(located.rotation.T @ tilt.rotation) < np.radians(1.0)
    assert np.linalg.norm(located.translation - tilt.translation) < 0.5
    p = plan(region, att, elevation(grid), TORUS, strategy="ring2d", camera=cam)
    assert p and np.linalg.norm(p.pose.translation - tilt.translation) < 1.5


def test_bad_input():
    pose = torus_pose()
    e = elevation(torus_grid(pose))
    with pytest.raises(InputError, match="strategy"):
        plan(None, None, e, TORUS, strategy="random", pose=pose)
    with pytest.raises(InputError, match="not a torus"):
        plan(None, None, e, bp.objects.box(), strategy="ring2d", pose=pose)
    with pytest.raises(InputError, match="pose"):
        plan(None, None, e, TORUS, strategy="ring2d")
    with pytest.raises(InputError, match="ElevationMap"):
        plan(None, None, np.zeros((10, 10)), TORUS, strategy="ring2d", pose=pose)
    with pytest.raises(InputError, match="Gripper"):
        plan(None, None, e, TORUS, {"max_opening": 50}, strategy="ring2d", pose=pose)
    with pytest.raises(InputError, match="no known height"):
        plan(None, None, elevation(np.full((201, 201), np.nan)), TORUS, strategy="ring2d", pose=pose)
    with pytest.raises(InputError, match="betas"):
        torus_configurations(30.0, 10.0, Gripper(), betas=[np.pi / 2])
    with pytest.raises(InputError):
        torus_configurations(10.0, 30.0, Gripper())
    failed = bp.egi.attitude.Attitude(np.full((3, 3), np.nan), 0.0, reason="no match")
    cam = Camera.looking_at([100.0, 100.0, 600.0], [100.0, 100.0, 0.0], width=32, height=24, fov_x_deg=40)
    region = bp.segment.regions.Region(1, np.ones((24, 32), bool), 768, 1, np.array([16.0, 12.0]),
                                       np.array([0, 0, 31, 23]))
    with pytest.raises(InputError, match="failed"):
        bp.grasp.locate(region, failed, e, TORUS, cam)


def test_palm_gaps_numba_matches_numpy():
    from binpick.grasp.clearance import palm_gaps_numba, palm_gaps_numpy

    rng = np.random.default_rng(4)
    m = 23
    position = rng.uniform([-80, -60, 10], [80, 60, 40], (m, 3))
    frames = [np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(m)]
    closing, width, back = (np.array([f[:, k] for f in frames]) for k in range(3))
    u = np.linspace(-1, 1, 9)[None, :] * rng.uniform(40, 60, (m, 1))
    v, t = np.linspace(-12, 12, 3), np.linspace(40, 160, 16)
    heights = rng.uniform(0, 50, (61, 81))
    args = (position, closing, width, back, u, v, t, heights, np.array([-100.0, -75.0]), 2.5)
    got, want = palm_gaps_numba(*args), palm_gaps_numpy(*args)
    np.testing.assert_array_equal(got, want)
    assert (got < 0).any() and (got > 0).any()

"""The planner's checks against what the elevation map measured, and re-planning after a failed pick."""

from __future__ import annotations

import numpy as np

import binpick as bp
from _synthetic_piles import elevation, torus_grid, torus_pose
from binpick.grasp import Grasp, plan
from binpick.grasp.exclusion import near_grasps

TORUS = bp.objects.torus()


def test_a_planner_given_a_failed_configuration_does_not_return_it_or_its_neighbours():
    pose = torus_pose(20.0)
    e = elevation(torus_grid(pose))
    first = plan(None, None, e, TORUS, strategy="ring3d", pose=pose)
    assert first
    again = plan(None, None, e, TORUS, strategy="ring3d", pose=pose, exclude=[first.best])
    assert again
    g, h = first.best, again.best
    near = np.linalg.norm(h.position - g.position) <= 6.0
    same_line = abs(h.closing @ g.closing) >= np.cos(np.radians(25.0)) and h.approach @ g.approach >= np.cos(
        np.radians(25.0)
    )
    assert not (near and same_line)
    # none of the configurations it scored is the failed one or a neighbour of it
    assert not near_grasps(again.scored.configurations, [g]).any()
    assert len(again.scored) < len(first.scored)
    # the exclusion survives a round trip through the grasp's dict (as a clearing run records it)
    back = plan(None, None, e, TORUS, strategy="ring3d", pose=pose, exclude=[Grasp.from_dict(g.to_dict())])
    assert np.allclose(back.best.position, h.position) and np.allclose(back.best.closing, h.closing)


def test_every_failed_grasp_stays_excluded_until_none_is_left():
    pose = torus_pose()
    e = elevation(torus_grid(pose))
    failed: list[Grasp] = []
    seen = set()
    for _ in range(72):
        p = plan(None, None, e, TORUS, strategy="ring2d", pose=pose, exclude=failed)
        if not p:
            break
        key = (round(float(p.best.params["alpha"]), 6), round(float(p.best.params["beta"]), 6))
        assert key not in seen  # never the same grasp twice on an unchanged pile
        seen.add(key)
        failed.append(p.best)
    assert not p and "grasps that failed" in p.reason
    assert 12 <= len(failed) <= 24  # of 72: each miss takes its neighbours out with it


def test_the_closing_support_check_refuses_a_grasp_whose_closing_line_misses_the_part():
    from binpick.grasp import Configurations
    from binpick.grasp.support import closing_support

    pose = torus_pose()  # flat, centre (100, 100), tube centre line 30 mm out at z = 10
    e = elevation(torus_grid(pose))
    on_tube = [130.0, 100.0, 10.0]
    # the same class 2 grasp across the tube, then moved 9 mm outwards (the line leaves the tube on one
    # side), then 12 mm up
    c = Configurations(np.array([on_tube, [139.0, 100.0, 10.0], [130.0, 100.0, 22.0]]),
                       np.tile([0.0, 0.0, -1.0], (3, 1)), np.tile([1.0, 0.0, 0.0], (3, 1)), np.full(3, 20.0))
    s = closing_support(c, e)
    assert s[0] == 1.0
    assert s[1] <= 0.25  # outside the tube the map shows the floor, far below the line
    assert s[2] == 0.0  # 12 mm up the line runs over the tube's top (z = 20): nothing to close on
    # the planner, given a pose 12 mm off the part, returns no grasp whose line misses what was measured
    wrong = bp.geometry.RigidTransform(pose.rotation, pose.translation + np.array([12.0, 0.0, 0.0]))
    p = plan(None, None, e, TORUS, strategy="ring2d", pose=wrong, exclude_own=False)
    sup = p.scored.support
    assert sup is not None and (sup < 0.5).any() and (sup == 1.0).any()
    if p:
        assert closing_support(p.scored.configurations.subset([_index_of(p)]), e)[0] >= 0.5
    # the simple strategy's one configuration (the highest point of the placed model) here misses the part
    simple_pose = bp.geometry.RigidTransform(pose.rotation, pose.translation + np.array([0.0, 0.0, 12.0]))
    q = plan(None, None, e, TORUS, strategy="simple", pose=simple_pose, exclude_own=False)
    assert not q and "leaves the measured surface" in q.reason
    assert plan(None, None, e, TORUS, strategy="simple", pose=simple_pose, exclude_own=False, min_support=0.0)


def _index_of(p) -> int:
    c = p.scored.configurations
    return int(np.argmin(np.linalg.norm(c.position - p.best.position, axis=1)
                         + np.linalg.norm(c.closing - p.best.closing, axis=1)))


def test_a_region_holding_two_parts_side_by_side_places_the_part_on_one_of_them():
    from _synthetic_piles import SIZE
    from binpick.bench.constructed_piles import render_heights
    from binpick.geometry import Camera

    # two flat doughnuts touching on the floor, seen as one region: its centroid lies between them
    a, b = torus_pose(xy=np.array([70.0, 100.0])), torus_pose(xy=np.array([130.0, 100.0]))
    meshes = []
    for pose in (a, b):
        m = TORUS.mesh.copy()
        m.apply_transform(pose.matrix())
        meshes.append(m)
    grid = render_heights(meshes, np.zeros(2), 1.0, (SIZE, SIZE))
    cam = Camera.looking_at([100.0, 100.0, 600.0], [100.0, 100.0, 0.0], width=320, height=240, fov_x_deg=40)
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    cells = np.column_stack([xs.ravel(), ys.ravel(), grid.ravel()])[grid.ravel() > 0]
    cuv = np.rint(cam.project(cells)).astype(int)
    mask = np.zeros((240, 320), dtype=bool)
    mask[cuv[:, 1], cuv[:, 0]] = True
    region = bp.segment.regions.Region(1, mask, int(mask.sum()), -1, cam.project(cells).mean(axis=0),
                                       np.array([0, 0, 319, 239]))
    att = bp.egi.attitude.Attitude(cam.pose.rotation @ a.rotation, 1.0)
    e = elevation(grid)
    between = bp.grasp.locate(region, att, e, TORUS, cam, refine=False, search=False)
    assert min(np.linalg.norm(between.translation - p.translation) for p in (a, b)) > 20.0
    placed = bp.grasp.locate(region, att, e, TORUS, cam)
    assert min(np.linalg.norm(placed.translation - p.translation) for p in (a, b)) < 2.0
    # and the grasp planned there closes across a tube that is there
    p = plan(region, att, e, TORUS, strategy="ring3d", camera=cam)
    assert p and p.scored.support[_index_of(p)] >= 0.5


def test_a_part_placed_into_the_floor_is_refused():
    pose = torus_pose()
    e = elevation(torus_grid(pose))
    sunk = bp.geometry.RigidTransform(pose.rotation, pose.translation - np.array([0.0, 0.0, 12.0]))
    p = plan(None, None, e, TORUS, strategy="ring2d", pose=sunk)
    assert not p and "below the bin floor" in p.reason
    assert plan(None, None, e, TORUS, strategy="ring2d", pose=pose)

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

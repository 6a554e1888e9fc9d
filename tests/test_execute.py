"""Executing grasps in MuJoCo: hand-placed grasps on tori at known poses (issue 9, item 1)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import binpick as bp
from binpick.errors import InputError
from binpick.geometry import RigidTransform
from binpick.grasp.plan import Grasp
from binpick.sim import Bin, Pile
from binpick.sim.pick import PHASES

DOWN = np.array([0.0, 0.0, -1.0])
RADIAL = np.array([1.0, 0.0, 0.0])
R_MAJOR, R_MINOR = 30.0, 10.0  # the default torus


def flat_tori(*xy: tuple[float, float]) -> Pile:
    """Default tori lying flat on the bin floor (axis up, tube centre at z = r) at the given centres, mm."""
    return Pile.placed(bp.objects.torus(), [RigidTransform(np.eye(3), [x, y, R_MINOR]) for x, y in xy])


def rim_grasp(x: float, *, opening: float = 2 * R_MINOR, approach: np.ndarray = DOWN,
              closing: np.ndarray = RADIAL) -> Grasp:
    """A grasp at world (x, 0, r), straight down, closing along x; class 2 across the tube at x = R."""
    return Grasp(np.array([x, 0.0, R_MINOR]), approach, closing, opening, R_MINOR, "hand", {"grasp_class": 2.0})


@pytest.fixture(scope="module")
def lone_pick() -> bp.sim.PickOutcome:
    return bp.sim.execute(flat_tori((0.0, 0.0)), rim_grasp(R_MAJOR), target_id=1)


def test_good_rim_grasp_lifts_a_lone_torus(lone_pick):
    o = lone_pick
    assert o.lifted and bool(o) and o.reason == ""
    assert not o.collided_before_close and o.others_lifted == ()
    assert 90.0 < o.lift_height_mm < 105.0  # the hand lifts 100 mm
    np.testing.assert_allclose(o.final_pose.translation, [0.0, 0.0, R_MINOR + o.lift_height_mm], atol=2.0)
    # closed on the 20 mm tube (the capsule ring is up to 0.3 mm fatter at its joints), not through it
    assert 2 * R_MINOR - 1.5 < o.gap_mm < 2 * R_MINOR + 1.5
    # the fingers first touched the part while closing, and still held it after the 1 s hold
    first = [c for c in o.contacts if c.target]
    assert first and first[0].phase == "close"
    assert {c.hand for c in o.contacts if c.phase == "hold" and c.target} == {"finger_left", "finger_right"}
    assert [s.phase for s in o.snapshots] == list(PHASES)
    json.dumps(o.to_dict())


def test_scene_and_pile_give_the_same_pick(lone_pick):
    pile = flat_tori((0.0, 0.0))
    scene = bp.io.Scene(
        parts=[{"id": 1, "model": pile.models[0].spec(), "pose": pile.parts[0].pose.to_dict()}],
        meta={"bin": pile.bin.to_dict()},
    )
    # a pipeline result's grasp is Grasp.to_dict(); the target is the part nearest the grasp
    o = bp.sim.execute(scene, rim_grasp(R_MAJOR).to_dict())
    assert o.target_id == 1 and o.lifted
    np.testing.assert_array_equal(o.final_pose.matrix(), lone_pick.final_pose.matrix())


def test_fingers_through_a_neighbour_is_a_collision():
    # 2 mm apart: the neighbour's near tube spans x = 42..62, where the outer finger (x = 42..48) comes down
    pile = flat_tori((0.0, 0.0), (82.0, 0.0))
    o = bp.sim.execute(pile, rim_grasp(R_MAJOR), target_id=1)
    np.testing.assert_allclose(o.snapshots[0].parts[2].translation, [82.0, 0.0, R_MINOR], atol=0.5)  # at rest
    assert o.collided_before_close
    hit = [c for c in o.contacts if c.phase == "approach" and not c.target]
    assert hit and hit[0].part_id == 2 and hit[0].other == "part 2"
    assert o.stopped_short_mm > 0  # the hand stopped on the neighbour, above its planned depth


def test_grasp_clear_of_the_neighbour_is_no_collision():
    pile = flat_tori((0.0, 0.0), (82.0, 0.0))
    o = bp.sim.execute(pile, rim_grasp(-R_MAJOR), target_id=1)  # the far side of the target
    assert not o.collided_before_close and o.lifted


def test_closing_on_empty_space_beside_the_torus_fails():
    # with the default 4 mm margin the fingers come down at x = 44..50 and 70..76: outside the torus
    # (outer radius 40), nothing between them
    assert bp.grasp.Gripper().clearance_margin == 4.0
    o = bp.sim.execute(flat_tori((0.0, 0.0)), rim_grasp(64.0), target_id=1)
    assert not o.lifted and not bool(o)
    assert "closed on nothing" in o.reason
    assert abs(o.lift_height_mm) < 1.0
    assert not any(c.target for c in o.contacts)


def test_same_seed_same_outcome():
    pile = flat_tori((0.0, 0.0))
    a = bp.sim.execute(pile, rim_grasp(R_MAJOR), target_id=1, position_noise=1.0, seed=3)
    b = bp.sim.execute(pile, rim_grasp(R_MAJOR), target_id=1, position_noise=1.0, seed=3)
    c = bp.sim.execute(pile, rim_grasp(R_MAJOR), target_id=1, position_noise=1.0, seed=4)
    assert a.to_dict() == b.to_dict()
    np.testing.assert_array_equal(a.final_pose.matrix(), b.final_pose.matrix())
    assert not np.array_equal(a.final_pose.matrix(), c.final_pose.matrix())  # the seed moves the hand


def test_planned_grasp_on_a_lone_torus_lifts_it():
    from _synthetic_piles import elevation, torus_grid, torus_pose

    pose = torus_pose(0.0)  # flat at (100, 100) on the floor; the map spans 0..200 mm
    plan = bp.grasp.plan(None, None, elevation(torus_grid(pose)), bp.objects.torus(), pose=pose, strategy="ring3d")
    pile = Pile.placed(bp.objects.torus(), [pose], bin=Bin((500.0, 500.0, 150.0)))
    o = bp.sim.execute(pile, plan)
    assert o.lifted and not o.collided_before_close


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"approach": np.array([0.0, 0.0, -2.0])}, "unit vector"),
        ({"closing": np.array([np.nan, 0.0, 0.0])}, "finite"),
        ({"closing": np.array([0.6, 0.0, -0.8])}, "perpendicular"),
        ({"opening": -1.0}, "opening"),
    ],
)
def test_bad_grasp_is_refused(change, match):
    g = rim_grasp(R_MAJOR)
    bad = Grasp(**{**g.__dict__, **change})
    with pytest.raises(InputError, match=match):
        bp.sim.execute(flat_tori((0.0, 0.0)), bad)


def test_bad_target_and_options_are_refused():
    pile = flat_tori((0.0, 0.0))
    with pytest.raises(InputError, match="target id 5 does not exist"):
        bp.sim.execute(pile, rim_grasp(R_MAJOR), target_id=5)
    with pytest.raises(InputError, match="lift must be positive"):
        bp.sim.execute(pile, rim_grasp(R_MAJOR), lift=0.0)
    with pytest.raises(InputError, match="position_mm"):
        bp.sim.execute(pile, {"approach": [0.0, 0.0, -1.0]})
    with pytest.raises(InputError, match="Scene or a Pile"):
        bp.sim.execute("bin.json", rim_grasp(R_MAJOR))
    empty = bp.grasp.GraspPlan(None, None, "all 72 configurations collide")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="all 72 configurations collide"):
        bp.sim.execute(pile, empty)


def test_remove_part_and_pile_from_scene():
    pile = flat_tori((0.0, 0.0), (90.0, 0.0), (-90.0, 0.0))
    left = bp.sim.remove_part(pile, 2)
    assert [p.pose.translation[0] for p in left.parts] == [0.0, -90.0]
    with pytest.raises(InputError, match="does not exist"):
        bp.sim.remove_part(pile, 4)
    scene = bp.io.Scene(
        parts=[{"id": k + 1, "model": pile.models[0].spec(), "pose": q.pose.to_dict()}
               for k, q in enumerate(pile.parts)],
        meta={"bin": pile.bin.to_dict()},
    )
    back = bp.sim.pile_from_scene(scene)
    for a, b in zip(back.parts, pile.parts, strict=True):
        np.testing.assert_array_equal(a.pose.matrix(), b.pose.matrix())
    scene.parts = scene.parts[1:]  # ids 2 and 3 left: a scene's ids are its own
    assert [p.pose.translation[0] for p in bp.sim.remove_part(scene, 3).parts] == [90.0]
    with pytest.raises(InputError, match="does not exist"):
        bp.sim.remove_part(scene, 1)


def test_remove_part_after_a_pick_keeps_where_the_others_ended():
    pile = flat_tori((0.0, 0.0), (-90.0, 0.0))
    o = bp.sim.execute(pile, rim_grasp(R_MAJOR), target_id=1)
    assert o.lifted
    left = bp.sim.remove_part(pile, 1, outcome=o)
    assert len(left.parts) == 1
    np.testing.assert_array_equal(left.parts[0].pose.matrix(), o.part_poses[2].matrix())


def test_pick_strip_writes_a_png(tmp_path, lone_pick):
    from binpick.report.pick_strip import pick_strip

    drawn = pick_strip(lone_pick, tmp_path / "drawn.png")  # no frames: drawn from the snapshots
    assert drawn.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    o = bp.sim.execute(flat_tori((0.0, 0.0)), rim_grasp(R_MAJOR), target_id=1, render=True, frame_size=(160, 120))
    if o.frames is None:
        pytest.skip("MuJoCo's offscreen renderer is not available on this machine")
    assert [p for p, _ in o.frames] == [s.phase for s in o.snapshots]
    assert all(f.shape == (120, 160, 3) and f.dtype == np.uint8 for _, f in o.frames)
    assert not np.array_equal(o.frames[0][1], o.frames[-1][1])  # the hand and the part moved
    rendered = pick_strip(o, tmp_path / "rendered.png")
    assert rendered.stat().st_size > 1000
    # rendering changes nothing in the physics
    np.testing.assert_array_equal(o.final_pose.matrix(), lone_pick.final_pose.matrix())

"""Pose formats and vendors' conventions: round trips through the matrix and hand-worked cases."""

import numpy as np
import pytest

from binpick.errors import InputError
from binpick.geometry import RigidTransform, random_rotation
from binpick.geometry.poses import (
    POSE_FORMATS,
    VENDORS,
    all_formats,
    format_pose,
    from_vendor,
    parse_pose,
    pose_matrix,
    to_vendor,
)

S = np.sqrt(0.5)
RZ90 = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
RX90 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
RX180 = np.diag([1.0, -1, -1])  # a tool pointing straight down: its z is the world's -z
# Rz(90) Rx(90) maps x -> y, y -> z, z -> x: 120 degrees about (1, 1, 1) / sqrt(3)
RZX = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
P = np.array([400.0, -200.0, 300.0])


def _random_poses(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [pose_matrix(random_rotation(rng), rng.uniform(-900, 900, 3)) for _ in range(n)]


@pytest.mark.parametrize("fmt", POSE_FORMATS)
def test_every_format_round_trips_through_the_matrix(fmt):
    for m in _random_poses(25):
        d = format_pose(m, fmt)
        np.testing.assert_allclose(parse_pose(d, fmt), m, atol=1e-9)
        np.testing.assert_allclose(parse_pose(d), m, atol=1e-9)  # the format read from the keys


@pytest.mark.parametrize("vendor", VENDORS)
def test_every_vendor_round_trips_through_the_matrix(vendor):
    for m in _random_poses(25, seed=1):
        np.testing.assert_allclose(from_vendor(to_vendor(m, vendor), vendor), m, atol=1e-9)


def test_rigid_transform_is_a_pose():
    t = RigidTransform(RZ90, P)
    np.testing.assert_allclose(parse_pose(format_pose(t, "rotvec")), t.matrix(), atol=1e-12)


# (rotation, quaternion xyzw, rotvec, euler zyx in degrees, fanuc W P R degrees), worked by hand
HAND_WORKED = [
    (RZ90, [0, 0, S, S], [0, 0, np.pi / 2], [90, 0, 0], [0, 0, 90]),
    (RX90, [S, 0, 0, S], [np.pi / 2, 0, 0], [0, 0, 90], [90, 0, 0]),
    (RX180, [1, 0, 0, 0], [np.pi, 0, 0], [0, 0, 180], [180, 0, 0]),
    (RZX, [0.5, 0.5, 0.5, 0.5], [2 * np.pi / 3 / np.sqrt(3)] * 3, [90, 0, 90], [90, 0, 90]),
]


@pytest.mark.parametrize(("r", "q", "rv", "zyx", "wpr"), HAND_WORKED)
def test_hand_worked_rotations(r, q, rv, zyx, wpr):
    m = pose_matrix(r, P)
    d = all_formats(m)
    np.testing.assert_allclose(d["matrix"], m, atol=1e-12)
    np.testing.assert_allclose(d["position"], P)
    np.testing.assert_allclose(d["quaternion_xyzw"], q, atol=1e-12)
    np.testing.assert_allclose(d["rotvec"], rv, atol=1e-12)
    np.testing.assert_allclose(_wrap(np.degrees(d["euler_zyx"]) - zyx), 0, atol=1e-9)
    ur = to_vendor(m, "ur")["p"]
    np.testing.assert_allclose(ur, [0.4, -0.2, 0.3, *rv], atol=1e-12)  # UR: metres and a rotation vector
    abb = to_vendor(m, "abb")
    np.testing.assert_allclose(abb["trans"], P)
    np.testing.assert_allclose(abb["rot"], [q[3], q[0], q[1], q[2]], atol=1e-12)  # ABB: w first
    kuka = to_vendor(m, "kuka")
    np.testing.assert_allclose([kuka[k] for k in "XYZ"], P)
    np.testing.assert_allclose(_wrap(np.subtract([kuka[k] for k in "ABC"], zyx)), 0, atol=1e-9)
    fanuc = to_vendor(m, "fanuc")
    np.testing.assert_allclose(_wrap(np.subtract([fanuc[k] for k in "WPR"], wpr)), 0, atol=1e-9)


def _wrap(deg: np.ndarray) -> np.ndarray:
    """Angles in degrees wrapped to [-180, 180): 180 and -180 are one angle."""
    return (np.asarray(deg) + 180.0) % 360.0 - 180.0


def test_kuka_and_fanuc_angles_compose_as_documented():
    # KUKA A, B, C: about z, then the new y, then the newest x; FANUC W, P, R: about the fixed x, y, z
    a, b, c = 30.0, -20.0, 10.0
    rz = np.array(
        [
            [np.cos(np.radians(a)), -np.sin(np.radians(a)), 0],
            [np.sin(np.radians(a)), np.cos(np.radians(a)), 0],
            [0, 0, 1],
        ]
    )
    ry = np.array(
        [
            [np.cos(np.radians(b)), 0, np.sin(np.radians(b))],
            [0, 1, 0],
            [-np.sin(np.radians(b)), 0, np.cos(np.radians(b))],
        ]
    )
    rx = np.array(
        [
            [1, 0, 0],
            [0, np.cos(np.radians(c)), -np.sin(np.radians(c))],
            [0, np.sin(np.radians(c)), np.cos(np.radians(c))],
        ]
    )
    m = pose_matrix(rz @ ry @ rx, P)
    kuka = to_vendor(m, "kuka")
    np.testing.assert_allclose([kuka["A"], kuka["B"], kuka["C"]], [a, b, c], atol=1e-9)
    fanuc = to_vendor(m, "fanuc")
    np.testing.assert_allclose([fanuc["W"], fanuc["P"], fanuc["R"]], [c, b, a], atol=1e-9)


def test_bad_poses_are_refused():
    with pytest.raises(InputError, match="4x4"):
        format_pose(np.eye(3))
    with pytest.raises(InputError, match="rotation"):
        format_pose(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(InputError, match="pose format"):
        format_pose(np.eye(4), "yaw")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="vendor"):
        to_vendor(np.eye(4), "staubli")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="'position'"):
        parse_pose({"rotvec": [0, 0, 0]})
    with pytest.raises(InputError, match="zero"):
        parse_pose({"position": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 0]})
    with pytest.raises(InputError, match="'C'"):
        from_vendor({"X": 0, "Y": 0, "Z": 0, "A": 0, "B": 0}, "kuka")


def test_tool_frame_of_a_downward_grasp():
    from binpick.geometry.tool_frame import approach_offset, flange_pose, tool_pose

    t = tool_pose([10.0, 20.0, 30.0], [0, 0, -1], [1.0, 0.0, 0.2])  # closing tilted: made perpendicular
    np.testing.assert_allclose(t[:3, 2], [0, 0, -1])
    np.testing.assert_allclose(t[:3, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(t[:3, 0], [0, 1, 0], atol=1e-12)  # x = y cross z
    np.testing.assert_allclose(t[:3, :3], RZ90 @ RX180, atol=1e-12)  # hand-worked: Rz(90) Rx(180)
    np.testing.assert_allclose(approach_offset(t, 100.0)[:3, 3], [10, 20, 130])  # backed off, upwards
    np.testing.assert_allclose(flange_pose(t, 150.0)[:3, 3], [10, 20, 180])
    with pytest.raises(InputError, match="parallel"):
        tool_pose([0, 0, 0], [0, 0, -1], [0, 0, 1])


def test_robot_targets_in_the_base_frame():
    from binpick.pipeline.config import RobotConfig
    from binpick.pipeline.robot import robot_targets

    grasp = {"position_mm": [10.0, 20.0, 30.0], "approach": [0.0, 0.0, -1.0], "closing": [1.0, 0.0, 0.0]}
    world_from_base = pose_matrix(RZ90, [-650.0, 0.0, -200.0])  # base off the bin, turned 90 degrees
    cfg = RobotConfig(frame="base", pose_format="quaternion", tcp_offset_mm=150.0, pre_grasp_mm=100.0)
    r = robot_targets(grasp, world_from_base=world_from_base, config=cfg)
    # the TCP in the base frame: world (10, 20, 30) is base Rz(-90) ((10, 20, 30) - (-650, 0, -200))
    np.testing.assert_allclose(r["pose_base"]["position"], [20.0, -660.0, 230.0], atol=1e-9)
    np.testing.assert_allclose(r["pre_grasp"]["position"], [20.0, -660.0, 330.0], atol=1e-9)
    np.testing.assert_allclose(r["flange_base"]["position"], [20.0, -660.0, 380.0], atol=1e-9)
    assert r["pose"]["frame"] == "base" and "quaternion_xyzw" in r["pose"]
    base = np.asarray(r["pose_base"]["matrix"])
    np.testing.assert_allclose(world_from_base @ base, np.asarray(r["pose_world"]["matrix"]), atol=1e-9)
    alone = robot_targets(grasp, config=cfg)  # no hand-eye calibration: the base frame is the world's
    assert alone["base_frame"] == "world" and alone["pose"]["frame"] == "world"


def test_a_grasp_as_a_miscalibrated_robot_executes_it():
    from binpick.pipeline.robot import as_executed

    grasp = {"position_mm": [10.0, 20.0, 30.0], "approach": [0.0, 0.0, -1.0], "closing": [1.0, 0.0, 0.0]}
    true = pose_matrix(RZ90, [-650.0, 0.0, -200.0])
    assert as_executed(grasp, true, true)["position_mm"] == pytest.approx(grasp["position_mm"])
    off = true.copy()
    off[:3, 3] += [1.0, 0.0, 0.0]  # calibration puts the base 1 mm too far along world x
    moved = as_executed(grasp, off, true)
    np.testing.assert_allclose(moved["position_mm"], [9.0, 20.0, 30.0], atol=1e-9)
    np.testing.assert_allclose(moved["approach"], grasp["approach"], atol=1e-12)

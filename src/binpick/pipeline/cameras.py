"""Camera and robot calibration of a bundle from its board sets (:mod:`binpick.sim.boards` lists the
image roles), written to ``<bundle>/calibration.json``, which ``binpick run`` prefers over the cameras
in ``scene.json``.

When the photometric camera also saw the stereo views (``calibration/board/stereo/<k>/photometric``), its
pose relative to the left camera is calibrated from them and the three cameras' world poses are fitted
to the floor board together; otherwise the photometric camera's world pose comes from its floor view
alone, whose tilt and sideways shift one view of a flat board 1 m away fixes poorly.

``calibration.json``::

    {"schema": "binpick.calibration/1", "units": "mm",
     "board": {...},
     "cameras": {name: {width, height, fx, fy, cx, cy, distortion, pose, "rms_px", "views",
                        "world_rms_px"}},
     "stereo": {"right_from_left": 4x4, "baseline_mm", "rms_px", "views"},
     "photometric_from_left": {"matrix": 4x4, "rms_px", "views"},
     "robot": {"world_from_base": 4x4, "flange_from_board": 4x4, "camera", "method", "views",
               "position_residual_mm", "rotation_residual_deg", "rms_px"}}
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from pathlib import Path

import numpy as np

from binpick.calib import (
    CameraCalibration,
    ChArUcoBoard,
    Detection,
    board_pose,
    calibrate_intrinsics,
    calibrate_pair,
    camera_world_pose,
    detect_board,
    mean_of_frames,
    rig_world_pose,
    solve_hand_eye,
)
from binpick.calib.intrinsics import MIN_CORNERS, MIN_VIEWS, usable_views
from binpick.errors import BundleError, CalibrationError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform, rotation_angle
from binpick.io.atomic import write_json_atomic
from binpick.io.scene import Scene

__all__ = [
    "CALIBRATION_FILE",
    "CALIBRATION_SCHEMA",
    "apply_calibration",
    "calibrate_cameras",
    "calibrate_hand_eye",
    "calibrated_scene",
    "calibration_errors",
    "calibration_path",
    "load_calibration",
    "write_calibration",
]

CALIBRATION_FILE = "calibration.json"
CALIBRATION_SCHEMA = "binpick.calibration/1"
CAMERAS = ("photometric", "stereo/left", "stereo/right")


def calibration_path(bundle: str | os.PathLike) -> Path:
    return Path(bundle) / CALIBRATION_FILE


def _board(scene: Scene, key: str) -> ChArUcoBoard:
    d = scene.calibration.get(key, {}).get("board")
    if d is None:
        what = "camera calibration" if key == "cameras" else "hand-eye"
        msg = (
            f"the bundle has no {what} board set (scene.json calibration.{key}.board); "
            "render one with 'binpick sim --boards' or describe your board's images there (docs/calibration.md)"
        )
        raise BundleError(msg)
    return ChArUcoBoard.from_dict(d)


def _roles(scene: Scene, pattern: str) -> dict[int, str]:
    """Image roles matching ``pattern`` (its one group the view index), by index, in order."""
    rx = re.compile(pattern)
    return dict(sorted((int(m.group(1)), r) for r in scene.images if (m := rx.fullmatch(r))))


def _detect(scene: Scene, roles: dict[int, str], board: ChArUcoBoard) -> dict[int, Detection]:
    return {k: detect_board(scene.images[role], board) for k, role in roles.items()}


def _floor_view(scene: Scene, camera: str, board: ChArUcoBoard) -> tuple[Detection, str]:
    """The floor board's corners seen by ``camera``: one image ``calibration/board/floor/<camera>``, or
    the mean of the frames ``calibration/board/floor/<camera>/<k>``; and the role(s) for messages."""
    role = f"calibration/board/floor/{camera}"
    frames = [role] if role in scene.images else list(_roles(scene, re.escape(role) + r"/(\d+)").values())
    if not frames:
        msg = f"the bundle has no {role!r} image (or {role}/<k> frames): the board on the bin floor seen by {camera}"
        raise BundleError(msg)
    dets = []
    for r in frames:
        d = detect_board(scene.images[r], board)
        if len(d) < MIN_CORNERS:
            msg = (
                f"the board is not detected in {r} ({len(d)} corners, {MIN_CORNERS} needed); "
                "check that the whole board is in view, lit and in focus"
            )
            raise CalibrationError(msg)
        dets.append(d)
    return mean_of_frames(dets), role if len(frames) == 1 else f"{role}/0..{len(frames) - 1}"


def calibrate_cameras(scene: Scene) -> dict:
    """Each camera's intrinsics and distortion, the stereo pair's extrinsics, and each camera's world pose.

    Returns
    -------
    dict
        The ``board``, ``cameras`` and ``stereo`` parts of ``calibration.json`` (module docstring).

    Raises
    ------
    BundleError
        No board set in the bundle.
    CalibrationError
        Too few usable views, or the floor board not detected (naming the image).
    """
    board = _board(scene, "cameras")
    floor = scene.calibration["cameras"].get("floor", {})
    if "board_to_world" not in floor:
        msg = "scene.json calibration.cameras.floor.board_to_world is missing: the floor board's world pose"
        raise BundleError(msg)
    world_from_board = np.asarray(floor["board_to_world"], dtype=np.float64)
    sets = {
        "photometric": _roles(scene, r"calibration/board/photometric/(\d+)"),
        "stereo/left": _roles(scene, r"calibration/board/stereo/(\d+)/left"),
        "stereo/right": _roles(scene, r"calibration/board/stereo/(\d+)/right"),
    }
    # the stereo views the photometric camera saw too: they tie it to the pair
    joint = _roles(scene, r"calibration/board/stereo/(\d+)/photometric")
    dets = {cam: _detect(scene, roles, board) for cam, roles in sets.items()}
    joint_dets = _detect(scene, joint, board)
    cals, cams, floors = {}, {}, {}
    for name in CAMERAS:
        if not sets[name]:
            continue
        # not with the stereo views the photometric camera shares: posed for the pair, they are oblique to it
        # and pull its focal length alone (0.03 % to 0.06 % on one simulated cell); with the left camera's
        # views of the same poses they fix it (_photometric_from_left)
        cal = calibrate_intrinsics({sets[name][k]: d for k, d in dets[name].items()})
        det, role = _floor_view(scene, name, board)
        world_to_cam, wrms = camera_world_pose(det, cal.K, cal.distortion, world_from_board, view=role)
        w, h = cal.image_size
        cam = Camera(
            w,
            h,
            float(cal.K[0, 0]),
            float(cal.K[1, 1]),
            float(cal.K[0, 2]),
            float(cal.K[1, 2]),
            RigidTransform.from_matrix(world_to_cam),
            cal.distortion,
        )
        cals[name] = cal
        floors[name] = det
        cams[name] = {**cam.to_dict(), "rms_px": cal.rms_px, "views": len(cal.views), "world_rms_px": wrms}
    if not cams:
        msg = "the bundle's board set has no calibration/board/<camera>/<k> images"
        raise BundleError(msg)
    out: dict = {"schema": CALIBRATION_SCHEMA, "units": "mm", "board": board.to_dict(), "cameras": cams}
    if "stereo/left" in cals and "stereo/right" in cals:
        roles_l, roles_r = sets["stereo/left"], sets["stereo/right"]
        left = {
            f"stereo/{k}": cals["stereo/left"].inliers[r]
            for k, r in roles_l.items()
            if r in cals["stereo/left"].inliers
        }
        right = {
            f"stereo/{k}": cals["stereo/right"].inliers[r]
            for k, r in roles_r.items()
            if r in cals["stereo/right"].inliers
        }
        st = calibrate_pair(left, right, cals["stereo/left"], cals["stereo/right"])
        out["stereo"] = {
            "right_from_left": st.right_from_left.tolist(),
            "baseline_mm": st.baseline_mm,
            "rms_px": st.rms_px,
            "views": len(st.views),
        }
        # the intrinsics the pair refined, and the pair's world poses fitted together with its extrinsics
        # held: two directions fix the tilt
        pair = ("stereo/left", "stereo/right")
        refined = {"stereo/left": (st.left_K, st.left_distortion), "stereo/right": (st.right_K, st.right_distortion)}
        relative = {"stereo/left": np.eye(4), "stereo/right": st.right_from_left}
        shared = {f"stereo/{k}": d for k, d in joint_dets.items() if k in roles_l}
        tied = _photometric_from_left(cals, left, shared)
        if tied is not None:
            out["photometric_from_left"], refined["photometric"] = tied
            relative["photometric"] = np.asarray(tied[0]["matrix"])
            pair = (*pair, "photometric")
        poses, rms = rig_world_pose({n: floors[n] for n in pair}, refined, relative, world_from_board)
        for n in pair:
            k, dist = refined[n]
            cams[n].update(fx=float(k[0, 0]), fy=float(k[1, 1]), cx=float(k[0, 2]), cy=float(k[1, 2]))
            cams[n]["distortion"] = dist.tolist()
            cams[n]["pose"] = RigidTransform.from_matrix(poses[n]).to_dict()
            cams[n]["world_rms_px"] = rms
    return out


def _photometric_from_left(
    cals: dict[str, CameraCalibration], left: dict[str, Detection], photo: dict[str, Detection]
) -> tuple[dict, tuple[np.ndarray, np.ndarray]] | None:
    """The photometric camera's pose relative to the left stereo camera and its intrinsics refined with
    it, from the stereo views it saw too (``photo``, by the view names of ``left``); None with fewer than
    MIN_VIEWS of them.

    Alone, its focal length erred by up to 0.13 % on simulated cells, which moves its distance to the
    floor board alike; a board pose that the left camera sees too is one pose, as for the pair, and with
    them it erred by at most 0.06 % (docs/calibration.md).
    """
    if "photometric" not in cals or len(usable_views(photo)) < MIN_VIEWS:
        return None
    st = calibrate_pair(left, photo, cals["stereo/left"], cals["photometric"])
    tied = {"matrix": st.right_from_left.tolist(), "rms_px": st.rms_px, "views": len(st.views)}
    return tied, (st.right_K, st.right_distortion)


def calibrate_hand_eye(scene: Scene, calibration: dict) -> dict:
    """The robot base's pose in the world from the hand-eye set and the calibrated camera.

    Parameters
    ----------
    scene : Scene
        With ``calibration/hand_eye/<k>`` images and ``scene.calibration['hand_eye']['base_from_flange']``.
    calibration : dict
        From :func:`calibrate_cameras` (the hand-eye camera's intrinsics and world pose).

    Returns
    -------
    dict
        The ``robot`` part of ``calibration.json``.

    Raises
    ------
    CalibrationError
        A view where the board is not detected (named), too few views, too little rotation.
    """
    board = _board(scene, "hand_eye")
    he = scene.calibration["hand_eye"]
    cam_name = he.get("camera", "photometric")
    if cam_name not in calibration.get("cameras", {}):
        msg = f"calibration.json has no camera {cam_name!r}; run 'binpick calibrate cameras' first"
        raise CalibrationError(msg)
    cam = Camera.from_dict(calibration["cameras"][cam_name])
    flange = [np.asarray(m, dtype=np.float64) for m in he.get("base_from_flange", [])]
    roles = list(_roles(scene, r"calibration/hand_eye/(\d+)").values())
    if len(roles) != len(flange):
        msg = (
            f"the hand-eye set has {len(roles)} images but {len(flange)} flange poses "
            "(scene.json calibration.hand_eye.base_from_flange); give one pose per image, in order"
        )
        raise BundleError(msg)
    dets, seen = [], []
    for role in roles:
        det = detect_board(scene.images[role], board)
        m, _ = board_pose(det, cam.K, cam.distortion, view=role)  # names the view where the board is not found
        dets.append(det)
        seen.append(m)
    sol = solve_hand_eye(seen, flange, views=roles, detections=dets, K=cam.K, distortion=cam.distortion)
    world_from_base = cam.pose.inverse().matrix() @ sol.cam_from_base
    return {
        "world_from_base": world_from_base.tolist(),
        "flange_from_board": sol.flange_from_board.tolist(),
        "camera": cam_name,
        "method": sol.method,
        "views": len(roles),
        "rms_px": sol.rms_px,
        "position_residual_mm": float(np.sqrt(np.mean(sol.position_residual_mm**2))),
        "rotation_residual_deg": float(np.sqrt(np.mean(sol.rotation_residual_deg**2))),
    }


def write_calibration(bundle: str | os.PathLike, doc: dict) -> Path:
    """Write ``calibration.json`` into the bundle atomically (a temporary file renamed into place)."""
    return write_json_atomic(calibration_path(bundle), doc)


def load_calibration(bundle: str | os.PathLike) -> dict | None:
    """The bundle's ``calibration.json``, or None when it has none.

    Raises
    ------
    BundleError
        The file is not valid JSON or not a binpick calibration.
    """
    path = calibration_path(bundle)
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        msg = f"{path} is not valid JSON (line {e.lineno}: {e.msg}); re-run 'binpick calibrate cameras'"
        raise BundleError(msg) from e
    if doc.get("schema") != CALIBRATION_SCHEMA:
        msg = f"{path}: schema {doc.get('schema')!r} is not {CALIBRATION_SCHEMA!r}; re-run 'binpick calibrate cameras'"
        raise BundleError(msg)
    return doc


def apply_calibration(scene: Scene, calibration: dict | None) -> Scene:
    """``scene`` with its cameras replaced by the calibrated ones (those ``calibration`` holds).

    Raises
    ------
    BundleError
        A calibrated camera's image size differs from the bundle's images.
    """
    if not calibration:
        return scene
    for name, d in calibration.get("cameras", {}).items():
        cam = Camera.from_dict(d)
        old = scene.cameras.get(name)
        if old is not None and (old.width, old.height) != (cam.width, cam.height):
            msg = (
                f"calibration.json's camera {name!r} is {cam.width}x{cam.height} but the bundle's images "
                f"are {old.width}x{old.height}; calibrate from images of the same size"
            )
            raise BundleError(msg)
        scene.cameras[name] = cam
    return scene


def calibrated_scene(scene: Scene) -> tuple[Scene, dict]:
    """The bundle as a real cell sees it: a copy whose cameras are calibrated from its board sets, and
    the calibration (``calibration.json``'s content, with ``robot`` when the bundle has a hand-eye set).
    ``scene`` itself (its cameras, images and truth) is left as it is.

    Raises
    ------
    BundleError, CalibrationError
        As :func:`calibrate_cameras` and :func:`calibrate_hand_eye`.
    """
    doc = calibrate_cameras(scene)
    if "hand_eye" in scene.calibration:
        doc["robot"] = calibrate_hand_eye(scene, doc)
    return apply_calibration(dataclasses.replace(scene, cameras=dict(scene.cameras)), doc), doc


def calibration_errors(truth: dict[str, Camera], calibration: dict, *, truth_arrays: dict | None = None) -> dict:
    """How far a calibration lies from known cameras (a simulated bundle's ``scene.json``).

    Returns
    -------
    dict
        Per camera: ``focal_pct`` (worst of fx, fy), ``principal_px`` (distance), ``rms_px``,
        ``position_mm`` (optical centre in the world), ``rotation_deg``, and ``floor_mm`` (the worst
        error, over a grid on the bin floor, of a floor point found from the pixel where the true camera
        sees it); ``baseline_mm`` (error of
        the stereo baseline); with ``truth_arrays`` (``truth.npz``) holding the robot's truth,
        ``base_position_mm`` and ``base_rotation_deg``, and ``camera_in_base_mm`` and
        ``camera_in_base_deg`` (the hand-eye camera's pose in the robot base frame).
    """
    out: dict = {}
    for name, d in calibration.get("cameras", {}).items():
        if name not in truth:
            continue
        t, c = truth[name], Camera.from_dict(d)
        r = c.pose.rotation @ t.pose.rotation.T
        # floor points where the true camera sees them, found again through the calibrated camera
        g = np.stack(np.meshgrid(np.linspace(-180, 180, 7), np.linspace(-130, 130, 5)), -1).reshape(-1, 2)
        floor = np.column_stack([g, np.zeros(len(g))])
        rays = c.pose.inverse().apply_vectors(c.pixel_rays(t.project(floor)))
        found = c.center + rays * (-c.center[2] / rays[:, 2])[:, None]
        out[name] = {
            "focal_pct": 100 * max(abs(c.fx / t.fx - 1), abs(c.fy / t.fy - 1)),
            "principal_px": float(np.hypot(c.cx - t.cx, c.cy - t.cy)),
            "rms_px": float(d.get("rms_px", np.nan)),
            "position_mm": float(np.linalg.norm(c.center - t.center)),
            "rotation_deg": float(np.degrees(rotation_angle(r))),
            "floor_mm": float(np.linalg.norm(found - floor, axis=1).max()),
        }
    st = calibration.get("stereo")
    if st and "stereo/left" in truth and "stereo/right" in truth:
        true_b = np.linalg.norm(truth["stereo/left"].center - truth["stereo/right"].center)
        out["baseline_mm"] = abs(float(st["baseline_mm"]) - float(true_b))
    rob = calibration.get("robot")
    if rob and truth_arrays and "calibration/world_from_base" in truth_arrays:
        t = np.asarray(truth_arrays["calibration/world_from_base"])
        c = np.asarray(rob["world_from_base"])
        out["base_position_mm"] = float(np.linalg.norm(c[:3, 3] - t[:3, 3]))
        out["base_rotation_deg"] = float(np.degrees(rotation_angle(c[:3, :3] @ t[:3, :3].T)))
        name = rob.get("camera", "photometric")
        if name in truth and name in calibration.get("cameras", {}):
            # the camera in the robot's base frame: what a pick seen by that camera depends on (its world
            # pose's error cancels: the base's world pose is found through it)
            est = np.linalg.inv(c) @ Camera.from_dict(calibration["cameras"][name]).pose.inverse().matrix()
            true = np.linalg.inv(t) @ truth[name].pose.inverse().matrix()
            out["camera_in_base_mm"] = float(np.linalg.norm(est[:3, 3] - true[:3, 3]))
            out["camera_in_base_deg"] = float(np.degrees(rotation_angle(est[:3, :3] @ true[:3, :3].T)))
    return out

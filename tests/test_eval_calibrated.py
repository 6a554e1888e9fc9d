"""``binpick eval --calibrated``: the pipeline plans with the calibration, the grasp is executed through the
calibrated robot base, and the rows say so (the calibration itself: tests/test_calib_cameras.py)."""

import dataclasses

import numpy as np

from binpick.eval import EvalSpec
from binpick.geometry.poses import pose_matrix

# the lone torus at 640 x 480 (tests/conftest.py's lone_torus_640): at 320 x 240 its pick hangs on a tenth of a
# millimetre of finger clearance, which any change to the stereo heights can take away
LONE_TORUS = EvalSpec(strategies=("ring3d",), width=640, height=480, spp=4, rig={"noise": False}, calibrated=True)
TRUE_BASE = pose_matrix(np.eye(3), [-650.0, 120.0, -250.0])


def test_a_calibrated_eval_executes_through_the_calibrated_base(monkeypatch, lone_torus_640):
    import binpick.eval.calibrated
    import binpick.pipeline
    import binpick.sim
    from binpick.eval.scenario import evaluate_scene

    execute, run = binpick.sim.execute, binpick.pipeline.run
    calls: dict = {}

    def make_scene(seed, n_objects, model, *, boards=False, **kw):
        # the shared lone torus (its seed, size and rendering); no board sets: the calibration is given below
        calls["boards"] = boards
        assert (seed, n_objects, model) == (1, 1, "torus") and kw["width"] == 640
        return dataclasses.replace(
            lone_torus_640, truth={**lone_torus_640.truth, "calibration/world_from_base": TRUE_BASE}
        )

    def calibrated_scene(scene):
        # the cameras as the simulator has them, the base found 3 mm off along world x
        doc = {
            "cameras": {n: c.to_dict() for n, c in scene.cameras.items()},
            "robot": {"world_from_base": (pose_matrix(np.eye(3), [3.0, 0.0, 0.0]) @ TRUE_BASE).tolist()},
        }
        calls["view"] = scene
        return scene, doc

    def spy(scene, grasp, **kw):
        calls["executed"] = grasp
        return execute(scene, grasp, **kw)

    def planned(scene, cfg, **kw):
        calls["calibration"] = kw.get("calibration")
        calls["result"] = run(scene, cfg, **kw)
        return calls["result"]

    monkeypatch.setattr(binpick.sim, "make_scene", make_scene)
    monkeypatch.setattr(binpick.sim, "execute", spy)
    monkeypatch.setattr(binpick.pipeline, "run", planned)
    monkeypatch.setattr(binpick.eval.calibrated, "calibrated_scene", calibrated_scene)
    row = evaluate_scene(1, 1, LONE_TORUS)[0]  # a lone torus
    assert calls["boards"] is True
    assert row["cameras"] == "calibrated" and row["robot_base"] == "hand-eye"
    assert abs(row["cal_base_mm"] - 3.0) < 1e-9 and row["cal_camera_mm"] < 1e-9
    assert row["grasp_found"], row["reason"]
    result = calls["result"]
    assert calls["calibration"]["robot"] and result.robot["base_frame"] == "robot"
    # the robot is sent to the grasp in the base frame it believes in; from where it truly stands, 3 mm short
    np.testing.assert_allclose(calls["executed"].position, result.grasp.position - [3.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(calls["executed"].approach, result.grasp.approach, atol=1e-12)


def test_a_calibrated_clearing_plans_every_view_with_the_cell_calibrated_once(monkeypatch, lone_torus_640):
    import binpick.eval.calibrated
    import binpick.pipeline
    import binpick.sim
    from binpick.eval.scenario import clear_bin

    execute, run = binpick.sim.execute, binpick.pipeline.run
    calls: dict = {"boards": [], "calibrated": 0, "executed": [], "planned": []}

    def render_pile(pile, settings, *, boards=False, **kw):
        # the shared lone torus is this pile's first view (seed 1, one torus); no board sets are rendered
        calls["boards"].append(boards)
        return dataclasses.replace(
            lone_torus_640, truth={**lone_torus_640.truth, "calibration/world_from_base": TRUE_BASE}
        )

    def calibrated_scene(scene):
        calls["calibrated"] += 1
        doc = {
            "cameras": {n: c.to_dict() for n, c in scene.cameras.items()},
            "robot": {"world_from_base": (pose_matrix(np.eye(3), [3.0, 0.0, 0.0]) @ TRUE_BASE).tolist()},
        }
        return scene, doc

    def spy(pile, grasp, **kw):
        calls["executed"].append(grasp)
        calls.setdefault("target_ids", []).append(kw.get("target_id"))
        return execute(pile, grasp, **kw)

    def planned(scene, cfg, **kw):
        calls["planned"].append((kw.get("calibration"), run(scene, cfg, **kw)))
        return calls["planned"][-1][1]

    monkeypatch.setattr(binpick.sim, "render_pile", render_pile)
    monkeypatch.setattr(binpick.sim, "execute", spy)
    monkeypatch.setattr(binpick.pipeline, "run", planned)
    monkeypatch.setattr(binpick.eval.calibrated, "calibrated_scene", calibrated_scene)
    out = clear_bin(1, 1, LONE_TORUS, max_failures=2)
    assert calls["boards"][0] is True and not any(calls["boards"][1:])  # boards in the first view only
    assert calls["calibrated"] == 1 and out["attempts"] == len(calls["planned"]) >= 1
    assert all(cal is not None and cal["robot"] for cal, _ in calls["planned"])
    first = out["log"][0]
    assert first["cameras"] == "calibrated" and abs(first["cal_base_mm"] - 3.0) < 1e-9
    # the pick is judged on the part the target region is, not on whichever part lies nearest the hand
    assert calls["target_ids"][0] == int(first["err_target_part"]) == 1
    result = calls["planned"][0][1]
    assert result.ok, result.reason
    # the robot takes the grasp 3 mm short along world x, from where its base truly stands
    np.testing.assert_allclose(calls["executed"][0].position, result.grasp.position - [3.0, 0.0, 0.0], atol=1e-9)


def test_a_calibrated_cell_sees_a_later_view_with_its_cameras_and_leaves_the_view_as_it_was(lone_torus_scene):
    from binpick.eval.calibrated import CalibratedCell

    cam = lone_torus_scene.cameras["photometric"].to_dict()
    moved = {**cam, "fx": cam["fx"] * 1.01}
    cell = CalibratedCell({"cameras": {"photometric": moved}}, None)
    view = cell.view(lone_torus_scene)
    assert view.cameras["photometric"].to_dict()["fx"] == moved["fx"]
    assert lone_torus_scene.cameras["photometric"].to_dict()["fx"] == cam["fx"]
    assert cell.executed(grasp := object()) is grasp  # no robot in the calibration: taken as planned

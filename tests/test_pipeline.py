"""The whole pipeline on simulated bundles (issue 8)."""

import dataclasses
import json

import numpy as np
import pytest

import binpick as bp
from binpick.errors import BundleError, InputError
from binpick.pipeline import Config, load_config


@pytest.fixture(scope="module")
def lone_result(lone_torus_640):
    return bp.pipeline.run(lone_torus_640)


def test_a_lone_torus_is_found_and_grasped(lone_result, lone_torus_640):
    r = lone_result
    assert r.ok, r.reason
    e = bp.eval.pick_errors(r, lone_torus_640)
    assert e["target_part"] == 1 and e["target_purity_pct"] > 90
    assert r.target.euler_number == 0
    assert e["attitude_deg"] < 8
    assert e["position_mm"] < 2
    assert e["grasp_off_tube_mm"] < 2  # the fingers close across the tube, not beside it
    assert e["class_correct"] == 1.0
    named_a_nut = dataclasses.replace(r, model=bp.objects.get("nut").spec())
    assert bp.eval.pick_errors(named_a_nut, lone_torus_640)["class_correct"] == 0.0
    g = r.grasp
    assert g.clearance > 0 and g.opening < 50
    assert np.dot(g.approach, [0, 0, -1]) > 0.5


def test_result_is_json_with_a_schema_version_and_stage_times(lone_result):
    d = json.loads(lone_result.to_json())
    assert d["schema_version"] == bp.pipeline.RESULT_SCHEMA_VERSION
    for stage in ("photometric", "stereo", "segmentation", "egi", "grasp", "latency"):
        assert d["timings"][stage] >= 0
    assert "intermediates" not in d


def test_result_json_round_trips_through_the_typed_result(lone_result):
    d = json.loads(lone_result.to_json())
    back = bp.pipeline.PickResult.from_dict(d)
    assert isinstance(back.grasp, bp.pipeline.Grasp) and isinstance(back.attitude, bp.pipeline.Attitude)
    assert isinstance(back.target, bp.pipeline.Target)
    assert json.loads(back.to_json()) == d
    core = {"position_mm", "approach", "closing", "opening_mm", "clearance_mm", "strategy", "params"}
    assert set(d["grasp"]) == core | set(bp.pipeline.result.ROBOT_KEYS)  # and the robot's poses (issue 33)
    assert set(d["attitude"]) == {"rotation_camera", "rotation_world", "axis_world", "score"}
    assert {"label", "area_px", "euler_number", "centroid_uv", "bbox"} <= set(d["target"])


def test_a_result_of_another_schema_or_kind_is_refused():
    with pytest.raises(InputError, match="schema version"):
        bp.pipeline.PickResult.from_dict({"schema_version": 99, "ok": True})
    with pytest.raises(InputError, match="position_mm"):
        bp.pipeline.Grasp.from_dict({"approach": [0, 0, -1]})
    with pytest.raises(InputError, match="3x3"):
        bp.pipeline.Attitude.from_dict({"rotation_camera": [1, 2], "rotation_world": [1], "score": 1})


def test_sequential_and_concurrent_branches_agree(lone_torus_640, lone_result):
    seq = bp.pipeline.run(lone_torus_640, Config(concurrent=False))
    np.testing.assert_allclose(seq.grasp.position, lone_result.grasp.position)


def test_nothing_to_pick_is_a_normal_result(lone_torus_scene):
    # the photometric images show only the calibration sphere and the stereo pair only the flat plate: no
    # region looks like a doughnut (stereo alone would stand in where photometric stereo sees nothing)
    src = lone_torus_scene
    sc = bp.io.Scene(cameras=src.cameras, calibration=src.calibration, parts=src.parts)
    for role, im in src.images.items():
        if role.startswith("photometric/"):
            im = src.images["calibration/" + role]
        elif role.startswith("stereo/"):
            im = src.images[f"calibration/stereo/0/{role.split('/')[1]}"]
        sc.add_image(role, im, src.image_cameras[role])
    r = bp.pipeline.run(sc)
    assert not r and r.grasp is None
    assert r.reason.startswith("no target region") or "does not look like the part" in r.reason, r.reason
    assert json.loads(r.to_json())["ok"] is False


def test_a_missing_role_is_named(lone_torus_scene):
    sc = bp.io.Scene(cameras=lone_torus_scene.cameras)
    for role, im in lone_torus_scene.images.items():
        if role != "stereo/right":
            sc.add_image(role, im, lone_torus_scene.image_cameras[role])
    with pytest.raises(BundleError, match="no 'stereo/right' image"):
        bp.pipeline.run(sc)


def test_no_calibration_is_named(lone_torus_scene):
    sc = bp.io.Scene(cameras=lone_torus_scene.cameras)
    for role in ("photometric/0", "photometric/1", "photometric/2", "stereo/left", "stereo/right"):
        sc.add_image(role, lone_torus_scene.images[role], lone_torus_scene.image_cameras[role])
    with pytest.raises(BundleError, match="no photometric calibration images"):
        bp.pipeline.run(sc)


def test_config_toml_round_trip_and_errors(tmp_path):
    cfg = Config().replace(**{"grasp.strategy": "ring2d", "stereo.grid_step": 1.5})
    p = tmp_path / "c.toml"
    p.write_text(cfg.to_toml())
    assert load_config(p) == cfg
    p.write_text("[grasp]\nstrategy = 'grab'\n")
    with pytest.raises(InputError, match=r"grasp\.strategy must be one of"):
        load_config(p)
    p.write_text("[grasp]\nfingers = 3\n")
    with pytest.raises(InputError, match="unknown option 'fingers'"):
        load_config(p)
    p.write_text("[stereo]\nrounds = 0\n")
    with pytest.raises(InputError, match=r"stereo\.rounds must be at least 1"):
        load_config(p)
    p.write_text("[stereo]\nguide_rounds = -1\n")
    with pytest.raises(InputError, match=r"stereo\.guide_rounds must be at least 0"):
        load_config(p)
    with pytest.raises(InputError, match="does not exist"):
        load_config(tmp_path / "none.toml")


@pytest.fixture(scope="module")
def torus_by_the_wall():
    """A lone torus 40 mm from the far wall: in the wall's shadow under one of the three lights."""
    from binpick.geometry import RigidTransform

    pile = bp.sim.Pile.placed(bp.objects.torus(), [RigidTransform(np.eye(3), [0.0, 110.0, 10.0])])
    settings = bp.sim.RigSettings(width=640, height=480, spp=4, noise=False)
    return bp.sim.render_pile(pile, settings, seed=0, interreflection=False)


def test_a_part_in_a_walls_shadow_is_found_through_stereo_normals(torus_by_the_wall):
    scene = torus_by_the_wall
    inst = scene.truth["photometric/instances"] == 1
    in_shadow = scene.truth["photometric/shadow"][:, inst].mean(axis=1)
    assert in_shadow.max() > 0.9  # the premise: one light does not reach the part
    alone = bp.pipeline.run(scene, Config().replace(**{"segment.stereo_normals": False}))
    assert not alone.ok and alone.reason.startswith("no target region"), alone.reason
    r = bp.pipeline.run(scene)
    assert r.ok, r.reason
    assert r.target.needle == "photometric+stereo"
    e = bp.eval.pick_errors(r, scene)
    assert e["target_part"] == 1 and e["target_purity_pct"] > 75  # stereo's smoothing spills onto the floor
    assert e["attitude_deg"] < 10 and e["position_mm"] < 3
    assert r.intermediates.stereo_filled[inst].mean() > 0.5
    out = bp.sim.execute(scene, r.intermediates.plan)
    assert out.lifted, out.reason


def test_a_part_seen_by_stereo_alone_is_still_planned(torus_by_the_wall):
    # one light all but off: photometric stereo solves no pixel, and the target region holds none lit
    scene = dataclasses.replace(torus_by_the_wall, images=dict(torus_by_the_wall.images))
    dim = scene.images["photometric/0"]
    scene.images["photometric/0"] = (dim // 50).astype(dim.dtype)
    r = bp.pipeline.run(scene)
    assert not r.intermediates.needle.valid[scene.truth["photometric/instances"] == 1].any()
    assert r.ok, r.reason
    assert r.target.needle == "photometric+stereo"
    e = bp.eval.pick_errors(r, scene)
    assert e["target_part"] == 1 and e["attitude_deg"] < 10


@pytest.fixture(scope="module")
def steep_torus():
    """A lone torus standing 75° off the floor: photometric stereo sees its rim only, an Euler-1 region of
    some 15 % of a part's image area, whose EGI alone does not settle the attitude."""
    from binpick.geometry import RigidTransform
    from binpick.geometry.transforms import axis_angle

    pose = RigidTransform(axis_angle([1.0, 0.0, 0.0], np.radians(75.0)), [0.0, 100.0, 41.0])
    pile = bp.sim.Pile.placed(bp.objects.torus(), [pose])
    settings = bp.sim.RigSettings(width=640, height=480, spp=4, noise=False)
    return bp.sim.render_pile(pile, settings, seed=0, interreflection=False)


def test_a_steep_lone_torus_is_taken_as_a_fallback_settled_by_the_surface_fit(steep_torus):
    old = Config().replace(**{"attitude.fallback_fit_cost": 0.0, "segment.fallback_area": 0.25})
    refused = bp.pipeline.run(steep_torus, old)
    assert not refused.ok and refused.reason.startswith("no target region"), refused.reason
    r = bp.pipeline.run(steep_torus)
    assert r.ok, r.reason
    assert r.target.euler_number != 0  # a fallback: the doughnut's hole is not seen
    e = bp.eval.pick_errors(r, steep_torus)
    assert e["target_part"] == 1 and e["attitude_deg"] < 5 and e["position_mm"] < 3
    # its EGI alone scores under segment.min_score: the surface fit's cost took it, and refuses it when asked
    assert r.attitude.score < Config().segment.min_score
    strict = bp.pipeline.run(steep_torus, Config().replace(**{"attitude.fallback_fit_cost": 1e-3}))
    assert not strict.ok and "surface fit costs" in strict.reason, strict.reason
    with pytest.raises(InputError, match="fallback_fit_cost"):
        Config().replace(**{"attitude.fallback_fit_cost": -1.0})


def test_bin_walls_cover_every_cell_that_reaches_past_the_inner_face():
    from binpick.pipeline.bin_walls import with_bin_walls
    from binpick.prism import ElevationMap

    # Cell centres at y = ..., -151.97, -149.97, -147.97, ...: the one at -149.97 is on the floor by
    # 0.03 mm but spans to -150.97, into the wall (the inner face of a 300 mm bin is at y = -150).
    origin = np.array([-215.0, -171.97])
    elev = ElevationMap.from_grid(np.zeros((170, 216), np.float32), origin, 2.0)
    walled = with_bin_walls(elev, {"size": [400.0, 300.0, 150.0], "wall": 10.0})
    y = origin[1] + 2.0 * np.arange(170)
    row = lambda yc: int(np.argmin(np.abs(y - yc)))  # noqa: E731
    col = int(np.argmin(np.abs(origin[0] + 2.0 * np.arange(216))))  # x = 0
    assert walled.grid[row(-149.97), col] == 150.0
    assert walled.grid[row(-147.97), col] == 0.0
    assert walled.grid[row(0.03), col] == 0.0
    assert with_bin_walls(elev, None) is elev


def _spied(monkeypatch, name: str, key: str) -> list:
    """``bp.prism.<name>`` replaced by itself noting each call's keyword ``key``."""
    seen = []
    real = getattr(bp.prism, name)

    def spy(*args, **kwargs):
        seen.append(kwargs.get(key))
        return real(*args, **kwargs)

    monkeypatch.setattr(bp.prism, name, spy)
    return seen


@pytest.mark.parametrize(("matcher", "method", "preset"), [("fast", "semiglobal", "fast"),
                                                           ("semiglobal", "semiglobal", "accurate")])
def test_the_matcher_option_chooses_matchs_method_and_preset(lone_torus_640, monkeypatch, matcher, method, preset):
    calls = []
    real = bp.prism.match

    def spy(*args, **kwargs):
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(bp.prism, "match", spy)
    result = bp.pipeline.run(lone_torus_640, Config().replace(**{"stereo.matcher": matcher}))
    got = calls[-1]
    assert (got["method"], got["preset"]) == (method, preset)
    assert got["heights"] is not None and got["background"] is not None  # the tables' offsets and the bin
    assert result.ok, result.reason
    with pytest.raises(InputError, match=r"stereo\.matcher must be one of semiglobal, fast, full"):
        Config().replace(**{"stereo.matcher": "sgbm"})


def test_the_bin_backdrop_option_matches_with_the_bin(lone_torus_640, monkeypatch):
    seen = _spied(monkeypatch, "match", "background")
    result = bp.pipeline.run(lone_torus_640)  # on by default
    assert result.ok, result.reason
    backdrop = seen[-1]
    assert backdrop is not None and backdrop.shape == lone_torus_640.images["stereo/left"].shape[:2]
    assert np.isfinite(backdrop).mean() > 0.5  # the bin fills most of the view
    bp.pipeline.run(lone_torus_640, Config().replace(**{"stereo.bin_backdrop": False}))
    assert seen[-1] is None
    no_bin = dataclasses.replace(lone_torus_640, meta={k: v for k, v in lone_torus_640.meta.items() if k != "bin"})
    bp.pipeline.run(no_bin)
    assert seen[-1] is None  # a bundle without the bin is matched without it


def test_wall_pixels_are_the_walls_seen_and_not_a_part_standing_in_front_of_one():
    from binpick.geometry.camera import Camera
    from binpick.pipeline.bin_walls import wall_pixels
    from binpick.prism import ElevationMap

    bin_spec = {"size": [400.0, 300.0, 150.0], "wall": 10.0}
    cam = Camera.looking_at((60.0, 0.0, 700.0), (60.0, 0.0, 0.0), width=160, height=120, fov_x_deg=45.0)
    # the floor, and a block 100 mm high standing 10-25 mm from the +x wall, over the wall's lower part
    x = -220.0 + 2.0 * np.arange(221)
    y = -170.0 + 2.0 * np.arange(171)
    grid = np.zeros((y.size, x.size), np.float32)
    block = (x[None, :] > 175.0) & (x[None, :] < 190.0) & (np.abs(y[:, None]) < 20.0)
    grid[block] = 100.0
    elev = ElevationMap.from_grid(grid, (x[0], y[0]), 2.0)
    wall = wall_pixels(cam, elev, bin_spec)
    u, v = cam.project(np.array([[199.9, 0.0, 60.0], [199.9, 100.0, 60.0], [0.0, 0.0, 0.0], [182.0, 0.0, 100.0]])).T
    px = lambda k: (round(float(v[k])), round(float(u[k])))  # noqa: E731
    assert wall[px(1)]  # the +x wall's inner face, nothing in front
    assert not wall[px(2)]  # the floor
    assert not wall[px(3)]  # the block's top, though its pixel's ray goes on into the wall:
    floor = ElevationMap.from_grid(np.zeros_like(grid), (x[0], y[0]), 2.0)
    assert wall_pixels(cam, floor, bin_spec)[px(3)]  # without the block it sees the wall
    assert wall.any() and not wall.all()
    assert not wall_pixels(cam, elev, None).any()


def test_surface_fit_off_is_off_for_a_mesh_part():
    # a mesh part's silhouette has no fixed Euler number: no target of it is a fallback for the fit
    from binpick.geometry import RigidTransform
    from binpick.geometry.transforms import axis_angle

    bracket = bp.objects.get("bracket")
    pose = RigidTransform(axis_angle([0.0, 0.0, 1.0], 0.4), [0.0, 100.0, -bracket.mesh.bounds[0][2]])
    pile = bp.sim.Pile.placed(bracket, [pose])
    scene = bp.sim.render_pile(pile, bp.sim.RigSettings(width=320, height=240, spp=4, noise=False), seed=0,
                               interreflection=False)
    assert bracket.euler_number is None
    on = bp.pipeline.run(scene, Config(model="bracket"))
    assert "surface_fit" in on.timings
    off = bp.pipeline.run(scene, Config(model="bracket").replace(**{"attitude.surface_fit": "off"}))
    assert "surface_fit" not in off.timings


@pytest.fixture(scope="module")
def three_tori():
    # the service's pile (tests/conftest.py, served_bundle): its first target has a grasp, and more targets
    # reach the planner after it
    return bp.sim.make_scene(seed=12, n_objects=3, width=200, height=150, spp=16, noise=False)


def test_a_target_whose_grasp_barely_clears_gives_way_to_a_clearer_one(three_tori, monkeypatch):
    plans: list = []
    real = bp.grasp.plan

    def stub(*args, **kwargs):
        # the first plan clears by 0.5 mm; a second target's, the first's grasp again, by 9 mm
        gp = real(*args, **kwargs) if not plans else plans[0]
        if gp:
            gp = dataclasses.replace(gp, best=dataclasses.replace(gp.best, clearance=9.0 if plans else 0.5))
        plans.append(gp)
        return gp

    seen: list = []

    def spy(*args, **kwargs):
        seen.append(real(*args, **kwargs))
        return seen[-1]

    monkeypatch.setattr(bp.grasp, "plan", spy)
    every = bp.pipeline.run(three_tori, Config().replace(**{"grasp.min_clearance": 1e3}))  # no grasp clears so far
    assert every.ok and every.target.tried >= 2  # every candidate, up to segment.max_targets
    assert every.grasp.clearance == max(g.best.clearance for g in seen if g)  # the clearest of those found
    monkeypatch.setattr(bp.grasp, "plan", stub)
    first = bp.pipeline.run(three_tori, Config().replace(**{"grasp.min_clearance": 0.0}))
    assert first.ok and first.target.tried == 1 and first.grasp.clearance == 0.5  # the first grasp is taken
    plans.clear()
    r = bp.pipeline.run(three_tori)
    # the next target that reaches the planner gets the 9 mm grasp: it is taken, and no further target tried
    assert len(plans) == 2 and r.ok and r.target.rank == r.target.tried >= 2 and r.grasp.clearance == 9.0
    with pytest.raises(InputError, match="min_clearance"):
        Config().replace(**{"grasp.min_clearance": -1.0})

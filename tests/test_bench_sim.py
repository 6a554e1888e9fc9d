"""Smoke tests of the benchmarks' rendered-scene cases, on one tiny scene (no timing is asserted)."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.bench import catalogue, egi, grasp, photometric, pipeline, scenes, stereo

TINY = scenes.SceneSpec("pile", "matte", 0, n_objects=4, width=160, height=120, spp=4)


@pytest.fixture(scope="module")
def cache_root(tmp_path_factory: pytest.TempPathFactory):
    """A fresh cache folder for this module's scenes."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def tiny(cache_root):
    """The tiny scene, rendered once into ``cache_root``."""
    mp = pytest.MonkeyPatch()
    mp.setenv("BINPICK_CACHE", str(cache_root))
    try:
        yield TINY, scenes.load(TINY)
    finally:
        mp.undo()


def _keys(records: list[dict]) -> set[tuple[str, str, str]]:
    return {(r["case"], r["method"], r["metric"]) for r in records}


def test_quick_specs_are_small_and_keys_name_every_parameter() -> None:
    quick = scenes.bench_specs(quick=True)
    assert 1 <= len(quick) <= 2
    assert all((s.width, s.height, s.spp) == (320, 240, 8) for s in quick)
    assert {s.material for s in quick} == {"matte", "glossy"}
    keys = {s.key() for s in scenes.bench_specs(quick=True) + scenes.bench_specs()}
    assert len(keys) == len(quick) + len(scenes.bench_specs())
    assert TINY.key() == scenes.SceneSpec("pile", "matte", 0, n_objects=4, width=160, height=120, spp=4).key()
    assert TINY.key() != scenes.SceneSpec("pile", "matte", 0, n_objects=4, width=160, height=120, spp=4,
                                          rig={"roughness": 0.2}).key()


def test_scene_is_cached_and_reloaded(tiny, cache_root, monkeypatch: pytest.MonkeyPatch) -> None:
    spec, scene = tiny
    assert scene.images["photometric/0"].shape == (120, 160)
    assert len(scene.parts) == 4
    monkeypatch.setenv("BINPICK_CACHE", str(cache_root))
    assert (cache_root / "bench-scenes" / spec.key() / "scene.json").is_file()
    again = scenes.load(spec)
    np.testing.assert_array_equal(again.images["stereo/left"], scene.images["stereo/left"])
    assert [p["id"] for p in again.parts] == [p["id"] for p in scene.parts]


def test_photometric_sim_cases(tiny) -> None:
    _, scene = tiny
    recs = photometric.scene_records(scene, "sim/matte")
    keys = _keys(recs)
    for case in ("sim/matte", "sim/matte/interreflection10"):
        for method in ("table", "least_squares"):
            for metric in ("median_deg", "mean_deg", "precision", "recall", "f1"):
                assert (case, method, metric) in keys
    assert all(r["bench"] == "photometric" for r in recs)


def test_stereo_sim_case_rectifies_the_peers(tiny) -> None:
    _, scene = tiny
    recs = list(stereo.scene_records(scene, "sim/pile"))
    keys = _keys(recs)
    for method in ("prism", "opencv_bm", "opencv_sgbm"):
        assert ("sim/pile", method, "bad2_pct") in keys
    # the true rectified disparity, mapped back, gives the true raw disparity
    left, right = scene.cameras["stereo/left"], scene.cameras["stereo/right"]
    rect = stereo.Rectification(left, right)
    pts = np.asarray(scene.truth["stereo/left/points"], dtype=np.float64)
    x = (rect.r1 @ left.world_to_camera(pts.reshape(-1, 3)).T).T
    xh = np.c_[x, np.ones(len(x))]
    ul, ur = xh @ rect.p1.T, xh @ rect.p2.T
    uv = ul[:, :2] / ul[:, 2:]
    d = uv[:, 0] - ur[:, 0] / ur[:, 2]
    grid = np.full((left.height, left.width), np.nan)
    ok = np.isfinite(d)
    u, v = np.rint(uv[ok, 0]).astype(int), np.rint(uv[ok, 1]).astype(int)
    inside = (u >= 0) & (u < left.width) & (v >= 0) & (v < left.height)
    grid[v[inside], u[inside]] = d[ok][inside]
    raw, height = rect.to_raw(grid)
    truth = np.where(scene.truth["stereo/visible_right"], scene.truth["stereo/disparity"], np.nan)
    assert stereo.bad2_pct(raw, truth, np.isfinite(truth)) < 1.0
    both = np.isfinite(height) & np.isfinite(truth)
    assert np.median(np.abs(height[both] - pts[..., 2][both])) < 0.5


def test_egi_sim_case_on_truth_normals(tiny) -> None:
    _, scene = tiny
    keys = _keys(list(egi.scene_records([scene], "sim/pile/truth_normals", source="truth")))
    assert ("sim/pile/truth_normals", "binpick", "target_ok_pct") in keys
    assert ("sim/pile/truth_normals", "constrained", "median_deg") in keys


def test_true_height_grid_and_grasp_sim_case(tiny) -> None:
    _, scene = tiny
    heights, origin = grasp.true_height_grid(scene)
    lx, ly, h = scene.meta["bin"]["size"]
    assert np.isfinite(heights).all()
    assert heights.max() == pytest.approx(h)  # the walls' top
    floor = heights[heights.shape[0] // 2 - 5 : heights.shape[0] // 2 + 5]
    assert floor.min() >= -1e-6
    assert origin[0] < -lx / 2 and origin[1] < -ly / 2
    keys = _keys(list(grasp.scene_records([scene])))
    for s in ("simple", "ring2d", "ring3d"):
        assert ("sim/pile", s, "collision_free_pct") in keys


def test_pipeline_bench_runs_both_methods(tiny) -> None:
    spec, scene = tiny
    recs = list(pipeline.timing_records([(spec, scene)], execute=False))
    keys = _keys(recs)
    for method in ("concurrent", "sequential"):
        assert ("sim/160x120/latency", method, "seconds") in keys
        assert ("sim/160x120/latency", method, "latency_ratio_bm") in keys
    bm = next(r["value"] for r in recs if r["case"] == "sim/160x120/stereo_bm")
    latency = next(r["value"] for r in recs if r["case"] == "sim/160x120/latency" and r["metric"] == "seconds")
    ratio = next(r["value"] for r in recs if r["metric"] == "latency_ratio_bm" and r["method"] == "concurrent")
    assert bm > 0 and ratio == pytest.approx(latency / bm)
    assert ("sim/pile", "binpick", "success_pct") in keys


def test_catalogue_raycast_case_settles_the_nut() -> None:
    recs = list(catalogue.catalogue_records(n_piles=1, parts=["nut"], mixed=False))
    got = {(r["method"], r["metric"]): r["value"] for r in recs}
    assert {r["case"] for r in recs} == {"catalogue/nut/pile/raycast"}
    assert {r["bench"] for r in recs} == {"catalogue"}
    assert got[("egi_icp", "targets")] == 3
    # The aims on the attitude stage: within 3° (modulo D6) and the centre within 1 mm.
    assert got[("egi_icp", "attitude_median_deg")] <= 3.0
    assert got[("egi_icp", "centre_median_mm")] <= 1.0

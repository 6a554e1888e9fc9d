"""Figures of PRISM results and the stereo benchmark's pile figures on synthetic data."""

from __future__ import annotations

import numpy as np
import pytest

import binpick as bp
from _synthetic_stereo import plate_case, plate_rig, random_dot_pair
from binpick.bench.stereo import bad2_pct, pile_records
from binpick.report.elevation import disparity_figure, elevation_figure, save_figure


def test_figures_are_written(tmp_path) -> None:
    left, right, _, _ = random_dot_pair((60, 80), seed=4)
    dm = bp.prism.match(left, right, min_disparity=0, max_disparity=16)
    save_figure(disparity_figure(dm), tmp_path / "disp.png")
    yy, xx = np.mgrid[0:30, 0:40]
    grid = np.where((xx - 20) ** 2 + (yy - 15) ** 2 < 64, 40.0, 0.0).astype(np.float32)
    grid[0, 0] = np.nan
    save_figure(elevation_figure(bp.prism.ElevationMap.from_grid(grid, (0, 0), 5.0)), tmp_path / "elev.png")
    assert (tmp_path / "disp.png").stat().st_size > 1000 and (tmp_path / "elev.png").stat().st_size > 1000


def test_bad2_counts_missing_as_bad() -> None:
    t = np.zeros((2, 2))
    d = np.array([[0.5, 3.0], [np.nan, -1.9]])
    assert bad2_pct(d, t, np.ones((2, 2), bool)) == 50.0


def test_the_speed_pairs_truth_carries_each_left_pixel_onto_its_right_pixel() -> None:
    import cv2

    from binpick.bench.stereo import _speed_pair

    left, right, truth = _speed_pair(320, 240, 64)
    ok = np.isfinite(truth)
    assert 0.8 < ok.mean() < 1.0  # only a margin on the left has its point outside the right image
    v, u = np.mgrid[0:240, 0:320].astype(np.float32)
    back = cv2.remap(right.astype(np.float32), u - np.nan_to_num(truth).astype(np.float32), v, cv2.INTER_CUBIC)
    inner = ok & (u > 8) & (u < 312)
    err = np.abs(back - left.astype(np.float32))[inner]
    assert np.median(err) < 2.0 and np.percentile(err, 99) < 8.0  # grey levels of 255
    # and the test can tell: the truth read 6 px off (up to 3 px of disparity on the slopes) carries them apart
    shifted = cv2.remap(right.astype(np.float32), u - np.roll(np.nan_to_num(truth), 6, axis=1).astype(np.float32),
                        v, cv2.INTER_CUBIC)
    assert np.median(np.abs(shifted - left.astype(np.float32))[inner]) > 4 * np.median(err)


def test_pile_records_on_a_synthetic_plate() -> None:
    rig = plate_rig(width=160, height=120, seed=2, distortion=0.0, roll_deg=0.0)
    recs = list(pile_records(*plate_case(rig), min_disparity=-40, max_disparity=40, vertical_range=4))
    got = {(r["method"], r["metric"]): r["value"] for r in recs}
    assert {m for m, _ in got} == {"prism", "prism_rounds", "opencv_bm", "opencv_sgbm"}
    assert all(r["bench"] == "stereo" and r["case"] == "sim/pile" for r in recs)
    assert got[("prism", "height_median_mm")] < 1.5
    assert got[("prism_rounds", "height_median_mm")] < 1.0
    assert {metric for _, metric in got} == {"bad2_pct", "valid_pct", "seconds", "height_median_mm", "height_p95_mm"}


def test_bench_records_quick() -> None:
    from binpick.bench.data import find_data
    from binpick.bench.stereo import records

    recs = list(records(quick=True))
    cases = {r["case"] for r in recs}
    assert "speed/320x240/d64" in cases
    assert ("middlebury/tsukuba" in cases) == (find_data("middlebury2001", needs=("tsukuba", "venus")) is not None)
    methods = {r["method"] for r in recs if r["case"] == "speed/320x240/d64"}
    assert {"prism", "prism_rounds", "opencv_bm", "opencv_sgbm"} <= methods
    speed = {(r["method"], r["metric"]): r["value"] for r in recs if r["case"] == "speed/320x240/d64"}
    assert speed[("prism", "bad2_pct")] < speed[("opencv_bm", "bad2_pct")]
    assert speed[("prism_rounds", "bad2_pct")] < speed[("opencv_bm", "bad2_pct")]
    assert {"sim/pile", "sim/pile/dots", "sim/pile/speckle", "sim/pile/none"} <= cases
    # every timed case carries its methods' time over StereoSGBM's in the same run
    for case in cases:
        got = {(r["method"], r["metric"]): r["value"] for r in recs if r["case"] == case}
        assert got[("opencv_sgbm", "time_ratio_sgbm")] == 1.0
        ratio = got[("prism", "seconds")] / got[("opencv_sgbm", "seconds")]
        assert got[("prism", "time_ratio_sgbm")] == pytest.approx(ratio)
    assert all(np.isfinite(r["value"]) for r in recs)


def test_given_the_cameras_the_peers_run_on_the_rectified_pair() -> None:
    # a rolled, distorted pair: the peers see it rectified, prism raw with its tables
    rig = plate_rig(width=160, height=120, seed=3)
    case = plate_case(rig)
    lo, hi = case[-1].search_range
    recs = list(pile_records(*case, min_disparity=lo, max_disparity=hi, vertical_range=1,
                             cameras=(rig.left, rig.right)))
    got = {(r["method"], r["metric"]): r["value"] for r in recs}
    # mapped back into the raw left image, the peers' maps are scored where PRISM's are (measured: StereoBM
    # 28 %, SGBM 18 % bad-2 with 72 and 82 % of the plate estimated; PRISM on the raw pair 1.6 and 1.3 %)
    assert 50.0 < got[("opencv_sgbm", "valid_pct")] < 100.0 and got[("opencv_bm", "height_median_mm")] < 3.0
    for method in ("prism", "prism_rounds"):
        assert got[(method, "bad2_pct")] < min(5.0, got[("opencv_sgbm", "bad2_pct")])
        assert got[(method, "height_median_mm")] < 1.5


def test_time_ratios_follow_each_case_as_it_is_measured() -> None:
    from binpick.bench import record
    from binpick.bench.stereo import _with_time_ratios

    def measured():
        yield record("stereo", "a", "opencv_sgbm", "seconds", 0.01)
        yield record("stereo", "a", "prism", "seconds", 0.2)
        yield record("stereo", "b", "prism", "bad2_pct", 1.0)
        raise RuntimeError("case b is still being measured")

    out = _with_time_ratios(measured())
    first = [next(out) for _ in range(4)]  # case a and its ratios, before case b is done
    ratios = [(r["method"], r["metric"]) for r in first[2:]]
    assert ratios == [("opencv_sgbm", "time_ratio_sgbm"), ("prism", "time_ratio_sgbm")]
    assert first[3]["value"] == pytest.approx(20.0)
    with pytest.raises(RuntimeError, match="still being measured"):
        next(out)


def test_a_cases_methods_are_timed_in_rounds() -> None:
    from binpick.bench.stereo import _timed_together

    order: list[str] = []
    calls = {name: (lambda name=name: order.append(name) or name.upper()) for name in ("bm", "prism", "sgbm")}
    every: dict[str, list[float]] = {}
    got = _timed_together(calls, 3, settle=0.0, every=every)
    # a warming round, then three rounds of every method in turn, forward and backward: all of them see the
    # machine's same moments, and none always follows the same one
    assert order == ["bm", "prism", "sgbm"] * 2 + ["sgbm", "prism", "bm"] + ["bm", "prism", "sgbm"]
    assert [out for out, _ in got.values()] == ["BM", "PRISM", "SGBM"]
    assert list(got) == ["bm", "prism", "sgbm"] and all(sec >= 0 for _, sec in got.values())
    assert sorted(every) == ["bm", "prism", "sgbm"] and all(len(t) == 3 for t in every.values())
    assert all(got[name][1] == min(t) for name, t in every.items())  # the best is the least of the rounds


def test_each_timed_call_starts_after_the_settling_pause(monkeypatch: pytest.MonkeyPatch) -> None:
    from binpick.bench import stereo

    events: list[object] = []
    monkeypatch.setattr(stereo.time, "sleep", lambda s: events.append(s))
    stereo._timed_together({"a": lambda: events.append("a"), "b": lambda: events.append("b")}, 2, settle=0.25)
    assert events == ["a", "b", 0.25, "a", 0.25, "b", 0.25, "b", 0.25, "a"]

"""``binpick bench pipeline``: the whole flow of Fig. 10 on rendered piles, concurrent beside sequential.

Runs :func:`binpick.pipeline.run` (default configuration, tables calibrated once per scene beforehand)
on the piles of :mod:`binpick.bench.scenes`, once with the photometric and PRISM branches in two
threads (``concurrent``, ``Config(concurrent=True)``) and once one after the other (``sequential``, the
default), the two runs of each scene back to back. One untimed run first compiles
the kernels and fills the EGI cache, and each scene is run once untimed before its timed runs, as a
pick service runs with its cameras' per-pixel rays made (:meth:`binpick.geometry.Camera.grid_rays`):
the figures are a warm pick's.

Cases
-----
``sim/<W>x<H>/<stage>``
    ``seconds``, the median over the piles of each stage's wall time as the pipeline reports it
    (``photometric``, ``stereo``, ``elevation``, ``vision_branches`` -- both branches, wall clock --,
    ``segmentation``, ``detailed_needle_map``, ``egi``, ``grasp``) and ``latency`` (images in memory to
    grasp, calibration excluded); ``calibration`` (method ``binpick``) is the one-off table building.
``sim/<W>x<H>/stereo_bm``
    The peer: OpenCV's StereoBM (``opencv_bm`` of :mod:`binpick.bench.stereo`) on each pile's own stereo
    pair over the pipeline's disparity range, best of 5 calls, median over the piles; ``latency`` of
    each method is followed by ``latency_ratio_bm``, its median latency over this time.
``sim/pile``, ``sim/pile/<material>``
    What the sequential runs found (method ``binpick``; the concurrent runs must give the same answer,
    else the benchmark stops): ``success_pct`` (a grasp returned), ``target_ok_pct`` (the target region
    is one real part: at least 95 % of its pixels), ``attitude_median_deg`` and ``position_median_mm``
    (estimated pose against the truth, over the scenes with a right target), ``pick_success_pct``
    (the returned grasp, executed in MuJoCo by :func:`binpick.sim.execute`, lifts the target), and
    ``scenes``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace

import numpy as np

from binpick.bench import record
from binpick.bench.scenes import SceneSpec, scenes
from binpick.io.scene import Scene

__all__ = ["STAGES", "accuracy_records", "records", "stereo_bm_seconds", "timing_records"]

BENCH = "pipeline"
STAGES = (
    "photometric", "stereo", "elevation", "vision_branches", "segmentation", "detailed_needle_map", "egi", "grasp",
    "latency",
)
METHODS = {"concurrent": True, "sequential": False}


def records(*, quick: bool = False) -> Iterator[dict]:
    """The benchmark's figures (see the module docstring)."""
    piles = list(scenes(quick=quick, kind="pile"))
    yield from timing_records(piles)


def timing_records(piles: Sequence[tuple[SceneSpec, Scene]], *, execute: bool = True) -> Iterator[dict]:
    """Stage seconds of both methods, then the accuracy figures, over ``piles``.

    Parameters
    ----------
    piles : sequence of (SceneSpec, Scene)
        Rendered piles, all of one image size.
    execute : bool
        Execute each returned grasp in MuJoCo for ``pick_success_pct``.

    Yields
    ------
    dict
    """
    import json
    import time

    from binpick.bench.stereo import opencv_bm
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run

    if not piles:
        return
    cfg = Config()
    size = piles[0][0].size
    calib, tables = [], []
    for _, scene in piles:
        t0 = time.perf_counter()
        tables.append(Tables(calibrate_photometric(scene, cfg), calibrate_stereo(scene)))
        calib.append(time.perf_counter() - t0)
    run(piles[0][1], cfg, tables=tables[0])  # compile the kernels, fill the EGI cache: not timed
    timings: dict[str, list[dict[str, float]]] = {m: [] for m in METHODS}
    results, bm = [], []
    for (_, scene), tab in zip(piles, tables, strict=True):
        found = {}
        run(scene, cfg, tables=tab)  # the scene's cameras' rays made, as a running service has them: not timed
        for method, concurrent in METHODS.items():
            r = run(scene, replace(cfg, concurrent=concurrent), tables=tab)
            timings[method].append(r.timings)
            found[method] = r
        if json.dumps(found["concurrent"].grasp, default=str) != json.dumps(found["sequential"].grasp, default=str):
            msg = "the concurrent and sequential pipelines chose different grasps on the same scene"
            raise RuntimeError(msg)
        results.append(found["sequential"])
        bm.append(stereo_bm_seconds(scene, tab, opencv_bm))
    yield record(BENCH, f"sim/{size}/calibration", "binpick", "seconds", float(np.median(calib)))
    for stage in STAGES:
        for method, ts in timings.items():
            values = [t[stage] for t in ts if stage in t]
            if values:
                yield record(BENCH, f"sim/{size}/{stage}", method, "seconds", float(np.median(values)))
    bm_s = float(np.median(bm))
    yield record(BENCH, f"sim/{size}/stereo_bm", "opencv_bm", "seconds", bm_s)
    for method, ts in timings.items():
        latency = float(np.median([t["latency"] for t in ts]))
        yield record(BENCH, f"sim/{size}/latency", method, "latency_ratio_bm", latency / bm_s)
    yield from accuracy_records(piles, results, execute=execute)


def stereo_bm_seconds(scene: Scene, tables: object, opencv_bm: Callable[..., object], repeats: int = 5) -> float:
    """StereoBM's best time of ``repeats`` calls on the scene's pair, over the range the pipeline searches,
    after one call that warms OpenCV's buffers."""
    import time

    lo, hi = tables.heights.search_range  # type: ignore[attr-defined]
    left, right = scene.images["stereo/left"], scene.images["stereo/right"]
    dmin, dmax = int(np.floor(lo)), int(np.ceil(hi))
    opencv_bm(left, right, min_disparity=dmin, max_disparity=dmax)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        opencv_bm(left, right, min_disparity=dmin, max_disparity=dmax)
        best = min(best, time.perf_counter() - t0)
    return best


def accuracy_records(
    piles: Sequence[tuple[SceneSpec, Scene]], results: Sequence[object], *, execute: bool = True
) -> Iterator[dict]:
    """What the pipeline found against the truth: over all piles (``sim/pile``) and per material.

    Parameters
    ----------
    piles : sequence of (SceneSpec, Scene)
    results : sequence of PickResult
        One per pile, in order.
    execute : bool
        Execute each returned grasp in MuJoCo for ``pick_success_pct``.

    Yields
    ------
    dict
    """
    from binpick.eval import pick_errors
    from binpick.sim import execute as execute_grasp

    rows = []
    for (spec, scene), r in zip(piles, results, strict=True):
        e = pick_errors(r, scene)
        ok_target = int(e.get("target_part", 0)) > 0 and e.get("target_purity_pct", 0.0) >= 95.0
        picked = float("nan")
        if execute:
            picked = float(bool(r.ok and execute_grasp(scene, r.grasp)))  # type: ignore[attr-defined]
        rows.append({
            "material": spec.material,
            "success": float(r.ok),  # type: ignore[attr-defined]
            "target_ok": float(ok_target),
            "attitude": e.get("attitude_deg", np.nan) if ok_target else np.nan,
            "position": e.get("position_mm", np.nan) if ok_target else np.nan,
            "picked": picked,
        })
    groups = {"sim/pile": rows}
    for m in dict.fromkeys(row["material"] for row in rows):
        groups[f"sim/pile/{m}"] = [row for row in rows if row["material"] == m]
    for case, g in groups.items():
        col = {k: np.array([row[k] for row in g], dtype=np.float64) for k in g[0] if k != "material"}
        yield record(BENCH, case, "binpick", "scenes", len(g))
        yield record(BENCH, case, "binpick", "success_pct", 100.0 * col["success"].mean())
        yield record(BENCH, case, "binpick", "target_ok_pct", 100.0 * col["target_ok"].mean())
        yield record(BENCH, case, "binpick", "attitude_median_deg", _median(col["attitude"]))
        yield record(BENCH, case, "binpick", "position_median_mm", _median(col["position"]))
        if execute:
            yield record(BENCH, case, "binpick", "pick_success_pct", 100.0 * col["picked"].mean())


def _median(a: np.ndarray) -> float:
    """Median of the finite values, NaN when there are none."""
    ok = np.isfinite(a)
    return float(np.median(a[ok])) if ok.any() else float("nan")

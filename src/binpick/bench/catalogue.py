"""``binpick bench catalogue``: the catalogue's machined parts, from the attitude stage alone to the pick
and its latency beside the torus's (issue 35).

``catalogue/<part>/pile/raycast``, ``catalogue/mixed/raycast``
    Piles of a catalogue part (or of bracket, nut and bushing mixed) settled in MuJoCo, ray cast from the
    rig's camera at 640 × 480: true normals, depth with Gaussian noise (stereo's error), the bin floor
    behind. Targets are the three parts nearest the camera with their true visible pixels (the attitude
    stage alone). Methods ``egi`` (the EGI match) and ``egi_icp`` (its hypotheses settled by the
    surface, :func:`binpick.egi.fit_surface`); on the mixed piles the class too
    (:func:`binpick.egi.recognize`: by EGI score and area alone for ``egi``, by the surface fit for
    ``egi_icp``) (:func:`catalogue_records`).
``catalogue/<part>/pile``, ``catalogue/mixed``
    The whole pipeline on rendered piles, the antipodal grasp executed in MuJoCo, with the surface fit
    off (``egi``) and on (``egi_icp``) (:func:`catalogue_pick_records`).
``catalogue/<part>/latency``
    The pick latency of each part beside the torus's on piles rendered in the same run
    (:func:`catalogue_latency_records`).

The pick figures of a few piles are a smoke test of the whole chain; the rate that counts is the 40-pile
evaluation of each part (``binpick eval --model <part> --strategy antipodal``, docs/EVALUATION.md).
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from binpick import egi as egi_mod
from binpick.bench import record
from binpick.egi._raycast import render_normals
from binpick.objects import PartModel
from binpick.photometric import NeedleMap

if TYPE_CHECKING:
    from binpick.io.scene import Scene
    from binpick.pipeline import Tables

__all__ = [
    "MIXED",
    "catalogue_latency_records",
    "catalogue_pick_records",
    "catalogue_records",
    "catalogue_views",
    "records",
]

BENCH = "catalogue"

MIXED = ("bracket", "nut", "bushing")


def catalogue_views(
    names: Sequence[str], n_piles: int, *, n_parts: int = 6, seed: int = 0, noise_mm: float = 0.5, top: int = 3,
    min_area: int = 300,
) -> Iterator[dict]:
    """Targets on ray-cast piles of catalogue parts (see the module docstring), one dict each.

    Yields
    ------
    dict
        ``model`` (PartModel), ``rotation`` and ``translation`` (true object-to-camera pose), ``mask``,
        ``normals`` (H, W, 3), ``points`` (the mask's noisy surface points, camera frame), ``depth``
        (noisy camera-frame depth of every pixel, the floor where no part is), ``camera``.
    """
    from binpick.objects import get
    from binpick.sim.pile import make_pile
    from binpick.sim.rig import RigSettings, photometric_camera

    cam = photometric_camera(RigSettings())
    rays = cam.pixel_rays(cam.pixel_grid())
    down = rays @ cam.pose.rotation  # world directions (camera-to-world rotation is the transpose)
    floor = -cam.center[2] / down[..., 2]  # camera-frame depth of the floor z = 0 (rays have z = 1)
    models = [get(n) for n in names]
    for k in range(n_piles):
        rng = np.random.default_rng([seed, k])
        pile = make_pile(n_parts, models, seed=seed + k)
        poses = [cam.pose @ p.pose for p in pile.parts]
        img = render_normals([(pile.models[p.model], q) for p, q in zip(pile.parts, poses, strict=True)], cam)
        depth = np.where(img.ids > 0, img.depth, floor) + rng.normal(0, noise_mm, floor.shape)
        ids = [i for i in range(1, len(pile.parts) + 1) if np.sum(img.ids == i) >= min_area]
        ids.sort(key=lambda i: float(np.median(img.depth[img.ids == i])))
        for i in ids[:top]:
            mask = img.ids == i
            yield {
                "model": pile.models[pile.parts[i - 1].model], "rotation": poses[i - 1].rotation,
                "translation": poses[i - 1].translation, "mask": mask, "normals": img.normals,
                "points": rays[mask] * depth[mask][:, None], "depth": depth, "camera": cam,
            }


def _settle(view: dict, model: PartModel, table: egi_mod.PrototypeTable) -> tuple:
    e = egi_mod.histogram(NeedleMap.from_normals(view["normals"]), view["mask"], camera=view["camera"])
    t0 = time.perf_counter()
    att = egi_mod.match(e, table)
    t_egi = time.perf_counter() - t0
    t0 = time.perf_counter()
    att4 = egi_mod.match(e, table, n_refine=4)
    hyps = egi_mod.hypotheses([att4.rotation] + [c[0] for c in att4.candidates], model, e.viewer)
    fit = egi_mod.fit_surface(model, hyps, view["points"], camera=view["camera"], depth=view["depth"])
    return e, att, t_egi, fit, time.perf_counter() - t0


def _figures(case: str, errors: dict, seconds: dict, centre: list) -> Iterator[dict]:
    for method in errors:
        e = np.degrees(np.asarray(errors[method], dtype=np.float64))
        if len(e) == 0:
            continue
        yield record(BENCH, case, method, "attitude_median_deg", float(np.median(e)))
        yield record(BENCH, case, method, "attitude_p90_deg", float(np.percentile(e, 90)))
        yield record(BENCH, case, method, "seconds", float(np.median(seconds[method])))
    if centre:
        yield record(BENCH, case, "egi_icp", "centre_median_mm", float(np.median(centre)))
        yield record(BENCH, case, "egi_icp", "centre_p90_mm", float(np.percentile(centre, 90)))
    yield record(BENCH, case, "egi_icp", "targets", float(len(centre)))


def catalogue_records(*, n_piles: int = 6, parts: Sequence[str] | None = None, mixed: bool = True,
                      seed: int = 10) -> Iterator[dict]:
    """Attitude (and on mixed piles, class) figures on ray-cast piles of the catalogue parts."""
    from binpick.objects import catalogue_names, get

    for name in parts if parts is not None else catalogue_names():
        model = get(name)
        table = egi_mod.prototypes(model)
        errors: dict[str, list[float]] = {"egi": [], "egi_icp": []}
        seconds: dict[str, list[float]] = {"egi": [], "egi_icp": []}
        centre: list[float] = []
        for view in catalogue_views([name], n_piles, seed=seed):
            _, att, t_egi, fit, t_icp = _settle(view, model, table)
            errors["egi"].append(model.symmetry.attitude_error(view["rotation"], att.rotation))
            errors["egi_icp"].append(model.symmetry.attitude_error(view["rotation"], fit.rotation))
            seconds["egi"].append(t_egi)
            seconds["egi_icp"].append(t_icp)
            centre.append(float(np.linalg.norm(fit.translation - view["translation"])))
        yield from _figures(f"catalogue/{name}/pile/raycast", errors, seconds, centre)
    if mixed:
        yield from _mixed_records(n_piles, seed)


def _mixed_records(n_piles: int, seed: int) -> Iterator[dict]:
    from binpick.objects import get

    cat = {n: (get(n), egi_mod.prototypes(get(n))) for n in MIXED}
    right = total = right_egi = 0
    errors: dict[str, list[float]] = {"egi_icp": []}
    seconds: dict[str, list[float]] = {"egi_icp": []}
    centre: list[float] = []
    for view in catalogue_views(MIXED, n_piles, n_parts=9, seed=seed + 100):
        cam, mask = view["camera"], view["mask"]
        e = egi_mod.histogram(NeedleMap.from_normals(view["normals"]), mask, camera=cam)
        z = float(np.median(view["points"][:, 2]))
        t0 = time.perf_counter()
        rec = egi_mod.recognize(
            e, cat, area_mm2=e.total_area * (z / cam.fx) * (z / cam.fy), points=view["points"], camera=cam,
            depth=view["depth"],
        )
        seconds["egi_icp"].append(time.perf_counter() - t0)
        area = e.total_area * (z / cam.fx) * (z / cam.fy)
        right_egi += egi_mod.recognize(e, cat, area_mm2=area).name == view["model"].name  # no surface
        total += 1
        if rec.name == view["model"].name:
            right += 1
            errors["egi_icp"].append(view["model"].symmetry.attitude_error(view["rotation"], rec.fit.rotation))
            centre.append(float(np.linalg.norm(rec.fit.translation - view["translation"])))
    case = "catalogue/mixed/raycast"
    yield record(BENCH, case, "egi", "class_correct_pct", 100.0 * right_egi / max(total, 1))
    yield record(BENCH, case, "egi_icp", "class_correct_pct", 100.0 * right / max(total, 1))
    yield from _figures(case, errors, seconds, centre)


@lru_cache(maxsize=32)
def _rendered(seed: int, n_objects: int, model: str, spp: int) -> tuple[Scene, Tables]:
    """A rendered pile (640 × 480, no interreflection) and its calibrated tables, made once a process: the
    pick and the latency cases plan the same piles."""
    from binpick.pipeline import Tables, calibrate_photometric, calibrate_stereo
    from binpick.sim import make_scene

    scene = make_scene(seed, n_objects, model, interreflection=False, spp=spp)
    return scene, Tables(calibrate_photometric(scene), calibrate_stereo(scene))


def catalogue_pick_records(
    models: Sequence[str], n_scenes: int, *, n_objects: int = 8, first_seed: int = 0, spp: int = 16,
    methods: Sequence[str] = ("egi", "egi_icp"),
) -> Iterator[dict]:
    """The whole pipeline on rendered piles of catalogue parts, each pick executed in MuJoCo.

    Each scene is rendered once (640 × 480, ``spp`` samples) and planned with the surface fit off
    (``egi``) and on (``egi_icp``); the case is ``catalogue/<part>/pile``, or ``catalogue/mixed`` for
    several models. Figures: ``pick_success_pct`` (the part lifted), ``attitude_median_deg`` and
    ``attitude_p90_deg`` of the chosen target (modulo its symmetry), ``centre_median_mm``,
    ``class_correct_pct`` (the class of the target recognised; mixed only) and ``seconds`` (median
    latency without calibration).
    """
    from binpick.eval.metrics import pick_errors
    from binpick.pipeline import Config, run
    from binpick.sim import execute

    case = "catalogue/mixed" if len(models) > 1 else f"catalogue/{models[0]}/pile"
    rows: dict[str, list[dict]] = {m: [] for m in methods}
    for seed in range(first_seed, first_seed + n_scenes):
        scene, tables = _rendered(seed, n_objects, ",".join(models), spp)
        for method in methods:
            cfg = Config(model=",".join(models)).replace(**{
                "attitude.surface_fit": "on" if method == "egi_icp" else "off", "grasp.strategy": "antipodal"})
            result = run(scene, cfg, tables=tables)
            err = pick_errors(result, scene)
            row = {"lifted": False, "seconds": result.timings.get("latency", np.nan), **err}
            k = int(err.get("target_part", 0))
            if result.ok:
                out = execute(scene, result.intermediates.plan, target_id=k or None, seed=seed)
                row["lifted"] = bool(out.lifted)
            rows[method].append(row)
    for method, rs in rows.items():
        n = max(len(rs), 1)
        yield record(BENCH, case, method, "pick_success_pct", 100.0 * sum(r["lifted"] for r in rs) / n)
        att = [r["attitude_deg"] for r in rs if "attitude_deg" in r]
        if att:
            yield record(BENCH, case, method, "attitude_median_deg", float(np.median(att)))
            yield record(BENCH, case, method, "attitude_p90_deg", float(np.percentile(att, 90)))
        cen = [r["position_mm"] for r in rs if "position_mm" in r]
        if cen:
            yield record(BENCH, case, method, "centre_median_mm", float(np.median(cen)))
        if len(models) > 1:
            right = sum(r.get("class_correct", 0.0) for r in rs)  # no target part found: not right
            yield record(BENCH, case, method, "class_correct_pct", 100.0 * right / n)
        yield record(BENCH, case, method, "seconds", float(np.nanmedian([r["seconds"] for r in rs])))
        yield record(BENCH, case, method, "scenes", float(len(rs)))


def catalogue_latency_records(
    models: Sequence[str] = ("bracket",), n_scenes: int = 2, *, n_objects: int = 8, first_seed: int = 0,
    spp: int = 8, repeats: int = 3,
) -> Iterator[dict]:
    """A catalogue part's pick latency beside the torus's, in the same run.

    Piles of ``n_objects`` tori and of each part are rendered on the same seeds (640 × 480, ``spp``
    samples) and calibrated once; each is planned once to load its tables and caches, then ``repeats``
    times in turn with the others (so a change of the machine's load falls on all alike), with the
    default configuration (the surface fit on for the catalogue parts, the ``auto`` grasp strategy).
    Case ``catalogue/<part>/latency``; method ``torus`` and ``egi_icp``, metric ``seconds`` (the median
    over scenes of each scene's median latency, without calibration); method ``egi_icp``, metric
    ``latency_vs_torus_ratio`` (the part's seconds over the torus's).
    """
    from binpick.pipeline import Config, run

    names = ["torus", *models]
    cells = []
    for name in names:
        for seed in range(first_seed, first_seed + n_scenes):
            scene, tables = _rendered(seed, n_objects, name, spp)
            cfg = Config(model=name)
            run(scene, cfg, tables=tables)
            cells.append((name, scene, cfg, tables, []))
    for _ in range(repeats):
        for _, scene, cfg, tables, times in cells:
            times.append(run(scene, cfg, tables=tables).timings["latency"])
    seconds = {n: float(np.median([np.median(t) for m, *_, t in cells if m == n])) for n in names}
    for name in models:
        case = f"catalogue/{name}/latency"
        yield record(BENCH, case, "torus", "seconds", seconds["torus"])
        yield record(BENCH, case, "egi_icp", "seconds", seconds[name])
        yield record(BENCH, case, "egi_icp", "latency_vs_torus_ratio", seconds[name] / seconds["torus"])


def records(*, quick: bool = False) -> Iterator[dict]:
    """The benchmark's figures, each measured in this run (docs/architecture.md, Benchmarks).

    Full mode: six ray-cast piles a case, two rendered piles of eight parts a part and for the mix (eight
    samples a pixel), and the latency of two piles each beside two of tori. ``quick``: one ray-cast pile a
    case, one rendered pile of the bracket and of the mix, the bracket's latency on one pile.
    """
    from binpick.objects import catalogue_names

    n_piles = 1 if quick else 6
    n_scenes = 1 if quick else 2
    names = ["bracket"] if quick else list(catalogue_names())
    yield from catalogue_records(n_piles=n_piles, parts=names)
    for name in names:
        yield from catalogue_pick_records([name], n_scenes, spp=8)
    yield from catalogue_pick_records(list(MIXED), n_scenes, spp=8)
    yield from catalogue_latency_records(names, n_scenes)

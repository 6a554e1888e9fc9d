"""``binpick bench egi``: attitude by constrained EGI matching beside the brute-force search, target
selection and classification (issue 6).

Cases: ``sim/single`` (one torus at a random attitude; ``sim/single/box``, ``sim/single/cylinder`` for
the other parts), ``sim/pile/raycast`` (ten tori dropped at random, no physics), ``sim/catalogue``
(torus, cylinder and box mixed). The normal maps are ray cast (:mod:`binpick.egi._raycast`), i.e. ideal
ground-truth normals; :func:`pile_records` takes any arrays, e.g. the simulator's, for ``sim/pile``.

``catalogue/<part>/pile``, ``catalogue/mixed``
    The whole pipeline on rendered piles, picks executed in MuJoCo (:func:`catalogue_pick_records`; not
    in :func:`records`, which stays quick enough to run often).
``catalogue/<part>/latency``
    The pick latency of a catalogue part beside the torus's on piles rendered in the same run
    (:func:`catalogue_latency_records`; not in :func:`records`).
``catalogue/<part>/pile/raycast``, ``catalogue/mixed/raycast``
    Piles of a catalogue part (or of bracket, nut and bushing mixed) settled in MuJoCo, ray cast from the
    rig's camera at 640 × 480: true normals, depth with Gaussian noise (stereo's error), the bin floor
    behind. Targets are the three parts nearest the camera with their true visible pixels (the attitude
    stage alone). Methods ``egi`` (the EGI match) and ``egi_icp`` (its hypotheses settled by the
    surface, :func:`binpick.egi.fit_surface`); on the mixed piles the class too
    (:func:`binpick.egi.recognize`: by EGI score and area alone for ``egi``, by the surface fit for
    ``egi_icp``).

On the rendered scenes of :mod:`binpick.bench.scenes` (:func:`scene_records`):

``sim/pile``, ``sim/single/needle``
    The photometric needle map (lookup table from the scene's calibration sphere, the pipeline's mode)
    of every rendered pile, or single torus; the bin floor is masked and the topmost tie-breaker fed by
    PRISM, as the pipeline does (heights from the scene's own stereo pair and height tables).
``sim/pile/truth_normals``, ``sim/single/truth_normals``
    The same scenes' ray-cast true normals, with the parts' true pixels and true heights.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from binpick import egi as egi_mod
from binpick import segment as seg
from binpick.bench import record
from binpick.egi._raycast import render_normals
from binpick.geometry import Camera, RigidTransform, random_rotation
from binpick.io.scene import PHOTOMETRIC_ROLES, Scene
from binpick.objects import PartModel, box, cylinder, torus
from binpick.photometric import NeedleMap

__all__ = [
    "catalogue_latency_records",
    "catalogue_pick_records",
    "catalogue_records",
    "catalogue_views",
    "pile_records",
    "records",
    "scene_inputs",
    "scene_records",
]

BENCH = "egi"
_SMALL = Camera(160, 120, 220.0, 220.0, 79.5, 59.5)
_PILE = Camera(320, 240, 400.0, 400.0, 159.5, 119.5)
_METHODS: dict[str, Callable] = {"constrained": egi_mod.match, "brute_force": egi_mod.match_brute_force}


def _timed(fn: Callable, *args: object) -> tuple[object, float]:
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def _attitude_figures(case: str, method: str, errors: Sequence[float], seconds: Sequence[float]) -> Iterator[dict]:
    e = np.degrees(np.asarray(errors, dtype=np.float64))
    yield record(BENCH, case, method, "median_deg", float(np.median(e)) if len(e) else float("nan"))
    yield record(BENCH, case, method, "p90_deg", float(np.percentile(e, 90)) if len(e) else float("nan"))
    yield record(BENCH, case, method, "seconds", float(np.median(seconds)) if len(seconds) else float("nan"))


def _single(model: PartModel, n: int, seed: int, case: str) -> Iterator[dict]:
    table = egi_mod.prototypes(model)
    rng = np.random.default_rng(seed)
    egis, truths = [], []
    for _ in range(n):
        r = random_rotation(rng)
        img = render_normals([(model, RigidTransform(r, [0.0, 0.0, 250.0]))], _SMALL)
        egis.append(egi_mod.histogram(NeedleMap.from_normals(img.normals), img.ids == 1, camera=_SMALL))
        truths.append(r)
    for method, fn in _METHODS.items():
        fn(egis[0], table)  # compile and warm the caches outside the timing
        errors, seconds = [], []
        for e, r in zip(egis, truths, strict=True):
            att, dt = _timed(fn, e, table)
            errors.append(model.symmetry.attitude_error(r, att.rotation))
            seconds.append(dt)
        yield from _attitude_figures(case, method, errors, seconds)


def pile_records(
    scenes: Iterable[tuple[NDArray, NDArray, Mapping[int, NDArray] | Sequence[NDArray]]],
    model: PartModel,
    *,
    case: str = "sim/pile",
    camera: Camera | None = None,
    heights: Iterable[NDArray | None] | None = None,
    min_purity: float = 0.95,
    min_coverage: float = 0.8,
    max_areas: Iterable[int | None] | None = None,
) -> Iterator[dict]:
    """Target selection and attitude figures over piles given as arrays.

    Parameters
    ----------
    scenes : iterable of (normals, ids, rotations)
        ``normals`` (H, W, 3) camera-frame unit normals facing the camera (NaN where none; a photometric
        needle map's normals work as well as ground truth); ``ids`` (H, W) int instance per pixel, 0 for
        none; ``rotations`` each instance's true object-to-camera rotation, by id (a mapping) or in id
        order starting at id 1 (a sequence).
    model : PartModel
        The part in the pile.
    case : str
        The benchmark case name.
    camera : Camera, optional
        For per-pixel viewing rays in the EGI.
    heights : iterable of (H, W) ndarray or None, optional
        Per-scene height maps for the topmost tie-breaker.
    min_purity, min_coverage : float
        A target is right (``target_ok_pct``) when at least ``min_purity`` of its pixels belong to one
        part and it holds at least ``min_coverage`` of that part's visible pixels.
    max_areas : iterable of int or None, optional
        Per-scene largest target area, pixels (the pipeline's bound on one part's image).

    Yields
    ------
    dict
        ``target_ok_pct`` and ``target_found_pct`` (method ``binpick``), and ``median_deg``,
        ``p90_deg``, ``seconds`` per matching method over the scenes with a right target.
    """
    table = egi_mod.prototypes(model)
    hs = iter(heights) if heights is not None else None
    areas = iter(max_areas) if max_areas is not None else None
    n_scenes = n_found = n_ok = 0
    errors: dict[str, list[float]] = {m: [] for m in _METHODS}
    seconds: dict[str, list[float]] = {m: [] for m in _METHODS}
    for normals, ids, rotations in scenes:
        h = next(hs) if hs is not None else None
        max_area = next(areas) if areas is not None else None
        n_scenes += 1
        needle = NeedleMap.from_normals(normals)
        target = seg.select_target(seg.segment(needle), model, heights=h, max_area=max_area)
        if not target:
            continue
        n_found += 1
        inst = np.asarray(ids)[target.mask]
        top = int(np.bincount(inst).argmax())
        purity = float(np.mean(inst == top))
        coverage = float(target.area / max(int(np.sum(np.asarray(ids) == top)), 1))
        if top == 0 or purity < min_purity or coverage < min_coverage:
            continue
        n_ok += 1
        r_true = rotations[top] if isinstance(rotations, Mapping) else rotations[top - 1]
        e = egi_mod.histogram(needle, target.mask, camera=camera)
        for method, fn in _METHODS.items():
            att, dt = _timed(fn, e, table)
            errors[method].append(model.symmetry.attitude_error(r_true, att.rotation))
            seconds[method].append(dt)
    yield record(BENCH, case, "binpick", "target_found_pct", 100.0 * n_found / max(n_scenes, 1))
    yield record(BENCH, case, "binpick", "target_ok_pct", 100.0 * n_ok / max(n_scenes, 1))
    for method in _METHODS:
        yield from _attitude_figures(case, method, errors[method], seconds[method])


def _raycast_piles(model: PartModel, n_scenes: int, n_parts: int, seed: int) -> Iterator[tuple]:
    """Parts placed at random over a 130 × 90 mm patch 280-330 mm from the camera (they may interpenetrate)."""
    rng = np.random.default_rng(seed)
    for _ in range(n_scenes):
        parts, rots = [], []
        for _ in range(n_parts):
            r = random_rotation(rng)
            t = np.array([rng.uniform(-65, 65), rng.uniform(-45, 45), rng.uniform(280, 330)])
            parts.append((model, RigidTransform(r, t)))
            rots.append(r)
        img = render_normals(parts, _PILE)
        yield img.normals, img.ids, rots


def _catalogue(n_each: int, seed: int) -> Iterator[dict]:
    models = [torus(), cylinder(), box()]
    tables = {m.name: egi_mod.prototypes(m) for m in models}
    rng = np.random.default_rng(seed)
    right = total = 0
    for model in models:
        for _ in range(n_each):
            img = render_normals([(model, RigidTransform(random_rotation(rng), [0.0, 0.0, 250.0]))], _SMALL)
            e = egi_mod.histogram(NeedleMap.from_normals(img.normals), img.ids == 1, camera=_SMALL)
            right += egi_mod.classify(e, tables).name == model.name
            total += 1
    yield record(BENCH, "sim/catalogue", "constrained", "accuracy_pct", 100.0 * right / total)


def records(*, quick: bool = False, rendered: bool = True) -> Iterator[dict]:
    """The benchmark's figures, each measured in this run (docs/architecture.md, Benchmarks).

    ``rendered=False`` leaves out the cases on rendered scenes (``sim/pile``, ``sim/single/...``), which
    render their scenes on first use."""
    n = 6 if quick else 30
    yield from _single(torus(), n, 0, "sim/single")
    yield from _single(box(), max(n // 3, 3), 1, "sim/single/box")
    yield from _single(cylinder(), max(n // 3, 3), 2, "sim/single/cylinder")
    yield from pile_records(
        _raycast_piles(torus(), 3 if quick else 12, 10, 3), torus(), case="sim/pile/raycast", camera=_PILE
    )
    yield from _catalogue(3 if quick else 10, 4)
    yield from catalogue_records(n_piles=1 if quick else 6)
    if not rendered:
        return
    from binpick.bench.scenes import scenes

    for kind, case in (("pile", "sim/pile"), ("single", "sim/single")):
        rendered = [sc for _, sc in scenes(quick=quick, kind=kind)]
        if rendered:
            yield from scene_records(rendered, case if kind == "pile" else f"{case}/needle", source="needle")
            yield from scene_records(rendered, f"{case}/truth_normals", source="truth")


def scene_inputs(
    scene: Scene, *, source: str = "needle"
) -> tuple[NDArray, NDArray, dict[int, NDArray], NDArray, int | None]:
    """One rendered scene as :func:`pile_records` takes it.

    Parameters
    ----------
    scene : Scene
        From :func:`binpick.sim.make_scene`.
    source : {'needle', 'truth'}
        ``'needle'``: the photometric needle map, the floor masked where PRISM's heights are below the
        pipeline's ``floor_height``, PRISM's heights as the tie-breaker and the pipeline's bound on a
        part's area. ``'truth'``: the true normals of the parts' pixels and their true heights.

    Returns
    -------
    normals : (H, W, 3) ndarray
    ids : (H, W) ndarray of int
        True part id per pixel, 0 for the bin or nothing.
    rotations : dict of int to (3, 3) ndarray
        Each part's true object-to-camera rotation.
    heights : (H, W) ndarray
    max_area : int or None
        Largest area a target may have, pixels (None: no bound).
    """
    from binpick import prism
    from binpick.pipeline import Config, calibrate_photometric, calibrate_stereo, pixel_heights, resolve_model
    from binpick.pipeline.run import max_part_area

    cam = scene.cameras["photometric"]
    ids = np.maximum(np.asarray(scene.truth["photometric/instances"]), 0)
    rotations = {int(p["id"]): cam.pose.rotation @ RigidTransform.from_dict(p["pose"]).rotation for p in scene.parts}
    if source == "truth":
        normals = np.where((ids > 0)[..., None], scene.truth["photometric/normals"], np.nan)
        return normals, ids, rotations, np.asarray(scene.truth["photometric/points"])[..., 2], None
    if source != "needle":
        msg = f"source must be 'needle' or 'truth', got {source!r}"
        raise ValueError(msg)
    cfg = Config()
    needle = calibrate_photometric(scene, cfg).apply(scene.stack(PHOTOMETRIC_ROLES))
    table = calibrate_stereo(scene)
    lo, hi = table.search_range
    disp = prism.match(scene.images["stereo/left"], scene.images["stereo/right"], min_disparity=lo,
                       max_disparity=hi, heights=table)  # as the pipeline's default matcher
    elev = table.elevation(disp, grid_step=cfg.stereo.grid_step, camera=scene.cameras["stereo/left"])
    heights = pixel_heights(cam, elev)
    keep = needle.valid & ~(heights < cfg.segment.floor_height)
    max_area = max_part_area(resolve_model(cfg, scene), cam, elev)
    return np.where(keep[..., None], needle.normals, np.nan), ids, rotations, heights, max_area


def scene_records(rendered: Sequence[Scene], case: str, *, source: str = "needle") -> Iterator[dict]:
    """:func:`pile_records` over rendered scenes of one part model (see :func:`scene_inputs` for ``source``)."""
    if not rendered:
        return
    from binpick.objects import from_spec

    inputs = [scene_inputs(sc, source=source) for sc in rendered]
    yield from pile_records(
        ((n, i, r) for n, i, r, _, _ in inputs), from_spec(rendered[0].parts[0]["model"]), case=case,
        camera=rendered[0].cameras["photometric"], heights=[x[3] for x in inputs], max_areas=[x[4] for x in inputs],
    )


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
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
    from binpick.sim import execute, make_scene

    case = "catalogue/mixed" if len(models) > 1 else f"catalogue/{models[0]}/pile"
    rows: dict[str, list[dict]] = {m: [] for m in methods}
    for seed in range(first_seed, first_seed + n_scenes):
        scene = make_scene(seed, n_objects, list(models), interreflection=False, spp=spp)
        tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))
        for method in methods:
            cfg = Config(model=",".join(models)).replace(**{
                "attitude.surface_fit": "on" if method == "egi_icp" else "off", "grasp.strategy": "antipodal"})
            result = run(scene, cfg, tables=tables)
            err = pick_errors(result, scene)
            row = {"lifted": False, "seconds": result.timings.get("latency", np.nan), **err}
            k = int(err.get("target_part", 0))
            truth = next((p["model"] for p in scene.parts if p["id"] == k), None)
            row["class_ok"] = truth is not None and truth == result.model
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
            yield record(BENCH, case, method, "class_correct_pct", 100.0 * sum(r["class_ok"] for r in rs) / n)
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
    from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
    from binpick.sim import make_scene

    names = ["torus", *models]
    cells = []
    for name in names:
        for seed in range(first_seed, first_seed + n_scenes):
            scene = make_scene(seed, n_objects, name, interreflection=False, spp=spp)
            tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))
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

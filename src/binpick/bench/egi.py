"""``binpick bench egi``: attitude by constrained EGI matching beside the brute-force search, target
selection and classification (issue 6).

Cases: ``sim/single`` (one torus at a random attitude; ``sim/single/box``, ``sim/single/cylinder`` for
the other parts), ``sim/pile/raycast`` (ten tori dropped at random, no physics), ``sim/catalogue``
(torus, cylinder and box mixed). The normal maps are ray cast (:mod:`binpick.egi._raycast`), i.e. ideal
ground-truth normals; :func:`pile_records` takes any arrays, e.g. the simulator's, for ``sim/pile``.

The catalogue parts' cases are ``binpick bench catalogue`` (:mod:`binpick.bench.catalogue`).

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

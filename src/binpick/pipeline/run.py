"""The whole flow of the paper's Fig. 10, from the images of a bundle to a grasp configuration."""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from binpick import egi as egi_mod
from binpick import grasp as grasp_mod
from binpick import objects, prism, segment
from binpick.errors import BundleError
from binpick.geometry.camera import Camera
from binpick.io.bundle import load_bundle
from binpick.io.scene import PHOTOMETRIC_ROLES, STEREO_ROLES, Scene
from binpick.objects import PartModel
from binpick.photometric import NeedleMap, points_at_heights
from binpick.pipeline.bin_walls import wall_pixels, with_bin_walls
from binpick.pipeline.calibration import Tables, calibrate_photometric, calibrate_stereo, load_tables
from binpick.pipeline.cameras import apply_calibration, load_calibration
from binpick.pipeline.config import Config
from binpick.pipeline.hybrid import complete_needle_map, mask_background
from binpick.pipeline.part_fit import settle_part
from binpick.pipeline.result import Attitude, Intermediates, PickResult, Target
from binpick.pipeline.robot import robot_targets
from binpick.prism import ElevationMap
from binpick.prism.maps import ray_heights

__all__ = [
    "height_steps",
    "max_part_area",
    "pixel_heights",
    "resolve_catalogue",
    "resolve_model",
    "run",
    "stereo_elevation",
]

Progress = Callable[[str], None]


def resolve_model(config: Config, scene: Scene) -> PartModel:
    """The part model the configuration names; 'auto' takes the bundle's first part, else the torus. Of a
    mix, the largest (it bounds a target's area)."""
    return max(resolve_catalogue(config, scene), key=lambda m: m.bounding_radius)


def resolve_catalogue(config: Config, scene: Scene) -> list[PartModel]:
    """Every part model the configuration names (a comma list is a mix); 'auto' takes the bundle's
    distinct parts, else the torus."""
    if config.model != "auto":
        return [_named_model(m.strip(), config.units) for m in config.model.split(",") if m.strip()]
    specs = []
    for p in scene.parts:
        if p["model"] not in specs:
            specs.append(p["model"])
    return [_spec_model(json.dumps(s, sort_keys=True)) for s in specs] if specs else [_named_model("torus", "mm")]


# A part model is made once per process, not once per pick: a service answers many picks of one part,
# and each new model's mesh builds its own ray-casting structure (native memory held in a reference
# cycle until Python's cyclic collector runs, some 1.3 MB a pick at 320 x 240).
@functools.lru_cache(maxsize=32)
def _named_model(name: str, units: str) -> PartModel:
    return objects.get(name, units=units)


@functools.lru_cache(maxsize=32)
def _spec_model(spec_json: str) -> PartModel:
    return objects.from_spec(json.loads(spec_json))


def pixel_heights(camera: Camera, elevation: ElevationMap, *, iterations: int = 3) -> np.ndarray:
    """World height seen at every pixel of ``camera``: each pixel's ray meets the elevation surface.

    Fixed-point iteration from the median height: the ray's world XY at height z, the elevation there,
    again. ``(H, W)`` float32, NaN where the elevation map knows nothing.
    """
    start = float(np.nanmedian(elevation.grid)) if np.isfinite(elevation.grid).any() else 0.0
    return ray_heights(elevation, camera.center, camera.grid_rays("world"), start, iterations)


def height_steps(heights: np.ndarray, max_step: float) -> np.ndarray:
    """Pixels beside a jump in height of more than ``max_step`` mm to a 4-neighbour (NaN never jumps)."""
    h = np.nan_to_num(heights, nan=-1e9)
    known = np.isfinite(heights)
    step = np.zeros(heights.shape, dtype=bool)
    for axis in (0, 1):
        d = np.abs(np.diff(h, axis=axis)) > max_step
        both = np.logical_and(
            np.take(known, range(1, h.shape[axis]), axis), np.take(known, range(h.shape[axis] - 1), axis)
        )
        d &= both
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 0)
        step |= np.pad(d, pad)
        pad[axis] = (0, 1)
        step |= np.pad(d, pad)
    return step


def max_part_area(model: PartModel, camera: Camera, elevation: ElevationMap) -> int:
    """Most pixels one part can cover: its bounding disc seen at the highest height measured (99th
    percentile, so that a few stereo outliers do not raise the bound)."""
    top = float(np.nanpercentile(elevation.grid, 99)) if np.isfinite(elevation.grid).any() else 0.0
    z = max(float(camera.center[2]) - top - model.bounding_radius, 1.0)
    r_px = model.bounding_radius * max(camera.fx, camera.fy) / z
    return int(np.ceil(np.pi * r_px**2))


def stereo_elevation(scene: Scene, tables: Tables, cfg: Config) -> tuple[np.ndarray, ElevationMap, float, float]:
    """PRISM's branch of :func:`run`: the disparity map, the elevation map, and the seconds each took."""
    left = scene.cameras["stereo/left"]
    t0 = time.perf_counter()
    lo, hi = tables.heights.search_range
    dmin = cfg.stereo.min_disparity if cfg.stereo.min_disparity is not None else lo
    dmax = cfg.stereo.max_disparity if cfg.stereo.max_disparity is not None else hi
    bin_spec = scene.meta.get("bin")
    backdrop = None
    if cfg.stereo.bin_backdrop and bin_spec and "stereo/right" in scene.cameras:
        backdrop = prism.bin_disparity(left, scene.cameras["stereo/right"], bin_spec)
    disp = prism.match(
        scene.images["stereo/left"],
        scene.images["stereo/right"],
        min_disparity=dmin,
        max_disparity=dmax,
        heights=tables.heights,
        rounds=cfg.stereo.rounds,
        guide_rounds=cfg.stereo.guide_rounds,
        background=backdrop,
        method="rounds" if cfg.stereo.matcher == "full" else "semiglobal",
        preset="fast" if cfg.stereo.matcher == "fast" else "accurate",
    )
    t1 = time.perf_counter()
    elev = tables.heights.elevation(disp, grid_step=cfg.stereo.grid_step, camera=left)
    return disp, elev, t1 - t0, time.perf_counter() - t1


def _strategy(config: Config, model: PartModel) -> str:
    s = config.grasp.strategy
    if s == "auto":
        return "ring3d" if model.name == "torus" else "antipodal"
    return s


def _gripper(config: Config) -> grasp_mod.Gripper:
    g = config.grasp
    return grasp_mod.Gripper(
        finger_width=g.finger_width,
        finger_thickness=g.finger_thickness,
        finger_length=g.finger_length,
        min_opening=g.min_opening,
        max_opening=g.max_opening,
        clearance_margin=g.clearance_margin,
    )


def run(
    bundle: Scene | str | os.PathLike,
    config: Config | None = None,
    *,
    tables: Tables | None = None,
    progress: Progress | None = None,
    calibration: dict | None = None,
    exclude: Sequence[grasp_mod.Grasp] = (),
) -> PickResult:
    """Find a part in the pile, its attitude and height, and a collision-free grasp.

    The photometric branch (needle map) and the PRISM branch (elevation map), one after the other or, with
    ``Config.concurrent``, at the same time as the paper's two machines ran them; then
    segmentation, target selection, the detailed needle map over the target, EGI matching and grasp
    planning follow (Ikeuchi et al. 1986, Fig. 10 and sec. 2.4).

    Parameters
    ----------
    bundle : Scene or path
        A scene bundle with ``photometric/0..2``, ``stereo/left`` and ``stereo/right`` images.
    config : Config, optional
    tables : Tables, optional
        Calibrations to use; otherwise the bundle's saved tables (``binpick calibrate``), else
        calibrated now from its calibration sets.
    progress : callable, optional
        Called with each stage's name as it starts.
    calibration : dict, optional
        The cell's camera and robot calibration (``calibration.json``, :mod:`binpick.pipeline.cameras`);
        for a bundle folder, its own ``calibration.json`` when it has one. Its cameras replace the
        bundle's; its robot base gives the grasp in the base frame (``result.robot``).
    exclude : sequence of Grasp
        Grasps that failed on this pile: the planner leaves them and their neighbours out
        (:func:`binpick.grasp.plan`'s ``exclude``).

    Returns
    -------
    PickResult
        ``ok`` False with a ``reason`` when there is nothing to pick.

    Raises
    ------
    BundleError
        A role is missing, or the bundle has no calibration and no tables were given.
    """
    cfg = config or Config()
    say = progress or (lambda _stage: None)
    scene = bundle if isinstance(bundle, Scene) else load_bundle(bundle)
    if calibration is None and not isinstance(bundle, Scene):
        calibration = load_calibration(bundle)
    scene = apply_calibration(scene, calibration)
    scene.require(PHOTOMETRIC_ROLES + STEREO_ROLES)
    for cam in ("photometric", "stereo/left"):
        if cam not in scene.cameras:
            msg = f"the bundle has no {cam!r} camera; add its intrinsics and pose to scene.json"
            raise BundleError(msg)
    catalogue = resolve_catalogue(cfg, scene)
    model = max(catalogue, key=lambda m: m.bounding_radius)
    timings: dict[str, float] = {}
    calib: dict[str, str] = {}

    t = time.perf_counter()
    if tables is None:
        say("calibration")
        if isinstance(bundle, Scene):
            tables = Tables(calibrate_photometric(scene, cfg), calibrate_stereo(scene))
            calib = {"photometric": "calibrated", "stereo": "calibrated"}
        else:
            tables, calib = load_tables(Path(bundle), scene, cfg)
    else:
        calib = {"photometric": "given", "stereo": "given"}
    timings["calibration"] = time.perf_counter() - t

    cam_p = scene.cameras["photometric"]
    images = scene.stack(PHOTOMETRIC_ROLES)
    t_start = time.perf_counter()

    def photometric_branch() -> tuple:
        t0 = time.perf_counter()
        needle = tables.photometric.apply(images)
        return needle, time.perf_counter() - t0

    def stereo_branch() -> tuple:
        return stereo_elevation(scene, tables, cfg)

    say("photometric + stereo")
    if cfg.concurrent:
        with ThreadPoolExecutor(max_workers=2) as ex:
            fp, fs = ex.submit(photometric_branch), ex.submit(stereo_branch)
            needle, timings["photometric"] = fp.result()
            disp, elev, timings["stereo"], timings["elevation"] = fs.result()
    else:
        needle, timings["photometric"] = photometric_branch()
        disp, elev, timings["stereo"], timings["elevation"] = stereo_branch()
    timings["vision_branches"] = time.perf_counter() - t_start

    inter = Intermediates(needle=needle, disparity=disp, elevation=elev, model=model, images=images, camera=cam_p)
    result = PickResult(ok=False, model=model.spec(), calibration=calib, intermediates=inter, timings=timings)

    say("segmentation")
    t0 = time.perf_counter()
    heights_px = pixel_heights(cam_p, elev)
    # the hybrid use of the two sensors: what stereo puts on the bin floor is background, not a part,
    # and where the measured height jumps, one part lies over another even if their normals agree
    background = (heights_px < cfg.segment.floor_height) | height_steps(heights_px, cfg.segment.max_height_step)
    # the bin's walls are the cell's, not parts: a part leaning on one would join the wall's region
    walls = wall_pixels(cam_p, elev, scene.meta.get("bin"))
    background |= walls
    area_cap = max_part_area(model, cam_p, elev)
    # a mix of parts: a target of any Euler number (the class is found afterwards)
    rank_model = model if len(catalogue) == 1 else None
    regions, candidates = _targets(mask_background(needle, background), rank_model, heights_px, area_cap, cfg)
    timings["segmentation"] = time.perf_counter() - t0
    inter.regions, inter.pixel_heights, inter.needle_source = regions, heights_px, "photometric"

    elev_bin = with_bin_walls(elev, scene.meta.get("bin"))
    protos = egi_mod.prototypes(model)
    context = _Context(images, tables, cam_p, elev_bin, model, protos, cfg, timings, say, tuple(exclude))
    if cfg.photometric.stereo_heights and tables.photometric.transform is not None:
        context = dataclasses.replace(context, points=points_at_heights(cam_p, heights_px))
    fit_all = _surface_fit(cfg, catalogue)
    if fit_all or (cfg.attitude.fallback_fit_cost > 0 and len(catalogue) == 1):
        # the target's model has its prototypes loaded already (a disk read each)
        entries = {m.name: (m, protos if m is model else egi_mod.prototypes(m)) for m in catalogue}
        context = dataclasses.replace(
            context, settle=_Settle(entries, regions, heights_px, ~background & np.isfinite(heights_px), walls),
            fit_all=fit_all,
        )
    tried = _try_targets(candidates, needle, None, context)
    if not any(a["plan"] for a in tried) and cfg.segment.stereo_normals:
        # parts along a wall lie in its shadow under one light: let stereo's surface stand in there
        say("needle map completed by stereo")
        t0 = time.perf_counter()
        completed, filled = complete_needle_map(needle, prism.surface_normals(elev, cam_p))
        regions2, candidates2 = _targets(
            mask_background(completed, background), rank_model, heights_px, area_cap, cfg, other_source=filled
        )
        timings["stereo_normals"] = time.perf_counter() - t0
        if context.settle is not None:
            context = dataclasses.replace(context, settle=dataclasses.replace(context.settle, regions=regions2))
        tried2 = _try_targets(candidates2, needle, completed, context)
        if any(a["plan"] for a in tried2) or not tried:
            regions, candidates, tried = regions2, candidates2, tried2
            inter.regions, inter.needle_completed, inter.stereo_filled = regions, completed, filled
            inter.needle_source = "photometric+stereo"
    if not candidates:
        # only now ask the paper's rule why nothing qualified
        target = segment.select_target(regions, rank_model, heights=heights_px, max_area=area_cap)
        inter.target = target
        why = target.reason if not target else "the regions that qualify are longer than the part"
        result.reason = f"no target region: {why}"
        timings["latency"] = time.perf_counter() - t_start
        return result
    chosen = _chosen(tried)
    timings["latency"] = time.perf_counter() - t_start
    target = chosen["target"]
    if chosen.get("model") is not None:  # the class recognised in a mix
        result.model = chosen["model"].spec()
        inter.model = chosen["model"]
    inter.target, inter.needle_target, inter.egi = target, chosen["needle"], chosen["egi"]
    inter.attitude, inter.plan = chosen["attitude"], chosen["plan"]
    inter.targets_tried = [a["target"].label for a in tried]
    result.target = Target(
        label=int(target.label),
        area_px=int(target.area),
        euler_number=int(target.euler_number),
        centroid_uv=(float(target.centroid[0]), float(target.centroid[1])),
        bbox=tuple(int(b) for b in target.bbox),
        rank=tried.index(chosen) + 1,
        tried=len(tried),
        needle=inter.needle_source,
    )
    attitude = chosen["attitude"]
    if attitude is not None and attitude:
        result.attitude = Attitude(
            rotation_camera=np.asarray(attitude.rotation, dtype=np.float64),
            rotation_world=cam_p.pose.rotation.T @ attitude.rotation,
            score=float(attitude.score),
        )
    gp = chosen["plan"]
    if gp is not None:
        if gp.pose is not None:
            result.pose = gp.pose.to_dict()
        clear = np.asarray(gp.scored.clearance) if gp.scored is not None else np.zeros(0)
        result.candidates = {"scored": int(clear.size), "collision_free": int(np.sum(clear > 0))}
    if gp is None or not gp:
        result.reason = chosen["reason"] + (f" (and on {len(tried) - 1} more target regions)" if len(tried) > 1 else "")
        return result
    result.ok = True
    result.grasp = gp.best
    base = (calibration or {}).get("robot", {}).get("world_from_base")
    result.robot = robot_targets(
        gp.best.to_dict(), world_from_base=base, camera=scene.cameras["photometric"].pose, config=cfg.robot
    )
    return result


def _targets(
    needle: NeedleMap,
    model: PartModel | None,
    heights_px: np.ndarray,
    area_cap: int,
    cfg: Config,
    other_source: np.ndarray | None = None,
) -> tuple[segment.Regions, list]:
    """The needle map's regions and the target candidates among them, best first; ``other_source`` marks
    the pixels whose normals stereo gave."""
    regions = segment.segment(
        needle,
        max_turn_deg=cfg.segment.max_turn_deg,
        min_area=cfg.segment.min_area,
        other_source=other_source,
        seam_turn_deg=cfg.segment.seam_turn_deg,
    )
    candidates = segment.rank_targets(
        regions, model, heights=heights_px, max_area=area_cap, fallback_area=int(cfg.segment.fallback_area * area_cap)
    )
    return regions, candidates


@dataclasses.dataclass(frozen=True)
class _Context:
    """What every attempt on a target region shares."""

    images: np.ndarray
    tables: Tables
    camera: Camera
    elevation: ElevationMap
    model: PartModel
    protos: egi_mod.PrototypeTable
    cfg: Config
    timings: dict[str, float]
    say: Progress
    exclude: tuple = ()
    settle: _Settle | None = None
    # every target is settled by the surface fit (else only fallbacks, attitude.fallback_fit_cost)
    fit_all: bool = False
    # the surface point each photometric pixel sees, from stereo's heights (the detailed pass's near lights)
    points: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class _Settle:
    """What the surface fit of a target needs (:func:`binpick.pipeline.part_fit.settle_part`)."""

    catalogue: dict
    regions: segment.Regions
    heights: np.ndarray
    foreground: np.ndarray
    walls: np.ndarray | None = None


def _surface_fit(cfg: Config, catalogue: list[PartModel]) -> bool:
    mode = cfg.attitude.surface_fit
    if mode != "auto":
        return mode == "on"
    return len(catalogue) > 1 or catalogue[0].name not in ("torus", "sphere")


def _try_targets(candidates: list, needle: NeedleMap, completion: NeedleMap | None, ctx: _Context) -> list[dict]:
    """Attempt the candidates in turn, up to ``segment.max_targets``, until one has a grasp plan whose best
    grasp has at least ``grasp.min_clearance`` of finger clearance (:func:`_chosen` takes among them)."""
    tried: list[dict] = []
    least = ctx.cfg.grasp.min_clearance
    for k, cand in enumerate(candidates[: max(1, ctx.cfg.segment.max_targets)]):
        attempt = _attempt(cand, needle, completion, ctx)
        tried.append(attempt)
        plan = attempt["plan"]
        if plan and plan.best.clearance >= least:
            break
        if plan:
            ctx.say(f"target {k + 1}: its best grasp clears by {plan.best.clearance:.1f} mm (< {least}); "
                    "trying the next region")
        else:
            ctx.say(f"target {k + 1}: {attempt['reason']}; trying the next region")
    return tried


def _chosen(tried: list[dict]) -> dict:
    """The attempt whose grasp has the most finger clearance (the first of equal ones); the first attempt
    when none has a grasp."""
    planned = [a for a in tried if a["plan"]]
    return max(planned, key=lambda a: a["plan"].best.clearance) if planned else tried[0]


def _attempt(target, needle: NeedleMap, completion: NeedleMap | None, ctx: _Context) -> dict:
    """The detailed needle map, the attitude and the grasp plan for one candidate target region.

    ``needle`` is photometric stereo's map. With a ``completion`` (the map completed by stereo), the
    target's pixels that the detailed pass leaves unsolved keep the completion's normals.
    """

    images, cfg, say, camera, model = ctx.images, ctx.cfg, ctx.say, ctx.camera, ctx.model

    def add(stage: str, t0: float) -> None:
        ctx.timings[stage] = ctx.timings.get(stage, 0.0) + time.perf_counter() - t0

    base = completion if completion is not None else needle
    out: dict = {"target": target, "needle": base, "egi": None, "attitude": None, "plan": None, "reason": ""}
    say("detailed needle map")
    t0 = time.perf_counter()
    # a region that stereo alone found may hold no pixel lit by all three lights: nothing to refine
    if cfg.photometric.refine and (target.mask & needle.valid).any():
        out["needle"] = ctx.tables.photometric.refine(images, target.mask).apply(
            images, mask=target.mask, points=ctx.points
        )
        if completion is not None:  # the detailed map masks all but the target: only its pixels are filled
            out["needle"] = complete_needle_map(out["needle"], completion.normals)[0]
    add("detailed_needle_map", t0)
    say("EGI matching")
    t0 = time.perf_counter()
    out["egi"] = egi_mod.histogram(out["needle"], target.mask, camera=camera)
    attitude = out["attitude"] = egi_mod.match(out["egi"], ctx.protos)
    add("egi", t0)
    if not attitude:
        out["reason"] = f"no attitude: {attitude.reason}"
        return out
    low = attitude.score < cfg.segment.min_score
    refused = f"the region does not look like the part: EGI match score {attitude.score:.2f} < {cfg.segment.min_score}"
    # a fallback (another Euler number than the part's) may show too little of the part for its EGI: the
    # surface fit decides, when asked to; a part whose silhouette has no fixed Euler number has no fallback
    # targets, and its fit decides whenever the surface fit is on
    other = target.euler_number != model.euler_number if model.euler_number is not None else ctx.fit_all
    fallback = ctx.settle is not None and cfg.attitude.fallback_fit_cost > 0 and other
    if low and not fallback:
        out["reason"] = refused
        return out
    pose = None
    if ctx.settle is not None and (ctx.fit_all or fallback):
        say("surface fit")
        t0 = time.perf_counter()
        st = ctx.settle
        settled = settle_part(
            target, st.regions, out["needle"], st.heights, st.foreground, camera, st.catalogue,
            max_step=cfg.attitude.max_step, floor_height=cfg.segment.floor_height, seen=base,
            walls=st.walls, face_settle=cfg.attitude.face_settle,
        )
        add("surface_fit", t0)
        # a pose comes with a fit (settle_part)
        fit = settled.recognition.fit if settled.pose is not None else None
        if low and (fit is None or fit.cost > cfg.attitude.fallback_fit_cost):
            most = cfg.attitude.fallback_fit_cost
            fitted = f"its surface fit costs {fit.cost:.1f} mm² (at most {most})" if fit else "no surface fit holds"
            out["reason"] = f"{refused}, and {fitted}"
            return out
        if settled.pose is not None:
            model, pose, attitude = settled.model, settled.pose, settled.attitude
            out.update(egi=settled.egi, attitude=attitude, model=model, grown=settled.target)
    say("grasp planning")
    t0 = time.perf_counter()
    gp = out["plan"] = grasp_mod.plan(
        target,
        attitude,
        ctx.elevation,
        model,
        _gripper(cfg),
        strategy=_strategy(cfg, model),
        camera=camera,
        pose=pose,
        friction=cfg.grasp.friction,
        exclude=ctx.exclude,
    )
    add("grasp", t0)
    if not gp:
        out["reason"] = f"no collision-free grasp: {gp.reason}"
    return out

"""``binpick bench photometric``: the lookup table beside least squares (Woodham 1980), in one run.

Cases
-----
``diligent/ball``, ``diligent/cat``
    DiLiGenT, three lights (048, 049, 096): the table calibrated on the *other* object (albedo-free,
    the pipeline's mode; ``supersample=2`` as :func:`~binpick.photometric.calibrate_sphere`), applied
    to this one, against least squares with DiLiGenT's lights. ``valid_pct`` is the share of the
    pixels lit by all three lights that each method solves: the true normal faces every light and
    no image is below a quarter of the brightness that the pixel's brightest-per-cosine light and
    the true normal predict (a cast shadow's). ``valid_object_pct`` is the share of the whole object.
    ``median_deg`` and ``mean_deg`` are over the lit pixels that both methods solve.
``speed/640x480``, ``speed/2048x1536``
    ``mpx_per_s`` of ``table.apply`` (the pipeline's mode; ``table_near`` with a per-pixel near-light
    map) and of ``least_squares``, best of 30 runs taken in turn (one of each method, then again), one core.
``detail/640x480``
    ``seconds`` of the detailed pass over one target region of ~10k pixels: ``table.refine`` then
    ``apply`` inside the region, against ``least_squares`` inside it.
``sim/matte``, ``sim/glossy``
    The first rendered pile of each material (:mod:`binpick.bench.scenes`), on the ideal rig: the table
    as the pipeline calibrates it (:func:`binpick.pipeline.calibrate_photometric`) against least squares
    with the scene's true light directions. Errors and ``valid_pct`` over the parts' pixels not in a
    true shadow under any light (mutual illumination included). ``precision``, ``recall``, ``f1``: the
    flags (shadow or impossible) against the true shadow-or-interreflection pixels (interreflected
    light at least 2 % of the direct under any light); ``precision_shadow``: the share of the flags
    that are true shadows.
``sim/realistic/matte``, ``sim/realistic/glossy``
    The same piles under the ``realistic`` rig (:func:`binpick.sim.rig.resolve_preset`: near lamps,
    vignetting, response curve, calibration exposure and sphere albedo off, three spheres off-centre,
    8 or 12 bits), the table as the pipeline calibrates it and given the surface points of the heights
    that the pipeline's stereo branch measures (as in its detailed pass; ``table_plane`` without them, as
    in its first pass), against least squares on the linearised images with lights fitted
    (:func:`~binpick.photometric.estimate_lights`) on the calibration sphere nearest the image's centre.
``sim/<...>/interreflection10``
    Errors and detection with a looser truth: true shadows, or interreflected light more than 10 % of the
    pixel's brightness under any light, are left out and are the flags' truth.
``sim/<...>/direct``
    The same with interreflected light above 2 % left out: the pixels lit only by the lamps (in a pile,
    about a tenth of the parts' lit pixels).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.bench import record
from binpick.bench.data import find_data, missing_note
from binpick.io.scene import PHOTOMETRIC_ROLES, Scene
from binpick.photometric import (
    LookupTable,
    NeedleMap,
    Reason,
    angular_error,
    calibrate,
    calibrate_sphere,
    estimate_lights,
    find_spheres,
    least_squares,
    points_at_heights,
)
from binpick.photometric.response import linearise

__all__ = [
    "diligent_folder", "diligent_lit", "first_piles", "realistic_specs", "records", "scene_records", "sim_records",
]

BENCH = "photometric"
SPEED_SIZES = ((640, 480), (2048, 1536))
_DETECTED = (Reason.SHADOW, Reason.IMPOSSIBLE)


def first_piles(*, quick: bool = False) -> list:
    """The ``sim/matte`` and ``sim/glossy`` scenes: the bench's first pile of each material."""
    from binpick.bench.scenes import bench_specs

    out, seen = [], set()
    for spec in bench_specs(quick=quick):
        if spec.kind == "pile" and spec.material not in seen:
            seen.add(spec.material)
            out.append(spec)
    return out


def realistic_specs(*, quick: bool = False) -> list:
    """The ``sim/realistic/...`` scenes: :func:`first_piles` under the realistic rig."""
    from binpick.bench.scenes import SceneSpec

    return [SceneSpec(s.kind, s.material, s.seed, s.n_objects, s.model, s.width, s.height, s.spp, s.noise,
                      {**s.rig, "preset": "realistic"}) for s in first_piles(quick=quick)]


def records(*, quick: bool = False) -> Iterator[dict]:
    """Yield the benchmark's figures (docs/architecture.md, Benchmarks); ``quick`` times fewer repeats."""
    root = diligent_folder()
    if root is None:
        print(missing_note("diligent"), file=sys.stderr)
    else:
        yield from _diligent(root)
    for w, h in SPEED_SIZES:
        yield from _speed(w, h, repeats=3 if quick else 30)
    yield from _detail(640, 480, repeats=3 if quick else 30)
    from binpick.bench.scenes import scenes

    # the first pile of each material only: a scene is rendered when it is reached
    for spec, scene in scenes(specs=first_piles(quick=quick)):
        yield from scene_records(scene, f"sim/{spec.material}")
    for spec, scene in scenes(specs=realistic_specs(quick=quick)):
        yield from scene_records(scene, f"sim/realistic/{spec.material}")


def diligent_folder() -> Path | None:
    """The folder holding ``ballPNG`` and ``catPNG`` (see :mod:`binpick.bench.data`), or None."""
    return find_data("diligent", needs=("ballPNG", "catPNG"))


def sim_records(
    case: str,
    images: ArrayLike,
    table: LookupTable,
    normals: ArrayLike,
    shadow: ArrayLike,
    interreflection: ArrayLike,
    *,
    lights: ArrayLike,
    mask: ArrayLike | None = None,
    linear: ArrayLike | None = None,
    score_interreflection: bool = True,
    points: ArrayLike | None = None,
) -> list[dict]:
    """Figures of one simulated scene: the table against least squares, and the flags' detection.

    Parameters
    ----------
    case : str
        ``'sim/matte'``, ``'sim/realistic/glossy'``... (any name is recorded as given).
    images : (3, H, W) array_like
        The scene under the three lights, as read.
    table : LookupTable
        The table to score.
    normals : (H, W, 3) array_like
        True normals, camera frame; NaN where there is no surface.
    shadow : (H, W) or (3, H, W) array_like of bool
        True shadow (any light, attached or cast).
    interreflection : (H, W) array_like of bool
        Pixels whose brightness mutual illumination changes appreciably: the flags' truth with ``shadow``.
    lights : (3, 3) array_like
        Light vectors for least squares.
    mask : (H, W) array_like of bool, optional
        Pixels to score; by default wherever ``normals`` is finite.
    linear : (3, H, W) array_like, optional
        The images linearised, for least squares (default ``images``).
    score_interreflection : bool
        Score the errors over the interreflection pixels too (False leaves them out).
    points : (H, W, 3) array_like, optional
        The surface points that the table's ``apply`` takes (near lights: stereo's); the table without
        them is then scored too, as method ``table_plane``.

    Returns
    -------
    list of dict
        ``median_deg``, ``mean_deg``, ``valid_pct`` (over the scored pixels not in a true shadow, errors
        where both methods solve), and ``precision``, ``recall``, ``f1``, ``precision_shadow`` of the
        flags, for methods ``table`` and ``least_squares``.
    """
    truth = np.asarray(normals, dtype=np.float64)
    where = np.isfinite(truth).all(-1) if mask is None else np.asarray(mask, dtype=bool)
    sh = np.asarray(shadow, dtype=bool)
    sh = sh.any(0) if sh.ndim == 3 else sh
    bad = sh | np.asarray(interreflection, dtype=bool)
    maps = {"table": table.apply(images, points=points),
            "least_squares": least_squares(images if linear is None else linear, lights, dark=table.dark)}
    if points is not None:
        maps["table_plane"] = table.apply(images)
    out = _error_records(case, maps, truth, where & ~(sh if score_interreflection else bad))
    for method, nm in maps.items():
        flagged = np.isin(nm.reason, _DETECTED) & where
        tp = float((flagged & bad).sum())
        precision = tp / max(float(flagged.sum()), 1.0)
        recall = tp / max(float((bad & where).sum()), 1.0)
        f1 = 2 * precision * recall / max(precision + recall, 1e-12)
        shadow_precision = float((flagged & sh).sum()) / max(float(flagged.sum()), 1.0)
        scores = (("precision", precision), ("recall", recall), ("f1", f1), ("precision_shadow", shadow_precision))
        out += [record(BENCH, case, method, m, v) for m, v in scores]
    return out


def scene_records(scene: Scene, case: str) -> list[dict]:
    """:func:`sim_records` of a rendered scene (``case``), with interreflection above 10 % of the
    brightness left out (``case + '/interreflection10'``), and with any above 2 % left out
    (``case + '/direct'``: the few pixels lit only by the lamps).

    The table is the pipeline's (:func:`binpick.pipeline.calibrate_photometric`); under near lights it is
    given the surface points of the heights that the pipeline's stereo branch measures
    (:func:`binpick.pipeline.run.stereo_elevation`, :func:`binpick.pipeline.run.pixel_heights`), as in
    the pipeline's detailed pass, and is scored without them too (``table_plane``). Least squares takes
    the scene's true light directions under distant lights, and under near lights the lights fitted on
    the calibration sphere nearest the image's centre, on the images linearised by the bundle's response.

    Parameters
    ----------
    scene : Scene
        From :func:`binpick.sim.make_scene`: photometric images, the calibration spheres, and truth.
    case : str
        E.g. ``'sim/matte'``.

    Returns
    -------
    list of dict
        Both cases' figures (see :func:`sim_records`), scored over the parts' pixels.
    """
    from binpick.pipeline import calibrate_photometric

    t = scene.truth
    images = scene.stack(PHOTOMETRIC_ROLES)
    table = calibrate_photometric(scene)
    linear = linearise(images, table.response_gamma, table.white_level, integer=True)
    points = None
    if any(light.get("kind") == "near" for light in scene.lights):
        lights = _fitted_lights(scene, table)
        points = _stereo_points(scene, table)
    else:
        lights = np.array([light["direction"] for light in scene.lights], dtype=np.float64)
    common = {
        "images": images, "table": table, "linear": linear, "lights": lights, "points": points,
        "normals": t["photometric/normals"], "shadow": t["photometric/shadow"],
        "mask": t["photometric/instances"] > 0,
    }
    inter2 = np.asarray(t["photometric/interreflection"], dtype=bool).any(0)
    inter10 = (np.asarray(t["photometric/indirect_fraction"], dtype=np.float32) > 0.1).any(0)
    return [
        *sim_records(case, interreflection=inter2, **common),
        *sim_records(f"{case}/interreflection10", interreflection=inter10, score_interreflection=False, **common),
        *sim_records(f"{case}/direct", interreflection=inter2, score_interreflection=False, **common),
    ]


def _stereo_points(scene: Scene, table: LookupTable) -> NDArray[np.float64]:
    """The surface point each photometric pixel sees, from the heights the pipeline's stereo branch measures."""
    from binpick.pipeline import Config, Tables, calibrate_stereo
    from binpick.pipeline.run import pixel_heights, stereo_elevation

    cam = scene.cameras["photometric"]
    _, elevation, _, _ = stereo_elevation(scene, Tables(table, calibrate_stereo(scene)), Config())
    return points_at_heights(cam, pixel_heights(cam, elevation))


def _fitted_lights(scene: Scene, table: LookupTable) -> NDArray[np.float64]:
    """Least squares' lights: fitted on the calibration sphere nearest the image's centre, linearised images."""
    cam = scene.cameras["photometric"]
    sphere = linearise(scene.stack(f"calibration/photometric/{k}" for k in range(3)), table.response_gamma,
                       table.white_level, integer=True)
    fits = find_spheres(sphere, camera=cam)
    fit = min(fits, key=lambda f: float(np.hypot(f.center[0] - cam.cx, f.center[1] - cam.cy)))
    h, w = sphere.shape[1:]
    nmap, on = fit.normal_map((h, w))
    return estimate_lights(sphere, normals=np.where(on[..., None], nmap, 0.0), mask=fit.inner_mask((h, w)) & on).vectors


def _error_records(case: str, maps: dict[str, NeedleMap], truth: NDArray, where: NDArray[np.bool_]) -> list[dict]:
    both = where.copy()
    for nm in maps.values():
        both &= nm.valid
    out = []
    for method, nm in maps.items():
        e = np.degrees(angular_error(nm.normals, truth))[both]
        med, mean = (float(np.median(e)), float(e.mean())) if e.size else (float("nan"), float("nan"))
        out += [
            record(BENCH, case, method, "median_deg", med),
            record(BENCH, case, method, "mean_deg", mean),
            record(BENCH, case, method, "valid_pct", 100.0 * float(nm.valid[where].mean())),
        ]
    return out


def _diligent(root: Path) -> Iterator[dict]:
    from binpick.io.diligent import load_diligent

    ball, cat = load_diligent(root / "ballPNG"), load_diligent(root / "catPNG")
    for obj, other in ((ball, cat), (cat, ball)):
        table = calibrate(other.images, other.normals, other.mask, mode="albedo_free", supersample=2)
        maps = {
            "table": table.apply(obj.images, mask=obj.mask),
            "least_squares": least_squares(obj.images, obj.lights, mask=obj.mask),
        }
        case = f"diligent/{obj.name.removesuffix('PNG')}"
        yield from _error_records(case, maps, obj.normals, diligent_lit(obj.images, obj.normals, obj.lights, obj.mask))
        for method, nm in maps.items():
            yield record(BENCH, case, method, "valid_object_pct", 100.0 * float(nm.valid[obj.mask].mean()))


def diligent_lit(images: ArrayLike, normals: ArrayLike, lights: ArrayLike, mask: ArrayLike) -> NDArray[np.bool_]:
    """``(H, W)`` pixels lit by all three lights: the true normal faces each, and no image falls below a
    quarter of what the true normal and the pixel's largest brightness per cosine predict (a cast shadow)."""
    imgs = np.asarray(images, dtype=np.float64)
    cos = np.moveaxis(np.nan_to_num(np.asarray(normals, dtype=np.float64)) @ np.asarray(lights, dtype=np.float64).T,
                      -1, 0)
    faces = (cos > 0).all(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        albedo = np.where(cos > 0.05, imgs / cos, 0.0).max(0)
    return np.asarray(mask, dtype=bool) & faces & (imgs >= 0.25 * albedo * cos).all(0)


def _speed(w: int, h: int, *, repeats: int) -> Iterator[dict]:
    from binpick.pipeline import Config

    scene, sphere, lights = _speed_scene(w, h)
    table = calibrate_sphere(sphere, mode=Config().photometric.mode)  # type: ignore[arg-type]
    near = replace(table, transform=_near_maps(w, h), fine=None)
    runs: dict[str, Callable[[], object]] = {
        "table": lambda: table.apply(scene),
        "table_near": lambda: near.apply(scene),
        "least_squares": lambda: least_squares(scene, lights),
    }
    for method, best in _best_seconds(runs, repeats).items():
        yield record(BENCH, f"speed/{w}x{h}", method, "mpx_per_s", w * h / 1e6 / best)


def _detail(w: int, h: int, *, repeats: int) -> Iterator[dict]:
    """The detailed pass over one region (a sphere of the speed scene), table against least squares."""
    from binpick.pipeline import Config

    scene, sphere, lights = _speed_scene(w, h)
    table = calibrate_sphere(sphere, mode=Config().photometric.mode)  # type: ignore[arg-type]
    v, u = np.mgrid[0:h, 0:w]
    region = np.hypot(u - w / 2, v - h / 2) < np.sqrt(10000 / np.pi)
    runs: dict[str, Callable[[], object]] = {
        "table": lambda: table.refine(scene, region).apply(scene, mask=region),
        "least_squares": lambda: least_squares(scene, lights, mask=region),
    }
    for method, best in _best_seconds(runs, repeats).items():
        yield record(BENCH, f"detail/{w}x{h}", method, "seconds", best)


def _near_maps(w: int, h: int) -> NDArray[np.float32]:
    """Per-pixel 3 × 3 maps of the size of a near-light table's (their values do not change the time)."""
    rng = np.random.default_rng(1)
    m = np.tile(np.eye(3, dtype=np.float32).reshape(9, 1), (1, w * h))
    return (m + rng.normal(0, 0.01, m.shape)).astype(np.float32)


def _best_seconds(runs: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Each run's best time of ``repeats``, the runs taken in turn: this machine's speed drifts by tens of
    per cent over seconds, which would fall on one method if each ran its repeats in a row."""
    for fn in runs.values():
        fn()  # compile and warm the caches
    best = dict.fromkeys(runs, np.inf)
    for _ in range(repeats):
        for method, fn in runs.items():
            t0 = time.perf_counter()
            fn()
            best[method] = min(best[method], time.perf_counter() - t0)
    return best


def _speed_scene(w: int, h: int) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]]:
    """Lambertian spheres of several sizes on a grey floor, and a calibration sphere, 8-bit-like noise."""
    rng = np.random.default_rng(0)
    z, az = np.radians(30.0), np.radians([0.0, 120.0, 240.0])
    lights = np.stack([np.sin(z) * np.cos(az), np.sin(z) * np.sin(az), -np.cos(z) * np.ones(3)], 1)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)

    def render(spheres: list[tuple[float, float, float]], floor: float) -> NDArray[np.float32]:
        n = np.zeros((h, w, 3), np.float32)
        n[..., 2] = -1
        alb = np.full((h, w), floor, np.float32)
        for cu, cv, r in spheres:
            x, y = (u - cu) / r, (v - cv) / r
            inside = x * x + y * y < 1
            n[inside] = np.stack([x[inside], y[inside], -np.sqrt(1 - x[inside] ** 2 - y[inside] ** 2)], 1)
            alb[inside] = 0.8
        img = np.clip(np.einsum("hwc,kc->khw", n, lights.astype(np.float32)), 0, None) * alb
        return np.clip(img + rng.normal(0, 0.002, img.shape).astype(np.float32), 0, 1).astype(np.float32)

    r0 = min(w, h) / 10
    spheres = [
        (float(rng.uniform(r, w - r)), float(rng.uniform(r, h - r)), float(r))
        for r in r0 * rng.uniform(0.5, 1.5, 30)
    ]
    calib = render([((w - 1) / 2, (h - 1) / 2, 0.4 * min(w, h))], 0.0)
    return render(spheres, 0.6), calib, lights

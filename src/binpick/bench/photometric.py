"""``binpick bench photometric``: the lookup table beside least squares (Woodham 1980), in one run.

Cases
-----
``diligent/ball``, ``diligent/cat``
    DiLiGenT, three lights (048, 049, 096): the table calibrated on the *other* object, applied to
    this one, against least squares with DiLiGenT's lights. The two objects differ in albedo, so
    the table is the albedo-free one. ``median_deg`` and ``mean_deg`` are over the object's pixels
    that both methods solve; ``valid_pct`` is the share of the object each method solves.
``speed/640x480``, ``speed/2048x1536``
    ``mpx_per_s`` of ``table.apply`` and of ``least_squares``, best of several runs, one core.
``sim/matte``, ``sim/glossy``
    :func:`scene_records` on the first rendered pile of each material (:mod:`binpick.bench.scenes`):
    :func:`sim_records` with the table in the pipeline's mode (``Config().photometric.mode``) against
    least squares with the scene's true light directions, scored over the parts' pixels. "Bad" pixels,
    left out of the angular errors and the truth of the detection figures, are those in a true shadow
    under any light or in the simulator's interreflection mask (interreflected light at least 2 % of
    the direct light under any light) -- which, in a bin, covers most of the parts.
``sim/matte/interreflection10``, ``sim/glossy/interreflection10``
    The same scene with the looser mask: a true shadow, or interreflected light more than 10 % of the
    pixel's brightness (``truth['photometric/indirect_fraction'] > 0.1``) under any light.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.bench import record
from binpick.bench.data import find_data, missing_note
from binpick.geometry import Camera
from binpick.io.scene import PHOTOMETRIC_ROLES, Scene
from binpick.photometric import (
    NeedleMap,
    Reason,
    angular_error,
    calibrate,
    calibrate_sphere,
    estimate_lights,
    least_squares,
)

__all__ = ["diligent_folder", "records", "scene_records", "sim_records"]

BENCH = "photometric"
SPEED_SIZES = ((640, 480), (2048, 1536))
_DETECTED = (Reason.SHADOW, Reason.IMPOSSIBLE)


def records(*, quick: bool = False) -> Iterator[dict]:
    """Yield the benchmark's figures (docs/architecture.md, Benchmarks); ``quick`` times fewer repeats."""
    root = diligent_folder()
    if root is None:
        print(missing_note("diligent"), file=sys.stderr)
    else:
        yield from _diligent(root)
    for w, h in SPEED_SIZES:
        yield from _speed(w, h, repeats=3 if quick else 10)
    from binpick.bench.scenes import scenes

    done: set[str] = set()
    for spec, scene in scenes(quick=quick, kind="pile"):
        if spec.material not in done:
            done.add(spec.material)
            yield from scene_records(scene, f"sim/{spec.material}")


def diligent_folder() -> Path | None:
    """The folder holding ``ballPNG`` and ``catPNG`` (see :mod:`binpick.bench.data`), or None."""
    return find_data("diligent", needs=("ballPNG", "catPNG"))


def sim_records(
    case: str,
    images: ArrayLike,
    sphere_images: ArrayLike,
    normals: ArrayLike,
    shadow: ArrayLike,
    interreflection: ArrayLike,
    *,
    mask: ArrayLike | None = None,
    camera: Camera | None = None,
    lights: ArrayLike | None = None,
    mode: str = "brightness",
) -> list[dict]:
    """Figures of one simulated scene: the table against least squares, and impossible-triple detection.

    Parameters
    ----------
    case : str
        ``'sim/matte'`` or ``'sim/glossy'`` (any name is recorded as given).
    images : (3, H, W) array_like
        The scene under the three lights.
    sphere_images : (3, H, W) array_like
        The calibration sphere (same material) under the same lights and camera.
    normals : (H, W, 3) array_like
        True normals, camera frame; NaN where there is no surface.
    shadow : (H, W) or (3, H, W) array_like of bool
        True shadow (any light, attached or cast).
    interreflection : (H, W) array_like of bool
        Pixels whose brightness mutual illumination changes appreciably.
    mask : (H, W) array_like of bool, optional
        Pixels to score; by default wherever ``normals`` is finite.
    camera : Camera, optional
        For the perspective-correct calibration sphere.
    lights : (3, 3) array_like, optional
        Light vectors for least squares; by default estimated from the sphere.
    mode : {'brightness', 'albedo_free'}
        The table's kind (:func:`~binpick.photometric.calibrate_sphere`).

    Returns
    -------
    list of dict
        ``median_deg``, ``mean_deg`` (over true well-lit pixels both methods solve), and
        ``precision``, ``recall``, ``f1`` of flagging (shadow or impossible) against the true
        shadow-or-interreflection pixels, for methods ``table`` and ``least_squares``.
    """
    truth = np.asarray(normals, dtype=np.float64)
    where = np.isfinite(truth).all(-1) if mask is None else np.asarray(mask, dtype=bool)
    sh = np.asarray(shadow, dtype=bool)
    bad = (sh.any(0) if sh.ndim == 3 else sh) | np.asarray(interreflection, dtype=bool)
    table = calibrate_sphere(sphere_images, camera=camera, mode=mode)  # type: ignore[arg-type]
    lv = estimate_lights(sphere_images, camera=camera).vectors if lights is None else lights
    maps = {"table": table.apply(images), "least_squares": least_squares(images, lv, dark=table.dark)}
    out = _error_records(case, maps, truth, where & ~bad)
    for method, nm in maps.items():
        flagged = np.isin(nm.reason, _DETECTED)
        tp = float((flagged & bad & where).sum())
        precision = tp / max(float((flagged & where).sum()), 1.0)
        recall = tp / max(float((bad & where).sum()), 1.0)
        f1 = 2 * precision * recall / max(precision + recall, 1e-12)
        scores = (("precision", precision), ("recall", recall), ("f1", f1))
        out += [record(BENCH, case, method, m, v) for m, v in scores]
    return out


def scene_records(scene: Scene, case: str) -> list[dict]:
    """:func:`sim_records` of a rendered scene, under the simulator's 2 % interreflection mask (``case``) and
    under interreflection above 10 % of the brightness (``case + '/interreflection10'``).

    Parameters
    ----------
    scene : Scene
        From :func:`binpick.sim.make_scene`: photometric images, the calibration sphere, and truth.
    case : str
        E.g. ``'sim/matte'``.

    Returns
    -------
    list of dict
        Both cases' figures (see :func:`sim_records`), scored over the parts' pixels.
    """
    from binpick.pipeline import Config

    t = scene.truth
    common = {
        "images": scene.stack(PHOTOMETRIC_ROLES),
        "sphere_images": scene.stack(f"calibration/photometric/{k}" for k in range(3)),
        "normals": t["photometric/normals"],
        "shadow": t["photometric/shadow"],
        "mask": t["photometric/instances"] > 0,
        "camera": scene.cameras["photometric"],
        "lights": np.array([light["direction"] for light in scene.lights], dtype=np.float64),
        "mode": Config().photometric.mode,
    }
    inter2 = np.asarray(t["photometric/interreflection"], dtype=bool).any(0)
    inter10 = (np.asarray(t["photometric/indirect_fraction"], dtype=np.float32) > 0.1).any(0)
    return [
        *sim_records(case, interreflection=inter2, **common),
        *sim_records(f"{case}/interreflection10", interreflection=inter10, **common),
    ]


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
        table = calibrate(other.images, other.normals, other.mask, mode="albedo_free")
        maps = {
            "table": table.apply(obj.images, mask=obj.mask),
            "least_squares": least_squares(obj.images, obj.lights, mask=obj.mask),
        }
        yield from _error_records(f"diligent/{obj.name.removesuffix('PNG')}", maps, obj.normals, obj.mask)


def _speed(w: int, h: int, *, repeats: int) -> Iterator[dict]:
    scene, sphere, lights = _speed_scene(w, h)
    table = calibrate_sphere(sphere)
    runs: dict[str, Callable[[], object]] = {
        "table": lambda: table.apply(scene),
        "least_squares": lambda: least_squares(scene, lights),
    }
    for method, fn in runs.items():
        fn()  # compile and warm the caches
        best = min(_seconds(fn) for _ in range(repeats))
        yield record(BENCH, f"speed/{w}x{h}", method, "mpx_per_s", w * h / 1e6 / best)


def _seconds(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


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

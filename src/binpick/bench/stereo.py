"""``binpick bench stereo``: PRISM beside OpenCV's StereoBM and StereoSGBM, in the same run.

Cases
-----
``middlebury/tsukuba``, ``middlebury/venus``
    Real pairs (Scharstein and Szeliski 2002): bad-2 (% of non-occluded pixels with known truth whose
    disparity is off by more than 2 px, pixels with no estimate counted bad), valid share and seconds.
    Skipped, with a note on stderr, when the shared data folder is absent.
``speed/640x480/d128``
    Seconds (best of five) for a dense 640 × 480 pair with 128 disparities, a random texture warped
    by a smooth disparity field, and bad-2 against that field (every left pixel whose point the right
    image holds: a slanted surface seen by both cameras, without occlusions).
``sim/pile``, ``sim/pile/dots``, ``sim/pile/speckle``, ``sim/pile/none``
    One rendered pile of ten matte tori (:mod:`binpick.bench.scenes`) under each projector of
    ``RigSettings.projector`` (``sim/pile``: the paper's random texture): :func:`pile_records` with PRISM
    on the raw pair (vertical search 1 px, its height tables from the scene's calibration plates, the
    pipeline's disparity range) and the peers on the pair rectified from the true camera models
    (:class:`Rectification`), their disparities mapped back to the raw left image. Truth: the true
    disparity and world height of every left pixel whose surface point the right camera sees.

Methods: ``prism`` (``binpick.prism.match`` defaults, the semi-global method the pipeline calls,
``vertical_range=0`` on rectified pairs like the peers), ``prism_bin`` (``sim/...`` only: the same with the
bin's disparity as ``background``, :func:`binpick.prism.bin_disparity`, as the pipeline calls it),
``prism_rounds`` and ``prism_rounds_bin`` (the same two with ``method='rounds'``), ``opencv_bm`` (block 15)
and ``opencv_sgbm`` (block 5,
P1 = 8·25, P2 = 32·25, uniqueness 10, speckle 100/2, LR 1).
All methods run on the same 8-bit images; times include everything each method does, but not the
calibrations they are given (PRISM's height tables, ``prism_bin``'s bin disparity: made once per rig).
Every case's ``seconds`` are followed by ``time_ratio_sgbm``: each method's time over StereoSGBM's in the
run. Each timed call starts after 20 ms idle, so that no method is timed beside the threads of the one
before (``_SETTLE_S``).
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from itertools import chain
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.bench import record
from binpick.bench.data import find_data, missing_note
from binpick.geometry import Camera
from binpick.io.scene import Scene
from binpick.prism import HeightTable, bin_disparity, match, search_range

__all__ = [
    "Rectification", "bad2_pct", "opencv_bm", "opencv_sgbm", "pile_records", "records", "scene_records",
    "true_disparity",
]

BENCH = "stereo"
_ON_RECTIFIED = ("opencv_bm", "opencv_sgbm")  # given the cameras, on the rectified pair
_T = TypeVar("_T")


def _to_u8(*images: ArrayLike) -> list[NDArray[np.uint8]]:
    """The images on one common 8-bit scale (OpenCV's matchers take 8-bit input)."""
    if all(np.asarray(a).dtype == np.uint8 for a in images):  # before any conversion: it is in the peers' time
        return [np.asarray(a, dtype=np.uint8) for a in images]
    arrs = [np.asarray(a, dtype=np.float64) for a in images]
    lo = min(float(a.min()) for a in arrs)
    hi = max(float(a.max()) for a in arrs)
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    return [np.clip((a - lo) * scale, 0, 255).astype(np.uint8) for a in arrs]


def _num_disparities(min_disparity: int, max_disparity: int) -> int:
    return int(16 * np.ceil((max_disparity - min_disparity + 1) / 16))


def opencv_bm(left: ArrayLike, right: ArrayLike, *, min_disparity: int, max_disparity: int) -> NDArray[np.float32]:
    """OpenCV StereoBM disparity (block 15), NaN where it gives none."""
    lu, ru = _to_u8(left, right)
    bm = cv2.StereoBM_create(_num_disparities(min_disparity, max_disparity), 15)
    bm.setMinDisparity(int(min_disparity))
    raw = bm.compute(lu, ru)
    d = raw.astype(np.float32) / 16.0
    d[raw < (min_disparity * 16)] = np.nan
    return d


def opencv_sgbm(
    left: ArrayLike, right: ArrayLike, *, min_disparity: int, max_disparity: int
) -> NDArray[np.float32]:
    """OpenCV StereoSGBM disparity (block 5, the usual penalties), NaN where it gives none."""
    lu, ru = _to_u8(left, right)
    sg = cv2.StereoSGBM_create(
        int(min_disparity), _num_disparities(min_disparity, max_disparity), 5, P1=8 * 25, P2=32 * 25,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
    )
    raw = sg.compute(lu, ru)
    d = raw.astype(np.float32) / 16.0
    d[raw < (min_disparity * 16)] = np.nan
    return d


def _prism(
    fill: bool, vertical_range: int, table: HeightTable | None = None, **options: object
) -> Callable[..., NDArray[np.float32]]:
    def run(left: ArrayLike, right: ArrayLike, *, min_disparity: int, max_disparity: int) -> NDArray[np.float32]:
        dm = match(
            left, right, min_disparity=min_disparity, max_disparity=max_disparity,
            vertical_range=vertical_range, fill=fill, heights=table, **options,
        )
        return np.where(dm.valid, dm.disparity, np.nan).astype(np.float32)

    return run


def true_disparity(scene: Scene) -> NDArray[np.float64]:
    """The true disparity of each left stereo pixel of a simulated scene, px; NaN where the right camera
    does not see the surface point (occluded or outside its image).

    Parameters
    ----------
    scene : Scene
        From :func:`binpick.sim.make_scene` (its ``stereo/disparity`` and ``stereo/visible_right`` truth).

    Returns
    -------
    (H, W) float64 ndarray
    """
    t = scene.truth
    return np.where(np.asarray(t["stereo/visible_right"], dtype=bool), t["stereo/disparity"], np.nan)


def bad2_pct(disparity: ArrayLike, truth: ArrayLike, mask: ArrayLike) -> float:
    """% of ``mask`` pixels whose disparity is off by more than 2 px, or missing (NaN)."""
    d, t, m = np.asarray(disparity), np.asarray(truth), np.asarray(mask, dtype=bool)
    if not m.any():
        return float("nan")
    return 100.0 * float(np.mean(~(np.abs(d[m] - t[m]) <= 2.0)))


# Seconds idle before each timed call. After a parallel kernel, numba's OpenMP threads spin for a while
# waiting for the next (some 9 ms), and OpenCV's threads briefly too: a method timed while another's
# threads still spin loses a core to them.
_SETTLE_S = 0.02


def _timed_together(
    calls: dict[str, Callable[[], _T]], repeats: int, settle: float = _SETTLE_S,
    every: dict[str, list[float]] | None = None,
) -> dict[str, tuple[_T, float]]:
    """Each call's result and best wall time over ``repeats`` rounds that make every call once in turn,
    after a round that warms caches; each timed call starts after ``settle`` seconds idle. ``every``, if
    given, gets each call's time of every round appended under its name.

    Rounds, not each method's calls in a row: the methods of a case then share the machine's state, and
    their ratios hold where its speed drifts (on the shared machine, StereoBM's own time moved from 10 to
    20 ms within an hour). The rounds alternate forward and backward, so that no method always follows the
    same one; the pause lets the threads of the method before go idle (see ``_SETTLE_S``).
    """
    out = {name: call() for name, call in calls.items()}
    best = dict.fromkeys(calls, float("inf"))
    names = list(calls)
    for k in range(repeats):
        for name in names[::-1] if k % 2 else names:
            time.sleep(settle)
            t0 = time.perf_counter()
            out[name] = calls[name]()
            sec = time.perf_counter() - t0
            best[name] = min(best[name], sec)
            if every is not None:
                every.setdefault(name, []).append(sec)
    return {name: (out[name], best[name]) for name in calls}


def _methods() -> dict[str, Callable[..., NDArray[np.float32]]]:
    return {
        "prism": _prism(False, 0), "prism_rounds": _prism(False, 0, method="rounds"),
        "opencv_bm": opencv_bm, "opencv_sgbm": opencv_sgbm,
    }


def _middlebury(root: Path, name: str) -> tuple[NDArray, NDArray, NDArray, NDArray, int]:
    import imageio.v3 as iio

    d = root / name
    grey = lambda a: a if a.ndim == 2 else a[..., :3].mean(2).astype(np.uint8)  # noqa: E731
    left, right = grey(iio.imread(d / "imL.png")), grey(iio.imread(d / "imR.png"))
    scale, levels = (float(x) for x in (d / "info.txt").read_text().split()[:2])
    gt = grey(iio.imread(d / "groundtruth.png")).astype(np.float64) / scale
    nonocc = grey(iio.imread(d / "nonocc.png")) == 255
    return left, right, gt, nonocc & (gt > 0), int(levels)


def _speed_pair(
    w: int, h: int, ndisp: int, seed: int = 0
) -> tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64]]:
    """A random texture and its copy shifted by a smooth field spanning most of ``0..ndisp``, and the
    true disparity of each left pixel (NaN where its surface point lies outside the right image).

    The right image is ``right(u) = left(u + f(u))`` for the field ``f`` (steep: up to half a pixel of
    disparity per pixel), so a left pixel ``x`` has disparity ``f(u)`` at the ``u`` with ``u + f(u) = x``;
    ``u + f(u)`` rises monotonically along a row, so each row is inverted by interpolation.
    """
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.random((h, w + ndisp)).astype(np.float32), (0, 0), 1.0)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    d = 0.1 * ndisp + 0.8 * ndisp * (0.5 + 0.5 * np.sin(2 * np.pi * u / w) * np.cos(np.pi * v / h))
    left = cv2.remap(tex, u + ndisp, v, cv2.INTER_CUBIC)
    right = cv2.remap(tex, u + ndisp + d, v, cv2.INTER_CUBIC)
    lo, hi = float(tex.min()), float(tex.max())
    q = lambda a: np.clip((a - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)  # noqa: E731
    cols = np.arange(w, dtype=np.float64)
    field = d.astype(np.float64)
    truth = np.stack([np.interp(cols, cols + row, row, left=np.nan, right=np.nan) for row in field])
    return q(left), q(right), truth


def records(*, quick: bool = False) -> Iterator[dict]:
    """All stereo figures; ``quick`` times once at 320 × 240 with 64 disparities. Each case's ``seconds``
    are followed by ``time_ratio_sgbm``, every method's seconds over StereoSGBM's in the same run."""
    yield from _with_time_ratios(_figures(quick))


def _with_time_ratios(recs: Iterable[dict]) -> Iterator[dict]:
    """The records, each case's followed by ``time_ratio_sgbm`` of every timed method (a case's records come
    together)."""
    case: list[dict] = []
    for r in chain(recs, [None]):  # lazily: `binpick bench --json` prints each case as it is measured
        if case and (r is None or r["case"] != case[0]["case"]):
            yield from case
            secs = {c["method"]: c["value"] for c in case if c["metric"] == "seconds"}
            if (sgbm := secs.get("opencv_sgbm", 0.0)) > 0:
                for method, sec in secs.items():
                    yield record(BENCH, case[0]["case"], method, "time_ratio_sgbm", sec / sgbm)
            case = []
        if r is not None:
            case.append(r)


def _figures(quick: bool) -> Iterator[dict]:
    repeats = 1 if quick else 5  # the best of five: the shared machine's timings scatter by a third
    methods = _methods()
    middlebury = find_data("middlebury2001", needs=("tsukuba", "venus"))
    if middlebury is not None:
        for name in ("tsukuba", "venus"):
            left, right, gt, mask, levels = _middlebury(middlebury, name)
            dmax = levels if name == "tsukuba" else 20
            case = f"middlebury/{name}"
            timed = _timed_together(_calls(methods, left, right, 0, dmax), repeats)
            for mname, (d, sec) in timed.items():
                yield record(BENCH, case, mname, "bad2_pct", bad2_pct(d, gt, mask))
                yield record(BENCH, case, mname, "valid_pct", 100.0 * float(np.isfinite(d[mask]).mean()))
                yield record(BENCH, case, mname, "seconds", sec)
    else:
        print(missing_note("middlebury2001"), file=sys.stderr)
    w, h, nd = (320, 240, 64) if quick else (640, 480, 128)
    left, right, truth = _speed_pair(w, h, nd)
    case = f"speed/{w}x{h}/d{nd}"
    known = np.isfinite(truth)
    for mname, (d, sec) in _timed_together(_calls(methods, left, right, 0, nd), repeats).items():
        yield record(BENCH, case, mname, "bad2_pct", bad2_pct(d, truth, known))
        yield record(BENCH, case, mname, "valid_pct", 100.0 * float(np.isfinite(d[known]).mean()))
        yield record(BENCH, case, mname, "seconds", sec)
    for projector, scene in projector_scenes(quick=quick):
        case = "sim/pile" if projector == "random" else f"sim/pile/{projector}"
        yield from scene_records(scene, case, repeats=repeats)


PROJECTOR_CASES = ("random", "dots", "speckle", "none")


def projector_scenes(*, quick: bool = False) -> Iterator[tuple[str, Scene]]:
    """The first matte bench pile (:func:`binpick.bench.scenes.bench_specs`) under each projector of
    :data:`PROJECTOR_CASES`, rendered (and cached) when reached."""
    from dataclasses import replace

    from binpick.bench.scenes import bench_specs, load

    base = next(s for s in bench_specs(quick=quick) if s.kind == "pile" and s.material == "matte")
    for projector in PROJECTOR_CASES:
        rig = {**base.rig, "projector": projector} if projector != "random" else base.rig
        yield projector, load(replace(base, rig=rig))


class Rectification:
    """Rectification of a raw stereo pair from its two camera models (``cv2.stereoRectify``), for the peers.

    Parameters
    ----------
    left, right : Camera
        Intrinsics, distortion and world-to-camera poses of the pair; ``left`` is the reference.
    alpha : float
        ``cv2.stereoRectify``'s free scaling: 1 keeps every raw pixel inside the rectified images.

    Notes
    -----
    The peers' disparities are compared with the truth in the raw left image: each raw left pixel is
    carried into the rectified left image (undistorted and rotated), the disparity found there (nearest
    pixel) is triangulated with ``Q`` into a world point, and that point gives the pixel's world height
    and, projected into the raw right camera, its raw horizontal disparity. The peers thus get the exact
    camera models, where PRISM gets only its height tables from the calibration plates.
    """

    def __init__(self, left: Camera, right: Camera, *, alpha: float = 1.0) -> None:
        r = right.pose.rotation @ left.pose.rotation.T
        t = right.pose.translation - r @ left.pose.translation
        size = (left.width, left.height)
        r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(
            left.K, left.distortion.reshape(1, 5), right.K, right.distortion.reshape(1, 5), size, r,
            t.reshape(3, 1), flags=0, alpha=alpha,
        )
        self.left, self.right = left, right
        self.r1, self.p1, self.p2, self.q = r1, p1, p2, q
        self.maps = [
            cv2.initUndistortRectifyMap(cam.K, cam.distortion, rr, pp, size, cv2.CV_32FC1)
            for cam, rr, pp in ((left, r1, p1), (right, r2, p2))
        ]
        raw = left.pixel_grid().reshape(-1, 1, 2)
        rect_uv = cv2.undistortPoints(raw, left.K, left.distortion.reshape(1, 5), R=r1, P=p1)
        self._rect_uv = rect_uv.reshape(left.height, left.width, 2)

    def images(self, left: ArrayLike, right: ArrayLike) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """The raw pair, rectified (bilinear, black outside)."""
        return tuple(  # type: ignore[return-value]
            cv2.remap(np.asarray(im, dtype=np.float32), mx, my, cv2.INTER_LINEAR, borderValue=0)
            for im, (mx, my) in zip((left, right), self.maps, strict=True)
        )

    def disparity_range(self, heights: ArrayLike) -> tuple[float, float]:
        """Rectified disparities of horizontal planes at ``heights`` (world z, mm) over the left image."""
        cam = self.left
        uv = np.array([[u, v] for u in (0, cam.width / 2, cam.width - 1) for v in (0, cam.height / 2, cam.height - 1)])
        rays = cam.pixel_rays(uv) @ cam.pose.rotation  # world directions
        ds = []
        for h in np.asarray(heights, dtype=np.float64).ravel():
            pts = cam.center + ((h - cam.center[2]) / rays[:, 2])[:, None] * rays
            x = (self.r1 @ cam.world_to_camera(pts).T).T
            xh = np.c_[x, np.ones(len(x))]
            ul, ur = (xh @ self.p1.T), (xh @ self.p2.T)
            ds.append(ul[:, 0] / ul[:, 2] - ur[:, 0] / ur[:, 2])
        d = np.concatenate(ds)
        return float(d.min()), float(d.max())

    def to_raw(self, disparity: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A rectified-left disparity map as raw left-image disparity and world height (mm), NaN where none."""
        d = np.asarray(disparity, dtype=np.float64)
        h, w = d.shape
        uv = self._rect_uv
        ui, vi = np.rint(uv[..., 0]).astype(np.int64), np.rint(uv[..., 1]).astype(np.int64)
        inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        dd = np.full(uv.shape[:2], np.nan)
        dd[inside] = d[vi[inside], ui[inside]]
        x = np.stack([uv[..., 0], uv[..., 1], dd, np.ones_like(dd)], -1) @ self.q.T
        with np.errstate(divide="ignore", invalid="ignore"):
            rect = x[..., :3] / x[..., 3:]
        world = self.left.camera_to_world(rect @ self.r1)  # R1ᵀ x, row-wise
        ur = self.right.project(world)[..., 0]
        return self.left.pixel_grid()[..., 0] - ur, world[..., 2]


def scene_records(scene: Scene, case: str = "sim/pile", *, repeats: int = 1) -> Iterator[dict]:
    """:func:`pile_records` of a rendered scene (see the module docstring).

    Parameters
    ----------
    scene : Scene
        From :func:`binpick.sim.make_scene`, with its stereo calibration plates and truth.
    case : str
    repeats : int
        Timed calls per method, after one that warms caches.

    Yields
    ------
    dict
    """
    from binpick.pipeline import calibrate_stereo

    table = calibrate_stereo(scene)
    td = true_disparity(scene)
    seen = np.asarray(scene.truth["stereo/visible_right"], dtype=bool)
    th = np.where(seen, np.asarray(scene.truth["stereo/left/points"])[..., 2], np.nan)
    lo, hi = table.search_range
    cameras = (scene.cameras["stereo/left"], scene.cameras["stereo/right"])
    bin_spec = scene.meta.get("bin")
    yield from pile_records(
        scene.images["stereo/left"], scene.images["stereo/right"], td, th, table,
        min_disparity=lo, max_disparity=hi, case=case, repeats=repeats, cameras=cameras,
        backdrop=bin_disparity(*cameras, bin_spec) if bin_spec else None,
    )


def pile_records(
    left: ArrayLike,
    right: ArrayLike,
    true_disparity: ArrayLike,
    true_height: ArrayLike,
    table: HeightTable,
    *,
    min_disparity: int = 0,
    max_disparity: int = 64,
    vertical_range: int = 1,
    case: str = "sim/pile",
    repeats: int = 1,
    cameras: tuple[Camera, Camera] | None = None,
    backdrop: ArrayLike | None = None,
) -> Iterator[dict]:
    """Figures for one simulated pile with ground truth.

    Parameters
    ----------
    left, right : (H, W) array_like
        The stereo pair under the projected texture (raw: not rectified).
    true_disparity : (H, W) array_like
        True horizontal disparity of each left pixel (NaN where unknown); bad-2 is taken over the finite ones.
    true_height : (H, W) array_like
        True world z of the surface seen at each left pixel, mm (NaN where unknown).
    table : HeightTable
        The stereo calibration of this pair of cameras.
    min_disparity, max_disparity, vertical_range : int
        The search PRISM uses; the peers search the same horizontal range (without ``cameras``).
    case : str
    repeats : int
        Timed calls per method, after one that warms caches.
    cameras : (Camera, Camera), optional
        The pair's camera models. Given, the peers run on the rectified pair (:class:`Rectification`,
        the remap included in their seconds), over the rectified disparities of the table's plate
        heights widened as PRISM's range is (-4, +8 px), and their figures are taken in the raw left
        image, heights by triangulation.
    backdrop : (H, W) array_like, optional
        The bin's disparity (:func:`binpick.prism.bin_disparity`); given, ``prism_bin`` runs PRISM's
        defaults with it as ``background``.

    Yields
    ------
    dict
        ``bad2_pct``, ``valid_pct`` (share of the pixels with a true disparity that get an estimate) and
        ``seconds`` for every method; ``height_median_mm`` and ``height_p95_mm`` (absolute
        error of the heights through ``table``, over pixels where both are known) for every method.
        PRISM runs on the raw pair with its vertical search and its tables; without ``cameras`` the peers,
        which assume rectified input, see the same raw pair as it is.
    """
    td = np.asarray(true_disparity, dtype=np.float64)
    th = np.asarray(true_height, dtype=np.float64)
    known = np.isfinite(td)
    methods: dict[str, Callable[..., NDArray[np.float32]]] = {
        "prism": _prism(False, vertical_range, table),
        "prism_rounds": _prism(False, vertical_range, table, method="rounds"),
        "opencv_bm": opencv_bm, "opencv_sgbm": opencv_sgbm,
    }
    if backdrop is not None:
        methods["prism_bin"] = _prism(False, vertical_range, table, background=np.asarray(backdrop))
        methods["prism_rounds_bin"] = _prism(
            False, vertical_range, table, background=np.asarray(backdrop), method="rounds"
        )
    rect = Rectification(*cameras) if cameras is not None else None
    calls = _calls(methods, left, right, min_disparity, max_disparity)
    if rect is not None:
        lo, hi = search_range(*rect.disparity_range(table.plate_heights))
        on_rectified = {m: fn for m, fn in methods.items() if m in _ON_RECTIFIED}
        calls |= _calls({m: _rectified(fn, rect) for m, fn in on_rectified.items()}, left, right, lo, hi)
    for mname, (dm, sec) in _timed_together(calls, repeats).items():
        if rect is not None and mname in _ON_RECTIFIED:
            d, height = rect.to_raw(dm)
        else:
            d, height = dm, table.height(dm)
        yield record(BENCH, case, mname, "bad2_pct", bad2_pct(d, td, known))
        valid = 100.0 * float(np.isfinite(d[known]).mean()) if known.any() else 0.0
        yield record(BENCH, case, mname, "valid_pct", valid)
        yield record(BENCH, case, mname, "seconds", sec)
        err = np.abs(height - th)
        ok = np.isfinite(err)
        if ok.any():
            yield record(BENCH, case, mname, "height_median_mm", float(np.median(err[ok])))
            yield record(BENCH, case, mname, "height_p95_mm", float(np.percentile(err[ok], 95)))


def _calls(
    methods: dict[str, Callable[..., NDArray[np.float32]]], left: ArrayLike, right: ArrayLike, lo: int, hi: int
) -> dict[str, Callable[[], NDArray[np.float32]]]:
    """Each method bound to the pair and the disparity range ``lo .. hi``, for :func:`_timed_together`."""
    return {
        m: functools.partial(fn, left, right, min_disparity=lo, max_disparity=hi) for m, fn in methods.items()
    }


def _rectified(fn: Callable[..., NDArray[np.float32]], rect: Rectification) -> Callable[..., NDArray[np.float32]]:
    """``fn`` run on the rectified pair: the disparity of the rectified left image."""

    def run(left: ArrayLike, right: ArrayLike, *, min_disparity: int, max_disparity: int) -> NDArray[np.float32]:
        return fn(*rect.images(left, right), min_disparity=min_disparity, max_disparity=max_disparity)

    return run

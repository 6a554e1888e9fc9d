"""``binpick bench stereo``: PRISM beside OpenCV's StereoBM and StereoSGBM, in the same run.

Cases
-----
``middlebury/tsukuba``, ``middlebury/venus``
    bad-2 (% of non-occluded pixels with known truth whose disparity is off by more than 2 px, pixels
    with no estimate counted bad) and seconds. Skipped, with a note on stderr, when the shared data
    folder is absent.
``speed/640x480/d128``
    Seconds (best of three) for a dense 640 × 480 pair with 128 disparities, a random texture warped
    by a smooth disparity field.
``sim/pile``
    :func:`pile_records`, for rendered piles with ground truth (wired by the simulator's benchmark).

Methods: ``prism`` (``binpick.prism.match`` defaults, ``vertical_range=0`` on rectified pairs like the
peers), ``prism_filled`` (the same with ``fill=True``: every pixel gets a disparity), ``opencv_bm``
(block 15) and ``opencv_sgbm`` (block 5, P1 = 8·25, P2 = 32·25, uniqueness 10, speckle 100/2, LR 1).
All methods run on the same 8-bit images; times include everything each method does.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.bench import record
from binpick.prism import HeightTable, match

__all__ = ["bad2_pct", "opencv_bm", "opencv_sgbm", "pile_records", "records"]

BENCH = "stereo"
MIDDLEBURY = Path(__file__).resolve().parents[4] / "shared" / "data" / "middlebury2001"


def _to_u8(*images: ArrayLike) -> list[NDArray[np.uint8]]:
    """The images on one common 8-bit scale (OpenCV's matchers take 8-bit input)."""
    arrs = [np.asarray(a, dtype=np.float64) for a in images]
    if all(a.dtype == np.uint8 for a in map(np.asarray, images)):
        return [np.asarray(a, dtype=np.uint8) for a in images]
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


def _prism(fill: bool, vertical_range: int, table: HeightTable | None = None) -> Callable[..., NDArray[np.float32]]:
    def run(left: ArrayLike, right: ArrayLike, *, min_disparity: int, max_disparity: int) -> NDArray[np.float32]:
        dm = match(
            left, right, min_disparity=min_disparity, max_disparity=max_disparity,
            vertical_range=vertical_range, fill=fill, heights=table,
        )
        return np.where(dm.valid, dm.disparity, np.nan).astype(np.float32)

    return run


def bad2_pct(disparity: ArrayLike, truth: ArrayLike, mask: ArrayLike) -> float:
    """% of ``mask`` pixels whose disparity is off by more than 2 px, or missing (NaN)."""
    d, t, m = np.asarray(disparity), np.asarray(truth), np.asarray(mask, dtype=bool)
    if not m.any():
        return float("nan")
    return 100.0 * float(np.mean(~(np.abs(d[m] - t[m]) <= 2.0)))


def _timed(
    fn: Callable[..., NDArray[np.float32]], repeats: int, *args: ArrayLike, **kwargs: int
) -> tuple[NDArray[np.float32], float]:
    """The result and the best wall time of ``repeats`` calls, after one call that warms caches."""
    out, best = fn(*args, **kwargs), float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        best = min(best, time.perf_counter() - t0)
    return out, best


def _methods() -> dict[str, Callable[..., NDArray[np.float32]]]:
    return {
        "prism": _prism(False, 0), "prism_filled": _prism(True, 0),
        "opencv_bm": opencv_bm, "opencv_sgbm": opencv_sgbm,
    }


def _middlebury(name: str) -> tuple[NDArray, NDArray, NDArray, NDArray, int]:
    import imageio.v3 as iio

    d = MIDDLEBURY / name
    grey = lambda a: a if a.ndim == 2 else a[..., :3].mean(2).astype(np.uint8)  # noqa: E731
    left, right = grey(iio.imread(d / "imL.png")), grey(iio.imread(d / "imR.png"))
    scale, levels = (float(x) for x in (d / "info.txt").read_text().split()[:2])
    gt = grey(iio.imread(d / "groundtruth.png")).astype(np.float64) / scale
    nonocc = grey(iio.imread(d / "nonocc.png")) == 255
    return left, right, gt, nonocc & (gt > 0), int(levels)


def _speed_pair(w: int, h: int, ndisp: int, seed: int = 0) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A random texture and its copy shifted by a smooth field spanning most of ``0..ndisp``."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.random((h, w + ndisp)).astype(np.float32), (0, 0), 1.0)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    d = 0.1 * ndisp + 0.8 * ndisp * (0.5 + 0.5 * np.sin(2 * np.pi * u / w) * np.cos(np.pi * v / h))
    left = cv2.remap(tex, u + ndisp, v, cv2.INTER_CUBIC)
    right = cv2.remap(tex, u + ndisp + d, v, cv2.INTER_CUBIC)  # approximately: right(u') = left(u' + d)
    lo, hi = float(tex.min()), float(tex.max())
    q = lambda a: np.clip((a - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)  # noqa: E731
    return q(left), q(right)


def records(*, quick: bool = False) -> Iterator[dict]:
    """All stereo figures; ``quick`` times once at 320 × 240 with 64 disparities."""
    repeats = 1 if quick else 3
    methods = _methods()
    if MIDDLEBURY.is_dir():
        for name in ("tsukuba", "venus"):
            left, right, gt, mask, levels = _middlebury(name)
            dmax = levels if name == "tsukuba" else 20
            case = f"middlebury/{name}"
            for mname, fn in methods.items():
                d, sec = _timed(fn, repeats, left, right, min_disparity=0, max_disparity=dmax)
                yield record(BENCH, case, mname, "bad2_pct", bad2_pct(d, gt, mask))
                yield record(BENCH, case, mname, "seconds", sec)
    else:
        print(f"note: Middlebury data not found at {MIDDLEBURY}; skipping middlebury cases", file=sys.stderr)
    w, h, nd = (320, 240, 64) if quick else (640, 480, 128)
    left, right = _speed_pair(w, h, nd)
    case = f"speed/{w}x{h}/d{nd}"
    speed = dict(methods)
    speed["prism_vertical1"] = _prism(False, 1)
    for mname, fn in speed.items():
        _, sec = _timed(fn, repeats, left, right, min_disparity=0, max_disparity=nd)
        yield record(BENCH, case, mname, "seconds", sec)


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
        The search PRISM uses; the peers search the same horizontal range.

    Yields
    ------
    dict
        ``bad2_pct`` and ``seconds`` for every method; ``height_median_mm`` and ``height_p95_mm`` (absolute
        error of the heights through ``table``, over pixels where both are known) for every method.
        PRISM runs on the raw pair with its vertical search and its tables; the peers assume rectified
        input, so they see the same raw pair as it is.
    """
    td = np.asarray(true_disparity, dtype=np.float64)
    th = np.asarray(true_height, dtype=np.float64)
    known = np.isfinite(td)
    methods: dict[str, Callable[..., NDArray[np.float32]]] = {
        "prism": _prism(False, vertical_range, table), "prism_filled": _prism(True, vertical_range, table),
        "opencv_bm": opencv_bm, "opencv_sgbm": opencv_sgbm,
    }
    for mname, fn in methods.items():
        d, sec = _timed(fn, repeats, left, right, min_disparity=min_disparity, max_disparity=max_disparity)
        yield record(BENCH, case, mname, "bad2_pct", bad2_pct(d, td, known))
        yield record(BENCH, case, mname, "seconds", sec)
        err = np.abs(table.height(d) - th)
        ok = np.isfinite(err)
        if ok.any():
            yield record(BENCH, case, mname, "height_median_mm", float(np.median(err[ok])))
            yield record(BENCH, case, mname, "height_p95_mm", float(np.percentile(err[ok], 95)))

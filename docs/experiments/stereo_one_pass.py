"""Could PRISM be as fast as StereoBM? A one-pass design, and what limits it.

Run: ``.venv/bin/python docs/experiments/stereo_one_pass.py`` (the five bench piles of
``binpick.bench.scenes``, rendered and cached on first use, and the benchmark's 640 × 480 pair with 128
disparities).

``binpick.prism.match`` spends its time growing matches into slanted surfaces, round after round (see
``stereo_rounds.py``). The one pass here does what the paper's coarse-guides-fine does, made as cheap
as the kernels allow: the coarsest scale searches the whole range; each finer scale gathers its right
∇²G signs through the coarser answer rounded to whole pixels (no resampling, no filtering again) and
searches ±4 px of residual disparity for every pixel at once with the rounds' running-sum kernel
(:func:`binpick.prism.correlation.residual_peaks`), left-right checked in the warped frame. The ∇²G is the
5-point Laplacian of a Gaussian blur cut at 3 σ (a third of the exact operator's time).

It prints the one pass's time beside StereoBM's in the same process (best of seven, interleaved); on the
first matte pile, the bad rate on the floor, the bin's walls and the parts, beside StereoBM on the pair
rectified from the true cameras; and bad-2 on the five piles (PRISM on the raw pairs with their height
tables, as the bench runs it): the one pass as it is, then with the true disparity (block-averaged) handed
to it as the coarser scale's answer — at one scale or at both, which says whether the fine search or the
guide limits it, and at both only where the bin's walls (or walls and floor) are seen, as a model of a
calibrated bin would give them; last, with such a model (:func:`binpick.prism.bin_disparity`: the bin of
``meta['bin']`` seen through the two cameras) taken as what no match may lie behind (``bin_guide``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import cv2
import numpy as np
from numba import njit, prange

from binpick.bench.scenes import bench_specs, load
from binpick.bench.stereo import Rectification, _rectified, _speed_pair, bad2_pct, opencv_bm, true_disparity
from binpick.io.scene import Scene
from binpick.pipeline import calibrate_stereo
from binpick.prism import HeightTable, bin_disparity, search_range
from binpick.prism.correlation import EQUIANGULAR, merge_round, residual_peaks
from binpick.prism.fields import fill_nearest
from binpick.prism.filters import reduce_image, sigma_of_width
from binpick.prism.heights import checked_vertical_guide
from binpick.prism.maps import speckle_mask

BAND = 4  # px of each finer scale: the residual band around the coarser answer
Guide = Callable[[np.ndarray, np.ndarray, int], np.ndarray]


@njit(cache=True, parallel=True)
def _gather(signs, du, dv, out):  # pragma: no cover - compiled
    h, w = signs.shape
    for v in prange(h):
        for u in range(w):
            x, y = u - du[v, u], v + dv[v, u]
            out[v, u] = signs[y, x] if (0 <= x < w) and (0 <= y < h) else False


def _signs(image: np.ndarray, width: float, factor: int) -> np.ndarray:
    sigma = math.sqrt(max(sigma_of_width(width) ** 2 - (factor**2 - 1) / 12.0, 0.25)) / factor
    k = 2 * math.ceil(3.0 * sigma) + 1
    return cv2.Laplacian(cv2.GaussianBlur(reduce_image(image, factor), (k, k), sigma), cv2.CV_32F) > 0


def _own_guide(disparity: np.ndarray, ok: np.ndarray, factor: int) -> np.ndarray:
    """The scale's answer as the next scale's guide: holes from the nearest match on the row, a 3 × 3 median."""
    return cv2.medianBlur(fill_nearest(np.nan_to_num(disparity).astype(np.float32), ok), 3)


def one_pass(
    left: np.ndarray, right: np.ndarray, dmin: int, dmax: int, table: HeightTable | None = None,
    guide: Guide = _own_guide,
) -> np.ndarray:
    """Disparity of the left image (NaN where none); ``table`` gives the vertical offsets of a raw pair."""
    lf, rf = (np.asarray(a, dtype=np.float32) for a in (left, right))
    vguide = checked_vertical_guide(table, lf.shape) if table is not None else None
    g = None
    for width, factor in zip((32.0, 16.0, 8.0), (4, 2, 1), strict=True):
        sl, sr = _signs(lf, width, factor), _signs(rf, width, factor)
        shape = sl.shape
        lo, hi = math.floor(dmin / factor) - 1, math.ceil(dmax / factor) + 1
        if g is None:  # the whole range, at the table's offset for the middle of the range
            gu = np.zeros(shape, np.float32)
            first, last, back, ask = lo + 1, hi - 1, 1, (lo, hi - lo + 1)
        else:
            gu = cv2.resize(g, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR) * 2.0
            first, last, back, ask = -BAND + 1, BAND - 1, 5, (-BAND, 2 * BAND + 1)
        mid = np.full(shape, 0.5 * (dmin + dmax), np.float32) if g is None else gu * factor
        ge = vguide.predict(mid, factor) / factor if vguide is not None else np.zeros(shape, np.float32)
        du = np.rint(gu).astype(np.int32)
        warped = np.empty(shape, np.bool_)
        _gather(sr, du, np.rint(ge).astype(np.int32), warped)
        r, agr, dst, interior, rb = residual_peaks(
            sl, warped, np.full(shape, ask[0], np.int32), np.full(shape, ask[1], np.int32), first, last,
            EQUIANGULAR, 16, back,
        )
        nan = np.full(shape, np.nan, np.float32)
        zero = np.zeros(shape, np.float32)
        d, _, _, _, valid, consistent, *_ = merge_round(
            r, agr, dst, interior, rb, du.astype(np.float32), ge.astype(np.float32), np.ones(shape, bool),
            np.zeros(shape, bool), nan, nan, zero, zero, (0.6, 0.02, lo + 1, hi - 1, 1.0, 0.5),
        )
        # The coarsest scale is not left-right checked: its back match is centred on the forward match of
        # the same column, which on an unwarped pair with a steep disparity is not the right pixel's own.
        ok = valid & consistent if g is not None else valid
        if factor > 1:
            g = guide(d, ok, factor)
    ok &= ~speckle_mask(d, ok, 100)
    return np.where(ok, d, np.nan)


def _timing() -> None:
    left, right = _speed_pair(640, 480, 128)
    times: dict[str, list[float]] = {"one pass": [], "StereoBM": []}
    for _ in range(8):
        for name, fn in (("one pass", lambda: one_pass(left, right, 0, 128)),
                         ("StereoBM", lambda: opencv_bm(left, right, min_disparity=0, max_disparity=128))):
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    best = {k: min(v[1:]) for k, v in times.items()}  # the first call compiles
    print(f"640 × 480, 128 disparities: one pass {best['one pass'] * 1e3:.1f} ms, StereoBM "
          f"{best['StereoBM'] * 1e3:.1f} ms (ratio {best['one pass'] / best['StereoBM']:.1f})")


def _bin_masks(sc: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The left pixels that see the bin's floor and its walls."""
    inst = np.asarray(sc.truth["stereo/left/instances"])
    floor = (inst == 0) & (np.abs(np.asarray(sc.truth["stereo/left/points"])[..., 2]) < 1)
    return floor, (inst == 0) & ~floor


def truth_guide(td: np.ndarray, scales: tuple[int, ...], where: np.ndarray | None = None) -> Guide:
    """A guide that is the true disparity at ``scales`` (on the ``where`` pixels only, if given)."""
    known = np.isfinite(td) if where is None else where & np.isfinite(td)
    filled = fill_nearest(np.nan_to_num(td).astype(np.float32), known)

    def guide(d: np.ndarray, ok: np.ndarray, factor: int) -> np.ndarray:
        own = _own_guide(d, ok, factor)
        if factor not in scales:
            return own
        size = (d.shape[1], d.shape[0])
        truth = cv2.resize(filled, size, interpolation=cv2.INTER_AREA) / factor
        if where is None:
            return truth
        inside = cv2.resize(known.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.5
        return np.where(inside, truth, own).astype(np.float32)

    return guide


def bin_guide(prior: np.ndarray) -> Guide:
    """The scale's own guide, but the bin's disparity where it has no match or a match behind the bin."""
    known = np.isfinite(prior)
    filled = np.nan_to_num(prior).astype(np.float32)

    def guide(d: np.ndarray, ok: np.ndarray, factor: int) -> np.ndarray:
        own = _own_guide(d, ok, factor)
        size = (d.shape[1], d.shape[0])
        bin_d = cv2.resize(filled, size, interpolation=cv2.INTER_AREA) / factor
        seen = cv2.resize(known.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.99
        return np.where(seen & (~ok | (own < bin_d - 1.0 / factor)), bin_d, own).astype(np.float32)

    return guide


def _classes(sc: Scene, table: HeightTable) -> None:
    """Bad rate by class of pixel on one pile: the one pass and StereoBM."""
    td = true_disparity(sc)
    floor, walls = _bin_masks(sc)
    classes = {"floor": floor, "bin walls": walls, "parts": np.asarray(sc.truth["stereo/left/instances"]) > 0}
    left, right = sc.images["stereo/left"], sc.images["stereo/right"]
    lo, hi = table.search_range
    rect = Rectification(sc.cameras["stereo/left"], sc.cameras["stereo/right"])
    rlo, rhi = search_range(*rect.disparity_range(table.plate_heights))
    bm = rect.to_raw(_rectified(opencv_bm, rect)(left, right, min_disparity=rlo, max_disparity=rhi))[0]
    for name, d in (("one pass", one_pass(left, right, lo, hi, table)), ("StereoBM", bm)):
        rates = "  ".join(
            f"{cname} {bad2_pct(d, td, c & np.isfinite(td)):5.1f}" for cname, c in classes.items()
        )
        print(f"first matte pile, bad rate by class, {name:9s} {rates}")


def main() -> None:
    _timing()
    piles = []
    for spec in (s for s in bench_specs() if s.kind == "pile"):
        sc = load(spec)
        td = true_disparity(sc)
        bin_d = bin_disparity(sc.cameras["stereo/left"], sc.cameras["stereo/right"], sc.meta["bin"])
        pair = (sc.images["stereo/left"], sc.images["stereo/right"])
        piles.append((*pair, td, calibrate_stereo(sc), _bin_masks(sc), bin_d))
        if len(piles) == 1:
            _classes(sc, piles[0][3])

    print("bad-2 % on the five bench piles (PRISM's defaults: see binpick bench stereo)")
    rows: tuple[tuple[str, Callable[..., Guide]], ...] = (
        ("one pass", lambda td, masks, bin_d: _own_guide),
        ("true answer of the coarsest scale", lambda td, masks, bin_d: truth_guide(td, (4,))),
        ("true answer of the middle scale", lambda td, masks, bin_d: truth_guide(td, (2,))),
        ("true answer of both", lambda td, masks, bin_d: truth_guide(td, (4, 2))),
        ("both true where a wall is seen", lambda td, masks, bin_d: truth_guide(td, (4, 2), masks[1])),
        ("both true where the bin is seen", lambda td, masks, bin_d: truth_guide(td, (4, 2), masks[0] | masks[1])),
        ("the bin's model under the guide", lambda td, masks, bin_d: bin_guide(bin_d)),
    )
    for name, make in rows:
        rates = []
        for left, right, td, table, masks, bin_d in piles:
            lo, hi = table.search_range
            d = one_pass(left, right, lo, hi, table, make(td, masks, bin_d))
            rates.append(bad2_pct(d, td, np.isfinite(td)))
        print(f"{name:36s} mean {np.mean(rates):5.1f}  " + " ".join(f"{r:5.1f}" for r in rates))


if __name__ == "__main__":
    main()

"""PRISM's fast matcher: its kernels against their numpy twins, synthetic pairs with known disparity, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy import ndimage

import binpick as bp
from _synthetic_stereo import (
    background_gains,
    plate_case,
    plate_rig,
    random_dot_pair,
    slanted_field,
    swapped_errors,
    wall_field,
)
from binpick.bench.stereo import _speed_pair, bad2_pct
from binpick.errors import InputError
from binpick.prism.correlation import EQUIANGULAR, PARABOLA
from binpick.prism.fast import (
    bordered,
    key_dtype,
    rounded_warp_numba,
    rounded_warp_numpy,
    warped_peaks_numba,
    warped_peaks_numpy,
    warped_windows_numba,
    warped_windows_numpy,
)
from binpick.prism.filters import (
    gaussian_kernel,
    laplacian_numpy,
    laplacian_row,
    laplacian_signs_numpy,
    pair_halves_numba,
    pair_halves_numpy,
    pair_log_numba,
    pair_log_numpy,
    reflected_numpy,
)
from binpick.prism.refinement import (
    rounded_products_numpy,
    rounded_step_numpy,
    windowed_step_numba,
    windowed_step_numpy,
)


def _interior(shape: tuple[int, int]) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[12:-12, 20:-12] = True  # the right image shows nothing left of u = d near the left border
    return m


def _signs(seed: int, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    left = rng.random(shape) > 0.5
    right = np.roll(left, -3, axis=1) ^ (rng.random(shape) > 0.9)  # disparity 3, a tenth of the signs flipped
    return left, right


@pytest.mark.parametrize(("patch", "pad"), [(8, 0), (16, 3), (32, 1)])
@pytest.mark.parametrize("warp", ["none", "dx", "dx+dy"])
@pytest.mark.parametrize("shape", [(37, 45), (200, 210)])  # one thread, rows in parallel
def test_warped_windows_twins_agree(patch: int, pad: int, warp: str, shape: tuple[int, int]) -> None:
    signs, _ = _signs(1, shape)
    rng = np.random.default_rng(2)
    dx = rng.integers(-3, 4, signs.shape).astype(np.int32) if warp != "none" else None
    dy = rng.integers(-2, 3, signs.shape).astype(np.int32) if warp == "dx+dy" else None
    a = warped_windows_numpy(bordered(signs), dx, dy, patch, pad)
    b = warped_windows_numba(bordered(signs), dx, dy, patch, pad)
    assert a.dtype == b.dtype and a.shape == (shape[0] + patch, shape[1] + 2 * pad)
    np.testing.assert_array_equal(a, b)


def test_warped_windows_hold_each_pixels_row_of_warped_signs() -> None:
    signs, _ = _signs(3, (20, 30))
    dx = np.full(signs.shape, 2, np.int32)  # warped(u) = signs(u - 2)
    win = warped_windows_numba(bordered(signs), dx, None, 8)
    v, u = 5, 12
    bits = [(int(win[v + 4, u]) >> j) & 1 for j in range(8)]
    assert bits == [int(signs[v, u + j - 4 - 2]) for j in range(8)]


@pytest.mark.parametrize(("patch", "radius", "kind"), [(16, 1, EQUIANGULAR), (16, 4, PARABOLA), (8, 6, EQUIANGULAR),
                                                         (32, 2, PARABOLA), (16, 64, EQUIANGULAR)])
def test_warped_peaks_twins_agree(patch: int, radius: int, kind: int, shape: tuple[int, int] = (50, 70)) -> None:
    left, right = _signs(4, shape)
    dx = np.random.default_rng(5).integers(0, 5, left.shape).astype(np.int32)
    wl = warped_windows_numpy(bordered(left), None, None, patch)
    wr = warped_windows_numpy(bordered(right), dx, None, patch, radius)
    limits = (0.55, 0.02, -100.0, 100.0, 1)
    base = (dx + np.random.default_rng(6).random(dx.shape)).astype(np.float32)  # any field
    got_np = warped_peaks_numpy(wl, wr, base, radius, kind, limits)
    got_nb = warped_peaks_numba(wl, wr, base, radius, kind, limits)
    for a, b in zip(got_np, got_nb, strict=True):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    assert 0.05 < got_nb[3].mean() < 0.95  # some matches pass the tests and some fail them


def test_the_sweeps_keys_are_16_bit_where_a_count_and_a_residual_fit() -> None:
    # patch 32 (counts to 1026) and more than 128 residuals take 32-bit keys: both cases are twin-tested above
    assert [key_dtype(p, r) for p, r in ((8, 63), (16, 63), (16, 64), (32, 1))] == [
        np.uint16, np.uint16, np.uint32, np.uint32]


@pytest.mark.parametrize("shape", [(120, 100), (200, 200)])  # in 4 chunks, in 8
def test_warped_peaks_twins_agree_in_parallel_chunks(shape: tuple[int, int]) -> None:
    test_warped_peaks_twins_agree(16, 1, EQUIANGULAR, shape)


def test_warped_peaks_refuse_right_windows_without_the_residual_columns() -> None:
    left, right = _signs(6, (40, 40))
    wl = warped_windows_numba(bordered(left), None, None, 16)
    wr = warped_windows_numba(bordered(right), None, None, 16)  # pad_cols=0, radius 2 needs 2
    with pytest.raises(ValueError, match="pad_cols=radius"):
        warped_peaks_numba(wl, wr, np.zeros(left.shape, np.float32), 2, EQUIANGULAR, (0.6, 0.02, -9.0, 9.0, 1))


@pytest.mark.parametrize("shape", [(1, 1), (1, 5), (4, 1), (2, 2), (37, 45)])
def test_laplacian_rows_agree_with_the_reference_and_match_opencv(shape: tuple[int, int]) -> None:
    image = np.random.default_rng(9).standard_normal(shape).astype(np.float32)
    want = laplacian_numpy(image)
    np.testing.assert_allclose(want, cv2.Laplacian(image, cv2.CV_32F), atol=1e-5)  # its 3 x 3 kernel, reflected
    h = shape[0]
    row = np.empty(shape[1], np.float32)
    for v in range(h):
        up, down = reflected_numpy(np.array([v - 1, v + 1]), h)
        laplacian_row(image[up], image[v], image[down], row)
        np.testing.assert_array_equal(row, want[v])
    signs = laplacian_signs_numpy(image)
    assert signs.shape == (shape[0] + 2, shape[1] + 2) and signs.dtype == np.bool_
    assert not (signs[0].any() or signs[-1].any() or signs[:, 0].any() or signs[:, -1].any())
    np.testing.assert_array_equal(signs[1:-1, 1:-1], want > 0)


@pytest.mark.parametrize("signs", [True, False])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("shape", [(120, 160), (3, 7), (1, 5), (6, 1)])
def test_pair_log_twins_agree(signs: bool, dtype: type, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(3)
    left, right = ((rng.random(shape) * 200).astype(dtype) for _ in range(2))
    k = gaussian_kernel(2.83) if signs else gaussian_kernel(1.41, 2.0)
    for a, b in zip(pair_log_numpy(left, right, k, signs), pair_log_numba(left, right, k, signs), strict=True):
        assert a.dtype == b.dtype and a.shape == (shape[0] + 2 * signs, shape[1] + 2 * signs)
        np.testing.assert_array_equal(a, b)


def test_pair_log_is_opencvs_blur_and_the_laplacian() -> None:
    image = (np.random.default_rng(4).random((120, 160)) * 255).astype(np.uint8)
    k = gaussian_kernel(2.0)
    assert k.size == 13 and abs(float(k.sum()) - 1.0) < 1e-6
    want = laplacian_numpy(cv2.sepFilter2D(image, cv2.CV_32F, k, k))
    values, _ = pair_log_numba(image, image, k, False)
    np.testing.assert_allclose(values, want, rtol=0, atol=1e-3 * float(np.abs(want).max()))
    signs, again = pair_log_numba(image, image, k, True)
    np.testing.assert_array_equal(signs, again)
    assert (signs[1:-1, 1:-1] == (want > 0)).mean() > 0.999  # but where the Laplacian is within rounding of 0
    with pytest.raises(ValueError, match="one dtype"):
        pair_log_numba(image, image.astype(np.float32), k, True)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("shape", [(120, 160), (2, 2), (6, 10)])
def test_pair_halves_twins_agree_and_are_opencvs_area_reduction_of_ints(dtype: type, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(8)
    left, right = ((rng.random(shape) * 250).astype(dtype) for _ in range(2))
    got, want = pair_halves_numba(left, right), pair_halves_numpy(left, right)
    for a, b, image in zip(got, want, (left, right), strict=True):
        assert a.dtype == np.float32 and a.shape == (shape[0] // 2, shape[1] // 2)
        np.testing.assert_array_equal(a, b)
        area = cv2.resize(image.astype(np.float32), (shape[1] // 2, shape[0] // 2), interpolation=cv2.INTER_AREA)
        if dtype != np.float32:  # sums of integers are exact in any order
            np.testing.assert_array_equal(a, area)
        else:
            np.testing.assert_allclose(a, area, rtol=1e-6)


def test_pair_halves_refuse_an_odd_size_or_two_dtypes() -> None:
    image = np.zeros((6, 7), np.uint8)
    with pytest.raises(ValueError, match="even size"):
        pair_halves_numba(image, image)
    with pytest.raises(ValueError, match="one dtype"):
        pair_halves_numba(image[:, :6], image[:, :6].astype(np.uint16))


def test_laplacian_refuses_an_empty_image() -> None:
    with pytest.raises(ValueError, match="non-empty"):
        laplacian_numpy(np.zeros((0, 4), np.float32))


@pytest.mark.parametrize("patch", [8, 16, 32])
@pytest.mark.parametrize("shape", [(240, 200), (120, 160), (4, 4), (1, 7), (7, 1), (17, 5)])  # parallel, serial
def test_rounded_warp_twins_agree_with_opencvs_box_filter_to_the_bit(patch: int, shape: tuple[int, int]) -> None:
    field = (np.random.default_rng(patch).random(shape) * 60 - 20).astype(np.float32)
    field.flat[:3] = (2.5, 3.5, -0.5)  # halves round to even
    (dx_np, base_np), (dx_nb, base_nb) = rounded_warp_numpy(field, patch), rounded_warp_numba(field, patch)
    np.testing.assert_array_equal(dx_np, dx_nb)
    np.testing.assert_array_equal(base_np, base_nb)
    assert dx_nb.dtype == np.int32 and base_nb.dtype == np.float32 and tuple(dx_nb.flat[:3]) == (2, 4, 0)
    rounded = np.rint(field, dtype=np.float32)
    np.testing.assert_array_equal(dx_nb, rounded.astype(np.int32))
    if min(shape) > 1:  # OpenCV's filters need two pixels a side to reflect
        np.testing.assert_array_equal(base_nb, cv2.boxFilter(rounded, -1, (patch, patch)))


@pytest.mark.parametrize("vertical", [False, True])
@pytest.mark.parametrize("shape", [(40, 50), (70, 33), (5, 9), (1, 20), (20, 1)])
def test_windowed_step_twins_agree_and_filter_as_opencv_does(vertical: bool, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(8)
    left, right = (rng.standard_normal(shape).astype(np.float32) for _ in range(2))
    m = (2 + 3 * rng.random(shape)).astype(np.float32)
    e = (4 * rng.random(shape) - 2).astype(np.float32) if vertical else None
    start = m + rng.standard_normal(shape).astype(np.float32)  # a third of it more than a pixel off
    valid = rng.random(shape) > 0.3
    got_np = windowed_step_numpy(left, right, m, e, start, valid, 5, 7)
    got_nb = windowed_step_numba(left, right, m, e, start, valid, 5, 7)
    np.testing.assert_array_equal(got_np, got_nb)
    assert np.isnan(got_nb[~valid]).all() and np.isfinite(got_nb[valid]).all()
    if min(shape) > 1:  # OpenCV's filters need two pixels a side to reflect; boxes of 5 and 7, twice each
        k5, k7 = ((np.convolve(np.ones(s), np.ones(s)) / s**2).astype(np.float32) for s in (5, 7))
        d = cv2.sepFilter2D(m, -1, k5, k5)
        gr, gg = rounded_products_numpy(left, right, d, e)
        want = rounded_step_numpy(d, start, valid, cv2.sepFilter2D(gr, -1, k7, k7), cv2.sepFilter2D(gg, -1, k7, k7))
        close = np.isclose(got_nb, want, rtol=0, atol=1e-5, equal_nan=True)  # but where a rounding or the
        assert close.mean() > 0.995, close.mean()  # one-pixel test flips on a last bit of the smoothing
        moved = valid & (np.abs(got_nb - start) > 0)
        assert moved.mean() > 0.3 * valid.mean() and (got_nb[valid] == start[valid]).any()


def test_the_windowed_step_recovers_a_sub_pixel_shift() -> None:
    # right(u) = left(u + 3.3): carried by the match 3 (n) and 0.3 to first order, one step finds 3.3
    rng = np.random.default_rng(9)
    tex = ndimage.gaussian_filter(rng.standard_normal((60, 200)), 2.0)
    left = tex[:, 20:120].astype(np.float32)
    right = ndimage.shift(tex, (0, -3.3), order=3)[:, 20:120].astype(np.float32)
    d = np.full(left.shape, 3.0, np.float32)
    out = windowed_step_numba(left, right, d, None, d, np.ones(left.shape, bool), 1, 8)  # a box of 1: d itself
    assert abs(float(np.median(out[10:-10, 20:-20])) - 3.3) < 0.03


@pytest.fixture(scope="module")
def dots():
    left, right, d, _ = random_dot_pair((120, 160), seed=1, vertical=False)
    return left, right, d, bp.prism.match_fast(left, right, min_disparity=0, max_disparity=16)


def test_result_shapes_types_and_masks(dots) -> None:
    left, _, _, dm = dots
    assert isinstance(dm, bp.prism.DisparityMap) and dm.shape == left.shape and dm.reason == ""
    for a in (dm.disparity, dm.vertical, dm.quality, dm.distinctiveness):
        assert a.dtype == np.float32 and a.shape == left.shape
    assert np.isnan(dm.disparity[~dm.valid]).all() and np.isfinite(dm.disparity[dm.valid]).all()
    assert np.isnan(dm.distinctiveness[~dm.valid]).all() and (dm.quality[~dm.valid] == 0).all()
    assert (dm.quality[dm.valid] > 0).all() and (dm.quality <= 1).all()
    assert (dm.vertical[dm.valid] == 0).all() and np.isnan(dm.vertical[~dm.valid]).all() and not dm.valid.all()
    assert dm.grid["disparity"].shape == (26, 36)


def test_random_dot_field_recovered(dots) -> None:
    left, right, d, dm = dots
    m = _interior(d.shape)
    assert dm.valid[m].mean() > 0.95
    err = np.abs(dm.disparity[m & dm.valid] - d[m & dm.valid])
    assert np.median(err) < 0.05 and np.percentile(err, 95) < 0.2  # 0.02 and 0.07 px
    assert np.mean(err < 1.0) > 0.99
    # the signs alone, as match(refine=0): a median of a tenth of a pixel or so, no gross errors
    signs = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=16, refine=False)
    err = np.abs(signs.disparity[m & signs.valid] - d[m & signs.valid])
    assert 0.05 < np.median(err) < 0.2
    assert np.mean(err < 1.0) > 0.99


@pytest.mark.parametrize("seed", [0, 2])
def test_a_surface_steeply_slanted_in_depth_is_matched(seed: int) -> None:
    # 0.45 px of disparity per pixel down the image: a 16-pixel patch spans 7 px of it.
    left, right, d, _ = random_dot_pair((120, 160), seed=seed, field=slanted_field)
    dm = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=72)
    m = _interior(d.shape)
    assert np.mean(np.abs(dm.disparity[m] - d[m]) <= 1.0) > 0.85


def test_the_passes_follow_the_bench_speed_pairs_slopes() -> None:
    # The bench's speed pair at 320 x 240: slopes up to half a pixel of disparity per pixel. Warped by their
    # own answers, the coarse and middle scales' later passes guide the finest scale up them.
    left, right, truth = _speed_pair(320, 240, 64)
    known = np.isfinite(truth)

    def bad2(passes: tuple[int, ...]) -> float:
        dm = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=64, passes=passes)
        return bad2_pct(dm.disparity, truth, known)

    default, single = bad2((4, 3, 1)), bad2((1, 1, 1))
    assert default < 7.0
    assert default < 0.75 * single


def test_a_wall_between_a_floor_and_a_rim_is_matched() -> None:
    left, right, d, _ = random_dot_pair((120, 160), seed=3, field=wall_field)
    dm = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=40)
    m = _interior(d.shape)
    assert np.mean(np.abs(dm.disparity[m] - d[m]) <= 2.0) > 0.8


def test_a_background_brings_a_wall_in_and_a_loose_one_does_no_harm() -> None:
    # Measured before writing the test: the wide wall within 1 px 0.79/0.96/0.97 without, 0.99/0.98/0.99
    # with the true field as the background; with one 6 px below it, the whole pair 0.754/0.755/0.760
    # (0.648/0.756/0.761 without).
    gains, loose = background_gains(
        lambda left, right, background: bp.prism.match_fast(
            left, right, min_disparity=0, max_disparity=80, background=background
        )
    )
    assert np.mean(gains) > 0.04, f"wall gains {gains}"
    assert min(loose) > -0.01, f"a background 6 px below the scene changed the map by {loose}"


def test_a_bad_background_is_refused(dots) -> None:
    left, right = dots[0], dots[1]
    with pytest.raises(InputError, match="background disparity"):
        bp.prism.match_fast(left, right, background=np.zeros((5, 5)))
    with pytest.raises(InputError, match="infinite"):
        bp.prism.match_fast(left, right, background=np.full(left.shape, np.inf))


def test_swapping_the_pair_negates_disparity(dots) -> None:
    # right as left: the right view's disparity, negative; mirrored and swapped: the same, positive
    left, right, _, dm = dots
    found, negated, mirrored, back, mirror = swapped_errors(bp.prism.match_fast, left, right, dm, 16)
    assert found > 0.85 and negated < 0.2 and mirrored < 0.2
    assert back < 0 < mirror


def test_a_raw_plate_pair_is_matched_at_its_tables_vertical_offsets() -> None:
    # A rig rolled by 3° and distorted: rows do not correspond (the vertical disparity spans ±7 px); the
    # height table's vertical disparity does.
    left, right, td, _, table = plate_case(plate_rig(width=160, height=120, seed=3, roll_deg=3.0))
    lo, hi = table.search_range
    m = _interior(td.shape) & np.isfinite(td)

    def run(heights: bp.prism.HeightTable | None) -> tuple[bp.prism.DisparityMap, float]:
        dm = bp.prism.match_fast(left, right, min_disparity=lo, max_disparity=hi, heights=heights)
        return dm, float(np.mean(~(np.abs(dm.disparity[m] - td[m]) <= 2.0)))

    (dm, with_table), (_, without) = run(table), run(None)
    assert with_table < 0.05
    assert without > with_table + 0.2
    assert np.isfinite(dm.vertical[dm.valid]).all() and np.abs(dm.vertical[dm.valid]).max() > 5.0  # the table's
    assert np.isnan(dm.vertical[~dm.valid]).all() and not dm.valid.all()


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"min_disparity": 5, "max_disparity": 5}, "empty disparity range"),
        ({"min_disparity": 0, "max_disparity": 400}, "as wide as the image"),
        ({"widths": (8.0, 16.0), "passes": (1, 1)}, "coarse to fine"),
        ({"passes": (1, 1)}, "passes"),
        ({"passes": (2, 0, 1)}, "passes"),
        ({"band": 0}, "band"),
        ({"follow_band": 0}, "follow_band"),
        ({"band": 3, "follow_band": 4}, "follow_band"),
        ({"patch": 12}, "patch"),
        ({"subpixel": "cubic"}, "subpixel"),
        ({"left_right_tolerance": -1}, "left_right_tolerance"),
    ],
)
def test_bad_options(dots, kwargs: dict, words: str) -> None:
    left, right = dots[0], dots[1]
    with pytest.raises(InputError, match=words):
        bp.prism.match_fast(left, right, **kwargs)


def test_unrelated_textures_find_few_matches() -> None:
    # Two independent blurred textures: any match is false. The warped passes ask 0.1 more agreement, or a
    # warp by a field of false matches lines up more noise (a third of the pixels without; match: 14 %).
    rng = np.random.default_rng(7)
    found = []
    for blur in (0.7, 1.5):
        a, b = (ndimage.zoom(rng.standard_normal((70, 90)), 2, order=3)[:120, :160] for _ in range(2))
        a, b = (ndimage.gaussian_filter(x, blur) for x in (a, b))
        found.append(bp.prism.match_fast(a, b, min_disparity=0, max_disparity=16).valid.mean())
    assert np.mean(found) < 0.2


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_an_integer_pair_read_as_it_is_gives_its_float_copys_map(dtype: type) -> None:
    left, right, _ = _speed_pair(160, 120, 32)
    assert left.dtype == np.uint8
    left, right = (a.astype(dtype) * dtype(1 if dtype == np.uint8 else 257) for a in (left, right))
    got = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=32)
    ref = bp.prism.match_fast(left.astype(np.float32), right.astype(np.float32), min_disparity=0, max_disparity=32)
    np.testing.assert_array_equal(got.valid, ref.valid)
    np.testing.assert_array_equal(got.disparity, ref.disparity)
    assert got.valid.mean() > 0.5
    mixed = bp.prism.match_fast(left, right.astype(np.float32), min_disparity=0, max_disparity=32)  # two dtypes
    np.testing.assert_array_equal(mixed.disparity, ref.disparity)


def test_match_fast_is_match_with_the_fast_method() -> None:
    left, right, _, _ = random_dot_pair((60, 90), seed=3)
    a = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=16)
    b = bp.prism.match(left, right, min_disparity=0, max_disparity=16, method="fast")
    for name in ("disparity", "vertical", "quality", "valid", "distinctiveness"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    with pytest.raises(InputError, match="method must be"):
        bp.prism.match(left, right, method="sgbm")

"""The semi-global PRISM matcher (``binpick.prism.match(..., method='semiglobal')``): its kernels against
their numpy twins, and the matcher on synthetic laser-dot pairs, swapped, textureless and bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import ndimage

import binpick as bp
from binpick.errors import InputError
from binpick.prism import SemiGlobal
from binpick.prism import semiglobal as sg
from binpick.sim.projector import dots_pattern

SHAPE = (120, 160)


def laser_dot_pair(seed: int = 0, shape: tuple[int, int] = SHAPE, noise: float = 0.01):
    """A pair under sparse laser dots (about 10 % of the image, 2.5 px wide, brightness jitter) on a
    surface of smooth disparity 5 .. 11 px, and the true left disparity.

    Left ``(u, v)`` shows pattern point ``(u, v)``; right pixel ``x`` shows the point ``u`` with
    ``u - d(u, v) = x`` (fixed-point iteration), so the right image is the surface seen from the right.
    """
    h, w = shape
    pattern = dots_pattern((2 * h, 2 * w + 64), fill=0.10, dot_px=2.5, seed=seed)  # 2 texels a pixel
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    d = 8.0 + 2.0 * np.sin(2 * np.pi * u / w) * np.cos(np.pi * v / h) + 1.0 * (v / h)
    at = lambda f, uu: ndimage.map_coordinates(f, [v, uu], order=1, mode="nearest")  # noqa: E731
    src = u.copy()
    for _ in range(30):  # u with u - d(u) = x, for every right pixel x
        src = u + at(d, src)
    sample = lambda uu: ndimage.map_coordinates(pattern, [2 * v, 2 * uu], order=3, mode="nearest")  # noqa: E731
    rng = np.random.default_rng(seed + 1)
    left = sample(u) + noise * rng.standard_normal(shape)
    right = sample(src) + noise * rng.standard_normal(shape)
    return left.astype(np.float32), right.astype(np.float32), d


def _sgm(left, right, lo=0, hi=16, **kw):
    return bp.prism.match(left, right, min_disparity=lo, max_disparity=hi, vertical_range=0, method="semiglobal",
                          **kw)


# --- kernels and their numpy twins ------------------------------------------------------------------


@pytest.fixture(scope="module")
def volume():
    rng = np.random.default_rng(5)
    h, w, n = 17, 29, 6
    dl = sg.sign_descriptors_numpy(rng.standard_normal((h, w)).astype(np.float32), 0.3)
    dr = sg.sign_descriptors_numpy(rng.standard_normal((h, w)).astype(np.float32), 0.3)
    lo = rng.integers(-3, 5, (h, w)).astype(np.int32)
    return rng, dl, dr, lo, n


def test_descriptors_agree_and_hold_each_window():
    rng = np.random.default_rng(0)
    log = rng.standard_normal((13, 21)).astype(np.float32)
    for t in (0.0, 0.5):
        got = sg.sign_descriptors_numba(log, t)
        assert np.array_equal(got, sg.sign_descriptors_numpy(log, t))
        # each window's centre, row 3 and column 4 from its corner, is bit 3 * 9 + 4: signed where |value| > t
        centre = (got >> np.uint64(3 * 9 + 4)) & np.uint64(1)
        assert np.array_equal(centre[..., 0], (log > t).astype(np.uint64))
        assert np.array_equal(centre[..., 1], (log < -t).astype(np.uint64))
    assert not (got[..., 0] & got[..., 1]).any()  # never both signs


def test_ternary_costs_count_opposite_signs_twice():
    rng = np.random.default_rng(2)
    a = rng.standard_normal((9, 11)).astype(np.float32)
    b = rng.standard_normal((9, 11)).astype(np.float32)
    da, db = sg.sign_descriptors_numpy(a, 0.0), sg.sign_descriptors_numpy(b, 0.0)
    # signed everywhere, the cost is twice the Hamming distance of the positive bits (the binary census)
    ham = np.array([bin(int(x)).count("1") for x in (da[..., 0] ^ db[..., 0]).ravel()]).reshape(9, 11)
    assert np.array_equal(sg.ternary_costs_numpy(da, db), 2 * ham)
    assert np.array_equal(sg.ternary_costs_numpy(da, da), np.zeros((9, 11)))
    # an unsigned window against a signed one costs 1 a position: 63 in all
    none = sg.sign_descriptors_numpy(np.zeros((9, 11), np.float32), 0.0)
    assert (sg.ternary_costs_numpy(none, da) == sg.DESCRIPTOR_BITS).all()


def test_band_costs_agree(volume):
    rng, dl, dr, lo, n = volume
    off = rng.integers(-1, 2, lo.shape).astype(np.int32)
    seen = rng.random(lo.shape) > 0.2
    c = sg.band_costs_numba(dl, dr, lo, n, off, 1, seen)
    assert np.array_equal(c, sg.band_costs_numpy(dl, dr, lo, n, off, 1, seen))
    one_row = sg.band_costs_numba(dl, dr, lo, n, off, 0, seen)
    assert np.array_equal(one_row, sg.band_costs_numpy(dl, dr, lo, n, off, 0, seen))
    assert c.max() <= sg.FAR and (c < sg.FAR).any()
    # a right image seen nowhere costs FAR everywhere
    assert (sg.band_costs_numba(dl, dr, lo, n, off, 1, np.zeros_like(seen)) == sg.FAR).all()


@pytest.mark.parametrize("paths", [4, 8])
def test_aggregation_and_winners_agree(volume, paths):
    rng, dl, dr, lo, n = volume
    c = sg.band_costs_numpy(dl, dr, lo, n, np.zeros_like(lo), 0, np.ones(lo.shape, bool))
    image = (255 * rng.random(lo.shape)).astype(np.float32)
    total = sg.aggregate_numba(c, lo, image, 7, 60, 8.0, paths)
    assert np.array_equal(total, sg.aggregate_numpy(c, lo, image, 7, 60, 8.0, paths))
    got = sg.both_winners_numba(total, lo)
    for a, b in zip(got, sg.both_winners_numpy(total, lo), strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(got[4]).any() and np.isnan(got[4]).any()  # right pixels no band reaches stay NaN


def test_level_tests_agree(volume):
    rng, dl, dr, lo, n = volume
    c = sg.band_costs_numpy(dl, dr, lo, n, np.zeros_like(lo), 0, np.ones(lo.shape, bool))
    total = sg.aggregate_numpy(c, lo, (255 * rng.random(lo.shape)).astype(np.float32), 7, 60, 8.0)
    winners = sg.both_winners_numpy(total, lo)
    for tolerance, uniqueness in ((1.0, 0.02), (2.5, 0.3)):
        got = sg.level_tests_numba(*winners, c, lo, tolerance, uniqueness)
        for a, b in zip(got, sg.level_tests_numpy(*winners, c, lo, tolerance, uniqueness), strict=True):
            np.testing.assert_array_equal(a, b)
        consistent, valid = got[0], got[1]
        assert consistent.any() and not consistent.all() and (valid <= consistent).all()
    kept = [sg.level_tests_numba(*winners, c, lo, 1.0, u)[1].sum() for u in (0.0, 0.3)]
    assert kept[1] < kept[0]  # a stricter uniqueness keeps fewer


def test_window_costs_agree_and_each_window_holds_the_centre(volume):
    rng, dl, dr, lo, _n = volume
    seen = rng.random(lo.shape) > 0.2
    windowed = rng.random(lo.shape) > 0.3
    for rows, cols in ((5, 5), (3, 5), (7, 9)):
        masks = sg.window_masks(rows, cols)
        centre = np.uint64(1 << (3 * 9 + 4))
        assert len(masks) == {(5, 5): 15, (3, 5): 15, (7, 9): 1}[rows, cols]
        assert all(m & centre for m in masks) and all(bin(int(m)).count("1") == rows * cols for m in masks)
        got = sg.window_costs_numba(dl, dr, lo, seen, windowed, masks)
        for a, b in zip(got, sg.window_costs_numpy(dl, dr, lo, seen, windowed, masks), strict=True):
            np.testing.assert_array_equal(a, b)
    cost, least = got
    # the whole window (7 x 9) is the descriptor's cost; unscored pixels cost FAR
    assert np.array_equal(least[windowed], cost[windowed]) and (least[~windowed] == sg.FAR).all()
    ok = cost < sg.FAR
    x = np.arange(lo.shape[1])[None, :] - lo
    vv = np.broadcast_to(np.arange(lo.shape[0])[:, None], lo.shape)
    assert np.array_equal(cost[ok], sg.ternary_costs_numpy(dl[ok], dr[vv[ok], x[ok]]))
    # a smaller window costs at most the whole one
    _, small = sg.window_costs_numba(dl, dr, lo, seen, windowed, sg.window_masks(5, 5))
    assert (small[windowed & ok] <= cost[windowed & ok]).all()


def test_winner_rows_agree_and_find_the_row(volume):
    rng, dl, dr, lo, _n = volume
    offsets = rng.integers(-1, 2, lo.shape).astype(np.int32)
    seen = rng.random(lo.shape) > 0.2
    for vr in (1, 3):
        got = sg.winner_rows_numba(dl, dr, lo, offsets, vr, seen)
        np.testing.assert_array_equal(got, sg.winner_rows_numpy(dl, dr, lo, offsets, vr, seen))
        assert (np.abs(got - offsets) <= vr + 0.5).all()
    # the right descriptors two rows down: the row found is 2 wherever that row is inside the image
    shifted = np.roll(dl, 2, axis=0)
    rows = sg.winner_rows_numba(dl, shifted, np.zeros_like(lo), np.zeros_like(lo), 3, np.ones(lo.shape, bool))
    assert np.allclose(rows[:-3], 2.0, atol=0.5)


def test_without_a_table_the_rows_searched_give_the_vertical_offset():
    # the right image 5 px left and 3 rows down: a rolled pair, which the plates' tables are measured on
    left, _right, _d = laser_dot_pair(seed=4, noise=0.0)
    right = np.roll(np.roll(left, -5, axis=1), 3, axis=0)
    dm = bp.prism.match(left, right, min_disparity=-8, max_disparity=16, vertical_range=8)
    inner = np.zeros(left.shape, bool)
    inner[12:-12, 12:-12] = True
    good = dm.valid & inner
    assert good.sum() > 0.9 * inner.sum()
    assert np.mean(np.abs(dm.disparity[good] - 5.0) < 0.5) > 0.95
    assert np.mean(np.abs(dm.vertical[good] - 3.0) < 0.5) > 0.95


def test_a_background_settles_the_floor_and_a_part_keeps_its_own():
    # the laser-dot surface is the floor; a square 6 px in front of it is a part lying on it
    left, right, d = laser_dot_pair(seed=3, shape=(120, 160))
    v, u = np.mgrid[0:120, 0:160]
    part = (np.abs(v - 60) < 20) & (np.abs(u - 80) < 25)
    background = np.where(part, d - 6.0, d).astype(np.float32)
    inner = np.zeros(d.shape, bool)
    inner[10:-10, 20:-10] = True
    own = SemiGlobal(settle_by="descriptors")
    for s in (SemiGlobal(), own, SemiGlobal(settle=False), replace(own, fall_back=False)):
        dm = _sgm(left, right, background=background, semiglobal=s)
        ok = dm.valid & (np.abs(dm.disparity - d) <= 0.5)
        assert ok[inner].mean() > 0.97
    # unrefined, the settled pixels take the background's disparity as it is: the floor's, not the part's
    dm = _sgm(left, right, background=background, refine=0, semiglobal=own)
    on = dm.valid & (dm.disparity == background)
    assert on[inner & ~part].mean() > 0.9 and not on[part].any()
    # a background that is the floor everywhere, but the part is not there: nothing moves onto it
    dm = _sgm(left, right, background=d - 6.0, semiglobal=own)
    assert (dm.valid & (np.abs(dm.disparity - d) <= 0.5))[inner].mean() > 0.97


def test_aggregation_of_one_line_is_the_recurrence():
    # one row, two candidates of the same band: by hand, the path left to right
    c = np.array([[[0, 9], [9, 0], [9, 0]]], np.uint8)
    lo = np.zeros((1, 3), np.int32)
    flat = np.zeros((1, 3), np.float32)
    got = sg.aggregate_numpy(c, lo, flat, 2, 5, 8.0, paths=8)
    # L→: [0, 9], then [9 + min(0, 9 + 2, 0 + 5) - 0, 0 + min(9, 0 + 2, 5) - 0] = [9, 2],
    #     then [9 + min(9, 2 + 2, 2 + 5) - 2, 0 + min(2, 9 + 2, 7) - 2] = [11, 0]
    # L←: [9, 0], then [9 + min(9, 0 + 2, 5) - 0, 0 + 0 - 0] = [11, 0], then [0 + min(11, 2, 5), 9 + 0] = [2, 9]
    # the six vertical and diagonal paths of a single row see each pixel alone: 6 × C
    expected = np.array([[0, 9], [9, 2], [11, 0]]) + np.array([[2, 9], [11, 0], [9, 0]]) + 6 * c[0]
    np.testing.assert_array_equal(got[0], expected)
    # the rows and the columns alone: the two vertical paths, 2 × C
    four = sg.aggregate_numpy(c, lo, flat, 2, 5, 8.0, paths=4)
    np.testing.assert_array_equal(four[0], expected - 4 * c[0])
    with pytest.raises(InputError, match="paths must be 8 or 4"):
        sg.aggregate_numba(c, lo, flat, 2, 5, 8.0, paths=6)


# --- the matcher -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dots():
    return laser_dot_pair(0)


def _textured(image: np.ndarray) -> np.ndarray:
    """Pixels with a dot within their 7 × 9 window (the descriptor's): texture to match."""
    return ndimage.maximum_filter(image, size=(7, 9)) > 0.25


@pytest.mark.parametrize("method", ["semiglobal", "rounds"])
def test_a_laser_dot_pair_is_recovered_within_half_a_pixel(dots, method):
    left, right, d = dots
    dm = bp.prism.match(left, right, min_disparity=0, max_disparity=16, vertical_range=0, method=method)
    inner = np.zeros(left.shape, bool)
    inner[8:-8, 20:-8] = True  # the left margin shows points the right image does not
    textured = _textured(left) & inner
    assert textured.mean() > 0.5
    ok = dm.valid & (np.abs(dm.disparity - d) <= 0.5)
    assert ok[textured].mean() >= 0.95, f"{100 * ok[textured].mean():.1f} % within 0.5 px ({method})"


def test_swapping_the_pair_negates_disparity_semiglobal(dots):
    left, right, _d = dots
    fwd = _sgm(left, right)
    back = _sgm(right, left, -16, 0)
    v, u = np.nonzero(fwd.valid)
    x = np.rint(u - fwd.disparity[v, u]).astype(int)
    ok = (x >= 0) & (x < left.shape[1])
    v, u, x = v[ok], u[ok], x[ok]
    seen = back.valid[v, x]
    assert seen.mean() > 0.9
    err = np.abs(back.disparity[v, x][seen] + fwd.disparity[v, u][seen])
    assert np.median(err) < 0.25 and (err < 1).mean() > 0.95
    assert np.nanmedian(back.disparity) < 0 < np.nanmedian(fwd.disparity)


@pytest.mark.parametrize("value", [0, 200])
def test_a_textureless_pair_gives_all_invalid_with_a_reason_semiglobal(value):
    flat = np.full(SHAPE, value, np.uint8)
    dm = _sgm(flat, flat)
    assert not dm.valid.any() and np.isnan(dm.disparity).all() and "textureless" in dm.reason


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda left, right: (left, right[:, :-1]), "differ in size"),
        (lambda left, right: (np.where(np.arange(left.size).reshape(left.shape) == 7, np.nan, left), right),
         "non-finite"),
        (lambda left, right: (left.astype(np.complex64), right), "dtype|complex|real"),
        (lambda left, right: (np.stack([left] * 3, -1), np.stack([right] * 3, -1)), "colour"),
        (lambda left, right: (left[:10, :10], right[:10, :10]), "too small"),
    ],
)
def test_bad_images_give_a_specific_error(dots, change, words):
    left, right, _ = dots
    a, b = change(left, right)
    with pytest.raises(InputError, match=words):
        _sgm(a, b, 0, 4)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"min_disparity": 5, "max_disparity": 5}, "empty disparity range"),
        ({"min_disparity": 0, "max_disparity": 400}, "as wide as the image"),
        ({"method": "census"}, "method must be"),
        ({"refine": -1}, "refine"),
    ],
)
def test_bad_options_give_a_specific_error(dots, kwargs, words):
    left, right, _ = dots
    opts = {"min_disparity": 0, "max_disparity": 16, "method": "semiglobal", **kwargs}
    with pytest.raises(InputError, match=words):
        bp.prism.match(left, right, **opts)


def test_thresholds_are_one_frozen_dataclass(dots):
    import dataclasses

    s = SemiGlobal()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.p1 = 3  # type: ignore[misc]
    left, right, _d = dots
    smooth = _sgm(left, right, semiglobal=dataclasses.replace(s, p2=400))
    assert smooth.valid.mean() > 0.5  # a stiffer prior still matches
    with pytest.raises(InputError, match="paths must be 8 or 4, got 6"):
        SemiGlobal(paths=6)
    with pytest.raises(InputError, match="noise_threshold must be >= 0"):
        SemiGlobal(noise_threshold=-1.0)


def test_noise_has_no_sign_and_a_tie_is_no_match():
    # two unrelated noise images: under the noise threshold hardly a position is signed and they cost
    # next to nothing against each other; signed everywhere they cost half of FAR
    rng = np.random.default_rng(9)
    a, b = (100.0 + rng.normal(0.0, 2.0, SHAPE).astype(np.float32) for _ in range(2))
    logs = [bp.prism.filters.laplacian_of_gaussian(x, 1.2) for x in (a, b)]
    threshold = 3.0 * bp.prism.filters.image_noise(a) * bp.prism.filters.log_noise_gain(1.2)
    da, db = (sg.sign_descriptors_numpy(x, threshold) for x in logs)
    share = np.mean([bin(int(x)).count("1") for x in (da[..., 0] | da[..., 1]).ravel()]) / 63
    assert share < 0.01
    assert sg.ternary_costs_numpy(da, db).mean() < 2.0
    signed = [sg.sign_descriptors_numpy(x, 0.0) for x in logs]
    assert sg.ternary_costs_numpy(*signed).mean() == pytest.approx(sg.FAR / 2, rel=0.1)
    # equal costs over a band: no winner
    total = np.zeros((3, 5, 6), np.uint16)
    lo = np.zeros((3, 5), np.int32)
    winners = sg.both_winners_numpy(total, lo)
    for fn in (sg.level_tests_numpy, sg.level_tests_numba):
        assert not fn(*winners, np.zeros((3, 5, 6), np.uint8), lo, 1.0, 0.02)[1].any()


def _middlebury_root():
    from binpick.bench.data import find_data

    return find_data("middlebury2001", needs=("tsukuba", "venus"))


@pytest.mark.skipif(_middlebury_root() is None, reason="Middlebury 2001 data not found (BINPICK_DATA)")
@pytest.mark.parametrize(("name", "dmax", "most"), [("tsukuba", 16, 6.0), ("venus", 20, 4.5)])
def test_real_pairs_bad2(name, dmax, most):
    # measured 3.55 and 2.13 % (StereoSGBM in binpick bench stereo: 4.0 and 5.9 %)
    import imageio.v3 as iio

    d = _middlebury_root() / name
    grey = lambda a: a if a.ndim == 2 else a[..., :3].mean(2)  # noqa: E731
    left, right = grey(iio.imread(d / "imL.png")), grey(iio.imread(d / "imR.png"))
    scale = float((d / "info.txt").read_text().split()[0])
    gt = grey(iio.imread(d / "groundtruth.png")).astype(np.float64) / scale
    mask = (grey(iio.imread(d / "nonocc.png")) == 255) & (gt > 0)
    dm = _sgm(left, right, 0, dmax)
    bad = ~(np.abs(np.where(dm.valid, dm.disparity, np.nan) - gt) <= 2.0)
    assert 100 * bad[mask].mean() < most


def test_residual_band_numba_matches_numpy():
    rng = np.random.default_rng(8)
    guide = (rng.uniform(0, 40, (30, 50)) + np.linspace(0, 9, 50)).astype(np.float32)
    field = (guide + rng.normal(0, 1.3, guide.shape)).astype(np.float32)
    for band, n in ((2, 8), (1, 4), (3, 12)):
        got = sg.residual_band_numba(guide, field, band, n, -3, 45)
        np.testing.assert_array_equal(got, sg.residual_band_numpy(guide, field, band, n, -3, 45))
        assert got.dtype == np.int32

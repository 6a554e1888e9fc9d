"""The compiled PRISM kernels agree with their numpy references; ∇²G and packing behave."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.errors import InputError
from binpick.prism import correlation as K
from binpick.prism import fields, filters, heights, maps, refinement
from binpick.prism.filters import image_noise, laplacian_of_gaussian, log_noise_gain, pack_signs, sigma_of_width


@pytest.mark.parametrize("patch", [8, 16, 32])
def test_pack_rows_numba_matches_numpy(patch: int) -> None:
    signs = np.random.default_rng(patch).random((37, 45)) > 0.5
    np.testing.assert_array_equal(filters.pack_rows_numba(signs, patch), filters.pack_rows_numpy(signs, patch))


def test_pack_layout_holds_the_window_signs() -> None:
    signs = np.random.default_rng(1).random((40, 40)) > 0.5
    words = pack_signs(signs, patch=16)
    y, x = 20, 17
    bits = np.unpackbits(words[y, x].view(np.uint8), bitorder="little")
    window = signs[y - 8 : y + 8, x - 8 : x + 8].ravel()
    np.testing.assert_array_equal(bits.astype(bool), window)


@pytest.mark.parametrize(
    ("kind", "patch"), [(K.EQUIANGULAR, 16), (K.PARABOLA, 16), (K.EQUIANGULAR, 8), (K.PARABOLA, 32)]
)
def test_band_peaks_numba_matches_numpy(kind: int, patch: int) -> None:
    rng = np.random.default_rng(3 + kind)
    base = rng.random((30, 60)) > 0.5
    left = filters.pack_rows_numpy(base, patch)
    right = filters.pack_rows_numpy(np.roll(base, -4, axis=1) ^ (rng.random((30, 60)) > 0.9), patch)
    d_lo = rng.integers(-2, 6, (30, 60)).astype(np.int32)
    d_n = rng.integers(0, 9, (30, 60)).astype(np.int32)  # 0: a pixel not searched
    e_lo = rng.integers(-2, 1, (30, 60)).astype(np.int32)
    a = K.band_peaks_numba(left, right, d_lo, d_n, e_lo, 3, 0, 10, kind)
    b = K.band_peaks_numpy(left, right, d_lo, d_n, e_lo, 3, 0, 10, kind)
    for x, y in zip(a, b, strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype
        np.testing.assert_allclose(x, y, atol=1e-6, equal_nan=True)
    assert np.isnan(a[0][d_n == 0]).all() and not a[4][d_n == 0].any()
    none = np.zeros_like(d_n)
    for x, y in zip(K.band_peaks_numba(left, right, d_lo, none, e_lo, 3, 0, 10, kind),
                    K.band_peaks_numpy(left, right, d_lo, none, e_lo, 3, 0, 10, kind), strict=True):
        np.testing.assert_allclose(x, y, atol=1e-6, equal_nan=True)


def test_laplacian_of_gaussian_zero_on_constant_and_sign_of_a_dot() -> None:
    flat = np.full((40, 40), 7.0, np.float32)
    assert np.abs(laplacian_of_gaussian(flat, 2.0)).max() < 1e-4
    dot = np.zeros((41, 41), np.float32)
    dot[20, 20] = 1.0
    r = laplacian_of_gaussian(dot, sigma_of_width(8.0))
    assert r[20, 20] < 0 < r[20, 30] or r[20, 20] < 0  # a bright dot has a negative ∇²G centre
    assert r.dtype == np.float32
    with pytest.raises(InputError):
        laplacian_of_gaussian(flat, 0.0)
    with pytest.raises(InputError):
        pack_signs(flat > 0, patch=12)


def test_image_noise_is_found_beside_a_texture_and_the_operator_passes_its_gain() -> None:
    rng = np.random.default_rng(4)
    h, w = 120, 160
    v, u = np.mgrid[0:h, 0:w]
    image = 100.0 + 0.3 * u + 0.2 * v  # a plane: no noise of its own
    image[:, : w // 2] += 40.0 * rng.random((h, w // 2))  # a strong texture over half the image
    assert image_noise(image.astype(np.float32)) < 0.01  # the texture is not read as noise
    noisy = (image + rng.normal(0.0, 2.0, (h, w))).astype(np.float32)
    assert image_noise(noisy[:, w // 2 :]) == pytest.approx(2.0, rel=0.15)
    assert image_noise(noisy) == pytest.approx(2.0, rel=0.25)
    assert image_noise(np.full((40, 40), 7.0, np.float32)) == 0.0
    white = rng.standard_normal((200, 200)).astype(np.float32)
    for sigma in (1.2, 2.0):
        inner = laplacian_of_gaussian(white, sigma)[20:-20, 20:-20]
        assert float(inner.std()) == pytest.approx(log_noise_gain(sigma), rel=0.05)


@pytest.mark.parametrize("distortion", [(0.0, 0.0, 0.0, 0.0, 0.0), (-0.05, 0.01, 0.002, -0.001, 0.003)])
def test_plane_points_numba_matches_numpy(distortion: tuple[float, ...]) -> None:
    from binpick.geometry import Camera

    cam = Camera.looking_at((40.0, -30.0, 600.0), (0.0, 0.0, 0.0), width=48, height=36, fov_x_deg=50.0,
                            distortion=distortion)
    rng = np.random.default_rng(3)
    height = rng.uniform(0.0, 150.0, (36, 48)).astype(np.float32)
    height[rng.random((36, 48)) < 0.2] = np.nan
    a, b = heights.plane_points_numba(cam, height), heights.plane_points_numpy(cam, height)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a[..., 2], np.where(np.isnan(height), np.nan, height), atol=1e-9)
    known = ~np.isnan(height)
    np.testing.assert_allclose(cam.project(a[known]), cam.pixel_grid()[known], atol=1e-6)  # each on its own ray


@pytest.mark.parametrize("nearest", [True, False])
@pytest.mark.parametrize("shape", [(23, 31), (230, 310)])
def test_fill_rows_numba_matches_numpy(nearest: bool, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(5)
    field = rng.normal(size=shape).astype(np.float32)
    valid = rng.random(shape) < 0.3
    valid[4] = False  # a row without any valid entry
    valid[7, :] = True
    a, ok_a = fields.fill_rows_numba(field, valid, nearest)
    b, ok_b = fields.fill_rows_numpy(field, valid, nearest)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ok_a, ok_b)
    assert not ok_a[4] and ok_a[7]


def test_relax_numba_matches_numpy() -> None:
    rng = np.random.default_rng(8)
    start = rng.normal(size=(19, 27)).astype(np.float32)
    known = rng.random((19, 27)) < 0.3
    before = start.copy()
    a = fields.relax_numba(start, known, 9)
    b = fields.relax_numpy(start, known, 9)
    np.testing.assert_array_equal(start, before)  # the start is not written to
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[known], start[known])
    assert not np.array_equal(a[~known], start[~known])


@pytest.mark.parametrize(
    ("kind", "patch"), [(K.EQUIANGULAR, 16), (K.PARABOLA, 16), (K.EQUIANGULAR, 8), (K.PARABOLA, 32)]
)
def test_residual_peaks_numba_matches_numpy(kind: int, patch: int) -> None:
    rng = np.random.default_rng(11 + patch + kind)
    base = rng.random((50, 70)) > 0.5
    right = np.roll(base, -3, axis=1) ^ (rng.random((50, 70)) > 0.85)
    lo = rng.integers(-8, 2, (50, 70)).astype(np.int32)
    n = rng.integers(0, 13, (50, 70)).astype(np.int32)  # 0: a pixel not searched
    a = K.residual_peaks_numba(base, right, lo, n, -6, 6, kind, patch, 5)
    b = K.residual_peaks_numpy(base, right, lo, n, -6, 6, kind, patch, 5)
    for x, y in zip(a, b, strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    # The texture is shifted by 3 px: where searched over a band holding 3, forward and back find it.
    hit = (lo <= 2) & (lo + n - 1 >= 4) & (np.abs(a[0] - 3) < 0.5)
    assert hit.sum() > 0.5 * ((lo <= 2) & (lo + n - 1 >= 4)).sum()
    assert np.nanmedian(a[4][hit]) == pytest.approx(-3, abs=0.5)
    assert np.isnan(a[0][n == 0]).all() and not a[3][n == 0].any()


def test_merge_round_numba_matches_numpy() -> None:
    rng = np.random.default_rng(5)
    h, w = 40, 60
    f32 = lambda a: np.asarray(a, np.float32)  # noqa: E731
    residual = f32(rng.uniform(-5, 5, (h, w)))
    residual[rng.random((h, w)) < 0.2] = np.nan
    back = f32(-residual + rng.normal(0, 0.7, (h, w)))
    back[rng.random((h, w)) < 0.1] = np.nan
    field = f32(rng.uniform(0, 30, (h, w)))
    done = rng.random((h, w)) < 0.5
    disparity = f32(field + rng.normal(0, 1, (h, w)))
    disparity[~done] = np.nan
    args = (
        residual, f32(rng.integers(100, 257, (h, w)) / 256), f32(rng.integers(0, 20, (h, w)) / 256),
        rng.random((h, w)) < 0.8, back, field, f32(rng.uniform(-1, 1, (h, w))), rng.random((h, w)) < 0.7,
        done, disparity, f32(rng.random((h, w))), f32(rng.random((h, w))), f32(rng.random((h, w))),
        (0.75, 0.02, 0, 40, 1.0, 0.5),
    )
    a, b = K.merge_round_numba(*args), K.merge_round_numpy(*args)
    for x, y in zip(a[:7], b[:7], strict=True):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    assert a[7:] == b[7:]
    assert 0 < a[7] < h * w and a[6].sum() == a[7]  # some matches pass, some fail


@pytest.mark.parametrize("radius", [3, 10])
def test_plane_values_numba_matches_numpy(radius: int) -> None:


    rng = np.random.default_rng(radius)
    v, u = np.mgrid[0:45, 0:70]
    values = (0.3 * u - 0.2 * v + rng.normal(0, 0.05, u.shape)).astype(np.float32)
    valid = rng.random(u.shape) < 0.3
    valid[:, 20] = True  # a window holding only this column is degenerate: it takes the mean
    valid[10:30, 40:60] = False  # a hole wider than the smaller window
    a, b = (f(values, valid, radius, 4) for f in (fields.plane_values_numba, fields.plane_values_numpy))
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-12)
    assert a[1].any() and not a[1][valid].any()
    # The fitted planes recover the tilted field (the degenerate windows' means aside).
    assert np.median(np.abs(a[0][a[1]] - (0.3 * u - 0.2 * v)[a[1]])) < 0.05


def test_polyval_numba_matches_numpy() -> None:
    polyval_numba, polyval_numpy = heights.polyval_numba, heights.polyval_numpy

    rng = np.random.default_rng(9)
    coef = rng.normal(0, 2, (3, 30, 50))
    d = rng.uniform(-20, 60, (30, 50))
    d[0, :5] = np.nan  # a pixel with no disparity evaluates at t = 0: the constant term
    d[1, :3] = (np.inf, -np.inf, 1e300)
    with np.errstate(over="ignore", invalid="ignore"):  # the huge ones overflow, alike in both
        a, b = polyval_numba(coef, d, 20.0, 35.0), polyval_numpy(coef, d, 20.0, 35.0)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[0, :5], coef[0, 0, :5])
    t = (d[5] - 20.0) / 35.0
    np.testing.assert_allclose(a[5], coef[0, 5] + coef[1, 5] * t + coef[2, 5] * t * t, rtol=1e-12)


def test_lk_kernels_numba_match_numpy() -> None:


    rng = np.random.default_rng(8)
    a = [rng.normal(0, 1, (30, 50)).astype(np.float32) for _ in range(4)]
    for x, y in zip(refinement.lk_products_numba(*a), refinement.lk_products_numpy(*a), strict=True):
        np.testing.assert_array_equal(x, y)
    sums = [np.abs(rng.normal(0, 2, (30, 50))).astype(np.float32) for _ in range(2)]
    sxx, syy = sums
    sxy = (rng.uniform(-1, 1, (30, 50)) * np.sqrt(sxx * syy)).astype(np.float32)
    sxy[:5] = np.sqrt(sxx * syy)[:5]  # singular systems: no step
    d, e, sxr, syr = (rng.normal(0, 1, (30, 50)).astype(np.float32) for _ in range(4))
    args = (d, e, sxx, sxr, syy, sxy, syr)
    got, want = refinement.lk_step_numba(*args), refinement.lk_step_numpy(*args)
    for x, y in zip(got, want, strict=True):
        assert x.dtype == np.float32
        np.testing.assert_array_equal(x, y)
    assert np.abs(got[0] - d).max() <= 0.5 + 1e-6 and (got[0] != d).mean() > 0.5
    assert (got[0][:5] == d[:5]).all()


def test_round_bands_numba_matches_numpy() -> None:
    rng = np.random.default_rng(2)
    h, w = 40, 60
    field = rng.uniform(0, 30, (h, w)).astype(np.float32)
    previous = (field + rng.normal(0, 0.05, (h, w)) * (rng.random((h, w)) < 0.2)).astype(np.float32)
    previous[:5] = np.inf  # the first round: every pixel moved
    zero = np.zeros((h, w), np.float32)
    done = rng.random((h, w)) < 0.7
    args = (field, zero, previous, zero, done, 8, (0.01, 4.0), 4, 12)
    got, want = K.round_bands_numba(*args), K.round_bands_numpy(*args)
    for x, y in zip(got, want, strict=True):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    active, lo, n = got
    assert active[:5].all() and active[~done].all() and not active.all()
    assert (n[~active] == 0).all() and set(np.unique(n[active])) <= {9, 25} and set(np.unique(lo)) == {-4, -12}


def test_output_kernels_numba_match_numpy() -> None:
    rng = np.random.default_rng(7)
    h, w = 37, 53
    disparity = rng.uniform(-3000, 3000, (h, w)).astype(np.float32)
    disparity[:5] = (rng.integers(-64, 64, (5, w)) / 32).astype(np.float32)  # ties at half a code
    disparity[rng.random((h, w)) < 0.1] = np.nan
    valid = rng.random((h, w)) < 0.7
    codes = maps.speckle_codes_numba(disparity, valid)
    np.testing.assert_array_equal(codes, maps.speckle_codes_numpy(disparity, valid))
    assert codes.dtype == np.int16 and (codes[~valid] == maps.NO_CODE).all() and codes.max() == 32000
    vertical, agreement, distinct = (rng.random((h, w)).astype(np.float32) for _ in range(3))
    for a, b in zip(
        maps.masked_maps_numba(disparity, vertical, agreement, distinct, valid),
        maps.masked_maps_numpy(disparity, vertical, agreement, distinct, valid), strict=True,
    ):
        assert a.dtype == b.dtype == np.float32
        np.testing.assert_array_equal(a, b)
    finite = valid & np.isfinite(disparity)
    for nx, ny in ((36, 26), (1, 1), (w, h), (5, 3)):
        for a, b in zip(
            maps.cell_sums_numba(disparity, agreement, finite, nx, ny),
            maps.cell_sums_numpy(disparity, agreement, finite, nx, ny), strict=True,
        ):
            assert a.shape == (ny, nx)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)
        assert maps.cell_sums_numba(disparity, agreement, finite, nx, ny)[0].sum() == finite.sum()


def test_ray_heights_numba_matches_numpy() -> None:
    """Rays from a camera 1 m up onto a bumpy, partly unknown elevation map; a few rays leave the grid,
    one lies level (it meets no cell)."""
    rng = np.random.default_rng(11)
    grid = (30 + 20 * np.sin(np.arange(48)[:, None] / 5.0) * np.cos(np.arange(64)[None] / 7.0)).astype(np.float32)
    grid[rng.random(grid.shape) < 0.15] = np.nan
    elevation = maps.ElevationMap.from_grid(grid, [-160.0, -120.0], 5.0)
    h, w = 30, 40
    u, v = np.meshgrid(np.linspace(-0.17, 0.17, w), np.linspace(-0.13, 0.13, h))
    rays = np.stack([u, v, -np.ones_like(u)], axis=-1)
    rays[0, 0] = [1.0, 0.0, 0.0]
    centre = np.array([3.0, -2.0, 1000.0])
    for start, iterations in ((25.0, 3), (0.0, 1), (60.0, 5)):
        got = maps.ray_heights_numba(elevation, centre, rays, start, iterations)
        want = maps.ray_heights_numpy(elevation, centre, rays, start, iterations)
        assert got.dtype == want.dtype == np.float32
        np.testing.assert_array_equal(got, want)
    assert np.isnan(got[0, 0]) and np.isnan(got).any() and np.isfinite(got).mean() > 0.5


def test_elevation_grid_kernels_numba_match_numpy() -> None:
    rng = np.random.default_rng(12)
    points = np.column_stack([rng.uniform(-50, 50, 4000), rng.uniform(-40, 40, 4000), rng.uniform(0, 30, 4000)])
    points[rng.random(points.shape) < 0.1] = np.nan
    points[:7, 2] = np.inf
    grid_points = points.reshape(40, 100, 3)
    got, want = maps.finite_points_numba(grid_points), maps.finite_points_numpy(grid_points)
    np.testing.assert_array_equal(got, want)
    assert np.isfinite(got).all() and 0.6 * len(points) < len(got) < 0.8 * len(points)
    grids = (((0.0, 0.0), 5.0, (3, 4)), ((-40.0, -30.0), 2.0, (31, 41)), ((-60.0, -50.0), 1.0, (101, 121)))
    for origin, step, shape in grids:
        a, b = maps.cell_means_numba(got, origin, step, shape), maps.cell_means_numpy(got, origin, step, shape)
        assert a.dtype == b.dtype == np.float32
        np.testing.assert_array_equal(a, b)
    assert np.isnan(a).any() and np.isfinite(a).any()  # the 1 mm grid has empty cells


def test_refinement_without_the_vertical_unknown_warps_by_the_levels_offsets():
    # a height table's vertical offset (1.5 px) is given with the level and not solved for: the refinement
    # must warp the right image by it, or its disparity is solved on rows 1.5 px apart
    import cv2

    rng = np.random.default_rng(3)
    left = cv2.GaussianBlur(rng.random((120, 160)).astype(np.float32), (0, 0), 1.0)
    vv, uu = np.mgrid[0:120, 0:160].astype(np.float32)
    right = cv2.remap(left, uu + 5.3, vv - 1.5, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT_101)
    ones = np.ones(left.shape, np.float32)
    lev = maps.Level(5.0 * ones, 1.5 * ones, ones, ones, np.ones(left.shape, bool))
    out = refinement.refine_level(left, right, lev, sigma=2.0, window=3.0, iterations=3, vertical=False)
    inner = np.s_[20:-20, 20:-20]
    assert out.valid[inner].mean() > 0.95
    assert np.median(np.abs(out.disparity[inner] - 5.3)) < 0.05
    np.testing.assert_array_equal(out.vertical[out.valid], 1.5)  # kept as given

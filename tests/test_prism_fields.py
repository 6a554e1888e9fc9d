"""Filling disparity fields: valid entries kept, planes and membranes recovered in holes."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.errors import InputError
from binpick.prism.fields import block_sums, fill_background, fill_membrane, fill_nearest, fill_planes, smooth_field


def _plane(shape: tuple[int, int]) -> np.ndarray:
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float32)
    return (5.0 + 0.8 * u - 0.3 * v).astype(np.float32)


def test_planes_carry_the_slope_into_a_hole() -> None:
    f = _plane((120, 160))
    valid = np.ones(f.shape, bool)
    valid[40:70, 60:90] = False  # a 30 px hole, within the fit's window from its edges
    out = fill_planes(np.where(valid, f, np.nan).astype(np.float32), valid, radius=20)
    assert np.array_equal(out[valid], f[valid])
    assert np.abs(out - f).max() < 1e-2
    # The nearest-entry fill cannot: it is flat along each row of the hole.
    near = fill_nearest(np.where(valid, f, 0).astype(np.float32), valid)
    assert np.abs(near - f).max() > 5


def test_membrane_is_linear_across_a_band_between_two_levels() -> None:
    h, w = 40, 120
    f = np.zeros((h, w), np.float32)
    f[:, 80:] = 30.0
    valid = np.ones((h, w), bool)
    valid[:, 40:80] = False
    out = fill_membrane(f, valid, iterations=400)
    # Laplace's equation with these boundaries: a straight ramp from column 39 (0) to column 80 (30).
    expect = np.interp(np.arange(w), [39, 80], [0.0, 30.0])
    assert np.abs(out[h // 2] - expect).max() < 0.5
    assert np.array_equal(out[valid], f[valid])


def test_planes_fall_back_to_the_membrane_far_from_support() -> None:
    f = np.full((60, 200), 7.0, np.float32)
    valid = np.zeros(f.shape, bool)
    valid[:, :10] = True
    out = fill_planes(f, valid, radius=5)
    assert np.isfinite(out).all()
    assert np.abs(out - 7.0).max() < 1e-4


def test_background_fill_takes_the_farther_side() -> None:
    f = np.array([[10.0, 0, 0, 3.0]], np.float32)
    valid = np.array([[True, False, False, True]])
    assert fill_background(f, valid).tolist() == [[10.0, 3.0, 3.0, 3.0]]
    assert fill_nearest(f, valid).tolist() == [[10.0, 10.0, 3.0, 3.0]]


@pytest.mark.parametrize("fill", [fill_nearest, fill_membrane, fill_planes])
def test_an_all_invalid_field_fills_with_zeros(fill) -> None:
    out = fill(np.full((20, 30), np.nan, np.float32), np.zeros((20, 30), bool))
    assert out.shape == (20, 30) and not out.any()


def test_smoothing_keeps_a_plane() -> None:
    f = _plane((60, 80))
    assert np.abs(smooth_field(f) - f)[8:-8, 8:-8].max() < 1e-3


def test_block_sums_count_and_drop_the_odd_row_and_column() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(7, 9)).astype(np.float32)
    want = a[:6, :8].reshape(3, 2, 4, 2).sum(axis=(1, 3))
    np.testing.assert_allclose(block_sums(a), want, rtol=1e-6)
    mask = np.ones((5, 4), bool)
    counts = block_sums(mask)
    assert counts.shape == (2, 2) and (counts == 4).all()


def test_planes_fill_the_unsupported_holes_by_the_chosen_rule() -> None:
    f = _plane((60, 200))
    valid = np.zeros(f.shape, bool)
    valid[:, :10] = True
    valid[:, -10:] = True
    nearest = fill_planes(f, valid, radius=5, others="nearest")
    membrane = fill_planes(f, valid, radius=5)
    far = (slice(None), slice(40, 160))  # no valid entry within 5 px
    # Flat along each row from the nearer side, against the membrane's ramp between the two sides.
    np.testing.assert_array_equal(nearest[20, 40:100], np.full(60, f[20, 9]))
    assert np.ptp(membrane[far][20]) > 10
    assert np.array_equal(nearest[valid], f[valid]) and np.array_equal(membrane[valid], f[valid])
    with pytest.raises(InputError):
        fill_planes(f, valid, others="linear")


def test_fill_narrow_holes_fills_only_bounded_narrow_holes_from_the_farther_side():
    from binpick.prism.fields import fill_narrow_holes_numpy as fill_narrow_holes

    d = np.array([[5, np.nan, np.nan, 9, np.nan, np.nan, np.nan, np.nan, 2, np.nan]], np.float32)
    e = np.array([[0.1, 0, 0, 0.9, 0, 0, 0, 0, 0.2, 0]], np.float32)
    valid = np.isfinite(d)
    got, ge, filled = fill_narrow_holes(d, e, valid, 3)
    # the 2-wide hole takes 5 (farther than 9), the 4-wide one stays, the open end stays
    np.testing.assert_array_equal(filled[0], [0, 1, 1, 0, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(got[0, 1:3], [5, 5])
    np.testing.assert_array_equal(ge[0, 1:3], [np.float32(0.1)] * 2)
    assert np.isnan(got[0, 4:8]).all() and np.isnan(got[0, 9])
    assert np.array_equal(got[valid], d[valid])
    wider, _, more = fill_narrow_holes(d, e, valid, 4)
    assert more[0, 4:8].all() and (wider[0, 4:8] == 2).all()


def test_fill_narrow_holes_numba_matches_numpy():
    from binpick.prism.fields import fill_narrow_holes_numba, fill_narrow_holes_numpy

    rng = np.random.default_rng(4)
    valid = rng.random((40, 70)) > 0.4
    d = np.where(valid, rng.uniform(0, 30, valid.shape), np.nan).astype(np.float32)
    e = rng.uniform(-1, 1, valid.shape).astype(np.float32)
    for widest in (1, 3, 8):
        for a, b in zip(fill_narrow_holes_numba(d, e, valid, widest), fill_narrow_holes_numpy(d, e, valid, widest),
                        strict=True):
            np.testing.assert_array_equal(a, b)

"""The semi-global matcher's fast preset (``match(preset='fast')``, ``match_fast``): synthetic pairs with
known disparity, bad input."""

from __future__ import annotations

import numpy as np
import pytest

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
from binpick.errors import InputError


def _interior(shape: tuple[int, int]) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[12:-12, 20:-12] = True  # the right image shows nothing left of u = d near the left border
    return m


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
    # without a table the vertical offset is the winner's row of those searched (vertical_range=1): a
    # rectified pair's is 0 but at a few of its pixels
    e = dm.vertical[dm.valid]
    assert (np.abs(e) <= 1).all() and np.mean(np.abs(e) <= 0.5) > 0.95 and np.median(np.abs(e)) < 0.25
    assert np.isnan(dm.vertical[~dm.valid]).all() and not dm.valid.all()
    assert dm.grid["disparity"].shape == (26, 36)


def test_random_dot_field_recovered(dots) -> None:
    _, _, d, dm = dots
    m = _interior(d.shape)
    assert dm.valid[m].mean() > 0.95
    err = np.abs(dm.disparity[m & dm.valid] - d[m & dm.valid])
    # the signs' equiangular fit alone, without the gradient refinement: 0.08 and 0.27 px
    assert np.median(err) < 0.15 and np.percentile(err, 95) < 0.4
    assert np.mean(err < 1.0) > 0.99


@pytest.mark.parametrize("seed", [0, 2])
def test_a_surface_steeply_slanted_in_depth_is_matched(seed: int) -> None:
    # 0.45 px of disparity per pixel down the image: a 16-pixel patch spans 7 px of it.
    left, right, d, _ = random_dot_pair((120, 160), seed=seed, field=slanted_field)
    dm = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=72)
    m = _interior(d.shape)
    assert np.mean(np.abs(dm.disparity[m] - d[m]) <= 1.0) > 0.75  # 0.81 and 0.82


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

    dm, with_table = run(table)
    assert with_table < 0.05
    assert np.isfinite(dm.vertical[dm.valid]).all() and np.abs(dm.vertical[dm.valid]).max() > 5.0  # the table's
    assert np.isnan(dm.vertical[~dm.valid]).all() and not dm.valid.all()


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"min_disparity": 5, "max_disparity": 5}, "empty disparity range"),
        ({"min_disparity": 0, "max_disparity": 400}, "as wide as the image"),
        ({"widths": (8.0, 16.0)}, "coarse to fine"),
        ({"preset": "quick"}, "preset must be one of accurate, fast"),
        ({"method": "fast"}, "method must be 'semiglobal' or 'rounds'"),
    ],
)
def test_bad_options(dots, kwargs: dict, words: str) -> None:
    left, right = dots[0], dots[1]
    with pytest.raises(InputError, match=words):
        bp.prism.match(left, right, **{"preset": "fast", **kwargs})


def test_match_fast_is_match_with_the_fast_preset() -> None:
    left, right, _, _ = random_dot_pair((60, 90), seed=3)
    a = bp.prism.match_fast(left, right, min_disparity=0, max_disparity=16)
    b = bp.prism.match(left, right, min_disparity=0, max_disparity=16, preset="fast")
    for name in ("disparity", "vertical", "quality", "valid", "distinctiveness"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    settings, refine = bp.prism.matching.PRESETS["fast"]
    c = bp.prism.match(left, right, min_disparity=0, max_disparity=16, semiglobal=settings, refine=refine)
    np.testing.assert_array_equal(a.disparity, c.disparity)  # the preset is those settings, nothing more

"""PRISM matching on synthetic pairs with known disparity, invariances, bad input, and Middlebury."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import binpick as bp
from _synthetic_stereo import (
    background_gains,
    bright_box_pair,
    random_dot_pair,
    slanted_field,
    swapped_errors,
    wall_field,
    wide_wall_field,
)
from binpick.errors import InputError


def match(*args, **kwargs):
    """``binpick.prism.match`` with ``method='rounds'``, the method these tests are about."""
    return bp.prism.match(*args, **{"method": "rounds", **kwargs})

MIDDLEBURY = Path(__file__).resolve().parents[2] / "shared" / "data" / "middlebury2001"


@pytest.fixture(scope="module")
def dots():
    left, right, d, e = random_dot_pair((120, 160), seed=0)
    return left, right, d, e, match(left, right, min_disparity=0, max_disparity=16)


def _interior(shape: tuple[int, int]) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[12:-12, 20:-12] = True  # the right image shows nothing left of u = d near the left border
    return m


def test_result_shapes_and_types(dots) -> None:
    left, _, _, _, dm = dots
    assert isinstance(dm, bp.prism.DisparityMap)
    assert dm.shape == left.shape
    for a in (dm.disparity, dm.vertical, dm.quality, dm.distinctiveness):
        assert a.dtype == np.float32 and a.shape == left.shape
    assert dm.valid.dtype == bool
    assert np.isnan(dm.disparity[~dm.valid]).all() and np.isfinite(dm.disparity[dm.valid]).all()
    assert (dm.quality[dm.valid] > 0).all() and (dm.quality <= 1).all()
    assert dm.reason == ""
    assert dm.grid["disparity"].shape == (26, 36) and dm.grid["u"].shape == (36,)


def test_random_dot_field_recovered_within_quarter_pixel(dots) -> None:
    _, _, d, e, dm = dots
    m = _interior(d.shape)
    assert dm.valid[m].mean() > 0.9
    good = m & dm.valid
    err = np.abs(dm.disparity[good] - d[good])
    assert np.mean(err <= 0.25) >= 0.99, f"p99 error {np.percentile(err, 99):.3f} px"
    verr = np.abs(dm.vertical[good] - e[good])
    assert np.mean(verr <= 0.25) >= 0.99, f"vertical p99 error {np.percentile(verr, 99):.3f} px"


@pytest.mark.parametrize("behind", [0.0, 10.0])
def test_given_a_background_the_refinement_on_the_left_gradients_reaches_a_quarter_pixel_too(dots, behind) -> None:
    # With a background the refinement takes the left image's gradients (a fixed normal matrix): the
    # background the pair itself (every pixel settles on it) or 10 px behind it (none does).
    left, right, d, e, _ = dots
    dm = match(left, right, min_disparity=-12, max_disparity=16, background=d - behind)
    m = _interior(d.shape)
    assert dm.valid[m].mean() > 0.9
    good = m & dm.valid
    err, verr = np.abs(dm.disparity[good] - d[good]), np.abs(dm.vertical[good] - e[good])
    assert np.mean(err <= 0.25) >= 0.99, f"p99 error {np.percentile(err, 99):.3f} px"
    assert np.mean(verr <= 0.25) >= 0.99, f"vertical p99 error {np.percentile(verr, 99):.3f} px"


def test_signs_only_is_coarser_but_right(dots) -> None:
    left, right, d, _, _ = dots
    dm = match(left, right, min_disparity=0, max_disparity=16, refine=0, subpixel="parabola")
    good = _interior(d.shape) & dm.valid
    assert np.median(np.abs(dm.disparity[good] - d[good])) < 0.2
    assert np.mean(np.abs(dm.disparity[good] - d[good]) < 1.0) > 0.99


def test_rectified_pair_without_vertical_search() -> None:
    left, right, d, _ = random_dot_pair((120, 160), seed=1, vertical=False)
    dm = match(left, right, min_disparity=0, max_disparity=16, vertical_range=0)
    good = _interior(d.shape) & dm.valid
    assert good.sum() > 0.9 * _interior(d.shape).sum()
    assert np.mean(np.abs(dm.disparity[good] - d[good]) <= 0.25) >= 0.99
    assert np.all(dm.vertical[dm.valid] == 0)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_surface_steeply_slanted_in_depth_is_matched(seed: int) -> None:
    left, right, d, _ = random_dot_pair((120, 160), seed=seed, vertical=False, field=slanted_field)
    dm = match(left, right, min_disparity=0, max_disparity=80, vertical_range=0)
    m = np.zeros(d.shape, bool)
    m[12:-12, 80:-12] = True  # right of the largest disparity, so the right image sees every pixel
    assert dm.valid[m].mean() > 0.9
    good = m & dm.valid
    assert np.mean(np.abs(dm.disparity[good] - d[good]) <= 0.5) >= 0.95


def _wall_within_1px(seed: int, **options: int) -> float:
    """Share of the synthetic bin wall (``wall_field``) that ``match`` gets within 1 px."""
    left, right, d, _ = random_dot_pair((120, 160), seed=seed, vertical=False, field=wall_field)
    wall = np.zeros(d.shape, bool)
    wall[12:-12, 72:98] = True
    dm = match(left, right, min_disparity=0, max_disparity=40, vertical_range=0, **options)
    return float((dm.valid & (np.abs(dm.disparity - d) <= 1.0))[wall].mean())


@pytest.mark.parametrize("seed", [0, 2])
def test_matches_grow_into_a_wall_slanted_in_depth(seed: int) -> None:
    # The sign matches alone (no refinement, which recovers some of the wall by itself).
    once, grown = _wall_within_1px(seed, rounds=1, refine=0), _wall_within_1px(seed, rounds=8, refine=0)
    assert grown >= 0.95, f"{100 * grown:.1f} % of the wall within 1 px"
    assert grown > once + 0.1, f"one round {100 * once:.1f} %, eight {100 * grown:.1f} %"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_growing_the_middle_scale_guides_the_finest_up_a_wide_wall(seed: int) -> None:
    # A wall 80 px wide (64 px of disparity): two rounds at the finest scale alone leave a sixth to a
    # fifth of it more than 1 px off; grown first at half resolution, the guide carries them further.
    left, right, d, _ = random_dot_pair((240, 320), seed=seed, vertical=False, field=wide_wall_field)
    wall = np.zeros(d.shape, bool)
    wall[12:-12, 102:178] = True
    got = {}
    for guide_rounds in (0, 8):
        dm = match(
            left, right, min_disparity=0, max_disparity=80, vertical_range=0, rounds=2, refine=0,
            guide_rounds=guide_rounds,
        )
        got[guide_rounds] = float((dm.valid & (np.abs(dm.disparity - d) <= 1.0))[wall].mean())
    assert got[8] > got[0] + 0.03, f"wall within 1 px: {got}"


@pytest.mark.parametrize("seed", [1, 4, 5])
def test_wall_matches_settle(seed: int) -> None:
    # On these seeds the wall was all matched after two or three rounds but a sixth of it still 1-2 px
    # off, where the rounds stopped: they counted only new matches, not matches that still moved.
    within = _wall_within_1px(seed)
    assert within >= 0.95, f"{100 * within:.1f} % of the wall within 1 px"


def test_swapping_the_pair_negates_disparity(dots) -> None:
    # right as left: the right view's disparity, negative; mirrored and swapped: the same, positive
    left, right, _, _, dm = dots
    found, negated, mirrored, back, mirror = swapped_errors(bp.prism.match, left, right, dm, 16)
    assert found > 0.85 and negated < 0.1 and mirrored < 0.1
    assert back < 0 < mirror


def test_fill_gives_every_pixel(dots) -> None:
    left, right, _, _, _ = dots
    dm = match(left, right, min_disparity=0, max_disparity=16, fill=True)
    assert dm.valid.all() and np.isfinite(dm.disparity).all()


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"min_disparity": 5, "max_disparity": 5}, "empty disparity range"),
        ({"min_disparity": 9, "max_disparity": 3}, "empty disparity range"),
        ({"min_disparity": 0, "max_disparity": 400}, "as wide as the image"),
        ({"min_disparity": 0.5, "max_disparity": 8}, "whole number"),
        ({"vertical_range": -1}, "vertical_range"),
        ({"widths": (8.0, 16.0)}, "coarse to fine"),
        ({"subpixel": "cubic"}, "subpixel"),
        ({"patch": 12}, "patch"),
        ({"rounds": 0}, "rounds"),
        ({"guide_rounds": -1}, "guide_rounds"),
        ({"guide_rounds": 1.5}, "guide_rounds"),
    ],
)
def test_bad_options(dots, kwargs: dict, words: str) -> None:
    left, right = dots[0], dots[1]
    with pytest.raises(InputError, match=words):
        match(left, right, **kwargs)


@pytest.mark.parametrize("matcher", ["match", "match_fast"])
def test_bad_images(dots, matcher: str) -> None:
    run = getattr(bp.prism, matcher)
    left, right = dots[0], dots[1]
    with pytest.raises(InputError, match="differ in size"):
        run(left, right[:, :-1])
    bad = left.copy()
    bad[3, 4] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        run(bad, right)
    bad[3, 4] = np.inf
    with pytest.raises(InputError, match="non-finite"):
        run(left, bad)
    with pytest.raises(InputError, match="colour"):
        run(np.zeros((40, 40, 3)), np.zeros((40, 40, 3)))
    with pytest.raises(InputError, match="too small"):
        run(left[:10, :10], right[:10, :10], max_disparity=4)


@pytest.mark.parametrize("matcher", ["match", "match_fast"])
@pytest.mark.parametrize("value", [0, 128])
def test_textureless_pair_gives_all_invalid_with_reason(value: int, matcher: str) -> None:
    flat = np.full((60, 80), value, np.uint8)
    dm = getattr(bp.prism, matcher)(flat, flat, min_disparity=0, max_disparity=16)
    assert not dm.valid.any() and np.isnan(dm.disparity).all()
    assert "textureless" in dm.reason


def test_texture_only_in_one_image_is_not_a_crash(dots) -> None:
    left = dots[0]
    dm = match(left, np.zeros_like(left), min_disparity=0, max_disparity=16)
    assert not dm.valid.any() and "textureless" in dm.reason


def test_integer_images_are_accepted(dots) -> None:
    left, right = dots[0], dots[1]
    to8 = lambda a: np.clip(128 + 40 * a, 0, 255).astype(np.uint8)  # noqa: E731
    dm = match(to8(left), to8(right), min_disparity=0, max_disparity=16)
    assert dm.valid.mean() > 0.6


def _middlebury(name: str):
    import imageio.v3 as iio

    d = MIDDLEBURY / name
    grey = lambda a: a if a.ndim == 2 else a[..., :3].mean(2)  # noqa: E731
    left, right = grey(iio.imread(d / "imL.png")), grey(iio.imread(d / "imR.png"))
    scale = float((d / "info.txt").read_text().split()[0])
    gt = grey(iio.imread(d / "groundtruth.png")).astype(np.float64) / scale
    nonocc = grey(iio.imread(d / "nonocc.png")) == 255
    return left, right, gt, nonocc & (gt > 0)


@pytest.mark.skipif(not MIDDLEBURY.is_dir(), reason=f"Middlebury data not found at {MIDDLEBURY}")
def test_middlebury_tsukuba_bad2() -> None:
    left, right, gt, mask = _middlebury("tsukuba")
    dm = match(left, right, min_disparity=0, max_disparity=16, vertical_range=0, fill=True)
    assert np.nanmedian(dm.disparity[dm.valid]) > 0
    bad2 = 100 * np.mean(~(np.abs(dm.disparity[mask] - gt[mask]) <= 2))
    assert bad2 < 10.0, f"bad-2 {bad2:.1f} %"  # measured 6.9 % (SGBM here: about 4 %)


def test_a_background_raises_the_guide_onto_a_wall_and_a_loose_one_does_no_harm() -> None:
    # One round, no middle-scale rounds: the wall is not grown into, so what the backdrop gives shows.
    # Measured before writing the test: wall within 1 px 0.66/0.66/0.63 without, 0.65/0.77/0.68 with the
    # true field as the backdrop; with one 6 px below it, the whole pair 0.68/0.70/0.68 (0.66/0.65/0.65).
    gains, loose = background_gains(
        lambda left, right, background: match(
            left, right, min_disparity=0, max_disparity=80, vertical_range=0, rounds=1, guide_rounds=0, refine=0,
            background=background,
        )
    )
    assert np.mean(gains) > 0.03, f"wall gains {gains}"
    assert min(loose) > -0.01, f"a backdrop 6 px below the scene changed the map by {loose}"


def test_pixels_on_the_background_are_settled_and_a_part_in_front_of_it_keeps_its_own() -> None:
    # The match's defaults with a background (two rounds, none on the middle scale). Measured before
    # writing the test, within 0.5 px: the wall 0.87/0.91/0.87 without a background, 1.000 with the true
    # field; a region whose background lies 6 px behind it (a part on the floor) 0.985/0.980/0.974.
    for seed in (0, 1, 2):
        left, right, d, _ = random_dot_pair((240, 320), seed=seed, vertical=False, field=wide_wall_field)
        wall = np.zeros(d.shape, bool)
        wall[12:-12, 102:178] = True
        part = np.zeros(d.shape, bool)
        part[60:140, 200:280] = True
        within = {}
        for name, background in (("none", None), ("true", d), ("part in front", np.where(part, d - 6.0, d))):
            dm = match(
                left, right, min_disparity=0, max_disparity=80, vertical_range=0, refine=0, background=background
            )
            within[name] = dm.valid & (np.abs(dm.disparity - d) <= 0.5)
        assert within["true"][wall].mean() >= 0.99 > within["none"][wall].mean(), seed
        assert within["part in front"][part].mean() >= 0.95, seed
        assert within["part in front"][wall].mean() >= 0.99, seed


def test_the_floor_spread_beside_a_bright_part_falls_back_to_the_backdrop() -> None:
    # Matched without a background, the floor above and below a bright box takes the box's disparity
    # (its contour gives the patches their signs). Measured before writing the test, seeds 0-3: with the
    # centred window only, 62-75 % of those pixels fall back to the floor's disparity (of the box's pixels
    # matched within 0.5 px, 0-0.6 %); with windows shifted up to 2 px, 87-97 % (the box's 0.3-2.1 %). The
    # map is made without the bring-forward, which changes the spread it is given (fewer pixels, 211-242
    # against 228-269, and harder ones: 50-63 and 83-97 % fall back).
    from binpick.prism.backdrop import fall_back_to_backdrop
    from binpick.prism.fields import warp_right

    rows = np.zeros((120, 160), bool)
    rows[30:40] = rows[80:90] = True  # beside the box, and seen by both cameras
    for seed in (0, 1, 2, 3):
        left, right, d = bright_box_pair(seed)
        dm = match(left, right, min_disparity=0, max_disparity=32, vertical_range=0, bring_forward=False)
        floor = np.full(d.shape, 6.0, np.float32)
        back = {
            shift: fall_back_to_backdrop(
                left, right, np.nan_to_num(dm.disparity), np.nan_to_num(dm.vertical), dm.valid, floor,
                warp_right(right, floor, np.zeros_like(floor)), np.ones(d.shape, bool), window=5, shift=shift,
                least=0.9, front=2.0,
            )
            for shift in (0, 2)
        }
        spread = dm.valid & rows & (dm.disparity > d + 2)
        on_box = dm.valid & (d > 10) & (np.abs(dm.disparity - d) <= 0.5)
        assert spread.sum() > 100 and back[0][spread].mean() > 0.6, seed
        assert back[2][spread].mean() > max(0.85, back[0][spread].mean() + 0.1), seed
        assert back[0][on_box].mean() < 0.02 and back[2][on_box].mean() < 0.04, seed
        for b in back.values():
            assert not (b & (dm.disparity <= floor + 2)).any()  # only matches in front of it are tested


def test_bin_disparity_of_a_rig_looking_down() -> None:
    left = bp.geometry.Camera.looking_at((0, 0, 1000), (0, 0, 0), width=160, height=120, fov_x_deg=60)
    right = bp.geometry.Camera.looking_at((60, 0, 1000), (60, 0, 0), width=160, height=120, fov_x_deg=60)
    d = bp.prism.bin_disparity(left, right, {"size": [400, 300, 150], "wall": 10})
    assert d.shape == (120, 160) and d.dtype == np.float32
    # The image centre sees the floor's centre, 1000 mm below: |d| = f b / Z.
    centre = d[59:61, 79:81].mean()
    assert abs(abs(centre) - left.fx * 60 / 1000) < 0.05
    # Outside the bin's rim there is nothing of the bin; the rim (850 mm away) is nearer than the floor.
    assert np.isnan(d[0, 0]) and np.isnan(d[-1, -1])
    assert np.nanmax(np.abs(d)) == pytest.approx(left.fx * 60 / 850, abs=0.05)
    # Made once per rig and handed out read only; another rig gets its own.
    assert bp.prism.bin_disparity(left, right, {"size": [400, 300, 150], "wall": 10}) is d and not d.flags.writeable
    wider = bp.geometry.Camera.looking_at((90, 0, 1000), (90, 0, 0), width=160, height=120, fov_x_deg=60)
    assert abs(abs(bp.prism.bin_disparity(left, wider, {"size": [400, 300, 150], "wall": 10})[59:61, 79:81].mean())
               - left.fx * 90 / 1000) < 0.05


def test_bad_backgrounds_and_bin_specs_are_refused() -> None:
    left, right, _, _ = random_dot_pair((48, 64), seed=0, vertical=False)
    with pytest.raises(InputError, match="background disparity is"):
        match(left, right, max_disparity=16, background=np.zeros((10, 10)))
    with pytest.raises(InputError, match="infinite"):
        match(left, right, max_disparity=16, background=np.full(left.shape, np.inf))
    cam = bp.geometry.Camera.looking_at((0, 0, 1000), (0, 0, 0), width=32, height=24, fov_x_deg=60)
    with pytest.raises(InputError, match="'size'"):
        bp.prism.bin_disparity(cam, cam, {"size": [400, 300]})
    with pytest.raises(InputError, match="positive"):
        bp.prism.bin_disparity(cam, cam, {"size": [400, -300, 150], "wall": 10})


def test_a_strip_in_front_narrower_than_the_coarse_patches_is_found_by_the_hole_search() -> None:
    # A strip 20 px tall at 24 px of disparity, 18 in front of the floor (the top of a ring standing on
    # edge among lying ones): the coarse scales' patches (64 and 32 px) see the floor, and the finest
    # scale's band around their answer never reaches the strip. Measured before writing the test, seeds
    # 0-3: none of the strip within 1 px without the whole-range search of the holes, 58-62 % with it
    # (most of the rest matched to the floor: patches straddling its edges); the floor's wrong matches
    # 1.2-2.1 % before, 1.3-2.4 % after. Given the floor as the background (the search then tries nothing
    # behind it): 0 % before, 58-62 % after, the floor's wrong matches 0.9-1.9 % before, 1.1-2.0 % after.
    # The bring-forward (next test) then raises the strip's share to 62-74 %.
    for seed in (0, 1, 2, 3):
        left, right, d = bright_box_pair(seed, gain=1.0, top=24, box=(50, 70, 30, 140))
        for background in (None, np.full(d.shape, 6.0)):
            dm = match(left, right, min_disparity=0, max_disparity=48, vertical_range=0, background=background)
            strip = d > 10
            right_px = dm.valid & (np.abs(dm.disparity - d) <= 1)
            wrong = dm.valid & (np.abs(dm.disparity - d) > 1)
            assert right_px[strip].mean() > 0.4, seed
            assert wrong[~strip].mean() < 0.04, seed


def test_a_strip_s_edges_matched_behind_are_brought_forward() -> None:
    # The strip of the test above: the pixels along its edges whose patches hold more floor than strip are
    # matched to the floor. Measured before writing the test (seeds 0-3, with and without the floor as the
    # background): without the bring-forward 58-62 % of the strip within 1 px and 22-31 % matched behind
    # it (means 60.2 and 26.6 %), with it 62-74 and 15-20 % (means 69.3 and 18.0 %); the floor's wrong
    # matches 1.1-2.4 % before, 1.0-2.2 % after.
    def shares(forward: bool) -> tuple[float, float, float]:
        ok, behind, wrong = [], [], []
        for seed in (0, 1, 2, 3):
            left, right, d = bright_box_pair(seed, gain=1.0, top=24, box=(50, 70, 30, 140))
            strip = d > 10
            for background in (None, np.full(d.shape, 6.0)):
                dm = match(
                    left, right, min_disparity=0, max_disparity=48, vertical_range=0, background=background,
                    bring_forward=forward,
                )
                ok.append((dm.valid & (np.abs(dm.disparity - d) <= 1))[strip].mean())
                behind.append((dm.valid & (dm.disparity < d - 1))[strip].mean())
                wrong.append((dm.valid & (np.abs(dm.disparity - d) > 1))[~strip].mean())
        return float(np.mean(ok)), float(np.mean(behind)), max(wrong)

    ok_before, behind_before, _ = shares(False)
    ok_after, behind_after, wrong_after = shares(True)
    assert ok_after > 0.66 and ok_after > ok_before + 0.05
    assert behind_after < 0.21 and behind_after < behind_before - 0.05
    assert wrong_after < 0.03


def test_bring_forward_moves_the_edges_matched_behind_and_leaves_the_floor() -> None:
    # The true disparity of the strip pair with its first and last three rows set to the floor's, as the
    # patches straddling its edges match them. Measured before writing the test, seeds 0-3: 67-74 % of
    # those rows brought to within 1 px of the truth; of the floor 0-0.13 % moved, of the strip's other
    # rows none.
    from binpick.prism import backdrop
    from binpick.prism.backdrop import bring_forward

    for seed in (0, 1, 2, 3):
        left, right, d = bright_box_pair(seed, gain=1.0, top=24, box=(50, 70, 30, 140))
        edges = np.zeros(d.shape, bool)
        edges[50:53, 30:140] = edges[67:70, 30:140] = True
        disparity = np.where(edges, 6.0, d).astype(np.float32)
        moved, new_d, new_e = bring_forward(
            left, right, disparity, np.zeros_like(disparity), np.ones(d.shape, bool), None,
            reach=backdrop._FORWARD_REACH, jump=backdrop._FORWARD_JUMP, step=backdrop._FORWARD_STEP,
            offsets=backdrop._FORWARD_OFFSETS,
            window=backdrop._ZNCC_WINDOW, shift=backdrop._ZNCC_SHIFT, least=backdrop._ZNCC_LEAST,
            margin=backdrop._FORWARD_MARGIN,
        )
        assert (np.abs(new_d - d)[edges] <= 1).mean() > 0.6, seed
        assert moved[d < 10].mean() < 0.01 and not moved[(d > 10) & ~edges].any(), seed
        assert np.array_equal(new_d[~moved], disparity[~moved]) and not new_e.any(), seed

"""Height tables from a flat plate at known heights, seen by a verged, rolled, distorted pair."""

from __future__ import annotations

import numpy as np
import pytest

import binpick as bp
from _synthetic_stereo import plane_points, plate_disparity, plate_rig, render_plate
from binpick.errors import CalibrationError, InputError


def match(*args, **kwargs):
    """``binpick.prism.match`` with ``method='rounds'``, the method these tests are about."""
    return bp.prism.match(*args, **{"method": "rounds", **kwargs})

HEIGHTS = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0)
HELD_OUT = (45.0, 105.0)


@pytest.fixture(scope="module")
def rig():
    return plate_rig(width=320, height=240, seed=0)


@pytest.fixture(scope="module")
def plates(rig):
    return [render_plate(rig, z, seed=k) for k, z in enumerate(HEIGHTS)]


@pytest.fixture(scope="module")
def table(rig, plates):
    return bp.prism.calibrate_heights(plates, HEIGHTS, camera=rig.left)


@pytest.fixture(scope="module")
def held_out(rig):
    out = {}
    for z in HELD_OUT:
        left, right = render_plate(rig, z, seed=100 + int(z))
        out[z] = (left, right, match(left, right, min_disparity=-80, max_disparity=80, vertical_range=8))
    return out


def test_calibration_plates_map_back_within_0_2_mm(table, plates) -> None:
    assert max(abs(m) for m in table.residuals["median_mm"]) < 0.2
    for (left, right), z in zip(plates[::2], HEIGHTS[::2], strict=True):
        dm = match(left, right, min_disparity=-80, max_disparity=80, vertical_range=8)
        el = table.elevation(dm)
        assert abs(np.nanmedian(el.height) - z) < 0.2


def test_held_out_heights_within_0_5_mm(table, held_out) -> None:
    for z, (_, _, dm) in held_out.items():
        el = table.elevation(dm)
        assert abs(np.nanmedian(el.height) - z) < 0.5
        assert np.nanpercentile(np.abs(el.height - z), 90) < 3.0
        assert abs(np.nanmedian(el.grid) - z) < 0.5


def test_elevation_points_lie_on_the_plate(rig, table, held_out) -> None:
    z = HELD_OUT[0]
    el = table.elevation(held_out[z][2], grid_step=4.0)
    assert el.frame == "world" and el.points.shape == (240, 320, 3)
    truth = plane_points(rig.left, rig.left.pixel_grid(), z)
    ok = np.isfinite(el.points).all(-1)
    assert ok.mean() > 0.8
    assert np.median(np.linalg.norm(el.points[ok] - truth[ok], axis=-1)) < 1.0
    # the grid covers the plate seen by the camera: a 40° field of view is about 730 × 550 mm at 1 m
    x0, x1, y0, y1 = el.extent
    assert 600 < x1 - x0 < 760 and 450 < y1 - y0 < 580 and el.step == 4.0
    assert np.isfinite(el.grid).mean() > 0.8


def test_without_camera_only_per_pixel_heights(plates) -> None:
    tab = bp.prism.calibrate_heights(plates, HEIGHTS, spatial_degree=3)
    left, right = plates[2]
    el = tab.elevation(match(left, right, min_disparity=-80, max_disparity=80, vertical_range=8))
    assert el.frame == "pixel" and el.points is None and el.grid.shape == (240, 320)
    assert abs(np.nanmedian(el.height) - 60.0) < 0.2


def test_vertical_table_predicts_vertical_disparity(rig, table) -> None:
    z = 75.0
    d, e = plate_disparity(rig, z)
    pred = table.vertical(d)
    assert np.median(np.abs(pred - e)) < 0.1
    assert np.abs(e).max() > 3  # the pair really is far from rectified


def test_matching_guided_by_the_vertical_table(table, held_out) -> None:
    z = HELD_OUT[1]
    left, right, plain = held_out[z]
    guided = match(left, right, min_disparity=-80, max_disparity=80, vertical_range=1, heights=table)
    assert guided.valid.mean() >= plain.valid.mean() - 0.02
    assert abs(np.nanmedian(table.elevation(guided).height) - z) < 0.5
    unguided = match(left, right, min_disparity=-80, max_disparity=80, vertical_range=1)
    assert guided.valid.mean() > unguided.valid.mean()


def test_save_and_load_round_trip(tmp_path, table, held_out) -> None:
    path = tmp_path / "heights.npz"
    table.save(path)
    back = bp.prism.load_heights(path)
    dm = held_out[HELD_OUT[0]][2]
    np.testing.assert_array_equal(back.elevation(dm).height, table.elevation(dm).height)
    assert back.camera is not None and np.allclose(back.camera.K, table.camera.K)
    assert back.image_shape == table.image_shape and back.residuals == table.residuals


def test_the_tables_kept_on_pixel_grids_give_what_a_fresh_table_gives(rig, table) -> None:
    import pickle

    d, _ = plate_disparity(rig, 75.0)
    u = np.arange(0, 320, 2, dtype=np.float64) + 0.5
    v = (np.arange(0, 240, 2, dtype=np.float64) + 0.5)[:, None]
    first = (table.vertical(d), table.height(d), table.vertical(d[::2, ::2], u, v))
    fresh = pickle.loads(pickle.dumps(table))  # what a Dask worker gets: no grids along
    assert not fresh._grids and table._grids
    again = (table.vertical(d), table.height(d), table.vertical(d[::2, ::2], u, v))
    anew = (fresh.vertical(d), fresh.height(d), fresh.vertical(d[::2, ::2], u, v))
    for a, b, c in zip(first, again, anew, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    assert not any(g.flags.writeable for g in table._grids.values())
    # Another grid of the same shape is evaluated afresh, not taken from the one kept.
    shifted = table.vertical(d[::2, ::2], u + 1.0, v)
    assert not np.array_equal(shifted, first[2])


def test_bad_calibration_input(plates, table, held_out) -> None:
    with pytest.raises(CalibrationError, match="one height per pair"):
        bp.prism.calibrate_heights(plates, HEIGHTS[:-1])
    with pytest.raises(CalibrationError, match="distinct plate heights"):
        bp.prism.calibrate_heights(plates[:3], HEIGHTS[:3])
    with pytest.raises(CalibrationError, match="pair"):
        bp.prism.calibrate_heights([plates[0][0]] * 6, HEIGHTS)
    flat = np.zeros((240, 320), np.float32)
    with pytest.raises(CalibrationError, match="plate 0"):
        bp.prism.calibrate_heights([(flat, flat), *plates[1:]], HEIGHTS)
    small = held_out[HELD_OUT[0]][2]
    cut = bp.prism.DisparityMap(small.disparity[:100], small.vertical[:100], small.quality[:100], small.valid[:100])
    with pytest.raises(InputError, match="calibrated"):
        table.elevation(cut)
    with pytest.raises(InputError, match="grid_step"):
        table.elevation(small, grid_step=0)


def test_load_refuses_other_files(tmp_path) -> None:
    p = tmp_path / "x.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(CalibrationError, match="not a binpick height-table"):
        bp.prism.load_heights(p)
    with pytest.raises(CalibrationError, match="cannot read"):
        bp.prism.load_heights(tmp_path / "missing.npz")


def test_search_range_widens_the_calibrated_range_to_whole_pixels() -> None:
    assert bp.prism.search_range(4.4, 44.6) == (0, 53)
    assert bp.prism.search_range(-2.0, 3.0) == (-6, 11)

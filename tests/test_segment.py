"""binpick.segment: regions of smooth surface, Euler numbers, target selection."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

import binpick as bp
from _synthetic_parts import view
from binpick.errors import InputError
from binpick.geometry import axis_angle
from binpick.objects import box, torus
from binpick.photometric import NeedleMap

TORUS, BOX = torus(), box()


def test_two_separated_parts_give_two_regions():
    parts = [(TORUS, np.eye(3), (-35.0, 0.0, 260.0)), (BOX, axis_angle([1, 1, 0], 0.3), (45, 5, 280))]
    needle, ids = view(parts)
    regions = bp.segment.segment(needle)
    big = [r for r in regions if r.area > 200]
    assert len(big) == 2
    for r in big:  # each region lies on one part
        assert len(np.unique(ids[r.mask])) == 1
    assert {int(np.unique(ids[r.mask])[0]) for r in big} == {1, 2}


def test_face_up_torus_has_euler_number_zero_and_box_one():
    needle, _ = view([(TORUS, axis_angle([1, 0, 0], np.pi), (0.0, 0.0, 250.0))])  # axis towards the camera
    (ring,) = bp.segment.segment(needle).regions
    assert ring.euler_number == 0
    needle, _ = view([(BOX, np.eye(3), (0.0, 0.0, 250.0))])
    (face,) = bp.segment.segment(needle).regions
    assert face.euler_number == 1


def test_a_ring_half_in_a_walls_shadow_stays_one_region_across_the_sensors_seam():
    needle, _ = view([(TORUS, axis_angle([1, 0, 0], np.pi), (0.0, 0.0, 250.0))])
    n = needle.normals.copy()
    h, w = needle.shape
    shadow = np.zeros((h, w), dtype=bool)
    shadow[:, w // 2 :] = True  # the right half's normals come from stereo, which errs by some 40 degrees
    tilt = axis_angle([0, 1, 0], np.radians(40.0)).astype(np.float32)
    n[shadow & needle.valid] = n[shadow & needle.valid] @ tilt.T
    mixed = NeedleMap.from_normals(n)
    apart = bp.segment.segment(mixed)
    assert 0 not in [r.euler_number for r in apart if r.area > 200]  # cut along the seam into two arcs
    (ring,) = [r for r in bp.segment.segment(mixed, other_source=shadow) if r.area > 200]
    assert ring.euler_number == 0
    # the same turn within one sensor's normals is a boundary still
    assert 0 not in [r.euler_number for r in bp.segment.segment(mixed, other_source=np.zeros_like(shadow))]
    with pytest.raises(InputError, match="seam_turn_deg"):
        bp.segment.segment(mixed, other_source=shadow, seam_turn_deg=0)
    with pytest.raises(InputError, match="other_source"):
        bp.segment.segment(mixed, other_source=shadow[:-1])


def test_sharp_edges_split_a_box_into_its_faces():
    r = axis_angle([0, 0, 1], 0.4) @ axis_angle([1, 0, 0], 0.6) @ axis_angle([0, 1, 0], 0.5)
    needle, _ = view([(BOX, r, (0.0, 0.0, 250.0))])
    regions = bp.segment.segment(needle, min_area=20)
    assert len(regions) == 3
    for reg in regions:  # every face is flat: one normal per region
        n = needle.normals[reg.mask]
        assert np.degrees(np.arccos(np.clip(n @ n.mean(0) / np.linalg.norm(n.mean(0)), -1, 1))).max() < 1.0
    assert len(bp.segment.segment(needle, max_turn_deg=120)) == 1


def test_region_properties_and_label_map():
    n = np.full((40, 60, 3), np.nan)
    n[5:25, 10:30] = (0, 0, -1)  # 400 px with a 4-px hole
    n[14:16, 19:21] = np.nan
    n[30:36, 40:55] = (0.6, 0, -0.8)  # 90 px
    regions = bp.segment.segment(NeedleMap.from_normals(n), min_area=50)
    assert [r.area for r in regions] == [396, 90]
    assert regions.labels.dtype == np.int32 and regions.labels.shape == (40, 60)
    a = regions[0]
    np.testing.assert_array_equal(a.bbox, [10, 5, 29, 24])
    np.testing.assert_allclose(a.centroid, [19.5, 14.5])
    assert a.euler_number == 1  # the 4-px hole is below min_hole_area
    assert bp.segment.segment(NeedleMap.from_normals(n), min_hole_area=0)[0].euler_number == 0
    assert (regions.labels == 1).sum() == 396 and (regions.labels == 2).sum() == 90
    assert len(bp.segment.segment(NeedleMap.from_normals(n), min_area=100)) == 1


def test_euler_number_is_components_minus_holes():
    rng = np.random.default_rng(4)
    for _ in range(5):
        blob = rng.random((30, 30)) > 0.35
        lab, _ = ndimage.label(blob)  # 4-connected, as the regions are
        big = lab == np.argmax(np.bincount(lab.ravel())[1:]) + 1
        _, n_bg = ndimage.label(~np.pad(big, 1), structure=np.ones((3, 3)))  # 8-connected background
        assert bp.segment.euler_number(big) == 1 - (n_bg - 1)


def test_select_target_prefers_fitting_euler_number_then_area():
    up = axis_angle([1, 0, 0], np.pi)
    needle, ids = view([(TORUS, up, (-40.0, 0.0, 300.0)), (BOX, np.eye(3), (45.0, 0.0, 220.0))])
    regions = bp.segment.segment(needle)
    target = bp.segment.select_target(regions, TORUS)
    assert target and target.euler_number == 0
    assert np.unique(ids[target.mask]).tolist() == [1]
    box_target = bp.segment.select_target(regions, BOX)  # Euler number 1: the (larger) box face
    assert np.unique(ids[box_target.mask]).tolist() == [2]


def test_select_target_topmost_breaks_ties():
    n = np.full((30, 60, 3), np.nan)
    n[5:25, 5:25] = (0, 0, -1)
    n[5:25, 35:55] = (0, 0, -1)
    regions = bp.segment.segment(NeedleMap.from_normals(n))
    heights = np.zeros((30, 60))
    heights[:, 30:] = 50.0
    t = bp.segment.select_target(regions, euler_number=1, heights=heights)
    assert t.centroid[0] > 30
    heights[:, :30] = 80.0
    assert bp.segment.select_target(regions, euler_number=1, heights=heights).centroid[0] < 30


@pytest.mark.parametrize("normals", [np.full((20, 20, 3), np.nan), np.zeros((20, 20, 3))])
def test_empty_or_invalid_needle_map_gives_no_target_with_reason(normals):
    needle = NeedleMap.from_normals(normals, valid=np.zeros((20, 20), bool))
    regions = bp.segment.segment(needle)
    assert len(regions) == 0
    target = bp.segment.select_target(regions, TORUS)
    assert not target
    assert "no regions" in target.reason
    assert target.mask.shape == (20, 20) and not target.mask.any()
    egi = bp.egi.histogram(needle, target.mask)
    assert not egi and egi.reason
    att = bp.egi.match(egi, bp.egi.prototypes(TORUS))
    assert not att and att.reason == egi.reason


def test_no_region_with_the_wanted_euler_number_says_what_it_found():
    n = np.full((20, 20, 3), np.nan)
    n[2:18, 2:18] = (0, 0, -1)
    t = bp.segment.select_target(bp.segment.segment(NeedleMap.from_normals(n)), TORUS)
    assert not t
    assert "Euler number 0" in t.reason and "[1]" in t.reason


def test_bad_input():
    with pytest.raises(InputError, match="NeedleMap"):
        bp.segment.segment(np.zeros((4, 4, 3)))
    needle = NeedleMap.from_normals(np.full((4, 4, 3), np.nan))
    with pytest.raises(InputError, match="max_turn_deg"):
        bp.segment.segment(needle, max_turn_deg=0)
    with pytest.raises(InputError, match="min_area"):
        bp.segment.segment(needle, min_area=0)
    with pytest.raises(InputError, match="Regions"):
        bp.segment.select_target([], TORUS)
    with pytest.raises(InputError, match="heights"):
        bp.segment.select_target(bp.segment.segment(needle), TORUS, heights=np.zeros((3, 3)))


def test_region_map_figure_outlines_the_target(tmp_path):
    from binpick.report.regions import region_map_figure

    needle, _ = view([(TORUS, axis_angle([1, 0, 0], np.pi), (-40.0, 0.0, 300.0)), (BOX, np.eye(3), (45, 0, 220))])
    regions = bp.segment.segment(needle)
    fig = region_map_figure(regions, bp.segment.select_target(regions, TORUS))
    fig.savefig(tmp_path / "regions.png", dpi=60)
    assert "target 2" in fig.axes[0].get_title() or "target 1" in fig.axes[0].get_title()
    no = bp.segment.select_target(regions, euler_number=-3)
    assert "no target" in region_map_figure(regions, no).axes[0].get_title()


def test_grow_numba_matches_numpy() -> None:
    from binpick.segment.kernels import grow_numba, grow_numpy

    rng = np.random.default_rng(3)
    h, w = 41, 57
    comp = np.where(rng.random((h, w)) < 0.2, rng.integers(0, 6, (h, w)), -1).astype(np.int64)
    valid = rng.random((h, w)) < 0.85
    right, down = rng.random((h, w - 1)) < 0.7, rng.random((h - 1, w)) < 0.7
    for steps in (0, 1, 3, 40):
        got, want = grow_numba(comp, valid, right, down, steps), grow_numpy(comp, valid, right, down, steps)
        assert got.dtype == want.dtype == np.int64
        np.testing.assert_array_equal(got, want)
    assert (got >= 0).sum() > 3 * (comp >= 0).sum()  # it grew
    assert np.array_equal(got[comp >= 0], comp[comp >= 0])  # labelled pixels keep their label

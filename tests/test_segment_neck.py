import numpy as np

import binpick as bp


def _two_discs(bridge: int) -> bp.photometric.NeedleMap:
    h, w = 60, 100
    v, u = np.mgrid[0:h, 0:w]
    a = (u - 28) ** 2 + (v - 30) ** 2 < 18**2
    b = (u - 72) ** 2 + (v - 30) ** 2 < 18**2
    neck = (np.abs(v - 30) <= bridge // 2) & (u > 28) & (u < 72)
    mask = a | b | neck
    n = np.where(mask[..., None], np.array([0.0, 0.0, -1.0]), np.nan)
    return bp.photometric.NeedleMap.from_normals(n)


def test_a_thin_bridge_is_cut_and_a_wide_one_is_not():
    thin = bp.segment.segment(_two_discs(2), min_area=50)
    assert len(thin) == 2 and abs(thin[0].area - thin[1].area) < 60
    wide = bp.segment.segment(_two_discs(16), min_area=50)
    assert len(wide) == 1
    kept = bp.segment.segment(_two_discs(2), min_area=50, neck=0)
    assert len(kept) == 1


def _rings_and_disc() -> bp.photometric.NeedleMap:
    h, w = 80, 200
    v, u = np.mgrid[0:h, 0:w]
    r1 = np.hypot(u - 40, v - 40)
    r2 = np.hypot(u - 110, v - 40)
    mask = ((r1 > 10) & (r1 < 30)) | ((r2 > 8) & (r2 < 22)) | (np.hypot(u - 170, v - 40) < 25)
    n = np.where(mask[..., None], np.array([0.0, 0.0, -1.0]), np.nan)
    return bp.photometric.NeedleMap.from_normals(n)


def test_targets_are_ranked_and_the_fallback_comes_last():
    regions = bp.segment.segment(_rings_and_disc(), min_area=50)
    torus = bp.objects.torus()
    ranked = bp.segment.rank_targets(regions, torus)
    assert [r.euler_number for r in ranked] == [0, 0]
    assert ranked[0].area > ranked[1].area
    assert ranked[0].label == bp.segment.select_target(regions, torus).label
    with_fallback = bp.segment.rank_targets(regions, torus, fallback_area=100)
    assert [r.euler_number for r in with_fallback] == [0, 0, 1]
    assert bp.segment.rank_targets(regions, torus, max_area=100) == []

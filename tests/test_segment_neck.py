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

"""The two sensors together: stereo's surface normals completing the needle map where it has none."""

from __future__ import annotations

import numpy as np
import pytest

import binpick as bp
from _synthetic_stereo import plate_rig
from binpick.errors import InputError
from binpick.photometric import NeedleMap, Reason
from binpick.pipeline.hybrid import complete_needle_map
from binpick.prism import ElevationMap, surface_normals


def test_surface_normals_of_a_tilted_plane_seen_from_another_camera() -> None:
    left = plate_rig(width=320, height=240, seed=0).left
    # a plane through the origin tilted 20° about world x
    tilt = np.radians(20.0)
    n_world = np.array([0.0, -np.sin(tilt), np.cos(tilt)])
    rays = left.pose.inverse().apply_vectors(left.pixel_rays(left.pixel_grid()))
    c = left.center
    s = -(c @ n_world) / (rays @ n_world)
    pts = (c + s[..., None] * rays).astype(np.float32)
    pts[:, :20] = np.nan  # stereo saw nothing there
    elev = ElevationMap(np.zeros((2, 2), np.float32), np.zeros(2), 1.0, pts[..., 2].copy(), pts)
    other = bp.geometry.Camera.looking_at([40.0, 0.0, 600.0], [0.0, 0.0, 0.0], width=160, height=120, fov_x_deg=50)
    n = surface_normals(elev, other)
    assert n.shape == (120, 160, 3)
    known = np.isfinite(n).all(axis=-1)
    assert 0.5 < known.mean() < 1.0
    expect = other.pose.rotation @ n_world
    expect = -expect if expect[2] > 0 else expect  # facing the camera
    err = np.degrees(np.arccos(np.clip(n[known] @ expect, -1, 1)))
    assert np.percentile(err, 99) < 1.0
    with pytest.raises(InputError, match="per-pixel points"):
        surface_normals(ElevationMap.from_grid(np.zeros((4, 4)), [0, 0], 1.0), other)


def test_complete_needle_map_fills_only_what_photometric_stereo_left_unsolved() -> None:
    h, w = 4, 5
    up = np.zeros((h, w, 3), np.float32)
    up[..., 2] = -1
    reason = np.full((h, w), Reason.OK, np.uint8)
    reason[0] = Reason.SHADOW
    reason[1, :2] = Reason.MASKED
    valid = reason == Reason.OK
    needle = NeedleMap(
        np.where(valid[..., None], up, np.nan), valid, np.where(valid, 1.0, np.nan).astype(np.float32), reason
    )
    other = np.zeros((h, w, 3), np.float32)
    other[..., 0] = -1.0
    other[0, 0] = np.nan
    done, filled = complete_needle_map(needle, other)
    assert filled.sum() == w - 1 and filled[0, 1:].all()
    np.testing.assert_array_equal(done.normals[valid], up[valid])  # photometric normals untouched
    assert not done.valid[1, :2].any() and (done.reason[1, :2] == Reason.MASKED).all()
    assert (done.reason[done.valid] == Reason.OK).all() and np.isnan(done.albedo[filled]).all()

"""The simulator's stereo projectors (binpick.sim.projector) and the routes that choose one."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.errors import InputError
from binpick.sim import RigSettings
from binpick.sim.projector import blur_levels, defocus_px, defocus_weights, dots_pattern, pattern, speckle_pattern


def test_dots_cover_the_share_asked_and_are_a_few_pixels_wide():
    from scipy import ndimage

    tex = dots_pattern((300, 400), fill=0.10, dot_px=2.5, seed=0)
    peak = ndimage.maximum_filter(tex, size=9)  # each dot's own peak around it
    covered = float(((tex > 0.5 * peak) & (peak > 0.1)).mean())  # within the dots' half-maximum discs
    assert 0.05 <= covered <= 0.15

    labels, n = ndimage.label(tex > 0.25)
    sizes = np.bincount(labels.ravel())[1:]
    assert n > 500
    # 2 texels per image pixel: a 2.5 px dot is about 5 texels across, ~20 texels in area
    assert 5 <= np.median(sizes) <= 40
    amps = ndimage.maximum(tex, labels, np.arange(1, n + 1))
    assert np.std(amps) > 0.08  # brightness jitter


def test_speckle_is_fully_developed_with_grain_of_the_size_asked():
    tex = speckle_pattern((256, 256), grain_px=2.0, seed=1)
    inner = tex[tex < 1]  # below the clip
    assert abs(float(tex.std() / tex.mean()) - 1.0) < 0.25  # contrast of fully developed speckle: 1
    assert inner.size > 0.9 * tex.size
    # autocorrelation falls to half within about a grain (4 texels at 2 per pixel)
    t = tex - tex.mean()
    ac = np.fft.ifft2(np.abs(np.fft.fft2(t)) ** 2).real
    ac /= ac[0, 0]
    half = int(np.argmax(ac[0, :20] < 0.5))
    assert 1 <= half <= 5


def test_patterns_are_reproducible_and_the_random_one_is_the_papers():
    a, fa = pattern("dots", (60, 80), random_cells=(32, 24), fill=0.1, dot_px=2.5, grain_px=2, seed=3)
    b, _ = pattern("dots", (60, 80), random_cells=(32, 24), fill=0.1, dot_px=2.5, grain_px=2, seed=3)
    assert fa == "bilinear" and np.array_equal(a, b)
    r, fr = pattern("random", (60, 80), random_cells=(32, 24), fill=0.1, dot_px=2.5, grain_px=2, seed=3)
    assert fr == "nearest" and r.shape == (24, 32)
    assert np.array_equal(r, (np.random.default_rng([3, 7]).random((24, 32)) > 0.5).astype(np.float32))
    n, _ = pattern("none", (60, 80), random_cells=(32, 24), fill=0.1, dot_px=2.5, grain_px=2, seed=3)
    assert np.ptp(n) == 0
    with pytest.raises(ValueError, match="projector"):
        pattern("laser", (6, 8), random_cells=(3, 2), fill=0.1, dot_px=2.5, grain_px=2, seed=3)


def test_defocus_grows_away_from_the_focal_plane_and_weights_blend_it():
    z = np.array([800.0, 900.0, 1000.0])
    s = defocus_px(z, focus_mm=900, aperture_mm=20, focal_px=1000)
    assert s[1] == 0 and s[0] > 0 and s[2] > 0
    levels = blur_levels(float(s.max()))
    w = defocus_weights(np.array([[0.0, s[0], s[2], np.nan]]), levels)
    assert w.shape == (3, 1, 4)
    np.testing.assert_allclose(w.sum(0), 1.0, atol=1e-6)
    blended = (w * levels[:, None, None]).sum(0)[0]
    np.testing.assert_allclose(blended[:3], [0.0, s[0], s[2]], atol=1e-5)
    assert w[0, 0, 3] == 1.0  # nothing seen: the sharpest


def test_rig_settings_refuse_unknown_projectors_and_bad_parameters():
    assert RigSettings().projector == "random"
    with pytest.raises(InputError, match="projector must be one of"):
        RigSettings(projector="laser")
    with pytest.raises(InputError, match="dot_fill"):
        RigSettings(projector="dots", dot_fill=0.9)


def test_eval_routes_rig_options_to_the_simulator():
    from binpick.cli.evaluate import rig_options

    rig = rig_options(["rig.projector=dots", "segment.max_targets=1", "rig.dot_fill=0.08"])
    assert rig == {"projector": "dots", "dot_fill": 0.08}
    with pytest.raises(InputError, match="projector must be one of"):
        rig_options(["rig.projector=laser"])
    with pytest.raises(InputError, match="FIELD=VALUE"):
        rig_options(["rig.nonsense=1"])


@pytest.mark.parametrize("kind", ["dots", "speckle"])
def test_a_rendered_pair_records_its_projector_and_shows_its_pattern(kind):
    from binpick.sim import make_pile, render_pile

    pile = make_pile(2, "torus", seed=0)
    s = RigSettings(width=96, height=72, spp=2, projector=kind, noise=False)
    scene = render_pile(pile, s, seed=0, calibration=False, interreflection=False)
    assert scene.projector["pattern"] == kind and scene.meta["rig"]["projector"] == kind
    left = scene.images["stereo/left"].astype(np.float64)
    floor = left[scene.truth["stereo/left/instances"] == 0]
    if kind == "dots":  # sparse: most of the floor dark, a few bright dots
        assert np.median(floor) < 0.3 * np.percentile(floor, 99)
    else:  # exponential statistics: contrast near 1
        assert 0.6 < floor.std() / floor.mean() < 1.4

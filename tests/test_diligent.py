"""The DiLiGenT loader and the lookup table on real data (skipped when ../shared/data is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import binpick.photometric as pm
from binpick.errors import InputError
from binpick.io.diligent import load_diligent

DILIGENT = Path(__file__).resolve().parents[2] / "shared" / "data" / "diligent"
needs_data = pytest.mark.skipif(
    not (DILIGENT / "ballPNG").is_dir() or not (DILIGENT / "catPNG").is_dir(),
    reason=f"DiLiGenT data not found at {DILIGENT}",
)


@pytest.fixture(scope="module")
def ball():
    return load_diligent(DILIGENT / "ballPNG")


@pytest.fixture(scope="module")
def cat():
    return load_diligent(DILIGENT / "catPNG")


def _mean_deg(nm: pm.NeedleMap, truth: np.ndarray, where: np.ndarray) -> float:
    return float(np.degrees(pm.angular_error(nm.normals, truth))[where].mean())


@needs_data
def test_loader_converts_to_camera_frame(ball) -> None:
    import imageio.v3 as iio

    k, h, w = ball.images.shape
    assert (k, h, w) == (3, 512, 612) and ball.images.dtype == np.float32
    assert ball.files == ("048.png", "049.png", "096.png")
    # each image divided by its light's r g b intensity, then the mean over r g b
    e = np.loadtxt(DILIGENT / "ballPNG" / "light_intensities.txt")[47]
    raw = iio.imread(DILIGENT / "ballPNG" / "048.png").astype(np.float64)
    np.testing.assert_allclose(ball.images[0], (raw / e).mean(2), rtol=1e-6)
    assert (ball.lights[:, 2] < 0).all()  # towards lights in front of the object: -z in OpenCV's frame
    assert np.allclose(np.linalg.norm(ball.lights, axis=1), 1, atol=1e-3)
    n = ball.normals[ball.mask]
    assert (n[:, 2] <= 1e-6).all() and np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-4)
    assert np.isnan(ball.normals[~ball.mask]).all()
    # upper half of the ball (small v) has normals pointing up the image: n_y < 0 in OpenCV's frame
    rows = np.nonzero(ball.mask.any(1))[0]
    top = ball.mask.copy()
    top[rows.min() + (rows.max() - rows.min()) // 4 :] = False
    assert np.median(ball.normals[top][:, 1]) < -0.5


@needs_data
def test_least_squares_matches_the_published_figure(cat) -> None:
    nm = pm.least_squares(cat.images, cat.lights, mask=cat.mask)
    assert _mean_deg(nm, cat.normals, cat.mask & nm.valid) == pytest.approx(12.2, abs=0.3)


@needs_data
def test_table_from_ball_on_cat(ball, cat) -> None:
    table = pm.calibrate(ball.images, ball.normals, ball.mask, mode="albedo_free")
    nm = table.apply(cat.images, mask=cat.mask)
    ls = pm.least_squares(cat.images, cat.lights, mask=cat.mask)
    both = cat.mask & nm.valid & ls.valid
    assert nm.valid[cat.mask].mean() > 0.6  # the rest is shadow under one of the lights (measured 69 %)
    table_mean = _mean_deg(nm, cat.normals, both)
    assert table_mean < 12.2  # least squares' mean over the whole cat; measured 6.7
    assert table_mean < _mean_deg(ls, cat.normals, both)  # and below it on the same pixels (9.3)


@needs_data
def test_brightness_table_on_diligent_as_the_contract_calls_it(ball, cat) -> None:
    nm = pm.calibrate(ball.images, np.nan_to_num(ball.normals), ball.mask).apply(cat.images, mask=cat.mask)
    assert nm.valid.any() and (nm.normals[nm.valid][:, 2] < 0).mean() > 0.95


def test_missing_folder_names_it(tmp_path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        load_diligent(tmp_path / "nope")
    (tmp_path / "ballPNG").mkdir()
    with pytest.raises(InputError, match=r"lacks light_directions\.txt"):
        load_diligent(tmp_path / "ballPNG")


@needs_data
def test_table_from_cat_on_ball_beats_least_squares(ball, cat) -> None:
    # the bench's case and mode: the ball's normals at the edge of the cat's are where the table's cells
    # follow the shading's trend (the samples carried by a Lambertian fit), not the samples' inside
    from binpick.bench.photometric import diligent_lit

    table = pm.calibrate(cat.images, cat.normals, cat.mask, mode="albedo_free", supersample=2)
    nm = table.apply(ball.images, mask=ball.mask)
    ls = pm.least_squares(ball.images, ball.lights, mask=ball.mask)
    lit = diligent_lit(ball.images, ball.normals, ball.lights, ball.mask)
    both = lit & nm.valid & ls.valid
    assert nm.valid[lit].mean() >= 0.9  # measured 98.5 %
    assert _mean_deg(nm, ball.normals, both) < _mean_deg(ls, ball.normals, both)  # measured 4.60 against 4.67

"""Photometric stereo: the lookup table against ground truth on synthetic spheres and a ray-cast torus.

Tolerances are stated where they are asserted; every scene is 160 × 120 (tests/_synthetic_photometric.py).
"""

from __future__ import annotations

import numpy as np
import pytest

import _synthetic_photometric as syn
import binpick.photometric as pm
from binpick.errors import CalibrationError, InputError
from binpick.geometry import Camera
from binpick.photometric import LookupTable, Reason

NOISE = 0.003  # about one 8-bit grey level on brightness in [0, 1]


@pytest.fixture(scope="module")
def matte_table() -> LookupTable:
    return pm.calibrate_sphere(syn.sphere(noise=NOISE, seed=1).images)


@pytest.fixture(scope="module")
def matte_torus() -> syn.Scene:
    return syn.torus_on_floor(noise=NOISE, seed=3)


def _lit(scene: syn.Scene) -> np.ndarray:
    return scene.mask & ~scene.shadow.any(0) & ~scene.attached.any(0)


# --- agreement with ground truth -------------------------------------------------------------------

def test_matte_sphere_within_tolerance(matte_table: LookupTable) -> None:
    scene = syn.sphere(center=(70.0, 64.0), radius=45.0, noise=NOISE, seed=2)
    nm = matte_table.apply(scene.images)
    lit = _lit(scene)
    e = syn.errors_deg(nm.normals, scene.normals, lit & nm.valid)
    assert nm.valid[lit].mean() > 0.98
    assert np.median(e) < 1.0  # degrees; measured 0.6
    assert np.percentile(e, 95) < 2.0


def test_matte_torus_within_tolerance(matte_table: LookupTable, matte_torus: syn.Scene) -> None:
    nm = matte_table.apply(matte_torus.images)
    lit = _lit(matte_torus)
    e = syn.errors_deg(nm.normals, matte_torus.normals, lit & nm.valid)
    assert nm.valid[lit].mean() > 0.98
    assert np.median(e) < 1.0  # degrees; measured 0.6
    assert np.percentile(e, 95) < 2.0
    assert nm.normals.dtype == np.float32 and nm.albedo.dtype == np.float32 and nm.reason.dtype == np.uint8
    assert (nm.normals[nm.valid][:, 2] < 0).all()
    assert np.allclose(np.linalg.norm(nm.normals[nm.valid], axis=1), 1, atol=1e-5)
    assert np.array_equal(nm.valid, nm.reason == Reason.OK)
    assert np.isnan(nm.normals[~nm.valid]).all()


def test_glossy_table_beats_least_squares() -> None:
    table = pm.calibrate_sphere(syn.sphere(specular=0.6, noise=NOISE, seed=1).images)
    scene = syn.torus_on_floor(specular=0.6, noise=NOISE, seed=3)
    nm = table.apply(scene.images)
    ls = pm.least_squares(scene.images, syn.LIGHTS, dark=table.dark)
    both = _lit(scene) & nm.valid & ls.valid
    table_med = np.median(syn.errors_deg(nm.normals, scene.normals, both))
    ls_med = np.median(syn.errors_deg(ls.normals, scene.normals, both))
    assert table_med < 1.0  # degrees; measured 0.45
    assert ls_med > 3 * table_med  # measured 5.3 against 0.45


def test_perspective_sphere_needs_the_camera() -> None:
    cam = Camera(160, 120, 140.0, 140.0, 79.5, 59.5)
    centre = np.array([40.0, 25.0, 200.0])
    scene = syn.perspective_sphere(cam, centre, 30.0)
    fit = pm.find_sphere(scene.images, camera=cam)
    assert np.degrees(np.arccos(fit.direction @ (centre / np.linalg.norm(centre)))) < 0.1
    assert fit.half_angle == pytest.approx(np.arcsin(30.0 / np.linalg.norm(centre)), rel=0.01)
    errs = {}
    for name, camera in (("perspective", cam), ("orthographic", None)):
        nm = pm.calibrate_sphere(scene.images, camera=camera).apply(scene.images)
        errs[name] = np.median(syn.errors_deg(nm.normals, scene.normals, _lit(scene) & nm.valid))
    assert errs["perspective"] < 1.0  # degrees; measured 0.56
    assert errs["orthographic"] > 5.0  # the limb is not where the orthographic model puts it


def test_sphere_fit_is_subpixel() -> None:
    fit = pm.find_sphere(syn.sphere(center=(81.3, 58.7), radius=47.5, noise=NOISE).images)
    assert np.allclose(fit.center, (81.3, 58.7), atol=0.05)
    assert fit.radius == pytest.approx(47.5, abs=0.05)


# --- impossible triples and shadows ----------------------------------------------------------------

def test_cast_shadows_are_flagged(matte_table: LookupTable, matte_torus: syn.Scene) -> None:
    nm = matte_table.apply(matte_torus.images)
    cast = matte_torus.shadow.any(0)
    assert cast.sum() > 1000  # the scene has cast shadows, on the floor and on the torus itself
    assert np.isin(nm.reason[cast], (Reason.SHADOW, Reason.IMPOSSIBLE)).mean() > 0.99
    assert (nm.reason[_lit(matte_torus)] == Reason.OK).mean() > 0.98


def test_cast_shadow_with_ambient_light_is_still_flagged() -> None:
    table = pm.calibrate_sphere(syn.sphere(noise=NOISE, ambient=0.05, seed=1).images)
    scene = syn.torus_on_floor(noise=NOISE, ambient=0.05, seed=3)
    nm = table.apply(scene.images)
    assert np.isin(nm.reason[scene.shadow.any(0) & scene.mask], (Reason.SHADOW, Reason.IMPOSSIBLE)).mean() > 0.99


def test_mutual_illumination_is_impossible(matte_table: LookupTable, matte_torus: syn.Scene) -> None:
    images = matte_torus.images.copy()
    patch = np.zeros(images.shape[1:], bool)
    patch[40:80, 30:60] = True
    patch &= _lit(matte_torus)
    images[1][patch] += 0.15  # light reflected from a neighbour adds to one image
    nm = matte_table.apply(images)
    assert (nm.reason[patch] == Reason.IMPOSSIBLE).mean() > 0.9


def test_saturated_pixels() -> None:
    cal = syn.sphere(specular=0.6, noise=NOISE, seed=1)
    to8 = lambda im: np.clip(np.round(im * 255 / 0.9), 0, 255).astype(np.uint8)  # noqa: E731
    table = pm.calibrate_sphere(to8(cal.images))
    assert np.all(table.saturation == 255)
    images = to8(syn.sphere(specular=0.6, center=(75.0, 62.0), radius=48.0, seed=2).images)
    nm = table.apply(images)
    assert (nm.reason[(images == 255).any(0)] == Reason.SATURATED).all()
    assert (images == 255).any()


# --- albedo-free table -----------------------------------------------------------------------------

def test_albedo_free_same_normals_at_two_albedos() -> None:
    table = pm.calibrate_sphere(syn.sphere(noise=NOISE, seed=1).images, mode="albedo_free")
    dim = syn.torus_on_floor(albedo=0.5, seed=3)
    bright = syn.torus_on_floor(albedo=0.8, seed=3)
    a, b = table.apply(dim.images), table.apply(bright.images)
    both = _lit(dim) & a.valid & b.valid
    assert both.sum() > 0.95 * _lit(dim).sum()
    assert np.median(syn.errors_deg(a.normals, b.normals, both)) < 0.1
    assert np.median(syn.errors_deg(a.normals, dim.normals, both)) < 1.0
    # the calibration sphere's albedo is 0.8
    assert np.median(a.albedo[both]) == pytest.approx(0.5 / 0.8, rel=0.02)
    assert np.median(b.albedo[both]) == pytest.approx(1.0, rel=0.02)


def test_albedo_free_cells_finer_than_the_resolution(matte_torus: syn.Scene) -> None:
    coarse = pm.calibrate_sphere(syn.sphere(noise=NOISE, seed=1).images, mode="albedo_free")
    resolution = coarse.provenance["resolution"]  # three median scatters of the calibration set
    assert resolution <= coarse.tolerance
    # a quarter of it by default, within 256 cells a coordinate (the index in L2)
    capped = max(coarse.bins) == 256 and np.all(coarse.step <= resolution / 2)
    assert np.all(coarse.step <= resolution / 3.5) or capped
    lit = _lit(matte_torus)
    one_cell = pm.calibrate_sphere(
        syn.sphere(noise=NOISE, seed=1).images, mode="albedo_free",
        bins=int(np.ceil(np.max(coarse.step * np.asarray(coarse.bins)) / coarse.tolerance)),
    )
    errors = []
    for table in (coarse, one_cell):
        nm = table.apply(matte_torus.images)
        errors.append(np.median(syn.errors_deg(nm.normals, matte_torus.normals, lit & nm.valid)))
    assert errors[0] < errors[1]  # the quantisation error falls with the cell size
    assert errors[0] < 1.0  # degrees


def test_brightness_table_refuses_another_albedo(matte_table: LookupTable) -> None:
    dim = syn.torus_on_floor(albedo=0.5, seed=3)
    nm = matte_table.apply(dim.images)
    assert (nm.reason[_lit(dim)] == Reason.IMPOSSIBLE).mean() > 0.9


# --- the detailed pass (step 5) --------------------------------------------------------------------

def test_refine_is_finer_and_only_in_the_region(matte_table: LookupTable, matte_torus: syn.Scene) -> None:
    region = matte_torus.mask
    fine = matte_table.refine(matte_torus.images, region)
    assert np.all(fine.step < matte_table.step / 2.5)
    assert fine.nbytes <= 64 * 2**20
    nm = fine.apply(matte_torus.images, mask=region)
    assert (nm.reason[~region] == Reason.MASKED).all()
    lit = _lit(matte_torus)
    coarse = matte_table.apply(matte_torus.images)
    e_fine = np.median(syn.errors_deg(nm.normals, matte_torus.normals, lit & nm.valid))
    e_coarse = np.median(syn.errors_deg(coarse.normals, matte_torus.normals, lit & coarse.valid))
    assert e_fine <= e_coarse
    assert nm.valid[lit].mean() > 0.98


# --- general calibration object --------------------------------------------------------------------

def test_calibrate_from_known_shape(matte_torus: syn.Scene) -> None:
    # the torus itself, with its true normals, as the calibration object
    lit = _lit(matte_torus)
    table = pm.calibrate(matte_torus.images, np.nan_to_num(matte_torus.normals), lit)
    scene = syn.torus_on_floor(tilt_deg=40.0, noise=NOISE, seed=5)
    nm = table.apply(scene.images)
    e = syn.errors_deg(nm.normals, scene.normals, _lit(scene) & nm.valid)
    assert np.median(e) < 1.5  # degrees; the torus covers fewer orientations than a sphere
    # pixels just past the terminator are below the dark level and left out
    assert 0.9 * lit.sum() < table.provenance["sample_count"] <= lit.sum()


# --- least squares and light estimation ------------------------------------------------------------

def test_least_squares_on_matte_sphere() -> None:
    scene = syn.sphere(noise=NOISE, seed=2)
    nm = pm.least_squares(scene.images, syn.LIGHTS)
    lit = _lit(scene) & nm.valid
    assert lit.sum() > 0.95 * _lit(scene).sum()
    assert np.median(syn.errors_deg(nm.normals, scene.normals, lit)) < 0.5
    assert np.median(nm.albedo[lit]) == pytest.approx(0.8, rel=0.01)
    masked = pm.least_squares(scene.images, syn.LIGHTS, mask=scene.mask)
    assert (masked.reason[~scene.mask] == Reason.MASKED).all()


@pytest.mark.parametrize("specular", [0.0, 0.6])
def test_estimate_lights_from_sphere(specular: float) -> None:
    est = pm.estimate_lights(syn.sphere(specular=specular, noise=NOISE, seed=1).images)
    err = np.degrees(np.arccos(np.clip((est.directions * syn.LIGHTS).sum(1), -1, 1)))
    assert err.max() < 0.5  # degrees; the highlight is left out of the fit (measured < 0.1)
    assert np.allclose(est.intensities, 0.8, rtol=0.01)
    nm = pm.least_squares(syn.sphere(seed=2).images, est.vectors)
    assert np.median(nm.albedo[nm.valid]) == pytest.approx(1.0, rel=0.02)  # relative to the sphere's


# --- save and load ---------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["brightness", "albedo_free"])
def test_save_load_round_trip(tmp_path, mode: str, matte_torus: syn.Scene) -> None:
    table = pm.calibrate_sphere(syn.sphere(noise=NOISE, seed=1).images, mode=mode, bins=48)
    path = table.save(tmp_path / "table")
    assert path.suffix == ".npz"
    back = LookupTable.load(path)
    assert back.mode == mode and back.image_shape == table.image_shape
    assert back.provenance == table.provenance
    for key in ("sample_count", "dark", "tolerance", "mode", "version", "image_shape"):
        assert key in back.provenance
    a, b = table.apply(matte_torus.images), back.apply(matte_torus.images)
    for x, y in zip((a.normals, a.valid, a.albedo, a.reason), (b.normals, b.valid, b.albedo, b.reason), strict=True):
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f")


def test_load_refuses_other_files(tmp_path) -> None:
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(CalibrationError, match="not a binpick lookup table"):
        LookupTable.load(tmp_path / "other.npz")


def test_default_table_fits_64_mib(matte_table: LookupTable) -> None:
    assert matte_table.nbytes < 64 * 2**20
    with pytest.raises(InputError, match="lower bins"):
        pm.calibrate_sphere(syn.sphere(seed=1).images, bins=300)


# --- bad input -------------------------------------------------------------------------------------

def test_two_images_instead_of_three(matte_table: LookupTable) -> None:
    scene = syn.sphere(seed=1)
    with pytest.raises(InputError, match="must hold 3 images, got 2"):
        pm.calibrate_sphere(scene.images[:2])
    with pytest.raises(InputError, match="must hold 3 images, got 2"):
        matte_table.apply(scene.images[:2])
    with pytest.raises(InputError, match="must hold 3 images"):
        pm.calibrate(scene.images[:2], np.nan_to_num(scene.normals), scene.mask)


def test_mismatched_sizes(matte_table: LookupTable) -> None:
    im = syn.sphere(seed=1).images
    with pytest.raises(InputError, match="different shapes"):
        matte_table.apply([im[0], im[1], im[2][:-1]])
    scene = syn.sphere(seed=1)
    with pytest.raises(InputError, match="normals must have shape"):
        pm.calibrate(scene.images, np.nan_to_num(scene.normals)[:-1], scene.mask)
    with pytest.raises(InputError, match="mask must have shape"):
        matte_table.apply(im, mask=scene.mask[:, :-1])


def test_nans_are_refused(matte_table: LookupTable) -> None:
    im = syn.sphere(seed=1).images.copy()
    im[1, 10, 10] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        matte_table.apply(im)
    with pytest.raises(InputError, match="non-finite"):
        pm.least_squares(im, syn.LIGHTS)


def test_all_black_images(matte_table: LookupTable) -> None:
    black = np.zeros((3, *syn.SHAPE), np.float32)
    with pytest.raises(InputError, match="all black"):
        matte_table.apply(black)
    with pytest.raises(InputError, match="all black"):
        pm.calibrate_sphere(black)
    im = syn.sphere(seed=1).images.copy()
    im[2] = 0
    with pytest.raises(InputError, match="image 2 is all black"):
        pm.calibrate_sphere(im)


def test_table_from_another_image_size(matte_table: LookupTable) -> None:
    other = syn.sphere(shape=(96, 128), center=(64.0, 48.0), radius=40.0, seed=1).images
    with pytest.raises(InputError, match="calibrated on 160x120"):
        matte_table.apply(other)


def test_normals_in_the_wrong_frame() -> None:
    scene = syn.sphere(seed=1)
    flipped = np.nan_to_num(scene.normals) * np.array([1.0, -1.0, -1.0])
    with pytest.raises(InputError, match=r"\(1, -1, -1\)"):
        pm.calibrate(scene.images, flipped, scene.mask)


def test_no_sphere_is_refused() -> None:
    rng = np.random.default_rng(0)
    square = np.zeros((3, *syn.SHAPE), np.float32)
    square[:, 30:90, 50:110] = 0.7
    with pytest.raises(CalibrationError, match="no sphere-like blob"):
        pm.calibrate_sphere(square + rng.normal(0, 0.003, square.shape).astype(np.float32))
    with pytest.raises(CalibrationError, match="no sphere-like blob"):
        pm.calibrate_sphere(rng.uniform(0, 1, (3, *syn.SHAPE)).astype(np.float32))
    cut = syn.sphere(center=(150.0, 60.0), radius=40.0).images
    with pytest.raises(CalibrationError, match="border"):
        pm.calibrate_sphere(cut)


def test_coplanar_lights_are_refused() -> None:
    lights = syn.LIGHTS.copy()
    lights[2] = lights[0] + lights[1]
    with pytest.raises(InputError, match="coplanar"):
        pm.least_squares(syn.sphere(seed=1).images, lights)

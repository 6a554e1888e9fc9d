"""The lookup table under a real rig's lamps: near point lights, a darker calibration set, a camera
response, exposures; a synthetic perspective scene of spheres (160 × 120), shaded analytically."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import ndimage

import _synthetic_photometric as syn
import binpick.photometric as pm
from binpick.errors import CalibrationError, InputError
from binpick.geometry import Camera
from binpick.photometric import LookupTable
from binpick.photometric._kernels import lookup_numba, lookup_numpy, map_codes
from binpick.photometric.nearlight import point_maps

CAM = Camera.looking_at((0, 0, 1000), (0, 0, 0), width=160, height=120, fov_x_deg=20.0)
RADIUS = 40.0
CAL_SPHERES = ((95.0, -20.0), (-40.0, 70.0), (-55.0, -55.0))
PARTS = ((35.0, 25.0, 30.0), (-35.0, 5.0, 25.0), (15.0, -45.0, 28.0))  # world x, y, radius (mm): among the spheres


def _lamps(distance: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World positions of three lamps ``distance`` mm from the origin, 60° up, and their powers."""
    el, az = np.radians(60.0), np.radians([90.0, 210.0, 330.0])
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full(3, np.sin(el))], 1)
    return d * distance, np.pi * distance**2 * np.array([1.0, 0.95, 1.05])


@dataclass
class NearScene:
    images: NDArray[np.float32]
    normals: NDArray[np.float64]
    lit: NDArray[np.bool_]
    points: NDArray[np.float64]  # camera frame, mm, at pixel centres (NaN off the spheres)


def render(spheres: list[tuple[float, float, float, float]], distance: float, *, albedo: float = 0.7,
           gain: float = 1.0, noise: float = 0.002, seed: int = 0) -> NearScene:
    """Spheres ``(x, y, z, r)`` (world mm) under near lamps, 2 × 2 samples a pixel; normals at pixel centres."""
    pos_w, power = _lamps(distance)
    lamps = CAM.world_to_camera(pos_w)
    h, w = CAM.height, CAM.width
    off = np.array([-0.25, 0.25])
    acc = np.zeros((3, h, w))
    cover = np.zeros((h, w))
    centre_n = np.full((h, w, 3), np.nan)
    centre_lit = np.zeros((h, w), bool)
    centre_x = np.full((h, w, 3), np.nan)
    for du in (*off, 0.0):
        for dv in (*off, 0.0):
            if (du == 0.0) != (dv == 0.0):
                continue
            uv = CAM.pixel_grid().reshape(-1, 2) + np.array([du, dv])
            rays = CAM.pixel_rays(uv)
            rays /= np.linalg.norm(rays, axis=1, keepdims=True)
            best = np.full(len(rays), np.inf)
            nrm = np.full((len(rays), 3), np.nan)
            for x, y, z, r in spheres:
                c = CAM.world_to_camera(np.array([[x, y, z]]))[0]
                b = rays @ c
                disc = b * b - (c @ c - r * r)
                t = np.where(disc > 0, b - np.sqrt(np.clip(disc, 0, None)), np.inf)
                closer = t < best
                best[closer] = t[closer]
                nrm[closer] = (t[closer, None] * rays[closer] - c) / r
            hit = np.isfinite(best)
            x3 = best[:, None] * rays
            shade = np.zeros((3, len(rays)))
            for k in range(3):
                d = lamps[k] - x3[hit]
                dist = np.linalg.norm(d, axis=1)
                shade[k, hit] = albedo * power[k] * np.clip((nrm[hit] * d).sum(1) / dist, 0, None) / dist**2
            if du == 0.0:
                centre_n = nrm.reshape(h, w, 3)
                centre_x = np.where(hit[:, None], x3, np.nan).reshape(h, w, 3)
                cos = np.stack([((lamps[k] - x3) * nrm).sum(1) for k in range(3)])
                centre_lit = (hit & (cos > 0.05 * np.linalg.norm(lamps[k] - x3, axis=1)).all(0)).reshape(h, w)
            else:
                acc += shade.reshape(3, h, w)
                cover += hit.reshape(h, w)
    rng = np.random.default_rng(seed)
    img = gain * acc / 4 + rng.normal(0, noise, acc.shape)
    # pixels wholly on a sphere: their 3 × 3 neighbourhood covered (the limb's pixels mix it with the background)
    whole = ndimage.binary_erosion(cover == 4, structure=np.ones((3, 3), bool))
    return NearScene(np.clip(img, 0, None).astype(np.float32), centre_n, centre_lit & whole, centre_x)


def _cal(distance: float, **kw) -> NearScene:
    return render([(x, y, RADIUS, RADIUS) for x, y in CAL_SPHERES], distance, **kw)


def _parts(distance: float, **kw) -> NearScene:
    return render([(x, y, r, r) for x, y, r in PARTS], distance, albedo=0.55, **kw)


@pytest.fixture(scope="module")
def near_table() -> LookupTable:
    return pm.calibrate_sphere(_cal(600.0).images, camera=CAM, sphere_radius=RADIUS, mode="albedo_free")


@pytest.fixture(scope="module")
def near_parts() -> NearScene:
    return _parts(600.0, seed=1)


def _solved(table: LookupTable, scene: NearScene) -> tuple[float, float]:
    nm = table.apply(scene.images)
    e = syn.errors_deg(nm.normals, scene.normals, scene.lit & nm.valid)
    return float(nm.valid[scene.lit].mean()), float(np.median(e))


def test_near_lamps_are_fitted(near_table: LookupTable) -> None:
    fitted = np.asarray(near_table.provenance["near_lights"]["positions"])
    true = CAM.world_to_camera(_lamps(600.0)[0])
    # within 5 % of the lamps' 600 mm (the spheres' centres are placed from their image alone)
    assert np.linalg.norm(fitted - true, axis=1).max() < 30.0
    assert near_table.transform is not None and near_table.transform.shape == (9, 160 * 120)


def test_near_light_scene_is_solved_within_its_aim(near_table: LookupTable, near_parts: NearScene) -> None:
    valid, median = _solved(near_table, near_parts)
    assert valid >= 0.95
    assert median <= 2.0  # degrees; measured 0.6


def test_surface_points_beat_the_spheres_plane(near_table: LookupTable) -> None:
    # parts from the floor to 70 mm up, the table's plane at the spheres' centres (40 mm): their
    # surface points (stereo's, in the pipeline) carry each pixel from its own height
    scene = render([(35.0, 25.0, 35.0, 35.0), (-35.0, 5.0, 14.0, 14.0), (15.0, -45.0, 20.0, 20.0)], 600.0,
                   albedo=0.55, seed=4)
    plane = near_table.apply(scene.images)
    at = near_table.apply(scene.images, points=scene.points)
    e_plane = syn.errors_deg(plane.normals, scene.normals, scene.lit & plane.valid)
    e_at = syn.errors_deg(at.normals, scene.normals, scene.lit & at.valid)
    assert at.valid[scene.lit].mean() >= 0.95
    assert np.median(e_at) < 0.8 * np.median(e_plane)
    # unknown points keep the plane's maps; the pipeline's route from heights gives the same points
    unknown = near_table.apply(scene.images, points=np.full(scene.points.shape, np.nan))
    assert np.array_equal(unknown.normals, plane.normals, equal_nan=True)
    world_z = CAM.camera_to_world(scene.points)[..., 2]
    np.testing.assert_allclose(pm.points_at_heights(CAM, world_z), scene.points, atol=1e-6)
    with pytest.raises(InputError, match="points"):
        near_table.apply(scene.images, points=scene.points[:, :, :2])


def test_distant_table_fails_under_near_lamps(near_table: LookupTable, near_parts: NearScene) -> None:
    distant = pm.calibrate_sphere(_cal(600.0).images, camera=CAM, sphere_radius=RADIUS, mode="albedo_free", near=False)
    assert "near_lights" not in distant.provenance and distant.transform is None
    nm = distant.apply(near_parts.images)
    e = syn.errors_deg(nm.normals, near_parts.normals, near_parts.lit & nm.valid)
    assert np.median(e) > 2 * _solved(near_table, near_parts)[1]


def test_calibration_ten_percent_darker_still_solves(near_parts: NearScene) -> None:
    dark = pm.calibrate_sphere(_cal(600.0, gain=0.9).images, camera=CAM, sphere_radius=RADIUS, mode="albedo_free")
    valid, median = _solved(dark, near_parts)
    assert valid >= 0.95 and median <= 2.0


def test_response_curve_is_undone() -> None:
    """A camera of gamma 2.2, 12 bits: the table linearises calibration and scene alike."""
    gamma, white = 2.2, 3686.0

    def encode(x: NDArray) -> NDArray[np.uint16]:
        return np.clip(np.rint(white * (x / 4.0) ** (1 / gamma)), 0, 4095).astype(np.uint16)  # brightest 3.1

    table = pm.calibrate_sphere(encode(_cal(600.0).images), camera=CAM, sphere_radius=RADIUS, mode="albedo_free",
                                response_gamma=gamma, white_level=white)
    parts = _parts(600.0, seed=1)
    nm = table.apply(encode(parts.images))
    e = syn.errors_deg(nm.normals, parts.normals, parts.lit & nm.valid)
    assert nm.valid[parts.lit].mean() >= 0.95 and np.median(e) <= 2.0


def test_near_table_save_load_same_map(tmp_path, near_table: LookupTable, near_parts: NearScene) -> None:
    back = LookupTable.load(near_table.save(tmp_path / "near"))
    a, b = near_table.apply(near_parts.images), back.apply(near_parts.images)
    for x, y in zip((a.normals, a.valid, a.albedo, a.reason), (b.normals, b.valid, b.albedo, b.reason), strict=True):
        np.testing.assert_array_equal(x, y)
    region = near_parts.lit
    fa = near_table.refine(near_parts.images, region).apply(near_parts.images, mask=region)
    fb = back.refine(near_parts.images, region).apply(near_parts.images, mask=region)
    np.testing.assert_array_equal(fa.normals, fb.normals)


def test_detailed_pass_is_prepared_and_as_accurate(near_table: LookupTable, near_parts: NearScene) -> None:
    region = near_parts.lit
    fine = near_table.refine(near_parts.images, region)
    assert fine is near_table.fine and fine.bins[0] > near_table.bins[0]
    nm = fine.apply(near_parts.images, mask=region)
    e = syn.errors_deg(nm.normals, near_parts.normals, region & nm.valid)
    assert np.median(e) <= _solved(near_table, near_parts)[1] + 0.05
    # a table built for the region at query time, as without a prepared one, is no more accurate
    built = near_table.refine(near_parts.images, region, bins=fine.bins[0])
    eb = syn.errors_deg(built.apply(near_parts.images, mask=region).normals, near_parts.normals, region & nm.valid)
    assert np.median(e) <= np.median(eb) + 0.05


def test_near_lights_need_two_spheres_camera_and_radius() -> None:
    one = render([(0.0, 0.0, RADIUS, RADIUS)], 600.0)
    with pytest.raises(CalibrationError, match="two or more places"):
        pm.calibrate_sphere(one.images, camera=CAM, sphere_radius=RADIUS, near=True)
    with pytest.raises(InputError, match="sphere_radius"):
        pm.calibrate_sphere(_cal(600.0).images, camera=CAM, near=True)


def test_point_maps_are_identity_at_the_reference(near_table: LookupTable) -> None:
    lights = pm.NearLights.from_dict(near_table.provenance["near_lights"])
    np.testing.assert_allclose(point_maps(lights, lights.reference[None])[0], np.eye(3), atol=1e-12)


# --- exposure metadata and other bad input ----------------------------------------------------------

@pytest.fixture(scope="module")
def exposed_table() -> LookupTable:
    return pm.calibrate_sphere(syn.sphere(noise=0.003, seed=1).images, exposure=(1.0, 1.0, 1.0))


def test_known_exposure_is_compensated(exposed_table: LookupTable) -> None:
    scene = syn.sphere(center=(70.0, 64.0), radius=45.0, noise=0.003, seed=2)
    plain = exposed_table.apply(scene.images)
    brighter = exposed_table.apply(scene.images * np.float32(1.1), exposure=1.1)
    assert abs(plain.valid.mean() - brighter.valid.mean()) < 0.01
    both = plain.valid & brighter.valid
    assert np.median(syn.errors_deg(plain.normals, brighter.normals, both)) < 0.3


@pytest.mark.parametrize("exposure", [(1.0, 1.0), (1.0, -1.0, 1.0), float("nan")])
def test_mismatched_exposure_metadata(exposed_table: LookupTable, exposure) -> None:
    scene = syn.sphere(noise=0.003, seed=2)
    with pytest.raises(InputError, match="exposure"):
        exposed_table.apply(scene.images, exposure=exposure)


def test_exposure_without_a_calibration_exposure(near_table: LookupTable, near_parts: NearScene) -> None:
    with pytest.raises(InputError, match="calibrated without one"):
        near_table.apply(near_parts.images, exposure=1.0)


@pytest.mark.parametrize("bad", ["size", "black", "nan", "two"])
def test_near_table_bad_input(near_table: LookupTable, near_parts: NearScene, bad: str) -> None:
    imgs = near_parts.images.copy()
    if bad == "size":
        imgs = imgs[:, :100, :140]
        match = "calibrated on 160x120"
    elif bad == "black":
        imgs[:] = 0
        match = "all black"
    elif bad == "nan":
        imgs[1, 5, 5] = np.nan
        match = "non-finite"
    else:
        imgs = imgs[:2]
        match = "3"
    with pytest.raises(InputError, match=match):
        near_table.apply(imgs)


def test_eight_bit_calibration_is_not_mostly_impossible() -> None:
    """Quantised to 8 bits, a noise-free sphere's table still solves the same material's other sphere."""
    q = lambda x: np.clip(np.rint(x * 255), 0, 255).astype(np.uint8)  # noqa: E731
    table = pm.calibrate_sphere(q(syn.sphere(noise=0.0, seed=1).images), mode="albedo_free")
    scene = syn.sphere(center=(70.0, 64.0), radius=45.0, noise=0.0, seed=2)
    nm = table.apply(q(scene.images))
    lit = scene.mask & ~scene.attached.any(0)
    assert nm.valid[lit].mean() > 0.97


# --- the compiled lookup with per-pixel maps agrees with numpy --------------------------------------

@pytest.mark.parametrize("coded", [False, True])
@pytest.mark.parametrize("albedo_free", [False, True])
def test_numba_matches_numpy_with_maps(albedo_free: bool, coded: bool, near_table: LookupTable) -> None:
    rng = np.random.default_rng(3)
    h, w = 61, 71  # more pixels than a block of the kernel
    images = rng.uniform(0.0, 1.2, (3, h, w)).astype(np.float32)
    maps = np.ascontiguousarray((np.eye(3).reshape(1, 9) + rng.normal(0, 0.2, (h * w, 9))).T, dtype=np.float32)
    c = 2 if albedo_free else 3
    bins = np.array([13, 11, 7][:c], dtype=np.int64)
    index = np.where(rng.uniform(size=int(np.prod(bins))) < 0.3, -1, rng.integers(0, 40, int(np.prod(bins))))
    cells = np.concatenate([rng.normal(size=(40, 3)), rng.uniform(0.5, 2, (40, 1))], 1).astype(np.float32)
    lo = np.full(c, 0.05 if not albedo_free else 0.1, np.float32)
    inv_step = (bins / (1.0 - lo) if not albedo_free else bins / 0.5).astype(np.float32)
    args = (images, np.zeros((0, 0), bool), index.astype(np.int32), cells, lo, inv_step, bins,
            np.full(3, 0.05, np.float32), np.full(3, 1.0, np.float32), albedo_free,
            map_codes(maps) if coded else maps)
    ref, fast = lookup_numpy(*args), lookup_numba(*args)
    for x, y in zip(ref, fast, strict=True):
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=1e-6, equal_nan=True)
        else:
            np.testing.assert_array_equal(x, y)
    assert (ref[3] == 4).any() and (ref[3] == 0).any()


def test_map_codes_stand_for_the_maps_within_half_a_step() -> None:
    rng = np.random.default_rng(4)
    maps = (np.eye(3).reshape(9, 1) + rng.normal(0, 0.3, (9, 5000))).astype(np.float32)
    maps[4] = 0.25  # an element that does not change over the image
    codes = map_codes(maps)
    assert codes.codes.dtype == np.uint16 and codes.codes.shape == maps.shape
    err = np.abs(codes.decoded() - maps)
    span = maps.max(1) - maps.min(1)
    assert (err.max(1) <= 0.5 * span / 65535 * 1.01 + 1e-7).all()
    assert err[4].max() == 0.0
    assert map_codes(np.zeros((9, 0), np.float32)).codes.shape == (9, 0)


def test_masked_apply_is_the_whole_map_inside_the_mask(near_table: LookupTable) -> None:
    # the detailed pass looks up only the mask's bounding box: the same cells as the whole image's there
    scene = render([(35.0, 25.0, 35.0, 35.0), (-35.0, 5.0, 14.0, 14.0)], 600.0, albedo=0.55, seed=5)
    mask = np.zeros(scene.lit.shape, bool)
    mask[30:80, 70:130] = scene.lit[30:80, 70:130]
    for points in (None, scene.points):
        whole = near_table.apply(scene.images, points=points)
        part = near_table.apply(scene.images, mask=mask, points=points)
        assert part.valid[mask].mean() > 0.9
        np.testing.assert_array_equal(part.normals[mask], whole.normals[mask])
        np.testing.assert_array_equal(part.reason[mask], whole.reason[mask])
        assert (part.reason[~mask] == pm.Reason.MASKED).all() and np.isnan(part.normals[~mask]).all()

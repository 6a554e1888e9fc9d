"""The simulator's images are physically honest (issue 3): radiometry, shadows, geometry, determinism."""

import numpy as np
import pytest
from scipy.ndimage import binary_erosion

import binpick as bp
from binpick.sim.mitsuba_scene import PlyCache, Surface, render_camera
from binpick.sim.world import WorldGeometry


def _white(scene) -> float:
    return scene.meta["white_level"]


def test_matte_brightness_is_albedo_times_cosine(lone_torus_scene):
    sc = lone_torus_scene
    inst = sc.truth["photometric/instances"]
    n = sc.truth["photometric/normals"]
    albedo = sc.parts[0]["albedo"]
    core = binary_erosion(inst == 1, iterations=1)
    for k, light in enumerate(sc.lights):
        ok = core & ~sc.truth["photometric/shadow"][k] & ~sc.truth["photometric/interreflection"][k]
        expect = albedo * np.clip(n[ok] @ np.asarray(light["direction"]), 0, None)
        got = sc.images[f"photometric/{k}"][ok] / _white(sc)
        sel = expect > 0.15
        rel = np.abs(got[sel] - expect[sel]) / expect[sel]
        assert sel.sum() > 100
        assert np.median(rel) < 0.02 and np.percentile(rel, 90) < 0.05


def test_shadow_masks_agree_with_dark_pixels(small_scene):
    sc = small_scene
    parts = binary_erosion(sc.truth["photometric/instances"] >= 0, iterations=2)
    for k in range(3):
        img = sc.images[f"photometric/{k}"].astype(float) / _white(sc)
        sh = binary_erosion(sc.truth["photometric/shadow"][k], iterations=2) & parts
        lit = binary_erosion(~sc.truth["photometric/shadow"][k], iterations=2) & parts
        assert sh.sum() > 50 and lit.sum() > 50
        assert np.percentile(img[sh], 95) < 0.03  # only interreflected light reaches shadows
        assert np.median(img[lit]) > 5 * np.percentile(img[sh], 95)


def test_plate_depth_is_the_plate_height(small_scene):
    from binpick.sim.scene import _plate_mesh

    left = small_scene.cameras["stereo/left"]
    for h in small_scene.stereo_heights:
        m = _plate_mesh()
        m.apply_translation((0, 0, h))
        z = WorldGeometry([(m, 0, False)]).camera_view(left)["points"][..., 2]
        assert np.nanmax(np.abs(z - h)) < 0.1


def test_true_disparity_reprojects_onto_the_same_point(small_scene):
    sc = small_scene
    left, right = sc.cameras["stereo/left"], sc.cameras["stereo/right"]
    vis = sc.truth["stereo/visible_right"]
    v, u = np.nonzero(vis)
    d, dv = sc.truth["stereo/disparity"][vis], sc.truth["stereo/vertical"][vis]
    x = left.unproject(np.stack([u, v], 1).astype(float), sc.truth["stereo/left/depth"][vis])
    ray = right.pixel_rays(np.stack([u - d, v + dv], 1))
    ray = right.pose.inverse().apply_vectors(ray / np.linalg.norm(ray, axis=1, keepdims=True))
    w = x - right.center
    miss = np.linalg.norm(w - (w * ray).sum(1, keepdims=True) * ray, axis=1)
    assert vis.mean() > 0.5 and np.percentile(miss, 99.9) < 0.05
    assert np.nanmedian(d) > 0  # a left/right pair has positive disparity
    assert np.nanmax(np.abs(dv)) > 0.1  # the rig is misaligned: not rectified


def test_rendered_silhouettes_match_the_truth_through_a_distorted_lens(small_scene):
    sc = small_scene
    cam = sc.cameras["stereo/left"]
    assert cam.has_distortion
    plys = PlyCache()
    try:
        surfs, geo = [], []
        for p in sc.parts:
            model = bp.objects.from_spec(p["model"])
            pose = bp.geometry.RigidTransform.from_dict(p["pose"])
            surfs.append(Surface(plys.get(model.mesh, smooth=True), pose.matrix(), 0.8))
            wm = model.mesh.copy()
            wm.apply_transform(pose.matrix())
            geo.append((wm, p["id"], True))
        img = render_camera(cam, surfs, lights=np.array([[0, 0, 1.0]]), spp=16, max_depth=2)
    finally:
        plys.close()
    truth = WorldGeometry(geo).camera_view(cam)["instances"] > 0
    seen = img > 0.3  # about half-covered pixels of a surface facing the light
    iou = (seen & truth).sum() / (seen | truth).sum()
    assert iou > 0.85
    # a flipped axis, a mislaid principal point or a wrong distortion sign moves the centroid by pixels
    np.testing.assert_allclose(np.argwhere(seen).mean(0), np.argwhere(truth).mean(0), atol=0.3)


def test_a_distorted_lens_draws_board_corners_where_its_model_puts_them():
    """Each pixel of a distorted lens integrates its own footprint. Resampling a pinhole image of
    lens-sized pixels at the pixel centres drew the outer corners of a k1 = -0.05 lens some 0.03 px inwards
    as the refinement finds them in the sharp image (docs/experiments/lens_pixels.py): whichever image
    the corners are refined in, they must lie where the lens model puts them."""
    from binpick.calib import detect_board
    from binpick.calib.detect import SMOOTH_PX, radial_offsets
    from binpick.geometry.camera import Camera
    from binpick.sim.boards import CEILING_LIGHT, BoardSettings, board_surface, held_board_poses

    left, _ = bp.sim.stereo_cameras(bp.sim.RigSettings(width=320, height=240))
    cam = Camera.from_dict({**left.to_dict(), "distortion": [-0.05, 0, 0, 0, 0]})
    settings = BoardSettings()
    poses = held_board_poses([cam], settings, 8, np.random.default_rng(1))
    images = [render_camera(cam, [board_surface(settings.board, wb)], lights=CEILING_LIGHT, spp=16, max_depth=2,
                            seed=k, sampler="multijitter") for k, wb in enumerate(poses)]
    for smooth in (0.0, SMOOTH_PX):
        found = [radial_offsets(detect_board(img, settings.board, smooth_px=smooth), cam, wb)
                 for img, wb in zip(images, poses, strict=True)]
        r, e = (np.concatenate(a) for a in zip(*found, strict=True))
        outer = r > 0.6 * r.max()
        assert outer.sum() > 40
        assert abs(e[outer].mean()) < 0.015, smooth


def test_a_lens_blur_softens_edges_and_keeps_the_light():
    """``blur_px`` puts a Gaussian filter in place of each pixel's box: the board's edges spread over more
    pixels, the image's mean stays, for a pinhole and for a distorted lens."""
    from binpick.sim.boards import CEILING_LIGHT, BoardSettings, board_surface, floor_board_pose

    settings = BoardSettings()
    board = [board_surface(settings.board, floor_board_pose(settings.board))]
    rig = bp.sim.RigSettings(width=160, height=120)
    for cam in (bp.sim.photometric_camera(rig), bp.sim.stereo_cameras(rig)[0]):
        sharp, soft = (render_camera(cam, board, lights=CEILING_LIGHT, spp=16, max_depth=2, seed=1,
                                     sampler="multijitter", blur_px=b) for b in (0.0, 0.8))
        edge = [np.percentile(np.abs(np.diff(a, axis=1)), 99) for a in (sharp, soft)]
        assert edge[1] < 0.85 * edge[0], edge
        assert abs(soft.mean() / sharp.mean() - 1) < 0.01


def test_same_seed_same_bytes(small_scene):
    again = bp.sim.make_scene(seed=3, n_objects=3, width=160, height=120, spp=16, noise=False)
    for k, im in small_scene.images.items():
        np.testing.assert_array_equal(again.images[k], im, err_msg=k)


def test_sensor_noise_is_seeded_and_quantised():
    from binpick.sim.sensor import expose

    rad = np.full((40, 40), 0.5)
    a = expose(rad, white=1.0, bits=12, full_well=20000, read_noise=4, rng=np.random.default_rng(0))
    b = expose(rad, white=1.0, bits=12, full_well=20000, read_noise=4, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.uint16 and a.max() <= 4095
    mean = 0.5 * 0.9 * 4095
    assert abs(a.mean() - mean) < 3
    # shot noise: sigma = sqrt(electrons) scaled to DN
    expect_sd = np.sqrt(0.5 * 20000) * (0.9 * 4095 / 20000)
    assert 0.8 < a.std() / expect_sd < 1.2
    assert expose(rad, white=1.0, bits=8, full_well=2e4, read_noise=0, rng=None).dtype == np.uint8


def test_bad_rig_settings():
    with pytest.raises(bp.errors.InputError, match="material"):
        bp.sim.RigSettings(material="chrome")
    with pytest.raises(bp.errors.InputError, match="unknown rig settings"):
        bp.sim.make_scene(0, 1, widht=100)


def test_llvm_and_scalar_variants_agree_within_noise(small_scene):
    import mitsuba as mi

    from binpick.sim.mitsuba_scene import _mi, render

    _mi()
    sc = small_scene
    cam = sc.cameras["photometric"]
    plys = PlyCache()
    try:
        surfs = []
        for p in sc.parts:
            model = bp.objects.from_spec(p["model"])
            pose = bp.geometry.RigidTransform.from_dict(p["pose"])
            surfs.append(Surface(plys.get(model.mesh, smooth=True), pose.matrix(), 0.7))
        light = np.array([[0.3, 0.2, 0.93]])
        before = mi.variant()
        images = {}
        for v in ("scalar_rgb", "llvm_ad_rgb"):
            try:
                mi.set_variant(v)
            except (ImportError, AttributeError):
                pytest.skip(f"Mitsuba variant {v} is not available here")
            images[v] = render(cam, surfs, lights=light, spp=32, max_depth=3)
        mi.set_variant(before)
    finally:
        plys.close()
    a, b = images["scalar_rgb"], images["llvm_ad_rgb"]
    assert abs(a.mean() - b.mean()) < 0.01 * a.mean()
    assert np.median(np.abs(a - b)) < 1e-4  # only antialiasing at edges differs

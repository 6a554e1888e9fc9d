"""A machined part's target grown over its faces, its class and pose from the surface (pipeline.part_fit)."""

import numpy as np
import pytest

import binpick as bp
from binpick.egi._raycast import render_normals
from binpick.geometry import RigidTransform, axis_angle
from binpick.io.scene import Scene
from binpick.photometric import NeedleMap
from binpick.pipeline.part_fit import camera_points, grow_to_part, settle_part
from binpick.pipeline.run import resolve_catalogue, resolve_model
from binpick.sim.rig import RigSettings, photometric_camera

CAM = photometric_camera(RigSettings())  # 640 x 480: a nut is some 800 pixels


def _world_heights(depth):
    rays = CAM.pixel_rays(CAM.pixel_grid()) * depth[..., None]
    return CAM.camera_to_world(rays)[..., 2]


@pytest.fixture(scope="module")
def nut_view():
    nut = bp.objects.get("nut")
    pose_w = RigidTransform(axis_angle((1, 0.4, 0), 0.9), [10.0, -5.0, 14.0])  # tilted: top and two sides show
    img = render_normals([(nut, CAM.pose @ pose_w)], CAM)
    floor = -CAM.center[2] / (CAM.pixel_rays(CAM.pixel_grid()) @ CAM.pose.rotation)[..., 2]
    depth = np.where(img.ids > 0, img.depth, floor)
    heights = _world_heights(depth)
    needle = NeedleMap.from_normals(np.where((img.ids > 0)[..., None], img.normals, np.nan))
    regions = bp.segment.segment(needle, min_area=10)
    return nut, pose_w, img, heights, needle, regions


def test_camera_points_meet_the_heights(nut_view):
    _, _, img, heights, _, _ = nut_view
    pts = camera_points(CAM, heights)
    m = img.ids > 0
    np.testing.assert_allclose(pts[..., 2][m], img.depth[m], atol=1e-3)
    # a mask gives its pixels' points alone, the same ones
    own = camera_points(CAM, heights, m)
    assert own.shape == (int(m.sum()), 3)
    np.testing.assert_allclose(own, pts[m], rtol=1e-12)


def test_the_target_grows_over_the_parts_faces(nut_view):
    nut, _, img, heights, _, regions = nut_view
    assert len(regions) >= 2  # the creases cut the nut into faces
    first = max(regions, key=lambda r: r.area)
    grown = grow_to_part(first, regions, heights, nut, CAM)
    part = img.ids == 1
    assert first.area < 0.8 * part.sum()
    assert grown.area > 0.75 * part.sum() and np.all(part[grown.mask])


def test_settle_part_finds_the_class_and_the_pose(nut_view):
    nut, pose_w, img, heights, needle, regions = nut_view
    cat = {n: (bp.objects.get(n), bp.egi.prototypes(bp.objects.get(n), n_views=60, n_rays=48))
           for n in ("nut", "bushing")}
    first = max(regions, key=lambda r: r.area)
    rng = np.random.default_rng(0)
    noisy = heights + np.where(img.ids > 0, rng.normal(0, 0.3, heights.shape), 0)
    st = settle_part(first, regions, needle, noisy, img.ids > 0, CAM, cat)
    assert st.model.name == "nut"
    assert np.degrees(nut.symmetry.attitude_error(pose_w.rotation, st.pose.rotation)) < 3.0
    assert np.linalg.norm(st.pose.translation - pose_w.translation) < 1.0
    # the largest region is one of the nut's flat faces: the pose was settled on it, the fit kept as costed
    assert st.on_face, st.on_face.reason
    np.testing.assert_allclose(st.attitude.rotation, st.on_face.rotation)
    assert not np.allclose(st.recognition.fit.rotation, st.on_face.rotation)
    off = settle_part(first, regions, needle, noisy, img.ids > 0, CAM, cat, face_settle=False)
    assert off.on_face is None
    np.testing.assert_allclose(off.attitude.rotation, off.recognition.fit.rotation)


def test_a_mix_of_models_is_resolved():
    cfg = bp.pipeline.Config(model="bracket,nut")
    assert [m.name for m in resolve_catalogue(cfg, Scene())] == ["bracket", "nut"]
    assert resolve_model(cfg, Scene()).name == "bracket"  # the largest bounds a target's area
    mixed = Scene(parts=[{"id": k, "model": {"kind": "catalogue", "name": n}} for k, n in
                         enumerate(["nut", "bushing", "nut"], 1)])
    assert [m.name for m in resolve_catalogue(bp.pipeline.Config(), mixed)] == ["nut", "bushing"]
    assert [m.name for m in resolve_catalogue(bp.pipeline.Config(), Scene())] == ["torus"]
    # made once, not once a pick
    tori = Scene(parts=[{"id": 1, "model": bp.objects.torus().spec()}])
    assert resolve_model(bp.pipeline.Config(), tori) is resolve_model(bp.pipeline.Config(), tori)
    assert resolve_model(bp.pipeline.Config(), Scene()) is resolve_model(bp.pipeline.Config(), Scene())


def test_a_mix_named_with_counts_is_drawn_in_proportion():
    from binpick.sim.scene import expand_mix

    assert expand_mix("bracket,nut:2") == ["bracket", "nut", "nut"]
    assert expand_mix(["torus", "shaft:3"]) == ["torus", "shaft", "shaft", "shaft"]
    assert expand_mix("/parts/c:/x.stl") == "/parts/c:/x.stl" and expand_mix("nut") == "nut"
    assert expand_mix("nut:2") == ["nut", "nut"]


def test_a_bracket_beside_a_nut_with_its_upright_lost_by_stereo_is_not_turned_over():
    """A bracket standing with its upright towards the camera beside a nut. Stereo's heights are smoothed,
    so the thin upright is a height step on both sides and the foreground loses it; turned over with the
    upright hidden, the bracket fits the rest as well. The walls beside the part (``part_points``), the
    photometric normals where stereo saw nothing (``seen``) and the starts ranked by their points settle it."""
    from scipy.ndimage import gaussian_filter

    from binpick.pipeline.run import height_steps

    br, nut = bp.objects.get("bracket"), bp.objects.get("nut")
    pb = RigidTransform(axis_angle((0.3, 1, 0), 0.25) @ axis_angle((0, 0, 1), 0.7),
                        [-12.0, 6.0, 2.0 - br.mesh.bounds[0][2]])
    pn = RigidTransform(axis_angle((1, 0, 0), 0.2), [30.0, -22.0, 7.0])
    img = render_normals([(br, CAM.pose @ pb), (nut, CAM.pose @ pn)], CAM)
    rays = CAM.pixel_rays(CAM.pixel_grid())
    floor = -CAM.center[2] / (rays @ CAM.pose.rotation)[..., 2]
    h = _world_heights(np.where(img.ids > 0, img.depth, floor))
    h = gaussian_filter(h, 2.0) + np.random.default_rng(0).normal(0, 0.3, h.shape)  # stereo: smoothed, noisy
    background = (h < 4.0) | height_steps(h, 4.0)
    assert np.mean(background[img.ids == 1]) > 0.3  # the upright is lost
    needle = NeedleMap.from_normals(np.where((img.ids > 0)[..., None], img.normals, np.nan))
    masked = NeedleMap.from_normals(np.where(((img.ids > 0) & ~background)[..., None], img.normals, np.nan))
    regions = bp.segment.segment(masked, min_area=10)
    cat = {n: (bp.objects.get(n), bp.egi.prototypes(bp.objects.get(n), n_views=60, n_rays=48))
           for n in ("bracket", "nut")}
    target = max((r for r in regions if np.mean(img.ids[r.mask] == 1) > 0.9), key=lambda r: r.area)
    st = settle_part(target, regions, needle, h, ~background & np.isfinite(h), CAM, cat, seen=needle)
    assert st.model.name == "bracket"
    assert np.degrees(br.symmetry.attitude_error(pb.rotation, st.pose.rotation)) < 3.0
    assert np.linalg.norm(st.pose.translation - pb.translation) < 1.5


def test_a_gear_lying_hub_up_is_not_turned_over():
    """A gear blank lying flat with its hub towards the camera. The hub stands 6 mm above the disc, a height
    step, so the hub's top is cut into regions of its own inside the disc's ring; on a rendered pile, with
    the ring alone the gear turned over (hub down, out of sight) fitted as well as the truth (1.03 against
    1.06 mm²). The hub's faces, inside the ring's hole and in front of it, are the part's own and join."""
    from scipy.ndimage import binary_fill_holes, gaussian_filter

    from binpick.pipeline.run import height_steps

    gear = bp.objects.get("gear")
    pg = RigidTransform(axis_angle((1, 0.3, 0), 0.12), [5.0, -8.0, -gear.mesh.bounds[0][2] + 1.0])
    img = render_normals([(gear, CAM.pose @ pg)], CAM)
    rays = CAM.pixel_rays(CAM.pixel_grid())
    floor = -CAM.center[2] / (rays @ CAM.pose.rotation)[..., 2]
    h = _world_heights(np.where(img.ids > 0, img.depth, floor))
    h = gaussian_filter(h, 0.5) + np.random.default_rng(0).normal(0, 0.3, h.shape)  # a sharp step at the hub
    background = (h < 4.0) | height_steps(h, 4.0)
    needle = NeedleMap.from_normals(np.where((img.ids > 0)[..., None], img.normals, np.nan))
    masked = NeedleMap.from_normals(np.where(((img.ids > 0) & ~background)[..., None], img.normals, np.nan))
    regions = bp.segment.segment(masked, min_area=10)
    ring = max(regions, key=lambda r: r.area)
    assert ring.euler_number == 0  # the disc's face; the hub's top is cut off, in regions of its own
    assert np.mean(h[ring.mask] > 15.0) < 0.02
    hub = (img.ids == 1) & (h > 15.0) & ~background
    assert np.mean(ring.mask[hub]) < 0.02
    grown = grow_to_part(ring, regions, h, gear, CAM)  # the hub's faces join across their 6 mm step
    assert np.mean(grown.mask[hub]) > 0.8
    # the bore, seen through the hub and below it, does not
    floor_seen = (img.ids == 0) & binary_fill_holes(img.ids == 1)
    assert floor_seen.any() and not np.any(grown.mask & floor_seen)
    cat = {"gear": (gear, bp.egi.prototypes(gear, n_views=60, n_rays=48))}
    st = settle_part(ring, regions, needle, h, ~background & np.isfinite(h), CAM, cat, seen=needle)
    assert np.degrees(gear.symmetry.attitude_error(pg.rotation, st.pose.rotation)) < 3.0
    assert np.linalg.norm(st.pose.translation - pg.translation) < 1.5


def test_a_shaft_beside_another_is_fitted_on_its_own_points(monkeypatch):
    """Two stepped shafts lying side by side, touching, the other turned end for end. Their heights
    continue across the line where they touch, and the union of the two fits inside a shaft's bounding
    sphere; but it is wider than any view of one shaft across its narrowest direction (the diagonal of
    its two shorter sides, 28 mm), so the target does not grow over the neighbour. On rendered shaft
    piles that growth fitted the target to its neighbours' points, turned end for end or 35 mm off. Where
    a growth does take in a neighbour (here, with the width rule off), the fit that explains under 90 % of
    the target's own points gives way to the target's own fit."""
    from scipy.ndimage import gaussian_filter

    from binpick.pipeline.part_fit import explained
    from binpick.pipeline.run import height_steps

    shaft = bp.objects.get("shaft")
    lying = axis_angle((0, 1, 0), np.pi / 2)
    p1 = RigidTransform(lying, [0.0, 0.0, 10.0])
    p2 = RigidTransform(axis_angle((0, 0, 1), np.pi) @ lying, [0.0, 20.2, 10.0])
    img = render_normals([(shaft, CAM.pose @ p1), (shaft, CAM.pose @ p2)], CAM)
    rays = CAM.pixel_rays(CAM.pixel_grid())
    floor = -CAM.center[2] / (rays @ CAM.pose.rotation)[..., 2]
    h = _world_heights(np.where(img.ids > 0, img.depth, floor))
    h = gaussian_filter(h, 1.5) + np.random.default_rng(0).normal(0, 0.3, h.shape)
    background = (h < 4.0) | height_steps(h, 4.0)
    needle = NeedleMap.from_normals(np.where((img.ids > 0)[..., None], img.normals, np.nan))
    masked = NeedleMap.from_normals(np.where(((img.ids > 0) & ~background)[..., None], img.normals, np.nan))
    regions = bp.segment.segment(masked, min_area=10)
    target = max((r for r in regions if np.mean(img.ids[r.mask] == 1) > 0.9), key=lambda r: r.area)
    cat = {"shaft": (shaft, bp.egi.prototypes(shaft, n_views=60, n_rays=48))}
    fg = (img.ids > 0) & (h > 4.0)  # stereo's smoothing fills the groove where they touch
    grown = grow_to_part(target, regions, h, shaft, CAM, foreground=fg)
    assert np.mean(img.ids[grown.mask] == 2) < 0.02  # the neighbour is not taken in...
    assert np.mean(grown.mask[img.ids == 1]) > 0.4  # ...while the target's own faces are
    assert shaft.narrow_width < 30.0 < 2 * shaft.bounding_radius
    own = camera_points(CAM, h)[target.mask]
    own = own[np.isfinite(own).all(axis=1)]
    st = settle_part(target, regions, needle, h, fg, CAM, cat, seen=needle)
    assert explained(shaft, st.recognition.fit, own) > 0.9
    assert np.degrees(shaft.symmetry.attitude_error(p1.rotation, st.pose.rotation)) < 3.0
    assert np.linalg.norm(st.pose.translation - p1.translation) < 1.5
    # without the width rule the target grows over the neighbour; the fit of the union explains too little
    # of the target's own points, and the target fitted alone is taken instead
    monkeypatch.setattr(type(shaft), "narrow_width", property(lambda self: float("inf")))
    grown = grow_to_part(target, regions, h, shaft, CAM, foreground=fg)
    assert np.mean(img.ids[grown.mask] == 2) > 0.3
    st = settle_part(target, regions, needle, h, fg, CAM, cat, seen=needle)
    assert explained(shaft, st.recognition.fit, own) > 0.9
    assert np.degrees(shaft.symmetry.attitude_error(p1.rotation, st.pose.rotation)) < 3.0
    assert np.linalg.norm(st.pose.translation - p1.translation) < 1.5


def test_enclosed_is_the_holes_of_the_mask():
    from scipy.ndimage import binary_fill_holes

    from binpick.pipeline.part_fit import enclosed

    rng = np.random.default_rng(0)
    for _ in range(30):
        m = np.zeros((60, 80), dtype=bool)
        y, x = rng.integers(0, 50, 2)
        m[y : y + rng.integers(1, 20), x : x + rng.integers(1, 40)] = True
        m[rng.random(m.shape) < 0.05] = False
        np.testing.assert_array_equal(enclosed(m), binary_fill_holes(m) & ~m)
    assert not enclosed(np.zeros((4, 4), dtype=bool)).any()

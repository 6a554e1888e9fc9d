"""Simulated scenes: a settled pile, rendered for photometric and PRISM stereo, with calibration sets
and ground truth (the scene bundle of docs/architecture.md)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from binpick.geometry.camera import Camera
from binpick.io.scene import Scene
from binpick.objects import PartModel
from binpick.sim import projector
from binpick.sim.mitsuba_scene import PlyCache, Surface, render, render_camera
from binpick.sim.pile import Pile, make_pile
from binpick.sim.rig import (
    RigSettings,
    light_directions,
    light_positions,
    photometric_camera,
    projector_pose,
    resolve_preset,
    sphere_centres,
    stereo_cameras,
    vignette,
)
from binpick.sim.sensor import expose
from binpick.sim.world import BIN_ALBEDO, WorldGeometry, bin_meshes

__all__ = ["INTERREFLECTION_THRESHOLD", "expand_mix", "make_scene", "render_pile"]

log = logging.getLogger(__name__)

INTERREFLECTION_THRESHOLD = 0.02  # relative brightness change that counts as mutual illumination
SMOOTH_PARTS = ("torus", "sphere")

Progress = Callable[[str], None]


def _smooth(model: PartModel) -> bool:
    return model.name in SMOOTH_PARTS


def _projector(s: RigSettings, seed: int) -> dict:
    """The projector of :func:`render_pile`'s stereo images: pose, bitmap and filter (``binpick.sim.projector``)."""
    eye, target, pfov = projector_pose(s)
    shape = projector.texture_shape(s.width, s.fov_deg, pfov, s.height / s.width)
    tex, filt = projector.pattern(
        s.projector, shape, random_cells=s.texture_size, fill=s.dot_fill, dot_px=s.dot_px,
        grain_px=s.speckle_grain_px, seed=seed,
    )
    return {"texture": tex, "filter": filt, "eye": eye, "target": target, "fov_deg": pfov}


def _defocus(s: RigSettings, proj: dict, points: np.ndarray) -> np.ndarray:
    """Defocus blur (image px) of the dots falling on ``points`` (world mm, NaN where none)."""
    axis = np.asarray(proj["target"], float) - proj["eye"]
    dist = (np.asarray(points, np.float64) - proj["eye"]) @ (axis / np.linalg.norm(axis))
    focal = 0.5 * s.width / np.tan(np.radians(s.fov_deg) / 2)
    return projector.defocus_px(dist, focus_mm=s.projector_focus_mm, aperture_mm=s.projector_aperture_mm,
                                focal_px=focal)


def _render_projected(
    cam: Camera, surfaces: Sequence[Surface], proj: dict, s: RigSettings, points: np.ndarray | float, **kw
) -> np.ndarray:
    """Render under ``proj``; a ``dots`` projector out of focus is rendered at each blur level and blended
    by the blur at each pixel's surface point (``points``: world mm per pixel, or one distance-free plate
    height's points broadcast)."""
    if s.projector != "dots" or s.projector_aperture_mm == 0:
        return render_camera(cam, surfaces, projector=proj, **kw)
    sigma = _defocus(s, proj, points)
    if np.ndim(sigma) == 0 or np.nanmax(sigma) - np.nanmin(sigma) < 1e-3:
        one = float(np.nanmean(sigma))
        return render_camera(cam, surfaces, projector={**proj, "texture": projector.blurred(proj["texture"], one)},
                              **kw)
    levels = projector.blur_levels(float(np.nanmax(sigma)))
    weights = projector.defocus_weights(sigma, levels)
    out = np.zeros((cam.height, cam.width), np.float32)
    for lev, w in zip(levels, weights, strict=True):
        tex = projector.blurred(proj["texture"], float(lev))
        out += w * render_camera(cam, surfaces, projector={**proj, "texture": tex}, **kw)
    return out


def render_pile(
    pile: Pile,
    settings: RigSettings | None = None,
    *,
    seed: int = 0,
    progress: Progress | None = None,
    calibration: bool = True,
    interreflection: bool = True,
    boards: bool = False,
) -> Scene:
    """Render a settled pile into a complete scene bundle.

    Renders the three photometric images (and once more direct-only, for the interreflection mask),
    the photometric calibration sphere, the stereo pair under the projector, and the stereo
    calibration plate at each height; ray-casts the ground truth.

    Parameters
    ----------
    pile : Pile
    settings : RigSettings, optional
    seed : int
        Seeds the path tracer, the sensor noise, the albedos and the projector texture.
    progress : callable, optional
        Called with a short label after each image.
    calibration : bool
        Also render the calibration sets (off when a bin is re-imaged after a pick: the rig and its
        calibration have not changed).
    interreflection : bool
        Also render the direct-only images behind the interreflection truth (off for evaluation runs
        that do not score it).
    boards : bool
        Also render the ChArUco board sets for camera and hand-eye calibration in the empty bin
        (:func:`binpick.sim.boards.add_board_sets`).

    Returns
    -------
    Scene
        Images (uint16 or uint8 DN), cameras, lights, projector, calibration description, true
        poses and ``truth`` arrays.
    """
    s = resolve_preset(settings or RigSettings(), seed)
    tick = progress or (lambda _label: None)
    rng = np.random.default_rng([seed, 1])
    noise_rng = np.random.default_rng([seed, 2]) if s.noise else None
    t0 = time.perf_counter()
    plys = PlyCache()
    try:
        albedos = s.albedo * (1 + s.albedo_jitter * rng.uniform(-1, 1, len(pile.parts)))
        surfaces, geo = [], []
        for m in bin_meshes(pile.bin):
            surfaces.append(Surface(plys.get(m, smooth=False), np.eye(4), BIN_ALBEDO, smooth=False))
            geo.append((m, 0, False))
        for k, part in enumerate(pile.parts):
            model = pile.models[part.model]
            sm = _smooth(model)
            surfaces.append(
                Surface(
                    plys.get(model.mesh, smooth=sm),
                    part.pose.matrix(),
                    float(albedos[k]),
                    s.material == "glossy",
                    s.roughness,
                    sm,
                )
            )
            wm = model.mesh.copy()
            wm.apply_transform(part.pose.matrix())
            geo.append((wm, k + 1, sm))
        world = WorldGeometry(geo)

        cam_p = photometric_camera(s)
        left, right = stereo_cameras(s)
        lights_w = light_directions(s)
        scene = Scene(cameras={"photometric": cam_p, "stereo/left": left, "stereo/right": right})

        def dig(img: np.ndarray, white: float, response_gamma: float = 1.0) -> np.ndarray:
            return expose(img, white=white, bits=s.bits, full_well=s.full_well, read_noise=s.read_noise, rng=noise_rng,
                          response_gamma=response_gamma)

        photo = _PhotometricLights(s)

        # photometric set, and its truth
        tv = world.camera_view(cam_p)
        pts = tv["points"].reshape(-1, 3).astype(np.float64)
        nw = tv.pop("_world_normals").reshape(-1, 3)
        hit = np.isfinite(pts).all(1)
        shadows, inter, frac = [], [], []
        for k in range(len(lights_w)):
            full = photo.render(k, cam_p, surfaces, spp=s.spp, max_depth=s.max_depth, seed=seed * 101 + k)
            tick(f"photometric/{k}")
            # same seed and spp: the camera rays and the direct-light samples are then the very ones of
            # the full render, so the difference is the interreflected light alone
            if interreflection:
                direct = photo.render(k, cam_p, surfaces, spp=s.spp, max_depth=2, seed=seed * 101 + k)
                tick(f"photometric/{k} direct")
            scene.add_image(f"photometric/{k}", dig(full * photo.vignette, 1.0, s.response_gamma), "photometric")
            sh = np.zeros(len(pts), dtype=bool)
            towards = photo.towards(k, pts)
            lit = hit & ((nw * towards).sum(1) > 0)
            sh[hit] = True
            sh[lit] = world.occluded(pts[lit], towards[lit], normals=nw[lit])
            shadows.append(sh.reshape(cam_p.height, cam_p.width))
            if interreflection:
                ind = _indirect(full, direct)
                inter.append(ind > INTERREFLECTION_THRESHOLD * np.maximum(direct, 1e-3))
                frac.append((ind / np.maximum(full, 1e-3)).astype(np.float16))
        truth = {f"photometric/{k}": v for k, v in tv.items()}
        truth["photometric/shadow"] = np.stack(shadows)
        if interreflection:
            truth["photometric/interreflection"] = np.stack(inter)
            truth["photometric/indirect_fraction"] = np.stack(frac)
        scene.lights = [
            {"direction": (cam_p.pose.rotation @ L).tolist(), "direction_world": L.tolist(), "irradiance": float(np.pi)}
            for L in lights_w
        ]
        if s.lights == "near":
            for light, pos, power in zip(scene.lights, light_positions(s), s.light_powers, strict=True):
                light.update(kind="near", position=cam_p.world_to_camera(pos[None])[0].tolist(),
                             position_world=pos.tolist(), power=float(power))

        if calibration:
            # photometric calibration: spheres of the parts' material in the empty bin
            rc = s.calibration_sphere_radius
            from binpick.objects import sphere as sphere_model

            sph = sphere_model(rc)
            centres = sphere_centres(s)
            cal_surf = [x for x in surfaces[: len(bin_meshes(pile.bin))]]
            cal_geo_parts = [(m, 0, False) for m in bin_meshes(pile.bin)]
            sphere_albedo = s.albedo * s.sphere_albedo_ratio
            for j, c in enumerate(centres):
                to_w = np.eye(4)
                to_w[:3, 3] = c
                cal_surf.append(
                    Surface(plys.get(sph.mesh, smooth=True), to_w, sphere_albedo, s.material == "glossy", s.roughness)
                )
                cal_geo_parts.append((_placed(sph.mesh, to_w), j + 1, True))
            for k in range(len(lights_w)):
                img = photo.render(k, cam_p, cal_surf, spp=s.spp, max_depth=s.max_depth, seed=seed * 103 + k)
                img = img * photo.vignette * s.calibration_exposure
                scene.add_image(f"calibration/photometric/{k}", dig(img, 1.0, s.response_gamma), "photometric")
                tick(f"calibration/photometric/{k}")
            cv = WorldGeometry(cal_geo_parts).camera_view(cam_p)
            truth["calibration/photometric/normals"] = cv["normals"]
            truth["calibration/photometric/mask"] = cv["instances"] >= 1
            scene.calibration["photometric"] = {
                "object": "sphere",
                "center": centres[0].tolist(),
                "centers": centres.tolist(),
                "radius": rc,
                "albedo": sphere_albedo,
                "material": s.material,
                "response": {"gamma": s.response_gamma, "white_level": int(0.9 * (2**s.bits - 1))},
            }

        # stereo pair under the projector
        proj = _projector(s, seed)
        eye, target, pfov = proj["eye"], proj["target"], proj["fov_deg"]
        white_s = 1.0  # the projector's irradiance is 1 at 1 m on its axis, like the lights' π / π
        lv = world.camera_view(left)
        for name, cam in (("left", left), ("right", right)):
            seen = lv["points"] if name == "left" else world.camera_view(right)["points"]
            img = _render_projected(cam, surfaces, proj, s, seen, spp=s.spp, max_depth=s.max_depth, seed=seed * 107)
            scene.add_image(f"stereo/{name}", dig(img, white_s), f"stereo/{name}")
            tick(f"stereo/{name}")
        lv.pop("_world_normals")
        for key, v in lv.items():
            truth[f"stereo/left/{key}"] = v
        truth.update(_true_disparity(world, left, right, lv["points"]))
        scene.projector = {
            "eye": eye.tolist(),
            "target": target.tolist(),
            "fov_deg": pfov,
            "texture_size": list(s.texture_size),
            "texture_seed": [int(seed), 7],
        }
        scene.projector |= _projector_record(s, seed, proj)

        if calibration:
            # stereo calibration: a flat plate at known heights, alone under the projector; in flood light a
            # plain plate shows nothing to match, so it is imaged under the random texture, as a cell would
            # calibrate with a plate printed with one
            plate = _plate_mesh()
            plate_proj = proj if s.projector != "none" else _projector(replace(s, projector="random"), seed)
            heights = [float(h) for h in s.plate_heights]
            for k, hgt in enumerate(heights):
                to_w = np.eye(4)
                to_w[2, 3] = hgt
                ps = [Surface(plys.get(plate, smooth=False), to_w, s.albedo, False, s.roughness, False)]
                for name, cam in (("left", left), ("right", right)):
                    img = _render_projected(
                        cam, ps, plate_proj, s, np.array([0.0, 0.0, hgt]), spp=max(8, s.spp // 4), max_depth=2,
                        seed=seed * 109 + k,
                    )
                    scene.add_image(f"calibration/stereo/{k}/{name}", dig(img, white_s), f"stereo/{name}")
                    tick(f"calibration/stereo/{k}/{name}")
            scene.calibration["stereo"] = {"object": "plate", "heights": heights}

        if boards:
            from binpick.sim.boards import add_board_sets

            bin_surfaces = surfaces[: len(bin_meshes(pile.bin))]
            truth.update(add_board_sets(scene, s, background=bin_surfaces, seed=seed, progress=tick))
    finally:
        plys.close()

    scene.truth = truth
    scene.parts = [
        {"id": k + 1, "model": pile.models[p.model].spec(), "pose": p.pose.to_dict(), "albedo": float(albedos[k])}
        for k, p in enumerate(pile.parts)
    ]
    scene.meta = {
        "generator": "binpick.sim",
        "seed": int(seed),
        "pile_seed": int(pile.seed),
        "bin": pile.bin.to_dict(),
        "settle": pile.settle.to_dict(),
        "rig": s.to_dict(),
        "bit_depth": s.bits,
        "white_level": int(0.9 * (2**s.bits - 1)),
        "render_seconds": round(time.perf_counter() - t0, 2),
    }
    return scene


class _PhotometricLights:
    """The rig's three photometric lights, distant or near, and the photometric camera's vignetting."""

    def __init__(self, s: RigSettings) -> None:
        self.near = s.lights == "near"
        self.directions = light_directions(s)
        self.positions = light_positions(s)
        self.powers = np.asarray(s.light_powers, dtype=np.float64)
        self.vignette = vignette(s).astype(np.float32) if s.vignetting > 0 else np.float32(1.0)

    def render(self, k: int, cam: Camera, surfaces: Sequence[Surface], **kw) -> np.ndarray:
        """Light ``k`` alone; irradiance π times its power at the bin's centre, facing the light."""
        if self.near:
            d2 = float(self.positions[k] @ self.positions[k])
            return render(cam, surfaces, lamps=[(self.positions[k], np.pi * d2 * self.powers[k])], **kw)
        return render(cam, surfaces, lights=self.directions[k][None], **kw) * np.float32(self.powers[k])

    def towards(self, k: int, points: np.ndarray) -> np.ndarray:
        """``(N, 3)`` unit world vectors from ``points`` towards light ``k`` (NaN points give NaN)."""
        if not self.near:
            return np.broadcast_to(self.directions[k], points.shape)
        d = self.positions[k] - points
        with np.errstate(invalid="ignore"):
            return d / np.linalg.norm(d, axis=1, keepdims=True)


def _projector_record(s: RigSettings, seed: int, proj: dict) -> dict:
    """What a bundle records of the projector beyond its pose: the pattern and its parameters."""
    rec: dict = {"pattern": s.projector, "calibration_pattern": "random" if s.projector == "none" else s.projector}
    if s.projector == "dots":
        rec |= {"dot_fill": s.dot_fill, "dot_px": s.dot_px, "focus_mm": s.projector_focus_mm,
                "aperture_mm": s.projector_aperture_mm, "pattern_seed": [int(seed), 8]}
    elif s.projector == "speckle":
        rec |= {"grain_px": s.speckle_grain_px, "pattern_seed": [int(seed), 9]}
    if s.projector in ("dots", "speckle"):
        rec["bitmap_size"] = [int(proj["texture"].shape[1]), int(proj["texture"].shape[0])]
    return rec


def _indirect(full: np.ndarray, direct: np.ndarray) -> np.ndarray:
    """Interreflected radiance, smoothed over 3 × 3 pixels: mutual illumination varies slowly, while
    the path tracer's noise in it does not."""
    from scipy.ndimage import uniform_filter

    return uniform_filter(np.clip(full - direct, 0, None), 3)


def _placed(mesh, to_world: np.ndarray):
    m = mesh.copy()
    m.apply_transform(to_world)
    return m


def _plate_mesh():
    import trimesh

    m = trimesh.creation.box(extents=(1400.0, 1100.0, 10.0))
    m.apply_translation((0, 0, -5.0))
    return m


def _true_disparity(world: WorldGeometry, left: Camera, right: Camera, points: np.ndarray) -> dict[str, np.ndarray]:
    """Where each left pixel's surface point lands in the right image, and whether the right camera sees it."""
    p = points.reshape(-1, 3).astype(np.float64)
    ok = np.isfinite(p).all(1)
    uv_r = np.full((len(p), 2), np.nan)
    uv_r[ok] = right.project(p[ok])
    uv_l = left.pixel_grid().reshape(-1, 2)
    visible = np.zeros(len(p), dtype=bool)
    if ok.any():
        c = right.center
        d = p[ok] - c
        dist = np.linalg.norm(d, axis=1)
        h = world.cast(np.broadcast_to(c, d.shape).copy(), d / dist[:, None])
        visible[ok] = np.abs(h.distance - dist) < 0.5
    inside = (
        (uv_r[:, 0] >= -0.5)
        & (uv_r[:, 0] <= right.width - 0.5)
        & (uv_r[:, 1] >= -0.5)
        & (uv_r[:, 1] <= right.height - 0.5)
    )
    shape = (left.height, left.width)
    return {
        "stereo/disparity": (uv_l[:, 0] - uv_r[:, 0]).reshape(shape).astype(np.float32),
        "stereo/vertical": (uv_r[:, 1] - uv_l[:, 1]).reshape(shape).astype(np.float32),
        "stereo/visible_right": (visible & inside).reshape(shape),
    }


def expand_mix(model: str | PartModel | Sequence[str | PartModel]) -> str | PartModel | list[str | PartModel]:
    """A mix as the list the pile draws from in turn: ``'bracket,nut:2'`` is ``['bracket', 'nut', 'nut']``
    (names joined by commas, ``name:N`` counted N times); a single model as it is."""
    if isinstance(model, PartModel):
        return model
    names = [m.strip() for m in model.split(",") if m.strip()] if isinstance(model, str) else list(model)
    out: list[str | PartModel] = []
    for m in names:
        base, _, count = m.rpartition(":") if isinstance(m, str) else ("", "", "")
        out += [base] * int(count) if count.isdigit() and int(count) > 0 else [m]
    return out[0] if isinstance(model, str) and len(out) == 1 else out


def make_scene(
    seed: int = 0,
    n_objects: int = 10,
    model: str | PartModel | Sequence[str | PartModel] = "torus",
    *,
    settings: RigSettings | None = None,
    progress: Progress | None = None,
    calibration: bool = True,
    interreflection: bool = True,
    boards: bool = False,
    units: str = "mm",
    **rig: object,
) -> Scene:
    """A pile of ``n_objects`` parts, settled in MuJoCo and rendered with Mitsuba 3, with ground truth.

    Parameters
    ----------
    seed : int
        Seeds the pile and the rendering: the same seed gives the same bytes.
    n_objects : int
    model : str, PartModel or sequence
        ``'torus'`` (default, the paper's doughnut), ``'cylinder'``, ``'box'``, a catalogue part
        (``'bracket'``), a mesh path, or a mix (a sequence, or names joined by commas); ``'nut:2'`` in
        a mix draws that part twice as often as a part without a count.
    settings : RigSettings, optional
    progress : callable, optional
    calibration, interreflection, boards : bool
        As in :func:`render_pile`.
    units : {'mm', 'cm', 'm', 'inch'}
        Length unit of the part files named in ``model``.
    **rig
        Overrides of :class:`RigSettings` fields (``width=160, height=120, spp=8``).

    Returns
    -------
    Scene
    """
    s = settings or RigSettings()
    if rig:
        d = s.to_dict()
        unknown = sorted(set(rig) - set(d))
        if unknown:
            from binpick.errors import InputError

            msg = f"unknown rig settings {unknown}; see binpick.sim.RigSettings"
            raise InputError(msg)
        d.update(rig)
        s = RigSettings.from_dict(d)
    model = expand_mix(model)
    if units != "mm":  # part files in another unit: load them here, scaled to mm
        from binpick.objects import get as get_model

        names = [model] if isinstance(model, (str, PartModel)) else list(model)
        model = [get_model(m, units=units) for m in names]
    pile = make_pile(n_objects, model, seed=seed)
    return render_pile(
        pile, s, seed=seed, progress=progress, calibration=calibration, interreflection=interreflection, boards=boards
    )

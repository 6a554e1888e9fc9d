"""Calibration boards in the simulated cell: a printed ChArUco plate rendered in Mitsuba 3 in the poses
a person (or the robot's flange) holds it, for camera, stereo, world-pose and hand-eye calibration.

Image roles a board set adds to a scene (DESIGN.md's bundle):

- ``calibration/board/photometric/<k>``: the board held in view of the photometric camera;
- ``calibration/board/stereo/<k>/left`` and ``.../right``: held where both stereo cameras see it, and
  ``.../photometric``: the same pose seen by the photometric camera (``BoardSettings.joint_views``);
- ``calibration/board/floor/<camera>/<k>``: lying on the bin floor at a recorded world pose, a few frames
  per camera (their corners are averaged: each frame's noise is its own);
- ``calibration/hand_eye/<k>``: held by the robot's flange, seen by the photometric camera, with the
  flange pose the controller reports (with its noise) in ``scene.calibration['hand_eye']``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from binpick.calib.board import ChArUcoBoard
from binpick.errors import SimulationError
from binpick.geometry.camera import Camera
from binpick.geometry.poses import pose_matrix
from binpick.io.scene import Scene
from binpick.sim.mitsuba_scene import PlyCache, Surface, render_camera
from binpick.sim.mjcf import Bin
from binpick.sim.rig import RigSettings, photometric_camera, stereo_cameras
from binpick.sim.sensor import expose
from binpick.sim.world import BIN_ALBEDO, bin_meshes

__all__ = [
    "BoardSettings",
    "add_board_sets",
    "board_sets_scene",
    "board_surface",
    "floor_board_pose",
    "held_board_poses",
    "reported_flange_poses",
]

BOARD_WHITE, BOARD_BLACK = 0.8, 0.04  # albedos of the print's paper and ink
BOARD_WHITE_LEVEL = 1.0  # radiance at 90 % of the sensor's range: the print's white, lit face on, stays below it
# the cell's ceiling light while calibrating: straight down, so the bin's walls shade none of its floor
CEILING_LIGHT = np.array([[0.0, 0.0, 1.0]])
CAMERAS = ("photometric", "stereo/left", "stereo/right")  # each images the floor board


@dataclass(frozen=True)
class BoardSettings:
    """What the simulated calibration sets hold.

    Attributes
    ----------
    board : ChArUcoBoard
    camera_views, stereo_views, hand_eye_views : int
        Board poses for the photometric camera, for the stereo pair, and on the robot's flange.
    joint_views : bool
        The stereo pair's board poses are also in the photometric camera's view, and it images them
        (``calibration/board/stereo/<k>/photometric``): its pose relative to the pair is then
        calibrated, and the three cameras' world poses are fitted to the floor board together. Alone,
        one view of the floor board 1 m away fixes the photometric camera's tilt and shift poorly.
    distance_mm : (float, float)
        Range of the board centre's distance from the camera it faces, mm.
    tilt_deg : (float, float)
        Range of the board's tilt away from facing the camera.
    min_visible : float
        Fraction of the board's corners that must fall inside every camera's image.
    spp : int
        Path-tracing samples per pixel (the board is lit directly; this sets the anti-aliasing).
    sampler : str
        Mitsuba's pixel sampler. A stratified one integrates each pixel over its area as a sensor does;
        independent samples leave each edge pixel a Monte Carlo error of several per cent of the
        print's contrast at 16 spp, which moves the corners by about 0.1 px, several times a real
        sensor's photon noise.
    floor_frames : int
        Frames of the board on the floor, per camera.
    texels_per_mm : float
        Resolution of the print's texture.
    floor_z_mm : float
        Height of the printed face when the board lies on the bin floor (the plate's thickness).
    base_xyz_mm, base_rpy_deg : tuple of float
        The robot base's true pose in the world: its origin, and roll, pitch, yaw (fixed x, y, z axes).
    flange_from_board : (4, 4) tuple or None
        The board's true pose on the flange; None mounts it 80 mm out along the flange's z, turned 15°.
    flange_noise_mm, flange_noise_deg : float
        Standard deviation of the error of the flange poses the controller reports, per axis.
    """

    board: ChArUcoBoard = field(default_factory=ChArUcoBoard)
    camera_views: int = 20
    stereo_views: int = 20
    hand_eye_views: int = 15
    joint_views: bool = True
    distance_mm: tuple[float, float] = (600.0, 820.0)
    tilt_deg: tuple[float, float] = (10.0, 40.0)
    min_visible: float = 0.5
    spp: int = 16
    sampler: str = "multijitter"
    floor_frames: int = 4
    texels_per_mm: float = 4.0
    floor_z_mm: float = 0.2
    base_xyz_mm: tuple[float, float, float] = (-650.0, 120.0, -250.0)
    base_rpy_deg: tuple[float, float, float] = (0.3, -0.2, 80.0)
    flange_from_board: tuple | None = None
    flange_noise_mm: float = 0.1
    flange_noise_deg: float = 0.01

    def n_images(self) -> int:
        """Images :func:`add_board_sets` renders with these settings."""
        stereo = (3 if self.joint_views else 2) * self.stereo_views
        return self.camera_views + stereo + len(CAMERAS) * self.floor_frames + self.hand_eye_views

    def world_from_base(self) -> NDArray[np.float64]:
        """The robot base's true pose in the world (4 × 4, mm)."""
        return pose_matrix(Rotation.from_euler("xyz", self.base_rpy_deg, degrees=True).as_matrix(), self.base_xyz_mm)

    def flange_from_board_matrix(self) -> NDArray[np.float64]:
        """The board's true pose on the flange (4 × 4, mm)."""
        if self.flange_from_board is not None:
            return np.asarray(self.flange_from_board, dtype=np.float64)
        w, h = self.board.size_mm
        r = Rotation.from_euler("xz", [180.0, 15.0], degrees=True).as_matrix()
        return pose_matrix(r, np.array([0.0, 0.0, 80.0]) - r @ np.array([w / 2, h / 2, 0.0]))


def floor_board_pose(board: ChArUcoBoard, z_mm: float = 0.0) -> NDArray[np.float64]:
    """Board-to-world pose of the board lying face up on the floor, centred, its x along world x."""
    w, h = board.size_mm
    r = np.diag([1.0, -1.0, -1.0])  # board y down the print is world -y; board z into the plate is world -z
    return pose_matrix(r, np.array([0.0, 0.0, z_mm]) - r @ np.array([w / 2, h / 2, 0.0]))


def _visible_fraction(cam: Camera, corners_world: NDArray[np.float64], margin: float = 4.0) -> float:
    uv = cam.project(corners_world)
    inside = (
        np.isfinite(uv).all(1)
        & (uv[:, 0] >= margin)
        & (uv[:, 0] <= cam.width - 1 - margin)
        & (uv[:, 1] >= margin)
        & (uv[:, 1] <= cam.height - 1 - margin)
    )
    return float(inside.mean())


def held_board_poses(
    cameras: Sequence[Camera],
    settings: BoardSettings,
    n: int,
    rng: np.random.Generator,
    *,
    above_mm: float = 160.0,
) -> list[NDArray[np.float64]]:
    """``n`` board-to-world poses of a board held in view of every camera in ``cameras``.

    Each faces the first camera, its centre at a distance drawn from ``settings.distance_mm`` on a
    ray through the image's central 70 %, tilted by an angle from ``settings.tilt_deg`` about a random
    axis in its plane and turned in its plane by up to ±45°; kept when ``settings.min_visible`` of its
    corners fall in every image, it leans less than 70° from every camera's line of sight, and the
    whole board is ``above_mm`` over the floor (clear of the bin's walls).

    Raises
    ------
    SimulationError
        When 200 tries per pose find too few such poses (the cameras do not overlap enough).
    """
    ref = cameras[0]
    b = settings.board
    w, h = b.size_mm
    corners = b.corners()
    outline = np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], dtype=np.float64)
    out: list[NDArray[np.float64]] = []
    for _ in range(200 * n):
        if len(out) == n:
            break
        uv = rng.uniform([0.15 * ref.width, 0.15 * ref.height], [0.85 * ref.width, 0.85 * ref.height])
        d = rng.uniform(*settings.distance_mm)
        ray = ref.pixel_rays(uv)
        centre_cam = ray / np.linalg.norm(ray) * d
        axis = rng.normal(size=2)
        axis = np.array([*axis / np.linalg.norm(axis), 0.0])
        tilt = np.radians(rng.uniform(*settings.tilt_deg))
        yaw = np.radians(rng.uniform(-45, 45))
        r_cam = Rotation.from_rotvec(axis * tilt).as_matrix() @ Rotation.from_rotvec([0, 0, yaw]).as_matrix()
        cam_from_board = pose_matrix(r_cam, centre_cam - r_cam @ np.array([w / 2, h / 2, 0.0]))
        world_from_board = ref.pose.inverse().matrix() @ cam_from_board
        cw = corners @ world_from_board[:3, :3].T + world_from_board[:3, 3]
        ow = outline @ world_from_board[:3, :3].T + world_from_board[:3, 3]
        if ow[:, 2].min() < above_mm:
            continue
        normal = world_from_board[:3, 2]
        centre = world_from_board[:3, :3] @ [w / 2, h / 2, 0] + world_from_board[:3, 3]
        ok = True
        for cam in cameras:
            sight = centre - cam.center
            lean = np.degrees(np.arccos(abs(normal @ sight) / np.linalg.norm(sight)))
            if lean > 70 or _visible_fraction(cam, cw) < settings.min_visible:
                ok = False
                break
        if ok:
            out.append(world_from_board)
    if len(out) < n:
        msg = f"found {len(out)} of {n} board poses that every camera sees; widen distance_mm or lower min_visible"
        raise SimulationError(msg)
    return out


def reported_flange_poses(
    world_from_board: Sequence[NDArray[np.float64]], settings: BoardSettings, rng: np.random.Generator
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """The true flange poses in the robot base frame that hold the board at ``world_from_board``, and
    the ones the controller reports (each off by Gaussian noise of ``settings.flange_noise_mm`` per
    axis and a rotation of ``settings.flange_noise_deg`` per axis)."""
    base_from_world = np.linalg.inv(settings.world_from_base())
    board_from_flange = np.linalg.inv(settings.flange_from_board_matrix())
    true, reported = [], []
    for wb in world_from_board:
        t = base_from_world @ wb @ board_from_flange
        noise = pose_matrix(
            Rotation.from_rotvec(np.radians(rng.normal(0.0, settings.flange_noise_deg, 3))).as_matrix(),
            rng.normal(0.0, settings.flange_noise_mm, 3),
        )
        true.append(t)
        reported.append(noise @ t)
    return true, reported


def board_surface(board: ChArUcoBoard, world_from_board: NDArray[np.float64], texels_per_mm: float = 4.0) -> Surface:
    """The printed board as a textured Mitsuba rectangle at ``world_from_board``."""
    w, h = board.size_mm
    tex = BOARD_BLACK + (BOARD_WHITE - BOARD_BLACK) * (board.image(texels_per_mm).astype(np.float32) / 255.0)
    square = np.eye(4)  # Mitsuba's rectangle [-1, 1]^2 onto the print [0, w] x [0, h]
    square[0, 0], square[1, 1], square[0, 3], square[1, 3] = w / 2, h / 2, w / 2, h / 2
    return Surface(None, np.asarray(world_from_board) @ square, BOARD_WHITE, smooth=False, texture=tex)


def add_board_sets(
    scene: Scene,
    rig: RigSettings,
    settings: BoardSettings | None = None,
    *,
    background: Sequence[Surface] = (),
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Render the board sets (module docstring) into ``scene`` through its cameras.

    Parameters
    ----------
    scene : Scene
        Holds the cameras ``'photometric'``, ``'stereo/left'``, ``'stereo/right'``.
    rig : RigSettings
        The sensor. The board is lit by :data:`CEILING_LIGHT`, not the photometric lights (which are
        off while calibrating: each would add wall shadows across the floor board).
    settings : BoardSettings, optional
    background : sequence of Surface
        What else is in the cell (the empty bin).
    seed : int
        Seeds the poses, the path tracer, the sensor noise and the flange-pose noise.
    progress : callable, optional
        Called with each image's role.

    Returns
    -------
    dict of str to ndarray
        The truth for ``truth.npz``: ``'calibration/world_from_base'`` and
        ``'calibration/flange_from_board'`` (4 × 4), ``'calibration/base_from_flange'`` (V, 4, 4) as
        the robot truly stood, and ``'calibration/world_from_board'`` (V, 4, 4) of the hand-eye views.
    """
    s = settings or BoardSettings()
    tick = progress or (lambda _label: None)
    rng = np.random.default_rng([seed, 33])
    noise_rng = np.random.default_rng([seed, 34]) if rig.noise else None
    lights = CEILING_LIGHT
    cam_p, left, right = (scene.cameras[k] for k in ("photometric", "stereo/left", "stereo/right"))
    count = [0]

    def shoot(role: str, camera: str, world_from_board: NDArray[np.float64]) -> None:
        surf = [*background, board_surface(s.board, world_from_board, s.texels_per_mm)]
        img = render_camera(
            scene.cameras[camera],
            surf,
            lights=lights,
            spp=s.spp,
            max_depth=2,
            seed=seed * 113 + count[0],
            sampler=s.sampler,
        )
        count[0] += 1
        dn = expose(
            img,
            white=BOARD_WHITE_LEVEL,
            bits=rig.bits,
            full_well=rig.full_well,
            read_noise=rig.read_noise,
            rng=noise_rng,
        )
        scene.add_image(role, dn, camera)
        tick(role)

    for k, wb in enumerate(held_board_poses([cam_p], s, s.camera_views, rng)):
        shoot(f"calibration/board/photometric/{k}", "photometric", wb)
    pair_seen_by = [left, right, cam_p] if s.joint_views else [left, right]
    for k, wb in enumerate(held_board_poses(pair_seen_by, s, s.stereo_views, rng)):
        shoot(f"calibration/board/stereo/{k}/left", "stereo/left", wb)
        shoot(f"calibration/board/stereo/{k}/right", "stereo/right", wb)
        if s.joint_views:
            shoot(f"calibration/board/stereo/{k}/photometric", "photometric", wb)
    floor = floor_board_pose(s.board, s.floor_z_mm)
    for name in CAMERAS:
        for k in range(s.floor_frames):
            shoot(f"calibration/board/floor/{name}/{k}", name, floor)
    # the hand-eye views show the whole board: one pose per view, from its corners alone
    held = held_board_poses([cam_p], replace(s, min_visible=max(s.min_visible, 0.95)), s.hand_eye_views, rng)
    true, reported = reported_flange_poses(held, s, rng)
    for k, wb in enumerate(held):
        shoot(f"calibration/hand_eye/{k}", "photometric", wb)
    scene.calibration["cameras"] = {
        "board": s.board.to_dict(),
        "views": {"photometric": s.camera_views, "stereo": s.stereo_views, "joint": s.joint_views},
        "floor": {
            "board_to_world": floor.tolist(),
            "cameras": list(CAMERAS),
            "frames": s.floor_frames,
        },
    }
    scene.calibration["hand_eye"] = {
        "board": s.board.to_dict(),
        "camera": "photometric",
        "mount": "eye-to-hand",
        "base_from_flange": [m.tolist() for m in reported],
        "reported_noise": {"position_mm": s.flange_noise_mm, "rotation_deg": s.flange_noise_deg},
    }
    return {
        "calibration/world_from_base": s.world_from_base(),
        "calibration/flange_from_board": s.flange_from_board_matrix(),
        "calibration/base_from_flange": np.stack(true),
        "calibration/world_from_board": np.stack(held),
    }


def board_sets_scene(
    rig: RigSettings, settings: BoardSettings | None = None, *, seed: int = 0, in_bin: bool = True
) -> Scene:
    """The board sets alone, without a pile: a scene holding the rig's three cameras, the images of
    :func:`add_board_sets` and their truth, for calibrating a simulated cell without rendering a pile.

    Parameters
    ----------
    rig : RigSettings
        As the pile's rendering resolves it (``binpick.sim.rig.resolve_preset``).
    settings : BoardSettings, optional
    seed : int
        As :func:`add_board_sets`: ``make_scene(seed, ..., boards=True)`` renders the same board sets.
    in_bin : bool
        Image the boards in the empty default bin, as ``make_scene`` renders them; False for nothing
        around them.
    """
    left, right = stereo_cameras(rig)
    scene = Scene(cameras={"photometric": photometric_camera(rig), "stereo/left": left, "stereo/right": right})
    plys = PlyCache()
    try:
        walls = bin_meshes(Bin()) if in_bin else []
        background = [Surface(plys.get(m, smooth=False), np.eye(4), BIN_ALBEDO, smooth=False) for m in walls]
        scene.truth = add_board_sets(scene, rig, settings, background=background, seed=seed)
    finally:
        plys.close()
    return scene

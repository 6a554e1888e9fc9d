"""Executing a grasp in MuJoCo: approach, close, lift, hold (Ikeuchi et al. 1986, sec. 4.1, Fig. 16).

The paper's PUMA arm came down on the doughnut along the planned approach, closed its parallel jaws
and lifted it out of the pile. Here a parallel-jaw hand does the same in physics, among the pile's
parts, and reports whether the part came up, what the hand touched on the way, and where everything
ended.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.errors import BundleError, InputError, SimulationError
from binpick.geometry.transforms import RigidTransform, matrix_to_quat, quat_to_matrix
from binpick.grasp.gripper import Gripper
from binpick.grasp.plan import Grasp, GraspPlan
from binpick.io.scene import Scene
from binpick.objects import PartModel, from_spec
from binpick.sim.engine import load_mujoco
from binpick.sim.gripper_mjcf import HAND_BODIES, HandSpec, hand_xml
from binpick.sim.mjcf import MM, Bin
from binpick.sim.pile import Pile, PlacedPart, SettleReport, build_model_xml

__all__ = ["PHASES", "HandContact", "PickOutcome", "Snapshot", "execute", "pile_from_scene", "remove_part"]

log = logging.getLogger(__name__)

PHASES = ("settle", "approach", "close", "lift", "hold")
"""The phases of a pick, in order."""

_HAND_NAMES = {"hand": "palm", "finger_left": "finger_left", "finger_right": "finger_right"}
_UNIT_TOL = 1e-6


@dataclass(frozen=True)
class HandContact:
    """The first time, in one phase, that a part of the hand touched something.

    Attributes
    ----------
    time : float
        Simulated seconds since the start (the settle phase begins at 0).
    phase : {'settle', 'approach', 'close', 'lift', 'hold'}
    hand : {'palm', 'finger_left', 'finger_right'}
        ``finger_left`` is the finger on the ``-closing`` side.
    other : str
        ``'part 3'`` (1-based part id) or the bin's geom (``'bin_floor'``, ``'bin_wall_px'``, ...).
    part_id : int or None
        The part's id, None for the bin.
    target : bool
        Whether ``other`` is the part being picked.
    """

    time: float
    phase: str
    hand: str
    other: str
    part_id: int | None
    target: bool

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Snapshot:
    """The state at the end of a phase, enough to draw it.

    Attributes
    ----------
    phase : str
    time : float
        Simulated seconds.
    hand : RigidTransform
        Hand-to-world pose, mm: origin at the tool centre point between the fingertips, x along the
        closing direction, z back along the approach.
    gap : float
        Distance between the fingers' inner faces, mm.
    parts : dict of int to RigidTransform
        Object-to-world pose of every part by id, mm.
    """

    phase: str
    time: float
    hand: RigidTransform
    gap: float
    parts: dict[int, RigidTransform]


@dataclass(frozen=True)
class PickOutcome:
    """What happened when a grasp was executed. Truthy when the part was lifted.

    Attributes
    ----------
    lifted : bool
        The target ended the hold between both fingers, more than half the lift above its start
        height, and no other part came up with it.
    collided_before_close : bool
        The palm or a finger touched a part other than the target, or the bin, before closing began.
    contacts : tuple of HandContact
        Everything the hand touched, the first time in each phase.
    final_pose : RigidTransform
        The target's object-to-world pose at the end of the hold, mm.
    lift_height_mm : float
        How far the target's centre rose from where it lay after the settle, mm.
    others_lifted : tuple of int
        Ids of other parts that rose more than ``others_threshold`` mm.
    reason : str
        Why the pick failed; empty when ``lifted``.
    target_id : int
        The part that was picked (1-based).
    stopped_short_mm : float
        How far short of its planned depth the approach stopped on a contact, mm (0 if it got there).
    gap_mm : float
        Distance between the fingers' inner faces at the end of the hold, mm.
    part_poses : dict of int to RigidTransform
        Every part's pose at the end, by id, mm (the target included).
    snapshots : tuple of Snapshot
        The state at the end of each phase.
    frames : tuple of (str, (H, W, 3) uint8 ndarray) or None
        Rendered images at the end of each phase, when asked for and the renderer works.
    """

    lifted: bool
    collided_before_close: bool
    contacts: tuple[HandContact, ...]
    final_pose: RigidTransform
    lift_height_mm: float
    others_lifted: tuple[int, ...]
    reason: str
    target_id: int
    stopped_short_mm: float = 0.0
    gap_mm: float = 0.0
    part_poses: dict[int, RigidTransform] = field(default_factory=dict)
    snapshots: tuple[Snapshot, ...] = ()
    frames: tuple[tuple[str, NDArray[np.uint8]], ...] | None = None

    def __bool__(self) -> bool:
        return self.lifted

    def to_dict(self) -> dict:
        """JSON-serialisable summary (no snapshots or frames)."""
        return {
            "lifted": bool(self.lifted),
            "collided_before_close": bool(self.collided_before_close),
            "contacts": [c.to_dict() for c in self.contacts],
            "final_pose": self.final_pose.to_dict(),
            "lift_height_mm": float(self.lift_height_mm),
            "others_lifted": [int(i) for i in self.others_lifted],
            "reason": self.reason,
            "target_id": int(self.target_id),
            "stopped_short_mm": float(self.stopped_short_mm),
            "gap_mm": float(self.gap_mm),
        }


@dataclass(frozen=True)
class _Parts:
    bin: Bin
    models: tuple[PartModel, ...]
    which: tuple[int, ...]
    poses: tuple[RigidTransform, ...]
    ids: tuple[int, ...]


def _parts_of(scene_or_pile: Scene | Pile) -> _Parts:
    if isinstance(scene_or_pile, Pile):
        p = scene_or_pile
        return _Parts(
            p.bin, p.models, tuple(q.model for q in p.parts), tuple(q.pose for q in p.parts),
            tuple(range(1, len(p.parts) + 1)),
        )
    if not isinstance(scene_or_pile, Scene):
        msg = f"execute needs a Scene or a Pile, got {type(scene_or_pile).__name__}"
        raise InputError(msg)
    scene = scene_or_pile
    if "bin" not in scene.meta:
        msg = "the scene has no meta['bin'] (the bin's size); a simulated scene has it, or add Bin().to_dict()"
        raise BundleError(msg)
    if not scene.parts:
        msg = "the scene lists no parts (scene.parts is empty); execution needs the parts' poses"
        raise BundleError(msg)
    keys: dict[str, int] = {}
    models: list[PartModel] = []
    which, poses, ids = [], [], []
    for k, part in enumerate(scene.parts):
        try:
            spec, pose, pid = part["model"], RigidTransform.from_dict(part["pose"]), int(part["id"])
        except (KeyError, TypeError, ValueError) as e:
            msg = f"scene part {k} lacks a usable 'id', 'model' or 'pose' ({e}); each needs all three"
            raise BundleError(msg) from e
        key = json.dumps(spec, sort_keys=True)
        if key not in keys:
            keys[key] = len(models)
            models.append(from_spec(spec))
        which.append(keys[key])
        poses.append(pose)
        ids.append(pid)
    if len(set(ids)) != len(ids):
        msg = f"scene part ids repeat ({ids}); each part needs its own id"
        raise BundleError(msg)
    return _Parts(Bin.from_dict(scene.meta["bin"]), tuple(models), tuple(which), tuple(poses), tuple(ids))


def pile_from_scene(scene: Scene) -> Pile:
    """The pile of a simulated scene: its bin, part models and ground-truth poses.

    Parts are ordered as in ``scene.parts``; a pile numbers them 1, 2, ... in that order.

    Raises
    ------
    BundleError
        The scene has no bin, no parts, or a part without id, model or pose.
    """
    p = _parts_of(scene)
    settle = scene.meta.get("settle")
    rep = SettleReport(**settle) if isinstance(settle, dict) else SettleReport(True, 0.0, 0.0, 0.0, 0.0)
    parts = tuple(PlacedPart(mi, pose) for mi, pose in zip(p.which, p.poses, strict=True))
    return Pile(p.bin, p.models, parts, int(scene.meta.get("pile_seed", scene.meta.get("seed", 0))), rep)


def remove_part(scene_or_pile: Scene | Pile, part_id: int, *, outcome: PickOutcome | None = None) -> Pile:
    """The pile without one part: what is left after a pick (issue 9, bin clearing).

    Parameters
    ----------
    scene_or_pile : Scene or Pile
        A scene is first turned into its pile (:func:`pile_from_scene`).
    part_id : int
        Id of the part to take out: the scene's part ``id``, or ``k + 1`` for a pile's k-th part.
    outcome : PickOutcome, optional
        The pick that took it; the other parts are then placed where the pick left them.

    Returns
    -------
    Pile
        The remaining parts, in their old order and so renumbered 1, 2, ... Not settled again: the
        next :func:`execute` settles the pile before the hand moves, and ``settle`` is the old report.
        Render it again with :func:`binpick.sim.render_pile` for the next view of the bin.

    Raises
    ------
    InputError
        No part has that id.
    """
    parts = _parts_of(scene_or_pile)
    pile = scene_or_pile if isinstance(scene_or_pile, Pile) else pile_from_scene(scene_or_pile)
    if not isinstance(part_id, (int, np.integer)) or int(part_id) not in parts.ids:
        msg = f"part id {part_id!r} does not exist; the parts' ids are {list(parts.ids)}"
        raise InputError(msg)
    moved = outcome.part_poses if outcome is not None else {}
    kept = tuple(
        PlacedPart(p.model, moved.get(pid, p.pose))
        for pid, p in zip(parts.ids, pile.parts, strict=True)
        if pid != int(part_id)
    )
    return Pile(pile.bin, pile.models, kept, pile.seed, pile.settle)


def _unit(v: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        msg = f"grasp.{name} must be a finite (3,) vector, got {np.asarray(v).tolist()}"
        raise InputError(msg)
    n = float(np.linalg.norm(a))
    if abs(n - 1.0) > _UNIT_TOL:
        msg = f"grasp.{name} must be a unit vector, got length {n:.6g}; divide it by its norm"
        raise InputError(msg)
    return a


def _check_grasp(grasp: Grasp | GraspPlan | dict, gripper: Gripper | None) -> tuple[Grasp, Gripper]:
    if isinstance(grasp, dict):
        grasp = Grasp.from_dict(grasp)
    if isinstance(grasp, GraspPlan):
        if grasp.best is None:
            msg = f"the grasp plan holds no grasp ({grasp.reason or 'no reason given'}); there is nothing to execute"
            raise InputError(msg)
        gripper = gripper or grasp.gripper
        grasp = grasp.best
    if not isinstance(grasp, Grasp):
        msg = f"grasp must be a binpick.grasp.Grasp, a GraspPlan or Grasp.to_dict(), got {type(grasp).__name__}"
        raise InputError(msg)
    gripper = Gripper() if gripper is None else gripper
    if not isinstance(gripper, Gripper):
        msg = f"gripper must be a binpick.grasp.Gripper, got {type(gripper).__name__}"
        raise InputError(msg)
    pos = np.asarray(grasp.position, dtype=np.float64)
    if pos.shape != (3,) or not np.all(np.isfinite(pos)):
        msg = f"grasp.position must be a finite (3,) world point in mm, got {np.asarray(grasp.position).tolist()}"
        raise InputError(msg)
    a, c = _unit(grasp.approach, "approach"), _unit(grasp.closing, "closing")
    if abs(float(a @ c)) > _UNIT_TOL:
        msg = f"grasp.closing must be perpendicular to grasp.approach; their dot product is {float(a @ c):.3g}"
        raise InputError(msg)
    if not np.isfinite(grasp.opening) or grasp.opening <= 0:
        msg = f"grasp.opening must be a positive width in mm, got {grasp.opening}"
        raise InputError(msg)
    return grasp, gripper


def _nearest_part(parts: _Parts, point: NDArray[np.float64]) -> int:
    """Index of the part whose surface (mesh vertices) comes nearest ``point``."""
    d = [
        float(np.min(np.linalg.norm(pose.apply(parts.models[mi].mesh.vertices) - point, axis=1)))
        for mi, pose in zip(parts.which, parts.poses, strict=True)
    ]
    return int(np.argmin(d))


def _hand_rotation(grasp: Grasp) -> NDArray[np.float64]:
    """Hand-to-world rotation: columns x = closing, y = z × x, z = -approach."""
    z = -np.asarray(grasp.approach, dtype=np.float64)
    x = np.asarray(grasp.closing, dtype=np.float64) - (grasp.closing @ z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _smooth(s: float) -> float:
    """Minimum-jerk profile from 0 to 1 over ``s`` in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


class _Run:
    """The MuJoCo model and data of one pick, with the bookkeeping of contacts and phases."""

    def __init__(self, parts: _Parts, spec: HandSpec, start: NDArray[np.float64], rot: NDArray[np.float64],
                 target: int, timestep: float) -> None:
        mujoco = self.mj = load_mujoco()  # deferred: physics only when a pick is executed
        world, extra = hand_xml(spec, start, matrix_to_quat(rot))
        bodies = [
            (mi, pose.translation, matrix_to_quat(pose.rotation))
            for mi, pose in zip(parts.which, parts.poses, strict=True)
        ]
        xml = build_model_xml(parts.bin, parts.models, bodies, timestep=timestep, extra_world=world, extra=extra)
        try:
            self.m = mujoco.MjModel.from_xml_string(xml)
        except ValueError as e:
            msg = f"MuJoCo refused the pick model: {e}"
            raise SimulationError(msg) from e
        m = self.m
        self.d = mujoco.MjData(m)
        self.parts, self.target = parts, target
        self.time_step = timestep
        n = len(parts.ids)
        self.part_qpos = np.array([m.joint(f"part{k}_free").qposadr[0] for k in range(n)])
        self.slides = [m.joint(f"{f}_slide").qposadr[0] for f in ("finger_left", "finger_right")]
        self.hand_body = m.body("hand").id
        self.mocap = m.body_mocapid[m.body("hand_mocap").id]
        # per geom: which hand piece (-1: none) and which part index (-1: none)
        self.hand_of = np.full(m.ngeom, -1)
        self.part_of = np.full(m.ngeom, -1)
        hand_ids = [m.body(b).id for b in HAND_BODIES]
        self.hand_names = [_HAND_NAMES[b] for b in HAND_BODIES]
        part_body = {m.body(f"part{k}").id: k for k in range(n)}
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            if b in hand_ids:
                self.hand_of[g] = hand_ids.index(b)
            self.part_of[g] = part_body.get(b, -1)
        self.contacts: list[HandContact] = []
        self._seen: set[tuple[str, str, str]] = set()
        self.snapshots: list[Snapshot] = []
        self.frames: list[tuple[str, NDArray[np.uint8]]] = []
        self.renderer = None
        self.camera = None

    # state ------------------------------------------------------------------------------------------
    def part_poses(self) -> dict[int, RigidTransform]:
        q = self.d.qpos
        return {
            pid: RigidTransform(quat_to_matrix(q[a + 3 : a + 7]), q[a : a + 3] / MM)
            for pid, a in zip(self.parts.ids, self.part_qpos, strict=True)
        }

    def heights(self) -> NDArray[np.float64]:
        """(N,) world z of every part's centre, mm."""
        return self.d.qpos[self.part_qpos + 2] / MM

    def gap(self) -> float:
        return float(self.d.qpos[self.slides[0]] + self.d.qpos[self.slides[1]]) / MM

    def hand_pose(self) -> RigidTransform:
        b = self.hand_body
        return RigidTransform(self.d.xmat[b].reshape(3, 3).copy(), self.d.xpos[b] / MM)

    def label(self, g: int) -> tuple[str, int | None, bool]:
        k = int(self.part_of[g])
        if k >= 0:
            pid = self.parts.ids[k]
            return f"part {pid}", pid, k == self.target
        return self.m.geom(g).name or f"geom {g}", None, False

    # stepping ---------------------------------------------------------------------------------------
    def scan(self, phase: str) -> tuple[bool, bool]:
        """Record the hand's contacts; return (any hand contact, any with a non-target or the bin)."""
        n = self.d.ncon
        if n == 0:
            return False, False
        geoms = self.d.contact.geom[:n]
        h = self.hand_of[geoms]
        rows = np.flatnonzero((h[:, 0] >= 0) ^ (h[:, 1] >= 0))
        bad = False
        for r in rows:
            side = 0 if h[r, 0] >= 0 else 1
            hand = self.hand_names[h[r, side]]
            other, pid, is_target = self.label(int(geoms[r, 1 - side]))
            bad |= not is_target
            key = (phase, hand, other)
            if key not in self._seen:
                self._seen.add(key)
                self.contacts.append(HandContact(round(float(self.d.time), 6), phase, hand, other, pid, is_target))
        return len(rows) > 0, bad

    def touching_target(self) -> set[str]:
        """The hand pieces in contact with the target now."""
        n = self.d.ncon
        out: set[str] = set()
        for g1, g2 in self.d.contact.geom[:n]:
            for a, b in ((g1, g2), (g2, g1)):
                if self.hand_of[a] >= 0 and self.part_of[b] == self.target:
                    out.add(self.hand_names[self.hand_of[a]])
        return out

    def step(self, phase: str) -> tuple[bool, bool]:
        self.mj.mj_step(self.m, self.d)
        return self.scan(phase)

    def set_mocap(self, pos_mm: NDArray[np.float64]) -> None:
        self.d.mocap_pos[self.mocap] = pos_mm * MM

    def set_fingers(self, half_gap_mm: float) -> None:
        self.d.ctrl[:] = half_gap_mm * MM

    def end_phase(self, phase: str) -> None:
        self.snapshots.append(Snapshot(phase, float(self.d.time), self.hand_pose(), self.gap(), self.part_poses()))
        if self.renderer is not None:
            self.renderer.update_scene(self.d, camera=self.camera)
            self.frames.append((phase, self.renderer.render().copy()))

    def start_renderer(self, size: tuple[int, int], look_at: NDArray[np.float64], rot: NDArray[np.float64]) -> None:
        mujoco = self.mj
        try:
            self.renderer = mujoco.Renderer(self.m, height=int(size[1]), width=int(size[0]))
        except Exception as e:  # any GL failure means no frames, not a failed pick
            log.warning("MuJoCo's offscreen renderer is not available here (%s); no frames are rendered", e)
            self.renderer = None
            return
        # colours only (rgba is not physics): the target stands out, the bin walls are see-through
        for g in range(self.m.ngeom):
            k = int(self.part_of[g])
            if k >= 0:
                self.m.geom_rgba[g] = (0.9, 0.3, 0.2, 1.0) if k == self.target else (0.75, 0.75, 0.8, 1.0)
            elif self.m.geom(g).name.startswith("bin_wall"):
                self.m.geom_rgba[g, 3] = 0.15
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = (look_at + np.array([0.0, 0.0, 50.0])) * MM
        cam.distance = 0.3
        side = rot[:, 1]  # look across the closing direction, so both fingers show
        cam.azimuth = float(np.degrees(np.arctan2(side[1], side[0])))
        cam.elevation = -35.0
        self.camera = cam

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


def execute(
    scene_or_pile: Scene | Pile,
    grasp: Grasp | GraspPlan | dict,
    *,
    target_id: int | None = None,
    gripper: Gripper | None = None,
    grip_force: float = 20.0,
    depth: float = 3.0,
    start_distance: float = 100.0,
    lift: float = 100.0,
    hold: float = 1.0,
    settle: float = 0.3,
    speed: float = 200.0,
    others_threshold: float = 20.0,
    position_noise: float = 0.0,
    seed: int = 0,
    timestep: float = 0.001,
    close_timestep: float = 0.0005,
    render: bool = False,
    frame_size: tuple[int, int] = (320, 240),
) -> PickOutcome:
    """Execute a grasp with a simulated parallel-jaw hand and report whether the part came up.

    The pile settles for ``settle`` s with the hand waiting ``start_distance`` mm back along the
    approach, fingers open; the hand moves in along the approach to the grasp (stopping at the first
    contact), closes with ``grip_force`` per finger, lifts ``lift`` mm straight up (world +z) and holds
    for ``hold`` s (Ikeuchi et al. 1986, sec. 4.1, Fig. 16).

    Parameters
    ----------
    scene_or_pile : Scene or Pile
        A scene with ground-truth ``parts`` and ``meta['bin']``, or a pile. Poses are object-to-world,
        mm.
    grasp : Grasp, GraspPlan or dict
        World frame, mm: a pipeline result's ``grasp``, or a plan's ``best`` grasp (and its gripper, when
        ``gripper`` is not given); a dict is read by :meth:`Grasp.from_dict` (``result.json``'s ``grasp``).
    target_id : int, optional
        The part being picked, 1-based (the scene's part ``id``, or ``k + 1`` for a pile's k-th part).
        Default: the part whose surface is nearest ``grasp.position``.
    gripper : Gripper, optional
        Finger sizes and opening range, mm. Default ``Gripper()``.
    grip_force : float
        Largest force of each finger, N.
    depth : float
        How far past the grasp's work plane the fingertips go, mm, capped at the grasp's finger
        clearance less 0.5 mm (see Notes).
    start_distance : float
        Distance of the start back along the approach, mm.
    lift : float
        Straight-up lift, mm. Success needs the part to rise more than half of it.
    hold : float
        Seconds held at the top.
    settle : float
        Seconds the pile settles before the hand moves.
    speed : float
        Hand speed in the approach and the lift, mm/s (a minimum-jerk profile of the same duration).
    others_threshold : float
        A part other than the target that rises more than this, mm, came up with it.
    position_noise : float
        Standard deviation of a random error added to the hand's position, mm (an arm's placement
        error); 0 places it exactly.
    seed : int
        Seeds ``position_noise``. MuJoCo is deterministic: the same inputs and seed give the same outcome.
    timestep, close_timestep : float
        MuJoCo step, s; the smaller one while the fingers close.
    render : bool
        Render a frame at the end of each phase with MuJoCo's offscreen renderer (EGL on a machine
        without a display); if the renderer is unavailable, ``frames`` is None.
    frame_size : (2,) tuple of int
        ``(width, height)`` of the frames, pixels (at most 640 x 480).

    Returns
    -------
    PickOutcome
        Truthy when the part was lifted. ``collided_before_close`` and ``contacts`` say what the hand
        touched; ``final_pose`` and ``part_poses`` where the parts ended.

    Raises
    ------
    InputError
        A grasp with non-finite, non-unit or non-perpendicular directions, a non-positive opening, a
        plan with no grasp, a target id that does not exist, or out-of-range options.
    BundleError
        A scene without the bin or the parts' poses.
    SimulationError
        MuJoCo refused the model.

    Notes
    -----
    The planner's fingertips lie in the gripper work plane through the grasp points (sec. 3.3), so a
    finger would touch a round tube with its very edge. The hand goes ``depth`` mm further so that the
    contacts fall on the finger faces, but never further than the finger clearance the planner found.
    The fingers open to ``opening + 2 * clearance_margin`` (the planner's finger placement), clipped
    to the gripper's range. Unlike the planner's footprint test, which checks the fingers only, the
    simulated hand has a palm (``max_opening + 2 * finger_thickness`` long, 20 mm high) above the
    fingers, so a grasp close to a wall or a tall neighbour can collide here although it was planned
    collision-free. The hand is a gravity-compensated free body welded to a mocap wrist, so a
    hand that strikes something is held back by the contact rather than driven through it.
    """
    grasp, gripper = _check_grasp(grasp, gripper)
    checks = {
        "grip_force": grip_force, "start_distance": start_distance, "lift": lift, "speed": speed,
        "others_threshold": others_threshold, "timestep": timestep, "close_timestep": close_timestep,
    }
    for name, v in checks.items():
        if not np.isfinite(v) or v <= 0:
            msg = f"{name} must be positive, got {v}"
            raise InputError(msg)
    for name, v in {"depth": depth, "hold": hold, "settle": settle, "position_noise": position_noise}.items():
        if not np.isfinite(v) or v < 0:
            msg = f"{name} must be non-negative, got {v}"
            raise InputError(msg)
    parts = _parts_of(scene_or_pile)
    if target_id is None:
        target = _nearest_part(parts, np.asarray(grasp.position, dtype=np.float64))
    else:
        if not isinstance(target_id, (int, np.integer)) or int(target_id) not in parts.ids:
            msg = f"target id {target_id!r} does not exist; the parts' ids are {list(parts.ids)}"
            raise InputError(msg)
        target = parts.ids.index(int(target_id))

    rng = np.random.default_rng(seed)
    approach = np.asarray(grasp.approach, dtype=np.float64)
    rot = _hand_rotation(grasp)
    reach = min(depth, max(float(grasp.clearance) - 0.5, 0.0)) if np.isfinite(grasp.clearance) else depth
    goal = np.asarray(grasp.position, dtype=np.float64) + reach * approach
    if position_noise > 0:
        goal = goal + rng.normal(0.0, position_noise, 3)
    start = goal - start_distance * approach
    lo, hi = gripper.min_opening / 2, gripper.max_opening / 2
    half_open = float(np.clip(grasp.opening / 2 + gripper.clearance_margin, lo, hi))

    run = _Run(parts, HandSpec(gripper, grip_force=grip_force), start, rot, target, timestep)
    try:
        return _pick(run, start, goal, half_open, lo, approach, rot,
                     settle=settle, lift=lift, hold=hold, speed=speed, others_threshold=others_threshold,
                     close_timestep=close_timestep, render=render, frame_size=frame_size)
    finally:
        run.close()


def _pick(run: _Run, start: NDArray[np.float64], goal: NDArray[np.float64], half_open: float, half_closed: float,
          approach: NDArray[np.float64], rot: NDArray[np.float64], *, settle: float, lift: float, hold: float,
          speed: float, others_threshold: float, close_timestep: float, render: bool,
          frame_size: tuple[int, int]) -> PickOutcome:
    """The phases of :func:`execute` on a built model."""
    m, d = run.m, run.d
    for a in run.slides:
        d.qpos[a] = half_open * MM
    run.set_fingers(half_open)
    run.set_mocap(start)
    run.mj.mj_forward(m, d)
    if render:
        run.start_renderer(frame_size, run.parts.poses[run.target].translation, rot)
    dt = m.opt.timestep
    collided = False

    for _ in range(round(settle / dt)):
        collided |= run.step("settle")[1]
    run.end_phase("settle")
    z0 = run.heights().copy()

    distance = float(np.linalg.norm(goal - start))
    n_in = max(1, round(distance / speed / dt))
    stopped_short = 0.0
    for i in range(1, n_in + 1):
        s = _smooth(i / n_in)
        run.set_mocap(start + s * (goal - start))
        touched, bad = run.step("approach")
        collided |= bad
        if touched:
            stopped_short = (1.0 - s) * distance
            break
    for _ in range(round(0.05 / dt)):
        collided |= run.step("approach")[1]
    run.end_phase("approach")

    m.opt.timestep = close_timestep
    n_close, n_squeeze = round(0.25 / close_timestep), round(0.15 / close_timestep)
    for i in range(1, n_close + 1):
        run.set_fingers(half_open + _smooth(i / n_close) * (half_closed - half_open))
        run.step("close")
    for _ in range(n_squeeze):
        run.step("close")
    run.end_phase("close")
    m.opt.timestep = dt

    top = d.mocap_pos[run.mocap] / MM
    n_up = max(1, round(lift / speed / dt))
    for i in range(1, n_up + 1):
        run.set_mocap(top + np.array([0.0, 0.0, _smooth(i / n_up) * lift]))
        run.step("lift")
    run.end_phase("lift")
    for _ in range(round(hold / dt)):
        run.step("hold")
    run.end_phase("hold")

    rise = run.heights() - z0
    k = run.target
    others = tuple(pid for j, pid in enumerate(run.parts.ids) if j != k and rise[j] > others_threshold)
    touching = run.touching_target()
    gap = run.gap()
    reasons = []
    if gap <= 2 * half_closed + 0.5:
        reasons.append(f"the fingers closed on nothing (gap {gap:.1f} mm)")
    elif not {"finger_left", "finger_right"} <= touching:
        held = ", ".join(sorted(touching)) or "nothing"
        reasons.append(f"the part is no longer between the fingers (it touches {held})")
    if rise[k] <= lift / 2:
        reasons.append(f"the part rose only {rise[k]:.1f} mm of the {lift:g} mm lift")
    if others:
        reasons.append(f"part{'s' if len(others) > 1 else ''} {', '.join(map(str, others))} came up with it")
    poses = run.part_poses()
    pid = run.parts.ids[k]
    outcome = PickOutcome(
        lifted=not reasons,
        collided_before_close=collided,
        contacts=tuple(run.contacts),
        final_pose=poses[pid],
        lift_height_mm=float(rise[k]),
        others_lifted=others,
        reason="; ".join(reasons),
        target_id=pid,
        stopped_short_mm=float(stopped_short),
        gap_mm=gap,
        part_poses=poses,
        snapshots=tuple(run.snapshots),
        frames=tuple(run.frames) if run.renderer is not None else None,
    )
    log.info("pick of part %d: lifted=%s collided=%s rose %.1f mm %s", pid, outcome.lifted, collided, rise[k],
             outcome.reason)
    return outcome

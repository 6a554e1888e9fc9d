"""Piles of parts dropped into a bin and settled in MuJoCo; their final poses are the ground truth."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from binpick.errors import InputError, SimulationError
from binpick.geometry.transforms import RigidTransform, matrix_to_quat, quat_to_matrix, random_rotation
from binpick.objects import PartModel, get
from binpick.sim.engine import load_mujoco
from binpick.sim.mjcf import MM, Bin, bin_xml, part_assets_xml, part_body_xml

__all__ = ["Pile", "PlacedPart", "SettleReport", "build_model_xml", "make_pile"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlacedPart:
    """One part of a pile: which model, and its object-to-world pose (mm)."""

    model: int
    pose: RigidTransform

    def to_dict(self) -> dict:
        return {"model": self.model, "pose": self.pose.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> PlacedPart:
        return cls(int(d["model"]), RigidTransform.from_dict(d["pose"]))


@dataclass(frozen=True)
class SettleReport:
    """How the drop ended.

    Attributes
    ----------
    settled : bool
        Every part's speed stayed below the threshold for the quiet period before ``max_time``.
    sim_time : float
        Simulated seconds.
    max_speed : float
        Largest residual linear speed of any part at the end, mm/s.
    max_angular_speed : float
        Largest residual angular speed at the end, deg/s.
    max_penetration : float
        Deepest contact penetration at the end, mm (MuJoCo contact distance, positive = overlap).
    """

    settled: bool
    sim_time: float
    max_speed: float
    max_angular_speed: float
    max_penetration: float

    def to_dict(self) -> dict:
        return {k: (bool(v) if k == "settled" else float(v)) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class Pile:
    """Parts at rest in a bin.

    Attributes
    ----------
    bin : Bin
    models : tuple of PartModel
        The catalogue; ``PlacedPart.model`` indexes it.
    parts : tuple of PlacedPart
        Instance ``k`` has id ``k + 1`` in ground-truth instance maps.
    seed : int
    settle : SettleReport
    """

    bin: Bin
    models: tuple[PartModel, ...]
    parts: tuple[PlacedPart, ...]
    seed: int
    settle: SettleReport

    def model_of(self, k: int) -> PartModel:
        return self.models[self.parts[k].model]

    @classmethod
    def placed(
        cls, model: PartModel, poses: Sequence[RigidTransform], *, bin: Bin | None = None, seed: int = 0
    ) -> Pile:
        """Parts of one model placed by hand at ``poses`` (object-to-world, mm), not dropped: a scene
        built for a test or a figure. The settle report is that of parts exactly at rest."""
        parts = tuple(PlacedPart(0, pose) for pose in poses)
        return cls(bin or Bin(), (model,), parts, seed, SettleReport(True, 0.0, 0.0, 0.0, 0.0))


def build_model_xml(
    b: Bin,
    models: Sequence[PartModel],
    parts: Sequence[tuple[int, np.ndarray, np.ndarray]],
    *,
    timestep: float = 0.002,
    extra_world: str = "",
    extra_assets: str = "",
    extra: str = "",
) -> str:
    """MJCF of a bin with free parts ``(model index, position mm, quaternion wxyz)``.

    ``extra_world`` is placed in the world body before the parts, ``extra_assets`` in the assets, and
    ``extra`` after the world body (top-level sections such as ``<equality>``, ``<actuator>``,
    ``<contact>`` or ``<visual>``). Everything in metres.
    """
    assets = "\n".join(part_assets_xml(m, f"m{i}") for i, m in enumerate(models)) + extra_assets
    bodies = "\n".join(part_body_xml(models[mi], f"part{k}", f"m{mi}", pos, q) for k, (mi, pos, q) in enumerate(parts))
    return f"""<mujoco model="binpick_pile">
<compiler angle="radian" autolimits="true"/>
<option timestep="{timestep}" gravity="0 0 -9.81" integrator="implicitfast" cone="elliptic" impratio="10"/>
<default><geom density="1200" friction="0.6 0.01 0.002" solref="0.004 1" solimp="0.95 0.99 0.0005"
 condim="6"/></default>
<asset>{assets}</asset>
<worldbody>
{bin_xml(b)}
{extra_world}
{bodies}
</worldbody>
{extra}
</mujoco>"""


def _drop_positions(b: Bin, radii: np.ndarray, rng: np.random.Generator, spread: float) -> np.ndarray:
    """Start positions in layers above the central ``spread`` of the bin, apart enough not to overlap."""
    lx, ly, h = b.size
    lx, ly = max(lx * spread, 2.2 * radii.max()), max(ly * spread, 2.2 * radii.max())
    pos = np.zeros((len(radii), 3))
    z = h * 0.3
    placed: list[tuple[np.ndarray, float]] = []
    for k, r in enumerate(radii):
        for _ in range(200):
            p = np.array([rng.uniform(-lx / 2 + r, lx / 2 - r), rng.uniform(-ly / 2 + r, ly / 2 - r), z + r])
            if all(np.linalg.norm(p - q) > r + rq + 2.0 for q, rq in placed):
                break
        else:
            z += 2.5 * radii.max()
            p = np.array([rng.uniform(-lx / 2 + r, lx / 2 - r), rng.uniform(-ly / 2 + r, ly / 2 - r), z + r])
        placed.append((p, r))
        pos[k] = p
    return pos


def make_pile(
    n_objects: int = 10,
    model: str | PartModel | Sequence[str | PartModel] = "torus",
    *,
    seed: int = 0,
    bin: Bin | None = None,
    max_time: float = 6.0,
    speed_threshold: float = 2.0,
    quiet_time: float = 0.2,
    spread: float = 0.5,
) -> Pile:
    """Drop ``n_objects`` parts with random attitudes into a bin and step MuJoCo until they are at rest.

    Parameters
    ----------
    n_objects : int
        Number of parts (1 to 60).
    model : str, PartModel or sequence of them
        A catalogue; parts are drawn from it in turn (``['torus', 'cylinder']`` mixes them).
    seed : int
        Same seed, same poses (MuJoCo is deterministic on one machine).
    bin : Bin, optional
        Default 400 × 300 × 150 mm.
    max_time : float
        Bound on simulated seconds.
    speed_threshold : float
        mm/s below which a part counts as at rest.
    quiet_time : float
        Seconds every part must stay at rest before the drop ends.
    spread : float
        Share of the bin's length and width over which parts are dropped; below 1 they land on each
        other, as in a real bin.

    Returns
    -------
    Pile
        Final poses and a :class:`SettleReport` (``settled`` is False if ``max_time`` ran out).
    """
    mujoco = load_mujoco()  # deferred: physics only when a pile is built

    if not 0 < spread <= 1:
        msg = f"spread must be in (0, 1], got {spread}"
        raise InputError(msg)
    if not 1 <= int(n_objects) <= 60:
        msg = f"n_objects must be between 1 and 60, got {n_objects}"
        raise InputError(msg)
    b = bin or Bin()
    cat = [get(m) for m in ([model] if isinstance(model, (str, PartModel)) else model)]
    if not cat:
        msg = "model catalogue is empty; give at least one part model"
        raise InputError(msg)
    rng = np.random.default_rng(seed)
    which = np.arange(n_objects) % len(cat)
    rng.shuffle(which)
    radii = np.array([cat[i].bounding_radius for i in which])
    pos = _drop_positions(b, radii, rng, spread)
    quats = [matrix_to_quat(random_rotation(rng)) for _ in range(n_objects)]
    xml = build_model_xml(b, cat, [(int(which[k]), pos[k], quats[k]) for k in range(n_objects)])
    try:
        m = mujoco.MjModel.from_xml_string(xml)
    except ValueError as e:
        msg = f"MuJoCo refused the pile model: {e}"
        raise SimulationError(msg) from e
    d = mujoco.MjData(m)
    quiet_steps = round(quiet_time / m.opt.timestep)
    calm = 0
    max_steps = round(max_time / m.opt.timestep)
    lin = ang = np.inf
    for _step in range(max_steps):
        mujoco.mj_step(m, d)
        qvel = d.qvel.reshape(n_objects, 6)
        lin = float(np.linalg.norm(qvel[:, :3], axis=1).max()) / MM
        ang = float(np.degrees(np.linalg.norm(qvel[:, 3:], axis=1).max()))
        calm = calm + 1 if lin < speed_threshold and ang < 5.0 else 0
        if calm >= quiet_steps:
            break
    pen = float(max(0.0, -min((d.contact[i].dist for i in range(d.ncon)), default=0.0))) / MM
    qpos = d.qpos.reshape(n_objects, 7)
    parts = tuple(
        PlacedPart(int(which[k]), RigidTransform(quat_to_matrix(qpos[k, 3:]), qpos[k, :3] / MM))
        for k in range(n_objects)
    )
    rep = SettleReport(calm >= quiet_steps, float(d.time), lin, ang, pen)
    log.info("pile of %d settled=%s after %.2f s; residual %.2f mm/s", n_objects, rep.settled, rep.sim_time, lin)
    return Pile(b, tuple(cat), parts, int(seed), rep)

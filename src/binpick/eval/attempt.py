"""Why a pick missed: one attempt's grasp and its execution measured against the truth of that moment.

A clearing run (:func:`binpick.eval.clear_bin`) writes these columns for every attempt, so that a failed
pick is explained by a column (the closing line missed the part as it lay; the part moved before the
fingers closed; the hand went for another part) rather than by a replay by hand.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from binpick.geometry.transforms import RigidTransform
from binpick.grasp.gripper import Gripper
from binpick.grasp.plan import Grasp
from binpick.io.scene import Scene
from binpick.objects import PartModel, from_spec
from binpick.objects.distance import surface_distance

__all__ = [
    "EMPTY_CLOSE", "attempt_errors", "closing_section", "explain", "finger_lines", "planned_hand", "rotation_angle",
]

EMPTY_CLOSE = "the fingers closed on nothing"
"""How an execution's ``reason`` begins when the fingers shut on air (:func:`binpick.sim.execute`)."""

_STEP = 0.25  # mm between samples along a closing line: a tenth of the narrowest section that matters


def closing_section(
    model: PartModel,
    pose: RigidTransform,
    lines: NDArray[np.float64],
    closing: NDArray[np.float64],
    half_span: float,
) -> tuple[float, float]:
    """How much of a part lies on closing lines between two open fingers.

    Parameters
    ----------
    model : PartModel
    pose : RigidTransform
        The part's object-to-world pose, mm.
    lines : (L, 3) ndarray
        World points midway between the fingers, one per closing line, mm.
    closing : (3,) ndarray
        Unit closing direction.
    half_span : float
        Half the distance between the open fingers' inner faces, mm.

    Returns
    -------
    section : float
        Longest run of any one line inside the part, mm; 0 when every line misses it.
    miss : float
        Distance from the lines to the part's surface, mm; 0 when a line crosses it.
    """
    s = np.arange(-half_span, half_span + _STEP / 2, _STEP)
    pts = np.asarray(lines, dtype=np.float64)[:, None, :] + s[None, :, None] * np.asarray(closing)[None, None, :]
    d = surface_distance(model, pose.inverse().apply(pts.reshape(-1, 3))).reshape(len(lines), len(s))
    inside = d < 0
    if not inside.any():
        return 0.0, float(d.min())
    best = 0
    for row in inside[inside.any(axis=1)]:
        # the longest run of samples inside along the line
        edges = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
        best = max(best, int(np.max(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))))
    return best * _STEP, 0.0


def finger_lines(hand: RigidTransform, gripper: Gripper, *, depths: int = 5, widths: int = 3) -> NDArray[np.float64]:
    """Closing lines over the fingers' inner faces: from the tips up the fingers, across their breadth.

    ``hand`` is the hand-to-world pose (origin between the fingertips, x closing, z back along the
    approach), as a :class:`~binpick.sim.pick.Snapshot` holds it. Returns ``(depths * widths, 3)`` world
    points, mm.
    """
    z = np.linspace(0.0, gripper.finger_length, depths)
    y = np.linspace(-gripper.finger_width / 2, gripper.finger_width / 2, widths)
    zz, yy = (a.ravel() for a in np.meshgrid(z, y, indexing="ij"))
    local = np.column_stack([np.zeros_like(zz), yy, zz])
    return hand.apply(local)


def planned_hand(grasp: Grasp) -> NDArray[np.float64]:
    """Hand-to-world rotation of a grasp as planned: x along the closing line, z back along the approach."""
    z = -np.asarray(grasp.approach, dtype=np.float64)
    x = np.asarray(grasp.closing, dtype=np.float64)
    return np.stack([x, np.cross(z, x), z], axis=1)


def rotation_angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Angle of the rotation between two rotation matrices, radians."""
    c = (np.trace(np.asarray(a).T @ np.asarray(b)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _true_part(scene: Scene, part_id: int) -> tuple[PartModel, RigidTransform] | None:
    part = next((p for p in scene.parts if int(p["id"]) == int(part_id)), None)
    if part is None:
        return None
    return from_spec(part["model"]), RigidTransform.from_dict(part["pose"])


def attempt_errors(
    grasp: Grasp,
    scene: Scene,
    outcome: object | None,
    gripper: Gripper,
    *,
    target_part: int = 0,
) -> dict[str, float]:
    """The executed grasp against the truth of its moment: where the part lay, and how it moved.

    Parameters
    ----------
    grasp : Grasp
        The planned grasp (world, mm).
    scene : Scene
        The images the plan was made from, with the parts' true poses (``scene.parts``).
    outcome : PickOutcome or None
        The execution (:func:`binpick.sim.execute`), when it ran.
    gripper : Gripper
        The gripper planned with (its margin sets how far the fingers open).
    target_part : int
        The part the target region shows (:func:`~binpick.eval.metrics.target_truth`), 0 if unknown.

    Returns
    -------
    dict
        ``picked_part`` (the part the hand went for: the one nearest the grasp), ``grasp_on_target`` (1
        when that is the target region's part); against the picked part as imaged:
        ``closing_section_mm`` (its longest section on a closing line over the open fingers' faces as
        planned, the tips at the grasp's work plane; 0 means the fingers would close on air) and
        ``closing_miss_mm`` (how far those lines pass from it); from the execution:
        ``moved_settle_mm`` (how far the part moved between the images and the hand's start),
        ``moved_approach_mm`` and ``turned_approach_deg`` (during the approach), ``between_fingers_mm``
        (the longest section of the part on any closing line over the fingers' faces as they began to
        close; 0 means they closed on air), ``stopped_short_mm`` and ``touched_target_approach`` (1 when
        the hand touched the part before closing).
    """
    out: dict[str, float] = {}
    pid = int(getattr(outcome, "target_id", 0) or 0)
    if pid <= 0:
        return out
    out["picked_part"] = float(pid)
    if target_part:
        out["grasp_on_target"] = float(pid == int(target_part))
    truth = _true_part(scene, pid)
    if truth is None:
        return out
    model, pose = truth
    half_open = float(np.clip(grasp.opening / 2 + gripper.clearance_margin, gripper.min_opening / 2,
                              gripper.max_opening / 2))
    planned = RigidTransform(planned_hand(grasp), grasp.position)
    section, miss = closing_section(model, pose, finger_lines(planned, gripper), grasp.closing, half_open)
    out["closing_section_mm"] = section
    out["closing_miss_mm"] = miss
    snaps = {s.phase: s for s in getattr(outcome, "snapshots", ())}
    if "settle" in snaps and "approach" in snaps:
        p0, p1 = snaps["settle"].parts[pid], snaps["approach"].parts[pid]
        out["moved_settle_mm"] = float(np.linalg.norm(p0.translation - pose.translation))
        out["moved_approach_mm"] = float(np.linalg.norm(p1.translation - p0.translation))
        out["turned_approach_deg"] = float(np.degrees(rotation_angle(p0.rotation, p1.rotation)))
        hand = snaps["approach"].hand
        lines = finger_lines(hand, gripper)
        out["between_fingers_mm"] = closing_section(model, p1, lines, hand.rotation[:, 0], snaps["approach"].gap / 2)[0]
    out["stopped_short_mm"] = float(getattr(outcome, "stopped_short_mm", 0.0))
    contacts = getattr(outcome, "contacts", ())
    out["touched_target_approach"] = float(any(c.phase == "approach" and c.target for c in contacts))
    return out


def explain(row: dict) -> str:
    """One line saying why an attempt failed, from its columns (empty when it lifted its part).

    The first cause that the columns show, in the order a pick goes: the hand went for another part
    than the target; the planned closing line misses the part as it lay (the pose was wrong); the part
    moved before the hand came (the pile was still settling); the approach pushed it away. An empty
    close that none of these explains says ``unexplained: ...``.
    """

    def num(key: str) -> float:
        try:
            return float(row.get(key, np.nan))
        except (TypeError, ValueError):
            return float("nan")

    if str(row.get("lifted", "")).lower() == "true":
        return ""
    if not str(row.get("reason", "")).startswith(EMPTY_CLOSE):
        return ""
    if num("grasp_on_target") == 0:
        return "the grasp was nearer another part than the target region's"
    if num("closing_section_mm") == 0:
        return (
            f"the planned fingers close {num('closing_miss_mm'):.1f} mm beside the part "
            f"(centre {num('err_position_mm'):.1f} mm, attitude {num('err_attitude_deg'):.1f}° off)"
        )
    if num("moved_settle_mm") > 2:
        return f"the part moved {num('moved_settle_mm'):.1f} mm after the images, before the hand came"
    if num("between_fingers_mm") == 0 or num("moved_approach_mm") > 2:
        return (
            f"the approach pushed the part {num('moved_approach_mm'):.1f} mm, "
            f"turned it {num('turned_approach_deg'):.0f}°, out from between the fingers"
        )
    return f"unexplained: {num('between_fingers_mm'):.1f} mm of the part between the fingers as they began to close"

"""Figure: the pick as a strip of pictures, one per phase (as Fig. 16 of Ikeuchi et al. 1986).

The pictures are MuJoCo's own renders when :func:`binpick.sim.execute` was asked for them
(``render=True``) and the offscreen renderer worked; otherwise the strip is drawn from the outcome's
snapshots with matplotlib: each part as a 30 mm circle in its object x-y plane (the doughnut's
centre line), the hand as the outlines of its fingers and palm.
Matplotlib's object API is used, so nothing here touches pyplot's global state.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.axes3d import Axes3D

from binpick.errors import InputError
from binpick.grasp.gripper import Gripper
from binpick.sim.pick import PickOutcome, Snapshot

__all__ = ["pick_strip", "pick_strip_figure"]

_RING = np.linspace(0.0, 2 * np.pi, 37)
_TITLES = {"settle": "start", "approach": "approach", "close": "close", "lift": "lift", "hold": "hold 1 s"}


def _hand_lines(s: Snapshot, gripper: Gripper) -> list[np.ndarray]:
    """World polylines (mm) of the two fingers and the palm, each ``(K, 3)``."""
    h = s.hand
    length, t = gripper.finger_length, gripper.finger_thickness
    lines = []
    for sign in (-1.0, 1.0):
        x_in, x_out = sign * s.gap / 2, sign * (s.gap / 2 + t)
        box = np.array([[x_in, 0, 0], [x_out, 0, 0], [x_out, 0, length], [x_in, 0, length], [x_in, 0, 0]])
        lines.append(h.apply(box))
    half = gripper.max_opening / 2 + t
    palm = np.array([[-half, 0, length], [half, 0, length], [half, 0, length + 20], [-half, 0, length + 20],
                     [-half, 0, length]])
    lines.append(h.apply(palm))
    return lines


def _draw_snapshot(ax: Axes3D, s: Snapshot, target_id: int, gripper: Gripper, centre: np.ndarray) -> None:
    ring = 30.0 * np.stack([np.cos(_RING), np.sin(_RING), np.zeros_like(_RING)], axis=1)
    for pid, pose in s.parts.items():
        colour = "tab:red" if pid == target_id else "0.55"
        ax.plot(*pose.apply(ring).T, color=colour, linewidth=2.0 if pid == target_id else 1.0)
    for line in _hand_lines(s, gripper):
        ax.plot(*line.T, color="tab:blue", linewidth=1.5)
    r = 90.0
    ax.set_xlim(centre[0] - r, centre[0] + r)
    ax.set_ylim(centre[1] - r, centre[1] + r)
    ax.set_zlim(0.0, 2 * r)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])


def pick_strip_figure(outcome: PickOutcome, *, gripper: Gripper | None = None, title: str | None = None) -> Figure:
    """The phases of a pick side by side.

    Parameters
    ----------
    outcome : PickOutcome
        From :func:`binpick.sim.execute`; its ``frames`` are shown when present, else its snapshots
        are drawn in 3-D.
    gripper : Gripper, optional
        Finger sizes for the drawn hand (snapshots only). Default ``Gripper()``.
    title : str, optional
        Default: the outcome in words (lifted or why not, and whether the hand collided).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InputError
        The outcome has neither frames nor snapshots.
    """
    if not isinstance(outcome, PickOutcome):
        msg = f"pick_strip needs a PickOutcome from binpick.sim.execute, got {type(outcome).__name__}"
        raise InputError(msg)
    frames = outcome.frames or ()
    panels = len(frames) or len(outcome.snapshots)
    if panels == 0:
        msg = "the outcome has no frames and no snapshots to draw; run binpick.sim.execute again"
        raise InputError(msg)
    fig = Figure(figsize=(2.6 * panels, 2.6))
    if frames:
        for k, (phase, image) in enumerate(frames):
            ax = fig.add_subplot(1, panels, k + 1)
            ax.imshow(image)
            ax.set_axis_off()
            ax.set_title(_TITLES.get(phase, phase), fontsize=9)
    else:
        g = Gripper() if gripper is None else gripper
        centre = outcome.snapshots[0].parts[outcome.target_id].translation
        for k, s in enumerate(outcome.snapshots):
            ax = fig.add_subplot(1, panels, k + 1, projection="3d")
            _draw_snapshot(ax, s, outcome.target_id, g, centre)
            ax.set_title(_TITLES.get(s.phase, s.phase), fontsize=9)
    if title is None:
        verdict = "lifted" if outcome.lifted else f"not lifted: {outcome.reason}"
        hit = "; the hand collided before closing" if outcome.collided_before_close else ""
        title = f"pick of part {outcome.target_id}: {verdict}{hit}"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def pick_strip(outcome: PickOutcome, path: str | Path, *, gripper: Gripper | None = None, title: str | None = None,
               dpi: int = 100) -> Path:
    """Write :func:`pick_strip_figure` as a PNG and return its path.

    Parameters
    ----------
    outcome : PickOutcome
    path : str or Path
        Where to write; the folder is created.
    gripper : Gripper, optional
    title : str, optional
    dpi : int

    Returns
    -------
    Path
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = pick_strip_figure(outcome, gripper=gripper, title=title)
    fig.savefig(out, dpi=dpi, format="png")
    return out

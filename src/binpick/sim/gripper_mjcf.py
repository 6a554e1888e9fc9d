"""MJCF of the parallel-jaw hand that executes a grasp (MuJoCo in metres; the :class:`Gripper` in mm).

The hand frame has its origin at the *tool centre point*, midway between the two fingertips: x along
the closing direction, z back along the approach (from the part towards the wrist), y = z × x. The
fingertips lie in the plane z = 0, the fingers reach up to z = ``finger_length`` where the palm begins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from binpick.grasp.gripper import Gripper
from binpick.sim.mjcf import MM

__all__ = ["FINGER_CONTACT", "HAND_BODIES", "HandSpec", "hand_xml"]

HAND_BODIES = ("hand", "finger_left", "finger_right")
"""Body names of the hand: the palm (a free body welded to the mocap wrist) and the two fingers."""

FINGER_CONTACT = 'priority="1" condim="4" friction="0.8 0.003 0.0001"'
"""Contact attributes of every hand geom: they override the part's (priority); sliding friction 0.8 and
torsional friction (condim 4, in the model's elliptic cone) of 3 mm, about what a rubber pad with a
contact patch a few millimetres across resists turning."""


@dataclass(frozen=True)
class HandSpec:
    """Physical settings of the simulated hand.

    Attributes
    ----------
    gripper : Gripper
        Finger sizes and the opening range, mm.
    grip_force : float
        Largest force each finger actuator exerts, N.
    palm_height : float
        Size of the palm along the approach, mm.
    palm_mass, finger_mass : float
        kg. Gravity is compensated on the whole hand: it hangs from the wrist weld without sagging.
    kp : float
        Position gain of each finger's servo, N/m.
    finger_damping : float
        Viscous damping of each finger slide, N s/m (about critical for ``kp`` and ``finger_mass``).
    weld_timeconst : float
        Time constant of the wrist weld (mocap to palm), s: how stiffly the palm follows the wrist.
    """

    gripper: Gripper
    grip_force: float = 20.0
    palm_height: float = 20.0
    palm_mass: float = 0.4
    finger_mass: float = 0.04
    kp: float = 4000.0
    finger_damping: float = 25.0
    weld_timeconst: float = 0.01


def _v(a: NDArray[np.float64] | tuple[float, ...], scale: float = MM) -> str:
    return " ".join(f"{x * scale:.9g}" for x in a)


def hand_xml(spec: HandSpec, pos_mm: NDArray[np.float64], quat: NDArray[np.float64]) -> tuple[str, str]:
    """World-body and top-level MJCF of the hand at a start pose.

    Parameters
    ----------
    spec : HandSpec
    pos_mm : (3,) ndarray
        World position of the tool centre point, mm.
    quat : (4,) ndarray
        Hand-to-world orientation ``(w, x, y, z)``.

    Returns
    -------
    world : str
        A mocap body ``hand_mocap`` (the wrist the caller moves), the palm body ``hand`` (free joint,
        welded to the wrist) with the two finger bodies on slide joints ``finger_left_slide`` and
        ``finger_right_slide``, and a light. A slide's value is the distance from the tool centre
        point to that finger's inner face, m.
    extra : str
        The ``<equality>`` weld, the finger ``<actuator>`` servos ``finger_left_servo`` and
        ``finger_right_servo`` (control = the slide's target, m) and a ``<contact>`` exclusion between
        the fingers.
    """
    g = spec.gripper
    t, w, length = g.finger_thickness, g.finger_width, g.finger_length
    palm_half = (g.max_opening / 2 + t, w / 2 + 2.0, spec.palm_height / 2)
    lo, hi = g.min_opening / 2 * MM, g.max_opening / 2 * MM
    at = f'pos="{_v(pos_mm)}" quat="{_v(quat, 1.0)}"'
    finger = []
    for name, sign in (("finger_left", -1.0), ("finger_right", 1.0)):
        finger.append(
            f'<body name="{name}" gravcomp="1">\n'
            f'<joint name="{name}_slide" type="slide" axis="{_v((sign, 0.0, 0.0), 1.0)}" range="{lo:.9g} {hi:.9g}"'
            f' damping="{spec.finger_damping:.9g}"/>\n'
            f'<geom name="{name}_geom" type="box" pos="{_v((sign * t / 2, 0.0, length / 2))}"'
            f' size="{_v((t / 2, w / 2, length / 2))}" mass="{spec.finger_mass:.9g}" rgba="0.85 0.55 0.1 1"'
            f" {FINGER_CONTACT}/>\n</body>"
        )
    fingers = "\n".join(finger)
    world = f"""<light name="hand_light" pos="0 0 1.2" dir="0 0 -1" directional="true" diffuse="0.6 0.6 0.6"/>
<body name="hand_mocap" mocap="true" {at}/>
<body name="hand" {at} gravcomp="1">
<freejoint name="hand_free"/>
<geom name="palm_geom" type="box" pos="{_v((0.0, 0.0, length + spec.palm_height / 2))}" size="{_v(palm_half)}"
 mass="{spec.palm_mass:.9g}" rgba="0.3 0.35 0.45 1" {FINGER_CONTACT}/>
{fingers}
</body>"""
    f = spec.grip_force
    servos = "\n".join(
        f'<position name="{n}_servo" joint="{n}_slide" kp="{spec.kp:.9g}" forcerange="{-f:.9g} {f:.9g}"'
        f' ctrlrange="{lo:.9g} {hi:.9g}"/>'
        for n in ("finger_left", "finger_right")
    )
    weld = f'<weld name="wrist" body1="hand_mocap" body2="hand" solref="{spec.weld_timeconst:.9g} 1"/>'
    extra = f"""<equality>{weld}</equality>
<actuator>
{servos}
</actuator>
<contact><exclude body1="finger_left" body2="finger_right"/></contact>"""
    return world, extra

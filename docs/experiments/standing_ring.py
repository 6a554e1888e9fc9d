"""Does a doughnut stand on its rim in the simulated bin? (issue 36, a bin's last torus)

Run: ``.venv/bin/python docs/experiments/standing_ring.py`` (MuJoCo only, some seconds).

Question: in the fresh clearing range (docs/EVALUATION.md) bin 7208 ends with one torus standing on its
rim in the open floor, its axis 1.9° from horizontal, and the planner refuses it three times. A real
ring standing alone on its rim falls over at the slightest tilt. The simulator's parts carry a rolling
friction of 2 mm (MuJoCo's third friction coefficient, a torque of 2 mm times the contact force; set
so that cylinders stop rolling and piles settle), where MuJoCo's default is 0.1 mm. Against the torque
of a ring whose centre stands 30 mm over its contact, 2 mm holds it, statically, up to asin(2 / 30), some
3.8° from upright. So: up to what tilt does a lone torus stay standing, for each rolling friction?

Answer (4 s of simulated time each; the figure in brackets is the ring's final lean from upright): with
2 mm a torus set 0.5° and 2° off upright stays standing (leaning 0.9° and 3.5°) and falls from 3°; with
0.5 mm, and with MuJoCo's default 0.1 mm, it falls from 0.5°. The standing last torus is an artefact of
the rolling friction, not a pose a real bin would show. Lowering it changes every settled pile, and so
every figure of the evaluation; it is left for a change that re-measures them all.
"""

from __future__ import annotations

import numpy as np

from binpick.geometry import axis_angle
from binpick.geometry.transforms import matrix_to_quat, quat_to_matrix
from binpick.objects import get
from binpick.sim.engine import load_mujoco
from binpick.sim.mjcf import Bin
from binpick.sim.pile import build_model_xml

TILTS_DEG = (0.5, 2.0, 3.0, 5.0)
ROLLING_MM = (2.0, 0.5, 0.1)


def stands(tilt_deg: float, rolling_mm: float, seconds: float = 4.0) -> tuple[bool, float]:
    """Whether a lone torus set on its rim ``tilt_deg`` off upright still stands after ``seconds``, and
    its final lean from upright (degrees; 90 lying flat)."""
    mujoco = load_mujoco()
    r = axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(90.0 + tilt_deg))
    xml = build_model_xml(Bin(), [get("torus")], [(0, np.array([0.0, 0.0, 40.5]), matrix_to_quat(r))])
    m = mujoco.MjModel.from_xml_string(xml)
    m.geom_friction[:, 2] = rolling_mm / 1000.0  # every geom: a contact takes the larger of its two
    d = mujoco.MjData(m)
    for _ in range(round(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    axis = quat_to_matrix(d.qpos[3:7])[:, 2]
    lean = float(np.degrees(np.arcsin(min(1.0, abs(axis[2])))))
    return lean < 45.0, lean


def main() -> None:
    for mu in ROLLING_MM:
        cells = []
        for t in TILTS_DEG:
            up, lean = stands(t, mu)
            cells.append(f"{t:.1f}°: {'stands' if up else 'falls'} ({lean:.1f}°)")
        print(f"rolling friction {mu:.1f} mm  " + ", ".join(cells))


if __name__ == "__main__":
    main()

"""Grasp planning: legal grasp configurations and the collision-free choice by finger clearance.

Ikeuchi, Nishihara, Horn, Sobalvarro and Nagata (1986), secs. 3 and 4. ``plan`` is the entry point::

    plan = bp.grasp.plan(target, attitude, elev, model, gripper, strategy="ring3d", camera=camera)
"""

from binpick.grasp.clearance import (
    FingerLattice,
    fill_unknown,
    finger_clearance,
    finger_footprints,
    hand_clearance,
    highest_obstacle,
)
from binpick.grasp.configurations import Configurations, mesh_configurations, torus_configurations
from binpick.grasp.gripper import Gripper
from binpick.grasp.placement import locate, model_heights
from binpick.grasp.plan import STRATEGIES, Grasp, GraspPlan, Scored, plan

__all__ = [
    "STRATEGIES",
    "Configurations",
    "FingerLattice",
    "Grasp",
    "GraspPlan",
    "Gripper",
    "Scored",
    "fill_unknown",
    "finger_clearance",
    "finger_footprints",
    "hand_clearance",
    "highest_obstacle",
    "locate",
    "mesh_configurations",
    "model_heights",
    "plan",
    "torus_configurations",
]

"""The simulator: piles settled in MuJoCo, images path-traced in Mitsuba 3, ground truth by ray casting."""

from binpick.sim.mjcf import Bin
from binpick.sim.pick import HandContact, PickOutcome, execute, pile_from_scene, remove_part
from binpick.sim.pile import Pile, PlacedPart, SettleReport, make_pile
from binpick.sim.rig import RigSettings, light_directions, photometric_camera, stereo_cameras
from binpick.sim.scene import make_scene, render_pile

__all__ = [
    "Bin",
    "HandContact",
    "PickOutcome",
    "Pile",
    "PlacedPart",
    "RigSettings",
    "SettleReport",
    "execute",
    "light_directions",
    "make_pile",
    "make_scene",
    "photometric_camera",
    "pile_from_scene",
    "remove_part",
    "render_pile",
    "stereo_cameras",
]

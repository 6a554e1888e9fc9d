"""Photometric stereo (Ikeuchi et al. 1986, sec. 2.1): lookup-table calibration, needle maps.

``calibrate`` or ``calibrate_sphere`` make a :class:`LookupTable` from a calibration object of the
parts' material; ``table.apply(images)`` gives the :class:`NeedleMap`; ``table.refine(images,
region)`` a finer table for the detailed pass inside a target region. ``least_squares`` (Woodham
1980) is the baseline, with lights from ``estimate_lights``.
"""

from binpick.photometric.lstsq import LightEstimate, estimate_lights, least_squares
from binpick.photometric.nearlight import NearLights, fit_near_lights, points_at_heights
from binpick.photometric.needle import NeedleMap, Reason, angular_error
from binpick.photometric.sphere import SphereFit, calibrate_sphere, find_sphere, find_spheres
from binpick.photometric.table import MODES, LookupTable, calibrate

__all__ = [
    "MODES",
    "LightEstimate",
    "LookupTable",
    "NearLights",
    "NeedleMap",
    "Reason",
    "SphereFit",
    "angular_error",
    "calibrate",
    "calibrate_sphere",
    "estimate_lights",
    "find_sphere",
    "find_spheres",
    "fit_near_lights",
    "least_squares",
    "points_at_heights",
]

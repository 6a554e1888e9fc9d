"""Grasp configurations near grasps that failed: what a cell leaves out when it plans again."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from binpick.grasp.configurations import Configurations

__all__ = ["near_grasps"]


def near_grasps(
    configs: Configurations,
    grasps: Sequence[object],
    *,
    radius: float = 6.0,
    angle: float = np.radians(25.0),
) -> NDArray[np.bool_]:
    """Which configurations are a failed grasp or one of its neighbours.

    A neighbour's grasp point lies within ``radius`` of the failed one's, and its closing line and
    approach each within ``angle`` of the failed one's (the closing line either way round: the fingers
    are alike). With the torus's default lattice (every 5° about the ring, every 7.5° of tilt) that is the
    failed configuration, two planes about the ring each side and three tilts each side.

    Parameters
    ----------
    configs : Configurations
        M configurations, world frame.
    grasps : sequence of Grasp
        The failed grasps (:class:`~binpick.grasp.Grasp`), world frame.
    radius : float
        mm.
    angle : float
        radians.

    Returns
    -------
    (M,) bool ndarray
    """
    out = np.zeros(len(configs), dtype=bool)
    cos = np.cos(angle)
    for g in grasps:
        near = np.linalg.norm(configs.position - np.asarray(g.position), axis=1) <= radius
        near &= np.abs(configs.closing @ np.asarray(g.closing)) >= cos
        near &= configs.approach @ np.asarray(g.approach) >= cos
        out |= near
    return out

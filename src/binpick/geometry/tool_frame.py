"""The tool frame of a grasp: tool z along the approach (from the hand towards the part), tool y along
the closing direction (through the contacts), x = y × z; its origin the tool centre point (TCP), midway
between the contacts. The flange sits ``tcp_offset_mm`` behind the TCP along tool z."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError
from binpick.geometry.poses import pose_matrix

__all__ = ["approach_offset", "flange_pose", "tool_pose"]


def tool_pose(position: ArrayLike, approach: ArrayLike, closing: ArrayLike) -> NDArray[np.float64]:
    """The 4 × 4 TCP pose (mm) of a grasp at ``position`` with unit ``approach`` and ``closing`` vectors.

    ``closing`` is made perpendicular to ``approach`` (Gram-Schmidt) before it becomes tool y.

    Raises
    ------
    InputError
        A zero vector, or ``closing`` parallel to ``approach``.
    """
    z = np.asarray(approach, dtype=np.float64).reshape(3)
    y = np.asarray(closing, dtype=np.float64).reshape(3)
    nz = np.linalg.norm(z)
    if nz < 1e-12:
        msg = "the approach vector is zero"
        raise InputError(msg)
    z = z / nz
    y = y - (y @ z) * z
    ny = np.linalg.norm(y)
    if ny < 1e-9:
        msg = "the closing direction is parallel to the approach; a grasp's fingers close across it"
        raise InputError(msg)
    y = y / ny
    return pose_matrix(np.column_stack([np.cross(y, z), y, z]), position)


def approach_offset(pose: ArrayLike, mm: float) -> NDArray[np.float64]:
    """``pose`` moved ``mm`` back along its own z (positive ``mm``: away from the part, towards the hand)."""
    m = np.array(pose, dtype=np.float64)
    m[:3, 3] -= mm * m[:3, 2]
    return m


def flange_pose(tcp: ArrayLike, tcp_offset_mm: float) -> NDArray[np.float64]:
    """The flange's pose for a TCP pose: ``tcp_offset_mm`` behind it along tool z, the same axes."""
    return approach_offset(tcp, tcp_offset_mm)

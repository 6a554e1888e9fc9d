"""Length units of part files: the scale to millimetres and the unit a mesh's size suggests."""

from __future__ import annotations

import math
import warnings
from typing import Literal

from binpick.errors import InputError

__all__ = ["UNITS", "Units", "UnitsWarning", "check_size", "likely_unit", "unit_scale"]

Units = Literal["mm", "cm", "m", "inch"]
UNITS: dict[str, float] = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "inch": 25.4}
PLAUSIBLE_MM = (2.0, 2000.0)  # a part a parallel-jaw gripper picks is between these sizes across
_TYPICAL_MM = 50.0


class UnitsWarning(UserWarning):
    """A mesh's size suggests its file is in another unit than the one it was read in."""


def unit_scale(units: str) -> float:
    """Millimetres per file unit (``'mm'``, ``'cm'``, ``'m'`` or ``'inch'``).

    Raises
    ------
    InputError
        Unknown unit.
    """
    if units not in UNITS:
        msg = f"unknown length unit {units!r}; use one of {', '.join(UNITS)}"
        raise InputError(msg)
    return UNITS[units]


def likely_unit(size: float) -> str | None:
    """The unit in which a part ``size`` file units across is of a plausible size (2 mm to 2 m).

    Among the units that put it in range, the one nearest (in ratio) to a typical 50 mm part; None when
    no unit does.

    Examples
    --------
    >>> likely_unit(0.034), likely_unit(1.34), likely_unit(34.0)
    ('m', 'inch', 'mm')
    """
    lo, hi = PLAUSIBLE_MM
    fits = {u: size * f for u, f in UNITS.items() if lo <= size * f <= hi}
    if not fits:
        return None
    return min(fits, key=lambda u: abs(math.log(fits[u] / _TYPICAL_MM)))


def check_size(size_mm: float, units: str, *, name: str = "mesh") -> str | None:
    """Warn (:class:`UnitsWarning`) when a part ``size_mm`` across is under 2 mm or over 2 m.

    Returns the likely unit named in the warning, or None when the size is plausible.
    """
    lo, hi = PLAUSIBLE_MM
    if lo <= size_mm <= hi:
        return None
    raw = size_mm / unit_scale(units)
    guess = likely_unit(raw)
    hint = f"it is likely in {guess}: pass --units {guess} (units={guess!r})" if guess else "check its unit"
    msg = f"{name} is {size_mm:.4g} mm across read in {units}, outside {lo:g} mm to {hi / 1000:g} m; {hint}"
    warnings.warn(msg, UnitsWarning, stacklevel=3)
    return guess

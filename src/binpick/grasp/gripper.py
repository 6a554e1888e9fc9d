"""The parallel-jaw gripper (Ikeuchi et al. 1986, sec. 3, Fig. 11)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from binpick.errors import InputError

__all__ = ["Gripper"]


@dataclass(frozen=True)
class Gripper:
    """A pair of parallel rectangular jaws.

    The fingers close along the *closing direction* (the paper's gripper normal direction), move along
    the *approach direction*, and are ``finger_width`` broad along the third axis.

    Attributes
    ----------
    finger_width : float
        Breadth of a finger across the closing direction and the approach, mm.
    finger_thickness : float
        Size of a finger along the closing direction, mm.
    finger_length : float
        How far a finger reaches past the hand along the approach, mm. Also the reach of the clearance
        test: obstacles more than this far below the fingertips count as that far.
    min_opening : float
        The smallest distance the jaws can close to, mm; narrower grasps slip through.
    max_opening : float
        The widest the jaws can open, mm. A grasp needs ``width + 2 * clearance_margin <= max_opening``.
    clearance_margin : float
        Gap kept between each finger and its contact point during the approach, mm: the inner faces of
        the fingers come down ``clearance_margin`` outside the grasp points and close afterwards.

    Notes
    -----
    The defaults fit the paper's doughnut (R = 30, r = 10 mm): the class 2 grasp across the 20 mm tube
    needs 28 mm of opening, within ``max_opening`` = 50 mm; the class 1 grasp across the 80 mm outer
    diameter does not fit. The fingers are narrow enough (10 mm) that the inner one fits, with its
    margin, inside the 40 mm hole.

    Examples
    --------
    >>> g = Gripper()
    >>> g.fits(20.0), g.fits(80.0)
    (True, False)
    """

    finger_width: float = 10.0
    finger_thickness: float = 6.0
    finger_length: float = 40.0
    min_opening: float = 2.0
    max_opening: float = 50.0
    clearance_margin: float = 4.0

    def __post_init__(self) -> None:
        for name in ("finger_width", "finger_thickness", "finger_length", "max_opening"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                msg = f"Gripper.{name} must be a positive length in mm, got {v}"
                raise InputError(msg)
        for name in ("min_opening", "clearance_margin"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                msg = f"Gripper.{name} must be a non-negative length in mm, got {v}"
                raise InputError(msg)
        if self.min_opening + 2 * self.clearance_margin > self.max_opening:
            msg = (
                f"Gripper opening range is empty: min_opening {self.min_opening} + 2 x clearance_margin "
                f"{self.clearance_margin} exceeds max_opening {self.max_opening}; widen max_opening"
            )
            raise InputError(msg)

    def fits(self, width: float | np.ndarray) -> np.ndarray | bool:
        """Whether a part ``width`` mm across the contacts can be grasped (scalar or array)."""
        w = np.asarray(width, dtype=np.float64)
        ok = (w >= self.min_opening) & (w + 2 * self.clearance_margin <= self.max_opening)
        return bool(ok) if ok.ndim == 0 else ok

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

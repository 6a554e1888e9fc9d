"""Exception types. Every message says what was wrong and how to fix it."""

from __future__ import annotations


class BinpickError(Exception):
    """Base class of every error binpick raises on purpose."""


class InputError(BinpickError, ValueError):
    """An array argument has the wrong shape, dtype or values (NaN, all black, ...)."""


class MeshError(BinpickError, ValueError):
    """A part mesh cannot be used: not watertight, degenerate, unreadable."""


class BundleError(BinpickError, ValueError):
    """A scene bundle is missing a part, is inconsistent, or has an unknown schema version."""


class CalibrationError(BinpickError, ValueError):
    """A calibration set cannot be used (no sphere found, too few plates, ...)."""


class SimulationError(BinpickError, RuntimeError):
    """The physics or rendering engine could not produce what was asked."""

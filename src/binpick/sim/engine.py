"""MuJoCo, loaded once with an OpenGL backend that works on the machine."""

from __future__ import annotations

import os
import sys
from types import ModuleType

__all__ = ["load_mujoco"]


def load_mujoco() -> ModuleType:
    """Import MuJoCo, choosing EGL for its offscreen renderer on a machine without a display.

    MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, so the choice is made here, just before
    that import; a value the user set is never changed, and nothing is set once MuJoCo is loaded.
    """
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY") and "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = "egl"
    import mujoco

    return mujoco

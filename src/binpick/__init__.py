"""binpick: vision-guided bin picking after Ikeuchi, Nishihara, Horn, Sobalvarro and Nagata (1986).

Subpackages follow the paper's data flow (docs/architecture.md): ``photometric`` → ``segment`` → ``egi`` for the
attitude, ``prism`` for the elevation map, ``grasp`` for the collision-free grasp, ``pipeline`` wiring
them, ``sim`` making scenes with ground truth and executing picks, ``io`` for bundles.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_SUBPACKAGES = (
    "bench",
    "cli",
    "egi",
    "eval",
    "geometry",
    "grasp",
    "io",
    "objects",
    "photometric",
    "pipeline",
    "prism",
    "report",
    "segment",
    "sim",
)
__all__ = ["__version__", *_SUBPACKAGES]


def __getattr__(name: str) -> Any:
    # Subpackages load on first use so that `import binpick` stays fast and never pulls in MuJoCo or
    # Mitsuba for a user who only wants photometric stereo.
    if name in _SUBPACKAGES:
        return import_module(f"binpick.{name}")
    msg = f"module 'binpick' has no attribute {name!r}"
    raise AttributeError(msg)

"""The user cache folder (rendered default scene, convex decompositions, EGI prototype tables, legal grasps,
distance grids)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["SCENE_VERSION", "cache_dir"]

# the rendered scenes the cache holds (the demo's, the benchmarks'): bump when the simulator's images
# change, so that they are rendered again
SCENE_VERSION = 2


def cache_dir(*parts: str) -> Path:
    """``$BINPICK_CACHE`` or ``$XDG_CACHE_HOME/binpick`` (default ``~/.cache/binpick``), plus ``parts``; created."""
    root = os.environ.get("BINPICK_CACHE") or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "binpick"
    path = Path(root).joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path

"""The user cache folder (rendered default scene, convex decompositions, EGI prototype tables)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir(*parts: str) -> Path:
    """``$BINPICK_CACHE`` or ``$XDG_CACHE_HOME/binpick`` (default ``~/.cache/binpick``), plus ``parts``; created."""
    root = os.environ.get("BINPICK_CACHE") or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "binpick"
    path = Path(root).joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path

"""The user cache folder (rendered default scene, convex decompositions, EGI prototype tables, legal grasps,
distance grids)."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["SCENE_VERSION", "cache_dir", "save_npz", "save_text"]

log = logging.getLogger(__name__)

# the rendered scenes the cache holds (the demo's, the benchmarks'): bump when the simulator's images
# change, so that they are rendered again
SCENE_VERSION = 2


def cache_dir(*parts: str) -> Path:
    """``$BINPICK_CACHE`` or ``$XDG_CACHE_HOME/binpick`` (default ``~/.cache/binpick``), plus ``parts``; created."""
    root = os.environ.get("BINPICK_CACHE") or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "binpick"
    path = Path(root).joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def _save(path: Path, write: Callable[[Path], None]) -> bool:
    # written beside the file (the process's own name) and renamed into place, so that a reader, or another
    # process writing the same entry, never sees half a file; a cache that cannot be written costs the next
    # process the work again, not this one its answer
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        write(tmp)
        tmp.replace(path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        log.warning("could not write the cache entry %s (%s); it will be made again next time", path, e)
        return False
    return True


def save_npz(path: Path, arrays: Mapping[str, ArrayLike], *, compressed: bool = False) -> bool:
    """Write ``arrays`` to the cache entry ``path`` (``.npz``) whole or not at all; False when the disk
    refused (logged)."""
    return _save(path, lambda tmp: (np.savez_compressed if compressed else np.savez)(tmp, **arrays))


def save_text(path: Path, text: str) -> bool:
    """Write ``text`` to the cache entry ``path`` whole or not at all; False when the disk refused (logged)."""
    return _save(path, lambda tmp: tmp.write_text(text))

"""Where the benchmarks find the real data sets they measure on (DiLiGenT, Middlebury).

The data is not part of binpick: its folder is named by ``binpick bench --data DIR`` or the
``BINPICK_DATA`` environment variable, and defaults to ``../shared/data`` beside the working directory
(the layout of a development checkout).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DATA_VARIABLE", "data_root", "find_data", "missing_note"]

DATA_VARIABLE = "BINPICK_DATA"


def data_root() -> Path:
    """The folder of the real data sets: ``$BINPICK_DATA``, else ``../shared/data`` from the working directory."""
    env = os.environ.get(DATA_VARIABLE)
    return Path(env) if env else Path.cwd().parent / "shared" / "data"


def find_data(name: str, *, needs: tuple[str, ...] = ()) -> Path | None:
    """``data_root() / name`` when it is a folder holding every entry of ``needs``, else None."""
    folder = data_root() / name
    if folder.is_dir() and all((folder / n).exists() for n in needs):
        return folder
    return None


def missing_note(name: str) -> str:
    """A one-line note for a benchmark case skipped because its data set is missing."""
    return (
        f"note: {name} not found in {data_root()}; its cases are skipped "
        f"(point {DATA_VARIABLE} or 'binpick bench --data DIR' at the folder that holds it)"
    )

"""The picks a service answered: the last few in memory (for their reports), every result on disk if asked.

A pick's id is 16 hex digits; nothing else names a file. On disk (``--data DIR``) each result is
``DIR/picks/<id>.json``, written beside its final name and renamed into place, so a failed write leaves
nothing half-written.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from binpick.io.atomic import write_json_atomic
from binpick.service.errors import RequestError

__all__ = ["ID_PATTERN", "PickStore", "StoredPick", "new_id"]

ID_PATTERN = re.compile(r"[0-9a-f]{16}")


def new_id() -> str:
    """A fresh pick id: 16 random hex digits."""
    return secrets.token_hex(8)


def check_id(pick_id: str) -> str:
    """``pick_id`` when it is a pick id, else a 404 (so that no path a client writes reaches the disk)."""
    if not ID_PATTERN.fullmatch(pick_id):
        msg = f"no pick {pick_id[:40]!r}: pick ids are 16 hex digits, as POST /pick answered"
        raise RequestError(404, msg)
    return pick_id


@dataclass
class StoredPick:
    """One answered pick: its JSON answer, and while kept in memory its result and scene for the report."""

    answer: dict
    result: Any = None
    scene: Any = None


class PickStore:
    """Recent picks by id.

    Parameters
    ----------
    keep : int
        Picks kept in memory with their maps (each a few MB at 640 x 480); older ones are dropped.
    data_dir : path-like, optional
        Where every answer is also written, as ``picks/<id>.json``.
    """

    def __init__(self, keep: int = 16, data_dir: str | os.PathLike | None = None) -> None:
        self.keep = max(0, keep)
        self._items: OrderedDict[str, StoredPick] = OrderedDict()
        self._lock = threading.Lock()
        self.root = Path(data_dir).resolve() / "picks" if data_dir is not None else None
        if self.root is not None:
            self.root.mkdir(parents=True, exist_ok=True)

    def put(self, pick_id: str, answer: dict, *, result: Any = None, scene: Any = None) -> None:
        """Keep a pick (and write its answer when the store has a folder)."""
        check_id(pick_id)
        if self.root is not None:
            self._write(pick_id, answer)
        with self._lock:
            self._items[pick_id] = StoredPick(answer, result, scene)
            while len(self._items) > self.keep:
                self._items.popitem(last=False)

    def get(self, pick_id: str) -> StoredPick:
        """The pick of ``pick_id``: from memory, else its answer from the folder (no maps then).

        Raises
        ------
        RequestError
            404 when the id is malformed or unknown.
        """
        check_id(pick_id)
        with self._lock:
            item = self._items.get(pick_id)
        if item is not None:
            return item
        path = self._path(pick_id)
        if path is not None and path.is_file():
            return StoredPick(json.loads(path.read_text(encoding="utf-8")))
        msg = f"no pick {pick_id}: this server has not answered it, or no longer keeps it"
        raise RequestError(404, msg)

    def _path(self, pick_id: str) -> Path | None:
        if self.root is None:
            return None
        path = (self.root / f"{check_id(pick_id)}.json").resolve()
        if not path.is_relative_to(self.root):  # the id's pattern allows no separator; checked again here
            msg = f"no pick {pick_id}"
            raise RequestError(404, msg)
        return path

    def _write(self, pick_id: str, answer: dict) -> None:
        path = self._path(pick_id)
        assert path is not None
        write_json_atomic(path, answer)

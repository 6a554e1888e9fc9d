"""Progress display for long commands (a tqdm bar on stderr)."""

from __future__ import annotations

from collections.abc import Callable

from tqdm import tqdm

__all__ = ["bar"]


def bar(total: int, desc: str) -> tuple[Callable[[str], None], Callable[[], None]]:
    """A progress callback taking a label, and a function that closes the bar."""
    t = tqdm(total=total, desc=desc, unit="img", leave=False, dynamic_ncols=True)

    def tick(label: str) -> None:
        t.set_postfix_str(label, refresh=False)
        t.update(1)

    return tick, t.close

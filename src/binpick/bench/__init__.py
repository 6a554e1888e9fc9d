"""Benchmarks: binpick beside its peers in the same run (docs/architecture.md, Benchmarks).

Each benchmark is a module ``binpick.bench.<name>`` with a function
``records(*, quick: bool = False) -> Iterator[dict]`` yielding one figure per record:
``{"bench", "case", "method", "metric", "value"}``. Metric names end in their unit.
"""

from __future__ import annotations

from collections.abc import Iterator
from importlib import import_module

from binpick.errors import InputError

__all__ = ["NAMES", "format_table", "record", "run"]

NAMES = ("photometric", "stereo", "egi", "catalogue", "grasp", "pipeline", "serve")


def record(bench: str, case: str, method: str, metric: str, value: float) -> dict:
    """One benchmark figure in the format of docs/architecture.md."""
    return {"bench": bench, "case": case, "method": method, "metric": metric, "value": float(value)}


def run(name: str, *, quick: bool = False) -> Iterator[dict]:
    """Run benchmark ``name`` and yield its records."""
    if name not in NAMES:
        msg = f"unknown benchmark {name!r}; choose one of {', '.join(NAMES)}"
        raise InputError(msg)
    try:
        mod = import_module(f"binpick.bench.{name}")
    except ModuleNotFoundError as e:
        if e.name == f"binpick.bench.{name}":
            msg = f"benchmark {name!r} is not built yet"
            raise InputError(msg) from None
        raise
    yield from mod.records(quick=quick)


def format_table(records: list[dict]) -> str:
    """The records as a plain-text table, one row per (case, metric), one column per method."""
    methods = list(dict.fromkeys(r["method"] for r in records))
    rows: dict[tuple[str, str], dict[str, float]] = {}
    for r in records:
        rows.setdefault((r["case"], r["metric"]), {})[r["method"]] = r["value"]
    head = ["case", "metric", *methods]
    body = [[c, m, *(f"{v[k]:.4g}" if k in v else "" for k in methods)] for (c, m), v in rows.items()]
    widths = [max(len(str(x)) for x in col) for col in zip(head, *body, strict=True)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths, strict=True))  # noqa: E731
    return "\n".join([line(head), line(["-" * w for w in widths]), *map(line, body)])

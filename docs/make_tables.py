"""The README's benchmark tables, made from the records in docs/bench/*.jsonl.

Each table sits in README.md between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->``; this script
rewrites what is between them from the records, so a table cannot drift from its record file:

    .venv/bin/python docs/make_tables.py          # rewrite the tables in README.md
    .venv/bin/python docs/make_tables.py --check  # exit 1, naming the table, if one is stale (a test runs this)

A row whose records are all absent is left out; so is a column no row has a figure for.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

DOCS = Path(__file__).resolve().parent
README = DOCS.parent / "README.md"


@dataclass(frozen=True)
class Table:
    """One README table: rows of (case, metric), a column a method."""

    records: str
    rows: tuple[tuple[str, str], ...]
    methods: tuple[tuple[str, str], ...]


def _rows(cases: tuple[str, ...], metrics: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    return tuple((c, m) for c in cases for m in metrics)


TABLES: dict[str, Table] = {
    "photometric": Table(
        "photometric.jsonl",
        _rows(("sim/realistic/matte", "sim/realistic/glossy", "sim/matte", "sim/glossy"), ("median_deg", "valid_pct"))
        + _rows(("diligent/cat", "diligent/ball"), ("mean_deg", "valid_pct"))
        + _rows(("speed/640x480",), ("mpx_per_s",))
        + _rows(("detail/640x480",), ("seconds",)),
        (("table", "lookup table"), ("least_squares", "least squares")),
    ),
    "stereo": Table(
        "stereo.jsonl",
        _rows(("middlebury/tsukuba", "middlebury/venus"), ("bad2_pct", "time_ratio_sgbm"))
        + _rows(("sim/pile", "sim/pile/dots"), ("bad2_pct", "height_median_mm", "time_ratio_sgbm"))
        + _rows(("sim/pile/speckle", "sim/pile/none"), ("bad2_pct", "height_median_mm"))
        + _rows(("speed/640x480/d128",), ("bad2_pct", "time_ratio_sgbm")),
        (
            ("prism", "semi-global"),
            ("prism_bin", "semi-global, bin known (the pipeline's)"),
            ("prism_rounds", "rounds"),
            ("prism_rounds_bin", "rounds, bin known"),
            ("opencv_bm", "OpenCV BM"),
            ("opencv_sgbm", "OpenCV SGBM"),
        ),
    ),
    "egi": Table(
        "egi.jsonl",
        _rows(("sim/single", "sim/pile"), ("median_deg", "p90_deg", "seconds")),
        (("constrained", "constrained match"), ("brute_force", "brute force")),
    ),
    "pipeline": Table(
        "pipeline.jsonl",
        _rows(("sim/640x480/latency",), ("seconds", "latency_ratio_bm"))
        + _rows(("sim/pile",), ("attitude_median_deg", "position_median_mm", "pick_success_pct")),
        (("concurrent", "branches concurrent"), ("sequential", "sequential (the default)"), ("binpick", "binpick")),
    ),
}

_UNITS = {"_pct": " %", "_deg": "°", "_mm": " mm", "seconds": " s"}


def _fmt(metric: str, value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    if metric == "seconds":
        return f"{value * 1000:.1f} ms" if value < 1 else f"{value:.2f} s"
    if metric == "mpx_per_s":
        return f"{value:.0f} Mpx/s"
    for suffix, unit in _UNITS.items():
        if metric.endswith(suffix):
            return f"{value:.1f}{unit}" if suffix == "_pct" else f"{value:.2f}{unit}"
    return f"{value:.2f}"


def _read(path: Path) -> dict[tuple[str, str, str], float | None]:
    out: dict[tuple[str, str, str], float | None] = {}
    if not path.is_file():
        return out
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            out[(r["case"], r["method"], r["metric"])] = r["value"]  # the last record of a figure wins
    return out


def render(name: str) -> str:
    """The markdown of one table, from its record file."""
    spec = TABLES[name]
    recs = _read(DOCS / "bench" / spec.records)
    rows = [(c, m) for c, m in spec.rows if any((c, meth, m) in recs for meth, _ in spec.methods)]
    methods = [(k, label) for k, label in spec.methods if any((c, k, m) in recs for c, m in rows)]
    head = "| case | figure | " + " | ".join(label for _, label in methods) + " |"
    lines = [head, "|" + " --- |" * (2 + len(methods))]
    for c, m in rows:
        cells = [_fmt(m, recs[(c, k, m)]) if (c, k, m) in recs else "" for k, _ in methods]
        lines.append(f"| `{c}` | {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def rewrite(text: str) -> str:
    """``text`` with every marked table made anew."""
    for name in TABLES:
        pattern = re.compile(rf"(<!-- table:{name} -->\n).*?(<!-- /table:{name} -->)", re.S)
        text = pattern.sub(lambda m, n=name: m.group(1) + render(n) + "\n" + m.group(2), text)
    return text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="only check that README.md's tables are current")
    args = p.parse_args(argv)
    old = README.read_text(encoding="utf-8")
    new = rewrite(old)
    if args.check:
        if new != old:
            stale = [n for n in TABLES if f"<!-- table:{n} -->" in old and render(n) not in old]
            print(
                f"README.md tables are stale ({', '.join(stale) or 'layout'}): run docs/make_tables.py", file=sys.stderr
            )
            return 1
        return 0
    if new != old:
        README.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())

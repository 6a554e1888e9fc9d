"""``binpick bench NAME``: binpick beside its peers, one figure per line."""

from __future__ import annotations

import argparse
import json
import math
import sys

from binpick import bench


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="measure speed and accuracy beside peers (OpenCV, least squares, brute force)",
        description="Run a benchmark; every figure is measured in this run, beside its peer.",
        epilog="examples:\n  binpick bench stereo --json\n  binpick bench photometric --quick",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("name", choices=bench.NAMES, help="which stage to measure")
    p.add_argument("--json", action="store_true", help="one JSON object per line (DESIGN.md format)")
    p.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rows = []
    for r in bench.run(args.name, quick=args.quick):
        if args.json:
            # a method that measured nothing has no figure: JSON null, not the non-standard NaN
            value = r["value"] if math.isfinite(r["value"]) else None
            print(json.dumps({**r, "value": value}), flush=True)
        rows.append(r)
    if not args.json:
        print(bench.format_table(rows))
    sys.stdout.flush()
    return 0

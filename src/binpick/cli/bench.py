"""``binpick bench NAME``: binpick beside its peers, one figure per line."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from binpick import bench
from binpick.bench.data import DATA_VARIABLE
from binpick.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="measure speed and accuracy beside peers (OpenCV, least squares, brute force)",
        description="Run a benchmark; every figure is measured in this run, beside its peer.",
        epilog="examples:\n  binpick bench stereo --json\n  binpick bench photometric --quick",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("name", choices=bench.NAMES, help="which stage to measure")
    p.add_argument("--json", action="store_true", help="one JSON object per line (docs/architecture.md, Benchmarks)")
    p.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    p.add_argument(
        "--data",
        type=Path,
        help="folder holding the real data sets (diligent/, middlebury2001/); default $BINPICK_DATA, "
        "else ../shared/data",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.data is not None:
        if not args.data.is_dir():
            msg = f"--data {args.data} is not a folder; give the folder that holds diligent/ and middlebury2001/"
            raise InputError(msg)
        os.environ[DATA_VARIABLE] = str(args.data)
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

"""The ``binpick`` command. Each subcommand lives in its own module with ``add_parser`` and ``run``."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from importlib import import_module

from binpick import __version__
from binpick._allocator import DISABLE_VARIABLE, keep_freed_memory
from binpick.errors import BinpickError

__all__ = ["main"]

# subcommand -> module; the module defines add_parser(subparsers) and run(args) -> int
COMMANDS = {
    "demo": "binpick.cli.demo",
    "sim": "binpick.cli.sim",
    "run": "binpick.cli.run",
    "calibrate": "binpick.cli.calibrate",
    "bundle": "binpick.cli.bundle",
    "eval": "binpick.cli.evaluate",
    "bench": "binpick.cli.bench",
    "config": "binpick.cli.config",
    "serve": "binpick.cli.serve",
    "pick": "binpick.cli.pick",
}

EPILOG = """examples:
  binpick demo                          the whole pipeline on the built-in scene, with a report
  binpick sim --seed 3 --objects 10 --out scene3
  binpick bench stereo --json
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="binpick",
        description="Vision-guided bin picking after Ikeuchi, Nishihara, Horn, Sobalvarro and Nagata (1986).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"binpick {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for modname in COMMANDS.values():
        try:
            mod = import_module(modname)
        except ModuleNotFoundError as e:
            if e.name != modname:
                raise
            continue
        mod.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s")
    if args.command is None:
        parser.print_help()
        return 2
    if not os.environ.get(DISABLE_VARIABLE):
        keep_freed_memory()  # the matchers' large temporaries are reused, not faulted in again (binpick._allocator)
    try:
        return int(args.func(args) or 0)
    except BinpickError as e:
        print(f"binpick {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"binpick {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

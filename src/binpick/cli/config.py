"""``binpick config --print``: the pipeline options with their defaults, as TOML."""

from __future__ import annotations

import argparse

from binpick.pipeline.config import Config


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "config",
        help="show the pipeline options and their defaults (TOML)",
        description="Print the pipeline configuration as TOML; save it, edit it, and pass it with --config.",
        epilog="examples:\n  binpick config --print > binpick.toml\n  binpick run scene0 --config binpick.toml",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--print", action="store_true", dest="print_", help="print the defaults as TOML")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(Config().to_toml(), end="")
    return 0

"""Every pipeline option as a flag (``--grasp.strategy simple``), generated from :class:`Config`."""

from __future__ import annotations

import argparse
import dataclasses
import typing
from pathlib import Path

from binpick.pipeline.config import Config, choices, load_config, option_doc

__all__ = ["add_config_arguments", "config_from_args"]


def _walk(cls: type, prefix: str = ""):
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        name = f"{prefix}{f.name}"
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        if dataclasses.is_dataclass(default):
            yield from _walk(type(default), f"{name}.")
        else:
            yield name, hints[f.name], default, option_doc(f), choices(cls, f.name)


def _scalar(t: object) -> type:
    args = [a for a in typing.get_args(t) if a is not type(None)]
    return args[0] if args else t  # type: ignore[return-value]


def add_config_arguments(p: argparse.ArgumentParser, *, skip: tuple[str, ...] = ()) -> None:
    """``--config FILE`` and one flag per option (but ``skip``); flags override the file."""
    g = p.add_argument_group("pipeline options (binpick config --print shows them with their defaults)")
    g.add_argument("--config", type=Path, help="TOML file of options")
    for name, t, default, doc, allowed in _walk(Config):
        if name in skip:
            continue
        # argparse %-formats help strings: a literal percent sign must be doubled
        help_text = f"{doc} (default: {default})".replace("%", "%%")
        if allowed is not None:
            g.add_argument(f"--{name}", dest=name, choices=allowed, default=None, help=help_text)
            continue
        kind = _scalar(t)
        if kind is bool:
            g.add_argument(f"--{name}", dest=name, action=argparse.BooleanOptionalAction, default=None, help=help_text)
        else:
            g.add_argument(
                f"--{name}", dest=name, type=kind, default=None, metavar=kind.__name__.upper(), help=help_text
            )


def config_from_args(args: argparse.Namespace) -> Config:
    cfg = load_config(getattr(args, "config", None))
    overrides = {name: getattr(args, name) for name, *_ in _walk(Config) if getattr(args, name, None) is not None}
    return cfg.replace(**overrides) if overrides else cfg

"""``binpick eval``: generation → pipeline → execution over many scenes, as tasks on Dask."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from binpick.errors import InputError


def _ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        msg = f"expected a comma list of integers, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None


def _options(pairs: list[str]) -> dict:
    """``['segment.max_targets=1']`` -> ``{'segment.max_targets': 1}``, values typed as the defaults are."""
    from binpick.pipeline import Config

    out: dict = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep:
            msg = f"--set takes OPTION=VALUE, got {pair!r}"
            raise InputError(msg)
        node: object = Config()
        for part in key.split("."):
            if not hasattr(node, part):
                msg = f"unknown option {key!r}; see 'binpick config --print'"
                raise InputError(msg)
            node = getattr(node, part)
        kind = type(node) if node is not None else int
        out[key] = text.lower() in ("1", "true", "yes") if kind is bool else kind(text)
    Config().replace(**out)  # refuse bad values before any scene is rendered
    return out


def rig_options(pairs: list[str]) -> tuple[dict, list[str]]:
    """``rig.NAME=VALUE`` pairs as :class:`~binpick.sim.RigSettings` overrides (typed as the defaults are),
    and the other pairs, untouched."""
    from binpick.sim import RigSettings

    defaults = RigSettings().to_dict()
    rig: dict = {}
    rest = []
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not key.startswith("rig."):
            rest.append(pair)
            continue
        name = key[4:]
        if not sep or name not in defaults or isinstance(defaults[name], list | dict):
            msg = f"--set {pair!r}: rig options take rig.NAME=VALUE with NAME a scalar field of binpick.sim.RigSettings"
            raise InputError(msg)
        kind = type(defaults[name])
        rig[name] = text.lower() in ("1", "true", "yes") if kind is bool else kind(text)
    if rig:
        RigSettings.from_dict({**defaults, **rig})  # refuse bad values before any scene is rendered
    return rig, rest


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="evaluate strategies over many simulated piles on Dask (resumable)",
        description="For every scene: render a pile, run the pipeline with each strategy, execute each grasp in "
        "MuJoCo. Scenes run as tasks on a Dask LocalCluster (one worker per core) or an existing scheduler; "
        "rows are appended to OUT/results.csv as scenes finish, so running the command again resumes "
        "(a folder made with other options, rendering or binpick defaults is refused).",
        epilog="examples:\n  binpick eval --scenes 20 --objects 10 --out eval10\n"
        "  binpick eval --scenes 200 --objects 5,10,15 --strategy simple,ring2d,ring3d --out eval\n"
        "  binpick eval --scenes 50 --scheduler tcp://10.0.0.5:8786 --out eval\n"
        "  binpick eval --scenes 4 --strategy ring3d --set rig.projector=dots --out eval_dots",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scenes", type=int, default=20, help="scenes per pile size (default 20)")
    p.add_argument("--objects", type=_ints, default=[10], help="pile sizes, comma list (default 10)")
    p.add_argument("--strategy", default="simple,ring2d,ring3d", help="strategies, comma list")
    p.add_argument("--model", default="torus", help="part model of the piles (default torus)")
    p.add_argument("--width", type=int, default=640, help="image width, px (default 640)")
    p.add_argument("--height", type=int, default=480, help="image height, px (default 480)")
    p.add_argument("--spp", type=int, default=16, help="samples per pixel (default 16)")
    p.add_argument(
        "--first-seed", type=int, default=0, help="seed of the first pile; piles take seeds upwards (default 0)"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="OPTION=VALUE",
        help="a pipeline option for every scene, e.g. --set segment.max_targets=1, or a simulator one, "
        "e.g. --set rig.projector=dots (repeatable)",
    )
    p.add_argument("--scheduler", help="address of a running Dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, help="LocalCluster workers (default: one per core)")
    p.add_argument(
        "--clear",
        action="store_true",
        help=(
            "clear each bin instead: pick, remove, re-image, replan (first strategy); clearing rate in "
            "OUT/clearing.csv, every attempt and why it failed in OUT/clearing_attempts.csv"
        ),
    )
    p.add_argument("--out", type=Path, required=True, help="output folder (results.csv, summary, plots)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from binpick.eval import EvalSpec, run_eval
    from binpick.eval.summary import load, summarise, summary_markdown, write_plots
    from binpick.grasp import STRATEGIES

    strategies = tuple(s.strip() for s in args.strategy.split(",") if s.strip())
    bad = [s for s in strategies if s not in STRATEGIES]
    if bad or not strategies:
        msg = f"unknown strategy {bad}; choose from {', '.join(STRATEGIES)}"
        raise InputError(msg)
    rig, pipeline_options = rig_options(args.set)
    spec = EvalSpec(
        strategies=strategies,
        model=args.model,
        width=args.width,
        height=args.height,
        spp=args.spp,
        rig=rig,
        options=_options(pipeline_options),
    )
    bar = tqdm(desc="scenes", unit="scene", dynamic_ncols=True)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()

    try:
        results = run_eval(
            args.scenes,
            args.objects,
            args.out,
            spec,
            scheduler=args.scheduler,
            workers=args.workers,
            first_seed=args.first_seed,
            progress=progress,
            clearing=args.clear,
        )
    finally:
        bar.close()
    if args.clear:
        import pandas as pd

        df = pd.read_csv(results)
        ok = df[df["picked"].notna()] if "picked" in df else df.iloc[:0]
        rate = 100 * ok["picked"].sum() / max(ok["objects"].sum(), 1)
        text = (
            f"bin clearing, {args.strategy.split(',')[0]}: {int(ok['picked'].sum())} of "
            f"{int(ok['objects'].sum())} parts picked over {len(ok)} bins ({rate:.1f} %), "
            f"{ok['attempts'].sum() if len(ok) else 0} attempts (each in clearing_attempts.csv)"
        )
        (args.out / "clearing.md").write_text(text + "\n")
        print(text)
        return 0
    df = load(results)
    rows = summarise(df)
    table = summary_markdown(rows)
    (args.out / "summary.md").write_text(table + "\n")
    (args.out / "summary.json").write_text(json.dumps(rows, indent=1))
    write_plots(df, args.out)
    print(table)
    print(f"wrote {results}, summary.md, summary.json and plots in {args.out}", file=sys.stderr)
    return 0

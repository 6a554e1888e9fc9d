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
        if pair.startswith("rig."):  # a RigSettings field: see rig_options
            continue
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


def _replay_target(text: str) -> tuple[int, int | None]:
    seed, _, attempt = text.partition(":")
    try:
        return int(seed), (int(attempt) if attempt else None)
    except ValueError:
        msg = f"expected SEED or SEED:ATTEMPT (integers), got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
def rig_options(pairs: list[str]) -> dict:
    """The ``rig.FIELD=VALUE`` pairs of ``--set`` as RigSettings overrides (``binpick.cli.sim.rig_settings``)."""
    from binpick.cli.sim import rig_settings

    return rig_settings([p for p in pairs if p.startswith("rig.")])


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
        "  binpick eval --clear --scenes 20 --objects 10 --strategy ring3d --first-seed 7200 --out clear\n"
        "  binpick eval --clear --objects 10 --strategy ring3d --out clear --replay 7201:4\n"
        "  binpick eval --scenes 4 --strategy ring3d --set rig.preset=realistic --out eval-realistic\n"
        "  binpick eval --scenes 4 --strategy ring3d --set rig.projector=dots --out eval_dots\n"
        "  binpick eval --scenes 5 --objects 10 --strategy ring3d --calibrated --out eval-cal\n"
        "  binpick eval --clear --scenes 2 --objects 10 --strategy ring3d --calibrated --out clear-cal",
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
        help="a pipeline option for every scene, e.g. --set segment.max_targets=1, or a rig setting of the "
        "simulator, e.g. --set rig.preset=realistic or --set rig.projector=dots (repeatable)",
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
    p.add_argument(
        "--replay",
        type=_replay_target,
        metavar="SEED[:ATTEMPT]",
        help=(
            "with --clear: repeat one attempt of bin SEED of the clearing run in OUT (default its first failed "
            "attempt) from the pile recorded before it, and write its report to OUT/replay/SEED-ATTEMPT"
        ),
    )
    p.add_argument(
        "--calibrated",
        action="store_true",
        help=(
            "render each pile's ChArUco board sets, plan with the cameras calibrated from them and the robot "
            "base from its hand-eye views, and execute the grasp as the robot takes it (docs/calibration.md); "
            "with --clear, the cell is calibrated once from each bin's first view"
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
    spec = EvalSpec(
        strategies=strategies,
        model=args.model,
        width=args.width,
        height=args.height,
        spp=args.spp,
        options=_options(args.set),
        rig=rig_options(args.set),
        calibrated=args.calibrated,
    )
    if args.replay is not None:
        return _replay(args, spec, strategies[0])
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
        from binpick.eval.summary import clearing_figures

        f = clearing_figures(args.out)
        text = (
            f"bin clearing, {args.strategy.split(',')[0]}: {f['picked']} of {f['parts']} parts picked over "
            f"{f['bins']} bins ({f['cleared_pct']:.1f} %), {f['attempts']} attempts, {f['empty']} empty closes "
            f"({f['unexplained']} unexplained); each attempt and why it failed in clearing_attempts.csv"
        )
        (args.out / "clearing.md").write_text(text + "\n")
        print(text)
        return 0
    df = load(results)
    rows = summarise(df)
    table = summary_markdown(rows)
    if args.calibrated:
        table += (
            "\n\ncameras calibrated from each pile's rendered boards, the robot base from its hand-eye views "
            "(results.csv: cameras, robot_base, cal_*)"
        )
    (args.out / "summary.md").write_text(table + "\n")
    (args.out / "summary.json").write_text(json.dumps(rows, indent=1))
    write_plots(df, args.out)
    print(table)
    print(f"wrote {results}, summary.md, summary.json and plots in {args.out}", file=sys.stderr)
    return 0


def _replay(args: argparse.Namespace, spec, strategy: str) -> int:
    """``--replay SEED[:ATTEMPT]``: one attempt of a clearing run again, with its report."""
    from binpick.cli._output import summary, write_outputs
    from binpick.eval.runner import ATTEMPTS_FILE, CLEARING_FILE, read_rows, read_states
    from binpick.eval.scenario import clear_bin, replay, setup_key
    from binpick.io import save_bundle

    if not args.clear:
        msg = "--replay repeats an attempt of a clearing run: add --clear"
        raise InputError(msg)
    seed, attempt = args.replay
    objects = args.objects[0]
    bins = [r for r in read_rows(args.out / CLEARING_FILE) if int(r["seed"]) == seed and int(r["objects"]) == objects]
    states = read_states(args.out, seed, objects)
    if bins and bins[0].get("setup") != setup_key(spec):
        other = (
            f"bin {seed} in {args.out} was cleared with another setup ({bins[0].get('setup')}: other "
            "--model/--width/--height/--spp/--set options, or binpick's defaults changed)"
        )
        if not states:
            msg = f"{other} and its pile states are not kept; give the options of that run"
            raise InputError(msg)
        # the recorded pile is the truth of that moment whatever planned it: replaying it with today's
        # setup is how one checks that a change mends the attempt
        print(f"{other}; replaying its recorded pile with this setup", file=sys.stderr)
    tried = [r for r in read_rows(args.out / ATTEMPTS_FILE) if int(r["seed"]) == seed and int(r["objects"]) == objects]
    if attempt is None:
        attempt = next((int(r["attempt"]) for r in tried if r["lifted"] != "True"), 0)
    if not states:  # a bin not cleared here (or before pile states were kept): clear it up to the attempt
        print(f"bin {seed} has no pile states in {args.out}; clearing it up to attempt {attempt} first",
              file=sys.stderr)
        states = clear_bin(seed, objects, spec, strategy=strategy, stop_before=attempt)["states"]
    state = next((s for s in states if int(s["attempt"]) == attempt), None)
    if state is None:
        msg = f"bin {seed} had attempts 0-{len(states) - 1}, not {attempt}"
        raise InputError(msg)
    done = replay(seed, objects, spec, state, strategy=strategy)
    out = args.out / "replay" / f"{seed}-{attempt}"
    errors = {k[4:]: v for k, v in done.row.items() if k.startswith("err_")}
    done.result.errors = errors
    write_outputs(done.result, out, scene=done.scene, errors=errors, outcome=done.outcome)
    save_bundle(done.scene, out.with_name(out.name + "-bundle"), overwrite=True)
    print(summary(done.result, errors, done.outcome))
    keys = ("closing_section_mm", "closing_miss_mm", "moved_settle_mm", "moved_approach_mm", "between_fingers_mm")
    measured = ", ".join(f"{k} {done.row[k]:.1f}" for k in keys if k in done.row)
    if measured:
        print(f"  against the truth: {measured}")
    if done.row.get("why"):
        print(f"  why: {done.row['why']}")
    recorded = next((r for r in tried if int(r["attempt"]) == attempt), None)
    if recorded is not None and (recorded["lifted"] == "True") != bool(done.row["lifted"]):
        print(f"  the run recorded lifted={recorded['lifted']}: this machine or these versions differ", file=sys.stderr)
    print(f"wrote {out}/report.html and the attempt's bundle {out.name}-bundle", file=sys.stderr)
    return 0

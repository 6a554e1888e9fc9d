"""``binpick demo``: the whole pipeline on the built-in scene — ten doughnuts in a bin — with a report."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from binpick._cache import SCENE_VERSION
from binpick.cli._options import add_config_arguments, config_from_args
from binpick.cli.sim import add_rig_arguments, models, n_images, rig_kwargs
from binpick.errors import BinpickError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="the whole pipeline on the built-in scene, with a report",
        description="Build the default scene (rendered once, then cached), calibrate from its calibration sets, "
        "find a part and a collision-free grasp, print the result with its errors against ground truth, "
        "and write binpick-demo/ with report.html, result.json, elevation.ply and the figures.",
        epilog="examples:\n  binpick demo\n  binpick demo --fresh\n  binpick demo --seed 7 --grasp.strategy simple",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_rig_arguments(p)
    p.add_argument("--out", type=Path, default=Path("binpick-demo"), help="output folder (default binpick-demo)")
    p.add_argument("--fresh", action="store_true", help="render the scene again instead of using the cache")
    add_config_arguments(p, skip=("model",))  # the scene's --model is the part the pipeline looks for
    p.set_defaults(func=run)


def scene_key(args: argparse.Namespace) -> str:
    m = "+".join(models(args)).replace("/", "_")
    return (
        f"v{SCENE_VERSION}-seed{args.seed}-n{args.objects}-{m}-{args.width}x{args.height}-spp{args.spp}"
        f"-{args.material}-{args.bits}bit{'-clean' if args.no_noise else ''}"
    )


def cached_scene(args: argparse.Namespace, say) -> Path:
    """The demo scene's bundle in the user cache, rendered on first use (or with ``--fresh``)."""
    from binpick._cache import cache_dir
    from binpick.cli._progress import bar
    from binpick.io import save_bundle
    from binpick.sim import make_scene

    path = cache_dir("scenes") / scene_key(args)
    if path.is_dir() and (path / "scene.json").is_file() and not args.fresh:
        say(f"using the cached scene {path}")
        return path
    say(f"rendering the scene ({n_images()} images, once; cached in {path.parent})")
    tick, close = bar(n_images(), "rendering")
    try:
        scene = make_scene(args.seed, args.objects, models(args), progress=tick, **rig_kwargs(args))
    finally:
        close()
    save_bundle(scene, path, overwrite=True)
    return path


def run(args: argparse.Namespace) -> int:
    from binpick.cli._output import execute_if_simulated, summary, write_outputs
    from binpick.eval import pick_errors
    from binpick.io import load_bundle
    from binpick.pipeline import calibrate_photometric, calibrate_stereo, load_tables, table_paths
    from binpick.pipeline import run as run_pipeline

    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:5.1f} s] {msg}", file=sys.stderr, flush=True)

    cfg = config_from_args(args)
    bundle = cached_scene(args, say)
    scene = load_bundle(bundle)
    pp, sp = table_paths(bundle)
    tables = None
    if pp.is_file() and sp.is_file():
        try:
            tables, source = load_tables(bundle, scene, cfg)
        except BinpickError as e:  # tables cached by another binpick version: make them again
            say(f"the cached calibration cannot be used ({e})")
    if tables is None or tables.photometric.mode != cfg.photometric.mode:
        say("calibrating: the photometric lookup table from the sphere, the height tables from the plates")
        pp.parent.mkdir(exist_ok=True)
        calibrate_photometric(scene, cfg).save(pp)
        calibrate_stereo(scene).save(sp)
        tables, source = load_tables(bundle, scene, cfg)
    say("running the pipeline")
    result = run_pipeline(scene, cfg, tables=tables, progress=lambda stage: say(f"  {stage}"))
    result.calibration = source
    errors = pick_errors(result, scene)
    result.errors = errors
    outcome = None
    if result.ok:
        say("executing the grasp in MuJoCo")
        outcome = execute_if_simulated(result, scene)
    say(f"writing {args.out}/")
    write_outputs(result, args.out, scene=scene, errors=errors, outcome=outcome)
    print(
        f"binpick demo: {len(scene.parts)} {'+'.join(models(args))} parts in a bin, "
        f"{scene.cameras['photometric'].width}x{scene.cameras['photometric'].height}, seed {args.seed}"
    )
    print(summary(result, errors, outcome))
    print(f"report: {args.out / 'report.html'}   ({time.perf_counter() - t0:.1f} s in all)")
    return 0 if result.ok else 1

"""``binpick run BUNDLE``: the pipeline on a bundle — from real cameras or from ``binpick sim``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import get_args

from binpick.cli._options import add_config_arguments, config_from_args
from binpick.pipeline.config import PoseFormatName, RobotFrame


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="find a part and a collision-free grasp in a bundle",
        description="Run the whole pipeline (photometric stereo, PRISM stereo, segmentation, EGI attitude, grasp "
        "planning) on a scene bundle and write the result and a report. Uses BUNDLE/tables/ when "
        "'binpick calibrate' wrote them, else calibrates from the bundle's calibration sets; takes the cameras "
        "of BUNDLE/calibration.json ('binpick calibrate cameras') over scene.json's, and gives the grasp in the "
        "robot's base frame when it holds a hand-eye calibration (docs/calibration.md).",
        epilog="examples:\n  binpick run scene0\n  binpick run scene0 --out picks/scene0 --grasp.strategy ring2d\n"
        "  binpick run scene0 --config binpick.toml --json\n"
        "  binpick run cell0 --frame base --pose-format quaternion --robot.tcp_offset_mm 180",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bundle", type=Path, help="bundle folder (scene.json, images, optional truth.npz)")
    p.add_argument("--out", type=Path, help="output folder (default: <bundle>-pick)")
    p.add_argument("--json", action="store_true", help="print result.json to stdout instead of the summary")
    p.add_argument("--no-execute", action="store_true", help="do not carry a simulated bundle's grasp out in MuJoCo")
    p.add_argument(
        "--frame",
        dest="robot.frame",
        choices=get_args(RobotFrame),
        default=None,
        help="frame of the grasp's 'pose' in result.json (as --robot.frame)",
    )
    p.add_argument(
        "--pose-format",
        dest="robot.pose_format",
        choices=get_args(PoseFormatName),
        default=None,
        help="format of the grasp's 'pose' in result.json (as --robot.pose_format)",
    )
    add_config_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.cli._output import execute_if_simulated, summary, write_outputs
    from binpick.eval import pick_errors
    from binpick.io import load_bundle
    from binpick.pipeline import load_tables
    from binpick.pipeline import run as run_pipeline
    from binpick.pipeline.cameras import apply_calibration, load_calibration

    cfg = config_from_args(args)
    calibration = load_calibration(args.bundle)
    scene = apply_calibration(load_bundle(args.bundle), calibration)
    tables, source = load_tables(args.bundle, scene, cfg)
    result = run_pipeline(scene, cfg, tables=tables, calibration=calibration)
    result.calibration = source
    errors = pick_errors(result, scene) if scene.truth else {}
    result.errors = errors
    out = args.out or args.bundle.with_name(args.bundle.name + "-pick")
    outcome = None if args.no_execute else _execute(result, scene, calibration, execute_if_simulated)
    write_outputs(result, out, scene=scene, errors=errors, outcome=outcome)
    if args.json:
        print(result.to_json())
    else:
        print(summary(result, errors, outcome))
        print(f"wrote {out}/report.html, result.json, elevation.ply", file=sys.stderr)
    return 0 if result.ok else 1


def _execute(result, scene, calibration: dict | None, execute_if_simulated):
    """Carry a simulated bundle's grasp out; with a hand-eye calibration, as the robot takes it: given in
    the base frame calibration found, executed from where the base truly stands (the bundle's truth)."""
    robot = (calibration or {}).get("robot")
    true_base = scene.truth.get("calibration/world_from_base")
    if robot is None or true_base is None or not result.ok or not scene.parts or "bin" not in scene.meta:
        return execute_if_simulated(result, scene)
    from binpick.pipeline.robot import as_executed
    from binpick.sim import execute

    return execute(scene, as_executed(result.grasp.to_dict(), robot["world_from_base"], true_base), render=True)

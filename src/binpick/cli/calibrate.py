"""``binpick calibrate photometric|stereo BUNDLE``: write the tables that ``binpick run`` then uses."""

from __future__ import annotations

import argparse
from pathlib import Path

from binpick.cli._options import add_config_arguments, config_from_args


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="calibrate from a bundle's calibration sets; 'run' uses the tables",
        description="Build the photometric lookup table from the calibration sphere, or the PRISM height tables "
        "from the plate at known heights, and save them in BUNDLE/tables/.",
        epilog="examples:\n  binpick calibrate photometric scene0\n  binpick calibrate stereo scene0",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "what",
        choices=("photometric", "stereo"),
        help="which table: the photometric lookup table or the PRISM height tables",
    )
    p.add_argument("bundle", type=Path, help="bundle folder with the calibration sets (scene.json, images)")
    add_config_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.io import load_bundle
    from binpick.pipeline import calibrate_photometric, calibrate_stereo, table_paths

    scene = load_bundle(args.bundle)
    pp, sp = table_paths(args.bundle)
    pp.parent.mkdir(exist_ok=True)
    if args.what == "photometric":
        table = calibrate_photometric(scene, config_from_args(args))
        table.save(pp)
        print(
            f"wrote {pp}: lookup table {table.mode}, {table.nbytes / 1e6:.1f} MB, "
            f"{100 * table.filled_fraction:.0f}% cells filled"
        )
    else:
        heights = calibrate_stereo(scene)
        heights.save(sp)
        med = heights.residuals.get("median_mm", [])
        worst = max(med) if med else float("nan")
        print(
            f"wrote {sp}: height tables from {len(heights.plate_heights)} plates, "
            f"disparity {heights.disparity_range[0]:.1f}..{heights.disparity_range[1]:.1f} px, "
            f"worst plate median residual {worst:.3f} mm"
        )
    return 0

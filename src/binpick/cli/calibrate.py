"""``binpick calibrate photometric|stereo|cameras|hand-eye BUNDLE``: write the tables and the camera and
robot calibration that ``binpick run`` then uses."""

from __future__ import annotations

import argparse
from pathlib import Path

from binpick.cli._options import add_config_arguments, config_from_args

EPILOG = """examples:
  binpick calibrate photometric scene0     the lookup table from the calibration sphere
  binpick calibrate stereo scene0          the PRISM height tables from the plate at known heights
  binpick sim --boards --out cell0         a bundle with ChArUco board sets (docs/calibration.md)
  binpick calibrate cameras cell0          intrinsics, distortion, stereo extrinsics, world poses
  binpick calibrate hand-eye cell0         the robot base's pose in the world (after 'cameras')
"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="calibrate from a bundle's calibration sets; 'run' uses the results",
        description="Build the photometric lookup table from the calibration sphere, or the PRISM height tables "
        "from the plate at known heights (both saved in BUNDLE/tables/); or calibrate the cameras from "
        "ChArUco board views (intrinsics, distortion, stereo extrinsics, each camera's world pose from the "
        "board on the bin floor), or the robot base's world pose from views of the board on its flange "
        "(eye-to-hand); those two are saved in BUNDLE/calibration.json, which 'run' prefers over "
        "scene.json's cameras.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "what",
        choices=("photometric", "stereo", "cameras", "hand-eye"),
        help="photometric lookup table, PRISM height tables, cameras from the board, or hand-eye (robot base)",
    )
    p.add_argument("bundle", type=Path, help="bundle folder with the calibration sets (scene.json, images)")
    add_config_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.io import load_bundle

    scene = load_bundle(args.bundle)
    if args.what in ("cameras", "hand-eye"):
        return _cameras(args, scene)
    from binpick.pipeline import calibrate_photometric, calibrate_stereo, table_paths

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


def _cameras(args: argparse.Namespace, scene) -> int:
    from binpick.errors import CalibrationError
    from binpick.pipeline.cameras import (
        calibrate_cameras,
        calibrate_hand_eye,
        calibration_errors,
        calibration_path,
        load_calibration,
        write_calibration,
    )

    simulated = scene.meta.get("generator") == "binpick.sim"
    if args.what == "cameras":
        doc = calibrate_cameras(scene)
        path = write_calibration(args.bundle, doc)  # a robot part from older cameras is dropped with them
        print(f"wrote {path}:")
        for name, c in doc["cameras"].items():
            print(
                f"  {name}: f=({c['fx']:.2f}, {c['fy']:.2f}) px, c=({c['cx']:.2f}, {c['cy']:.2f}) px, "
                f"k1={c['distortion'][0]:+.4f}, RMS {c['rms_px']:.3f} px over {c['views']} views, "
                f"world pose RMS {c['world_rms_px']:.3f} px"
            )
        if "stereo" in doc:
            st = doc["stereo"]
            print(f"  stereo: baseline {st['baseline_mm']:.3f} mm, RMS {st['rms_px']:.3f} px over {st['views']} pairs")
    else:
        doc = load_calibration(args.bundle)
        if not doc or "cameras" not in doc:
            msg = f"{calibration_path(args.bundle)} is missing; run 'binpick calibrate cameras {args.bundle}' first"
            raise CalibrationError(msg)
        doc["robot"] = calibrate_hand_eye(scene, doc)
        path = write_calibration(args.bundle, doc)
        r = doc["robot"]
        t = r["world_from_base"]
        print(
            f"wrote {path}: robot base at ({t[0][3]:.2f}, {t[1][3]:.2f}, {t[2][3]:.2f}) mm in the world, "
            f"from {r['views']} views ({r['method']}); RMS {r['rms_px']:.3f} px, residuals "
            f"{r['position_residual_mm']:.3f} mm / {r['rotation_residual_deg']:.4f} deg"
        )
    if simulated:
        err = calibration_errors(scene.cameras, doc, truth_arrays=scene.truth)
        print("  against the simulator's truth:")
        for name, e in err.items():
            if isinstance(e, dict):
                print(
                    f"    {name}: focal {e['focal_pct']:.3f} %, principal point {e['principal_px']:.2f} px, "
                    f"world pose {e['position_mm']:.2f} mm / {e['rotation_deg']:.3f} deg, "
                    f"floor points {e['floor_mm']:.2f} mm"
                )
        if "baseline_mm" in err:
            print(f"    stereo baseline {err['baseline_mm']:.3f} mm")
        if "base_position_mm" in err:
            print(f"    robot base {err['base_position_mm']:.2f} mm / {err['base_rotation_deg']:.3f} deg")
        if "camera_in_base_mm" in err:
            print(
                f"    {doc['robot']['camera']} camera in the base frame {err['camera_in_base_mm']:.2f} mm / "
                f"{err['camera_in_base_deg']:.3f} deg"
            )
    return 0

"""``binpick bundle init|check DIR``: a bundle from your own images and camera files, and what it lacks."""

from __future__ import annotations

import argparse
from pathlib import Path

EPILOG = """examples:
  binpick bundle init mycell           write mycell/scene.json for the images and camera files there
  binpick bundle init mycell --force   write it again after adding files
  binpick bundle check mycell          list what 'run' and each calibration need, and what is missing

Name the images for their roles (photometric_0.png .. photometric_2.png, stereo_left.png,
stereo_right.png, calibration_photometric_0.png, calibration_stereo_0_left.png, ...) and the camera
files for their cameras (photometric.yaml, stereo_left.yaml, stereo_right.yaml: OpenCV FileStorage or
ROS CameraInfo YAML); docs/calibration.md has a worked example.
"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bundle",
        help="assemble a bundle from your own images and camera files, or check one",
        description="'init' writes DIR/scene.json for the images (PNG/TIFF, 8- or 16-bit) and camera files "
        "(OpenCV YAML, ROS CameraInfo YAML) in DIR, with what DIR/cell.json adds (lights, calibration "
        "objects, camera poses); 'check' loads a bundle and says what 'binpick run' and each calibration "
        "need and what is missing.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("action", choices=("init", "check"), help="init: write scene.json; check: list what is missing")
    p.add_argument("folder", type=Path, help="the folder with the images and camera files (or a bundle)")
    p.add_argument("--force", action="store_true", help="init: replace an existing scene.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.io.assemble import OPTIONAL, check_bundle, init_bundle
    from binpick.io.bundle import load_bundle

    if args.action == "init":
        path = init_bundle(args.folder, overwrite=args.force)
        scene = load_bundle(args.folder)
        print(f"wrote {path}: {len(scene.cameras)} cameras, {len(scene.images)} images")
    scene = load_bundle(args.folder)
    lines = check_bundle(scene, args.folder)
    width = max(len(w) for w, _, _ in lines)
    for what, ok, note in lines:
        mark = "ok     " if ok else ("-      " if what in OPTIONAL else "missing")
        print(f"  {mark}  {what:<{width}}  {note}")
    runnable = all(ok for what, ok, _ in lines if what not in OPTIONAL)
    print("ready for 'binpick run'" if runnable else "not ready for 'binpick run': see the missing lines above")
    return 0 if runnable or args.action == "init" else 1

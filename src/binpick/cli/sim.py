"""``binpick sim``: make a scene bundle — a settled pile, its images, calibration sets and ground truth."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from binpick.errors import BundleError


def add_rig_arguments(p: argparse.ArgumentParser) -> None:
    """Flags shared by ``sim`` and ``demo``."""
    g = p.add_argument_group("scene")
    g.add_argument("--seed", type=int, default=0, help="seeds the pile, the rendering and the noise (default 0)")
    g.add_argument("--objects", type=int, default=10, metavar="N", help="parts in the pile (default 10)")
    g.add_argument(
        "--model",
        default="torus",
        help="torus, cylinder, box, sphere, a mesh file, or a comma list to mix them (default torus)",
    )
    g.add_argument("--width", type=int, default=640, help="image width in pixels (default 640)")
    g.add_argument("--height", type=int, default=480, help="image height in pixels (default 480)")
    g.add_argument("--spp", type=int, default=64, help="path-tracing samples per pixel (default 64)")
    g.add_argument("--material", choices=("matte", "glossy"), default="matte", help="part material (default matte)")
    g.add_argument("--bits", type=int, choices=(8, 12, 16), default=16, help="sensor bit depth (default 16)")
    g.add_argument("--no-noise", action="store_true", help="turn the sensor noise off (quantisation stays)")
    g.add_argument(
        "--projector", choices=("random", "dots", "speckle", "none"), default="random",
        help="the stereo pair's projector: random binary texture, laser dots, laser speckle, or flood light "
        "(default random)",
    )


def rig_kwargs(args: argparse.Namespace) -> dict:
    return {
        "width": args.width,
        "height": args.height,
        "spp": args.spp,
        "material": args.material,
        "bits": args.bits,
        "noise": not args.no_noise,
        "projector": args.projector,
    }


def models(args: argparse.Namespace) -> list[str]:
    return [m.strip() for m in args.model.split(",") if m.strip()]


def n_images(n_plates: int = 6) -> int:
    """Images one scene renders: 3 photometric (+3 direct-only), 3 calibration, 2 stereo, 2 per plate."""
    return 6 + 3 + 2 + 2 * n_plates


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="simulate a pile and write a scene bundle",
        description="Drop parts into a bin (MuJoCo), render the photometric and stereo images and their "
        "calibration sets (Mitsuba 3), and write a bundle with ground truth.",
        epilog="examples:\n  binpick sim --out scene0\n"
        "  binpick sim --seed 4 --objects 15 --model torus,cylinder --out mix4\n"
        "  binpick sim --width 160 --height 120 --spp 8 --out small\n"
        "  binpick sim --projector dots --out dots0",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_rig_arguments(p)
    p.add_argument("--out", required=True, type=Path, help="bundle folder to write")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.cli._progress import bar
    from binpick.io import save_bundle
    from binpick.sim import make_scene

    if args.out.exists() and not args.force:
        msg = f"{args.out} already exists; choose another --out or add --force"
        raise BundleError(msg)
    t0 = time.perf_counter()
    tick, close = bar(n_images(), "rendering")
    try:
        scene = make_scene(args.seed, args.objects, models(args), progress=tick, **rig_kwargs(args))
    finally:
        close()
    save_bundle(scene, args.out, overwrite=args.force)
    st = scene.meta["settle"]
    print(
        f"wrote {args.out}: {len(scene.parts)} parts, {len(scene.images)} images, "
        f"{scene.cameras['photometric'].width}x{scene.cameras['photometric'].height}, "
        f"settled={st['settled']} (residual {st['max_speed']:.2f} mm/s), {time.perf_counter() - t0:.1f} s"
    )
    return 0

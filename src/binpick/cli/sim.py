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
        help="torus, cylinder, box, sphere, a catalogue part (bracket, nut, bushing, tee, gear, shaft), "
        "a part file (STL, OBJ, PLY, STEP), or a comma list to mix them, name:N weighing one (default torus)",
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
    g.add_argument(
        "--rig",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="any binpick.sim.RigSettings field, e.g. --rig preset=realistic or --rig lights=near (repeatable)",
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
        **rig_settings(getattr(args, "rig", [])),
    }


def rig_settings(pairs: list[str]) -> dict:
    """``['preset=realistic', 'rig.light_distances=800,900,1000']`` -> RigSettings overrides, typed as the
    defaults are (a tuple field takes a comma list); the ``rig.`` prefix is optional.

    Raises
    ------
    InputError
        Not FIELD=VALUE, an unknown field, a value of the wrong type, or settings the rig refuses.
    """
    from binpick.errors import InputError
    from binpick.sim import RigSettings

    defaults = RigSettings()
    out: dict = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        name = key.strip().removeprefix("rig.")
        if not sep or name not in RigSettings.__dataclass_fields__ or name == "extra":
            msg = f"expected a rig setting FIELD=VALUE with a field of binpick.sim.RigSettings, got {pair!r}"
            raise InputError(msg)
        default = getattr(defaults, name)
        try:
            if isinstance(default, bool):
                out[name] = text.strip().lower() in ("1", "true", "yes")
            elif isinstance(default, tuple):
                kind = type(default[0]) if default else float
                out[name] = tuple(kind(x) for x in text.split(",") if x.strip())
            elif default is None:
                out[name] = None if text.strip().lower() == "none" else int(text)
            else:
                out[name] = type(default)(text)
        except ValueError:
            msg = f"rig setting {name} takes a value like {default!r}, got {text!r}"
            raise InputError(msg) from None
    RigSettings.from_dict({**defaults.to_dict(), **out})  # refuse bad values before anything is rendered
    return out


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
        "  binpick sim --boards --out cell0           with board sets for camera and hand-eye calibration\n"
        "  binpick sim --rig preset=realistic --out real0\n"
        "  binpick sim --model bracket.stl --units inch --out brackets\n"
        "  binpick sim --model bracket,nut,bushing --objects 9 --out mixed\n"
        "  binpick sim --model bracket,nut:2 --objects 9 --out mostly_nuts\n"
        "  binpick sim --projector dots --out dots0",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_rig_arguments(p)
    # part files' length unit (issue 35)
    p.add_argument(
        "--units",
        choices=("mm", "cm", "m", "inch"),
        default="mm",
        help="length unit of the --model part files (default mm); a part under 2 mm or over 2 m across warns",
    )
    p.add_argument("--out", required=True, type=Path, help="bundle folder to write")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.add_argument(
        "--boards",
        action="store_true",
        help="also render ChArUco board sets for 'binpick calibrate cameras' and 'calibrate hand-eye'",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.cli._progress import bar
    from binpick.io import save_bundle
    from binpick.sim import make_scene
    from binpick.sim.boards import BoardSettings

    if args.out.exists() and not args.force:
        msg = f"{args.out} already exists; choose another --out or add --force"
        raise BundleError(msg)
    t0 = time.perf_counter()
    boards = getattr(args, "boards", False)
    tick, close = bar(n_images() + (BoardSettings().n_images() if boards else 0), "rendering")
    try:
        scene = make_scene(
            args.seed, args.objects, models(args), progress=tick, boards=boards, units=args.units, **rig_kwargs(args)
        )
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

"""Copy the pictures the README shows from a demo run, plus the simulator's ground truth.

Run after ``binpick demo`` (``make figures`` does both): ``.venv/bin/python docs/make_figures.py``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "binpick-demo" / "figures"
OUT = ROOT / "docs" / "img"

PICK = {
    "photometric_images": "photometric.png",
    "stereo_pair": "stereo_pair.png",
    "needle_diagram": "needle_diagram.png",
    "region_map": "region_map.png",
    "egi": "egi.png",
    "elevation": "elevation.png",
    "clearance_map": "clearance_map.png",
    "grasp_on_image": "grasp_on_image.png",
    "pick": "pick.png",
}


def main() -> int:
    import imageio.v3 as iio

    import binpick as bp
    from binpick.cli.demo import SCENE_VERSION
    from binpick.report.needles import normal_map_rgb

    if not DEMO.is_dir():
        print("run 'binpick demo' first", file=sys.stderr)
        return 2
    OUT.mkdir(parents=True, exist_ok=True)
    for f in DEMO.glob("*.png"):
        key = f.stem.split("_", 1)[1]
        if key in PICK:
            shutil.copy(f, OUT / PICK[key])
    cache = bp._cache.cache_dir("scenes")
    bundles = sorted(cache.glob(f"v{SCENE_VERSION}-seed0-n10-torus-640x480-*"))
    if bundles:
        scene = bp.io.load_bundle(bundles[0])
        rgb = normal_map_rgb(scene.truth["photometric/normals"])
        iio.imwrite(OUT / "truth_normals.png", rgb[::2, ::2])
    print(f"wrote {len(list(OUT.glob('*.png')))} pictures in {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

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
    from binpick._cache import SCENE_VERSION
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
        stereo_errors_figure(scene, OUT / "stereo_errors.png")
    wall_shadow_figure(OUT / "wall_shadow.png")
    print(f"wrote {len(list(OUT.glob('*.png')))} pictures in {OUT}")
    return 0


def stereo_errors_figure(scene: object, path: Path) -> None:
    """Where each matcher is off by more than 2 px on the demo pile: PRISM's semi-global and rounds
    methods without the bin, the rounds given the bin, the semi-global given the bin (as the pipeline
    matches), and SGBM on the pair rectified from the true cameras."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import binpick as bp
    from binpick.bench.stereo import Rectification, _rectified, bad2_pct, opencv_sgbm, true_disparity

    table = bp.pipeline.calibrate_stereo(scene)
    td = true_disparity(scene)
    left, right = scene.images["stereo/left"], scene.images["stereo/right"]
    lo, hi = table.search_range
    rng = dict(min_disparity=lo, max_disparity=hi)
    maps = {}
    bin_d = bp.prism.bin_disparity(scene.cameras["stereo/left"], scene.cameras["stereo/right"], scene.meta["bin"])
    settings = (
        ("PRISM semi-global", {}),
        ("PRISM rounds", dict(method="rounds")),
        ("PRISM rounds given the bin", dict(method="rounds", background=bin_d)),
        ("PRISM semi-global given the bin (the pipeline's)", dict(background=bin_d)),
    )
    for name, opts in settings:
        dm = bp.prism.match(left, right, vertical_range=1, heights=table, **rng, **opts)
        maps[name] = np.where(dm.valid, dm.disparity, np.nan)
    rect = Rectification(scene.cameras["stereo/left"], scene.cameras["stereo/right"])
    rlo, rhi = bp.prism.search_range(*rect.disparity_range(table.plate_heights))
    dr = _rectified(opencv_sgbm, rect)(left, right, min_disparity=rlo, max_disparity=rhi)
    maps["OpenCV SGBM (rectified)"] = rect.to_raw(dr)[0]
    known = np.isfinite(td)
    fig, ax = plt.subplots(1, 5, figsize=(20, 3.4))
    for a, (name, d) in zip(ax, maps.items(), strict=True):
        img = np.zeros((*td.shape, 3))
        img[known] = (0.55, 0.75, 0.55)
        img[known & ~np.isfinite(d)] = (0.85, 0.1, 0.1)
        img[known & np.isfinite(d) & (np.abs(d - td) > 2)] = (0.8, 0.2, 0.8)
        a.imshow(img)
        a.set_title(f"{name}: bad-2 {bad2_pct(d, td, known):.1f} %", fontsize=9)
        a.axis("off")
    fig.suptitle("green: within 2 px of the true disparity; red: no estimate; magenta: off by more", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def wall_shadow_figure(path: Path) -> None:
    """A torus along the far wall, in its shadow under light 1: photometric stereo alone, and completed by stereo."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import binpick as bp
    from binpick.geometry import RigidTransform
    from binpick.report.needles import normal_map_rgb

    pile = bp.sim.Pile.placed(bp.objects.torus(), [RigidTransform(np.eye(3), [0.0, 110.0, 10.0])])
    scene = bp.sim.render_pile(pile, bp.sim.RigSettings(spp=16), seed=0, interreflection=False)
    r = bp.pipeline.run(scene)
    alone = bp.pipeline.run(scene, bp.pipeline.Config().replace(**{"segment.stereo_normals": False}))
    inst = scene.truth["photometric/instances"] == 1
    vv, uu = np.nonzero(inst)
    box = (slice(max(vv.min() - 40, 0), vv.max() + 40), slice(max(uu.min() - 60, 0), uu.max() + 60))
    fig, ax = plt.subplots(1, 4, figsize=(13, 3.4))
    lit = scene.images["photometric/0"]
    ax[0].imshow(lit[box], cmap="gray", vmax=float(np.percentile(lit, 99.5)))
    ax[0].set_title("light 1: the wall's shadow")
    ax[1].imshow(normal_map_rgb(alone.intermediates.needle.normals)[box])
    ax[1].set_title(f"photometric stereo: {alone.reason.split(':')[0]}", fontsize=9)
    ax[2].imshow(normal_map_rgb(r.intermediates.needle_completed.normals)[box])
    ax[2].contour(r.intermediates.target.mask[box], levels=[0.5], colors="r", linewidths=1)
    ax[2].set_title("completed by stereo normals; target", fontsize=9)
    e = bp.eval.pick_errors(r, scene)
    ax[3].imshow(r.intermediates.stereo_filled[box], cmap="gray")
    ax[3].set_title(f"pixels from stereo (attitude error {e['attitude_deg']:.1f}°)", fontsize=9)
    for a in ax:
        a.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

"""Figures of needle maps and the simulated-scene benchmark records, on synthetic data."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

import _synthetic_photometric as syn
import binpick.photometric as pm
from binpick.bench import photometric as bench
from binpick.report.needles import needle_diagram, normal_map_figure, normal_map_rgb


def test_normal_map_colours() -> None:
    n = np.array([[[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [np.nan, np.nan, np.nan]]])
    rgb = normal_map_rgb(n)
    assert rgb.dtype == np.uint8 and rgb.shape == (1, 4, 3)
    assert rgb[0, 0].tolist() == [128, 128, 255]  # facing the viewer: z towards the viewer is blue
    assert rgb[0, 1].tolist() == [255, 128, 128]  # x right is red
    assert rgb[0, 2].tolist() == [128, 255, 128]  # up in the image (OpenCV -y) is green
    assert rgb[0, 3].tolist() == [0, 0, 0]


def test_figures_save(tmp_path) -> None:
    scene = syn.sphere(seed=1)
    fig = needle_diagram(scene.normals, scene.mask, step=10, image=scene.images[0], path=tmp_path / "needles.png")
    assert isinstance(fig, Figure)
    segments = fig.axes[0].collections[0].get_segments()
    assert len(segments) == scene.mask[5::10, 5::10].sum()
    # needles lengthen with slant: the one nearest the limb is the longest
    lengths = [np.hypot(*(s[1] - s[0])) for s in segments]
    assert max(lengths) <= 9.0 + 1e-9 and min(lengths) < 1.5
    assert (tmp_path / "needles.png").stat().st_size > 1000
    normal_map_figure(scene.normals, title="sphere", path=tmp_path / "normals.png")
    assert (tmp_path / "normals.png").stat().st_size > 1000


def test_sim_records_on_synthetic_scene() -> None:
    calib = syn.sphere(noise=0.003, seed=1)
    scene = syn.torus_on_floor(noise=0.003, seed=3)
    images = scene.images.copy()
    inter = np.zeros(images.shape[1:], bool)
    inter[40:80, 30:60] = True
    inter &= scene.mask & ~scene.shadow.any(0) & ~scene.attached.any(0)
    images[1][inter] += 0.15
    table = pm.calibrate_sphere(calib.images)
    lights = pm.estimate_lights(calib.images).vectors
    recs = bench.sim_records("sim/matte", images, table, scene.normals, scene.shadow | scene.attached, inter,
                             lights=lights, mask=scene.mask)
    got = {(r["method"], r["metric"]): r["value"] for r in recs}
    assert {r["case"] for r in recs} == {"sim/matte"} and {r["bench"] for r in recs} == {"photometric"}
    for method in ("table", "least_squares"):
        for metric in ("median_deg", "mean_deg", "precision", "recall", "f1"):
            assert (method, metric) in got
    assert got[("table", "median_deg")] < 1.0
    assert got[("table", "f1")] > 0.9  # shadows and the mutual-illumination patch are flagged
    assert got[("least_squares", "recall")] < got[("table", "recall")]  # least squares cannot see the patch

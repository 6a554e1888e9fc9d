"""What the plane of the calibration spheres costs under near lamps, and what stereo's heights give back.

Question: under the ``realistic`` rig's lamps (0.5-2 m from the bin), the table carries each pixel's
triple to its reference point from where the pixel's ray meets the plane of the spheres' centres. How
much of the error on a pile comes from the parts lying above and below that plane, and does the
height that the pipeline's PRISM branch measures take it away?

Run: ``.venv/bin/python docs/experiments/photometric_heights.py`` (the cached realistic matte bench
pile of :mod:`binpick.bench.photometric`; rendered first if absent). It prints the median and mean
angular error over the parts' pixels not in a true shadow for least squares (lights fitted on the
central sphere), the table on the spheres' plane, the table at planes of other heights, the table at
stereo's heights (:func:`binpick.pipeline.run.stereo_elevation`, ``points=``) and at the true heights,
and writes ``docs/img/photometric_realistic_errors.png`` (least squares, plane, stereo's heights).

Answer (seed 0 matte pile): least squares 14.0°, the table on the spheres' plane (40 mm) 2.25°; no one
plane does much better (2.18° at 30 mm, 3.30° on the floor), since the parts' surfaces lie from 14 to
49 mm (5th-95th percentile); at stereo's heights 1.87°, at the true heights 1.87°: stereo's heights
(median error 0.3 mm on the parts) are as good as exact for this.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from binpick.bench.photometric import realistic_specs
from binpick.bench.scenes import load
from binpick.io.scene import PHOTOMETRIC_ROLES
from binpick.photometric import NearLights, angular_error, estimate_lights, find_spheres, least_squares
from binpick.photometric.nearlight import pixel_maps, points_at_heights
from binpick.photometric.response import linearise
from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo
from binpick.pipeline.run import pixel_heights, stereo_elevation

OUT = Path(__file__).resolve().parents[1] / "img" / "photometric_realistic_errors.png"


def main() -> None:
    spec = next(s for s in realistic_specs() if s.material == "matte")
    scene = load(spec)
    t = scene.truth
    images = scene.stack(PHOTOMETRIC_ROLES)
    cam = scene.cameras["photometric"]
    truth = t["photometric/normals"]
    where = (t["photometric/instances"] > 0) & ~np.asarray(t["photometric/shadow"], bool).any(0)
    table = calibrate_photometric(scene)

    def errors(nm) -> np.ndarray:
        e = np.degrees(angular_error(nm.normals, truth))
        return np.where(where & nm.valid, e, np.nan)

    def say(name: str, e: np.ndarray) -> None:
        print(f"{name:34s} median {np.nanmedian(e):5.2f}  mean {np.nanmean(e):5.2f} deg")

    lin = linearise(images, table.response_gamma, table.white_level, integer=True)
    sphere = linearise(scene.stack(f"calibration/photometric/{k}" for k in range(3)), table.response_gamma,
                       table.white_level, integer=True)
    fit = min(find_spheres(sphere, camera=cam), key=lambda f: float(np.hypot(*(f.center - [cam.cx, cam.cy]))))
    nmap, on = fit.normal_map(sphere.shape[1:])
    inner = fit.inner_mask(sphere.shape[1:]) & on
    lights = estimate_lights(sphere, normals=np.where(on[..., None], nmap, 0.0), mask=inner)
    e_ls = errors(least_squares(lin, lights.vectors, dark=table.dark))
    say("least squares (central sphere)", e_ls)
    e_plane = errors(table.apply(images))
    say("table, spheres' plane", e_plane)
    fitted = NearLights.from_dict(table.provenance["near_lights"])
    for z in (0.0, 20.0, 30.0):
        point = cam.world_to_camera(np.array([[0.0, 0.0, z]]))[0]
        other = replace(fitted, plane_point=point)
        moved = replace(table, transform=pixel_maps(other, cam), fine=None)
        say(f"table, plane at {z:.0f} mm", errors(moved.apply(images)))
    _, elevation, _, _ = stereo_elevation(scene, Tables(table, calibrate_stereo(scene)), Config())
    heights = pixel_heights(cam, elevation)
    true_z = t["photometric/points"][..., 2]
    print(f"stereo's heights on the parts: median error {np.nanmedian(np.abs(heights - true_z)[where]):.2f} mm")
    e_stereo = errors(table.apply(images, points=points_at_heights(cam, heights)))
    say("table, stereo's heights", e_stereo)
    say("table, true heights", errors(table.apply(images, points=points_at_heights(cam, true_z))))

    fig = Figure(figsize=(12, 3.4), layout="constrained")
    axes = fig.subplots(1, 3)
    for ax, e, title in zip(axes, (e_ls, e_plane, e_stereo),
                            ("least squares, lights of one sphere", "table, the spheres' plane",
                             "table, stereo's heights"), strict=True):
        im = ax.imshow(e, vmin=0, vmax=10, cmap="magma")
        ax.set_title(f"{title}: median {np.nanmedian(e):.2f}°", fontsize=9)
        ax.set_axis_off()
    fig.colorbar(im, ax=axes, shrink=0.8, label="angular error (°)")
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()

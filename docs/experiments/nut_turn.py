"""Where the nut's attitude error lies: the tilt of its axis, or its turn about the axis?

Question: on rendered piles of hex nuts the pipeline's attitude is 4° off at the median over 40 piles
(docs/parts.md; the aim is 3°). The surface fit takes the attitude from stereo points. Is the error the tilt
of the nut's axis, which the top face's points fix, or its turn about the axis, which shows only at the
hexagon's edges?

Command: ``PYTHONPATH=src python docs/experiments/nut_turn.py [--face-settle off]`` (the bench's rendered nut
piles, seeds 0-5, eight nuts, 640 × 480 at 8 samples a pixel, as ``binpick bench catalogue`` renders them).
For each pile the pipeline picks its target. The estimated attitude is brought to the truth by the nearest of
the nut's 12 symmetries, and the rest is split into a swing of the axis and a twist about it, the swing-twist
decomposition of the relative rotation about the nut's axis (object z). Printed: each pile's whole error, its
swing (the axis tilt) and its twist (the turn about the axis).

Answer (this machine, one run, before ``attitude.face_settle``; ``--face-settle off`` runs that code): seeds
0-5, error / axis tilt / turn about the axis, in degrees: 7.87 / 0.44 / 7.85, 9.79 / 2.41 / 9.49, 0.78 / 0.61
/ 0.49, 6.92 / 3.87 / 5.74, 3.15 / 1.76 / 2.61, 2.29 / 2.19 / 0.65. Where the error is large it is the turn
about the axis (5.7-9.5° on seeds 0, 1 and 3), and the axis is within 0.4-3.9° on every pile. Every target lay
face up, its axis along the camera's line of sight, so the turn shows only in the outline of the hexagon,
which the smoothed stereo heights blur over a pixel or two. The needle map's region has that outline sharp.

What came of it: ``binpick.egi.settle_on_face`` (``attitude.face_settle``, on by default) turns the fitted
nut's top face onto the region's mean photometric normal and then about that normal by the angle whose
outline, filled at 4 × 4 sub-pixels, overlaps the region most. The region is the top face alone, so the face
alone is matched: the whole part's silhouette takes in its sides and bore walls. (An earlier try with the
whole silhouette drew it with one ``cv2.fillPoly`` of all its triangles, which leaves their overlaps empty, so
its worse piles said nothing.) With the settle, the same six piles: 2.73 / 0.67 / 2.65, 1.54 / 0.43 / 1.48,
2.52 / 0.41 / 2.49, 7.76 / 0.15 / 7.75, 1.12 / 0.13 / 1.11, 1.46 / 0.89 / 1.17. The axis now comes within 0.9°
on every pile; seed 3's turn stays 7.8° off.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial.transform import Rotation

from binpick.eval.metrics import pick_errors
from binpick.geometry import RigidTransform
from binpick.objects import get
from binpick.pipeline import Config, Tables, calibrate_photometric, calibrate_stereo, run
from binpick.sim import make_scene


def swing_twist(rel: np.ndarray, axis: np.ndarray) -> tuple[float, float]:
    """The swing (of ``axis``) and the twist (about it) of rotation matrix ``rel``, degrees."""
    x, y, z, w = Rotation.from_matrix(rel).as_quat()
    along = np.dot([x, y, z], axis)
    twist = 2.0 * np.degrees(np.arctan2(abs(along), abs(w)))
    swing = np.degrees(np.arccos(np.clip(abs((rel @ axis) @ axis), 0.0, 1.0)))
    return float(swing), float(twist)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--face-settle", choices=("on", "off"), default="on")
    settle = parser.parse_args().face_settle == "on"
    config = Config(model="nut").replace(**{"attitude.face_settle": settle})
    model = get("nut")
    group = model.symmetry.group
    axis = np.array([0.0, 0.0, 1.0])
    for seed in range(6):
        scene = make_scene(seed, 8, "nut", interreflection=False, spp=8)
        tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))
        result = run(scene, config, tables=tables)
        errors = pick_errors(result, scene)
        part = next(p for p in scene.parts if p["id"] == int(errors["target_part"]))
        r_true = scene.cameras["photometric"].pose.rotation @ RigidTransform.from_dict(part["pose"]).rotation
        r_est = np.asarray(result.attitude.rotation_camera)
        rels = [r_true.T @ r_est @ g for g in group]
        rel = min(rels, key=lambda m: Rotation.from_matrix(m).magnitude())
        swing, twist = swing_twist(rel, axis)
        facing = np.degrees(np.arccos(abs((r_true @ axis)[2])))  # the axis from the camera's line of sight
        print(f"seed {seed}: error {errors['attitude_deg']:.2f}°, axis tilt {swing:.2f}°, turn about the axis "
              f"{twist:.2f}°; the axis {facing:.0f}° from the line of sight", flush=True)


if __name__ == "__main__":
    main()

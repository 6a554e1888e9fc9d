"""Where the nut's attitude error lies: the tilt of its axis, or its turn about the axis?

Question: on rendered piles of hex nuts the pipeline's attitude is 4° off at the median over 40 piles
(docs/parts.md; the aim is 3°). The surface fit takes the attitude from stereo points. Is the error the tilt
of the nut's axis, which the top face's points fix, or its turn about the axis, which shows only at the hexagon's
edges?

Command: ``PYTHONPATH=src python docs/experiments/nut_turn.py`` (the bench's rendered nut piles, seeds 0-5,
eight nuts, 640 × 480 at 8 samples a pixel, as ``binpick bench catalogue`` renders them). For each pile the
pipeline picks its target. The estimated attitude is brought to the truth by the nearest of the nut's 12
symmetries, and the rest is split into a swing of the axis and a twist about it, the swing-twist
decomposition of the relative rotation about the nut's axis (object z).
Printed: each pile's whole error, its swing (the axis tilt) and its twist (the turn about the axis).

Answer (this machine, one run): seeds 0-5, error / axis tilt / turn about the axis, in degrees: 7.87 /
0.44 / 7.85, 9.79 / 2.41 / 9.49, 0.78 / 0.61 / 0.49, 6.92 / 3.87 / 5.74, 3.15 / 1.76 / 2.61, 2.29 / 2.19 /
0.65. Where the error is large it is the turn about the axis (5.7-9.5° on seeds 0, 1 and 3), and the axis
is within 0.4-3.9° on every pile. Every target lay face up, its axis along the camera's line of sight, so
the turn shows only in the outline of the hexagon, which the smoothed stereo heights blur over a pixel or
two. The needle map's region has that outline sharp: matching the placed part's silhouette to it is a
likely way to fix the turn. That is not built yet.
"""

from __future__ import annotations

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
    model = get("nut")
    group = model.symmetry.group
    axis = np.array([0.0, 0.0, 1.0])
    for seed in range(6):
        scene = make_scene(seed, 8, "nut", interreflection=False, spp=8)
        tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))
        result = run(scene, Config(model="nut"), tables=tables)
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

"""Errors of each pipeline stage against a simulated bundle's ground truth."""

from __future__ import annotations

import numpy as np

from binpick.geometry.transforms import RigidTransform
from binpick.io.scene import Scene
from binpick.objects import from_spec

__all__ = ["needle_errors", "pick_errors", "stereo_errors", "target_truth"]


def needle_errors(normals: np.ndarray, valid: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Angular error (degrees) of a needle map over ``mask`` and the share of it that is valid."""
    ok = mask & valid & np.isfinite(truth).all(-1)
    if not ok.any():
        return {"needle_valid_pct": 0.0}
    c = np.clip(np.einsum("ij,ij->i", normals[ok], truth[ok]), -1, 1)
    e = np.degrees(np.arccos(c))
    return {
        "needle_median_deg": float(np.median(e)),
        "needle_mean_deg": float(np.mean(e)),
        "needle_valid_pct": float(100 * ok.sum() / max(mask.sum(), 1)),
    }


def stereo_errors(height: np.ndarray | None, scene: Scene) -> dict[str, float]:
    """Height error (mm) of the per-pixel elevation of the left stereo camera against the truth."""
    key = "stereo/left/points"
    if height is None or key not in scene.truth:
        return {}
    z = scene.truth[key][..., 2]
    ok = np.isfinite(height) & np.isfinite(z) & scene.truth.get("stereo/visible_right", np.ones_like(z, bool))
    if not ok.any():
        return {"height_valid_pct": 0.0}
    e = np.abs(height[ok] - z[ok])
    return {
        "height_median_mm": float(np.median(e)),
        "height_p95_mm": float(np.percentile(e, 95)),
        "height_valid_pct": float(100 * ok.mean()),
    }


def target_truth(mask: np.ndarray, scene: Scene) -> dict[str, float]:
    """Which part the target region shows: its id, the region's purity and the part's coverage."""
    inst = scene.truth.get("photometric/instances")
    if inst is None:
        return {}
    ids = inst[mask]
    ids = ids[ids > 0]
    if ids.size == 0:
        return {"target_part": 0, "target_purity_pct": 0.0, "target_coverage_pct": 0.0}
    k = int(np.bincount(ids).argmax())
    return {
        "target_part": k,
        "target_purity_pct": float(100 * np.mean(inst[mask] == k)),
        "target_coverage_pct": float(100 * np.sum(mask & (inst == k)) / np.sum(inst == k)),
    }


def pick_errors(result: object, scene: Scene) -> dict[str, float]:
    """Every error of a :class:`~binpick.pipeline.PickResult` that the bundle's truth can measure."""
    inter = result.intermediates  # type: ignore[attr-defined]
    out: dict[str, float] = {}
    if "photometric/normals" in scene.truth:
        parts = scene.truth["photometric/instances"] > 0
        nm = inter.needle
        out.update(needle_errors(nm.normals, nm.valid, scene.truth["photometric/normals"], parts))
    elev = inter.elevation
    out.update(stereo_errors(None if elev is None else elev.height, scene))
    target = inter.target
    if target is None or not target or not scene.parts:
        return out
    out.update(target_truth(target.mask, scene))
    k = int(out.get("target_part", 0))
    if k <= 0:
        return out
    part = next(p for p in scene.parts if p["id"] == k)
    model = from_spec(part["model"])
    pose = RigidTransform.from_dict(part["pose"])
    cam = scene.cameras["photometric"]
    # on a mixed pile the pipeline names the target's class; 1 where that is the part the target shows
    out["class_correct"] = float(result.model == part["model"])  # type: ignore[attr-defined]
    if result.attitude is not None:  # type: ignore[attr-defined]
        r_cam_true = cam.pose.rotation @ pose.rotation
        err = model.symmetry.attitude_error(r_cam_true, result.attitude.rotation_camera)  # type: ignore[attr-defined]
        out["attitude_deg"] = float(np.degrees(err))
    if result.pose is not None:  # type: ignore[attr-defined]
        est = RigidTransform.from_dict(result.pose)  # type: ignore[attr-defined]
        out["position_mm"] = float(np.linalg.norm(est.translation - pose.translation))
        out["centre_height_mm"] = float(est.translation[2] - pose.translation[2])
    if result.grasp is not None:  # type: ignore[attr-defined]
        g = np.asarray(result.grasp.position)  # type: ignore[attr-defined]
        local = pose.inverse().apply(g)
        # distance of the grasp point from the part's surface (0 = on it; the middle of a tube grasp is inside)
        out["grasp_to_part_mm"] = float(abs(model.mesh.nearest.signed_distance(local[None])[0]))
        if model.name == "torus":
            big_r = model.params["major_radius"]
            rho = np.hypot(local[0], local[1])
            out["grasp_off_tube_mm"] = float(np.hypot(rho - big_r, local[2]))
    return out

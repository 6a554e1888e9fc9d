"""What ``run`` and ``demo`` print and write: the summary table and the output folder."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from binpick.errors import BundleError

__all__ = ["execute_if_simulated", "summary", "write_outputs"]


def _v(x: object, fmt: str = "{:.1f}") -> str:
    a = np.asarray(x, dtype=float)
    return "(" + ", ".join(fmt.format(t) for t in a) + ")" if a.ndim else fmt.format(float(a))


def execute_if_simulated(result, scene):
    """Carry the grasp out in MuJoCo when the bundle came from the simulator (it knows the parts)."""
    if not result.ok or not scene.parts or "bin" not in scene.meta:
        return None
    from binpick.sim import execute

    return execute(scene, result.intermediates.plan, render=True)


def summary(result, errors: dict | None = None, outcome=None) -> str:
    """The pick as a small table a person reads in the terminal."""
    rows: list[tuple[str, str]] = []
    if result.target:
        t = result.target
        rows.append(
            (
                "target",
                f"region {t.label}: {t.area_px} px, Euler number {t.euler_number}, "
                f"centroid {_v(t.centroid_uv, '{:.0f}')} px"
                + (", found with stereo normals in shadow" if t.needle == "photometric+stereo" else ""),
            )
        )
    if result.attitude:
        a = result.attitude
        rows.append(("attitude", f"part axis {_v(a.axis_world, '{:+.3f}')} (world), EGI score {a.score:.3f}"))
    if result.pose:
        rows.append(("part centre", f"{_v(result.pose['translation'])} mm (world)"))
    if result.grasp:
        g = result.grasp
        rows.append(
            (
                "grasp",
                f"at {_v(g.position)} mm, approach {_v(g.approach, '{:+.2f}')}, "
                f"closing {_v(g.closing, '{:+.2f}')}",
            )
        )
        rows.append(
            (
                "",
                f"opening {g.opening:.1f} mm, strategy {g.strategy}, "
                f"{result.candidates.get('collision_free', 0)}/{result.candidates.get('scored', 0)} "
                "configurations collision-free",
            )
        )
        rows.append(("height", f"{g.position[2]:.1f} mm above the floor at the pickup point"))
        rows.append(("finger clearance", f"{g.clearance:.1f} mm"))
    else:
        rows.append(("nothing to pick", result.reason))
    if outcome is not None:
        what = (
            f"lifted part {outcome.target_id} by {outcome.lift_height_mm:.0f} mm"
            if outcome.lifted
            else f"failed: {outcome.reason}"
        )
        rows.append(
            ("executed (MuJoCo)", what + (", touched a neighbour first" if outcome.collided_before_close else ""))
        )
    stages = ["photometric", "stereo", "elevation", "segmentation", "detailed_needle_map", "egi", "surface_fit",
              "grasp"]
    times = ", ".join(f"{s} {1000 * result.timings[s]:.0f}" for s in stages if s in result.timings)
    rows.append(("stage times (ms)", times))
    rows.append(
        (
            "latency",
            f"{result.timings.get('latency', float('nan')):.2f} s without calibration "
            f"({result.timings.get('calibration', 0):.1f} s calibration)",
        )
    )
    if errors:
        e = errors
        parts = []
        if "needle_median_deg" in e:
            parts.append(f"needle map {e['needle_median_deg']:.1f} deg median")
        if "height_median_mm" in e:
            parts.append(f"stereo height {e['height_median_mm']:.2f} mm median / {e['height_p95_mm']:.1f} mm p95")
        rows.append(("errors vs truth", ", ".join(parts)))
        if "target_part" in e:
            rows.append(
                (
                    "",
                    f"target is part {e['target_part']} ({e['target_purity_pct']:.0f}% of the region, "
                    f"{e['target_coverage_pct']:.0f}% of the part seen)",
                )
            )
        more = []
        if "attitude_deg" in e:
            more.append(f"attitude {e['attitude_deg']:.1f} deg")
        if "pose_attitude_deg" in e:
            more.append(f"after the fit to stereo {e['pose_attitude_deg']:.1f} deg")
        if "position_mm" in e:
            more.append(f"centre {e['position_mm']:.1f} mm")
        if "grasp_off_tube_mm" in e:
            more.append(f"grasp {e['grasp_off_tube_mm']:.1f} mm from the tube's centre line")
        if more:
            rows.append(("", ", ".join(more)))
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k.ljust(w)}  {v}" for k, v in rows)


def write_outputs(
    result, out: Path, *, scene=None, errors: dict | None = None, force: bool = True, outcome=None
) -> Path:
    """``report.html``, ``result.json``, ``elevation.ply`` and ``figures/`` in ``out``, written whole or not at all."""
    from binpick.io.results import write_ply, write_result_json
    from binpick.report.html import write_report

    if out.exists() and not force:
        msg = f"{out} exists; choose another --out or add --force"
        raise BundleError(msg)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write_result_json(result, tmp / "result.json")
        elev = result.intermediates.elevation
        if elev is not None:
            write_ply(elev, tmp / "elevation.ply")
        if outcome is not None:
            (tmp / "pick.json").write_text(json.dumps(outcome.to_dict(), indent=1))
        write_report(result, tmp, scene=scene, errors=errors, outcome=outcome)
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out

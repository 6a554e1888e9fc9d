"""The report of one pick: a self-contained HTML page that follows the paper's Fig. 10 stage by stage.

:func:`write_report` writes ``report.html`` (every figure embedded as a PNG data URI, inline CSS, no
script and nothing fetched from the network) and the same figures as PNG files in ``figures/``. The
figures come from the other modules of :mod:`binpick.report`; this module lays them out with the
numbers of the :class:`~binpick.pipeline.PickResult` and, when the bundle has ground truth, the errors.
"""

from __future__ import annotations

import html
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

import binpick
from binpick.errors import InputError
from binpick.pipeline.result import Intermediates
from binpick.report.figures import png_data_uri, save_png
from binpick.report.overlay import display_image, grasp_on_image

__all__ = ["REPORT_NAME", "write_report"]

REPORT_NAME = "report.html"
PAPER = "Ikeuchi, Nishihara, Horn, Sobalvarro and Nagata 1986"


@dataclass
class _Shown:
    """One figure of the page: the PNG written, or why it was not drawn."""

    key: str
    title: str
    caption: str
    path: Path | None = None
    note: str = ""
    wide: bool = False


@dataclass
class _Section:
    anchor: str
    title: str
    intro: str = ""
    figures: list[_Shown] = field(default_factory=list)
    tables: list[tuple[str, list[tuple[str, str]]]] = field(default_factory=list)
    note: str = ""


class _Figures:
    """Draws figures into ``figures/``, keeping the refusals of a figure function as notes."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.count = 0

    def draw(self, key: str, title: str, caption: str, make: Callable[[], Figure], *, wide: bool = False) -> _Shown:
        self.count += 1
        shown = _Shown(key, title, caption, wide=wide)
        try:
            fig = make()
        except InputError as exc:
            shown.note = f"not drawn: {exc}"
            return shown
        shown.path = save_png(fig, self.folder / f"{self.count:02d}_{key}.png")
        return shown


# ---------------------------------------------------------------- formatting


def _f(x: Any, digits: int = 1, unit: str = "") -> str:
    if x is None:
        return "—"
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not np.isfinite(v):
        return "—"
    return f"{v:.{digits}f}{' ' + unit if unit else ''}"


def _vec(v: Any, digits: int = 1, unit: str = "") -> str:
    if v is None:
        return "—"
    a = np.asarray(v, dtype=np.float64).ravel()
    inner = ", ".join(f"{x:.{digits}f}" for x in a)
    return f"({inner}){' ' + unit if unit else ''}"


def _tilt_deg(direction: Any, *, down: bool) -> float:
    """Angle of a unit world direction from the vertical (down or up), degrees."""
    d = np.asarray(direction, dtype=np.float64)
    z = -d[2] if down else d[2]
    return float(np.degrees(np.arccos(np.clip(z / np.linalg.norm(d), -1, 1))))


_TIMING_LABELS = {
    "calibration": "calibration (tables; outside the latency)",
    "photometric": "photometric stereo: needle map (lookup table)",
    "stereo": "PRISM stereo: disparity",
    "elevation": "PRISM: heights and elevation map",
    "vision_branches": "the two branches (wall)",
    "segmentation": "segmentation and target selection",
    "detailed_needle_map": "detailed needle map over the target",
    "egi": "EGI and attitude matching",
    "grasp": "grasp planning (legal configurations × finger clearance)",
    "latency": "latency: images to grasp configuration",
}

_ERROR_LABELS = {
    "needle_median_deg": "needle map: median angular error over the parts",
    "needle_mean_deg": "needle map: mean angular error over the parts",
    "needle_valid_pct": "needle map: share of the parts' pixels with a normal",
    "height_median_mm": "PRISM heights: median error",
    "height_p95_mm": "PRISM heights: 95th percentile error",
    "height_valid_pct": "PRISM heights: share of pixels measured",
    "target_part": "part the target region shows (id)",
    "target_purity_pct": "target region: share of its pixels on that part",
    "target_coverage_pct": "target region: share of that part's visible pixels covered",
    "attitude_deg": "attitude error of the EGI match (modulo symmetry)",
    "pose_attitude_deg": "attitude error after the fit to stereo",
    "position_mm": "part centre: position error",
    "centre_height_mm": "part centre: height error (estimated − true)",
    "grasp_to_part_mm": "grasp centre: distance from the part's surface",
    "grasp_off_tube_mm": "grasp centre: distance from the tube's centre line",
}

_UNITS = (("_deg", "°"), ("_mm", "mm"), ("_pct", "%"), ("_px", "px"))


def _error_row(key: str, value: Any) -> tuple[str, str]:
    unit = next((u for suffix, u in _UNITS if key.endswith(suffix)), "")
    digits = 0 if key == "target_part" else (1 if unit in ("%", "") else 2)
    return _ERROR_LABELS.get(key, key), _f(value, digits, unit)


# ---------------------------------------------------------------- sections


def _summary_rows(result: Any, inter: Intermediates) -> list[tuple[str, str]]:
    model = dict(result.model or {})
    kind = model.pop("kind", model.pop("name", "?"))
    params = ", ".join(f"{k.replace('_', ' ')} {_f(v, 1)}" for k, v in model.items() if isinstance(v, (int, float)))
    rows = [("outcome", "a collision-free grasp" if result.ok else f"nothing to pick: {result.reason}")]
    rows.append(("part model", f"{kind}" + (f" ({params} mm)" if params else "")))
    if result.target:
        t = result.target
        rows.append(("target region", f"label {t.label}, {t.area_px} px, Euler number {t.euler_number}, "
                     f"centroid (u, v) = {_vec(t.centroid_uv, 0)}"))
    heights = inter.pixel_heights
    target = inter.target
    if heights is not None and target is not None and target:
        h = heights[target.mask]
        h = h[np.isfinite(h)]
        if h.size:
            rows.append(("target surface height", f"{np.median(h):.1f} mm (median of the stereo heights over it)"))
    if result.attitude:
        a = result.attitude
        rows.append(("attitude: part axis (world)", f"{_vec(a.axis_world, 3)}, "
                     f"{_tilt_deg(a.axis_world, down=False):.1f}° from vertical"))
        rows.append(("attitude: EGI match score", _f(a.score, 3)))
    if result.pose:
        rows.append(("part centre (world)", _vec(result.pose.get("translation"), 1, "mm")))
    if result.grasp:
        g = result.grasp
        rows.append(("grasp", f"{g.strategy}, clearance {_f(g.clearance, 1, 'mm')}, "
                     f"opening {_f(g.opening, 1, 'mm')}"))
    if result.candidates:
        c = result.candidates
        counts = f"{c.get('scored', 0)} legal scored, {c.get('collision_free', 0)} collision-free"
        rows.append(("configurations", counts))
    if "latency" in result.timings:
        rows.append(("latency", f"{1000 * result.timings['latency']:.0f} ms from images to grasp"))
    return rows


def _grasp_rows(result: Any, plan: Any) -> list[tuple[str, str]]:
    g = result.grasp
    if g is None:
        return []
    rows = [
        ("strategy", g.strategy),
        ("position (midway between the grasp points)", _vec(g.position, 1, "mm")),
        ("approach direction", f"{_vec(g.approach, 3)}, {_tilt_deg(g.approach, down=True):.1f}° from vertical"),
        ("closing direction (gripper normal)", _vec(g.closing, 3)),
        ("opening (between the contacts)", _f(g.opening, 1, "mm")),
        ("finger clearance", _f(g.clearance, 2, "mm")),
    ]
    p = g.params
    if "alpha" in p:
        alpha, beta = np.degrees(p["alpha"]) % 360, np.degrees(p.get("beta", 0.0))
        rows.append(("legal configuration", f"α = {alpha:.1f}°, β = {beta:.1f}°, class {int(p.get('grasp_class', 2))}"))
    elif p:
        rows.append(("legal configuration", ", ".join(f"{k} = {_f(v, 3)}" for k, v in p.items())))
    if plan is not None and plan.gripper is not None:
        gr = plan.gripper
        rows.append(("gripper", f"fingers {gr.finger_width:g} × {gr.finger_thickness:g} × {gr.finger_length:g} mm, "
                     f"opening {gr.min_opening:g}–{gr.max_opening:g} mm, margin {gr.clearance_margin:g} mm"))
    return rows


def _attitude_rows(result: Any, inter: Intermediates) -> list[tuple[str, str]]:
    rows = []
    egi = inter.egi
    if egi is not None and egi:
        rows.append(("EGI samples", f"{egi.n_samples} pixels over the target"))
        rows.append(("height of the mass centre (apparent / actual area)", _f(egi.height, 3)))
    if result.attitude:
        a = result.attitude
        r = np.asarray(a.rotation_camera, dtype=np.float64)
        rows.append(("object-to-camera rotation", "<br>".join(html.escape(_vec(row, 3)) for row in r)))
        rows.append(("part axis in the world", _vec(a.axis_world, 3)))
        rows.append(("match score", _f(a.score, 3)))
    att = inter.attitude
    if att is not None and not att:
        rows.append(("no attitude", html.escape(att.reason)))
    return rows


def _build_sections(result: Any, figs: _Figures, scene: Any, errors: dict) -> list[_Section]:
    inter = result.intermediates
    images = inter.images
    needle = inter.needle
    regions, target = inter.regions, inter.target
    egi, plan, elev, disp = inter.egi, inter.plan, inter.elevation, inter.disparity
    camera = inter.camera
    sections: list[_Section] = []
    grey = None if images is None else display_image(images)

    s = _Section("images", "1. The images", "Three brightness arrays from one camera under three light sources, "
                 "and the stereo pair under random-texture illumination.")
    if images is not None:
        lights = [] if scene is None else scene.lights
        s.figures.append(figs.draw(
            "photometric_images", "Three brightness arrays (Fig. 2)",
            "“Three images are obtained with three light sources … and using a single CCD TV camera” (sec. 2.1). "
            "Shown on one common brightness scale with display gamma 2.2.",
            lambda: _image_row(images, [_light_title(k, lights) for k in range(len(images))]), wide=True))
    if scene is not None and {"stereo/left", "stereo/right"} <= set(scene.images):
        pair = np.stack([scene.images["stereo/left"], scene.images["stereo/right"]])
        s.figures.append(figs.draw(
            "stereo_pair", "Stereo pair with unstructured light (Fig. 5)",
            "“A simple slide projector covers the viewed surfaces with a random texture pattern to provide a high "
            "density of surface markings to drive the binocular matching” (sec. 2.2).",
            lambda: _image_row(pair, ["left camera", "right camera"]), wide=True))
    sections.append(s)

    s = _Section("needles", "2. Photometric stereo: the needle map",
                 "Surface orientation at every picture cell from the lookup table built with a calibration object "
                 f"({PAPER}, sec. 2.1).")
    if needle is not None:
        valid_pct = 100 * float(np.mean(needle.valid))
        s.figures.append(figs.draw(
            "needle_diagram", "Needle diagram (Fig. 3)",
            "“A picture of the surface covered with short needles. Each needle is parallel to the local normal. The "
            "length of a line … depends on how steeply inclined the surface is. The orientation of the line "
            f"indicates the direction of steepest descent.” {valid_pct:.0f}% of the pixels have an orientation.",
            lambda: _needle_diagram(needle, grey)))
        s.figures.append(figs.draw(
            "normal_map", "Normal-map picture",
            "The same needle map in the usual normal-map colours: red x right, green y up, blue towards the viewer; "
            "black where there is no orientation (shadow, saturation, impossible brightness triples).",
            lambda: _normal_map(needle)))
    else:
        s.note = "No needle map: the pipeline stopped before photometric stereo."
    sections.append(s)

    s = _Section("segment", "3. Segmentation and the target region",
                 "“The segmentation process divides the input scene into isolated regions based on the needle "
                 "diagram … One target region is selected among the isolated regions based on the Euler number and "
                 "the area of the region” (sec. 2.4, steps 3–4).")
    if regions is not None:
        s.figures.append(figs.draw(
            "region_map", "Region map and target",
            "Each region in its own colour with its label and Euler number; the target region outlined in red.",
            lambda: _region_map(regions, target)))
    needle_t = inter.needle_target
    if needle_t is not None and target is not None and target:
        s.figures.append(figs.draw(
            "detailed_needles", "Detailed needle diagram over the target (Fig. 8)",
            "“The photometric stereo module is run again on the original image data, using a different lookup "
            "table, to obtain more detail in the regions near the edge of the target object” (sec. 2.4, step 5).",
            lambda: _detailed_needles(needle_t, target, grey)))
    if target is not None and not target:
        s.note = f"No target region: {target.reason}"
    elif regions is None:
        s.note = "Not reached."
    elif inter.stereo_filled is not None:
        n = int(inter.stereo_filled.sum())
        s.note = (f"The needle map alone gave no pickable target, so its {n} unsolved pixels (shadows, saturated "
                  "or impossible triples) took the normals of the stereo surface, and the regions here are those "
                  "of the completed map.")
    sections.append(s)

    s = _Section("egi", "4. EGI and attitude",
                 "The orientation histogram of the target is matched against the viewer-dependent prototype EGIs "
                 "of the part; the centre of mass and the axis of least inertia constrain the match (sec. 2.3).")
    if egi is not None:
        s.figures.append(figs.draw(
            "egi", "EGI over the target region (Fig. 9)",
            "“The EGI obtained from the needle diagram over the target region. Note that the EGI is normalized so "
            "that the EGI minimum inertia direction agrees with the x axis of the coordinate.”",
            lambda: _egi(egi)))
        s.tables.append(("Attitude", _attitude_rows(result, inter)))
    else:
        s.note = "Not reached: no target region."
    sections.append(s)

    s = _Section("prism", "5. PRISM stereo: the elevation map",
                 "∇²G signs matched semi-globally, coarse guides fine, then two calibration tables turn disparity "
                 "into height (sec. 2.2).")
    if disp is not None:
        s.figures.append(figs.draw(
            "disparity", "Disparity and match quality",
            "“The result is a disparity measurement indicating the best alignment, as well as a measure of the "
            "quality of the match between left and right images at that alignment.” Grey: not measured.",
            lambda: _disparity(disp), wide=True))
    if elev is not None:
        s.figures.append(figs.draw(
            "elevation", "Elevation map as a perspective plot (Fig. 6)",
            "“Output from the PRISM stereo module shown as a perspective plot”: world heights (mm) over the bin "
            "floor's XY grid; gaps where nothing was measured.",
            lambda: _elevation(elev)))
    else:
        s.note = "No elevation map."
    s.tables.append(("PRISM stereo", _prism_rows(disp, elev, result.timings)))
    sections.append(s)

    s = _Section("grasp", "6. Grasp planning",
                 "Legal grasp configurations of the part model, placed with the attitude and the heights, are checked "
                 "against the elevation map: the fingers sweep “a pair of rectangular volumes” (Fig. 15), and the "
                 "configuration with the greatest finger clearance among the collision-free ones is chosen (sec. 4).")
    if plan is not None:
        strategy = plan.scored.strategy
        if strategy == "ring3d":
            s.figures.append(figs.draw(
                "clearance_map", "Highest obstacle point over α and β (Fig. 26)",
                "“The profile of the highest points with respect to the work space plane over legal grasp "
                "configurations. If a configuration has the value below the horizontal line, then the configuration "
                "is a collision-free configuration. The optimal configuration, marked as a box, has the greatest "
                "finger clearance.” Blue cells are below the work plane; the contour is the work plane.",
                lambda: _clearance(plan, three_d=True)))
        else:
            s.figures.append(figs.draw(
                "clearance_profile", "Profile of highest points over α (Fig. 20)",
                "“Profile of highest points over the rectangular area of the gripper work space along legal grasp "
                "configurations specified by the rotation angle α … If the highest point at a configuration is below "
                "the gripper workplane, the configuration is a collision-free configuration. The box mark shows the "
                "optimal grasp configuration.”",
                lambda: _clearance(plan, three_d=False)))
        if elev is not None:
            s.figures.append(figs.draw(
                "footprints_elevation", "The grasp on the elevation map (Figs. 21, 27)",
                "“The center position of the grasp points selected”: the two finger footprints (white rectangles) in "
                "the gripper work plane, the grasp centre (+) and the grasp points (orange) over the heights.",
                lambda: _footprints(plan, elev)))
        shown = _shown_grasp(plan)
        if images is not None and camera is not None and shown is not None and plan.gripper is not None:
            mask = None if target is None or not target else target.mask
            s.figures.append(figs.draw(
                "grasp_on_image", "The grasp on the photometric image",
                "The two finger volumes projected with the photometric camera: the fingertip faces filled, the "
                "volumes rising against the approach direction (arrow), the grasp points in orange, the target "
                "region in cyan." + ("" if plan else " No configuration is collision-free: the least colliding "
                                     "one is drawn dashed in red."),
                lambda: grasp_on_image(images, camera, shown, plan.gripper, target_mask=mask), wide=True))
        s.tables.append(("The chosen grasp configuration", _grasp_rows(result, plan)))
        if not plan:
            s.note = f"No collision-free grasp: {plan.reason}"
    else:
        s.note = "Not reached."
    sections.append(s)

    s = _Section("numbers", "7. Timings" + (" and errors against ground truth" if errors else ""))
    s.tables.append(("Wall time per stage", _timing_rows(result.timings)))
    if errors:
        s.tables.append(("Errors against the bundle's ground truth", [_error_row(k, v) for k, v in errors.items()]))
    sections.append(s)
    return sections


def _prism_rows(disp: Any, elev: Any, timings: dict) -> list[tuple[str, str]]:
    rows = []
    if disp is not None:
        d = disp.disparity[disp.valid]
        rows.append(("pixels with a disparity", f"{100 * float(np.mean(disp.valid)):.0f}%"))
        if d.size:
            lo, hi = np.percentile(d, [1, 99])
            rows.append(("disparity (1st–99th percentile)", f"{lo:.1f} to {hi:.1f} px"))
        q = disp.quality[disp.valid]
        if q.size:
            rows.append(("median match quality", _f(np.median(q), 2)))
    if elev is not None:
        g = np.asarray(elev.grid, dtype=np.float64)
        ny, nx = g.shape
        unit = "mm" if elev.frame == "world" else "px"
        known = 100 * np.isfinite(g).mean()
        rows.append(("elevation grid", f"{nx} × {ny} cells of {elev.step:g} {unit}, {known:.0f}% known"))
        if np.isfinite(g).any():
            lo, hi = np.nanpercentile(g, [1, 99])
            rows.append(("heights (1st–99th percentile)", f"{lo:.1f} to {hi:.1f} mm"))
    for key in ("stereo", "elevation"):
        if key in timings:
            rows.append((_TIMING_LABELS[key], f"{1000 * float(timings[key]):.1f} ms"))
    return rows


def _timing_rows(timings: dict) -> list[tuple[str, str]]:
    order = [k for k in _TIMING_LABELS if k in timings] + [k for k in timings if k not in _TIMING_LABELS]
    return [(_TIMING_LABELS.get(k, k), f"{1000 * float(timings[k]):.1f} ms") for k in order]


def _shown_grasp(plan: Any) -> Any:
    """The chosen grasp, or when none is collision-free the configuration with the greatest clearance."""
    if plan.best is not None:
        return plan.best
    if len(plan.scored):
        return plan.scored.grasp(int(np.argmax(plan.scored.clearance)))
    return None


def _light_title(k: int, lights: list[dict]) -> str:
    if k < len(lights) and "direction" in lights[k]:
        d = np.asarray(lights[k]["direction"], dtype=np.float64)
        zenith = np.degrees(np.arccos(np.clip(-d[2] / np.linalg.norm(d), -1, 1)))
        return f"light {k}: {zenith:.0f}° from the view axis"
    return f"light {k}"


# ---------------------------------------------------------------- figures


def _fit_dpi(pixels_per_dpi_inch: float, *, inches: float = 6.0) -> float:
    """The ``dpi`` that makes a figure sized in image pixels (``size = pixels / dpi``) ``inches`` wide."""
    return max(pixels_per_dpi_inch / inches, 1.0)


def _image_row(stack: np.ndarray, titles: list[str]) -> Figure:
    a = np.asarray(stack, dtype=np.float64)
    finite = a[np.isfinite(a)]
    white = float(np.percentile(finite, 99.5)) if finite.size else 1.0
    k, h, w = a.shape
    fig = Figure(figsize=(4.0 * k, 4.0 * h / w + 0.4))
    for i, ax in enumerate(fig.subplots(1, k, squeeze=False)[0]):
        ax.imshow(display_image(a[i], white=white), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        ax.set_title(titles[i], fontsize=9)
        ax.set_axis_off()
    fig.tight_layout()
    return fig


def _needle_diagram(needle: Any, grey: np.ndarray | None) -> Figure:
    """The needles over the photograph, so that the parts they stand on can be told apart."""
    from binpick.report.needles import needle_diagram

    h, w = needle.shape
    step = max(3, round(max(h, w) / 56))
    return needle_diagram(needle.normals, needle.valid, step=step, length=1.4 * step, image=grey,
                          dpi=_fit_dpi(1.5 * max(h, w)))


def _normal_map(needle: Any) -> Figure:
    from binpick.report.needles import normal_map_figure

    h, w = needle.shape
    return normal_map_figure(needle.normals, needle.valid, dpi=_fit_dpi(max(h, w)))


def _detailed_needles(needle: Any, target: Any, grey: np.ndarray | None) -> Figure:
    from binpick.report.needles import needle_diagram

    u0, v0, u1, v1 = (int(x) for x in target.bbox)
    h, w = needle.shape
    pad = 4
    rs, cs = slice(max(v0 - pad, 0), min(v1 + pad + 1, h)), slice(max(u0 - pad, 0), min(u1 + pad + 1, w))
    valid = needle.valid[rs, cs] & target.mask[rs, cs]
    image = None if grey is None else grey[rs, cs]
    span = max(rs.stop - rs.start, cs.stop - cs.start)
    step = max(2, round(span / 24))
    return needle_diagram(needle.normals[rs, cs], valid, step=step, length=1.4 * step, image=image,
                          dpi=_fit_dpi(1.5 * span))


def _region_map(regions: Any, target: Any) -> Figure:
    from binpick.report.regions import region_map_figure

    return region_map_figure(regions, target)


def _egi(egi: Any) -> Figure:
    from binpick.report.egi import egi_figure

    return egi_figure(egi, title="EGI of the target region")


def _disparity(disp: Any) -> Figure:
    from binpick.report.elevation import disparity_figure

    return disparity_figure(disp)


def _elevation(elev: Any) -> Figure:
    from binpick.report.elevation import elevation_figure

    return elevation_figure(elev)


def _clearance(plan: Any, *, three_d: bool) -> Figure:
    from binpick.report.grasp import clearance_map, clearance_profile

    if three_d:
        return clearance_map(plan)
    return clearance_profile(plan)


def _footprints(plan: Any, elev: Any) -> Figure:
    from binpick.report.grasp import footprints_on_elevation

    return footprints_on_elevation(plan, elev)


# ---------------------------------------------------------------- HTML

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; color: #1d232b; margin: 0;
       background: #f4f5f7; line-height: 1.45; }
main { max-width: 1180px; margin: 0 auto; padding: 24px 28px 48px; background: #fff; }
h1 { font-size: 26px; margin: 0 0 4px; }
h2 { font-size: 20px; margin: 36px 0 6px; padding-top: 10px; border-top: 2px solid #e3e6ea; }
h3 { font-size: 15px; margin: 16px 0 6px; }
p.sub { color: #5b6570; margin: 0 0 14px; }
p.intro { margin: 4px 0 12px; max-width: 900px; }
.status { display: inline-block; padding: 6px 14px; border-radius: 4px; font-weight: 600; margin: 8px 0 4px; }
.ok { background: #dff3e4; color: #13632b; border: 1px solid #9fd8ad; }
.nothing { background: #fde8e6; color: #8a1c12; border: 1px solid #f2aaa3; }
.note { background: #fff7e0; border-left: 4px solid #e8b100; padding: 8px 12px; margin: 10px 0; }
nav { font-size: 14px; margin: 10px 0 0; }
nav a { margin-right: 14px; color: #1f5fa8; text-decoration: none; }
.grid { display: grid; grid-template-columns: 1fr 1fr; gap: 18px 22px; align-items: start; }
figure { margin: 0; }
figure.wide { grid-column: 1 / -1; }
figure img { display: block; width: 100%; height: auto; max-height: 560px; object-fit: contain;
             border: 1px solid #e3e6ea; background: #fff; }
figure.wide img { max-height: 460px; }
figcaption { font-size: 13px; color: #4a535d; margin-top: 6px; }
figcaption b { color: #1d232b; }
table { border-collapse: collapse; font-size: 14px; margin: 6px 0 14px; min-width: 520px; }
.cell table { min-width: 0; width: 100%; }
.cell h3:first-child { margin-top: 0; }
th, td { text-align: left; padding: 5px 12px; border-bottom: 1px solid #e3e6ea; vertical-align: top; }
th { background: #f0f2f5; font-weight: 600; }
td.v { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 13px; }
tr:nth-child(even) td { background: #fafbfc; }
footer { color: #7a838d; font-size: 12px; margin-top: 36px; }
"""


def _table_html(title: str, rows: list[tuple[str, str]], *, raw_values: bool = False) -> str:
    if not rows:
        return ""
    body = "".join(
        f"<tr><td>{html.escape(k)}</td><td class='v'>{v if raw_values else html.escape(v)}</td></tr>" for k, v in rows
    )
    return f"<h3>{html.escape(title)}</h3>\n<table><thead><tr><th>quantity</th><th>value</th></tr></thead>" \
           f"<tbody>{body}</tbody></table>\n"


def _figure_html(f: _Shown) -> str:
    cls = " class='wide'" if f.wide else ""
    if f.path is None:
        return f"<figure{cls}><div class='note'><b>{html.escape(f.title)}</b> — {html.escape(f.note)}</div></figure>"
    alt = html.escape(f.title, quote=True)
    return (
        f"<figure{cls} id='fig-{f.key}'><img src='{png_data_uri(f.path)}' alt='{alt}'>"
        f"<figcaption><b>{html.escape(f.title)}.</b> {html.escape(f.caption)}</figcaption></figure>"
    )


def _page(result: Any, sections: list[_Section], scene: Any, summary: list[tuple[str, str]], files: list[str]) -> str:
    status = ("<div class='status ok'>Pick: a collision-free grasp</div>" if result.ok else
              f"<div class='status nothing'>Nothing to pick — {html.escape(result.reason)}</div>")
    source = "a simulated bundle with ground truth" if scene is not None and scene.truth else "a scene bundle"
    nav = "".join(f"<a href='#{s.anchor}'>{html.escape(s.title)}</a>" for s in sections)
    parts = [
        "<!DOCTYPE html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>binpick — pick report ({'grasp' if result.ok else 'nothing to pick'})</title>",
        f"<style>{_CSS}</style></head><body><main>",
        "<h1>binpick — the report of one pick</h1>",
        f"<p class='sub'>Vision-guided bin picking after {PAPER}, on {source}. "
        f"binpick {html.escape(binpick.__version__)}.</p>",
        status,
        f"<nav>{nav}</nav>",
        "<h2 id='summary'>Summary</h2>",
        _table_html("Where to grasp", summary),
    ]
    if files:
        links = ", ".join(f"<a href='{html.escape(n, quote=True)}'>{html.escape(n)}</a>" for n in files)
        parts.append(f"<p class='sub'>Beside this page: {links}.</p>")
    for s in sections:
        parts.append(f"<h2 id='{s.anchor}'>{html.escape(s.title)}</h2>")
        if s.intro:
            parts.append(f"<p class='intro'>{html.escape(s.intro)}</p>")
        if s.note:
            parts.append(f"<div class='note'>{html.escape(s.note)}</div>")
        tables = "".join(_table_html(title, rows, raw_values=title == "Attitude") for title, rows in s.tables)
        if s.figures:
            cells = [_figure_html(f) for f in s.figures]
            half = [i for i, f in enumerate(s.figures) if not f.wide]
            if tables and len(half) % 2 == 1:  # the tables fill the place beside the last half-width figure
                cells.insert(half[-1] + 1, f"<div class='cell'>{tables}</div>")
                tables = ""
            parts.append("<div class='grid'>" + "".join(cells) + "</div>")
        elif len(s.tables) > 1:  # tables alone sit side by side
            cells = [f"<div class='cell'>{_table_html(t, r)}</div>" for t, r in s.tables]
            tables = "<div class='grid'>" + "".join(cells) + "</div>"
        parts.append(tables)
    parts.append("<footer>Every figure is also written as a PNG in figures/. Units: mm and degrees; world frame with "
                 "the bin floor at z = 0, z up.</footer>")
    parts.append("</main></body></html>")
    return "\n".join(parts) + "\n"


def _pick_section(outcome: Any, figs: _Figures, result: Any) -> _Section:
    from binpick.report.pick_strip import pick_strip_figure

    s = _Section("pick", "8. The pick, executed in simulation",
                 "The chosen grasp carried out by a parallel-jaw hand in MuJoCo: approach along the planned "
                 "direction, close, lift 100 mm, hold 1 s — as the PUMA arm did in the paper.")
    plan = result.intermediates.plan
    s.figures.append(figs.draw(
        "pick", "Pickup motion (Fig. 16)",
        "“Pickup motion by the PUMA arm” (Fig. 16), here the simulated hand at the end of each phase.",
        lambda: pick_strip_figure(outcome, gripper=getattr(plan, "gripper", None)), wide=True))
    s.tables.append(("Outcome", [
        ("lifted", "yes" if outcome.lifted else f"no — {outcome.reason}"),
        ("collided before closing", "yes" if outcome.collided_before_close else "no"),
        ("part picked", str(outcome.target_id)),
        ("lift of the part", _f(outcome.lift_height_mm, 1, " mm")),
        ("other parts lifted", ", ".join(map(str, outcome.others_lifted)) or "none"),
    ]))
    return s


def write_report(
    result: Any, out_dir: str | os.PathLike, *, scene: Any = None, errors: dict | None = None, outcome: Any = None
) -> Path:
    """Write the report of one pick: ``out_dir/report.html`` and its figures in ``out_dir/figures/``.

    The page follows the paper's Fig. 10: the three images, the needle diagram and normal-map picture,
    the region map with the target, the detailed needle diagram, the EGI, the PRISM elevation map as a
    perspective plot (Fig. 6), the finger clearance over the legal grasp configurations (Fig. 20 for
    ``simple`` and ``ring2d``, Fig. 26 for ``ring3d``), the chosen grasp on the elevation map
    (Figs. 21, 27) and on the photometric image, and tables of the numbers, the stage timings and,
    with ground truth, the errors. A "nothing to pick" result gives a page that says why, with the
    figures of the stages that ran.

    Parameters
    ----------
    result : PickResult
        From :func:`binpick.pipeline.run`, with its ``intermediates``.
    out_dir : path-like
        Created when missing; ``report.html`` and ``figures/*.png`` in it are overwritten.
    scene : Scene, optional
        The bundle the result came from: adds the stereo pair, the light directions and, when it has
        ground truth and ``errors`` is not given, the errors of :func:`binpick.eval.pick_errors`.
    errors : dict, optional
        Errors against ground truth to show (as from :func:`binpick.eval.pick_errors`); defaults to
        ``result.errors``, else computed from ``scene``.
    outcome : PickOutcome, optional
        The grasp executed in the simulator (:func:`binpick.sim.execute`): adds the pick, phase by
        phase, as the paper's Fig. 16.

    Returns
    -------
    Path
        The ``report.html`` written. It is self-contained: figures are embedded as PNG data URIs, the
        CSS is inline, and there is no script.

    Examples
    --------
    >>> import binpick as bp  # doctest: +SKIP
    >>> scene = bp.sim.make_scene(0, 10)  # doctest: +SKIP
    >>> write_report(bp.pipeline.run(scene), "out", scene=scene)  # doctest: +SKIP
    PosixPath('out/report.html')
    """
    out = Path(out_dir)
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("*.png"):
        old.unlink()
    if errors is None:
        errors = dict(result.errors) if result.errors else {}
        if not errors and scene is not None and scene.truth:
            from binpick.eval import pick_errors

            errors = pick_errors(result, scene)
    figs = _Figures(folder)
    sections = _build_sections(result, figs, scene, errors)
    if outcome is not None:
        sections.append(_pick_section(outcome, figs, result))
    files = [n for n in ("result.json", "elevation.ply") if (out / n).exists()]
    page = _page(result, sections, scene, _summary_rows(result, result.intermediates), files)
    path = out / REPORT_NAME
    path.write_text(page, encoding="utf-8")
    return path

"""Figures of grasp planning (Ikeuchi et al. 1986, Figs. 20, 21, 26, 27).

Matplotlib's object API (``matplotlib.figure.Figure``) is used, so nothing here touches pyplot's
global state and the figures render with the Agg canvas.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from binpick.errors import InputError
from binpick.grasp.clearance import finger_footprints
from binpick.grasp.plan import GraspPlan
from binpick.prism.maps import ElevationMap

__all__ = ["clearance_map", "clearance_profile", "footprints_on_elevation"]


def _torus_params(plan: GraspPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = plan.scored.configurations.params
    if "alpha" not in p or len(plan.scored) == 0:
        msg = "this figure needs a plan of the doughnut strategies (ring2d, ring3d) with scored configurations"
        raise InputError(msg)
    cls = p.get("grasp_class", np.full(len(plan.scored), 2.0))
    keep = cls == 2
    return np.degrees(p["alpha"][keep]) % 360, np.degrees(p["beta"][keep]), plan.scored.clearance[keep]


def clearance_profile(plan: GraspPlan, *, beta_deg: float = 0.0) -> Figure:
    """Fig. 20: the highest obstacle point relative to the work plane over ``alpha``.

    Plotted is ``-clearance`` (the paper's largest ``a(x-x0) + b(y-y0) + c(z-z0)``) of the class 2
    configurations at the tilt ``beta_deg`` nearest to the one asked for; the work plane is the
    horizontal line at 0 and the chosen configuration the box.
    """
    alpha, beta, clear = _torus_params(plan)
    b0 = beta[np.argmin(np.abs(beta - beta_deg))]
    sel = np.isclose(beta, b0)
    order = np.argsort(alpha[sel])
    fig = Figure(figsize=(6, 3.2))
    ax = fig.add_subplot()
    ax.plot(alpha[sel][order], -clear[sel][order], "-", color="k", lw=1.2, label="highest obstacle point")
    ax.axhline(0.0, color="tab:blue", lw=1, label="gripper work plane")
    if plan.best is not None:
        ax.plot([np.degrees(plan.best.params["alpha"]) % 360], [-plan.best.clearance], "s", mfc="none",
                mec="tab:red", ms=10, mew=2, label=f"chosen ({plan.best.clearance:.1f} mm clearance)")
    ax.set_xlabel("alpha (degrees about the ring axis)")
    ax.set_ylabel("height above work plane (mm)")
    ax.set_xlim(0, 360)
    ax.set_title(f"Finger clearance over alpha, beta = {b0:.1f}°")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def clearance_map(plan: GraspPlan) -> Figure:
    """Fig. 26: the highest obstacle point relative to the work plane over ``alpha`` and ``beta``.

    Cells below zero (blue) are collision-free; the contour is the work plane, the box the chosen
    configuration (greatest finger clearance).
    """
    alpha, beta, clear = _torus_params(plan)
    al, bl = np.unique(np.round(alpha, 6)), np.unique(np.round(beta, 6))
    img = np.full((len(bl), len(al)), np.nan)
    img[np.searchsorted(bl, np.round(beta, 6)), np.searchsorted(al, np.round(alpha, 6))] = -clear
    fig = Figure(figsize=(6.5, 3.6))
    ax = fig.add_subplot()
    lim = float(np.nanmax(np.abs(img))) or 1.0
    im = ax.pcolormesh(al, bl, img, cmap="coolwarm", vmin=-lim, vmax=lim, shading="nearest")
    if len(al) > 1 and len(bl) > 1 and np.nanmin(img) < 0 < np.nanmax(img):
        ax.contour(al, bl, img, levels=[0.0], colors="k", linewidths=1)
    if plan.best is not None:
        ax.plot([np.degrees(plan.best.params["alpha"]) % 360], [np.degrees(plan.best.params["beta"])], "s",
                mfc="none", mec="k", ms=10, mew=2)
    fig.colorbar(im, ax=ax, label="height above work plane (mm)")
    ax.set_xlabel("alpha (degrees)")
    ax.set_ylabel("beta (degrees)")
    ax.set_title("Highest obstacle point over legal grasp configurations")
    fig.tight_layout()
    return fig


def _shown_index(plan: GraspPlan) -> int:
    """The scored configuration that is ``plan.best`` (ties in clearance are broken by the planner), else the
    one with the greatest clearance."""
    conf = plan.scored.configurations
    if plan.best is None:
        return int(np.argmax(plan.scored.clearance))
    d = np.linalg.norm(conf.position - plan.best.position, axis=1) + np.linalg.norm(conf.closing - plan.best.closing,
                                                                                    axis=1)
    return int(np.argmin(d))


def footprints_on_elevation(plan: GraspPlan, elevation: ElevationMap, *, margin: float = 60.0) -> Figure:
    """Figs. 21, 27: the chosen configuration's finger footprints and centre on the elevation map.

    The view is cropped to ``margin`` mm about the grasp; with no grasp (a falsy plan) the best
    scored configuration is drawn dashed.
    """
    if plan.gripper is None:
        msg = "the plan carries no gripper; make it with binpick.grasp.plan"
        raise InputError(msg)
    fig = Figure(figsize=(5.5, 5))
    ax = fig.add_subplot()
    x0, x1, y0, y1 = elevation.extent
    h = elevation.step / 2
    im = ax.imshow(elevation.grid, origin="lower", extent=(x0 - h, x1 + h, y0 - h, y1 + h), cmap="viridis")
    fig.colorbar(im, ax=ax, label="height (mm)")
    if len(plan.scored):
        i = _shown_index(plan)
        conf = plan.scored.configurations.subset(np.array([i]))
        corners = finger_footprints(conf, plan.gripper)[0]
        style = {"fill": False, "lw": 2, "ec": "w" if plan else "r", "ls": "-" if plan else "--"}
        for finger in corners:
            ax.add_patch(Polygon(finger[:, :2], closed=True, **style))
        c = conf.position[0]
        ax.plot([c[0]], [c[1]], "+", color="w" if plan else "r", ms=14, mew=2)
        ax.plot(*conf.contacts[0, :, :2].T, ".", color="orange", ms=8)
        ax.set_xlim(c[0] - margin, c[0] + margin)
        ax.set_ylim(c[1] - margin, c[1] + margin)
        # colour by the heights in view, so the bin's walls far away do not flatten the scale
        i0, j0 = elevation.cell_of(c[:2] - margin)
        i1, j1 = elevation.cell_of(c[:2] + margin)
        window = elevation.grid[max(i0, 0) : max(i1 + 1, 0), max(j0, 0) : max(j1 + 1, 0)]
        if np.isfinite(window).any():
            im.set_clim(*np.nanpercentile(window, [1, 99]))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    title = "Chosen grasp: finger footprints" if plan else f"No collision-free grasp: {plan.reason[:50]}"
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig

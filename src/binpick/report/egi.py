"""Figure: an EGI drawn on the Gaussian sphere, each cell's mass as a needle along its normal, turned so
that the least-inertia axis lies along x (as Fig. 9 of Ikeuchi et al. 1986)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from binpick.egi import EGI

__all__ = ["egi_figure"]


def egi_figure(egi: EGI, *, title: str = "EGI", normalise_axes: bool = True) -> Figure:
    """The EGI as needles on a wire-frame sphere.

    Parameters
    ----------
    egi : EGI
    title : str
    normalise_axes : bool
        Turn the EGI so that its least-inertia axis lies along x and the viewer along z (Fig. 9).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color="0.8", linewidth=0.4)
    if egi:
        rot = egi.axes if normalise_axes else np.eye(3)
        full = egi.masses > 0
        n = egi.cell_normals[full] @ rot.T
        m = egi.masses[full]
        length = 0.6 * m / m.max()
        tips = n * (1 + length[:, None])
        for a, b in zip(n, tips, strict=True):
            ax.plot(*np.stack([a, b]).T, color="tab:blue", linewidth=1.0)
        c = egi.mass_center @ rot.T
        ax.scatter(*c, color="tab:red", s=20, label=f"mass centre (height {egi.height:.2f})")
        ax.legend(loc="lower left", fontsize=7)
    else:
        title = f"{title}: {egi.reason}"
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (least inertia)" if normalise_axes else "x")
    ax.set_ylabel("y")
    ax.set_zlabel("z (viewer)" if normalise_axes else "z")
    ax.set_title(title, fontsize=9)
    return fig

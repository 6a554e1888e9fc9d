"""Figures of PRISM stereo: the disparity map and the elevation map as a perspective plot.

The perspective plot follows the paper's Fig. 6 (Ikeuchi et al. 1986, "Output from the PRISM stereo
module shown as a perspective plot"): a wire mesh of the heights over the world XY grid.
"""

from __future__ import annotations

import os

import numpy as np

from binpick.prism.maps import DisparityMap, ElevationMap

__all__ = ["disparity_figure", "elevation_figure", "save_figure"]


def disparity_figure(disp: DisparityMap, *, title: str = "PRISM disparity"):
    """A matplotlib figure: the disparity (invalid pixels grey) beside the match quality.

    Parameters
    ----------
    disp : DisparityMap
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), constrained_layout=True)
    ax0, ax1 = fig.subplots(1, 2)
    d = np.where(disp.valid, disp.disparity, np.nan)
    cmap = _cmap("viridis")
    im = ax0.imshow(d, cmap=cmap, interpolation="nearest")
    ax0.set_title(f"{title} ({100 * disp.valid.mean():.0f}% valid)")
    fig.colorbar(im, ax=ax0, label="disparity (px)")
    iq = ax1.imshow(disp.quality, cmap="magma", vmin=0, vmax=1, interpolation="nearest")
    ax1.set_title("quality (2·agreement − 1)")
    fig.colorbar(iq, ax=ax1)
    for ax in (ax0, ax1):
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
    if disp.reason:
        fig.suptitle(disp.reason)
    return fig


def elevation_figure(
    elev: ElevationMap, *, title: str = "PRISM elevation map", max_lines: int = 60, elev_deg: float = 35.0,
    azim_deg: float = -60.0,
):
    """A matplotlib figure: the elevation map as a perspective wire plot (the paper's Fig. 6).

    Parameters
    ----------
    elev : ElevationMap
        NaN cells are left out of the mesh.
    title : str
    max_lines : int
        At most this many mesh lines each way (the grid is subsampled).
    elev_deg, azim_deg : float
        Viewing angles of the plot, degrees.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 6), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    g = np.asarray(elev.grid, dtype=np.float64)
    ny, nx = g.shape
    stride = max(1, int(np.ceil(max(ny, nx) / max_lines)))
    gs = g[::stride, ::stride]
    x = elev.origin[0] + elev.step * np.arange(0, nx, stride)
    y = elev.origin[1] + elev.step * np.arange(0, ny, stride)
    xx, yy = np.meshgrid(x, y)
    ax.plot_wireframe(xx, yy, np.ma.masked_invalid(gs), rstride=1, cstride=1, linewidth=0.5, color="k")
    unit = "mm" if elev.frame == "world" else "px"
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_zlabel("height (mm)")
    ax.view_init(elev=elev_deg, azim=azim_deg)
    known = np.isfinite(g).mean() * 100
    ax.set_title(f"{title} ({nx} × {ny} cells of {elev.step:g} {unit}, {known:.0f}% known)")
    return fig


def save_figure(fig, path: str | os.PathLike) -> None:
    """Write a figure (PNG, SVG or PDF, by the file's suffix)."""
    fig.savefig(os.fspath(path), dpi=120)


def _cmap(name: str):
    from matplotlib import colormaps

    return colormaps[name].with_extremes(bad="0.6")

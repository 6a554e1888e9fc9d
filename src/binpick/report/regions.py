"""Figure: the region map with the target region outlined (Ikeuchi et al. 1986, sec. 2.4 steps 3-4)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from skimage.segmentation import find_boundaries

from binpick.segment import Region, Regions

__all__ = ["region_map_figure"]


def region_map_figure(regions: Regions, target: Region | None = None, *, title: str = "region map") -> Figure:
    """Each region in its own colour, label and Euler number at its centroid, the target outlined in red.

    Parameters
    ----------
    regions : Regions
    target : Region, optional
        Outlined when given and truthy; a falsy target's reason goes into the title.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    h, w = regions.shape
    fig, ax = plt.subplots(figsize=(6, 6 * h / w + 0.5))
    rng = np.random.default_rng(0)
    colours = np.vstack([[0.1, 0.1, 0.1], rng.uniform(0.3, 0.95, size=(max(len(regions), 1), 3))])
    ax.imshow(colours[regions.labels], interpolation="nearest")
    for r in regions:
        ax.text(
            r.centroid[0],
            r.centroid[1],
            f"{r.label}\nE={r.euler_number}",
            ha="center",
            va="center",
            fontsize=7,
            color="black",
        )
    if target is not None and target:
        edge = find_boundaries(target.mask, mode="inner")
        overlay = np.zeros((h, w, 4))
        overlay[edge] = (1.0, 0.0, 0.0, 1.0)
        ax.imshow(overlay, interpolation="nearest")
        title = f"{title}: target {target.label} ({target.area} px, Euler {target.euler_number})"
    elif target is not None:
        title = f"{title}: no target ({target.reason})"
    ax.set_title(title, fontsize=8, wrap=True)
    ax.set_axis_off()
    fig.tight_layout()
    return fig

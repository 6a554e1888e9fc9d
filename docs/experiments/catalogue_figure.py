"""The catalogue's parts drawn from their meshes, with the symmetry found for each: docs/img/catalogue.png.

Question: do the parts built from code look like the machined parts they stand for, and what symmetry
does binpick find in each?
Command: ``python docs/experiments/catalogue_figure.py`` (a few seconds once the symmetries are cached).
Answer: the figure; the titles give each part's size and found rotation group (``C_inf`` an axis of
revolution, ``D_inf`` with the end-for-end flip, else the group's order).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

import binpick as bp

OUT = Path(__file__).resolve().parents[1] / "img" / "catalogue.png"


def _group(sym: bp.objects.Symmetry) -> str:
    if sym.axis is not None:
        return "D∞ (axis + flip)" if len(sym.group) > 1 else "C∞ (axis)"
    return f"order {len(sym.group)}"


def main() -> None:
    names = bp.objects.catalogue_names()
    fig = plt.figure(figsize=(12, 7.5))
    light = np.array([0.4, -0.5, 0.77])
    for k, name in enumerate(names):
        part = bp.objects.get(name)
        m = part.mesh
        ax = fig.add_subplot(2, 3, k + 1, projection="3d")
        shade = 0.35 + 0.6 * np.clip(m.face_normals @ (light / np.linalg.norm(light)), 0, 1)
        ax.add_collection3d(Poly3DCollection(m.triangles, facecolors=plt.cm.Greys(0.25 + 0.6 * shade),
                                             edgecolor="none"))
        r = part.bounding_radius
        for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            set_lim(-r, r)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=28, azim=-58)
        ax.set_axis_off()
        ext = " × ".join(f"{x:.0f}" for x in m.extents)
        ax.set_title(f"{name}: {ext} mm\n{_group(part.symmetry)}", fontsize=10)
    fig.tight_layout()
    fig.savefig(OUT, dpi=90)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()

"""Writing matplotlib figures as PNG files and embedding PNG files in HTML.

Every figure of :mod:`binpick.report` goes through :func:`save_png`, so they share one resolution and
are closed after writing (figures made with pyplot would otherwise pile up in its global registry).
"""

from __future__ import annotations

import base64
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

__all__ = ["DPI", "PNG_SIGNATURE", "png_data_uri", "save_png"]

DPI = 100
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def save_png(fig: Figure, path: str | os.PathLike, *, dpi: int = DPI) -> Path:
    """Write ``fig`` as a PNG, trimmed to its content, then close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Made with pyplot or with ``Figure()`` directly; either renders with the Agg canvas.
    path : path-like
        The file to write; its folder is created when missing.
    dpi : int
        Pixels per inch.

    Returns
    -------
    Path
        ``path``.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(p, format="png", dpi=dpi, bbox_inches="tight", facecolor="white")
    finally:
        plt.close(fig)
    return p


def png_data_uri(path: str | os.PathLike) -> str:
    """A ``data:image/png;base64,...`` URI holding the PNG file at ``path``.

    Raises
    ------
    ValueError
        The file is not a PNG (its first bytes are not the PNG signature).
    """
    data = Path(path).read_bytes()
    if not data.startswith(PNG_SIGNATURE):
        msg = f"{os.fspath(path)} is not a PNG file (it does not start with the PNG signature)"
        raise ValueError(msg)
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")

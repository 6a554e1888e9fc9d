"""Figure: the chosen grasp drawn on the photometric image (Ikeuchi et al. 1986, Figs. 15, 21 and 27).

The two fingers are the rectangular volumes of the paper's Fig. 15: each fingertip face (the footprint)
lies in the gripper work plane through the legal grasp points, and the finger rises from it against
the approach direction for the finger's length. Both faces and the contact points are projected into
the image with the photometric camera.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle
from numpy.typing import ArrayLike, NDArray

from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.grasp import Configurations, Grasp, Gripper, finger_footprints

__all__ = ["display_image", "finger_volumes", "grasp_on_image"]


def display_image(
    image: ArrayLike, *, gamma: float = 2.2, percentile: float = 99.5, white: float | None = None
) -> NDArray[np.float64]:
    """A linear brightness array scaled for display: ``(x / white) ** (1 / gamma)`` clipped to [0, 1].

    Parameters
    ----------
    image : (H, W) or (K, H, W) array_like
        A stack is averaged over its first axis (the three lights together).
    gamma : float
        Display gamma; 1 keeps the brightness linear.
    percentile : float
        The brightness that maps to white, as a percentile of the finite values.
    white : float, optional
        The brightness that maps to white, given directly (e.g. one scale for several images).

    Returns
    -------
    (H, W) float64 ndarray
    """
    a = np.asarray(image, dtype=np.float64)
    if a.ndim == 3:
        a = a.mean(axis=0)
    if a.ndim != 2:
        msg = f"image must be (H, W) or (K, H, W), got shape {a.shape}"
        raise InputError(msg)
    finite = a[np.isfinite(a)]
    if white is not None:
        top = float(white)
    else:
        top = float(np.percentile(finite, percentile)) if finite.size else 1.0
    scaled = np.clip(np.nan_to_num(a / (top if top > 0 else 1.0)), 0.0, 1.0)
    return scaled ** (1.0 / gamma)


def finger_volumes(grasp: Grasp, gripper: Gripper) -> NDArray[np.float64]:
    """Corners of both finger volumes of a grasp, world frame.

    Returns
    -------
    (2, 2, 4, 3) float64 ndarray
        ``[finger, face, corner]``: face 0 is the fingertip (the footprint in the work plane, as
        :func:`binpick.grasp.finger_footprints`), face 1 the same rectangle ``finger_length`` back
        along the approach direction.
    """
    conf = Configurations(grasp.position[None], grasp.approach[None], grasp.closing[None], np.array([grasp.opening]))
    tips = finger_footprints(conf, gripper)[0]
    backs = tips - gripper.finger_length * np.asarray(grasp.approach, dtype=np.float64)
    return np.stack([tips, backs], axis=1)


def _draw_grasp(ax: Axes, uv_fingers: NDArray, uv_contacts: NDArray, uv_centre: NDArray, uv_hand: NDArray,
                colour: str, dashed: bool) -> None:
    ls = "--" if dashed else "-"
    for finger in uv_fingers:
        tip, back = finger
        ax.add_patch(Polygon(back, closed=True, fill=False, ec=colour, lw=0.8, ls=ls, alpha=0.7))
        for a, b in zip(tip, back, strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], color=colour, lw=0.8, ls=ls, alpha=0.7)
        ax.add_patch(Polygon(tip, closed=True, fc=colour, ec=colour, lw=1.5, ls=ls, alpha=0.45))
    ax.annotate("", xy=uv_centre, xytext=uv_hand,
                arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.5, "ls": ls})
    ax.plot(*uv_contacts.T, "o", ms=5, mfc="orange", mec="k", mew=0.6, label="grasp points (contacts)")
    ax.plot(*uv_centre, "+", ms=12, mew=2, color=colour, label="grasp centre")


def grasp_on_image(
    image: ArrayLike,
    camera: Camera,
    grasp: Grasp,
    gripper: Gripper,
    *,
    target_mask: ArrayLike | None = None,
    zoom: float | None = None,
    title: str | None = None,
) -> Figure:
    """The grasp's two finger volumes, contacts and approach projected onto the photometric image.

    Parameters
    ----------
    image : (H, W) or (K, H, W) array_like
        The photometric image (a stack is averaged), linear brightness.
    camera : Camera
        The camera that took ``image`` (intrinsics and world-to-camera pose).
    grasp : Grasp
        World frame, mm. Drawn solid when collision-free, dashed red when not.
    gripper : Gripper
        Finger sizes.
    target_mask : (H, W) bool array_like, optional
        The target region, outlined in cyan.
    zoom : float, optional
        Half-size in pixels of a second, magnified panel about the grasp (kept inside the image); by default
        a seventh of the image's larger side; 0 for the whole image only.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InputError
        The image is not the camera's size, or the grasp lies behind the camera.
    """
    img = display_image(image)
    h, w = img.shape
    if (w, h) != (camera.width, camera.height):
        msg = f"the image is {w}x{h} px but the camera is {camera.width}x{camera.height}; pass the camera that took it"
        raise InputError(msg)
    vols = finger_volumes(grasp, gripper)
    hand = grasp.position - 1.5 * gripper.finger_length * np.asarray(grasp.approach)
    pts = np.concatenate([vols.reshape(-1, 3), grasp.contacts, grasp.position[None], hand[None]])
    uv = camera.project(pts)
    if not np.isfinite(uv).all():
        msg = "the grasp lies behind the photometric camera; is the camera pose world-to-camera?"
        raise InputError(msg)
    n = vols.reshape(-1, 3).shape[0]
    uv_f, uv_c, uv_p, uv_h = uv[:n].reshape(2, 2, 4, 2), uv[n : n + 2], uv[n + 2], uv[n + 3]
    colour, dashed = ("yellow", False) if grasp.collision_free else ("red", True)
    zoom = max(h, w) / 7 if zoom is None else float(zoom)
    zoom = min(zoom, w / 2, h / 2)
    cu = float(np.clip(uv_p[0], zoom - 0.5, w - 0.5 - zoom))
    cv = float(np.clip(uv_p[1], zoom - 0.5, h - 0.5 - zoom))

    panels = 2 if zoom else 1
    fig = Figure(figsize=(5.2 * panels, 5.2 * h / w + 0.6))
    axes = fig.subplots(1, panels, squeeze=False)[0]
    for k, ax in enumerate(axes):
        ax.imshow(img, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        if target_mask is not None:
            ax.contour(np.asarray(target_mask, dtype=float), levels=[0.5], colors="cyan", linewidths=0.8)
        _draw_grasp(ax, uv_f, uv_c, uv_p, uv_h, colour, dashed)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        if k == 1:
            ax.set_xlim(cu - zoom, cu + zoom)
            ax.set_ylim(cv + zoom, cv - zoom)
            ax.set_title(f"magnified, {2 * zoom:.0f} px across", fontsize=9)
        elif zoom:
            ax.add_patch(Rectangle((cu - zoom, cv - zoom), 2 * zoom, 2 * zoom, fill=False, ec="w", lw=0.8, ls=":"))
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
    axes[0].legend(loc="lower left", fontsize=7, framealpha=0.8)
    state = "collision-free" if grasp.collision_free else "colliding"
    default = f"{grasp.strategy} grasp, {state}: clearance {grasp.clearance:.1f} mm, opening {grasp.opening:.1f} mm"
    axes[0].set_title(title or default, fontsize=9)
    fig.tight_layout()
    return fig

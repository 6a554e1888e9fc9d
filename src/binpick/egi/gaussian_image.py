"""Orientation histograms: the discrete Extended Gaussian Image of a needle map (Ikeuchi et al. 1986,
sec. 2.3; Horn 1984)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick._validate import check_shape
from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.sphere import GeodesicSphere
from binpick.photometric.needle import NeedleMap

__all__ = ["EGI", "histogram"]

_DEFAULT_SPHERE = GeodesicSphere(3)


@dataclass(frozen=True)
class EGI:
    """The visible half of an Extended Gaussian Image, on the cells of a geodesic sphere.

    Attributes
    ----------
    masses : (C,) float64 ndarray
        Surface area per cell, normalised to sum to 1 (zeros when empty).
    cell_normals : (C, 3) float64 ndarray
        Mass-weighted mean normal of the samples in each cell (unit; zeros where the cell is empty);
        matching uses it to keep the sub-cell position of the mass.
    sphere : GeodesicSphere
    viewer : (3,) float64 ndarray
        Unit direction from the surface towards the viewer: the visible navel. ``(0, 0, -1)`` in the camera
        frame for an orthographic view; the reversed mean pixel ray of the region with a camera.
    mass_center : (3,) float64 ndarray
        Centre of mass of the normalised EGI (inside the unit ball).
    height : float
        Height of the mass centre above the visible hemisphere's base plane: apparent / actual area
        (Ikeuchi et al. 1986, sec. 2.3), in (0, 1].
    axes : (3, 3) float64 ndarray
        Rows: the axis of least inertia among axes perpendicular to ``viewer``, the axis of most inertia
        perpendicular to it and to ``viewer``, and ``viewer``. The sign of the first two is arbitrary.
    inertia : (2,) float64 ndarray
        Moments of inertia of the normalised EGI about the first two axes (least first).
    total_area : float
        Sum of the foreshortening weights: the surface area in units of a face-on pixel footprint
        (mm² for the prototypes, which know their scale).
    n_samples : int
        Pixels (or rays) that went in.
    reason : str
        Empty, or why there is no EGI (then the object is falsy and the arrays are zeros / NaN).
    """

    masses: NDArray[np.float64]
    cell_normals: NDArray[np.float64]
    sphere: GeodesicSphere
    viewer: NDArray[np.float64]
    mass_center: NDArray[np.float64]
    height: float
    axes: NDArray[np.float64]
    inertia: NDArray[np.float64]
    total_area: float
    n_samples: int
    reason: str = field(default="")

    def __bool__(self) -> bool:
        return not self.reason

    @property
    def anisotropy(self) -> float:
        """``(I_max - I_min) / (I_max + I_min)`` of the in-plane inertias: 0 when the roll about the viewer
        is not fixed by the least-inertia axis (a face-up torus), towards 1 for an elongated EGI."""
        s = float(self.inertia.sum())
        return float((self.inertia[1] - self.inertia[0]) / s) if s > 0 else 0.0


def _in_plane_axes(
    normals: NDArray[np.float64], weights: NDArray[np.float64], viewer: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Axes of least and most inertia perpendicular to ``viewer`` of unit masses ``weights`` at ``normals``.

    The inertia of a unit mass at ``n`` about an axis ``a`` through the sphere's centre is
    ``1 - (n·a)²``; among axes ``a ⟂ viewer`` the least-inertia one maximises ``aᵀ (Σ w t tᵀ) a`` with
    ``t`` the part of ``n`` perpendicular to ``viewer``.
    """
    helper = np.array([1.0, 0, 0]) if abs(viewer[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(viewer, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(viewer, e1)
    basis = np.stack([e1, e2])  # (2, 3)
    t = normals @ basis.T  # (N, 2)
    m = (t * weights[:, None]).T @ t
    evals, evecs = np.linalg.eigh(m)  # ascending: the last is the largest second moment
    a = evecs[:, 1] @ basis
    b = np.cross(viewer, a)
    axes = np.stack([a, b, viewer])
    total = weights.sum()
    inertia = np.array([total - evals[1], total - evals[0]])
    return axes, inertia


def egi_from_samples(
    normals: NDArray[np.float64],
    weights: NDArray[np.float64],
    viewer: NDArray[np.float64],
    sphere: GeodesicSphere,
    *,
    apparent: float,
) -> EGI:
    """The EGI of surface samples.

    Parameters
    ----------
    normals : (N, 3) ndarray
        Unit normals facing the viewer.
    weights : (N,) ndarray
        Surface area each sample stands for (any unit).
    viewer : (3,) ndarray
        Unit direction towards the viewer (the visible navel), same frame as ``normals``.
    sphere : GeodesicSphere
    apparent : float
        Apparent (projected) area of the samples, in the unit of ``weights``.
    """
    total = float(weights.sum())
    c = sphere.n_cells
    if len(normals) == 0 or total <= 0:
        return _empty(sphere, viewer, "no valid normals in the region")
    cells = sphere.cell(normals)
    masses = np.bincount(cells, weights=weights, minlength=c) / total
    sums = np.stack([np.bincount(cells, weights=weights * normals[:, k], minlength=c) for k in range(3)], 1)
    norm = np.linalg.norm(sums, axis=1, keepdims=True)
    cell_normals = np.divide(sums, norm, out=np.zeros_like(sums), where=norm > 0)
    w = weights / total
    axes, inertia = _in_plane_axes(normals, w, viewer)
    return EGI(
        masses=masses,
        cell_normals=cell_normals,
        sphere=sphere,
        viewer=viewer,
        mass_center=w @ normals,
        height=float(apparent / total),
        axes=axes,
        inertia=inertia,
        total_area=total,
        n_samples=len(normals),
    )


def _empty(sphere: GeodesicSphere, viewer: NDArray[np.float64], reason: str) -> EGI:
    c = sphere.n_cells
    return EGI(
        masses=np.zeros(c),
        cell_normals=np.zeros((c, 3)),
        sphere=sphere,
        viewer=viewer,
        mass_center=np.full(3, np.nan),
        height=float("nan"),
        axes=np.full((3, 3), np.nan),
        inertia=np.full(2, np.nan),
        total_area=0.0,
        n_samples=0,
        reason=reason,
    )


def foreshortening_weights(cos: NDArray[np.float64], min_cos: float) -> NDArray[np.float64]:
    """Surface area per unit of apparent area, ``1 / max(cos, min_cos)``, for ``cos = n·viewer``."""
    return 1.0 / np.maximum(cos, min_cos)


def histogram(
    needle: NeedleMap | ArrayLike,
    mask: ArrayLike | None = None,
    *,
    sphere: GeodesicSphere = _DEFAULT_SPHERE,
    camera: Camera | None = None,
    min_cos: float = 0.1,
) -> EGI:
    """The orientation histogram (discrete EGI) of a needle map over a region.

    Each valid pixel in ``mask`` adds to the cell of its normal the surface area it stands for: its
    footprint divided by the foreshortening ``|n·v|``, ``v`` the unit direction from the surface towards
    the camera. The masses are then normalised to sum to 1 (Ikeuchi et al. 1986, sec. 2.3).

    Parameters
    ----------
    needle : NeedleMap or (H, W, 3) array_like
        Unit normals in the camera frame, facing the camera; an array is taken as ground-truth normals
        (NaN where unknown).
    mask : (H, W) bool array_like or Region, optional
        The target region (a :class:`~binpick.segment.Region` is taken by its ``mask``); all valid
        pixels when omitted.
    sphere : GeodesicSphere
        The cells; level 3 (1280 cells, about 5.6° apart) by default.
    camera : Camera, optional
        Gives each pixel its own viewing ray (perspective); without it every pixel looks along
        camera z, i.e. ``v = (0, 0, -1)``.
    min_cos : float
        Floor on ``|n·v|`` so that grazing pixels weigh at most ``1 / min_cos``.

    Returns
    -------
    EGI
        Falsy, with the reason, when the mask holds no valid pixel.

    Raises
    ------
    InputError
        Shapes that disagree, a camera of another image size, ``min_cos`` outside (0, 1].

    Notes
    -----
    The pixel footprint is taken as constant over the region: without depth the ``z²`` growth of the
    footprint with distance is ignored, a small error for a part far from the camera relative to its size.
    ``height`` is ``pixels / Σ weights``, the apparent over actual area of the paper.

    Examples
    --------
    >>> import numpy as np
    >>> n = np.zeros((4, 4, 3)); n[..., 2] = -1
    >>> egi = histogram(n)
    >>> round(egi.height, 6), int(np.argmax(egi.masses)) == int(egi.sphere.cell([0, 0, -1]))
    (1.0, True)
    """
    if not isinstance(needle, NeedleMap):
        arr = np.asarray(needle, dtype=np.float64)
        check_shape(arr, ["H", "W", 3], name="needle")
        needle = NeedleMap.from_normals(arr)
    if not 0 < min_cos <= 1:
        msg = f"min_cos must be in (0, 1], got {min_cos}"
        raise InputError(msg)
    h, w = needle.shape
    if mask is None:
        m = np.ones((h, w), dtype=bool)
    else:
        m = np.asarray(getattr(mask, "mask", mask))
        if m.dtype != bool:
            msg = f"mask must be a boolean (H, W) array, got dtype {m.dtype}; use e.g. labels == k"
            raise InputError(msg)
        check_shape(m, [h, w], name="mask")
    sel = m & needle.valid
    if camera is not None:
        if (camera.height, camera.width) != (h, w):
            size = f"{camera.width}x{camera.height}"
            msg = f"camera is {size}, the needle map {w}x{h}; use camera.with_size({w}, {h})"
            raise InputError(msg)
        vv, uu = np.nonzero(sel)
        rays = camera.pixel_rays(np.stack([uu, vv], -1).astype(np.float64))
        views = -rays / np.linalg.norm(rays, axis=1, keepdims=True)
        mean = views.sum(0) if len(views) else np.array([0, 0, -1.0])
        viewer = mean / np.linalg.norm(mean)
    else:
        viewer = np.array([0.0, 0.0, -1.0])
        views = None
    if not sel.any():
        why = "the mask is empty" if not m.any() else "no valid normals in the mask"
        return _empty(sphere, viewer, why)
    n = needle.normals[sel].astype(np.float64)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    cos = np.abs(n @ viewer) if views is None else np.abs(np.einsum("ij,ij->i", n, views))
    weights = foreshortening_weights(cos, min_cos)
    return egi_from_samples(n, weights, viewer, sphere, apparent=float(len(n)))

"""Results of PRISM stereo: the disparity map and the elevation map."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick._validate import check_shape

__all__ = ["DisparityMap", "ElevationMap"]


@dataclass(frozen=True)
class DisparityMap:
    """Dense correspondence of the left image in the right one.

    A left pixel ``(u, v)`` matches the right pixel ``(u - disparity, v + vertical)``.

    Attributes
    ----------
    disparity : (H, W) float32 ndarray
        Horizontal disparity in pixels (positive for a standard left/right pair); NaN where invalid.
    vertical : (H, W) float32 ndarray
        Vertical offset in pixels (the images need not be rectified); NaN where invalid.
    quality : (H, W) float32 ndarray
        Match quality in [0, 1] (peak sign agreement and its distinctiveness).
    valid : (H, W) bool ndarray
    reason : str
        Empty, or why the map is all invalid (e.g. a textureless pair).
    grid : dict
        The paper-style coarse grid output (e.g. 36 × 26 cells): ``{'u', 'v', 'disparity', 'quality'}``.
    distinctiveness : (H, W) float32 ndarray or None
        Peak agreement minus the agreement of the best other peak, in [0, 1]; NaN where invalid.
    """

    disparity: NDArray[np.float32]
    vertical: NDArray[np.float32]
    quality: NDArray[np.float32]
    valid: NDArray[np.bool_]
    reason: str = ""
    grid: dict = field(default_factory=dict)
    distinctiveness: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        check_shape(self.disparity, ["H", "W"], name="disparity")
        h, w = self.disparity.shape
        for name in ("vertical", "quality", "valid"):
            check_shape(getattr(self, name), [h, w], name=name)
        if self.distinctiveness is not None:
            check_shape(self.distinctiveness, [h, w], name="distinctiveness")

    @property
    def shape(self) -> tuple[int, int]:
        return self.disparity.shape


@dataclass(frozen=True)
class ElevationMap:
    """World heights (z, mm, floor = 0) measured by stereo.

    Attributes
    ----------
    grid : (Ny, Nx) float32 ndarray
        Height on a regular world XY grid; NaN where nothing was measured. Cell ``(i, j)`` is centred
        at ``x = origin[0] + j * step``, ``y = origin[1] + i * step``.
    origin : (2,) ndarray
        World ``(x, y)`` of cell ``(0, 0)``'s centre, mm.
    step : float
        Grid spacing, mm.
    height : (H, W) float32 ndarray or None
        World z per pixel of the left stereo camera (NaN where unknown).
    points : (H, W, 3) float32 ndarray or None
        World XYZ per pixel of the left stereo camera.
    frame : {'world', 'pixel'}
        ``'world'``: the grid is on world XY (mm). ``'pixel'``: no camera was known, so the grid is the
        per-pixel height on the left image (x = u, y = v, step 1 pixel).
    """

    grid: NDArray[np.float32]
    origin: NDArray[np.float64]
    step: float
    height: NDArray[np.float32] | None = None
    points: NDArray[np.float32] | None = None
    frame: str = "world"

    def __post_init__(self) -> None:
        check_shape(self.grid, ["Ny", "Nx"], name="grid")
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=np.float64).reshape(2))

    @classmethod
    def from_grid(cls, grid: ArrayLike, origin: ArrayLike, step: float) -> ElevationMap:
        """An elevation map from a height grid alone (constructed scenes, tests)."""
        return cls(np.asarray(grid, dtype=np.float32), np.asarray(origin, dtype=np.float64), float(step))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the cell centres, mm."""
        ny, nx = self.grid.shape
        return (self.origin[0], self.origin[0] + (nx - 1) * self.step,
                self.origin[1], self.origin[1] + (ny - 1) * self.step)

    def cell_of(self, xy: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Nearest cell ``(i, j)`` of ``(..., 2)`` world points; may fall outside the grid."""
        p = np.asarray(xy, dtype=np.float64)
        j = np.rint((p[..., 0] - self.origin[0]) / self.step).astype(np.int64)
        i = np.rint((p[..., 1] - self.origin[1]) / self.step).astype(np.int64)
        return i, j

    def sample(self, xy: ArrayLike) -> NDArray[np.float32]:
        """Height at ``(..., 2)`` world points (nearest cell); NaN outside the grid or where unknown."""
        i, j = self.cell_of(xy)
        ny, nx = self.grid.shape
        inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
        out = np.full(i.shape, np.nan, dtype=np.float32)
        out[inside] = self.grid[i[inside], j[inside]]
        return out

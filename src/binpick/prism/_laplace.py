"""The 5-point Laplacian of a blurred image, as values or as the bordered signs the fast matcher takes.

OpenCV's ``Laplacian`` (``ksize=1``) runs a general 3 × 3 filter; the fast matcher takes the Laplacian of
each band of blurred rows while it is in cache (:func:`binpick.prism._gauss.pair_log`), one row at a time
(:func:`laplacian_row`, compiled), and the signs straight into the array with a border of False that
:func:`binpick.prism._warped.warped_windows` takes.

* :func:`laplacian_numpy` and :func:`laplacian_signs_numpy`: the references (``pair_log``'s twin is made of
  them);
* :func:`laplacian_row`: one row, from the rows above and below.

Borders are reflected without repeating the edge (OpenCV's ``BORDER_REFLECT_101``). Both add
``(up + down) + (left + right) - 4 centre`` in float32 in that order, so the compiled rows and the
references agree bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from binpick.prism._borders import reflected

__all__ = ["laplacian_numpy", "laplacian_row", "laplacian_signs_numpy"]

_F32 = NDArray[np.float32]


def laplacian_numpy(image: _F32) -> _F32:
    """The 5-point Laplacian ``f(u, v ± 1) + f(u ± 1, v) - 4 f(u, v)``.

    Parameters
    ----------
    image : (H, W) float32 ndarray

    Returns
    -------
    (H, W) float32 ndarray
        Borders reflected (``BORDER_REFLECT_101``).
    """
    p = np.pad(_checked(image), 1, mode="reflect")
    return (p[:-2, 1:-1] + p[2:, 1:-1]) + (p[1:-1, :-2] + p[1:-1, 2:]) - np.float32(4.0) * p[1:-1, 1:-1]


def laplacian_signs_numpy(image: _F32) -> NDArray[np.bool_]:
    """Where :func:`laplacian_numpy` is positive, with a one-pixel border of False: ``(H + 2, W + 2)`` bool."""
    lap = laplacian_numpy(image)
    out = np.zeros((lap.shape[0] + 2, lap.shape[1] + 2), np.bool_)
    out[1:-1, 1:-1] = lap > 0
    return out


@njit(cache=True, nogil=True)
def laplacian_row(up, centre, down, row):  # pragma: no cover - compiled
    """The Laplacian of the row ``centre`` into ``row``, ``up`` and ``down`` the rows beside it (already
    reflected at the image's edges): the inner columns in a loop the compiler vectorises."""
    w = centre.size
    four = np.float32(4.0)
    for u in range(1, w - 1):
        row[u] = (up[u] + down[u]) + (centre[u - 1] + centre[u + 1]) - four * centre[u]
    for u in (0, w - 1):
        row[u] = (up[u] + down[u]) + (centre[reflected(u - 1, w)] + centre[reflected(u + 1, w)]) - four * centre[u]


def _checked(image: _F32) -> _F32:
    a = np.ascontiguousarray(image, dtype=np.float32)
    if a.ndim != 2 or a.size == 0:
        msg = f"the Laplacian needs a non-empty (H, W) image, got shape {a.shape}"
        raise ValueError(msg)
    return a

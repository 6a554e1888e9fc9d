"""Segmentation's pixel loops, each a compiled kernel beside its numpy twin (same signature, same result).

* :func:`grow`: boundary pixels handed, one ring per step, to a neighbouring region they join smoothly.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["grow", "grow_numba", "grow_numpy"]


def grow_numpy(
    comp: NDArray[np.int64], valid: NDArray[np.bool_], right: NDArray[np.bool_], down: NDArray[np.bool_], steps: int
) -> NDArray[np.int64]:
    """Hand boundary pixels, one ring per step, to a neighbouring region they join smoothly.

    Parameters
    ----------
    comp : (H, W) int64 ndarray
        Region label per pixel, -1 where none.
    valid : (H, W) bool ndarray
        Pixels that may join a region.
    right, down : (H, W - 1) and (H - 1, W) bool ndarray
        Whether the edge to the right and the one below each pixel are smooth.
    steps : int
        Rings at most.

    Returns
    -------
    (H, W) int64 ndarray
        The labels grown: a free valid pixel takes the label of its first smoothly joined labelled
        neighbour (right, left, below, above) as labelled at the start of the step.
    """
    comp = comp.copy()
    # whether the edge to each of the four neighbours (right, left, below, above) is smooth, per pixel
    smooth = (
        np.pad(right, ((0, 0), (0, 1))), np.pad(right, ((0, 0), (1, 0))),
        np.pad(down, ((0, 1), (0, 0))), np.pad(down, ((1, 0), (0, 0))),
    )
    for _ in range(steps):
        free = valid & (comp < 0)
        if not free.any():
            break
        new = np.full_like(comp, -1)
        # the label of each of the four neighbours, in the order of ``smooth``
        padded = np.pad(comp, 1, constant_values=-1)
        labels = (padded[1:-1, 2:], padded[1:-1, :-2], padded[2:, 1:-1], padded[:-2, 1:-1])
        for lab, ok in zip(labels, smooth, strict=True):
            take = free & (new < 0) & ok & (lab >= 0)
            new[take] = lab[take]
        if not (new >= 0).any():
            break
        comp = np.where(new >= 0, new, comp)
    return comp


@njit(cache=True, nogil=True)
def _grow(comp, valid, right, down, steps):  # pragma: no cover - compiled
    h, w = comp.shape
    cur = comp.copy()
    nxt = comp.copy()
    for _ in range(steps):
        changed = False
        for v in range(h):
            for u in range(w):
                nxt[v, u] = cur[v, u]
                if not valid[v, u] or cur[v, u] >= 0:
                    continue
                if u + 1 < w and right[v, u] and cur[v, u + 1] >= 0:
                    nxt[v, u] = cur[v, u + 1]
                elif u >= 1 and right[v, u - 1] and cur[v, u - 1] >= 0:
                    nxt[v, u] = cur[v, u - 1]
                elif v + 1 < h and down[v, u] and cur[v + 1, u] >= 0:
                    nxt[v, u] = cur[v + 1, u]
                elif v >= 1 and down[v - 1, u] and cur[v - 1, u] >= 0:
                    nxt[v, u] = cur[v - 1, u]
                else:
                    continue
                changed = True
        if not changed:
            break
        cur, nxt = nxt, cur
    return cur


def grow_numba(
    comp: NDArray[np.int64], valid: NDArray[np.bool_], right: NDArray[np.bool_], down: NDArray[np.bool_], steps: int
) -> NDArray[np.int64]:
    """The compiled twin of :func:`grow_numpy` (same signature, same result)."""
    c = np.ascontiguousarray
    return _grow(c(comp, dtype=np.int64), c(valid, dtype=np.bool_), c(right, dtype=np.bool_),
                 c(down, dtype=np.bool_), int(steps))


grow = grow_numba

"""The EGI match score kernel: von Mises–Fisher correlation of two weighted point sets on the sphere.

``correlation(p, w, q, o, rotations, kappa)[b] = Σ_ij w_i o_j exp(kappa ((R_b p_i)·q_j - 1))``, pairs
further apart than where the kernel falls below ``exp(-_CUT)`` left out. :func:`correlation_numpy` is the
reference; :func:`correlation` the numba kernel with the same signature (a test checks they agree).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["correlation", "correlation_numpy"]

_CUT = 9.0  # exp(-9) ≈ 1.2e-4 of the peak


def correlation_numpy(
    p: NDArray[np.float64],
    w: NDArray[np.float64],
    q: NDArray[np.float64],
    o: NDArray[np.float64],
    rotations: NDArray[np.float64],
    kappa: float,
) -> NDArray[np.float64]:
    """Reference implementation.

    Parameters
    ----------
    p : (P, 3) ndarray
        Unit vectors of the first set (to be rotated).
    w : (P,) ndarray
        Their weights.
    q : (O, 3) ndarray
        Unit vectors of the second set.
    o : (O,) ndarray
        Their weights.
    rotations : (B, 3, 3) ndarray
    kappa : float
        Concentration of the kernel (about ``1 / σ²``, σ in radians).

    Returns
    -------
    (B,) ndarray
    """
    rp = np.einsum("bij,pj->bpi", rotations, p)
    d = np.einsum("bpi,oi->bpo", rp, q)
    k = np.where(kappa * (1 - d) < _CUT, np.exp(kappa * (d - 1)), 0.0)
    return np.einsum("bpo,p,o->b", k, w, o)


@numba.njit(cache=True, fastmath=True)
def _correlation_nb(p, w, q, o, rotations, kappa):  # pragma: no cover - compiled
    nb, npts, nq = rotations.shape[0], p.shape[0], q.shape[0]
    out = np.zeros(nb)
    lim = 1.0 - _CUT / kappa
    for b in range(nb):
        r = rotations[b]
        s = 0.0
        for i in range(npts):
            x = r[0, 0] * p[i, 0] + r[0, 1] * p[i, 1] + r[0, 2] * p[i, 2]
            y = r[1, 0] * p[i, 0] + r[1, 1] * p[i, 1] + r[1, 2] * p[i, 2]
            z = r[2, 0] * p[i, 0] + r[2, 1] * p[i, 1] + r[2, 2] * p[i, 2]
            acc = 0.0
            for j in range(nq):
                d = x * q[j, 0] + y * q[j, 1] + z * q[j, 2]
                if d > lim:
                    acc += o[j] * np.exp(kappa * (d - 1.0))
            s += w[i] * acc
        out[b] = s
    return out


def correlation(
    p: NDArray[np.float64],
    w: NDArray[np.float64],
    q: NDArray[np.float64],
    o: NDArray[np.float64],
    rotations: NDArray[np.float64],
    kappa: float,
) -> NDArray[np.float64]:
    """Numba kernel; same parameters and result as :func:`correlation_numpy`."""
    return _correlation_nb(
        np.ascontiguousarray(p, dtype=np.float64),
        np.ascontiguousarray(w, dtype=np.float64),
        np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(o, dtype=np.float64),
        np.ascontiguousarray(rotations, dtype=np.float64).reshape(-1, 3, 3),
        float(kappa),
    )

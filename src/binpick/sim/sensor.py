"""The sensor: photon shot noise, read noise and quantisation of a linear radiance image."""

from __future__ import annotations

import numpy as np

__all__ = ["expose"]


def expose(
    radiance: np.ndarray,
    *,
    white: float,
    bits: int,
    full_well: float,
    read_noise: float,
    rng: np.random.Generator | None,
) -> np.ndarray:
    """Digitise a linear image.

    Parameters
    ----------
    radiance : (H, W) ndarray
        Linear scene radiance (renderer units).
    white : float
        Radiance that maps to 90 % of the sensor's range; brighter pixels saturate beyond 111 %.
    bits : {8, 12, 16}
        Bit depth; values are stored as they come from the converter (0 .. 2**bits - 1).
    full_well : float
        Electrons collected at radiance ``white``; shot noise is Poisson in electrons.
    read_noise : float
        Standard deviation of the read noise, electrons.
    rng : numpy.random.Generator or None
        None turns noise off (only quantisation remains).

    Returns
    -------
    (H, W) uint16 or uint8 ndarray
    """
    top = 2**bits - 1
    electrons = np.clip(np.asarray(radiance, dtype=np.float64), 0, None) * (full_well / white)
    if rng is not None:
        electrons = rng.poisson(electrons).astype(np.float64) + rng.normal(0.0, read_noise, electrons.shape)
    dn = np.clip(np.rint(electrons * (0.9 * top / full_well)), 0, top)
    return dn.astype(np.uint8 if bits == 8 else np.uint16)

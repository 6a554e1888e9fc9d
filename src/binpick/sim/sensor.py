"""The sensor: photon shot noise, read noise, the camera's response curve and quantisation of a radiance image."""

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
    response_gamma: float = 1.0,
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
    response_gamma : float
        The response curve: the converter's value is ``0.9 top (e / full_well)^(1 / response_gamma)``
        for ``e`` electrons (1 is a linear sensor).

    Returns
    -------
    (H, W) uint16 or uint8 ndarray
    """
    top = 2**bits - 1
    electrons = np.clip(np.asarray(radiance, dtype=np.float64), 0, None) * (full_well / white)
    if rng is not None:
        electrons = rng.poisson(electrons).astype(np.float64) + rng.normal(0.0, read_noise, electrons.shape)
    x = np.clip(electrons, 0, None) / full_well
    if response_gamma != 1.0:
        x = x ** (1.0 / response_gamma)
    dn = np.clip(np.rint(x * (0.9 * top)), 0, top)
    return dn.astype(np.uint8 if bits == 8 else np.uint16)

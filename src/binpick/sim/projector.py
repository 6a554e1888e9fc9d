"""The stereo pair's projectors: the patterns they cast and the defocus of a laser-dot projector.

``random``
    A binary random texture of ``RigSettings.texture_size`` cells, sharp at every depth (the paper's
    slide projector, Ikeuchi et al. 1986, Fig. 4).
``dots``
    Sparse pseudo-random laser dots, as the structured-light cameras people buy project: one dot in each
    cell of a jittered grid, a few image pixels wide, each with its own brightness, covering about
    ``dot_fill`` of the image. The projector's lens is focused at ``projector_focus_mm``; off that plane
    each dot is blurred by a defocus disc of ``projector_aperture_mm · |1/z − 1/z_focus|`` radians, so
    the farther a surface lies from the focal plane the softer its dots.
``speckle``
    Fully developed laser speckle from a diffuser: the intensity of a circular pupil's random-phase
    field, exponentially distributed, its grain ``speckle_grain_px`` image pixels across. The
    view-dependent (subjective) speckle each camera's own aperture would add is not modelled.
``none``
    Uniform flood light: the parts' and the bin's own shading is all the texture there is.

The pattern is an irradiance bitmap for Mitsuba's ``projector`` emitter. Defocus cannot be put in one
bitmap (the blur depends on the depth of the surface it falls on), so a ``dots`` image is rendered once
for each of a few blur levels and the renders are blended per pixel by the depth its surface point lies
at (:func:`defocus_weights`): the renders share their camera rays and samples, and the light is linear
in the bitmap.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PROJECTORS", "blur_levels", "defocus_px", "defocus_weights", "dots_pattern", "pattern", "speckle_pattern",
    "texture_shape",
]

PROJECTORS = ("random", "dots", "speckle", "none")
_TEXELS_PER_PX = 2.0  # bitmap texels per image pixel at the image centre (dots and speckle)
_LEVELS = 3  # blur levels a dots image is rendered at


def texture_shape(width: int, fov_deg: float, projector_fov_deg: float, aspect: float) -> tuple[int, int]:
    """``(height, width)`` of a bitmap with ``_TEXELS_PER_PX`` texels per image pixel of a camera of
    ``width`` pixels and ``fov_deg``, for a projector of ``projector_fov_deg``; ``aspect`` = h / w."""
    ratio = np.tan(np.radians(projector_fov_deg) / 2) / np.tan(np.radians(fov_deg) / 2)
    w = round(_TEXELS_PER_PX * width * ratio)
    return round(w * aspect), w


def dots_pattern(shape: tuple[int, int], *, fill: float, dot_px: float, seed: int | list[int]) -> NDArray[np.float32]:
    """Sharp laser dots on black: one dot per cell of a jittered grid, Gaussian spots of FWHM ``dot_px``
    image pixels, brightness drawn from 0.5 .. 1, the grid's pitch set so that about ``fill`` of the area
    lies within the spots' half-maximum discs.

    Parameters
    ----------
    shape : (int, int)
        Bitmap ``(height, width)``, texels.
    fill : float
        Share of the area covered, 0 < fill < 0.5.
    dot_px : float
        Spot FWHM, image pixels.
    seed : int or list of int

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    fwhm = dot_px * _TEXELS_PER_PX
    pitch = np.sqrt(np.pi * (fwhm / 2) ** 2 / fill)
    gy, gx = np.mgrid[0 : h / pitch, 0 : w / pitch]
    cy = (gy.ravel() + rng.uniform(0.15, 0.85, gy.size)) * pitch
    cx = (gx.ravel() + rng.uniform(0.15, 0.85, gx.size)) * pitch
    amp = rng.uniform(0.5, 1.0, cy.size)
    sigma = fwhm / 2.3548
    out = np.zeros(shape, np.float32)
    r = int(np.ceil(3 * sigma))
    oy, ox = np.mgrid[-r : r + 1, -r : r + 1]
    for y, x, a in zip(cy, cx, amp, strict=True):
        iy, ix = round(float(y)), round(float(x))
        spot = a * np.exp(-((oy + iy - y) ** 2 + (ox + ix - x) ** 2) / (2 * sigma**2))
        y0, y1, x0, x1 = iy - r, iy + r + 1, ix - r, ix + r + 1
        sy0, sx0 = max(0, -y0), max(0, -x0)
        y0, x0, y1, x1 = max(y0, 0), max(x0, 0), min(y1, h), min(x1, w)
        if y1 > y0 and x1 > x0:
            sub = out[y0:y1, x0:x1]
            np.maximum(sub, spot[sy0 : sy0 + y1 - y0, sx0 : sx0 + x1 - x0], out=sub)
    return out


def speckle_pattern(shape: tuple[int, int], *, grain_px: float, seed: int | list[int]) -> NDArray[np.float32]:
    """Fully developed speckle: ``|F⁻¹{pupil · e^{iφ}}|²`` with φ uniform, a circular pupil whose size
    makes the grain (the intensity's autocorrelation width, about ``N / pupil diameter``) ``grain_px``
    image pixels; scaled so that its mean is 0.4 (most of it then lies below 1).

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    fy, fx = np.meshgrid(np.fft.fftfreq(h), np.fft.fftfreq(w), indexing="ij")
    radius = 1.0 / (2.0 * grain_px * _TEXELS_PER_PX)  # cycles per texel: the pupil's radius
    pupil = (fx**2 + fy**2) <= radius**2
    field = np.fft.ifft2(pupil * np.exp(2j * np.pi * rng.random(shape)))
    inten = np.abs(field) ** 2
    return np.clip(0.4 * inten / inten.mean(), 0.0, 1.0).astype(np.float32)


def pattern(kind: str, shape: tuple[int, int], *, random_cells: tuple[int, int], fill: float, dot_px: float,
            grain_px: float, seed: int) -> tuple[NDArray[np.float32], str]:
    """The bitmap of projector ``kind`` and Mitsuba's filter for it (``'nearest'`` or ``'bilinear'``).

    ``random`` ignores ``shape`` (its bitmap is ``random_cells`` = (w, h) cells, as the paper's slide);
    the others are ``shape`` texels.
    """
    if kind == "random":
        w, h = random_cells
        return (np.random.default_rng([seed, 7]).random((h, w)) > 0.5).astype(np.float32), "nearest"
    if kind == "dots":
        return dots_pattern(shape, fill=fill, dot_px=dot_px, seed=[seed, 8]), "bilinear"
    if kind == "speckle":
        return speckle_pattern(shape, grain_px=grain_px, seed=[seed, 9]), "bilinear"
    if kind == "none":
        return np.full((8, 8), 0.5, np.float32), "nearest"
    msg = f"projector must be one of {PROJECTORS}, got {kind!r}"
    raise ValueError(msg)


def defocus_px(distance: NDArray | float, *, focus_mm: float, aperture_mm: float, focal_px: float) -> NDArray:
    """Standard deviation (image px) of the defocus blur of a dot falling at ``distance`` mm along the
    projector's axis: the defocus disc's angular diameter ``aperture · |1/z − 1/z_focus|`` in image
    pixels of ``focal_px``, over 2 (a disc of diameter c is near a Gaussian of σ ≈ c / 2 at this size)."""
    z = np.asarray(distance, dtype=np.float64)
    return 0.5 * aperture_mm * focal_px * np.abs(1.0 / z - 1.0 / focus_mm)


def blur_levels(max_sigma_px: float) -> NDArray[np.float64]:
    """The blur levels (image px) a dots image is rendered at: 0 .. ``max_sigma_px`` evenly."""
    return np.linspace(0.0, max(max_sigma_px, 1e-6), _LEVELS)


def blurred(texture: NDArray[np.float32], sigma_px: float) -> NDArray[np.float32]:
    """``texture`` blurred by a Gaussian of ``sigma_px`` image pixels (in texels, ``_TEXELS_PER_PX`` as many)."""
    if sigma_px <= 0:
        return texture
    import cv2

    return cv2.GaussianBlur(texture, (0, 0), sigma_px * _TEXELS_PER_PX)


def defocus_weights(sigma: NDArray, levels: NDArray) -> NDArray[np.float32]:
    """``(K, H, W)`` weights that blend renders at blur ``levels`` into the blur ``sigma`` of each pixel
    (linear between the two nearest levels; NaN, where no surface is seen, takes the sharpest)."""
    s = np.where(np.isfinite(sigma), np.clip(sigma, levels[0], levels[-1]), levels[0])
    k = np.clip(np.searchsorted(levels, s, side="right") - 1, 0, len(levels) - 2)
    t = (s - levels[k]) / (levels[k + 1] - levels[k])
    out = np.zeros((len(levels), *s.shape), np.float32)
    np.put_along_axis(out, k[None], (1 - t)[None].astype(np.float32), 0)
    np.put_along_axis(out, (k + 1)[None], t[None].astype(np.float32), 0)
    return out

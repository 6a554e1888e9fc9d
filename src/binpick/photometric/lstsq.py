"""The least-squares baseline (Woodham 1980) and light directions estimated from the calibration sphere."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick._validate import as_image_stack, check_shape
from binpick.errors import CalibrationError, InputError
from binpick.geometry import Camera
from binpick.photometric.images import as_mask, check_not_black, dark_level, laplacian_noise, per_channel
from binpick.photometric.needle import NeedleMap, Reason
from binpick.photometric.sphere import find_sphere

__all__ = ["LightEstimate", "estimate_lights", "least_squares"]


def least_squares(
    images: ArrayLike | Sequence[ArrayLike],
    lights: ArrayLike,
    *,
    mask: ArrayLike | None = None,
    dark: float | ArrayLike = 0.0,
) -> NeedleMap:
    """Lambertian photometric stereo by least squares (Woodham 1980): ``g = L⁺ I``, ``n = g / |g|``.

    Parameters
    ----------
    images : (K, H, W) array_like, K >= 3
        Brightness under each light, any integer or float dtype.
    lights : (K, 3) array_like
        Per image, the direction from the surface towards the light in the camera frame (OpenCV),
        scaled by the light's relative intensity (unit rows when the images are already divided
        by their lights' intensities).
    mask : (H, W) array_like of bool, optional
        Pixels to solve; the rest get ``Reason.MASKED``.
    dark : float or (K,) array_like
        A channel below it is shadow (default 0: no pixel is).

    Returns
    -------
    NeedleMap
        ``albedo`` is ``|g|`` (image units per unit light); a solution facing away from the camera
        (n_z >= 0) or of zero length is IMPOSSIBLE.

    Raises
    ------
    InputError
        Fewer than three images, lights not ``(K, 3)``, coplanar lights, non-finite values.

    References
    ----------
    R. J. Woodham, "Photometric method for determining surface orientation from multiple images",
    Optical Engineering 19(1), 1980. doi:10.1117/12.7972479
    """
    imgs = as_image_stack(images)
    k, h, w = imgs.shape
    if k < 3:
        msg = f"least squares needs at least 3 images, got {k}"
        raise InputError(msg)
    lv = np.asarray(lights, dtype=np.float64)
    check_shape(lv, [k, 3], name="lights")
    if not np.isfinite(lv).all() or (np.linalg.norm(lv, axis=1) < 1e-12).any():
        msg = "lights has zero-length or non-finite rows; give a direction (times intensity) per image"
        raise InputError(msg)
    sv = np.linalg.svd(lv, compute_uv=False)
    if sv[-1] < 1e-6 * sv[0]:
        msg = (
            f"lights are coplanar (singular values {sv.round(6).tolist()}); least squares needs three "
            f"independent directions"
        )
        raise InputError(msg)
    pinv = np.linalg.pinv(lv).astype(np.float32)
    # Row by row rather than a (3, K) @ (K, H*W) product, so that no BLAS threads join in.
    g = np.zeros((3, h, w), dtype=np.float32)
    for c in range(3):
        for j in range(k):
            g[c] += pinv[c, j] * imgs[j]
    albedo = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    with np.errstate(divide="ignore", invalid="ignore"):
        normals = np.moveaxis(g / albedo, 0, -1)
    reason = np.zeros((h, w), dtype=np.uint8)
    reason[~(albedo > 0) | ~(normals[..., 2] < 0)] = Reason.IMPOSSIBLE
    dk = np.asarray(dark, dtype=np.float32)
    dk = np.full(k, float(dk), np.float32) if dk.ndim == 0 else dk
    check_shape(dk, [k], name="dark")
    reason[(imgs < dk[:, None, None]).any(0)] = Reason.SHADOW
    if mask is not None:
        reason[~as_mask(mask, (h, w), name="mask")] = Reason.MASKED
    valid = reason == Reason.OK
    normals[~valid] = np.nan
    albedo[~valid] = np.nan
    return NeedleMap(normals.astype(np.float32, copy=False), valid, albedo, reason)


@dataclass(frozen=True)
class LightEstimate:
    """Lights estimated from a calibration object.

    Attributes
    ----------
    directions : (K, 3) float64 ndarray
        Unit vectors from the surface towards each light, camera frame (OpenCV).
    intensities : (K,) float64 ndarray
        Each light's intensity times the calibration object's albedo, image units.
    rms : (K,) float64 ndarray
        Root-mean-square residual of the Lambertian fit over the pixels used, image units.
    used : (K,) int64 ndarray
        Pixels used per light (lit, not specular).
    """

    directions: NDArray[np.float64]
    intensities: NDArray[np.float64]
    rms: NDArray[np.float64]
    used: NDArray[np.int64]

    @property
    def vectors(self) -> NDArray[np.float64]:
        """``(K, 3)`` directions times intensities: the ``lights`` argument of :func:`least_squares`."""
        return self.directions * self.intensities[:, None]


def estimate_lights(
    images: ArrayLike | Sequence[ArrayLike],
    *,
    normals: ArrayLike | None = None,
    mask: ArrayLike | None = None,
    camera: Camera | None = None,
    dark: float | ArrayLike | None = None,
    iterations: int = 10,
) -> LightEstimate:
    """Light directions and intensities from a calibration object, by a specular-free Lambertian fit.

    Each light's vector ``s`` solves ``I = n · s`` by least squares over the object's pixels,
    refitted while leaving out pixels in attached shadow (predicted or measured below the dark
    level) and pixels whose residual exceeds three robust standard deviations (the specular
    highlight, which a Lambertian model cannot explain).

    Parameters
    ----------
    images : (K, H, W) array_like
        The calibration object under each light.
    normals : (H, W, 3) array_like, optional
        Its normals (camera frame, facing the camera). Without them the object is taken to be a
        sphere and found in the images (:func:`binpick.photometric.find_sphere`).
    mask : (H, W) array_like of bool, optional
        Pixels with known normals; required with ``normals``.
    camera : Camera, optional
        For the perspective-correct normals of a found sphere.
    dark : float or (K,) array_like, optional
        Shadow level; by default as in :func:`binpick.photometric.calibrate`.
    iterations : int
        Refits.

    Raises
    ------
    InputError
        Normals without a mask, shapes that disagree, all-black images.
    CalibrationError
        No sphere found, or too few lit pixels for a light.
    """
    imgs = as_image_stack(images)
    k, h, w = imgs.shape
    if normals is None:
        fit = find_sphere(imgs, camera=camera)
        nrm, _ = fit.normal_map((h, w))
        msk = fit.inner_mask((h, w))
    else:
        if mask is None:
            msg = "give mask with normals: the pixels where the normals are known"
            raise InputError(msg)
        nrm = np.asarray(normals, dtype=np.float64)
        check_shape(nrm, [h, w, 3], name="normals")
        msk = as_mask(mask, (h, w), name="mask") & np.isfinite(nrm).all(-1)
    check_not_black(imgs, msk)
    noise = laplacian_noise(imgs, msk)
    if dark is None:
        dk = dark_level(imgs, msk, noise)
    elif np.ndim(dark) == 0:
        dk = np.full(k, float(dark), np.float32)
    else:
        dk = per_channel(dark, "dark") if k == 3 else np.asarray(dark, np.float32)
    n = nrm[msk]
    dirs, ints, rms, used = np.zeros((k, 3)), np.zeros(k), np.zeros(k), np.zeros(k, np.int64)
    for j in range(k):
        i = imgs[j][msk].astype(np.float64)
        sel = i > dk[j]
        s = np.zeros(3)
        for _ in range(iterations):
            if sel.sum() < 10:
                msg = f"light {j}: only {int(sel.sum())} calibration pixels are lit and Lambertian; need 10"
                raise CalibrationError(msg)
            s, *_ = np.linalg.lstsq(n[sel], i[sel], rcond=None)
            res = i - n @ s
            sigma = 1.4826 * np.median(np.abs(res[sel] - np.median(res[sel]))) + 1e-12
            new = (i > dk[j]) & (n @ s > dk[j]) & (np.abs(res) < 3 * sigma + noise[j])
            if np.array_equal(new, sel):
                break
            sel = new
        ints[j] = np.linalg.norm(s)
        dirs[j] = s / ints[j]
        rms[j] = float(np.sqrt(np.mean((i - n @ s)[sel] ** 2)))
        used[j] = int(sel.sum())
    return LightEstimate(dirs, ints, rms, used)

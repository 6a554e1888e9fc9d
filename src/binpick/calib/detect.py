"""Finding a ChArUco board's corners in an image (OpenCV's ``CharucoDetector``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from binpick._validate import as_image
from binpick.calib.board import ChArUcoBoard
from binpick.errors import InputError
from binpick.geometry.camera import Camera

__all__ = [
    "MAX_WINDOW_PX",
    "MIN_WINDOW_PX",
    "REFINE_PX",
    "SMOOTH_PER_SQUARE",
    "SMOOTH_PX",
    "WINDOW_PER_MARGIN",
    "Detection",
    "detect_board",
    "mean_of_frames",
    "radial_offsets",
    "refine_corners",
    "smoothing_sigma",
    "square_px",
    "to_uint8",
]

REFINE_PX = 0.01  # the corner refinement's last step, px
# Gaussian smoothing (sigma, px) before the corners are refined. On a sharp image, one whose pixels
# integrate the print with little blur, the refinement locks onto the pixel grid: rendered corners of
# the floor board 1 m away lay 0.085 px (RMS) from their true place, 0.03 px with this smoothing, and
# the held boards' 0.06-0.07 px became 0.03-0.04 px (docs/experiments/corner_smoothing.py).
SMOOTH_PX = 1.4
SMOOTH_PER_SQUARE = 0.03  # and at most this fraction of the board's square in the image
# The corners found in the smoothed image are refined again in it at full precision, in a window whose
# half-size is this fraction of the white margin between a square's edge and its marker in the image,
# at most MAX_WINDOW_PX. The ChArUco detector's own refinement, in its 8-bit copy and its own window, left
# held boards' corners 0.031 px (RMS) from their true place and the focal lengths 0.03-0.05 % short;
# refined again they lie 0.020 px off. A window under MIN_WINDOW_PX did worse than the detector's own
# (3 px on the floor board: 0.037 against 0.034 px), so a board that small keeps the detector's corners
# (docs/experiments/corner_window.py).
WINDOW_PER_MARGIN = 0.8
MIN_WINDOW_PX, MAX_WINDOW_PX = 4, 6


@dataclass(frozen=True)
class Detection:
    """The board corners found in one image.

    Attributes
    ----------
    ids : (N,) int ndarray
        Corner ids (rows of :meth:`ChArUcoBoard.corners`).
    uv : (N, 2) float ndarray
        Their pixel positions ``(u, v)``, sub-pixel.
    object_points : (N, 3) float ndarray
        The same corners in the board frame, mm.
    image_size : (int, int)
        ``(width, height)`` of the image.
    """

    ids: NDArray[np.int32]
    uv: NDArray[np.float64]
    object_points: NDArray[np.float64]
    image_size: tuple[int, int]

    def __len__(self) -> int:
        return len(self.ids)

    def subset(self, keep: NDArray[np.bool_]) -> Detection:
        """The detection cut to the corners where ``keep`` is True."""
        return Detection(self.ids[keep], self.uv[keep], self.object_points[keep], self.image_size)

    def common(self, other: Detection) -> tuple[Detection, Detection]:
        """Both detections cut to the corners they share, in the same order."""
        shared, ia, ib = np.intersect1d(self.ids, other.ids, return_indices=True)
        return (
            Detection(shared.astype(np.int32), self.uv[ia], self.object_points[ia], self.image_size),
            Detection(shared.astype(np.int32), other.uv[ib], other.object_points[ib], other.image_size),
        )


def to_uint8(image: ArrayLike) -> NDArray[np.uint8]:
    """An image of any depth stretched to 8 bits (its 99.5th percentile to 255), as the detector takes it."""
    a = as_image(image)
    top = float(np.percentile(a, 99.5))
    if top <= 0:
        return np.zeros(a.shape, dtype=np.uint8)
    return np.clip(a * (255.0 / top), 0, 255).round().astype(np.uint8)


def detect_board(
    image: ArrayLike,
    board: ChArUcoBoard,
    *,
    refine_px: float = REFINE_PX,
    smooth_px: float = SMOOTH_PX,
    window_per_margin: float = WINDOW_PER_MARGIN,
) -> Detection:
    """The board's inner corners seen in ``image``.

    Parameters
    ----------
    image : (H, W) array_like
        Any integer or float dtype (linear 16-bit sensor images included).
    board : ChArUcoBoard
    refine_px : float
        The corner refinement stops when a step is smaller than this (OpenCV's default, 0.1 px, stops
        it short: a camera's world pose from one frame of the floor board errs by 0.21 mm against 0.15 mm,
        docs/experiments/board_corners.py).
    smooth_px : float
        Gaussian smoothing (sigma, px) of the image the corners are found in (:data:`SMOOTH_PX`);
        0 for none.
    window_per_margin : float
        The corners found in the smoothed image are refined again in it, unquantised, in a window of
        this fraction of the white margin round a marker (:data:`WINDOW_PER_MARGIN`); 0 keeps the
        ChArUco detector's own refinement, as does a board whose window would be under
        :data:`MIN_WINDOW_PX`.

    Returns
    -------
    Detection
        Possibly empty (``len(d) == 0``) when the board is not found.
    """
    import cv2

    a = as_image(image)
    sharp = _detect(to_uint8(a), board, refine_px)
    if smooth_px <= 0 or len(sharp) < 2:
        return sharp
    square = square_px(sharp, board)
    blurred = cv2.GaussianBlur(a.astype(np.float32), (0, 0), smoothing_sigma(square, smooth_px))
    smooth = _detect(to_uint8(blurred), board, refine_px)
    margin_px = square * (board.square_mm - board.marker_mm) / (2.0 * board.square_mm)
    half = min(MAX_WINDOW_PX, round(window_per_margin * margin_px))
    if len(smooth) and half >= MIN_WINDOW_PX:
        smooth = Detection(
            smooth.ids, refine_corners(blurred, smooth.uv, half, refine_px), smooth.object_points, smooth.image_size
        )
    only = ~np.isin(sharp.ids, smooth.ids)  # found in the sharp image alone: kept as found there
    ids = np.concatenate([smooth.ids, sharp.ids[only]])
    uv = np.concatenate([smooth.uv, sharp.uv[only]])
    order = np.argsort(ids)
    return Detection(ids[order], uv[order], board.corners()[ids[order]], sharp.image_size)


def _detect(im: NDArray[np.uint8], board: ChArUcoBoard, refine_px: float) -> Detection:
    import cv2

    params = cv2.aruco.CharucoParameters()
    params.minMarkers = 2  # a corner counts when both its neighbouring markers are seen
    detector = cv2.aruco.DetectorParameters()
    detector.cornerRefinementMinAccuracy = refine_px
    detector.cornerRefinementMaxIterations = 100
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board.opencv(), params, detector).detectBoard(im)
    size = (int(im.shape[1]), int(im.shape[0]))
    if ids is None or len(ids) == 0:
        return Detection(np.zeros(0, np.int32), np.zeros((0, 2)), np.zeros((0, 3)), size)
    ids = ids.ravel().astype(np.int32)
    order = np.argsort(ids)
    ids = ids[order]
    uv = corners.reshape(-1, 2).astype(np.float64)[order]
    return Detection(ids, uv, board.corners()[ids], size)


def smoothing_sigma(square: float, smooth_px: float = SMOOTH_PX) -> float:
    """The Gaussian sigma (px) the corners are found with, for a board whose squares are ``square`` px:
    ``smooth_px``, less for a board small in the image, which must keep its markers' bits apart."""
    return min(smooth_px, SMOOTH_PER_SQUARE * square)


def refine_corners(
    image: NDArray[np.float32], uv: NDArray[np.float64], half: int, step_px: float = REFINE_PX
) -> NDArray[np.float64]:
    """Corners ``uv`` refined in ``image`` (OpenCV's ``cornerSubPix``, a ``2 half + 1`` px window); a
    corner that would move by more than half the window keeps its place (the window slid onto an edge)."""
    import cv2

    pts = np.ascontiguousarray(uv, dtype=np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, step_px)
    out = cv2.cornerSubPix(image, pts, (half, half), (-1, -1), crit).reshape(-1, 2).astype(np.float64)
    stray = np.linalg.norm(out - uv, axis=1) > 0.5 * half
    out[stray] = uv[stray]
    return out


def square_px(detection: Detection, board: ChArUcoBoard) -> float:
    """The board's square size in the image (px, the median over its corners' nearest neighbours)."""
    obj = np.linalg.norm(detection.object_points[:, None] - detection.object_points[None], axis=2)
    img = np.linalg.norm(detection.uv[:, None] - detection.uv[None], axis=2)
    np.fill_diagonal(obj, np.inf)
    nearest = np.argmin(obj, axis=1)
    rows = np.arange(len(obj))
    return float(np.median(img[rows, nearest] / obj[rows, nearest]) * board.square_mm)


def radial_offsets(
    detection: Detection, camera: Camera, world_from_board: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """How far each corner found lies from where ``camera`` projects the board at ``world_from_board``,
    along the line from the principal point (px, positive outwards), and that corner's distance from the
    principal point (px): a lens model that does not match the images shows as offsets growing with it.

    Returns
    -------
    radius, offset : (N,) ndarray
    """
    m = np.asarray(world_from_board, dtype=np.float64)
    uv = camera.project(detection.object_points @ m[:3, :3].T + m[:3, 3])
    out = uv - [camera.cx, camera.cy]
    radius = np.linalg.norm(out, axis=1)
    return radius, np.sum((detection.uv - uv) * out, axis=1) / radius


def mean_of_frames(frames: Sequence[Detection]) -> Detection:
    """One detection from several frames of a board that did not move: the corners found in every
    frame, each at its mean position (each frame's sensor noise is its own, so the mean of ``K`` frames
    has ``1/sqrt(K)`` of one frame's noise).

    Raises
    ------
    InputError
        No frames, or frames of different image sizes.
    """
    if not frames:
        msg = "mean_of_frames needs at least one detection"
        raise InputError(msg)
    if len({d.image_size for d in frames}) != 1:
        msg = f"the frames have different image sizes {sorted({d.image_size for d in frames})}"
        raise InputError(msg)
    ids = frames[0].ids
    for d in frames[1:]:
        ids = np.intersect1d(ids, d.ids)
    ids = ids.astype(np.int32)
    uv = np.mean([d.uv[np.searchsorted(d.ids, ids)] for d in frames], axis=0).reshape(-1, 2)
    obj = frames[0].object_points[np.searchsorted(frames[0].ids, ids)].reshape(-1, 3)
    return Detection(ids, uv, obj, frames[0].image_size)

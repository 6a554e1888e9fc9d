"""A fitted pose settled on the flat face the target region shows: its tilt by the region's photometric
normals, its turn about the face's normal by the face's outline.

Where the region is one flat face of the part (a nut or a gear lying face up, a bracket's base), the stereo
points the surface fit has lie on a plane: they fix the face's tilt only as well as the smoothed heights
do, and its turn about its own normal not at all, so the fit keeps whatever turn its start had. Photometric
stereo measures that face's normal at every pixel, and the region's outline is sharp where the heights are
blurred. On the bench's rendered nut piles the fit's error was the turn about the nut's axis (5.7-9.5° on
three of six piles, docs/experiments/nut_turn.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import uniform_filter1d

from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.geometry.transforms import RigidTransform, axis_angle, rotation_between
from binpick.objects.model import PartModel

__all__ = ["FaceSettle", "settle_on_face"]


@dataclass(frozen=True)
class FaceSettle:
    """A pose settled on the region's flat face.

    Attributes
    ----------
    rotation : (3, 3) ndarray
        Object-to-camera rotation.
    translation : (3,) ndarray
        Object-to-camera translation, mm.
    tilt : float
        Degrees the face's normal was turned onto the region's measured normal.
    turn : float
        Degrees turned about that normal (0 where the part is round about it).
    overlap : float
        The face's (soft) intersection over union with the region, after.
    reason : str
        Empty, or why the pose was left as it was (then the object is falsy and holds that pose).
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    tilt: float
    turn: float
    overlap: float
    reason: str = ""

    def __bool__(self) -> bool:
        return not self.reason


def _unit(v: NDArray) -> NDArray:
    return v / np.linalg.norm(v)


def _overlap(viewer: Camera, triangles: NDArray, region: NDArray[np.float32], box: tuple[int, int, int, int],
             s: int) -> float:
    """Soft intersection over union of camera-frame ``(T, 3, 3)`` triangles with ``box``'s ``(y0, y1, x0,
    x1)`` crop of a region, for a ``viewer`` whose pose is the identity (camera-frame points project
    directly). The triangles are filled at ``s`` times the image's resolution and averaged down to each
    pixel's covered share, so the score moves smoothly with sub-pixel shifts of the outline."""
    y0, y1, x0, x1 = box
    uv = viewer.project(triangles.reshape(-1, 3)).reshape(-1, 3, 2) - [x0, y0]
    cover = np.zeros(((y1 - y0) * s, (x1 - x0) * s), np.float32)
    # pixel centres are at integers: sub-pixel i of pixel x has its centre at (i + 0.5) / s - 0.5
    for tri in np.round(((uv + 0.5) * s - 0.5) * 8).astype(np.int32):
        cv2.fillConvexPoly(cover, tri, 1.0, lineType=cv2.LINE_8, shift=3)
    c = cv2.resize(cover, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    return float(np.minimum(c, region).sum() / max(float(np.maximum(c, region).sum()), 1e-9))


def settle_on_face(
    model: PartModel,
    rotation: ArrayLike,
    translation: ArrayLike,
    region: ArrayLike,
    normals: ArrayLike,
    camera: Camera,
    *,
    face_angle: float = 20.0,
    normal_angle: float = 6.0,
    min_share: float = 0.6,
    min_overlap: float = 0.5,
    turn_range: float | None = None,
    turn_step: float = 0.5,
    supersample: int = 4,
) -> FaceSettle:
    """Settle a fitted pose on the flat face of the part that the target region shows.

    1. The face: the region is one flat face when at least ``min_share`` of its measured normals lie within
       ``normal_angle`` degrees of one normal (the mean of those near the region's mean, taken twice). Of the
       part's flat faces (its mesh's facets) within ``face_angle`` degrees of that normal and facing the
       camera, the one whose outline overlaps the region most (a soft intersection over union, the face
       filled at ``supersample`` × ``supersample`` sub-pixels a pixel) is taken, if the overlap is at least
       ``min_overlap``; else the pose is left as it was. The wide ``face_angle``: on rendered bracket piles
       fits of a flat face came 10.6-13.7° off (the evaluation's seeds 10, 21 and 38).
    2. Tilt: the pose is turned about the face's centre so that the face's normal is that measured normal.
    3. Turn: unless the part is round about that normal, the pose is turned about it by the angle within
       ``± turn_range`` degrees (steps of ``turn_step``) whose outline overlaps the region most, the overlap
       smoothed over three steps. By default (None) that is half the angle between the part's symmetric
       turns about the face's normal where it has three or more (30° for a hex nut: a fit on the top face's
       points may stop anywhere in that period), else 15°: the part's shape off the face holds the fit's
       turn, and the smoothed heights leave it a few degrees off.

    The face is drawn without the rest of the part in front of it: a face that the part itself hides in
    part overlaps the region less and is less likely chosen.

    Parameters
    ----------
    model : PartModel
    rotation, translation : (3, 3) and (3,) array_like
        The fitted object-to-camera pose (mm).
    region : (H, W) bool array_like
        The target region (photometric stereo's segmentation).
    normals : (H, W, 3) array_like
        Measured unit normals, camera frame, NaN unknown (a needle map's).
    camera : Camera
        The camera both were seen by.
    face_angle, normal_angle, turn_step : float
        Degrees.
    turn_range : float or None
        Degrees; None for the default above.
    min_share, min_overlap : float
    supersample : int
        Sub-pixels a side for the outline's overlap.

    Returns
    -------
    FaceSettle
        Falsy, with the pose unchanged, when the region shows none of the part's flat faces.

    Raises
    ------
    InputError
        ``region`` and ``normals`` of different sizes, or a pose of the wrong shape.
    """
    r0 = np.asarray(rotation, dtype=np.float64)
    t0 = np.asarray(translation, dtype=np.float64)
    mask = np.asarray(region, dtype=bool)
    nmap = np.asarray(normals, dtype=np.float64)
    if r0.shape != (3, 3) or t0.shape != (3,):
        msg = f"the pose must be a (3, 3) rotation and a (3,) translation, got {r0.shape} and {t0.shape}"
        raise InputError(msg)
    if mask.ndim != 2 or nmap.shape != (*mask.shape, 3):
        msg = f"normals must be (H, W, 3) beside an (H, W) region, got {nmap.shape} and {mask.shape}"
        raise InputError(msg)
    if supersample < 1 or turn_step <= 0 or (turn_range is not None and turn_range < 0):
        msg = (f"supersample >= 1, turn_step > 0 and turn_range >= 0 are needed, got {supersample}, {turn_step} "
               f"and {turn_range}")
        raise InputError(msg)

    def left(why: str) -> FaceSettle:
        return FaceSettle(r0, t0, 0.0, 0.0, 0.0, why)

    seen = nmap[mask]
    seen = seen[np.isfinite(seen).all(axis=1)]
    if len(seen) < 20:
        return left("fewer than 20 measured normals on the region")
    mesh = model.mesh
    verts = np.asarray(mesh.vertices) @ r0.T + t0
    faces = np.asarray(mesh.faces)
    face_normals = np.asarray(mesh.face_normals) @ r0.T
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    pad = max(4, int(0.3 * max(np.ptp(ys), np.ptp(xs))))
    box = (max(ys.min() - pad, 0), min(ys.max() + pad + 1, h), max(xs.min() - pad, 0), min(xs.max() + pad + 1, w))
    crop = mask[box[0]:box[1], box[2]:box[3]].astype(np.float32)
    viewer = replace(camera, pose=RigidTransform.identity())
    cos_face, cos_normal = np.cos(np.radians(face_angle)), np.cos(np.radians(normal_angle))
    # the plane most of the region's normals lie on: their mean, then the mean of those near it, twice
    measured = _unit(seen.mean(axis=0))
    for _ in range(2):
        close = seen @ measured > cos_normal
        if not close.any():
            break
        measured = _unit(seen[close].mean(axis=0))
    share = float(np.mean(seen @ measured > cos_normal))
    if share < min_share:
        return left(f"the region is not one flat face: {share:.0%} of its normals within {normal_angle}° of one")
    # the part's flat faces along that normal and facing the camera; the one whose outline overlaps most
    facets = [f for f in mesh.facets if face_normals[f[0]] @ measured >= cos_face
              and face_normals[f[0]] @ verts[faces[f]].mean(axis=(0, 1)) < 0]
    if not facets:
        return left(f"no flat face of the part within {face_angle}° of the region's normal")
    overlaps = [_overlap(viewer, verts[faces[f]], crop, box, supersample) for f in facets]
    k = int(np.argmax(overlaps))
    start, facet = overlaps[k], facets[k]
    n_face = face_normals[facet[0]]
    if start < min_overlap:
        return left(f"the region is not the part's flat face: their overlap is {start:.2f}")
    tri_area = np.asarray(mesh.area_faces)[facet]
    pivot = (verts[faces[facet]].mean(axis=1) * tri_area[:, None]).sum(axis=0) / tri_area.sum()
    tilt = rotation_between(n_face, measured)
    r1 = tilt @ r0
    t1 = tilt @ (t0 - pivot) + pivot
    tilted = (verts[faces[facet]] - pivot) @ tilt.T
    sym = model.symmetry
    axis_obj = r1.T @ measured
    round_about = sym.spherical or (sym.axis is not None and abs(sym.axis @ axis_obj) > np.cos(np.radians(1.0)))
    if turn_range is None:
        order = sum(1 for g in sym.group if g @ axis_obj @ axis_obj > np.cos(np.radians(1.0)))
        turn_range = 180.0 / order if order >= 3 else 15.0
    turn = 0.0
    overlap = _overlap(viewer, tilted + pivot, crop, box, supersample)
    if not round_about and turn_range > 0:
        angles = np.arange(-turn_range, turn_range + turn_step / 2, turn_step)
        turns = [axis_angle(measured, np.radians(a)) for a in angles]
        scores = np.array([_overlap(viewer, tilted @ q.T + pivot, crop, box, supersample) for q in turns])
        k = int(np.argmax(uniform_filter1d(scores, 3, mode="nearest")))
        turn, overlap = float(angles[k]), float(scores[k])
        r1 = turns[k] @ r1
        t1 = turns[k] @ (t1 - pivot) + pivot
    tilt_deg = float(np.degrees(np.arccos(np.clip(n_face @ measured, -1.0, 1.0))))
    return FaceSettle(r1, t1, tilt_deg, turn, overlap)

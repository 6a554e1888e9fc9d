"""The scene bundle on disk: ``scene.json``, the images (PNG/TIFF) and ``truth.npz`` (docs/architecture.md)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from binpick.errors import BundleError, InputError
from binpick.geometry.camera import Camera
from binpick.io.images import read_image, write_image
from binpick.io.scene import SCHEMA_VERSION, Scene

__all__ = ["load_bundle", "save_bundle"]


def _image_file(role: str) -> str:
    return role.replace("/", "_") + ".png"


def save_bundle(scene: Scene, path: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write ``scene`` as a bundle folder at ``path``.

    Everything is written into a temporary folder beside ``path`` and renamed into place at the end,
    so a failure leaves nothing half-written.

    Raises
    ------
    BundleError
        ``path`` exists and ``overwrite`` is False, or an image does not fit its camera.
    """
    dest = Path(path)
    if dest.exists() and not overwrite:
        msg = f"{dest} already exists; choose another folder or pass overwrite=True (--force)"
        raise BundleError(msg)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        images = {}
        for role, im in scene.images.items():
            cam = scene.image_cameras.get(role)
            if cam not in scene.cameras:
                msg = f"image {role!r} has no camera in the scene; use Scene.add_image"
                raise BundleError(msg)
            f = _image_file(role)
            write_image(tmp / f, im)
            images[role] = {
                "file": f,
                "camera": cam,
                "width": int(im.shape[1]),
                "height": int(im.shape[0]),
                "dtype": str(im.dtype),
            }
        doc = {
            "schema_version": SCHEMA_VERSION,
            "units": "mm",
            "frames": {"camera": "OpenCV (x right, y down, z forward)", "world": "bin floor z = 0, z up"},
            "cameras": {k: c.to_dict() for k, c in scene.cameras.items()},
            "lights": scene.lights,
            "projector": scene.projector,
            "images": images,
            "calibration": scene.calibration,
            "parts": scene.parts,
            "truth": sorted(scene.truth) if scene.truth else [],
            "meta": scene.meta,
        }
        (tmp / "scene.json").write_text(json.dumps(doc, indent=1, default=_json_default))
        if scene.truth:
            np.savez_compressed(tmp / "truth.npz", **scene.truth)
        if dest.exists():
            shutil.rmtree(dest)
        tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dest


def _json_default(o: object) -> object:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    msg = f"cannot write {type(o).__name__} to scene.json"
    raise TypeError(msg)


def load_bundle(path: str | os.PathLike) -> Scene:
    """Read a bundle folder.

    Raises
    ------
    BundleError
        Naming the part: no folder, no or broken ``scene.json``, an unknown schema version, a
        missing camera, a missing or unreadable image, an image whose size differs from its camera's.
    """
    root = Path(path)
    if root.is_file():
        msg = f"{root} is a file, not a bundle folder; give the folder that holds scene.json"
        raise BundleError(msg)
    if not root.is_dir():
        msg = f"bundle folder {root} does not exist; make one with 'binpick sim --out {root}'"
        raise BundleError(msg)
    sj = root / "scene.json"
    if not sj.is_file():
        msg = f"{root} has no scene.json; it is not a binpick bundle"
        raise BundleError(msg)
    try:
        doc = json.loads(sj.read_text())
    except json.JSONDecodeError as e:
        msg = f"{sj} is not valid JSON (line {e.lineno}: {e.msg})"
        raise BundleError(msg) from e
    version = doc.get("schema_version")
    if version != SCHEMA_VERSION:
        msg = (
            f"{sj}: schema_version {version!r} is not supported (this binpick reads {SCHEMA_VERSION}); "
            "upgrade binpick or re-export the bundle"
        )
        raise BundleError(msg)
    if doc.get("units", "mm") != "mm":
        msg = f"{sj}: units {doc.get('units')!r}; binpick bundles are in mm"
        raise BundleError(msg)
    try:
        cameras = {k: Camera.from_dict(c) for k, c in doc.get("cameras", {}).items()}
    except InputError as e:
        msg = f"{sj}: {e}"
        raise BundleError(msg) from e
    scene = Scene(
        cameras=cameras,
        lights=doc.get("lights", []),
        projector=doc.get("projector"),
        calibration=doc.get("calibration", {}),
        parts=doc.get("parts", []),
        meta=doc.get("meta", {}),
    )
    for role, info in doc.get("images", {}).items():
        cam = info.get("camera")
        if cam not in cameras:
            have = ", ".join(cameras) or "none"
            msg = f"{sj}: image {role!r} names camera {cam!r}, which is not among the cameras ({have})"
            raise BundleError(msg)
        im = read_image(root / info["file"])
        c = cameras[cam]
        if im.shape != (c.height, c.width):
            msg = (
                f"{root / info['file']} ({role}) is {im.shape[1]}x{im.shape[0]} but camera {cam!r} is "
                f"{c.width}x{c.height}; fix the image or the camera in scene.json"
            )
            raise BundleError(msg)
        scene.images[role] = im
        scene.image_cameras[role] = cam
    truth_names = doc.get("truth", [])
    if truth_names:
        tp = root / "truth.npz"
        if not tp.is_file():
            msg = f"{sj} lists ground truth but {tp.name} is missing"
            raise BundleError(msg)
        with np.load(tp) as z:
            missing = [n for n in truth_names if n not in z.files]
            if missing:
                msg = f"{tp} lacks {missing}"
                raise BundleError(msg)
            scene.truth = {n: z[n] for n in truth_names}
    return scene

"""The scene bundle on disk: ``scene.json``, the images (PNG/TIFF) and ``truth.npz`` (docs/architecture.md)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from binpick.errors import BundleError, InputError
from binpick.geometry.camera import Camera
from binpick.io.images import read_image, write_image
from binpick.io.scene import SCHEMA_VERSION, Scene, check_scene_doc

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
    doc = _read_scene_json(sj)
    version = doc.get("schema_version")
    if version != SCHEMA_VERSION:
        msg = (
            f"{sj}: schema_version {repr(version)[:40]} is not supported (this binpick reads {SCHEMA_VERSION}); "
            "upgrade binpick or re-export the bundle"
        )
        raise BundleError(msg)
    if doc.get("units", "mm") != "mm":
        msg = f"{sj}: units {repr(doc.get('units'))[:40]}; binpick bundles are in mm"
        raise BundleError(msg)
    check_scene_doc(doc, str(sj))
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
        c = cameras[cam]
        _check_image_header(root / info["file"], role, cam, c)
        im = read_image(root / info["file"])
        if im.dtype not in (np.uint8, np.uint16):
            msg = f"{root / info['file']} ({role}) is {im.dtype}; bundle images are 8- or 16-bit (uint8, uint16)"
            raise BundleError(msg)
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
        try:
            with np.load(tp, allow_pickle=False) as z:
                missing = [n for n in truth_names if n not in z.files]
                if missing:
                    msg = f"{tp} lacks {missing}"
                    raise BundleError(msg)
                scene.truth = {n: z[n] for n in truth_names}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            if isinstance(e, BundleError):
                raise
            msg = f"{tp} cannot be read ({type(e).__name__}: {e}); the file is truncated or not a .npz"
            raise BundleError(msg) from None
    return scene


def _read_scene_json(sj: Path) -> dict:
    """``scene.json`` parsed, or a BundleError saying why it cannot be."""
    try:
        text = sj.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        msg = f"{sj} is not UTF-8 text (byte {e.start}); write scene.json as UTF-8 JSON"
        raise BundleError(msg) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        msg = f"{sj} is not valid JSON (line {e.lineno}: {e.msg})"
        raise BundleError(msg) from None
    except RecursionError:
        msg = f"{sj} nests too deeply to be a scene description"
        raise BundleError(msg) from None
    if not isinstance(doc, dict):
        msg = f"{sj}: the top level must be an object {{schema_version, cameras, ...}}, got a {type(doc).__name__}"
        raise BundleError(msg)
    return doc


def _check_image_header(path: Path, role: str, cam_name: str, cam: Camera) -> None:
    """Compare an image's size, read from its header, with its camera's before any pixel is decoded (a
    file whose header claims a huge size is refused without allocating it)."""
    from PIL import Image

    if not path.is_file():
        return  # read_image names the missing file
    try:
        with Image.open(path) as im:
            w, h = im.size
    except Image.DecompressionBombError as e:
        msg = f"{path} ({role}) claims a size far beyond camera {cam_name!r}'s {cam.width}x{cam.height}: {e}"
        raise BundleError(msg) from None
    except Exception:  # not an image PIL knows: read_image says what is wrong with it
        return
    if (h, w) != (cam.height, cam.width):
        msg = (
            f"{path} ({role}) is {w}x{h} but camera {cam_name!r} is {cam.width}x{cam.height}; "
            "fix the image or the camera in scene.json"
        )
        raise BundleError(msg)

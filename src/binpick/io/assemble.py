"""A bundle from a user's own files (``binpick bundle init``), and what a bundle lacks (``bundle check``).

The folder holds images named for their roles (a role's ``/`` written ``_``: ``photometric_0.png``,
``stereo_left.tif``, ``calibration_stereo_3_right.png``, ``calibration_board_floor_stereo_left.png``,
``calibration_hand_eye_7.png``), PNG or TIFF, 8- or 16-bit (10-, 12- and 14-bit sensors stored in 16-bit
files); a camera file per camera (``photometric.yaml``, ``stereo_left.yaml``, ``stereo_right.yaml``:
OpenCV or ROS, :mod:`binpick.io.camera_files`); and optionally ``cell.json`` with what no image or camera
file says: ``lights``, ``projector``, ``calibration`` (the calibration objects: sphere, plate heights,
board, flange poses), ``poses`` (world-to-camera, by camera, for camera files without one), ``parts`` and
``meta`` (e.g. ``bin``).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

from binpick.errors import BundleError
from binpick.geometry.transforms import RigidTransform
from binpick.io.atomic import write_json_atomic
from binpick.io.camera_files import read_camera_file
from binpick.io.images import read_image
from binpick.io.scene import PHOTOMETRIC_ROLES, SCHEMA_VERSION, STEREO_ROLES, Scene

__all__ = ["CAMERA_NAMES", "IMAGE_SUFFIXES", "OPTIONAL", "check_bundle", "image_role", "init_bundle"]

# what check_bundle lists that binpick run does without
OPTIONAL = ("board set (calibrate cameras)", "hand-eye set (calibrate hand-eye)", "calibration.json")

CAMERA_NAMES = ("photometric", "stereo/left", "stereo/right")
IMAGE_SUFFIXES = (".png", ".tif", ".tiff")
CAMERA_SUFFIXES = (".yaml", ".yml", ".xml")

# file stem -> (role, camera); the camera None means "the one the role names"
_ROLE_PATTERNS = [
    (r"photometric_([0-2])", "photometric/{0}", "photometric"),
    (r"stereo_(left|right)", "stereo/{0}", "stereo/{0}"),
    (r"calibration_photometric_([0-2])", "calibration/photometric/{0}", "photometric"),
    (r"calibration_stereo_(\d+)_(left|right)", "calibration/stereo/{0}/{1}", "stereo/{1}"),
    (r"calibration_board_photometric_(\d+)", "calibration/board/photometric/{0}", "photometric"),
    (r"calibration_board_stereo_(\d+)_(left|right)", "calibration/board/stereo/{0}/{1}", "stereo/{1}"),
    (r"calibration_board_stereo_(\d+)_photometric", "calibration/board/stereo/{0}/photometric", "photometric"),
    (r"calibration_board_floor_photometric", "calibration/board/floor/photometric", "photometric"),
    (r"calibration_board_floor_stereo_(left|right)", "calibration/board/floor/stereo/{0}", "stereo/{0}"),
    (r"calibration_board_floor_photometric_(\d+)", "calibration/board/floor/photometric/{0}", "photometric"),
    (r"calibration_board_floor_stereo_(left|right)_(\d+)", "calibration/board/floor/stereo/{0}/{1}", "stereo/{0}"),
    (r"calibration_hand_eye_(\d+)", "calibration/hand_eye/{0}", "photometric"),
]


def image_role(stem: str) -> tuple[str, str] | None:
    """The role and camera of an image file's stem, or None when the name is none of the roles'."""
    for pattern, role, cam in _ROLE_PATTERNS:
        m = re.fullmatch(pattern, stem)
        if m:
            return role.format(*m.groups()), cam.format(*m.groups())
    return None


def _camera_file(folder: Path, name: str) -> Path | None:
    stem = name.replace("/", "_")
    return next((folder / f"{stem}{s}" for s in CAMERA_SUFFIXES if (folder / f"{stem}{s}").is_file()), None)


def init_bundle(folder: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write ``scene.json`` into ``folder`` for the images, camera files and ``cell.json`` there.

    The images stay where they are; ``scene.json`` names them. It is written to a temporary file and
    renamed into place, so a failure leaves none.

    Raises
    ------
    BundleError
        No such folder; a ``scene.json`` already there (without ``overwrite``); an image of no camera
        file, of another size than its camera, or of a dtype other than 8- or 16-bit (naming the file);
        an unreadable camera file or ``cell.json``.
    """
    root = Path(folder)
    if not root.is_dir():
        msg = f"{root} is not a folder; give the folder holding your images and camera files"
        raise BundleError(msg)
    sj = root / "scene.json"
    if sj.exists() and not overwrite:
        msg = f"{sj} already exists; pass --force to write it again"
        raise BundleError(msg)
    cell: dict = {}
    if (root / "cell.json").is_file():
        try:
            cell = json.loads((root / "cell.json").read_text())
        except json.JSONDecodeError as e:
            msg = f"{root / 'cell.json'} is not valid JSON (line {e.lineno}: {e.msg})"
            raise BundleError(msg) from e
    poses = cell.get("poses", {})
    cameras, posed = {}, []
    for name in CAMERA_NAMES:
        f = _camera_file(root, name)
        if f is None:
            continue
        cf = read_camera_file(f)
        pose = RigidTransform.from_dict(poses[name]) if name in poses else None
        cameras[name] = cf.camera(pose)
        if pose is not None or cf.pose is not None:
            posed.append(name)
    images: dict[str, dict] = {}
    for f in sorted(root.iterdir()):
        if f.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        found = image_role(f.stem)
        if found is None:
            continue
        role, cam = found
        if cam not in cameras:
            want = cam.replace("/", "_")
            msg = f"{f.name} ({role}) is an image of camera {cam!r}, but {root} has no {want}.yaml for it"
            raise BundleError(msg)
        im = read_image(f)
        if im.dtype not in (np.uint8, np.uint16):
            msg = f"{f.name} is {im.dtype}; bundles take 8- or 16-bit integer images: re-export it as 16-bit PNG/TIFF"
            raise BundleError(msg)
        c = cameras[cam]
        if im.shape != (c.height, c.width):
            msg = f"{f.name} is {im.shape[1]}x{im.shape[0]} but its camera file says {c.width}x{c.height}"
            raise BundleError(msg)
        if role in images:
            msg = f"two files for {role!r}: {images[role]['file']} and {f.name}; keep one"
            raise BundleError(msg)
        images[role] = {"file": f.name, "camera": cam, "width": c.width, "height": c.height, "dtype": str(im.dtype)}
    doc = {
        "schema_version": SCHEMA_VERSION,
        "units": "mm",
        "frames": {"camera": "OpenCV (x right, y down, z forward)", "world": "bin floor z = 0, z up"},
        "cameras": {k: c.to_dict() for k, c in cameras.items()},
        "lights": cell.get("lights", []),
        "projector": cell.get("projector"),
        "images": images,
        "calibration": cell.get("calibration", {}),
        "parts": cell.get("parts", []),
        "truth": [],
        "meta": {
            **cell.get("meta", {}),
            "generator": "binpick bundle init",
            "posed": sorted(set(poses) & set(cameras)),
        },
    }
    return write_json_atomic(sj, doc)


def check_bundle(scene: Scene, folder: str | os.PathLike) -> list[tuple[str, bool, str]]:
    """What a bundle has and lacks, for ``binpick run`` and for each calibration.

    Returns
    -------
    list of (what, ok, note)
        One line per need: the images ``run`` takes, each camera and its world pose, the photometric
        and stereo calibration sets (or their saved tables), then the optional ones (named in
        :data:`OPTIONAL`): the board sets and ``calibration.json``.
    """
    root = Path(folder)
    out: list[tuple[str, bool, str]] = []
    have = set(scene.images)

    def need(what: str, roles: tuple[str, ...] | list[str], fix: str) -> None:
        missing = [r for r in roles if r not in have]
        out.append((what, not missing, f"missing {', '.join(missing)}; {fix}" if missing else f"{len(roles)} images"))

    need("photometric images", PHOTOMETRIC_ROLES, "image the pile under each of the three lights")
    need("stereo pair", STEREO_ROLES, "image the pile with both stereo cameras under the projector")
    posed = (
        set(scene.meta.get("posed", CAMERA_NAMES))
        if scene.meta.get("generator") == "binpick bundle init"
        else set(CAMERA_NAMES)
    )
    calibrated = (root / "calibration.json").is_file()
    for name in CAMERA_NAMES:
        if name not in scene.cameras:
            out.append((f"camera {name}", False, f"no {name.replace('/', '_')}.yaml (OpenCV or ROS camera file)"))
            continue
        c = scene.cameras[name]
        note = f"{c.width}x{c.height}, f=({c.fx:.1f}, {c.fy:.1f})"
        ok = name in posed or calibrated
        out.append(
            (
                f"camera {name}",
                ok,
                note
                if ok
                else f"{note}; no world pose: give R and T in its OpenCV file, "
                "'poses' in cell.json, or run 'binpick calibrate cameras' with a floor board",
            )
        )
    tables = root / "tables"
    sphere = [f"calibration/photometric/{k}" for k in range(3)]
    if (tables / "photometric.npz").is_file():
        out.append(("photometric calibration", True, "tables/photometric.npz"))
    else:
        need("photometric calibration", sphere, "image a sphere of the parts' material under the three lights")
    heights = scene.stereo_heights
    if (tables / "stereo.npz").is_file():
        out.append(("stereo calibration", True, "tables/stereo.npz"))
    elif len(heights) < 2:
        out.append(
            (
                "stereo calibration",
                False,
                "no plate heights (cell.json calibration.stereo.heights); "
                "image a flat textured plate at two or more known heights",
            )
        )
    else:
        need(
            "stereo calibration",
            [f"calibration/stereo/{k}/{s}" for k in range(len(heights)) for s in ("left", "right")],
            "image the plate at each height",
        )
    boards = [r for r in have if r.startswith("calibration/board/")]
    hand = [r for r in have if r.startswith("calibration/hand_eye/")]
    out.append(
        (
            "board set (calibrate cameras)",
            bool(boards) and "cameras" in scene.calibration,
            f"{len(boards)} images" if boards else "none (optional): see docs/calibration.md",
        )
    )
    flange = scene.calibration.get("hand_eye", {}).get("base_from_flange", [])
    out.append(
        (
            "hand-eye set (calibrate hand-eye)",
            bool(hand) and len(hand) == len(flange),
            f"{len(hand)} images, {len(flange)} flange poses" if hand else "none (optional): see docs/calibration.md",
        )
    )
    out.append(
        (
            "calibration.json",
            calibrated,
            "cameras from the board" if calibrated else "none (optional): run 'binpick calibrate cameras'",
        )
    )
    return out

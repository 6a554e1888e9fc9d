"""Calibration from a bundle's calibration sets: the photometric lookup table (from the sphere) and
the PRISM height tables (from the plate at known heights), saved beside the bundle for ``run``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from binpick.errors import BundleError
from binpick.io.scene import Scene
from binpick.photometric import LookupTable, calibrate_sphere
from binpick.pipeline.config import Config
from binpick.prism import HeightTable, calibrate_heights

__all__ = ["Tables", "calibrate_photometric", "calibrate_stereo", "load_tables", "table_paths"]

PHOTOMETRIC_CAL = tuple(f"calibration/photometric/{k}" for k in range(3))


@dataclass(frozen=True)
class Tables:
    """The two calibrations the pipeline needs."""

    photometric: LookupTable
    heights: HeightTable


def calibrate_photometric(scene: Scene, config: Config | None = None) -> LookupTable:
    """The lookup table from the bundle's calibration spheres (``calibration/photometric/0..2``).

    The bundle's ``calibration.photometric`` gives the spheres' ``radius`` (mm), which with two or more
    spheres in the images fits near lights (``photometric.near_lights``), and the camera's
    ``response`` (``{'gamma', 'white_level'}``; linear without it).

    Raises
    ------
    BundleError
        The bundle has no photometric calibration images.
    CalibrationError
        No sphere could be found in them.
    """
    cfg = config or Config()
    missing = [r for r in PHOTOMETRIC_CAL if r not in scene.images]
    if missing:
        msg = (
            f"the bundle has no photometric calibration images ({', '.join(missing)}); "
            "image a sphere of the parts' material under the three lights"
        )
        raise BundleError(msg)
    cam = scene.cameras.get("photometric")
    info = scene.calibration.get("photometric", {})
    response = info.get("response", {})
    gamma = float(response.get("gamma", 1.0))
    return calibrate_sphere(
        scene.stack(PHOTOMETRIC_CAL), camera=cam, mode=cfg.photometric.mode,  # type: ignore[arg-type]
        sphere_radius=info.get("radius"), near=None if cfg.photometric.near_lights else False,
        response_gamma=gamma, white_level=response.get("white_level") if gamma != 1.0 else None,
    )


def calibrate_stereo(scene: Scene) -> HeightTable:
    """The height and vertical-disparity tables from the bundle's plate images.

    Raises
    ------
    BundleError
        No stereo calibration set (plate heights and images) in the bundle.
    """
    heights = scene.stereo_heights
    if len(heights) < 2:
        msg = (
            "the bundle has no stereo calibration set (calibration.stereo.heights and "
            "calibration/stereo/<k>/left|right images); image a flat textured plate at two or more known heights"
        )
        raise BundleError(msg)
    return calibrate_heights(scene.plate_pairs(), heights, camera=scene.cameras.get("stereo/left"))


def table_paths(bundle: str | Path) -> tuple[Path, Path]:
    """Where ``binpick calibrate`` writes the tables of a bundle: ``<bundle>/tables/*.npz``."""
    root = Path(bundle) / "tables"
    return root / "photometric.npz", root / "stereo.npz"


def load_tables(bundle: str | Path, scene: Scene, config: Config | None = None) -> tuple[Tables, dict[str, str]]:
    """The bundle's saved tables where ``binpick calibrate`` wrote them, else fresh calibrations.

    Returns
    -------
    tables : Tables
    source : dict
        ``{'photometric': 'file' | 'calibrated', 'stereo': ...}``.
    """
    pp, sp = table_paths(bundle)
    source = {}
    if pp.is_file():
        photometric = LookupTable.load(pp)
        source["photometric"] = str(pp)
    else:
        photometric = calibrate_photometric(scene, config)
        source["photometric"] = "calibrated"
    if sp.is_file():
        heights = HeightTable.load(sp)
        source["stereo"] = str(sp)
    else:
        heights = calibrate_stereo(scene)
        source["stereo"] = "calibrated"
    return Tables(photometric, heights), source

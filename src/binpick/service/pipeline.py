"""The pipeline a service holds: a bundle's cameras and calibration tables, loaded once, warmed once."""

from __future__ import annotations

import logging
import os
import time
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from binpick.errors import BinpickError, BundleError
from binpick.io.scene import Scene
from binpick.pipeline import Config, PickResult, Tables, load_tables, resolve_model
from binpick.pipeline import run as run_pipeline
from binpick.pipeline.cameras import apply_calibration, load_calibration
from binpick.service.frames import CellFrames
from binpick.service.payload import PICK_ROLES, ImageSpec

__all__ = ["PickPipeline"]

log = logging.getLogger(__name__)


@dataclass
class PickPipeline:
    """The calibrated pipeline of one cell: what every pick request shares.

    Attributes
    ----------
    scene : Scene
        The bundle as loaded (cameras, lights, bin, parts).
    tables : Tables
        The photometric lookup table and the PRISM height tables.
    config : Config
    calibration : dict
        Where the tables came from (``load_tables``'s source).
    cell : dict or None
        The bundle's ``calibration.json`` (calibrated cameras, the robot's base), applied to ``scene`` and
        given to every pick, so that answers carry the grasp in the robot's frame.
    bundle : Path or None
    warm_seconds : float
        The untimed first run at start (kernels compiled, EGI prototypes built); NaN when not warmed.
    """

    scene: Scene
    tables: Tables
    config: Config = field(default_factory=Config)
    calibration: dict = field(default_factory=dict)
    cell: dict | None = None
    bundle: Path | None = None
    warm_seconds: float = float("nan")

    @classmethod
    def from_bundle(cls, path: str | os.PathLike, config: Config | None = None) -> PickPipeline:
        """Load a bundle's cameras and its tables (``BUNDLE/tables/`` or calibrated now from its sets).

        Raises
        ------
        BundleError
            The bundle is missing or broken, has no photometric or stereo camera, or no calibration.
        """
        from binpick.io import load_bundle

        cfg = config or Config()
        cell = load_calibration(path)
        scene = apply_calibration(load_bundle(path), cell)
        for cam in ("photometric", "stereo/left", "stereo/right"):
            if cam not in scene.cameras:
                msg = f"{path}: the bundle has no {cam!r} camera; a pick service needs the cell's three cameras"
                raise BundleError(msg)
        try:
            tables, source = load_tables(Path(path), scene, cfg)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            if isinstance(e, BinpickError):
                raise
            msg = f"{path}/tables: a saved table cannot be read ({type(e).__name__}: {e}); rerun 'binpick calibrate'"
            raise BundleError(msg) from None
        return cls(scene=scene, tables=tables, config=cfg, calibration=source, cell=cell, bundle=Path(path))

    def specs(self) -> dict[str, ImageSpec]:
        """The size and dtype each of the five images must have."""
        out = {}
        for role in PICK_ROLES:
            cam = self.scene.cameras["photometric" if role.startswith("photometric") else role]
            im = self.scene.images.get(role)
            dtype = str(im.dtype) if im is not None else f"uint{int(self.scene.meta.get('bit_depth', 16))}"
            out[role] = ImageSpec(role, cam.width, cam.height, dtype)
        return out

    def request_scene(self, images: Mapping[str, np.ndarray]) -> Scene:
        """A scene of the cell's cameras, lights and bin with a request's five images (no ground truth)."""
        s = self.scene
        parts = [{"model": s.parts[0]["model"]}] if s.parts else []  # the part model only: 'auto' reads it
        meta = {k: s.meta[k] for k in ("bin", "bit_depth", "white_level") if k in s.meta}
        scene = Scene(cameras=s.cameras, lights=s.lights, projector=s.projector, parts=parts, meta=meta)
        for role in PICK_ROLES:
            scene.add_image(role, images[role], "photometric" if role.startswith("photometric") else role)
        return scene

    def pick(self, images: Mapping[str, np.ndarray]) -> tuple[PickResult, Scene]:
        """Run the pipeline on one request's images (checked already against :meth:`specs`)."""
        scene = self.request_scene(images)
        result = run_pipeline(scene, self.config, tables=self.tables, calibration=self.cell)
        result.calibration = dict(self.calibration)
        return result, scene

    def warm(self) -> float:
        """Run once on the bundle's own images, untimed for requests: numba's kernels compile (or load from
        their cache) and the EGI prototype table is built before the first request.

        Returns
        -------
        float
            Seconds it took; NaN when the bundle has no pick images to warm on.
        """
        if any(r not in self.scene.images for r in PICK_ROLES):
            log.warning("the bundle has no pick images: the first request compiles the kernels")
            return float("nan")
        t0 = time.perf_counter()
        self.pick({r: self.scene.images[r] for r in PICK_ROLES})
        self.warm_seconds = time.perf_counter() - t0
        return self.warm_seconds

    def frames(self) -> CellFrames:
        """The cell's frames (the robot's base when calibrated, the photometric camera) and answer defaults."""
        base = (self.cell or {}).get("robot", {}).get("world_from_base")
        return CellFrames(
            world_from_base=None if base is None else np.asarray(base, float),
            camera=self.scene.cameras["photometric"].pose,
            frame=self.config.robot.frame,
            pose_format=self.config.robot.pose_format,
        )

    def model_spec(self) -> dict:
        """The part model the pipeline looks for."""
        return resolve_model(self.config, self.scene).spec()

"""Scene bundles, images and results on disk."""

from binpick.io.bundle import load_bundle, save_bundle
from binpick.io.scene import PHOTOMETRIC_ROLES, SCHEMA_VERSION, STEREO_ROLES, Scene

__all__ = ["PHOTOMETRIC_ROLES", "SCHEMA_VERSION", "STEREO_ROLES", "Scene", "load_bundle", "save_bundle"]

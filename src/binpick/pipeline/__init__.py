"""The pipeline: the paper's Fig. 10 wired end to end (docs/architecture.md's data flow)."""

from binpick.pipeline.calibration import Tables, calibrate_photometric, calibrate_stereo, load_tables, table_paths
from binpick.pipeline.config import Config, load_config
from binpick.pipeline.result import RESULT_SCHEMA_VERSION, Attitude, Grasp, Intermediates, PickResult, Target
from binpick.pipeline.run import pixel_heights, resolve_model, run

__all__ = [
    "RESULT_SCHEMA_VERSION",
    "Attitude",
    "Config",
    "Grasp",
    "Intermediates",
    "PickResult",
    "Tables",
    "Target",
    "calibrate_photometric",
    "calibrate_stereo",
    "load_config",
    "load_tables",
    "pixel_heights",
    "resolve_model",
    "run",
    "table_paths",
]

"""The pipeline: the paper's Fig. 10 wired end to end (DESIGN.md's data flow)."""

from binpick.pipeline.calibration import Tables, calibrate_photometric, calibrate_stereo, load_tables, table_paths
from binpick.pipeline.config import Config, load_config
from binpick.pipeline.result import RESULT_SCHEMA_VERSION, PickResult
from binpick.pipeline.run import pixel_heights, resolve_model, run

__all__ = [
    "RESULT_SCHEMA_VERSION",
    "Config",
    "PickResult",
    "Tables",
    "calibrate_photometric",
    "calibrate_stereo",
    "load_config",
    "load_tables",
    "pixel_heights",
    "resolve_model",
    "run",
    "table_paths",
]

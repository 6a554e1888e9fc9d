"""docs/examples/clear_bin_over_http.py (issue 34): a small bin cleared through the service's HTTP routes.

Two tori at 320 x 240, four samples per pixel: at 160 x 120 a torus's tube is too few pixels for a
collision-free grasp, and with four calibration plates rather than six the heights miss a grasp by a few mm.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from binpick.client import PickClient
from binpick.pipeline import Tables, calibrate_photometric, calibrate_stereo
from binpick.service import PickPipeline, ServiceSettings, create_app

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "clear_bin_over_http.py"


def _example():
    spec = importlib.util.spec_from_file_location("clear_bin_over_http", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def cell():
    import binpick as bp

    return bp.sim.make_scene(seed=2, n_objects=2, width=320, height=240, spp=4, noise=False)


def test_a_small_bin_is_cleared_over_http(cell):
    pipeline = PickPipeline(scene=cell, tables=Tables(calibrate_photometric(cell), calibrate_stereo(cell)))
    app = create_app(pipeline, ServiceSettings())
    with TestClient(app, raise_server_exceptions=False) as http, PickClient("http://testserver", http=http) as c:
        out = _example().clear_bin(c, cell, seed=0, max_attempts=4)
        metrics = http.get("/metrics").text
    assert out["parts"] == 2 and out["picked"] == 2, out["log"]
    assert all(len(row["id"]) == 16 for row in out["log"])
    assert f'route="/pick",status="200"}} {out["attempts"]}' in metrics

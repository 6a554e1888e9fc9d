"""docs/examples/clear_bin_over_http.py (issue 34): a small bin cleared through the service's HTTP routes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from binpick.client import PickClient
from binpick.service import PickPipeline, ServiceSettings, create_app

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "clear_bin_over_http.py"


def _example():
    spec = importlib.util.spec_from_file_location("clear_bin_over_http", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_a_small_bin_is_cleared_over_http(served_bundle, small_scene):
    pipeline = PickPipeline.from_bundle(served_bundle)
    app = create_app(pipeline, ServiceSettings())
    with TestClient(app, raise_server_exceptions=False) as http, PickClient("http://testserver", http=http) as c:
        out = _example().clear_bin(c, small_scene, seed=0, max_attempts=6, spp=4)
        metrics = http.get("/metrics").text
    assert out["parts"] == len(small_scene.parts) == 3
    assert out["picked"] >= 2, out["log"]  # the bin of three is cleared, or all but one part
    assert all(len(row["id"]) == 16 for row in out["log"])
    assert f'route="/pick",status="200"}} {out["attempts"]}' in metrics

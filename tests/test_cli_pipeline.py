"""The commands a user meets first: demo, sim + run, calibrate, config (issue 8)."""

import json
import subprocess
import sys

import pytest

from binpick.cli import main

SMALL = ["--seed", "2", "--objects", "3", "--width", "320", "--height", "240", "--spp", "4"]


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "binpick-demo"
    main(["demo", *SMALL, "--out", str(out)])
    return out


def test_demo_writes_report_result_and_elevation(demo_dir):
    for name in ("report.html", "result.json", "elevation.ply"):
        assert (demo_dir / name).is_file(), name
    d = json.loads((demo_dir / "result.json").read_text())
    assert d["schema_version"] == 1 and "timings" in d


def test_sim_then_run_gives_the_demos_answer(demo_dir, tmp_path):
    bundle = tmp_path / "scene"
    assert main(["sim", *SMALL, "--out", str(bundle)]) == 0
    main(["run", str(bundle), "--out", str(tmp_path / "pick"), "--no-execute"])
    a = json.loads((demo_dir / "result.json").read_text())
    b = json.loads((tmp_path / "pick" / "result.json").read_text())
    assert a["ok"] == b["ok"] and a["reason"] == b["reason"]
    assert a["target"] == b["target"]
    assert a["grasp"] == b["grasp"]


def test_calibrate_writes_the_tables_run_uses(tmp_path):
    bundle = tmp_path / "scene"
    assert main(["sim", *SMALL, "--out", str(bundle)]) == 0
    assert main(["calibrate", "photometric", str(bundle)]) == 0
    assert main(["calibrate", "stereo", str(bundle)]) == 0
    assert (bundle / "tables" / "photometric.npz").is_file() and (bundle / "tables" / "stereo.npz").is_file()
    main(["run", str(bundle), "--out", str(tmp_path / "pick"), "--no-execute"])
    d = json.loads((tmp_path / "pick" / "result.json").read_text())
    assert d["calibration"]["photometric"].endswith("photometric.npz")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "binpick.cli", *args], capture_output=True, text=True)


def test_a_broken_bundle_gives_one_line_and_writes_nothing(tmp_path):
    bundle = tmp_path / "scene"
    assert main(["sim", *SMALL, "--out", str(bundle)]) == 0
    (bundle / "stereo_right.png").unlink()
    r = _cli("run", str(bundle), "--out", str(tmp_path / "pick"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "stereo_right.png is missing" in lines[0]
    assert not (tmp_path / "pick").exists()
    assert not list(tmp_path.glob(".pick*"))
    r = _cli("run", str(tmp_path / "nothing"))
    assert r.returncode == 2 and "does not exist" in r.stderr


def test_config_print_and_bad_option(tmp_path):
    r = _cli("config", "--print")
    assert r.returncode == 0 and "[grasp]" in r.stdout and 'strategy = "auto"' in r.stdout
    r = _cli("run", str(tmp_path), "--grasp.strategy", "grab")
    assert r.returncode == 2 and "--grasp.strategy: invalid choice: 'grab'" in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('[grasp]\nstrategy = "grab"\n')
    r = _cli("run", str(tmp_path), "--config", str(bad))
    assert r.returncode == 2 and "grasp.strategy must be one of" in r.stderr.strip().splitlines()[-1]


def test_the_summary_lists_every_stage_it_timed():
    from types import SimpleNamespace

    from binpick.cli._output import summary

    timings = {"photometric": 0.01, "stereo": 0.3, "egi": 0.05, "surface_fit": 0.2, "grasp": 0.07, "latency": 0.7}
    result = SimpleNamespace(target=None, attitude=None, pose=None, grasp=None, timings=timings, ok=False,
                             reason="no grasp")
    line = next(ln for ln in summary(result).splitlines() if "stage times" in ln)
    assert "surface_fit 200" in line and "egi 50" in line and "grasp 70" in line

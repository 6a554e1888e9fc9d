import subprocess
import sys

import pytest

import binpick as bp
from binpick.cli import main


def test_version_and_help(capsys):
    try:
        main(["--version"])
    except SystemExit as e:
        assert e.code == 0
    assert bp.__version__ in capsys.readouterr().out
    assert main([]) == 2
    assert "binpick demo" in capsys.readouterr().out


def test_sim_writes_a_loadable_bundle(tmp_path):
    out = tmp_path / "s"
    assert main(["sim", "--objects", "2", "--width", "64", "--height", "48", "--spp", "2", "--out", str(out)]) == 0
    scene = bp.io.load_bundle(out)
    assert len(scene.parts) == 2 and scene.images["stereo/left"].shape == (48, 64)


def test_cli_errors_are_one_line(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "binpick.cli", "sim", "--model", "doughnut", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("binpick sim: error: unknown part model 'doughnut'")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(("env", "calls"), [(None, 1), ("1", 0)])
def test_the_command_keeps_freed_memory_unless_told_not_to(monkeypatch, capsys, env, calls):
    import binpick.cli as cli

    seen: list[bool] = []
    monkeypatch.setattr(cli, "keep_freed_memory", lambda: seen.append(True) or True)
    if env is None:
        monkeypatch.delenv("BINPICK_MALLOC_DEFAULTS", raising=False)
    else:
        monkeypatch.setenv("BINPICK_MALLOC_DEFAULTS", env)
    assert cli.main(["config"]) == 0
    assert len(seen) == calls

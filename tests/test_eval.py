"""Evaluation at scale (issue 9): resumable results, a Dask scheduler on loopback, bin clearing."""

import json

import numpy as np
import pytest

import binpick as bp
from binpick.eval import EvalSpec, done_tasks, read_rows, run_eval

TINY = EvalSpec(strategies=("ring3d",), width=160, height=120, spp=2)


def test_an_interrupted_eval_resumes_without_redoing_or_losing_scenes(tmp_path):
    out = tmp_path / "ev"
    run_eval(1, [2], out, TINY, workers=1)
    first = read_rows(out / "results.csv")
    assert done_tasks(out / "results.csv") == {(0, 2)}
    # the second call is the same command with more scenes: it only does the missing one
    run_eval(2, [2], out, TINY, workers=1)
    rows = read_rows(out / "results.csv")
    assert done_tasks(out / "results.csv") == {(0, 2), (1, 2)}
    assert len(rows) == 2
    # The finished scene was neither redone nor rewritten: its values stand; the columns the new scene
    # brought (a scene without a target has no attitude errors) are empty for it.
    assert {k: v for k, v in rows[0].items() if k in first[0]} == first[0]
    assert all(v == "" for k, v in rows[0].items() if k not in first[0])
    run_eval(2, [2], out, TINY, workers=1)
    assert len(read_rows(out / "results.csv")) == 2
    # the two invocations that had scenes to do recorded where they ran (the third had none)
    runs = [json.loads(line) for line in (out / "environment.jsonl").read_text().splitlines()]
    assert len(runs) == 2
    assert runs[0]["workers"][0]["packages"]["numpy"] == np.__version__
    assert runs[0]["workers"] == runs[1]["workers"]


def test_each_row_records_the_rig_settings_it_was_rendered_with(tmp_path):
    from dataclasses import replace

    out = tmp_path / "ev"
    run_eval(1, [2], out, replace(TINY, rig={"projector": "none"}), workers=1)
    row = read_rows(out / "results.csv")[0]
    assert row["rig"] == "projector=none" and row["options"] == ""


def test_a_run_resumed_elsewhere_is_noted(tmp_path):
    from binpick.eval.environment import environment, record_environment

    here = environment()
    assert record_environment(tmp_path, [here, here]) is None  # the first run; one worker recorded
    assert record_environment(tmp_path, [here]) is None
    other = {**here, "packages": {**here["packages"], "mujoco": "0.0.1"}}
    note = record_environment(tmp_path, [other])
    assert note is not None and "other packages" in note
    assert [len(json.loads(line)["workers"]) for line in (tmp_path / "environment.jsonl").read_text().splitlines()] == [
        1, 1, 1,
    ]


def test_tasks_run_on_a_given_scheduler(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  processes=True) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1")
        run_eval(1, [1], tmp_path / "ev", TINY, scheduler=cluster.scheduler_address)
        assert "binpick-eval" in cluster.scheduler.task_prefixes
    assert done_tasks(tmp_path / "ev" / "results.csv") == {(0, 1)}


def test_bad_eval_arguments(tmp_path):
    with pytest.raises(bp.errors.InputError, match="at least one scene"):
        run_eval(0, [10], tmp_path / "x", TINY)


def test_summary_of_rows(tmp_path):
    from binpick.eval.summary import load, summarise, summary_markdown, write_plots

    out = tmp_path / "ev"
    run_eval(1, [2], out, TINY, workers=1)
    df = load(out / "results.csv")
    rows = summarise(df)
    assert rows[0]["strategy"] == "ring3d" and rows[0]["scenes"] == 1 and rows[0]["errors"] == 0
    assert "| ring3d |" in summary_markdown(rows)
    assert all(p.is_file() for p in write_plots(df, out))


def test_a_scene_that_fails_is_recorded_and_summarised(tmp_path):
    from binpick.eval.summary import load, summarise

    out = tmp_path / "ev"
    # 48 x 36 pixels: the stereo calibration cannot match the plates; the run goes on and says so
    run_eval(1, [2], out, EvalSpec(strategies=("ring3d",), width=48, height=36, spp=1), workers=1)
    rows = read_rows(out / "results.csv")
    assert len(rows) == 1 and rows[0]["error"]
    s = summarise(load(out / "results.csv"))
    assert s[0]["errors"] == 1 and s[0]["success_pct"] == 0
    # the same command again tries the failed scene again, and keeps one row for it
    run_eval(1, [2], out, EvalSpec(strategies=("ring3d",), width=48, height=36, spp=1), workers=1)
    assert len(read_rows(out / "results.csv")) == 1


def test_a_folder_of_other_options_is_not_resumed(tmp_path):
    out = tmp_path / "ev"
    out.mkdir()
    (out / "results.csv").write_text("seed,objects,strategy,model,options,lifted\n0,2,ring3d,torus,,True\n")
    other = EvalSpec(strategies=("ring3d",), width=160, height=120, spp=2, options={"segment.max_targets": 1})
    with pytest.raises(bp.errors.InputError, match="another --out folder"):
        run_eval(2, [2], out, other, workers=1)
    assert len(read_rows(out / "results.csv")) == 1


def test_a_folder_made_with_other_defaults_or_rendering_is_not_resumed(tmp_path, monkeypatch):
    from binpick.eval.scenario import setup_key

    out = tmp_path / "ev"
    out.mkdir()
    header = "seed,objects,strategy,model,options,setup,lifted\n"
    (out / "results.csv").write_text(header + f"0,2,ring3d,torus,,{setup_key(TINY)},True\n")
    run_eval(1, [2], out, TINY, workers=1)  # the same setup resumes, with nothing to redo
    assert read_rows(out / "results.csv")[0]["setup"] == setup_key(TINY)
    wider = EvalSpec(strategies=("ring3d",), width=320, height=120, spp=2)
    with pytest.raises(bp.errors.InputError, match="another setup"):
        run_eval(2, [2], out, wider, workers=1)
    # binpick's defaults changed since the rows were written: the same command is refused
    config = bp.pipeline.Config
    changed = config().replace(**{"stereo.grid_step": config().stereo.grid_step + 1.0})
    monkeypatch.setattr(bp.pipeline, "Config", lambda: changed)
    with pytest.raises(bp.errors.InputError, match="defaults have changed"):
        run_eval(2, [2], out, TINY, workers=1)
    assert len(read_rows(out / "results.csv")) == 1
    # rows from before the setup was recorded: what made them is not known
    (out / "results.csv").write_text("seed,objects,strategy,model,options,lifted\n0,2,ring3d,torus,,True\n")
    with pytest.raises(bp.errors.InputError, match="unknown setup"):
        run_eval(2, [2], out, TINY, workers=1)


def test_a_cleared_bin_logs_every_attempt_and_resumes_without_redoing_it(tmp_path):
    from binpick.eval.runner import ATTEMPTS_FILE, CLEARING_FILE, _append

    out = tmp_path / "clear"
    run_eval(1, [2], out, TINY, workers=1, clearing=True)
    (bin_row,) = read_rows(out / CLEARING_FILE)
    log = read_rows(out / ATTEMPTS_FILE)
    assert len(log) == int(bin_row["attempts"]) >= 1
    assert [int(a["attempt"]) for a in log] == list(range(len(log)))
    lifted = [a["lifted"] == "True" for a in log]
    assert sum(lifted) == int(bin_row["picked"])
    left = 2
    for a, ok in zip(log, lifted, strict=True):
        assert int(a["parts_left"]) == left
        assert (a["reason"] == "") == ok  # a failure says why, a pick does not
        assert int(a["part"]) > 0 or not ok
        left -= ok
    # It stopped because the bin was empty or three attempts in a row failed.
    assert left == 0 or lifted[-3:] == [False] * 3
    # the pile before each attempt is kept, for a replay
    from binpick.eval.runner import read_states

    assert [s["attempt"] for s in read_states(out, 0, 2)] == list(range(len(log)))
    # Resumed: the bin is not redone; attempts of a bin whose row never came (interrupted) are dropped.
    _append(out / ATTEMPTS_FILE, [{**log[0], "seed": "7"}])
    run_eval(1, [2], out, TINY, workers=1, clearing=True)
    assert read_rows(out / CLEARING_FILE) == [bin_row]
    assert read_rows(out / ATTEMPTS_FILE) == log


def test_an_executed_attempt_carries_its_errors_against_the_truth():
    from binpick.eval.scenario import clear_bin, pile_from_state, pile_state

    # one part, images just large enough that the pipeline finds a grasp (at 160 x 120 it finds none); in
    # pile 0 the best grasp touches the floor by 0.0 mm, a margin that a change of the images' noise flips
    small = EvalSpec(strategies=("ring3d",), width=320, height=240, spp=4)
    r = clear_bin(1, 1, small, max_failures=1)
    (a,) = r["log"]
    assert a["part"] == 1, a["reason"]
    for col in ("err_target_part", "err_attitude_deg", "err_position_mm", "closing_section_mm", "closing_miss_mm",
                "moved_settle_mm", "moved_approach_mm", "turned_approach_deg", "between_fingers_mm"):
        assert np.isfinite(a[col]), col
    assert a["picked_part"] == 1 and a["grasp_on_target"] == 1
    if a["lifted"]:  # a part that came up lay on the closing line and between the fingers as they closed
        assert a["closing_section_mm"] > 0 and a["between_fingers_mm"] > 0 and a["why"] == ""
    else:
        assert a["why"] or not a["reason"].startswith("the fingers closed on nothing")
    # the pile state a replay starts from gives back the pile
    (state,) = r["states"]
    assert pile_state(pile_from_state(state)).items() <= state.items()


def test_replay_arguments_are_checked_before_anything_runs(tmp_path, capsys):
    from binpick.cli import main

    assert main(["eval", "--model", "bracket,nosuchpart", "--out", str(tmp_path / "m")]) == 2
    assert "unknown part model 'nosuchpart'" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
    from binpick.errors import InputError
    from binpick.eval import EvalSpec

    with pytest.raises(InputError, match="nosuchpart"):
        EvalSpec(model="nut:2,nosuchpart")

    assert main(["eval", "--out", str(tmp_path / "c"), "--replay", "7101:2"]) == 2
    assert "add --clear" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["eval", "--clear", "--out", str(tmp_path / "c"), "--replay", "seven"])
    assert "SEED or SEED:ATTEMPT" in capsys.readouterr().err
    # a bin the folder holds, recorded with another setup, is refused with what to give
    out = tmp_path / "c"
    out.mkdir()
    (out / "clearing.csv").write_text("seed,objects,strategy,model,setup,picked,attempts\n5,10,ring3d,torus,abc,1,1\n")
    assert main(["eval", "--clear", "--out", str(out), "--replay", "5:0"]) == 2
    assert "another setup" in capsys.readouterr().err
    assert not (out / "replay").exists()

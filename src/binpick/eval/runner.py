"""Evaluation at scale: scenes as tasks on Dask distributed, rows appended as tasks finish, resumable."""

from __future__ import annotations

import csv
import json
import logging
import os
from collections.abc import Callable, Iterable
from dataclasses import asdict
from pathlib import Path

from binpick.errors import InputError
from binpick.eval.environment import environment, record_environment
from binpick.eval.scenario import EvalSpec, clear_bin, evaluate_scene, options_text, setup_key
from binpick.io.atomic import write_text_atomic

__all__ = ["ATTEMPTS_FILE", "CLEARING_FILE", "RESULTS_FILE", "done_tasks", "read_rows", "read_states", "run_eval",
           "states_path"]

log = logging.getLogger(__name__)

RESULTS_FILE = "results.csv"
CLEARING_FILE = "clearing.csv"
ATTEMPTS_FILE = "clearing_attempts.csv"  # one row per pick of a clearing run, beside clearing.csv
PILES_DIR = "piles"  # a clearing run's pile before each attempt, one JSON line each: what --replay starts from


def states_path(out: Path, seed: int, objects: int) -> Path:
    """Where a clearing run keeps the pile states of one bin (:func:`~binpick.eval.scenario.clear_bin`)."""
    return Path(out) / PILES_DIR / f"{int(seed)}-{int(objects)}.jsonl"


def read_states(out: Path, seed: int, objects: int) -> list[dict]:
    """The pile states of one bin of a clearing run, by attempt; empty when the bin was not run there."""
    path = states_path(out, seed, objects)
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _write_states(out: Path, seed: int, objects: int, states: list[dict]) -> None:
    path = states_path(out, seed, objects)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, "".join(json.dumps(s) + "\n" for s in states))


def read_rows(path: Path) -> list[dict]:
    """The rows of a results file (values as strings; see :func:`binpick.eval.summary.load`)."""
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def done_tasks(path: Path) -> set[tuple[int, int]]:
    """``(seed, objects)`` of every scene whose rows are in the results file: these are not redone.

    Rows that record an error do not count: the scene is tried again.
    """
    return {(int(r["seed"]), int(r["objects"])) for r in read_rows(path) if not r.get("error")}


def _prepare(path: Path, spec: EvalSpec) -> None:
    """Refuse to resume a results file made with another model, other pipeline options or another setup
    (:func:`~binpick.eval.scenario.setup_key`: rendering, binpick's defaults), and drop its error rows
    (their scenes are run again). Rows from before the setup was recorded are not resumed: what made them
    is not known."""
    rows = read_rows(path)
    want = options_text(spec.options)
    setup = setup_key(spec)
    for r in rows:
        if r.get("error"):
            continue
        if r.get("model", spec.model) not in ("", spec.model) or r.get("options", want) != want:
            msg = (
                f"{path} holds results of model {r.get('model')!r} with options {r.get('options', '')!r}, not "
                f"{spec.model!r} with {want!r}; give another --out folder, or the same --model and --set options"
            )
            raise InputError(msg)
        if r.get("setup", "") != setup:
            made = f"another setup ({r['setup']}, this run's {setup})" if r.get("setup") else "an unknown setup"
            msg = (
                f"{path} holds results of {made}: other rendering settings, or binpick's defaults have changed "
                "since (rows without a setup predate its record); give another --out folder"
            )
            raise InputError(msg)
    kept = [r for r in rows if not r.get("error")]
    if len(kept) < len(rows):
        _rewrite(path, list(rows[0].keys()), kept)


def _keep_attempts_of(path: Path, done: set[tuple[int, int]]) -> None:
    """Drop the attempts of bins not in ``done`` (interrupted after their attempts were written: redone)."""
    rows = read_rows(path)
    kept = [r for r in rows if (int(r["seed"]), int(r["objects"])) in done]
    if len(kept) < len(rows):
        _rewrite(path, list(rows[0].keys()), kept)


def _rewrite(path: Path, columns: list[str], rows: list[dict]) -> None:
    """The file replaced by these rows at once (written beside it, then renamed): never left half written."""
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, restval="")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _append(path: Path, rows: list[dict]) -> None:
    """Append rows; the header is the union of all columns so far (rewritten if new columns appear)."""
    old = read_rows(path)
    cols = list(dict.fromkeys([*(old[0].keys() if old else []), *(k for r in rows for k in r)]))
    if old and list(old[0].keys()) != cols:
        _rewrite(path, cols, old + rows)
        return
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        if new:
            w.writeheader()
        w.writerows(rows)
        fh.flush()
        os.fsync(fh.fileno())


def _task(seed: int, objects: int, spec_dict: dict, clearing: bool = False) -> list[dict]:
    spec = EvalSpec(**{**spec_dict, "strategies": tuple(spec_dict["strategies"])})
    try:
        if clearing:
            return [clear_bin(seed, objects, spec, strategy=spec.strategies[0])]
        return evaluate_scene(seed, objects, spec)
    except Exception as e:
        return [
            {"seed": seed, "objects": objects, "strategy": s, "model": spec.model, "error": f"{type(e).__name__}: {e}"}
            for s in spec.strategies
        ]


def run_eval(
    scenes: int,
    objects: Iterable[int],
    out: str | Path,
    spec: EvalSpec | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    first_seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    clearing: bool = False,
) -> Path:
    """Evaluate ``scenes`` piles for each pile size in ``objects``, every strategy of ``spec`` on each.

    Each scene is one Dask task (render, calibrate, plan with every strategy, execute every plan);
    its rows are appended to ``out/results.csv`` as soon as it finishes, so an interrupted run loses
    only the scenes in flight, and running the same command again does only the scenes missing.

    Parameters
    ----------
    scenes : int
        Scenes per pile size (seeds ``first_seed .. first_seed + scenes - 1``).
    objects : iterable of int
        Pile sizes.
    out : path
        Output folder.
    spec : EvalSpec, optional
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default a LocalCluster sized to
        this machine (one single-threaded worker per core).
    workers : int, optional
        Workers of the LocalCluster.
    progress : callable, optional
        Called with ``(done, total)`` as scenes finish.
    clearing : bool
        Clear each bin instead (pick, remove, re-image, replan until empty or three failures in a
        row, with the first strategy); one row per scene in ``out/clearing.csv``, one per attempt in
        ``out/clearing_attempts.csv`` (:func:`~binpick.eval.scenario.clear_bin`'s ``log``: the
        outcome and its errors against the truth), and the pile before each attempt in
        ``out/piles/SEED-OBJECTS.jsonl`` (:func:`read_states`, for ``binpick eval --replay``).

    Each invocation that has scenes to do also appends where it ran (package versions, CPU, commit, of
    the client and of each distinct worker) to ``out/environment.jsonl``
    (:func:`~binpick.eval.environment.record_environment`) and warns when an earlier one ran elsewhere.

    Returns
    -------
    Path
        The results file.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    spec = spec or EvalSpec()
    sizes = [int(n) for n in objects]
    if scenes < 1 or not sizes or min(sizes) < 1:
        msg = f"need at least one scene and positive pile sizes, got scenes={scenes}, objects={sizes}"
        raise InputError(msg)
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    results = outdir / (CLEARING_FILE if clearing else RESULTS_FILE)
    _prepare(results, spec)
    done = done_tasks(results)
    attempts = outdir / ATTEMPTS_FILE
    if clearing:
        _keep_attempts_of(attempts, done)
    todo = [(s, n) for n in sizes for s in range(first_seed, first_seed + scenes) if (s, n) not in done]
    total = len(todo) + len([d for d in done if d[1] in sizes])
    finished = total - len(todo)
    if progress:
        progress(finished, total)
    if not todo:
        return results
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        n = workers or os.cpu_count() or 1
        # One worker per core: the compiled kernels' own threads (numba, OpenCV) would only contend.
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR,
            env={"NUMBA_NUM_THREADS": "1", "OPENCV_FOR_THREADS_NUM": "1"},
        )
        client = Client(cluster)
    try:
        if note := record_environment(outdir, list(client.run(environment).values())):
            log.warning(note)
        spec_dict = asdict(spec)
        kind = "clear" if clearing else "eval"
        futures = [
            client.submit(_task, s, n, spec_dict, clearing, key=f"binpick-{kind}-{s}-{n}", pure=False) for s, n in todo
        ]
        for fut in as_completed(futures):
            rows = fut.result()
            for r in rows:
                if states := r.pop("states", None):
                    _write_states(outdir, r["seed"], r["objects"], states)
            tried = [{"seed": r["seed"], "objects": r["objects"], **a} for r in rows for a in r.pop("log", [])]
            if tried:  # before the bin's row: a bin whose row is missing is redone, and its attempts dropped
                _append(attempts, tried)
            _append(results, rows)
            finished += 1
            if progress:
                progress(finished, total)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results

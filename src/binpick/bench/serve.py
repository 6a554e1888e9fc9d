"""``binpick bench serve``: the pick service under load, on this machine's loopback, beside StereoBM.

Starts ``binpick serve`` on the first benchmark pile (:mod:`binpick.bench.scenes`; 640 x 480, or
320 x 240 with ``quick``) as a child process on 127.0.0.1 and a free port, waits for ``/health``, then:

1. one client, ``SINGLE`` picks one after another (``quick``: 5): the warm latency;
2. four concurrent clients, ``REQUESTS`` picks in all (``quick``: 40): latency under load, failures,
   and the server's resident memory after the 50th and the last answer (``quick``: the 20th; either is
   past the 16 picks the server keeps with their maps for their reports).

Each request posts the pile's five images as one ``.npz``; a latency is the client's wall time from
sending to the parsed answer. The peer, in the same run: OpenCV's StereoBM on the same pair over the
pipeline's disparity range (best of 5), and ``latency_ratio_bm`` is the single client's p50 over it.
The load stops after ``MAX_SECONDS`` whatever it has reached (the records say how many it sent).

Cases and metrics (method ``binpick_serve`` unless named)
---------------------------------------------------------
``sim/<W>x<H>/serve/1client``
    ``p50_seconds``, ``p99_seconds``, ``server_pipeline_p50_seconds`` (the pipeline's time as the server
    reports it), ``latency_ratio_bm``, ``requests``.
``sim/<W>x<H>/serve/4clients``
    ``p50_seconds``, ``p99_seconds``, ``picks_per_s``, ``failed`` (requests without a 200), ``requests``,
    ``rss_start_mb`` (after the 50th), ``rss_end_mb`` (after the last), ``rss_growth_pct``.
``sim/<W>x<H>/stereo_bm``
    ``seconds``, method ``opencv_bm``.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from binpick.bench import record

__all__ = ["free_port", "load_test", "records", "start_server", "stop_server"]

BENCH = "serve"
SINGLE = 30
REQUESTS = 500
CLIENTS = 4
MAX_SECONDS = 2400.0


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(bundle: Path, *, port: int, workers: int = 1, queue: int = 8,
                 timeout: float = 900.0) -> subprocess.Popen:
    """``binpick serve BUNDLE`` on 127.0.0.1:``port`` as a child process, returned once ``/health`` answers.

    Raises
    ------
    RuntimeError
        The server exits, or does not answer within ``timeout`` seconds (it is stopped then).
    """
    import httpx

    cmd = [sys.executable, "-m", "binpick.cli", "serve", str(bundle), "--host", "127.0.0.1", "--port", str(port),
           "--workers", str(workers), "--queue", str(queue)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "BINPICK_TOKEN": ""})
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            msg = f"binpick serve exited with {proc.returncode}: {proc.stderr.read().strip()[-500:]}"
            raise RuntimeError(msg)
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=2.0).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    stop_server(proc)
    msg = f"binpick serve did not answer /health within {timeout:.0f} s"
    raise RuntimeError(msg)


def stop_server(proc: subprocess.Popen) -> None:
    """Stop the child server (SIGTERM, then SIGKILL after 20 s)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def load_test(url: str, body: bytes, *, clients: int, requests: int, server_pid: int | None = None,
              rss_at: int = 50, max_seconds: float = MAX_SECONDS) -> dict:
    """``clients`` threads posting ``body`` until ``requests`` answers are in (or ``max_seconds`` pass).

    Returns
    -------
    dict
        ``latencies`` (s, one per answered request), ``pipeline`` (the server's pipeline seconds),
        ``failed``, ``sent``, ``wall`` (s), ``rss`` (bytes of ``server_pid`` after the ``rss_at``-th and
        the last answer, when given), ``rss_trace`` (bytes of ``server_pid`` after every answer, in order).
    """
    import httpx
    import psutil

    lock = threading.Lock()
    out: dict = {"latencies": [], "pipeline": [], "failed": 0, "sent": 0, "errors": [], "rss": {}, "rss_trace": []}
    proc = psutil.Process(server_pid) if server_pid else None
    t_start = time.monotonic()

    def take() -> bool:
        with lock:
            if out["sent"] >= requests or time.monotonic() - t_start > max_seconds:
                return False
            out["sent"] += 1
            return True

    def client() -> None:
        with httpx.Client(base_url=url, timeout=300.0) as c:
            while take():
                t0 = time.perf_counter()
                try:
                    r = c.post("/pick", content=body, headers={"Content-Type": "application/x-npz"})
                    ok = r.status_code == 200
                    answer = r.json() if ok else None
                except (httpx.HTTPError, ValueError) as e:
                    ok, answer, r = False, None, e
                dt = time.perf_counter() - t0
                with lock:
                    if ok:
                        out["latencies"].append(dt)
                        out["pipeline"].append(answer["server_timings"]["pipeline_s"])
                        done = len(out["latencies"])
                        if proc is not None:
                            rss = proc.memory_info().rss
                            out["rss_trace"].append(rss)
                            if done in (rss_at, requests):
                                out["rss"][done] = rss
                    else:
                        out["failed"] += 1
                        if len(out["errors"]) < 5:
                            out["errors"].append(str(getattr(r, "status_code", r)))

    threads = [threading.Thread(target=client, name=f"bench-client-{k}") for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    out["wall"] = time.monotonic() - t_start
    if proc is not None and out["latencies"]:
        out["rss"].setdefault(len(out["latencies"]), proc.memory_info().rss)
    return out


def records(*, quick: bool = False) -> Iterator[dict]:
    """The benchmark's figures (see the module docstring)."""
    from binpick._cache import cache_dir
    from binpick.bench.pipeline import stereo_bm_seconds
    from binpick.bench.scenes import bench_specs, load
    from binpick.bench.stereo import opencv_bm
    from binpick.client import encode_npz

    spec = bench_specs(quick=quick)[0]
    scene = load(spec)
    bundle = cache_dir("bench-scenes") / spec.key()  # load() cached it there
    size = spec.size
    single, requests = (5, 40) if quick else (SINGLE, REQUESTS)
    rss_at = 20 if quick else 50  # past the 16 picks the server keeps in memory for their reports
    tables = _saved_tables(bundle, scene)
    bm = stereo_bm_seconds(scene, tables, opencv_bm)
    yield record(BENCH, f"sim/{size}/stereo_bm", "opencv_bm", "seconds", bm)
    body = encode_npz(scene)
    port = free_port()
    proc = start_server(bundle, port=port)
    try:
        url = f"http://127.0.0.1:{port}"
        one = load_test(url, body, clients=1, requests=single)
        case = f"sim/{size}/serve/1client"
        p50 = _pct(one["latencies"], 50)
        yield record(BENCH, case, "binpick_serve", "p50_seconds", p50)
        yield record(BENCH, case, "binpick_serve", "p99_seconds", _pct(one["latencies"], 99))
        yield record(BENCH, case, "binpick_serve", "server_pipeline_p50_seconds", _pct(one["pipeline"], 50))
        yield record(BENCH, case, "binpick_serve", "latency_ratio_bm", p50 / bm)
        yield record(BENCH, case, "binpick_serve", "requests", one["sent"])
        many = load_test(url, body, clients=CLIENTS, requests=requests, server_pid=proc.pid, rss_at=rss_at)
        case = f"sim/{size}/serve/{CLIENTS}clients"
        yield record(BENCH, case, "binpick_serve", "p50_seconds", _pct(many["latencies"], 50))
        yield record(BENCH, case, "binpick_serve", "p99_seconds", _pct(many["latencies"], 99))
        yield record(BENCH, case, "binpick_serve", "picks_per_s", len(many["latencies"]) / many["wall"])
        yield record(BENCH, case, "binpick_serve", "failed", many["failed"])
        yield record(BENCH, case, "binpick_serve", "requests", many["sent"])
        rss = many["rss"]
        if rss:
            first, last = rss.get(rss_at, float("nan")), rss[max(rss)]
            yield record(BENCH, case, "binpick_serve", "rss_start_mb", first / 2**20)
            yield record(BENCH, case, "binpick_serve", "rss_end_mb", last / 2**20)
            yield record(BENCH, case, "binpick_serve", "rss_growth_pct", 100.0 * (last - first) / first)
        if many["errors"]:
            print(f"note: failed requests answered {', '.join(many['errors'])}", file=sys.stderr)
    finally:
        stop_server(proc)


def _saved_tables(bundle: Path, scene: object) -> object:
    """The bundle's tables, calibrated and written where ``binpick calibrate`` puts them when missing, so
    the server loads them rather than calibrating again."""
    from binpick.photometric import LookupTable
    from binpick.pipeline import Tables, calibrate_photometric, calibrate_stereo, table_paths
    from binpick.prism import HeightTable

    pp, sp = table_paths(bundle)
    if pp.is_file() and sp.is_file():
        return Tables(LookupTable.load(pp), HeightTable.load(sp))
    tables = Tables(calibrate_photometric(scene), calibrate_stereo(scene))  # type: ignore[arg-type]
    pp.parent.mkdir(exist_ok=True)
    for path, table in ((pp, tables.photometric), (sp, tables.heights)):
        part = path.with_name(f".{path.stem}.part.npz")
        table.save(part)
        part.replace(path)
    return tables


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")

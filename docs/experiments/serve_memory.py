"""Where ``binpick serve``'s resident memory goes under load, and which allocator setting holds it flat.

Question: under four concurrent clients the server's resident memory grew 13.6 % from the 50th to the
254th answer (``binpick bench serve``). Is that a leak, or glibc's malloc keeping freed memory in more
and more arenas (one per thread that allocates: uvicorn's request threads decode the images, the worker
thread runs the pipeline, and :func:`binpick.prism.keep_freed_memory` lets each arena keep 256 MB)?

Run: ``.venv/bin/python docs/experiments/serve_memory.py [REQUESTS] [WIDTH]`` (default 200 requests on
the 320 × 240 benchmark pile; 640 for the full-size one). For each allocator setting it starts
``binpick serve`` on the benchmark pile, drives four clients through REQUESTS picks
(:func:`binpick.bench.serve.load_test`) and prints the resident memory after the 50th answer, at the
middle and at the end, with the growth from the 50th to the last and the p50 latency:

- ``kept``: the command line's default (freed memory kept, glibc's arenas);
- ``glibc``: glibc's own thresholds (``BINPICK_MALLOC_DEFAULTS=1``);
- ``kept, 2 arenas`` and ``kept, 1 arena``: freed memory kept, arenas capped with
  ``MALLOC_ARENA_MAX``.

Answer (``serve_memory.py 200 320``, machine shared with an evaluation at load 6–8, so latencies are
inflated): resident MB after the 50th / 100th / 200th answer and the growth from the 50th to the last

=================  =====  =====  =====  ======  ============
setting            50th   100th  200th  growth  p50 latency
=================  =====  =====  =====  ======  ============
kept               784    845    961    22.5 %  6.5 s
glibc              715    894    972    35.9 %  12.0 s
kept, 2 arenas     604    669    764    26.4 %  9.3 s
kept, 1 arena      566    636    718    26.8 %  7.7 s
=================  =====  =====  =====  ======  ============

Capping the arenas lowers the level (by up to 220 MB) but not the growth, so the growth is not arenas
filling one by one; glibc's own thresholds grow more and take twice the time, so keeping freed memory
stays. The pipeline alone, called in a loop in one process with the last 16 results kept as the server
keeps them, grows by 82, 73, 43 and 17 MB over picks 0–10, 10–20, 20–30 and 30–40: it levels off, so
what keeps growing in the server is outside the pipeline's own allocations or slower to level off than
200 requests show. The reference cycles a pick leaves are trimesh's caches, about 0.1 MB a pick.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from binpick._cache import cache_dir
from binpick.bench.scenes import bench_specs, load
from binpick.bench.serve import free_port, load_test, start_server, stop_server
from binpick.client import encode_npz

SETTINGS = {
    "kept": {},
    "glibc": {"BINPICK_MALLOC_DEFAULTS": "1"},
    "kept, 2 arenas": {"MALLOC_ARENA_MAX": "2"},
    "kept, 1 arena": {"MALLOC_ARENA_MAX": "1"},
}


def main(requests: int, width: int) -> None:
    spec = bench_specs(quick=width < 640)[0]
    scene = load(spec)
    bundle = cache_dir("bench-scenes") / spec.key()
    body = encode_npz(scene)
    print(f"{spec.size}, {requests} requests, 4 clients; resident MB after the 50th / middle / last answer")
    for name, env in SETTINGS.items():
        saved = dict(os.environ)
        os.environ.update(env)
        try:
            port = free_port()
            proc = start_server(bundle, port=port)
        finally:
            os.environ.clear()
            os.environ.update(saved)
        try:
            load_test(f"http://127.0.0.1:{port}", body, clients=1, requests=3)  # warm
            out = load_test(f"http://127.0.0.1:{port}", body, clients=4, requests=requests, server_pid=proc.pid)
        finally:
            stop_server(proc)
        mb = np.asarray(out["rss_trace"], dtype=float) / 2**20
        start, mid, end = mb[min(49, len(mb) - 1)], mb[len(mb) // 2], mb[-1]
        p50 = float(np.median(out["latencies"]))
        print(f"{name:>16}: {start:7.0f} {mid:7.0f} {end:7.0f} MB  growth {100 * (end - start) / start:5.1f} %"
              f"  p50 {p50:.2f} s  failed {out['failed']}", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200, int(sys.argv[2]) if len(sys.argv) > 2 else 320)

"""Where ``binpick serve``'s resident memory goes under load, and what held it.

Question: under four concurrent clients the server's resident memory grew 13.6 % from the 50th to the
254th answer (``binpick bench serve``), and 22.5 % from the 50th to the 200th on the 320 × 240 pile. Is
that a leak, or glibc's malloc keeping freed memory in more and more arenas (one per thread that
allocates: uvicorn's request threads decode the images, the worker thread runs the pipeline, and
:func:`binpick.prism.keep_freed_memory` lets each arena keep 256 MB)?

Run: ``.venv/bin/python docs/experiments/serve_memory.py inprocess [REQUESTS] [WIDTH]`` (the service's
application in this process, one client, default 200 requests on the 320 × 240 benchmark pile; freed
memory kept as the command line keeps it): every 25 answers, the resident memory and, from glibc's
``mallinfo2``, the bytes malloc has handed out and not had back ("in use") and the freed bytes it keeps
in its heaps; at the end the same after ``malloc_trim(0)``. And
``.venv/bin/python docs/experiments/serve_memory.py [REQUESTS] [WIDTH]``: for each allocator setting it
starts ``binpick serve``, drives four clients through REQUESTS picks
(:func:`binpick.bench.serve.load_test`) and prints the resident memory after the 50th answer, at the
middle and at the end:

- ``kept``: the command line's default (freed memory kept, glibc's arenas);
- ``glibc``: glibc's own thresholds (``BINPICK_MALLOC_DEFAULTS=1``);
- ``kept, 2 arenas`` and ``kept, 1 arena``: freed memory kept, arenas capped with
  ``MALLOC_ARENA_MAX``.

Answer. The four servers (``serve_memory.py 200 320``, at a load of 6-8) grew 22.5, 35.9, 26.4 and 26.8 %
from the 50th to the 200th answer: capping the arenas lowered the level, not the growth. In process the
cause shows: malloc's in-use bytes rose by 1.28 MB a pick (252 MB after the 25th answer, 443 MB after the
175th) and fell back to 241 MB at the 199th, when Python's cyclic collector ran; resident memory went
from 700 MB at the 50th answer to 1012 MB at the 200th (+44 %). The unreachable objects a pick left
were two trimesh meshes in reference cycles (``gc.DEBUG_SAVEALL``), each holding an Embree ray-casting
structure in native memory, which tracemalloc does not see (it saw 146.4 MB traced at the 50th answer
and 146.5 MB at the 149th): the part model, made again for every pick, and a transformed copy of its
mesh made to place it. With the model made once per process and the placed mesh's rays cast in the
model's own frame (``binpick.grasp.placement.part_surfaces(pose=)``), in-use bytes stay at 219-220 MB from
the 25th answer to the 200th, and resident memory goes from 702 MB at the 50th answer to 728 MB at the
200th (+3.7 %), flat from the 75th. What stays above the in-use bytes is the freed memory malloc keeps
(283 MB; ``malloc_trim(0)`` hands 236 MB of the resident memory back).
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


def in_process(requests: int, width: int) -> None:
    """The service's application in this process, one client (the module docstring)."""
    import ctypes

    from fastapi.testclient import TestClient

    from binpick._allocator import keep_freed_memory
    from binpick.service import PickPipeline, ServiceSettings, create_app

    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in (
            "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]

    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = MallInfo2
    keep_freed_memory()
    spec = bench_specs(quick=width < 640)[0]
    body = encode_npz(load(spec))
    pipeline = PickPipeline.from_bundle(cache_dir("bench-scenes") / spec.key())
    pipeline.warm()

    def line(label: str) -> None:
        with open("/proc/self/status") as f:
            rss = next(int(s.split()[1]) / 1024 for s in f if s.startswith("VmRSS"))
        m = libc.mallinfo2()
        print(f"{label:>12}: resident {rss:6.0f} MB, malloc in use {m.uordblks / 2**20:5.0f} MB, "
              f"kept free {m.fordblks / 2**20:5.0f} MB", flush=True)

    with TestClient(create_app(pipeline, ServiceSettings())) as client:
        for i in range(1, requests + 1):
            r = client.post("/pick", content=body, headers={"content-type": "application/x-npz"})
            if r.status_code != 200:
                raise SystemExit(f"answer {i}: {r.status_code} {r.text[:200]}")
            if i % 25 == 0 or i == requests:
                line(f"answer {i}")
    libc.malloc_trim(0)
    line("malloc_trim")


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
    args = sys.argv[1:]
    run = in_process if args[:1] == ["inprocess"] else main
    args = args[1:] if run is in_process else args
    run(int(args[0]) if args else 200, int(args[1]) if len(args) > 1 else 320)

"""PRISM fast against StereoBM on the benchmark's 640 × 480 pair with 128 disparities, round by round.

Run: ``.venv/bin/python docs/experiments/stereo_speed.py [ROUNDS]`` (default 100), and the same with
``BINPICK_MALLOC_DEFAULTS=1`` in the environment for glibc's own malloc thresholds
(:func:`binpick.prism.keep_freed_memory` is what the command line sets).

Each round calls ``match_fast``, ``match_fast(refine=False)`` and StereoBM once each, as ``binpick bench
stereo`` binds and times them (its ``_timed_together``, which also hands back every round's times), forward
and backward in alternate rounds; the ratio of each to StereoBM's time in the
same round is taken, and the median and quartiles of those ratios printed. A ratio within a round is immune
to the machine's speed drifting between rounds, which on the shared machine moves StereoBM's own time
between 10 and 40 ms. Two ways: each call after the bench's pause (``_SETTLE_S``: the threads of the call
before gone idle), and back to back (StereoBM then runs beside the OpenMP threads PRISM's kernels leave
spinning, which flatters PRISM).
"""

from __future__ import annotations

import os
import sys

import numpy as np

from binpick.bench.stereo import _SETTLE_S, _calls, _methods, _speed_pair, _timed_together
from binpick.prism import keep_freed_memory


def main(rounds: int) -> None:
    kept = not os.environ.get("BINPICK_MALLOC_DEFAULTS")
    if kept:
        keep_freed_memory()
    left, right, _ = _speed_pair(640, 480, 128)
    methods = {k: v for k, v in _methods().items() if k in ("prism_fast", "prism_fast_signs", "opencv_bm")}
    calls = _calls(methods, left, right, 0, 128)
    for call in calls.values():  # compiled kernels loaded, caches and the heap warmed
        call()
    setting = "freed memory kept" if kept else "glibc's malloc thresholds"
    for settle in (_SETTLE_S, 0.0):
        times: dict[str, list[float]] = {}
        _timed_together(calls, rounds, settle, every=times)
        bm = np.array(times["opencv_bm"])
        how = f"each call after {1e3 * settle:.0f} ms idle" if settle else "back to back"
        print(f"{rounds} rounds, {setting}, {how}; StereoBM median {1e3 * np.median(bm):.1f} ms")
        for name in ("prism_fast", "prism_fast_signs"):
            ratio = np.array(times[name]) / bm
            q1, q3 = np.percentile(ratio, [25, 75])
            print(f"  {name}: time / StereoBM's median {np.median(ratio):.2f} (quartiles {q1:.2f}-{q3:.2f})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)

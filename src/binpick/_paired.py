"""The same work on the two images of a pair, one of them on a second thread.

OpenCV's separable, box, median and resizing filters run on one thread (in the OpenCV wheels binpick
installs: the same time with ``cv2.setNumThreads(1)`` as with two, 640 × 480 float32 images), and so do
the small compiled kernels (:mod:`binpick.prism._laplace`). A stereo pair's two images go through the
same chain of them independently, so the chain of one image runs on a worker thread while the caller
runs the other's: both release the GIL.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

__all__ = ["on_both"]

_T = TypeVar("_T")
_lock = threading.Lock()
_pool: tuple[int, ThreadPoolExecutor] | None = None


def _worker() -> ThreadPoolExecutor:
    """This process's worker (a forked child makes its own: its parent's thread is not in it)."""
    global _pool
    with _lock:
        if _pool is None or _pool[0] != os.getpid():
            _pool = (os.getpid(), ThreadPoolExecutor(max_workers=1, thread_name_prefix="binpick-pair"))
        return _pool[1]


def on_both(fn: Callable[..., _T], first: tuple[Any, ...], second: tuple[Any, ...]) -> tuple[_T, _T]:
    """``(fn(*first), fn(*second))``, the first on a worker thread while this thread computes the second.

    ``fn`` must be safe to run on two threads at once and should spend its time in code that releases the
    GIL (OpenCV, numba ``nogil`` kernels, large numpy operations); an exception in either call is raised
    here, after both have finished.
    """
    future = _worker().submit(fn, *first)
    try:
        out = fn(*second)
    finally:
        theirs = future.result()
    return theirs, out

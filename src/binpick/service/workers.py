"""Worker threads behind a bounded queue: one pick at a time per worker, a full queue refused at once.

Threads, not processes: the calibration tables are shared read-only, and the compiled kernels release
the GIL (numba ``nogil``) and run their parallel loops on numba's OpenMP layer, which is thread-safe.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

__all__ = ["QueueFull", "WorkerPool"]


class QueueFull(Exception):
    """The pool's queue is full; ``retry_after`` is the wait, in whole seconds, the pool suggests."""

    def __init__(self, retry_after: int) -> None:
        super().__init__(f"the queue is full; retry after {retry_after} s")
        self.retry_after = retry_after


class WorkerPool:
    """``workers`` threads taking jobs from a queue of at most ``queue_size`` waiting jobs.

    Parameters
    ----------
    workers : int
        Jobs run at once.
    queue_size : int
        Jobs waiting beyond the running ones; one more is refused with :class:`QueueFull`.
    name : str
        Thread names' prefix.
    """

    def __init__(self, workers: int = 1, queue_size: int = 8, *, name: str = "binpick-worker") -> None:
        if workers < 1 or queue_size < 0:
            msg = f"a pool needs workers >= 1 and queue_size >= 0, got {workers} and {queue_size}"
            raise ValueError(msg)
        self.workers = workers
        self.queue_size = queue_size
        self._jobs: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self._waiting = 0
        self._running = 0
        self._mean_seconds = 1.0  # a job's wall time, smoothed; seeds the first Retry-After
        self._threads = [
            threading.Thread(target=self._loop, name=f"{name}-{k}", daemon=True) for k in range(workers)
        ]
        for t in self._threads:
            t.start()

    @property
    def waiting(self) -> int:
        """Jobs queued, not yet started."""
        return self._waiting

    @property
    def running(self) -> int:
        """Jobs being run."""
        return self._running

    def retry_after(self) -> int:
        """Seconds until a worker is likely free for one more job: the queue ahead of it, job by job."""
        ahead = self._waiting + self._running
        return max(1, math.ceil(self._mean_seconds * ahead / self.workers))

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Queue ``fn(*args)``; its Future resolves when a worker has run it.

        Raises
        ------
        QueueFull
            Every worker is busy and ``queue_size`` jobs are waiting already.
        """
        with self._lock:
            if self._waiting + self._running >= self.workers + self.queue_size:
                raise QueueFull(self.retry_after())
            self._waiting += 1
        fut: Future = Future()
        self._jobs.put((fut, fn, args))
        return fut

    def _loop(self) -> None:
        while True:
            item = self._jobs.get()
            if item is None:
                return
            fut, fn, args = item
            with self._lock:
                self._waiting -= 1
                self._running += 1
            t0 = time.perf_counter()
            try:
                if fut.set_running_or_notify_cancel():
                    fut.set_result(fn(*args))
            except BaseException as e:  # handed to the caller, who answers for it
                fut.set_exception(e)
            finally:
                dt = time.perf_counter() - t0
                with self._lock:
                    self._running -= 1
                    self._mean_seconds = 0.8 * self._mean_seconds + 0.2 * dt

    def close(self, *, wait: bool = True) -> None:
        """Stop the workers once the queued jobs have run."""
        for _ in self._threads:
            self._jobs.put(None)
        if wait:
            for t in self._threads:
                t.join()

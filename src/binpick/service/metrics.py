"""Counters and histograms in Prometheus' text exposition format (version 0.0.4), for ``GET /metrics``."""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Sequence

__all__ = ["LATENCY_BUCKETS", "Metrics", "reason_label"]

LATENCY_BUCKETS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0)
"""Upper bounds, seconds, of the latency histograms' buckets."""

_MAX_REASONS = 32  # outcome labels kept apart; any further reason is counted as 'other'


def reason_label(reason: str) -> str:
    """A pick's ``reason`` as a label of few values: its words before the first colon or bracket.

    >>> reason_label("no collision-free grasp: every legal configuration collides (and on 2 more target regions)")
    'no collision-free grasp'
    >>> reason_label("")
    'ok'
    """
    if not reason:
        return "ok"
    head = re.split(r"[:(]", reason, maxsplit=1)[0].strip().lower()
    return re.sub(r"[^a-z0-9 _-]", "", head)[:60] or "other"


def _escape(v: str) -> str:
    return v.replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _labels(names: Sequence[str], values: Sequence[str], extra: str = "") -> str:
    parts = [f'{n}="{_escape(v)}"' for n, v in zip(names, values, strict=True)]
    if extra:
        parts.append(extra)
    return "{" + ",".join(parts) + "}" if parts else ""


class _Counter:
    def __init__(self, name: str, doc: str, labels: Sequence[str]) -> None:
        self.name, self.doc, self.labels = name, doc, tuple(labels)
        self.values: dict[tuple[str, ...], float] = {}

    def inc(self, *values: str, by: float = 1.0) -> None:
        self.values[values] = self.values.get(values, 0.0) + by

    def lines(self) -> list[str]:
        out = [f"# HELP {self.name} {self.doc}", f"# TYPE {self.name} counter"]
        out += [f"{self.name}{_labels(self.labels, k)} {v:g}" for k, v in sorted(self.values.items())]
        return out


class _Gauge(_Counter):
    def set(self, *values: str, to: float) -> None:
        self.values[values] = float(to)

    def lines(self) -> list[str]:
        out = [f"# HELP {self.name} {self.doc}", f"# TYPE {self.name} gauge"]
        out += [f"{self.name}{_labels(self.labels, k)} {v:g}" for k, v in sorted(self.values.items())]
        return out


class _Histogram:
    def __init__(self, name: str, doc: str, buckets: Sequence[float]) -> None:
        self.name, self.doc, self.buckets = name, doc, tuple(buckets)
        self.counts = [0] * (len(self.buckets) + 1)
        self.sum = 0.0

    def observe(self, seconds: float) -> None:
        if not math.isfinite(seconds):
            return
        k = next((i for i, b in enumerate(self.buckets) if seconds <= b), len(self.buckets))
        self.counts[k] += 1
        self.sum += seconds

    def lines(self) -> list[str]:
        out = [f"# HELP {self.name} {self.doc}", f"# TYPE {self.name} histogram"]
        total = 0
        for b, c in zip((*self.buckets, math.inf), self.counts, strict=True):
            total += c
            le = "+Inf" if math.isinf(b) else f"{b:g}"
            out.append(f'{self.name}_bucket{{le="{le}"}} {total}')
        out += [f"{self.name}_sum {self.sum:.6f}", f"{self.name}_count {total}"]
        return out


class Metrics:
    """What ``GET /metrics`` shows: requests by route and status, pick latency, pipeline time, outcomes.

    Every method is thread-safe.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.requests = _Counter("binpick_requests_total", "HTTP requests answered.", ("method", "route", "status"))
        self.latency = _Histogram(
            "binpick_pick_latency_seconds", "POST /pick, from the request received to the answer ready.",
            LATENCY_BUCKETS,
        )
        self.pipeline = _Histogram(
            "binpick_pipeline_seconds", "The pipeline's run on a request's images (queue wait excluded).",
            LATENCY_BUCKETS,
        )
        self.queue_wait = _Histogram(
            "binpick_queue_wait_seconds", "Time a pick waited in the queue for a worker.", LATENCY_BUCKETS
        )
        self.outcomes = _Counter("binpick_pick_outcomes_total", "Picks answered, by outcome.", ("ok", "reason"))
        self.rejected = _Counter("binpick_rejected_total", "Requests refused, by HTTP status.", ("status",))
        self.gauges = _Gauge("binpick_queue", "Pick jobs in the pool now, and its capacity.", ("state",))

    def request(self, method: str, route: str, status: int) -> None:
        with self._lock:
            self.requests.inc(method, route, str(status))
            if status >= 400:
                self.rejected.inc(str(status))

    def pick(self, *, latency: float, pipeline: float, queue_wait: float, ok: bool, reason: str) -> None:
        label = reason_label(reason)
        with self._lock:
            known = {k[1] for k in self.outcomes.values}
            if label not in known and len(known) >= _MAX_REASONS:
                label = "other"
            self.outcomes.inc(str(ok).lower(), label)
            self.latency.observe(latency)
            self.pipeline.observe(pipeline)
            self.queue_wait.observe(queue_wait)

    def render(self, *, waiting: int, running: int, workers: int, queue_size: int) -> str:
        """The exposition text."""
        with self._lock:
            for state, v in (("waiting", waiting), ("running", running), ("workers", workers),
                             ("capacity", queue_size)):
                self.gauges.set(state, to=v)
            lines: list[str] = []
            for m in (self.requests, self.rejected, self.outcomes, self.latency, self.pipeline, self.queue_wait,
                      self.gauges):
                lines += m.lines()
        return "\n".join(lines) + "\n"

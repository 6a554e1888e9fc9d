"""The allocator setting the matchers are measured under (binpick.prism.keep_freed_memory)."""

from __future__ import annotations

import ctypes.util
import resource
import sys

import numpy as np
import pytest

from binpick.prism import keep_freed_memory

glibc = pytest.mark.skipif(
    not sys.platform.startswith("linux") or ctypes.util.find_library("c") is None, reason="mallopt is glibc's"
)


def _faults_per_round(rounds: int = 20) -> float:
    """Page faults while freeing and making again a few 1.2 MB images (a 640 x 480 match's temporaries)."""
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(rounds):
        images = [np.ones((480, 640), np.float32) for _ in range(8)]
        del images
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / rounds


@glibc
def test_kept_memory_is_reused_without_page_faults() -> None:
    assert keep_freed_memory()
    _faults_per_round(2)  # the heap grows to the working set once
    # Eight images of 300 pages each: returned to the system, they would fault 2,400 pages a round.
    assert _faults_per_round() < 50

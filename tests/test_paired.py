"""binpick._paired: the same work on both images of a pair, one on a worker thread."""

from __future__ import annotations

import multiprocessing
import threading

import pytest

from binpick._paired import on_both


def _whose(x: int) -> tuple[int, int]:
    return x * 10, threading.get_ident()


def test_results_come_in_order_and_the_first_runs_on_another_thread() -> None:
    (a, ta), (b, tb) = on_both(_whose, (1,), (2,))
    assert (a, b) == (10, 20)
    assert tb == threading.get_ident() and ta != tb


def _fails_on(x: int, bad: int) -> int:
    if x == bad:
        msg = f"bad {x}"
        raise ValueError(msg)
    return x


@pytest.mark.parametrize("bad", [1, 2])
def test_an_exception_in_either_call_is_raised_by_the_caller(bad: int) -> None:
    with pytest.raises(ValueError, match=f"bad {bad}"):
        on_both(_fails_on, (1, bad), (2, bad))
    assert on_both(_fails_on, (1, 0), (2, 0)) == (1, 2)  # the worker survives


def _in_child(queue: multiprocessing.Queue) -> None:
    queue.put(on_both(_whose, (3,), (4,))[0][0])


def test_a_forked_child_gets_its_own_worker() -> None:
    on_both(_whose, (1,), (2,))  # the parent's worker thread exists, and is not in a forked child
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_in_child, args=(queue,))
    child.start()
    child.join(timeout=30)  # a child given its parent's worker waits for it for ever
    if child.is_alive():
        child.kill()
    assert child.exitcode == 0 and queue.get(timeout=5) == 30

"""host.gaits.parallel: questions side by side in forked children, or one at a time in
the process itself (workers = 1), with the same answers and no child left behind."""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from host.gaits import parallel
from host.gaits.parallel import Pool, SolveError, first_decisive

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the forked pool is Linux only")


def children() -> list[int]:
    """PIDs whose parent is this process (zombies included)."""
    me, out = os.getpid(), []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == me:
            out.append(int(d))
    return out


@pytest.fixture(autouse=True)
def no_child_left() -> None:
    before = set(children())
    yield
    assert set(children()) <= before, "a solver child outlived its pool"


@pytest.mark.parametrize("workers", [1, 2])
def test_answers_and_errors_come_back(workers: int) -> None:
    with Pool(workers) as pool:
        a = pool.submit(lambda: sum(range(10)))
        b = pool.submit(lambda: 1 / 0)
        assert pool.wait([a]).result() == 45
        pool.wait([b])
        with pytest.raises(SolveError, match="ZeroDivisionError"):
            b.result()


def test_an_answer_larger_than_a_pipe_comes_back_whole() -> None:
    big = bytes(range(256)) * 8192  # 2 MiB, 32 pipe buffers
    with Pool(2) as pool:
        assert pool.wait([pool.submit(lambda: big)]).result() == big


def test_the_child_works_on_a_copy() -> None:
    state = [1]

    def change() -> list[int]:
        state.append(2)
        return state

    with Pool(2) as pool:
        assert pool.wait([pool.submit(change)]).result() == [1, 2]
    assert state == [1]


def test_the_first_to_finish_is_returned_and_the_rest_is_killed() -> None:
    with Pool(2) as pool:
        slow = pool.submit(lambda: time.sleep(60))
        fast = pool.submit(lambda: "fast")
        t0 = time.monotonic()
        assert pool.wait([slow, fast]) is fast
        assert pool.running() == 1
        pool.submit(lambda: time.sleep(60))  # the free worker
        with pytest.raises(RuntimeError, match="busy"):
            pool.submit(lambda: None)
    assert time.monotonic() - t0 < 30  # closed: the sleeper killed, not awaited
    assert slow.killed
    with pytest.raises(RuntimeError, match="killed"):
        slow.result()


def test_a_child_that_dies_is_an_error_not_a_hang() -> None:
    with Pool(2) as pool:
        t = pool.submit(lambda: time.sleep(60))
        os.kill(t.pid, signal.SIGKILL)
        pool.wait([t])
        with pytest.raises(SolveError, match="died"):
            t.result()


def test_an_exception_in_the_parent_kills_the_children() -> None:
    with pytest.raises(KeyError), Pool(2) as pool:
        pool.submit(lambda: time.sleep(60))
        raise KeyError("the caller failed")
    # no_child_left checks that the sleeper is gone


def launcher(pool: Pool, delay: float, value: object, log: list[int], n: int):
    def launch():
        log.append(n)
        return pool.submit(lambda: (time.sleep(delay), value)[1])
    return launch


def _after_gate(gate: Path | None, value: object) -> object:
    """In the child: block until the parent opens `gate` (a FIFO) for writing, then answer."""
    if gate is not None:
        with open(gate, "rb"):
            pass
    return value


@pytest.mark.parametrize("workers", [1, 2])
def test_first_decisive_goes_by_the_order_not_by_who_finishes_first(workers: int,
                                                                     tmp_path: Path) -> None:
    """Question 1 answers yes before question 0 answers no: the answer is question 1's,
    nothing after it is asked, and when question 0 also says yes, question 0 wins. With two
    workers question 0's child answers only once the parent has read question 1's answer
    (it waits on a FIFO that the parent opens then): an order, not a race of sleeps."""
    for first_yes, expect in ((False, 1), (True, 0)):
        log: list[int] = []
        launched: list[tuple[object, int]] = []
        gate = tmp_path / f"gate-{first_yes}"
        os.mkfifo(gate)

        def answer(t, gate=gate, launched=launched):  # noqa: ANN001 - a Task
            n = next(i for task, i in launched if task is t)
            if n == 1 and workers == 2:
                os.close(os.open(gate, os.O_WRONLY))  # question 0's child may answer now
            return t.result()

        with Pool(workers) as pool:
            def launch(n: int, value: object, wait: bool = False, pool: Pool = pool,
                       log: list[int] = log, launched: list = launched,
                       gate: Path = gate) -> Callable[[], object]:
                def go():
                    log.append(n)
                    g = gate if wait and workers == 2 else None
                    task = pool.submit(lambda: _after_gate(g, value))
                    launched.append((task, n))
                    return task
                return go
            qs = [launch(0, first_yes, wait=True), launch(1, True), launch(2, True),
                  launch(3, True)]
            assert first_decisive(pool, qs, bool, answer) == (expect, True)
        assert log == ([0, 1] if expect == 1 or workers == 2 else [0])


@pytest.mark.parametrize("workers", [1, 2])
def test_first_decisive_none_when_every_answer_is_no(workers: int) -> None:
    log: list[int] = []
    with Pool(workers) as pool:
        qs = [launcher(pool, 0.01 * (n % 2), False, log, n) for n in range(5)]
        assert first_decisive(pool, qs, bool) is None
    assert sorted(log) == [0, 1, 2, 3, 4]


def test_the_worker_count(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MANDUCA_SOLVE_WORKERS", "3")
    assert parallel.default_workers() == 3 and Pool().workers == 3
    monkeypatch.setenv("MANDUCA_SOLVE_WORKERS", "0")
    assert parallel.default_workers() == 1
    monkeypatch.setenv("MANDUCA_SOLVE_WORKERS", "two")
    assert parallel.default_workers() == 1
    monkeypatch.delenv("MANDUCA_SOLVE_WORKERS")
    assert 1 <= parallel.default_workers() <= parallel.MAX_WORKERS
    monkeypatch.setattr(sys, "platform", "darwin")
    assert parallel.default_workers() == 1

"""Independent solves on the machine's other cores: forked children that can be killed.

HiGHS's branch and bound (scipy's milp) runs on one core, and the machines manduca
runs on have two or more. Some of the MILP's questions can be asked side by side: the
narrowing's levels (a circuit of cost >= L? of cost >= L - 1?) and phase two's probes,
each of which assumes that the ones before it answer no. A ``Pool`` runs up to
``workers`` of them at once, each in a forked child that holds a copy of the model as it
stood when the question was put (the parent then undoes its changes and puts the next),
and kills the ones whose answer no longer matters: scipy's milp cannot be interrupted
from Python, a child process can.

fork is used on Linux only (macOS forbids it once its frameworks run threads). There,
the child runs nothing but the solve and writes its pickled answer to a pipe; it takes
no lock that another thread of the parent could hold (no import, no print, no logging),
and exits with ``os._exit``. Elsewhere, or with ``MANDUCA_SOLVE_WORKERS=1``, the
questions run one at a time in the process itself, through the same code.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import selectors
import signal
import sys
import warnings
from collections.abc import Callable, Iterable
from typing import Any

MAX_WORKERS = 2  # the default: one more core for the speculative question
_IN_CHILD = False  # set in a pool's child: its own pools ask one question at a time


def default_workers() -> int:
    """Workers for a Pool: 1 in a pool's child (no nested forks), else
    ``MANDUCA_SOLVE_WORKERS`` if set (>= 1), else up to MAX_WORKERS on Linux (the cores
    this process may use), else 1."""
    if _IN_CHILD:
        return 1
    env = os.environ.get("MANDUCA_SOLVE_WORKERS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            return 1
    if not sys.platform.startswith("linux"):
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(MAX_WORKERS, cores))


class SolveError(RuntimeError):
    """A question raised in its child: the parent re-raises it with the child's message."""


class Task:
    """One question: done once its answer (or the child's error) is in."""

    def __init__(self, pid: int | None = None, fd: int | None = None):
        self.pid, self.fd = pid, fd
        self._buf = bytearray()
        self.done = pid is None
        self.killed = False
        self._ok = True
        self._value: Any = None

    def result(self) -> Any:
        if not self.done:
            raise RuntimeError("the task has not finished")
        if self.killed:
            raise RuntimeError("the task was killed")
        if not self._ok:
            raise SolveError(self._value)
        return self._value

    def _finish(self) -> None:
        assert self.pid is not None and self.fd is not None
        os.close(self.fd)
        self.fd = None
        _reap(self.pid)
        self.done = True
        try:
            self._ok, self._value = pickle.loads(bytes(self._buf))
        except Exception:  # the child died before it wrote its answer (killed, out of memory)
            self._ok, self._value = False, "the solver's child process died without an answer"
        self._buf = bytearray()

    def kill(self) -> None:
        if self.done:
            return
        assert self.pid is not None and self.fd is not None
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGKILL)
        os.close(self.fd)
        self.fd = None
        _reap(self.pid)
        self.done = self.killed = True


def _reap(pid: int) -> None:
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)


class Pool:
    """Up to ``workers`` questions at once (``workers == 1``: each runs when submitted).
    Use as a context manager: leaving it kills every child still running."""

    def __init__(self, workers: int | None = None):
        self.workers = default_workers() if workers is None else max(1, workers)
        self._live: list[Task] = []

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def parallel(self) -> bool:
        return self.workers > 1

    def running(self) -> int:
        return sum(not t.done for t in self._live)

    def submit(self, fn: Callable[[], Any]) -> Task:
        """Run ``fn`` (in a child when parallel): its return value must pickle."""
        if not self.parallel:
            t = Task()
            try:
                t._value = fn()
            except Exception as e:  # like a child's: the caller gets it from result()
                t._ok, t._value = False, f"{type(e).__name__}: {e}"
            return t
        if self.running() >= self.workers:
            raise RuntimeError(f"all {self.workers} workers are busy")
        rd, wr = os.pipe()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # 3.12: fork with threads
            pid = os.fork()
        if pid == 0:  # the child: the solve, its answer, and out
            global _IN_CHILD
            _IN_CHILD = True
            try:
                os.close(rd)
                signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
                try:
                    payload = pickle.dumps((True, fn()))
                except BaseException as e:  # noqa: BLE001 - reported to the parent
                    payload = pickle.dumps((False, f"{type(e).__name__}: {e}"))
                view = memoryview(payload)
                while view:
                    view = view[os.write(wr, view):]
            finally:
                os._exit(0)
        os.close(wr)
        t = Task(pid, rd)
        self._live.append(t)
        return t

    def wait(self, tasks: Iterable[Task]) -> Task:
        """The first of ``tasks`` to finish (one already done: at once)."""
        tasks = list(tasks)
        for t in tasks:
            if t.done:
                return t
        if not tasks:
            raise ValueError("no task to wait for")
        with selectors.DefaultSelector() as sel:
            for t in tasks:
                sel.register(t.fd, selectors.EVENT_READ, t)
            while True:
                for key, _ in sel.select():
                    t = key.data
                    chunk = os.read(t.fd, 1 << 16)
                    if chunk:
                        t._buf += chunk
                        continue
                    sel.unregister(t.fd)
                    t._finish()
                    self._live.remove(t)
                    return t

    def close(self) -> None:
        for t in self._live:
            t.kill()
        self._live.clear()


def first_decisive(pool: Pool, launches: list[Callable[[], Task]],
                   decisive: Callable[[Any], bool],
                   answer: Callable[[Task], Any] = Task.result) -> tuple[int, Any] | None:
    """Ask ``launches`` in order, up to ``pool.workers`` at a time (each call puts one
    question and returns its Task), where each question assumes that every one before it
    answered not decisive. Returns (index, answer) of the first decisive answer in that
    order, or None when none is; the questions after it are killed (or never put).
    ``answer`` reads a finished task (default: its result)."""
    running: dict[int, Task] = {}
    answers: dict[int, Any] = {}
    nxt = first = 0
    try:
        while first < len(launches):
            while first in answers:  # the earliest open question answered: in order
                if decisive(answers[first]):
                    return first, answers[first]
                first += 1
            if first >= len(launches):
                break
            # no question past a decisive answer already in (a later one, found early)
            stop = min((i for i, a in answers.items() if decisive(a)), default=len(launches))
            while nxt < min(stop, len(launches)) and len(running) < pool.workers:
                running[nxt] = launches[nxt]()
                nxt += 1
            t = pool.wait(running.values())
            i = next(n for n, task in running.items() if task is t)
            del running[i]
            answers[i] = answer(t)
        return None
    finally:
        for t in running.values():
            t.kill()

"""What each gait really does per cycle, learned from the cycles the executor has run.

A gait's primitive predicts its cycle by composing its transitions' learned means. A gait
run cycle after cycle can do something else: each transition was learned after other
predecessors (Euler rounds), and the robot carries its history from one transition to
the next (the tendon's capstan, where the contacts sit). On the emulated I-shape turned to
the ends of its ranges, the translation gait 11,01,10 turned 1.2-1.5 degrees per cycle
where its learned transitions predict 0.7, and the closed loop replanned constantly and
overshot the goal's heading.

``CycleModel`` keeps, per circuit of the state graph, the cycles the executor measured,
and gives the planner a library whose primitives predict the blend

    per cycle = (w0 · learned + Σ measured) / (w0 + n)

(component-wise in x, y, θ; ``w0`` = ``PRIOR_CYCLES``: the learned prediction counts as
that many measured cycles). A segment of k cycles from pose a to pose b measures one
per-cycle displacement D with D^k = b ⊖ a (solved in SE(2): the heading is the segment's
turn over k, unwrapped from the poses read after each cycle; the translation the one whose
k turned copies add up to the segment's), and counts as k cycles. A cycle measured from
one of its states is carried to the circuit's other starting states by conjugation with
the learned transitions between them (cycle from state b = P⁻¹ · cycle from a · P, P the
learned a -> b part of the circuit), so running 11,01,10 also corrects 01,10,11. The
correction goes on the cycle's last transition, so the swept path the planner checks
ends where the blend does. Switch transitions keep their learned means.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from host.navigate.poses import compose, relative, wrap
from host.navigate.primitives import Library, Primitive, Step, compose_steps

PRIOR_CYCLES = 2.0  # the learned prediction counts as this many measured cycles
REBUILD_MM, REBUILD_DEG = 0.2, 0.1  # a blend that moved less keeps the planner's library


def inverse(d: np.ndarray) -> np.ndarray:
    """The SE(2) inverse of displacement ``d``: compose(d, inverse(d)) = 0."""
    return relative(d, np.zeros(3))


def root(total: np.ndarray, turn: float, k: int) -> np.ndarray | None:
    """The per-cycle displacement D with D composed k times = ``total``, the heading per
    cycle ``turn / k`` (``turn`` unwrapped); None when the k turned copies of a step cancel
    (the robot turned through whole circles)."""
    th = turn / k
    r = np.radians(th * np.arange(k))
    m = np.array([[np.cos(r).sum(), -np.sin(r).sum()], [np.sin(r).sum(), np.cos(r).sum()]])
    if abs(np.linalg.det(m)) < 1e-6 * k * k:
        return None
    t = np.linalg.solve(m, np.asarray(total[:2], dtype=float))
    return np.array([t[0], t[1], th])


@dataclass
class _Circuit:
    states: tuple[int, ...]  # canonical: rotated to start at its smallest state
    learned: tuple[Step, ...]  # the learned transitions around it, from states[0]
    sum: np.ndarray  # measured per-cycle displacements from states[0], summed
    n: float  # measured cycles


class CycleModel:
    """The library ``lib`` with every gait's cycle corrected by what has been measured."""

    def __init__(self, lib: Library, prior_cycles: float = PRIOR_CYCLES):
        self.base, self.prior = lib, float(prior_cycles)
        self._circuits: dict[tuple[int, ...], _Circuit] = {}
        self._lib = lib
        self._used: dict[tuple[int, ...], np.ndarray] = {}  # blends the library was built on

    # ---------------------------------------------------------------- measuring
    def observe(self, prim: Primitive, start: np.ndarray, end: np.ndarray, cycles: int,
                turn: float | None = None) -> np.ndarray | None:
        """Record ``cycles`` cycles of ``prim`` that moved the robot from ``start`` to
        ``end`` (world poses), turning it by ``turn`` degrees (unwrapped; default the
        wrapped difference). Returns the measured per-cycle displacement, or None when
        nothing could be measured."""
        if cycles < 1:
            return None
        total = relative(start, end)
        d = root(total, float(total[2] if turn is None else turn), cycles)
        if d is None:
            return None
        c, rot = self._circuit(prim)
        d0 = _conjugate(compose_steps(c.learned[:rot]), d)  # as run from the circuit's start
        ref = compose_steps(c.learned) if c.n == 0 else c.sum / c.n
        d0[2] = ref[2] + wrap(d0[2] - ref[2])  # the same turn, not one 360 degrees off
        c.sum = c.sum + cycles * d0
        c.n += cycles
        return d

    def measured(self, prim: Primitive) -> tuple[np.ndarray, float] | None:
        """(mean measured per-cycle displacement from ``prim``'s first state, cycles), or
        None before any."""
        c, rot = self._circuit(prim)
        if c.n == 0:
            return None
        return _conjugate(inverse(compose_steps(c.learned[:rot])), c.sum / c.n), c.n

    # ---------------------------------------------------------------- predicting
    def blend(self, prim: Primitive) -> np.ndarray:
        """The per-cycle displacement the planner uses for ``prim``."""
        c, rot = self._circuit(prim)
        b0 = (self.prior * compose_steps(c.learned) + c.sum) / (self.prior + c.n)
        return _conjugate(inverse(compose_steps(c.learned[:rot])), b0)

    def library(self) -> Library:
        """The library to plan with: the base one until a measurement moves some gait's
        blend by more than REBUILD_MM / REBUILD_DEG (a new library drops the planner's
        cached moves, which cost a rebuild)."""
        blends = {k: self.blend(self._prim_of(c)) for k, c in self._circuits.items() if c.n}
        if not any(_moved(blends[k], self._used.get(k)) for k in blends):
            return self._lib
        prims = [self._corrected(p) for p in self.base.primitives]
        self._lib = replace(self.base, primitives=prims, cache={})
        self._used = blends
        return self._lib

    def report(self) -> list[dict[str, object]]:
        """Per measured gait (as the planner's primitives name it): learned, measured and
        blended per-cycle displacement and the measured cycles."""
        out = []
        for c in self._circuits.values():
            if not c.n:
                continue
            prim = self._prim_of(c)
            m, n = self.measured(prim)  # measured: c.n > 0
            out.append({"gait": list(prim.states), "cycles": n,
                        "learned": prim.per_cycle.tolist(), "measured": m.tolist(),
                        "used": self.blend(prim).tolist()})
        return out

    # ---------------------------------------------------------------- internals
    def _circuit(self, prim: Primitive) -> tuple[_Circuit, int]:
        idx = tuple(s.src for s in prim.steps)
        rot = idx.index(min(idx))
        canon = idx[rot:] + idx[:rot]
        c = self._circuits.get(canon)
        if c is None:
            learned = tuple(self.base.steps[(canon[t], canon[(t + 1) % len(canon)])]
                            for t in range(len(canon)))
            c = self._circuits[canon] = _Circuit(canon, learned, np.zeros(3), 0.0)
        return c, (len(idx) - rot) % len(idx)  # prim starts this many steps into canon

    def _prim_of(self, c: _Circuit) -> Primitive:
        for p in self.base.primitives:
            if tuple(s.src for s in p.steps) == c.states:
                return p
        return Primitive("measured", 0, tuple(self.base.states[i] for i in c.states),
                         c.learned)

    def _corrected(self, prim: Primitive) -> Primitive:
        c, _ = self._circuit(prim)
        if not c.n:
            return prim
        target = self.blend(prim)
        head = compose_steps(prim.steps[:-1])
        last = prim.steps[-1]
        d = relative(head, target)
        d[2] = target[2] - head[2]  # keep the unwrapped turn
        steps = (*prim.steps[:-1], replace(last, d=(float(d[0]), float(d[1]), float(d[2]))))
        return replace(prim, steps=steps)


def _conjugate(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """p · d · p⁻¹: a cycle d run from the end of the partial cycle p, seen from its start
    (with p⁻¹ for p, the other way)."""
    return compose(compose(p, d), inverse(p))


def _moved(a: np.ndarray, b: np.ndarray | None) -> bool:
    if b is None:
        return True
    return bool(np.hypot(*(a[:2] - b[:2])) > REBUILD_MM or abs(a[2] - b[2]) > REBUILD_DEG)

"""How many trials any learner needs to name the best gait: a lower bound.

Garivier and Kaufmann (COLT 2016, "Optimal best arm identification with fixed
confidence", Theorem 1) bound the expected number of samples of every learner that
names the right answer with probability >= 1 - delta on *every* instance:

    E[trials] >= T* · kl(delta, 1 - delta),
    1 / T* = sup_w inf_{lambda in Alt} sum_a w_a KL(mu_a, lambda_a),

w the fraction of trials spent on each transition a, Alt the instances whose best
gait is a different one, kl the Bernoulli relative entropy. Here a trial of transition
a draws (dx, dy, dtheta) ~ N(mu_a, sigma^2 I), so KL(mu_a, lambda_a) =
|mu_a - lambda_a|^2 / (2 sigma^2).

A bound that holds for every learner needs only some of the alternatives (fewer
alternatives make the inf larger, T* smaller): this module uses the instances in which
the runner-up G2 overtakes the best gait G1 through the means of the transitions
where their costs differ. Near the truth, cost(G1) - cost(G2) = Delta + sum_a g_a ·
(lambda_a - mu_a), g_a the gradient of a·J - b·|J| (the paper's cost) per transition
and axis. An axis whose J_L is exactly 0 for either gait sits on the kink of |J_L|; its
means are held fixed (again fewer alternatives). Then

    T* = 2 sigma^2 (sum_a |g_a|)^2 / Delta^2

(the cheapest alternative moves each decisive mean against the gap, the best w is
proportional to |g_a|). The linearisation is exact as long as no alternative moves a
nonzero J_L of either gait across 0; it moves each J_L by at most Delta / min |g|, which
``lower_bound`` checks, and it refuses (ValueError) when that does not hold.

Ignored, so the true need is higher still: the robot's state (a trial starts where the
last one ended: moves to reach a transition are trials too), the unknown sigma, the
noise on the kink axes and on the transitions both gaits share.

``walk_bound`` counts the first and the last of those, for a weaker demand: right on
this robot and on one alternative next to it (the runner-up ahead by a margin), which
it returns as a Rewards object, so that a learner can be run on it too. Paper I-shape,
sigma = 3: ``lower_bound`` 859 trials; ``walk_bound`` 516, for an alternative whose
decisive means are moved by 0.24 at most (``make bench``, module adaptive; numpy 2.4,
scipy 1.17: an earlier install's SLSQP search ended at another alternative, 524), and 2077
with a margin near 0 (lower_bound's demand, alternatives all the way to a tie).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from host.gaits.circuits import arcs_of, circuits
from host.gaits.tasks import TASKS
from host.rewards import Rewards

AXES = ("Tx", "Ty", "Ttheta")


def kl_bernoulli(p: float, q: float) -> float:
    """Relative entropy of Bernoulli(p) from Bernoulli(q)."""
    def term(a: float, b: float) -> float:
        return 0.0 if a == 0 else a * math.log(a / b)

    return term(p, q) + term(1 - p, 1 - q)


def kl_floor(p: float, budget: float) -> float:
    """The smallest q <= p with kl(p, q) <= budget: a learner that names a gait with
    probability p on one robot, after trials carrying ``budget`` nats of evidence against
    another robot on average, still names it there with probability >= q."""
    if budget <= 0 or p <= 0:
        return p
    lo, hi = 0.0, p  # kl(p, q) falls as q rises to p
    for _ in range(100):
        mid = (lo + hi) / 2
        if kl_bernoulli(p, mid) > budget:
            lo = mid
        else:
            hi = mid
    return hi


@dataclass(frozen=True)
class TrialBound:
    trials: float  # E[trials] >= this, for every learner right w.p. >= 1 - delta everywhere
    t_star: float  # T*: trials per unit of kl(delta, 1 - delta)
    best: tuple[int, ...]  # G1 (state indices, canonical rotation; () = standing still)
    runner_up: tuple[int, ...]  # G2
    gap: float  # cost(G1) - cost(G2)
    weights: dict[tuple[int, int], float]  # the best allocation w_a over the decisive arcs


def _sums(T: np.ndarray, cycle: tuple[int, ...]) -> np.ndarray:
    """J_L of a circuit (x, y, theta) under the means T (3, K, K); () is standing still."""
    arcs = arcs_of(cycle) if len(cycle) > 1 else []
    return np.array([sum(T[L][i, j] for i, j in arcs) for L in range(3)], dtype=float)


def _gradient(T: np.ndarray, task, cycle: tuple[int, ...]) -> tuple[dict, list[int]]:
    """d cost / d mean per arc (a (3,) vector) and the axes at the kink (J_L == 0)."""
    arcs = arcs_of(cycle) if len(cycle) > 1 else []
    J = _sums(T, cycle)
    kink = [L for L in range(3) if task.b[L] > 0 and J[L] == 0]
    g = np.asarray(task.a, dtype=float) - np.asarray(task.b, dtype=float) * np.sign(J)
    return {a: g.copy() for a in arcs}, kink


def _decisive(rewards: Rewards, task: str) -> tuple:
    """G1, G2, their gap and the cost difference's gradient per decisive arc: the arcs
    where cost(G1) - cost(G2) depends on the means, kink axes held fixed (zero)."""
    t = TASKS[task]
    T = np.stack([np.asarray(rewards.T[a], dtype=float) for a in AXES])
    cs = circuits(rewards.K)
    cands = [()] + [c for c in cs.cycles if len(c) > 1]

    def J(c: tuple[int, ...]) -> np.ndarray:
        return _sums(T, c)

    costs = np.array([float(t.cost(J(c))) for c in cands])
    order = np.argsort(-costs, kind="stable")
    g1, g2 = cands[order[0]], cands[order[1]]
    gap = float(costs[order[0]] - costs[order[1]])
    if gap <= 0:
        raise ValueError("the best gait is not unique: no finite bound")
    d1, kink1 = _gradient(T, t, g1)
    d2, kink2 = _gradient(T, t, g2)
    grads = {}
    for a in sorted(set(d1) | set(d2)):
        g = d1.get(a, np.zeros(3)) - d2.get(a, np.zeros(3))
        for L in kink1 if a in d1 else []:
            g[L] = 0.0
        for L in kink2 if a in d2 else []:
            g[L] = 0.0
        if np.any(g):
            grads[a] = g
    if not grads:
        raise ValueError("the decisive means are all on kinks: no linear bound")
    return t, T, g1, g2, gap, grads, J


def _check_linear(t, J, gaits, grads: dict, shift: float) -> None:
    """An alternative that moves cost(G1) - cost(G2) by ``shift`` moves coordinate c by
    at most shift / |g_c|, so any J_L by at most shift / min |g_c|: it must not carry a
    nonzero J_L of either gait across 0, where |J_L| stops being linear."""
    reach = shift / min(abs(v) for g in grads.values() for v in g if v)
    for c in gaits:
        Jc = J(c)
        for L in range(3):
            if t.b[L] > 0 and Jc[L] != 0 and abs(Jc[L]) < reach:
                raise ValueError("an alternative could move |J| across its kink: "
                                 "the linear bound does not hold here")


def lower_bound(rewards: Rewards, task: str, sigma: float, delta: float = 0.05) -> TrialBound:
    """The Garivier-Kaufmann bound above for ``task`` on the true ``rewards`` (K <= 8,
    by enumeration; standing still counts as a gait of cost 0)."""
    if not 0 < delta < 0.5:
        raise ValueError("delta must be in (0, 0.5)")
    t, _, g1, g2, gap, grads, J = _decisive(rewards, task)
    # a J_L exactly at reach is refused too: there the gap closes on the kink itself
    _check_linear(t, J, (g1, g2), grads, gap * (1 + 1e-12))
    norms = {a: float(np.linalg.norm(g)) for a, g in grads.items()}
    total = sum(norms.values())
    t_star = 2.0 * sigma ** 2 * total ** 2 / gap ** 2
    return TrialBound(t_star * kl_bernoulli(delta, 1 - delta), t_star, g1, g2, gap,
                      {a: v / total for a, v in norms.items()})


@dataclass(frozen=True)
class WalkBound:
    trials: float  # E[trials] on this robot >= this, for a learner right w.p. >= 1 - delta
    #                on this robot and on ``alternative``
    rate: float  # max over circuits of the mean KL per trial between the two robots
    best: tuple[int, ...]  # G1
    runner_up: tuple[int, ...]  # G2
    gap: float  # cost(G1) - cost(G2) here
    margin: float  # cost(G2) - cost(G1) on the alternative (true costs)
    alternative: Rewards  # the robot the learner must also get right
    weights: dict[tuple[int, int], float]  # the saddle's circulation: trials per arc (fraction)


def _rows(t, g1: tuple, g2: tuple, J1: np.ndarray, J2: np.ndarray, arcs: list,
          signs: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The gap's linear model over the means (arc, axis) of ``arcs``: a row of how much a
    move closes cost(G1) - cost(G2), and rows that must stay 0. An axis where J_L of G1 is
    0 (a kink) closes with the given sign whichever way it moves (|x| >= s·x, so the true
    closure is at least the model's); where J_L of G2 is 0 its J_L is held at 0."""
    in1, in2 = set(arcs_of(g1)) if g1 else set(), set(arcs_of(g2)) if g2 else set()
    a, b = np.asarray(t.a, dtype=float), np.asarray(t.b, dtype=float)
    close = np.zeros((len(arcs), 3))
    hold = []
    kinks1 = [L for L in range(3) if b[L] > 0 and J1[L] == 0]
    for L in range(3):
        s1 = signs[kinks1.index(L)] if L in kinks1 else np.sign(J1[L])
        for n, arc in enumerate(arcs):
            if arc in in1:  # what raises cost(G1) widens the gap
                close[n, L] -= a[L] - b[L] * s1
            if arc in in2 and not (b[L] > 0 and J2[L] == 0):
                close[n, L] += a[L] - b[L] * np.sign(J2[L])
        if b[L] > 0 and J2[L] == 0 and in2:
            row = np.zeros((len(arcs), 3))
            for n, arc in enumerate(arcs):
                if arc in in2:
                    row[n, L] = 1.0
            hold.append(row.ravel())
    return close.ravel(), np.array(hold).reshape(len(hold), close.size)


def _least_move(M: np.ndarray, rhs: np.ndarray, w: np.ndarray) -> np.ndarray:
    """argmin sum_c w_c d_c^2 subject to M d = rhs (w > 0 per coordinate)."""
    Q = (M / w) @ M.T
    nu = np.linalg.lstsq(Q, rhs, rcond=None)[0]
    return (M.T @ nu) / w


def _circulations(n_arcs: int, E: np.ndarray, value, starts: int,
                  rng: np.random.Generator) -> list[np.ndarray]:
    """Local maxima of ``value`` over circulations w (E w = 0, sum w = 1, w >= 0), by
    SLSQP from the uniform circulation and from ``starts - 1`` random points."""
    found = []
    for s in range(starts):
        w0 = np.full(n_arcs, 1.0 / n_arcs) if s == 0 else rng.dirichlet(np.ones(n_arcs))
        res = minimize(lambda w: -value(w), w0, method="SLSQP", bounds=[(0.0, 1.0)] * n_arcs,
                       constraints=[{"type": "eq", "fun": lambda w: E @ w},
                                    {"type": "eq", "fun": lambda w: w.sum() - 1}],
                       options={"maxiter": 500, "ftol": 1e-12})
        w = np.maximum(res.x, 0.0)
        found.append(w / w.sum())
    return found


def walk_bound(rewards: Rewards, task: str, sigma: float, delta: float = 0.05,
               margin: float | None = None, starts: int = 8) -> WalkBound:
    """A lower bound on E[trials] that counts the walk (every trial starts where the last
    one ended, so the moves that reach a transition are trials too) and the kinks.

    The learner must be right w.p. >= 1 - delta on this robot and on one other, the
    ``alternative``: the same robot with the decisive means moved so that the runner-up
    G2 beats G1 by ``margin`` (default: the gap itself, this robot's decision mirrored).
    By the change of measure (Kaufmann, Cappe and Garivier, JMLR 2016, Lemma 1),
    sum_a E[N_a] KL_a >= kl(delta, 1 - delta), KL_a = |mu_a - lambda_a|^2 / (2 sigma^2).
    A walk's counts, closed by one arc back to its start (the digraph is complete), are a
    sum of circuits, so sum_a E[N_a] KL_a <= (E[N] + 1) · rate, rate = the largest mean
    KL per trial of a circuit, and E[N] >= kl / rate - 1.

    The alternative is the saddle point of sup_w inf_lambda sum_a w_a KL_a over
    circulations w (SLSQP from ``starts`` points) and linear moves of the means, a kink
    axis of G1 closing the gap whichever way it moves (either sign is tried). The bound
    holds for the one alternative returned whatever the search found: its true costs are
    checked and its rate is exact; a better search only makes it tighter."""
    if not 0 < delta < 0.5:
        raise ValueError("delta must be in (0, 0.5)")
    t, T, g1, g2, gap, _, J = _decisive(rewards, task)
    m = gap if margin is None else float(margin)
    if not m > 0:
        raise ValueError("margin must be > 0")
    k = rewards.K
    arcs = sorted(set(arcs_of(g1) if g1 else []) | set(arcs_of(g2) if g2 else []))
    all_arcs = [(i, j) for i in range(k) for j in range(k) if i != j]
    pos = np.array([all_arcs.index(a) for a in arcs])
    cs = circuits(k)
    keep = [n for n, c in enumerate(cs.cycles) if len(c) > 1]
    inc = cs.incidence[keep][:, [i * k + j for i, j in arcs]]
    lengths = cs.lengths[keep]
    E = np.zeros((k, len(all_arcs)))
    for n, (i, j) in enumerate(all_arcs):
        E[i, n] += 1
        E[j, n] -= 1
    kinks1 = [L for L in range(3) if t.b[L] > 0 and J(g1)[L] == 0]
    rng = np.random.default_rng(0)
    best = None
    for signs in itertools.product((1, -1), repeat=len(kinks1)):
        close, hold = _rows(t, g1, g2, J(g1), J(g2), arcs, signs)
        M = np.vstack([close[None], hold])
        rhs = np.zeros(len(M))
        rhs[0] = gap + m

        def move(w: np.ndarray, M: np.ndarray = M, rhs: np.ndarray = rhs) -> np.ndarray:
            return _least_move(M, rhs, np.repeat(np.maximum(w[pos], 1e-12), 3))

        def value(w: np.ndarray, move=move) -> float:
            d = move(w)
            return float((np.repeat(np.maximum(w[pos], 1e-12), 3) * d * d).sum())

        for w in _circulations(len(all_arcs), E, value, starts, rng):
            d = move(w).reshape(len(arcs), 3)
            lam = np.array(T, dtype=float)
            for n, (i, j) in enumerate(arcs):
                lam[:, i, j] += d[n]
            lead = float(t.cost(_sums(lam, g2)) - t.cost(_sums(lam, g1)))
            if lead < m * (1 - 1e-9):
                continue  # a mean crossed a kink: this one is no alternative
            rate = float((inc @ ((d ** 2).sum(axis=1) / (2 * sigma ** 2)) / lengths).max())
            if best is None or rate < best[0]:
                best = (rate, lead, lam, w)
    if best is None:
        raise ValueError("no alternative found whose costs hold up: no bound here")
    rate, lead, lam, w = best
    alternative = Rewards(rewards.mechanisms, rewards.behaviours, list(rewards.states),
                          {name: lam[L] for L, name in enumerate(AXES)})
    return WalkBound(max(kl_bernoulli(delta, 1 - delta) / rate - 1.0, 0.0), rate, g1, g2,
                     gap, lead, alternative,
                     {a: float(x) for a, x in zip(all_arcs, w, strict=True) if x > 1e-3})


__all__ = ["TrialBound", "WalkBound", "kl_bernoulli", "kl_floor", "lower_bound", "walk_bound"]

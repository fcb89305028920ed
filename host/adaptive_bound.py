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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.gaits.circuits import arcs_of, circuits
from host.gaits.tasks import TASKS
from host.rewards import Rewards

AXES = ("Tx", "Ty", "Ttheta")


def kl_bernoulli(p: float, q: float) -> float:
    """Relative entropy of Bernoulli(p) from Bernoulli(q)."""
    def term(a: float, b: float) -> float:
        return 0.0 if a == 0 else a * math.log(a / b)

    return term(p, q) + term(1 - p, 1 - q)


@dataclass(frozen=True)
class TrialBound:
    trials: float  # E[trials] >= this, for every learner right w.p. >= 1 - delta everywhere
    t_star: float  # T*: trials per unit of kl(delta, 1 - delta)
    best: tuple[int, ...]  # G1 (state indices, canonical rotation; () = standing still)
    runner_up: tuple[int, ...]  # G2
    gap: float  # cost(G1) - cost(G2)
    weights: dict[tuple[int, int], float]  # the best allocation w_a over the decisive arcs


def _gradient(T: np.ndarray, task, cycle: tuple[int, ...]) -> tuple[dict, list[int]]:
    """d cost / d mean per arc (a (3,) vector) and the axes at the kink (J_L == 0)."""
    arcs = arcs_of(cycle) if len(cycle) > 1 else []
    J = np.array([sum(T[L][i, j] for i, j in arcs) for L in range(3)])
    kink = [L for L in range(3) if task.b[L] > 0 and J[L] == 0]
    g = np.asarray(task.a, dtype=float) - np.asarray(task.b, dtype=float) * np.sign(J)
    return {a: g.copy() for a in arcs}, kink


def lower_bound(rewards: Rewards, task: str, sigma: float, delta: float = 0.05) -> TrialBound:
    """The Garivier-Kaufmann bound above for ``task`` on the true ``rewards`` (K <= 8,
    by enumeration; standing still counts as a gait of cost 0)."""
    if not 0 < delta < 0.5:
        raise ValueError("delta must be in (0, 0.5)")
    t = TASKS[task]
    T = np.stack([np.asarray(rewards.T[a], dtype=float) for a in AXES])
    cs = circuits(rewards.K)
    cands = [()] + [c for c in cs.cycles if len(c) > 1]

    def cost(c: tuple[int, ...]) -> float:
        arcs = arcs_of(c) if len(c) > 1 else []
        J = np.array([sum(T[L][i, j] for i, j in arcs) for L in range(3)])
        return float(t.cost(J))

    costs = np.array([cost(c) for c in cands])
    order = np.argsort(-costs, kind="stable")
    g1, g2 = cands[order[0]], cands[order[1]]
    gap = float(costs[order[0]] - costs[order[1]])
    if gap <= 0:
        raise ValueError("the best gait is not unique: no finite bound")
    d1, kink1 = _gradient(T, t, g1)
    d2, kink2 = _gradient(T, t, g2)
    arcs = sorted(set(d1) | set(d2))
    norms = {}
    for a in arcs:
        g = d1.get(a, np.zeros(3)) - d2.get(a, np.zeros(3))
        for L in kink1 if a in d1 else []:
            g[L] = 0.0
        for L in kink2 if a in d2 else []:
            g[L] = 0.0
        if np.any(g):
            norms[a] = float(np.linalg.norm(g))
    if not norms:
        raise ValueError("the decisive means are all on kinks: no linear bound")
    # an alternative moves coordinate c by at most gap / |g_c|, so J_L by at most
    # gap / min |g_c|: it must not reach 0 for any nonzero J_L of either gait
    reach = gap / min(abs(v) for a in norms for v in (d1.get(a, np.zeros(3))
                                                      - d2.get(a, np.zeros(3))) if v)
    for c in (g1, g2):
        arcs_c = arcs_of(c) if len(c) > 1 else []
        for L in range(3):
            J = sum(T[L][i, j] for i, j in arcs_c)
            if t.b[L] > 0 and J != 0 and abs(J) <= reach:
                raise ValueError("an alternative could move |J| across its kink: "
                                 "the linear bound does not hold here")
    total = sum(norms.values())
    t_star = 2.0 * sigma ** 2 * total ** 2 / gap ** 2
    return TrialBound(t_star * kl_bernoulli(delta, 1 - delta), t_star, g1, g2, gap,
                      {a: v / total for a, v in norms.items()})


__all__ = ["TrialBound", "kl_bernoulli", "lower_bound"]

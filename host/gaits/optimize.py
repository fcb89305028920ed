"""``optimize()``: the best periodic gait for a task (paper Eqs. J_L, S_T, S_R and beyond).

``method="enumerate"`` scores every elementary circuit (K <= 10); ``"milp"`` solves
exactly at any K (``host.gaits.milp``); ``"bnb"`` solves exactly by branch and bound
in C (``host.gaits.bnb``, K <= 128); ``"auto"`` enumerates up to K = 8 and above it
takes the branch and bound where it can (its library built, K <= 128), else the MILP.
All rank with the same tie-break: equal costs (within ``TIE_TOL``) go to fewer
transitions, then to the canonical order (each circuit rotated to start at its smallest
state index, compared lexicographically).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from host.errors import UsageError
from host.gaits import bnb, heuristic, native
from host.gaits.circuits import ENUMERATE_MAX_K, arcs_of, canonical, circuit_count
from host.gaits.confidence import describe as describe_confidence
from host.gaits.confidence import gait_confidence
from host.gaits.enumeration import score_all, top_indices
from host.gaits.objective import Objective, Problem, build_problem
from host.gaits.result import TIE_TOL, Gait, OptimizeResult, rank, standing_still
from host.gaits.se2 import compose
from host.gaits.tasks import AXES, Task, get_task, parse_weights
from host.rewards import Rewards
from host.states import check_state, state_index

if TYPE_CHECKING:
    from host.gaits.model import Progress

AUTO_ENUMERATE_MAX_K = 8
MILP_MAX_VALUE = 4096.0  # the MILP solves rewards scaled to at most this (milp_scale)
METHODS = ("auto", "enumerate", "milp", "bnb")


def resolve_task(task: str, weights: str | dict[str, float] | None) -> Task:
    return parse_weights(weights) if weights is not None else get_task(task)


def optimize(rewards: Rewards, task: str = "translate+x", top: int = 5, method: str = "auto",
             time_limit: float | None = None, weights: str | dict[str, float] | None = None,
             per_second: bool = False, risk: float = 0.0,
             max_std: float | None = None,
             progress: Progress | None = None) -> OptimizeResult:
    """The best gait for ``task`` and the ``top`` best distinct gaits, ranked.
    ``progress`` gets a line whenever the MILP moves on (enumeration is quick: none)."""
    _check_args(top, method, time_limit)
    objective = Objective(resolve_task(task, weights), float(risk), max_std, per_second)
    problem = build_problem(rewards, objective)
    k = rewards.K
    if method == "enumerate" and k > ENUMERATE_MAX_K:
        raise UsageError(f"--method enumerate is limited to K <= {ENUMERATE_MAX_K} states; "
                         f"this robot has K = {k} ({circuit_count(k):.3g} circuits)",
                         "use --method milp or auto, which solve exactly at any K")
    use_enum = method == "enumerate" or (method == "auto" and k <= AUTO_ENUMERATE_MAX_K)
    used = "enumerate" if use_enum else _exact_method(method, problem, top)
    if use_enum:
        gaits, productive, optimal, gap, stats = _by_enumeration(rewards, problem, top)
        cands = [g.indices for g in gaits]
    elif used == "bnb":
        solve = bnb.solve_top_risk if objective.risk else bnb.solve_top
        out = solve(problem, top, time_limit, progress)
        if out.infeasible and objective.max_std is not None:
            raise _infeasible(problem)
        cands, productive, optimal, gap, stats = out.cycles, None, out.optimal, out.gap, \
            out.stats
        gaits = [_gait(rewards, problem, c) for c in cands]
    else:
        cands, productive, optimal, gap, stats = _by_milp(problem, top, time_limit, progress)
        gaits = [_gait(rewards, problem, c) for c in cands]
    ranked = rank(gaits)[:top]  # each method may find more candidates (ties, a pool)
    _add_se2(problem, ranked)
    se2_best = _se2_best(ranked)  # re-ranks exactly the top N, whatever the method
    best = ranked[0] if ranked and ranked[0].cost > TIE_TOL * max(1.0, abs(ranked[0].cost)) \
        else standing_still()
    proven = {canonical(c) for c in stats.pop("proven_cycles", [])}
    places = len(ranked) if optimal else \
        next((n for n, g in enumerate(ranked) if g.indices not in proven), len(ranked))
    res = OptimizeResult(objective.task.name, circuit_count(k), productive, best, ranked,
                         used, optimal, gap,
                         objective.describe(), [], se2_best, stats, proven_places=places)
    if res.moves and not (objective.risk or objective.per_second):  # the plain cost's
        res.confidence = gait_confidence(rewards, objective.task, best.indices,
                                         ranked[1].indices if len(ranked) > 1 else None)
    res.reasoning = _reasoning(res, k, cands, ranked)
    return res


def score(rewards: Rewards, states: list[str]) -> dict[str, float]:
    """Summed rewards {"x", "y", "theta"} of a gait (paper Eq. J_L), closing the circuit."""
    idx = gait_indices(rewards, states)
    T = [np.asarray(rewards.T[a], dtype=float) for a in ("Tx", "Ty", "Ttheta")]
    return {ax: float(sum(T[n][i, j] for i, j in arcs_of(idx))) for n, ax in enumerate(AXES)}


def gait_indices(rewards: Rewards, states: list[str]) -> tuple[int, ...]:
    """State indices of a gait given as state strings (a repeated end state is dropped)."""
    if not states:
        raise UsageError("the gait names no state", "give states like 10,11,01")
    s = [check_state(str(x), rewards.mechanisms, rewards.behaviours) for x in states]
    if len(s) > 1 and s[0] == s[-1]:
        s = s[:-1]
    return tuple(state_index(x, rewards.behaviours) for x in s)


def _check_args(top: int, method: str, time_limit: float | None) -> None:
    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise UsageError(f"--top {top!r} must be a whole number >= 1", "e.g. --top 5")
    if method not in METHODS:
        raise UsageError(f"unknown method {method!r}", f"use one of {', '.join(METHODS)}")
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise UsageError(f"--time-limit {time_limit!r} must be a positive number of seconds",
                         "e.g. --time-limit 30")


def _exact_method(method: str, problem: Problem, top: int) -> str:
    """"bnb" or "milp" for --method bnb, milp or auto above the enumeration."""
    if method == "milp":
        return "milp"
    why = bnb.why_not(problem, top)
    if method == "bnb" and why is not None:
        raise UsageError(f"--method bnb cannot solve this: {why}",
                         "use --method milp (or auto, which picks it)")
    return "bnb" if why is None else "milp"


def _by_enumeration(rewards: Rewards, problem: Problem, n: int):
    scored = score_all(problem)
    if problem.objective.max_std is not None and not np.isfinite(scored.value).any():
        raise _infeasible(problem)
    with_std = bool(problem.objective.risk or problem.objective.max_std is not None)
    gaits = []
    for i in top_indices(scored, n):
        c = scored.cset.cycles[i]
        J = scored.J[i]
        gaits.append(Gait([rewards.states[s] for s in c], c, float(scored.value[i]),
                          {"x": float(J[0]), "y": float(J[1]), "theta": float(J[2])},
                          math.sqrt(max(float(scored.V[i]), 0.0)) if with_std else None,
                          None if scored.D is None else float(scored.D[i])))
    return gaits, scored.productive, True, 0.0, {"circuits_scored": len(scored.cset)}


def milp_scale(problem: Problem) -> float:
    """The power of two that brings the rewards to |value| <= MILP_MAX_VALUE (1 when they
    are already): HiGHS works to absolute tolerances of about 1e-6 to 1e-9 and returned
    wrong circuits as proven optimal at 1e8 (an audit's 4 x 4, --top 5: two of five), and
    a model error near 1e15. A power of two scales exactly, so ties stay ties."""
    m = max(float(np.abs(problem.T).max(initial=0.0)),
            math.sqrt(float(problem.var.max(initial=0.0))))
    if not m > MILP_MAX_VALUE:
        return 1.0
    return 2.0 ** -math.ceil(math.log2(m / MILP_MAX_VALUE))


def _by_milp(problem: Problem, n: int, time_limit: float | None,
             progress: Progress | None):
    from host.gaits import milp

    f = milp_scale(problem)
    out = milp.solve_top(problem if f == 1.0 else problem.scaled(f), n, time_limit,
                         progress)
    if not out.cycles and problem.objective.max_std is not None and out.infeasible:
        raise _infeasible(problem)
    # where the incumbent heuristic ran: "C" (host.gaits.native) or "numpy" (its library
    # not built, or K above its bound)
    fast = heuristic.USE_NATIVE and native.available(problem.k)
    return out.cycles, None, out.optimal, out.gap, {**out.stats,
                                                    "incumbent_search": "C" if fast else "numpy"}


def _infeasible(problem: Problem) -> UsageError:
    return UsageError(f"no gait has a cost std <= {problem.objective.max_std:.12g} per cycle",
                      "raise --max-std, or learn more trials to shrink the std")


def _gait(rewards: Rewards, problem: Problem, cycle: tuple[int, ...]) -> Gait:
    c = canonical(cycle)
    J, V, D = problem.sums(arcs_of(c))
    with np.errstate(divide="ignore", invalid="ignore"):
        value = float(problem.value(J[None, :], np.array([V]),
                                    None if D is None else np.array([D]))[0])
    std = math.sqrt(V) if (problem.objective.risk or problem.objective.max_std is not None) \
        else None
    return Gait([rewards.states[i] for i in c], c, value,
                {ax: float(J[n]) for n, ax in enumerate(AXES)}, std, D)


def _add_se2(problem: Problem, gaits: list[Gait]) -> None:
    for g in gaits:
        X, Y, TH = compose(problem.T, g.indices)
        D = None if g.duration_s is None else np.array([g.duration_s])
        V = np.array([(g.std or 0.0) ** 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            c = float(problem.value(np.array([[X, Y, TH]]), V, D)[0])
        g.se2 = {"x": X, "y": Y, "theta": TH, "cost": c}


def _se2_best(gaits: list[Gait]) -> Gait | None:
    if not gaits:
        return None
    proxies = [Gait(g.states, g.indices, g.se2["cost"], g.J) for g in gaits if g.se2]
    best = rank(proxies)[0]
    return next(g for g in gaits if g.indices == best.indices)


# how phase one was narrowed by the root LP (host.gaits.narrowing), for the last solve
NARROWING_LINES = {
    "levels": "The root LP bounded the cost; {n} level solve(s) (is there a circuit of "
              "cost >= L?) with the arcs fixed that such a circuit cannot use.",
    "hamiltonian": "The best circuit through all {k} states first; the LP ruled out a "
                   "shorter one as good.",
    "hamiltonian, shorter": "The best circuit through all {k} states first; a shorter "
                            "circuit beat it.",
}


def _reasoning(res: OptimizeResult, k: int, cands: list, ranked: list[Gait]) -> list[str]:
    lines = [f"K = {k} states: {res.circuits:,} elementary circuits (paper's formula), "
             f"{k} of them self-loops (standing still, never a gait)."]
    if res.method == "enumerate":
        lines.append(f"Scored all {res.circuits - k:,} gaits with J_L (Eq. J_L) and cost "
                     f"{res.objective}; {res.productive:,} beat standing still.")
    else:
        n = res.proven_places
        gap = f", gap {res.gap:.2%}" if res.gap is not None and math.isfinite(res.gap) else ""
        state = "proven optimal" if res.optimal else f"time limit reached{gap}" if not n \
            else (f"places 1-{n}" if n > 1 else "the best") + \
            f" proven optimal; time limit reached at place {n + 1}{gap}"
        if res.method == "bnb":
            lines.append(f"Exact branch and bound (Lagrangian assignment bounds, in C) over "
                         f"all circuits, cost {res.objective}: {state} "
                         f"({res.stats.get('nodes', 0):,} nodes, "
                         f"{res.stats.get('searches', 0)} searches).")
        else:
            lines.append(f"Exact MILP (HiGHS) over all circuits, cost {res.objective}: "
                         f"{state} ({res.stats.get('solves', '?')} solves, "
                         f"{res.stats.get('cuts', 0)} subtour cuts).")
        how = NARROWING_LINES.get(res.stats.get("narrowing", "none"))
        if how:
            lines.append(how.format(k=k, n=res.stats.get("level_solves", 0)))
        if res.stats.get("incumbent_search") == "numpy" and k <= native.MAX_K:
            lines.append("The incumbent heuristic ran in numpy, 15-30x slower than in C: "
                         f"{native.LIB_PATH.name} is not loaded (`make host-native` builds it).")
    if not cands and not res.optimal:
        lines.append("The time limit was reached before the solver found any circuit: "
                     "no answer yet (raise --time-limit).")
        return lines
    if not res.moves:
        lines.append("No gait beats standing still for this task (best cost <= 0): "
                     "the robot should stay put.")
        return lines
    b = res.best
    lines.append(f"Best: {' -> '.join(b.states)} -> {b.states[0]}, cost {b.cost:.4g} "
                 f"(J_x {b.J['x']:.4g}, J_y {b.J['y']:.4g}, J_θ {b.J['theta']:.4g}).")
    tied = [g for g in ranked[1:] if abs(g.cost - b.cost) <= TIE_TOL * max(1.0, abs(b.cost))]
    if res.stats.get("tie_break_limit"):
        lines.append("The cost is proven optimal, but the time limit ran out in the tie-break: "
                     "among the gaits of that cost, the canonical order is not proven.")
    elif res.stats.get("tie_break_proven", True) is None:
        lines.append("With --risk on the MILP above K = 16 exact ties are not searched "
                     "(learned stds hardly ever tie): the canonical order among gaits of "
                     "exactly this value is not proven.")
    elif res.stats.get("tie_break_proven") is False:
        n = res.stats.get("ties_found", "many")
        lines.append(f"At least {n} circuits tie at that cost: the cost is proven, the "
                     f"canonical order was only checked among those {n}.")
    elif tied:
        lines.append(f"Tied with {len(tied)} other gait(s) at that cost: chose the one with "
                     "fewer transitions, then the canonical order.")
    elif len(ranked) > 1:
        lines.append(f"Runner-up {' -> '.join(ranked[1].states)} is {b.cost - ranked[1].cost:.4g}"
                     " behind.")
    if res.confidence is not None:
        lines.append(describe_confidence(res.confidence))
    if res.se2_best is not None and res.se2_best.indices != b.indices:
        lines.append(f"Composing the motions in SE(2) re-ranks the top {len(ranked)}: "
                     f"{' -> '.join(res.se2_best.states)} moves best per cycle "
                     f"(composed cost {res.se2_best.se2['cost']:.4g}).")
    elif b.se2 is not None:
        lines.append(f"Composed in SE(2) the best gait still wins (composed cost "
                     f"{b.se2['cost']:.4g}).")
    return lines

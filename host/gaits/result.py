"""What the optimiser returns: gaits, the ranked list, and how they were found."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from host.gaits.confidence import GaitConfidence

TIE_TOL = 1e-9  # costs this close (relative to max(1, |cost|)) are a tie


def ties(a: float, b: float) -> bool:
    return abs(a - b) <= TIE_TOL * max(1.0, abs(a), abs(b))


@dataclass
class Gait:
    """One periodic gait: a circuit of states, canonical rotation, no repeated end state."""

    states: list[str]
    indices: tuple[int, ...]
    cost: float  # the objective value (the task's cost unless --risk/--per-second)
    J: dict[str, float]  # summed rewards, paper Eq. J_L
    std: float | None = None  # std of the cost per cycle (with --risk / --max-std)
    duration_s: float | None = None  # cycle time (with --per-second)
    se2: dict[str, float] | None = None  # composed displacement per cycle + its cost

    @property
    def length(self) -> int:
        return len(self.indices)

    def sort_key(self) -> tuple[int, tuple[int, ...]]:
        """Tie-break among equal costs: fewer transitions, then canonical order."""
        return (self.length, self.indices)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"states": list(self.states), "cost": self.cost, "J": dict(self.J)}
        if self.std is not None:
            d["std"] = self.std
        if self.duration_s is not None:
            d["duration_s"] = self.duration_s
        if self.se2 is not None:
            d["se2"] = dict(self.se2)
        return d


def standing_still() -> Gait:
    return Gait([], (), 0.0, {"x": 0.0, "y": 0.0, "theta": 0.0})


@dataclass
class OptimizeResult:
    task: str
    circuits: int  # elementary circuits on K states, self-loops included (paper's formula)
    productive: int | None  # circuits that beat standing still (None when not enumerated)
    best: Gait  # states == [] when nothing beats standing still
    ranked: list[Gait]
    method: str  # "enumerate", "bnb" or "milp"
    optimal: bool
    gap: float | None  # relative MIP gap (0 when proven optimal)
    objective: str = ""
    reasoning: list[str] = field(default_factory=list)
    se2_best: Gait | None = None  # best of the ranked candidates by composed SE(2) motion
    stats: dict[str, Any] = field(default_factory=dict)
    # the best gait's cost posterior from the learned std and n (host.gaits.confidence);
    # None without them, for standing still, and with --risk or --per-second
    confidence: GaitConfidence | None = None
    # how many of ``ranked``, from the first, are proven to be the best left (the cost of
    # each; the tie-break is tie_break_proven's): all of them when optimal
    proven_places: int = 0

    @property
    def moves(self) -> bool:
        return bool(self.best.states)

    def to_json(self) -> dict[str, Any]:
        # the cost itself not proven (a time limit): its ties were not searched
        proven = self.stats.get("tie_break_proven", True) if self.optimal else None
        return {
            "task": self.task,
            "circuits": self.circuits,
            "productive": self.productive,
            "best": self.best.to_json(),
            "ranked": [g.to_json() for g in self.ranked],
            "method": self.method,
            "optimal": self.optimal,
            # null when unknown (no circuit, or no bound): JSON has no Infinity
            "gap": self.gap if self.gap is not None and math.isfinite(self.gap) else None,
            # false when more circuits tie at the proven cost than the MILP's tie search
            # collects, or the time limit came after the cost was proven: the cost is
            # proven, the canonical order among the gaits of that cost not; null when
            # ties were not searched (optimal false, or --risk on the MILP above K = 16)
            "tie_break_proven": None if proven is None else bool(proven),
            # a time limit with --top N: the first places are still proven
            "proven_places": self.proven_places,
            "confidence": None if self.confidence is None else self.confidence.to_json(),
        }


def rank(gaits: list[Gait]) -> list[Gait]:
    """Best first; costs within TIE_TOL are ordered by fewer transitions, then canonical order."""
    by_cost = sorted(gaits, key=lambda g: -g.cost)
    out: list[Gait] = []
    start = 0
    while start < len(by_cost):
        end = start + 1
        while end < len(by_cost) and ties(by_cost[start].cost, by_cost[end].cost):
            end += 1
        out.extend(sorted(by_cost[start:end], key=Gait.sort_key))
        start = end
    return out

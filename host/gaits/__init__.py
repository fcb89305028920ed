"""Gait optimisation (paper, section Optimization): circuits, cost, exact solvers.

    from host.gaits import optimize, score, TASKS
    res = optimize(rewards, task="translate+x", top=5, method="auto", time_limit=None,
                   weights=None, per_second=False, risk=0.0, max_std=None)
    res.to_json()      # {"task", "circuits", "productive", "best": {"states", "cost", "J"},
                       #  "ranked": [...], "method", "optimal", "gap",
                       #  "tie_break_proven", "proven_places", "confidence"}
    res.best.states    # e.g. ["10", "11", "01"]; [] when nothing beats standing still
    score(rewards, ["10", "11", "01"])  # {"x": J_x, "y": J_y, "theta": J_theta}
"""

from host.gaits.circuits import canonical, circuit_count, circuits
from host.gaits.optimize import METHODS, gait_indices, optimize, score
from host.gaits.result import Gait, OptimizeResult
from host.gaits.tasks import TASKS, Task, get_task, parse_weights

__all__ = ["METHODS", "TASKS", "Gait", "OptimizeResult", "Task", "canonical", "circuit_count",
           "circuits", "gait_indices", "get_task", "optimize", "parse_weights", "score"]

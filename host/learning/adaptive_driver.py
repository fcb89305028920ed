"""``manduca learn --adaptive``: the learner driven by the adaptive policy (issue #7).

The policy itself (which transition most reduces the uncertainty about the best
gaits, and when to stop) is ``host.adaptive`` (helper F). This module only wires it
to the robot, the run directory and resume:

- the run starts with one Euler round (the fixed schedule's round 1);
- after that, before every step, the policy is given every successful learning
  sample recorded since (on --resume: every sample in trials.jsonl, so a resumed
  run continues with the same knowledge), and, from the robot's current state, it
  names the next transition (always one that starts where the robot is: the hops it
  chains to reach a transition it wants are learning trials and reward samples,
  issue #7: "those moves count as trials");
- the run stops when the policy is confident (``--confidence``, or ``--epsilon``),
  or when the budget ``--max-trials`` (default 20 rounds' worth) is spent. Either
  way it reports, per task, the gait it chose and the confidence it reached (below
  the target when the budget ran out), and the transitions it used against the
  paper's 20 fixed rounds (issue #7: "It reports the confidence it reached and the
  trials it used"); rewards.json's ``meta.adaptive`` holds the same.
"""

from __future__ import annotations

from typing import Any

from host.errors import UsageError
from host.learning.estimates import AXES, TRIAL_KEYS, Estimates, counts_as_sample
from host.learning.records import jsonable, learned_slots
from host.learning.runner import FixedPlanner, Step
from host.learning.schedule import build_schedule


def _policy_module() -> Any:
    try:
        import host.adaptive as adaptive
    except ImportError:
        raise UsageError("--adaptive needs host.adaptive, which is not in this build",
                         "learn with fixed rounds (drop --adaptive)") from None
    return adaptive


class AdaptivePlanner:
    """Planner protocol of host.learning.runner, backed by host.adaptive.AdaptivePolicy."""

    def __init__(self, states: list[str], tasks: list[str], confidence: float,
                 epsilon: float | None, max_trials: int, start: str, seed: int = 0,
                 policy: Any = None, weights: dict[str, float] | None = None):
        self.states = states
        self.tasks = tasks
        self.start = start
        self.warmup = FixedPlanner(build_schedule(states, 1, start))
        self.total = max_trials
        self.weights = weights or {"x": 1.0, "y": 1.0, "theta": 1.0}
        self.policy = policy if policy is not None else make_policy(
            states, tasks, confidence, epsilon, seed)
        self.target = confidence
        self.epsilon = epsilon
        self._fed = 0  # trial records already given to the policy
        self.confidence: dict[str, float] | None = None  # set when the run stops
        self.best: dict[str, list[str]] = {}
        self.confident = False  # every task reached the target
        self.stopped_because = ""
        self.used = {"learn": 0, "move": 0}  # transitions of the run, when it stops

    @classmethod
    def from_meta(cls, meta: dict[str, Any]) -> AdaptivePlanner:
        a = meta.get("adaptive") or {}
        k = len(meta["states"])
        budget = a.get("max_trials") or 20 * k * (k - 1)
        return cls(list(meta["states"]), list(a.get("tasks") or []), float(a["confidence"]),
                   a.get("epsilon"), int(budget), meta["start_state"], int(a.get("seed", 0)),
                   weights=dict(meta.get("weights") or {}))

    def done(self, trials: list[dict[str, Any]]) -> int:
        return sum(1 for t in trials if counts_as_sample(t))

    def _feed(self, trials: list[dict[str, Any]]) -> None:
        """Give the policy every learning sample it has not seen, in recorded order."""
        for t in trials[self._fed:]:
            if counts_as_sample(t):
                self.policy.observe(t["from"], t["to"],
                                    *(self.weights.get(a, 1.0) * float(t[TRIAL_KEYS[a]])
                                      for a in AXES))
        self._fed = len(trials)

    def next(self, trials: list[dict[str, Any]], est: Estimates, current: str | None
             ) -> Step | None:
        self._feed(trials)
        if len(learned_slots(trials)) < len(self.warmup.schedule):
            return self.warmup.next(trials, est, current)
        # the policy first: a policy that is confident on the last trial of the budget
        # is reported as confident, not as out of budget
        if self.policy.done() or self.done(trials) >= self.total:
            self._stop(trials)
            return None
        # the policy plans from the robot's state; after a failure that state is unknown,
        # and a repositioning move to the schedule's start state comes first
        src, dst = self.policy.next_transition(current or self.start)
        return Step(src, dst)

    def _stop(self, trials: list[dict[str, Any]]) -> None:
        """Record why the run stopped, with what confidence and gaits, after how much."""
        self.confidence = {str(t): float(p) for t, p in self.policy.confidence().items()}
        best = getattr(self.policy, "best", None)
        self.best = {str(t): list(g) for t, g in best().items()} if callable(best) else {}
        self.confident = bool(self.confidence) and all(
            p >= self.target for p in self.confidence.values())
        self.used = {"learn": self.done(trials),
                     "move": sum(1 for t in trials if t.get("kind") == "move")}
        asked = f"{self.target:g}" + (f", epsilon {self.epsilon:g}"
                                      if self.epsilon is not None else "")
        if self.confident:
            self.stopped_because = f"the gaits are known with the confidence asked ({asked})"
        elif self.used["learn"] >= self.total:
            self.stopped_because = (f"the budget of {self.total} learning trials is spent "
                                    f"before the confidence asked ({asked}) was reached")
        else:  # the policy ended on its own (its own trial cap) without the confidence
            self.stopped_because = (f"the policy stopped after {self.used['learn']} learning "
                                    f"trials without the confidence asked ({asked})")

    def rewards_meta(self) -> dict[str, Any]:
        out = dict(self.policy.summary())
        if self.confidence is not None:
            out.update({"confident": self.confident, "stopped_because": self.stopped_because,
                        "learning_trials": self.used["learn"],
                        "repositioning_moves": self.used["move"]})
        return {"adaptive": jsonable(out)}

    def summary(self) -> str:
        """What the run used and what it knows, for the end of ``manduca learn``."""
        if self.confidence is None:
            return "adaptive learning has not stopped"
        k = len(self.states)
        fixed = 20 * k * (k - 1)
        lines = [f"adaptive learning stopped: {self.stopped_because}",
                 f"  used {self.used['learn']} learning trials and {self.used['move']} "
                 f"repositioning move{'' if self.used['move'] == 1 else 's'} "
                 f"(the paper's 20 fixed rounds: {fixed} learning trials)"]
        what = ("P(within epsilon of the best)" if self.epsilon is not None
                else "P(it is the best)")
        for t, p in self.confidence.items():
            g = self.best.get(t)
            gait = "standing still" if g == [] else (" → ".join([*g, g[0]]) if g else "?")
            below = "" if p >= self.target else f", below the {self.target:g} asked"
            lines.append(f"  {t}: {gait}; confidence {p:.3f} = {what}{below}")
        return "\n".join(lines)


# ---------------------------------------------------------------------- host.adaptive glue

def make_policy(states: list[str], tasks: list[str], confidence: float,
                epsilon: float | None, seed: int) -> Any:
    mod = _policy_module()
    return mod.AdaptivePolicy(states, tasks=tasks or ["translate+x"], confidence=confidence,
                              epsilon=epsilon, seed=seed)

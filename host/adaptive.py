"""Adaptive learning: spend trials only where they change which gait is best.

The policy behind ``manduca learn --adaptive``. The learner owns the robot; this
object only decides which transition to run next and when to stop::

    policy = AdaptivePolicy(states, tasks=("translate+x", "rotate+"), confidence=0.95,
                            max_trials=240)    # manduca learn's: 20·K·(K-1)
    while not policy.done():
        i, j = policy.next_transition(current_state)   # starts at the robot's state
        dx, dy, dtheta = run_and_measure(i, j)          # one trial (robot frame, weighted)
        policy.observe(i, j, dx, dy, dtheta)            # failed trials: do not observe
        current_state = j
    policy.best()        # {task: ["10", "11", "01"]}   ([] = stand still)
    policy.confidence()  # {task: P(that gait is the best)}
    policy.rewards()     # a Rewards object (means, std, n) for rewards.json

States and transitions may be given as state strings or indices; the answer uses
the same kind as ``current``. Every executed transition is a trial and must be
observed, including the moves the policy chains to reach a transition it wants.

How it decides:

1. One Euler round first: every transition once (an Eulerian circuit of the
   complete state digraph, starting at the robot's state).
2. Posterior: per transition and axis, Gaussian N(mean, sigma_L^2 / n) with a flat
   prior on the mean, sigma_L^2 the noise variance pooled over all transitions, itself
   unknown: scaled inverse chi-square, from ``noise_prior`` with ``noise_prior_dof``
   pseudo-degrees of freedom and the pooled sum of squares. Each posterior sample draws
   sigma_L^2 first, then the means given it (so each mean is Student-t).
3. Confidence: Monte-Carlo samples of all mean matrices give each candidate gait's
   (the paper's) cost per sample, standing still included at cost 0; the
   confidence of a task is the fraction of samples in which the posterior-mean
   best gait is the best (or, with ``epsilon``, within epsilon of the best).
4. Next trial: top-two Thompson sampling. The leader is the posterior-mean best; the
   challenger is the best gait of a random posterior sample in which the leader lost
   (with ``epsilon``: lost by more than epsilon). The transitions that one gait uses and
   the other does not decide between them; a trial on transition a shrinks the variance
   of the cost difference by sum_L w_L^2 s_L^2 (1/n_a - 1/(n_a + 1)), s_L^2 the pooled
   estimate of sigma_L^2. A transition both gaits use still counts on an axis whose
   |J_L| is near its kink (J_L within a few posterior sd of 0), where its noise moves the
   costs (``kink=1.0``, a weight; measured on the bench it cuts the mean trials by a
   third). The policy runs the transition with the largest shrinkage reachable from the
   current state, or a two-move chain (current -> i -> j) when that gains more per move.
5. Stop when every task's confidence reaches ``confidence`` (never before the Euler
   round is complete), or at ``max_trials``. The posterior is analysed every
   ``replan`` trials (4), so a stop can come up to 3 trials after it was earned. Give
   ``max_trials`` (None: no cap): where two gaits tie exactly (all means 0, say), no
   number of trials reaches the confidence, and the loop above would not end (measured:
   means 0, sigma 3, K = 4, confidence 0.27 after 5000 trials).

Measured (``make bench``, module ``bench_adaptive``: Table I I-shape, sigma = 3 per
axis, 3000-trial cap). The only close call is S_I1 (cost 15) against S_I2 = 00,10,11,01
(cost 14): their costs differ by the arcs 01->10 against 01->00->10, on x (the gap) and
on y (|J_y| is far from its kink, so y noise counts in full), plus |J_theta|, whose true
value is 0 for both (a kink: the shared arcs 10->11, 11->01 decide how much theta noise
counts). Each trial on a differing arc so carries about 21-27 units^2 of noise against a
gap of 1, and reaching it costs moves (01->10 and 01->00->10 both end at 10 and need a
way back to 01). Figures (mean trials +- standard error):

* ``--epsilon 0.4``, 1200 seeds: 96.4% +- 0.5 correct, mean 388 +- 13 trials (median
  208); 1199 runs claimed 0.95, 96.4% of them right. The issue's goal (>= 95% with <= 400
  trials, calibrated) is met, narrowly on the trials: seeds 400-1599 gave 95.9% / 398
  +- 13. Across 200 robots like Table I (each entry moved by N(0, 2^2)), 96.4% of the
  195 claims are right (right: within 0.4 of that robot's best).
* default stop (no epsilon), 400 seeds: 98.2% +- 0.7 correct, mean 659 +- 40 (median
  326); across the 200 robots 98.9% of 185 claims right.
* ``--epsilon 0.5``, 400 seeds: 95.5% +- 1.0, mean 320 +- 19; 0.45 (1200 seeds): 95.1%
  / 358. Larger zones stop sooner and are right less often.

The noise variance sampled with the means (step 2) is what reaches the goal. With the
plug-in pooled std in its place (the posterior until 2026-12), runs that stopped early
were overconfident: at ``--epsilon 0.3`` (400 seeds) 16 of the 138 runs that stopped
before 100 trials were wrong against 5 of the 262 after; with the true sigma = 3 in the
std's place, 4 of 133. The estimate is low by chance in the runs that stop early, and
the Gaussian posterior trusted it. With it: default 96.5% / 628 trials; ``--epsilon
0.3`` 95.2% / 419 (1200 seeds) and 0.4 94.0% / 390 (800 seeds), short of the goal.

The figures on Table I are below two lower bounds (``host.adaptive_bound``) for
learners that must also be right elsewhere: 859 trials for one right >= 95% on every
robot (Garivier and Kaufmann; x and y of the three decisive arcs only), and 516 for
one right >= 95% on Table I and on lambda, Table I with the decisive means moved by 0.24
at most so that S_I2 beats S_I1 by 1 (``walk_bound``: it counts the walk, moves to
reach a transition being trials, and the theta kink; numpy 2.4, scipy 1.17). The
learner is right on lambda only 72.5% of the time at ``--epsilon 0.4`` (76.0% with the
default stop), which the change of measure allows: its Table I figures lean on a bias
towards S_I1. The estimated |J_L| near 0 is too large (noise only adds to |J|), more so
for gaits of more transitions, so the estimated cost(S_I1) - cost(S_I2) is biased up;
on Table I that points at the right answer, on lambda at the wrong one. The claims are
calibrated on Table I and across robots like it (the rows above), not on every robot.

Cutting the long runs with a budget (``--max-trials``; a run read at B trials is the run
capped at B) buys no better point: at ``--epsilon 0.4``, B = 800 gives 92.9% right with
317 trials and B = 1500 95.8% with 372; runs still going at B are right less often there
than at their own end. Tried and left out, within the noise or worse: the most probable
gait as the leader (with the sampled variance, 93.8% / 371 at ``--epsilon 0.4``, 1200
seeds), kink weight 0.5 (95.8% / 386 against 95.9% / 398 on the same seeds) and 2,
replanning every 2 trials (94.4% / 359) or every trial, allocation by tracking the
circulation that minimises the delta-method variance of every challenger (941 trials on
40 seeds), a delta-method gain, a 100-trial burn-in, a geometric schedule of stop checks,
and per-transition noise variances (each transition's own sum of squares plus the pooled
variance with 4 or 16 pseudo-degrees of freedom; more trials on the bench's equal
noise, and on the emulator's i-shape no claim within 240 trials either way).
Spending trials on the differing arcs alone (and the returns 10->01) never reaches 0.95:
gaits through a shared arc sampled once (e.g. 00,10,11 through 10->11) stay plausible.
"""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx
import numpy as np

from host.errors import UsageError
from host.gaits.circuits import circuits
from host.gaits.tasks import Task, get_task
from host.rewards import Rewards

MAX_K = 8
CANDIDATES_MAX = 256
CHECK_SAMPLES = 4000


class AdaptivePolicy:
    """Chooses the next transition to learn and decides when the gaits are known."""

    def __init__(self, states: Sequence[str], tasks: Sequence[str | Task] = ("translate+x",),
                 confidence: float = 0.95, epsilon: float | None = None,
                 noise_prior: float = 5.0, noise_prior_dof: float = 1.0,
                 samples: int = 1000, seed: int = 0, max_trials: int | None = None,
                 mechanisms: int | None = None, behaviours: int = 2, replan: int = 4,
                 kink: float = 1.0):
        self.states = [str(s) for s in states]
        self.k = len(self.states)
        if not 2 <= self.k <= MAX_K:
            raise UsageError(f"--adaptive supports 2..{MAX_K} states, this robot has {self.k}",
                             "learn with fixed rounds (drop --adaptive)")
        if not 0.5 <= confidence < 1:
            raise UsageError(f"--confidence {confidence} must be in [0.5, 1)", "e.g. 0.95")
        if epsilon is not None and not epsilon >= 0:
            raise UsageError(f"--epsilon {epsilon} must be >= 0", "e.g. --epsilon 1")
        self.tasks = [t if isinstance(t, Task) else get_task(t) for t in tasks]
        if not self.tasks:
            raise UsageError("no task to learn for", "give at least one task")
        self.target = confidence
        self.epsilon = epsilon
        self.noise_prior = float(noise_prior)
        self.noise_dof = float(noise_prior_dof)
        self.samples = int(samples)
        self.max_trials = max_trials
        self.replan = max(1, int(replan))  # trials between two posterior analyses
        self.kink = float(kink)
        self.mechanisms = mechanisms or len(self.states[0])
        self.behaviours = behaviours
        self.rng = np.random.default_rng(seed)
        k = self.k
        self.arc_i, self.arc_j = np.nonzero(~np.eye(k, dtype=bool))
        self.arc_id = -np.ones((k, k), dtype=int)
        self.arc_id[self.arc_i, self.arc_j] = np.arange(len(self.arc_i))
        na = len(self.arc_i)
        self.n = np.zeros(na)
        self.mean = np.zeros((3, na))
        self.m2 = np.zeros((3, na))
        self.trials = 0
        cs = circuits(k)
        keep = [g for g, c in enumerate(cs.cycles) if len(c) > 1]
        inc = cs.incidence[keep].toarray().reshape(len(keep), k, k)
        self.gait_cycles = [cs.cycles[g] for g in keep]
        self.inc = inc[:, self.arc_i, self.arc_j]  # (G, A) gait x transition
        self._euler: list[tuple[int, int]] = []
        self._euler_started = False
        self._pairs: list | None = None
        self._conf: dict[str, float] | None = None

    # ------------------------------------------------------------------ input
    def _index(self, s: int | str) -> int:
        if isinstance(s, str):
            try:
                return self.states.index(s)
            except ValueError:
                raise UsageError(f"'{s}' is not one of the states {self.states}",
                                 "give a state string like '10'") from None
        if not 0 <= int(s) < self.k:
            raise UsageError(f"state index {s} is out of range", f"use 0..{self.k - 1}")
        return int(s)

    def observe(self, i: int | str, j: int | str, dx: float, dy: float, dtheta: float) -> None:
        """Record one successful trial of i -> j (reward units, robot frame)."""
        a = self.arc_id[self._index(i), self._index(j)]
        if a < 0:
            return  # a self-loop is standing still: nothing to learn
        d = np.array([dx, dy, dtheta], dtype=float)
        if not np.all(np.isfinite(d)):
            raise UsageError("a trial's motion is not a finite number", "check the pose source")
        self.n[a] += 1
        delta = d - self.mean[:, a]
        self.mean[:, a] += delta / self.n[a]
        self.m2[:, a] += delta * (d - self.mean[:, a])
        self.trials += 1
        if self.trials % self.replan == 0 or self.n.min() < 1:
            self._conf = None
            self._pairs = None

    # ------------------------------------------------------------------ posterior
    def noise_std(self) -> np.ndarray:
        """Pooled noise std per axis (x, y, theta)."""
        dof = float(np.maximum(self.n - 1, 0).sum())
        ss = self.m2.sum(axis=1)
        return np.sqrt((self.noise_dof * self.noise_prior ** 2 + ss) / (self.noise_dof + dof))

    def _posterior_sd(self) -> np.ndarray:
        return self.noise_std()[:, None] / np.sqrt(np.maximum(self.n, 1))[None, :]

    def _costs(self, task: Task, mu: np.ndarray, gaits: np.ndarray) -> np.ndarray:
        """Costs (S, len(gaits) + 1) of sampled means mu (S, 3, A); last column: stand still."""
        J = mu @ self.inc[gaits].T  # (S, 3, G)
        c = np.einsum("l,slg->sg", task.a_vec, J) - np.einsum("l,slg->sg", task.b_vec,
                                                               np.abs(J))
        return np.concatenate([c, np.zeros((len(mu), 1))], axis=1)

    def _candidates(self, task: Task) -> np.ndarray:
        """Gaits that can still be the best (all of them up to CANDIDATES_MAX)."""
        g = len(self.gait_cycles)
        if g <= CANDIDATES_MAX:
            return np.arange(g)
        mean_cost = self._costs(task, self.mean[None], np.arange(g))[0, :-1]
        sd = np.sqrt(self.inc @ (self._posterior_sd() ** 2).sum(axis=0))
        ucb = mean_cost + 4 * sd
        return np.argsort(-ucb)[:CANDIDATES_MAX]

    def _sample(self, s: int) -> np.ndarray:
        """s samples (s, 3, A) of the mean matrices from the joint posterior: per sample
        and axis a pooled noise variance (scaled inverse chi-square, nu = noise_prior_dof
        + the pooled dof), then the means given it. Not the plug-in std: with few trials
        it is often low, and claims made early then came true less often (measured in
        the module docstring)."""
        nu = self.noise_dof + float(np.maximum(self.n - 1, 0).sum())
        var = nu * self.noise_std()[None, :] ** 2 / self.rng.chisquare(nu, size=(s, 3))
        sd = np.sqrt(var[:, :, None] / np.maximum(self.n, 1)[None, None, :])
        return self.mean[None] + sd * self.rng.standard_normal((s, 3, len(self.n)))

    def _leader(self, task: Task, cand: np.ndarray) -> int:
        c = self._costs(task, self.mean[None], cand)[0]
        return int(np.argmax(c))  # index into cand, len(cand) = stand still

    def _confidence_of(self, task: Task, s: int) -> tuple[float, int, np.ndarray]:
        cand = self._candidates(task)
        lead = self._leader(task, cand)
        c = self._costs(task, self._sample(s), cand)
        if self.epsilon is not None:
            win = c[:, lead] >= c.max(axis=1) - self.epsilon
        else:
            win = np.argmax(c, axis=1) == lead
        return float(win.mean()), lead, c

    def confidence(self) -> dict[str, float]:
        """P(the chosen gait is the best) per task (0 before the Euler round ends)."""
        if self._conf is None:
            if self.n.min() < 1:
                self._conf = {t.name: 0.0 for t in self.tasks}
            else:  # a quick estimate, confirmed with more samples near the target
                conf = {}
                for t in self.tasks:
                    p = self._confidence_of(t, self.samples)[0]
                    if p >= self.target - 0.03:
                        p = self._confidence_of(t, CHECK_SAMPLES)[0]
                    conf[t.name] = p
                self._conf = conf
        return dict(self._conf)

    def done(self) -> bool:
        if self.max_trials is not None and self.trials >= self.max_trials:
            return True
        if self.n.min() < 1:
            return False
        return all(v >= self.target for v in self.confidence().values())

    def best(self) -> dict[str, list[str]]:
        """The posterior-mean best gait per task as state strings ([] = stand still)."""
        out = {}
        for t in self.tasks:
            cand = self._candidates(t)
            lead = self._leader(t, cand)
            out[t.name] = [] if lead == len(cand) else \
                [self.states[i] for i in self.gait_cycles[int(cand[lead])]]
        return out

    # ------------------------------------------------------------------ choosing
    def next_transition(self, current: int | str) -> tuple:
        """The next transition to run, starting at the robot's current state."""
        s = self._index(current)
        a = self._next_arc(s)
        i, j = int(self.arc_i[a]), int(self.arc_j[a])
        return (self.states[i], self.states[j]) if isinstance(current, str) else (i, j)

    def _next_arc(self, s: int) -> int:
        if self.n.min() < 1:
            return self._euler_step(s)
        if self._pairs is None:
            self._pairs = [self._pair(t) for t in self.tasks]
        gain = np.zeros(len(self.n))
        shrink = 1 / self.n - 1 / (self.n + 1)
        for w in self._pairs:
            if w is not None:
                gain += w * shrink
        return self._plan(s, gain)

    def _euler_step(self, s: int) -> int:
        """Follow one Eulerian circuit from the first state; off it, take an unseen arc."""
        if not self._euler_started:
            g = nx.complete_graph(self.k, create_using=nx.DiGraph)
            self._euler = list(nx.eulerian_circuit(g, source=s))
            self._euler_started = True
        while self._euler and self.n[self.arc_id[self._euler[0]]] >= 1:
            self._euler.pop(0)
        if self._euler and self._euler[0][0] == s:
            u, v = self._euler.pop(0)
            return int(self.arc_id[u, v])
        return self._plan(s, np.where(self.n < 1, 1.0, 0.0))

    def _pair(self, task: Task) -> np.ndarray | None:
        """Per-transition weight of a trial for the leader-vs-challenger decision
        (None once the task is confident). Transitions that one gait uses and the
        other does not count fully; a gait's own transitions also count on an axis
        whose |J_L| sits near its kink (J_L near 0), where noise moves the cost."""
        p, lead, c = self._confidence_of(task, self.samples)
        if p >= self.target:
            return None
        cand = self._candidates(task)
        if self.epsilon is not None:  # samples in which the leader is not within epsilon
            lost = np.flatnonzero(c[:, lead] < c.max(axis=1) - self.epsilon)
        else:
            lost = np.flatnonzero(np.argmax(c, axis=1) != lead)
        row = c[self.rng.choice(lost)] if len(lost) else c[self.rng.integers(len(c))]
        row = row.copy()
        row[lead] = -np.inf
        chal = int(np.argmax(row))
        var = self.noise_std() ** 2
        sd = self._posterior_sd()
        w = np.abs(self._arcs(cand, lead) - self._arcs(cand, chal)) * float(
            (task.sensitivity() ** 2 * var).sum())
        for g in (lead, chal) if self.kink else ():
            arcs = self._arcs(cand, g)
            J = self.mean @ arcs
            sdJ = np.sqrt((sd ** 2) @ arcs) + 1e-12
            kink = np.exp(-0.5 * (J / sdJ) ** 2) * task.b_vec ** 2 * var
            w += arcs * self.kink * float(kink.sum())
        return w

    def _arcs(self, cand: np.ndarray, g: int) -> np.ndarray:
        return np.zeros(len(self.n)) if g == len(cand) else self.inc[cand[g]]

    def _plan(self, s: int, gain: np.ndarray) -> int:
        """Best first move: a useful transition from s, or s -> i on the way to i -> j."""
        k = self.k
        G = np.zeros((k, k))
        G[self.arc_i, self.arc_j] = gain
        one = G[s].copy()
        one[s] = -np.inf
        two = (G[s][:, None] + G) / 2  # s -> i (row i), then i -> j
        two[s, :] = -np.inf
        np.fill_diagonal(two, -np.inf)
        best_one = float(one.max())
        i2, j2 = np.unravel_index(int(np.argmax(two)), two.shape)
        if two[i2, j2] > best_one:
            return int(self.arc_id[s, i2])
        return int(self.arc_id[s, int(np.argmax(one))])

    # ------------------------------------------------------------------ output
    def rewards(self) -> Rewards:
        """The learned means, std and n as a Rewards object (diagonal zero)."""
        k = self.k
        T, std = {}, {}
        n = np.zeros((k, k), dtype=int)
        n[self.arc_i, self.arc_j] = self.n.astype(int)
        for L, name in enumerate(("Tx", "Ty", "Ttheta")):
            m = np.zeros((k, k))
            m[self.arc_i, self.arc_j] = self.mean[L]
            sd = np.zeros((k, k))
            with np.errstate(invalid="ignore", divide="ignore"):
                v = np.where(self.n > 1, self.m2[L] / np.maximum(self.n - 1, 1), 0.0)
            sd[self.arc_i, self.arc_j] = np.sqrt(v)
            T[name], std[name] = m, sd
        return Rewards(self.mechanisms, self.behaviours, list(self.states), T, std, n,
                       meta={"adaptive": self.summary()})

    def summary(self) -> dict:
        return {"trials": self.trials, "confidence": self.confidence(), "best": self.best(),
                "target": self.target, "epsilon": self.epsilon}

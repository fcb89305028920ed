"""`manduca learn --adaptive` on the emulator against the paper's 20 fixed rounds (issue #7:
"On the emulator, `--adaptive` reaches the same gaits as 20 fixed rounds with fewer
transitions. Report both."), end to end from the CLI, seed 1, table.

The check is about gaits that 20 fixed rounds actually decide: each test first checks,
from the fixed run's own rewards.json (mean, std, n per transition), the posterior
probability that the fixed run's best gait is the best (every circuit and standing still
scored on 4000 draws of the mean matrices, N(mean, std^2 / n)); a decided gait has it
>= 0.98 (DECIDED), an undecided one (a near-tie) below 0.9. These are seed 1's floor: on seed 3,
20 fixed rounds do not decide i-shape translate+x (01,10,11 7.50 / 7.39, P 0.87), and on
seeds 2 and 3 they pick standing still for midline-s rotate- (P 0.75, 0.66), still a
near-tie; the premise checks say so if the setup changes.

Since issue #32 the plant scatters like a real robot (median Tx std 30-80 % of the median
|mean|), and 20 fixed rounds no longer decide i-shape translate+x outright (S_I1 against
S_I2, P(best) 0.84); they decide it to within the run's epsilon of 2 (checked), so that case
asserts a gait within epsilon of the fixed run's best. Measured then (seed 1, 2026-12-24):
i-shape translate+x --epsilon 2: 109 transitions against 241; df-nonsymmetric standing
still: 17; midline-s rotate± at the default stop: the budget, rotate- at 0.14.

Before issue #32 (the deterministic floor field only), what 20 fixed rounds decided on this
emulator (measured 22:20-22:40 UTC, seed 1, table; best, runner-up, P(best)):

- i-shape: translate+x 01,10,11 7.46 / 6.93, 1.000; translate-x 01,11,10 7.42 / 7.33,
  0.988; rotate+ hop 00,11 +0.025 / still, 0.36; rotate- still / -0.044, 1.000
- midline-s: translate+x 01,10,11 7.13 / 6.86, 0.987; translate-x 01,11,10 6.82 / 6.71,
  1.000; rotate+ still / -0.022, 1.000; rotate- 00,01 +0.003 / still, 0.12
- simple-s: translate+x 01,10,11 6.59 / 6.28, 0.986; translate-x 01,11,10 6.48 / 6.25,
  1.000; rotate+ still / -0.149, 1.000; rotate- 00,01 +0.003 / still, 0.41
- df-symmetric: translate+x 00,01,11,10 5.21 / 4.58, 0.93; translate-x 00,10,11,01
  5.80 / 5.12, 0.95; rotate+ still, 1.000; rotate- 01,10 +0.028 / +0.018, 0.36
- df-nonsymmetric: translate+x three circuits at 31.89 / 31.889 / 31.885, 0.74;
  translate-x, rotate+, rotate- still / -11.3, 1.000

No preset turns decisively: every rotation gait is within a few hundredths of standing
still (the plant turns tenths of a degree per hop cycle and the hop's residual |J_x| eats
most of it, hil_sim/README.md "Physics"), so the only rotation answers 20 fixed rounds
decide are "no gait beats standing still".

Why the default stop (P(best) >= 0.95, no epsilon) spends the budget on a decided
translation gait: the reward of a transition through 00 or 11 (the same material at both
ends) depends on where the robot is and on the transition before it (floor friction
varies by 3 %, and it decides which end slides; README "Physics"). The Euler rounds keep
the robot near one spot (+0.2 mm per round on i-shape) with one fixed predecessor per
transition, so their std is small (0.01-0.3 mm); the adaptive order inches the robot
over the floor and mixes predecessors: on i-shape 00->11 then comes out at -7.9 or +7.6
mm, 00->10 at -0.2 or +4.2 mm, and the policy's pooled noise std is ~2 mm instead of 0.4.
(The per-transition model itself is only approximate here: run as gaits, 20 cycles each
with `manduca gait`, i-shape does 7.91 mm per cycle with 01,10,11, 7.25 with 00,10,11,01
and 1.37 with 00,01,10,11, where the fixed run's rewards predict 7.60, 6.74 and 6.97; the
decided gait is still the one that moves furthest.)
Measured on i-shape, --tasks translate+x (learning trials): --confidence 0.95 spent the
240 in 2 of 2 runs (reached 0.64, 0.79; 0.9 and 0.8 spent it too); --epsilon 0.5 in 3 of 4
(one stop at 200); --epsilon 1 stopped at 68-236 in 17 of 18 runs (one spent the budget
at 0.91); --epsilon 1.5 at 84-148 in 8 of 8; --epsilon 2 at 48-76 in 6 of 6. The chosen
gait was 01,10,11 in every run. Re-measured with the policy of 73bb871 (the epsilon
challenger): --epsilon 2 at 52-136 in 11 of 11, --confidence 0.95 spent the budget in 2 of 2;
midline-s rotate± --epsilon 1 at 48-52 from a fresh emulator (104 after the test's two runs).

What is asserted, and why it is honest:

- i-shape, translate+x, --epsilon 2 (the chosen gait within 2 mm per cycle of the best,
  the inching gait does 7.5): the fixed run decides 01,10,11 (checked), the adaptive run
  claims its confidence (>= 0.95 of being within epsilon), names the same gait, and uses
  fewer transitions. Epsilon 2 is wider than the fixed run's 0.53 margin, so the claim
  alone does not imply the same gait: that the gait agrees is checked, not assumed.
- df-nonsymmetric, translate-x, rotate+ and rotate- at the default --confidence 0.95:
  every circuit of this unidirectional robot moves +x by >= 11 mm per cycle, 20 fixed
  rounds decide "standing still" for all three, and the adaptive learner stops confident
  (measured: 16 learning trials, confidence 1.000/0.995/0.996) with the same answer.
- midline-s, rotate+ and rotate- (the near-tie of the demo): the fixed run's own P(best)
  for rotate- is checked to be a near-tie; at --confidence 0.95 the adaptive learner must
  not claim it (measured: budget spent, rotate+ 0.80-0.89, rotate- 0.54-0.79, both
  "standing still", said "below the 0.95 asked"). Then rotate+, rotate- and
  translate+x at --epsilon 2: it stops early (measured 37 and 49 transitions, two runs)
  and the gaits it names are checked to be within epsilon of the fixed run's best on
  the fixed run's own estimates. Every midline-s rotation gait is within 0.1 of standing
  still (--epsilon 0.1 spends the budget, measured 0.974 / 0.917), so for them that check
  passes on any answer (it did at --epsilon 1 alone, before); on translate+x gaits worse
  than the best by more than 2 exist (the test checks that they do), so a wrong claim
  there fails it (measured: naming 00,11 instead fails it, -0.31 against 7.14 - 2).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.e2e.conftest import manduca

pytestmark = pytest.mark.e2e
TARGET = 0.95  # the CLI's default --confidence
# P(best) from which 20 fixed rounds count as deciding a gait. Over a pty the run's timing
# moves the plant's draws, so P moves from run to run: 0.989 for i-shape translate+x within
# epsilon 2 once with a CPU hog on both cores (make test-stress), 1.000 otherwise
DECIDED = 0.98


def _learn(url: str, tmp: Path, name: str, *extra: str) -> tuple[Path, str]:
    p = manduca("learn", "--port", url, "--pose", "sim", "--name", name, "--runs-dir", str(tmp),
                "--quiet", *extra)
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    return tmp / name, err


def _rewards(run: Path):
    from host.rewards import load

    return load(run / "rewards.json")


def _gaits(run: Path, tasks: list[str]) -> dict[str, list[str]]:
    from host.gaits import optimize

    r = _rewards(run)
    return {t: list(optimize(r, task=t).best.states or []) for t in tasks}


def _transitions(run: Path) -> int:
    recs = [json.loads(ln) for ln in (run / "trials.jsonl").read_text().splitlines()]
    return sum(1 for r in recs if r["kind"] in ("learn", "move"))


def _adaptive(run: Path) -> dict:
    return json.loads((run / "rewards.json").read_text())["meta"]["adaptive"]


def _cost(rewards, task: str, states: list[str]) -> float:
    """The paper's cost of a gait on these rewards (standing still: 0)."""
    from host.gaits import score
    from host.gaits.tasks import get_task

    if not states:
        return 0.0
    j = score(rewards, states)
    return float(get_task(task).cost(np.array([j["x"], j["y"], j["theta"]])))


def _all_gaits(rewards) -> list[list[str]]:
    """Every circuit of the transition graph, and standing still ([])."""
    from host.gaits.circuits import circuits

    cycles = [c for c in circuits(rewards.K).cycles if len(c) > 1]
    return [[rewards.states[i] for i in c] for c in cycles] + [[]]


def _p_best(rewards, task: str, best: list[str], draws: int = 4000, eps: float = 0.0) -> float:
    """P(`best` is the best gait, or within `eps` of it) under N(mean, std^2/n) per
    transition and axis."""
    from host.gaits.circuits import circuits
    from host.gaits.tasks import get_task

    k = rewards.K
    cycles = [c for c in circuits(k).cycles if len(c) > 1]
    mean = np.stack([rewards.T[a] for a in ("Tx", "Ty", "Ttheta")])
    sd = np.stack([rewards.std[a] for a in ("Tx", "Ty", "Ttheta")]) / np.sqrt(
        np.maximum(rewards.n, 1))
    mu = mean + sd * np.random.default_rng(0).standard_normal((draws, 3, k, k))
    J = np.stack([sum(mu[:, :, i, j] for i, j in zip(c, c[1:] + c[:1], strict=True))
                  for c in cycles], axis=1)  # (draws, gaits, 3)
    t = get_task(task)
    cost = np.concatenate([J @ t.a_vec - np.abs(J) @ t.b_vec, np.zeros((draws, 1))], axis=1)
    names = [[rewards.states[i] for i in c] for c in cycles]
    idx = len(cycles)  # standing still
    for g, nm in enumerate(names):
        if len(nm) == len(best) and any(nm[s:] + nm[:s] == best for s in range(len(nm))):
            idx = g
    return float((cost[:, idx] >= cost.max(axis=1) - eps).mean())


def _report(label: str, n_fixed: int, n_adaptive: int, meta: dict) -> str:
    conf = ", ".join(f"{t} {p:.3f}" for t, p in meta["confidence"].items())
    line = (f"{label}: fixed 20 rounds {n_fixed} transitions; adaptive {n_adaptive} "
            f"({meta['stopped_because']}; confidence {conf})")
    print(line)
    return line


@pytest.mark.parametrize("fast_emulator, tasks, extra", [
    ({"preset": "i-shape"}, ["translate+x"], ["--epsilon", "2"]),
    ({"preset": "df-nonsymmetric"}, ["translate-x", "rotate+", "rotate-"], []),
], ids=["i-shape-translate", "df-nonsymmetric-standing-still"], indirect=["fast_emulator"])
def test_adaptive_reaches_the_decided_gaits_with_fewer_transitions(fast_emulator, tmp_path,
                                                                   tasks, extra):
    url = fast_emulator.serial_url
    fixed, _ = _learn(url, tmp_path, "fixed", "--rounds", "20")
    gf = _gaits(fixed, tasks)
    rf = _rewards(fixed)
    eps = float(extra[extra.index("--epsilon") + 1]) if "--epsilon" in extra else 0.0
    for t in tasks:  # the premise: 20 fixed rounds decide these gaits (to within epsilon)
        p = _p_best(rf, t, gf[t], eps=eps)
        assert p >= DECIDED, (f"20 fixed rounds no longer decide {t} ({gf[t]}, P(best within "
                           f"{eps}) {p:.3f}): re-measure the setup of this test")
    adaptive, err = _learn(url, tmp_path, "adaptive", "--adaptive", "--tasks", ",".join(tasks),
                           *extra)
    meta = _adaptive(adaptive)
    n_fixed, n_adaptive = _transitions(fixed), _transitions(adaptive)
    line = _report(f"{','.join(tasks)} {' '.join(extra)}", n_fixed, n_adaptive, meta)
    # it claims its confidence, and says so with the trials it used
    assert meta["confident"], line
    assert all(meta["confidence"][t] >= TARGET for t in tasks), line
    assert "known with the confidence asked" in err
    assert f"used {meta['learning_trials']} learning trials" in err
    for t in tasks:
        assert f"{t}: " in err and "below the" not in err
    # the gaits 20 fixed rounds decide (with epsilon: a gait within epsilon of the fixed
    # run's best by its rewards; at a real robot's spread the inching gaits S_I1 and S_I2
    # are closer than that, so either may be named), with fewer transitions
    ga = _gaits(adaptive, tasks)
    for t in tasks:
        if eps:
            assert _cost(rf, t, ga[t]) >= _cost(rf, t, gf[t]) - eps, (t, ga[t], gf[t], line)
        else:
            assert ga[t] == gf[t], (t, ga[t], gf[t], line)
    assert n_adaptive < n_fixed, line


@pytest.mark.parametrize("fast_emulator", [{"preset": "midline-s"}], indirect=True)
def test_adaptive_does_not_claim_a_near_tie(fast_emulator, tmp_path):
    tasks = ["rotate+", "rotate-"]
    url = fast_emulator.serial_url
    fixed, _ = _learn(url, tmp_path, "fixed", "--rounds", "20")
    rf, gf = _rewards(fixed), _gaits(fixed, tasks)
    p = _p_best(rf, "rotate-", gf["rotate-"])
    assert p < 0.9, (f"rotate- on midline-s is no longer a near-tie ({gf['rotate-']}, "
                     f"P(best) {p:.3f}): re-measure the setup of this test")
    n_fixed = _transitions(fixed)

    # the default stop: the near-tie is not claimed
    sure, err = _learn(url, tmp_path, "sure", "--adaptive", "--tasks", ",".join(tasks))
    meta = _adaptive(sure)
    line = _report("midline-s rotate± --confidence 0.95", n_fixed, _transitions(sure), meta)
    assert not meta["confident"], line
    assert meta["confidence"]["rotate-"] < TARGET, line
    assert "known with the confidence asked" not in meta["stopped_because"], line
    assert "below the 0.95 asked" in err and "rotate-: " in err

    # with --epsilon the claim is weaker, and it is checked against the fixed run. Every
    # rotation gait is within 0.1 of standing still, so for them any answer passes; the
    # check bites on translate+x, where some gaits are worse than best - epsilon (checked)
    eps = 2.0
    near_tasks = [*tasks, "translate+x"]
    gf = _gaits(fixed, near_tasks)
    best_x = _cost(rf, "translate+x", gf["translate+x"])
    worse = [g for g in _all_gaits(rf) if _cost(rf, "translate+x", g) < best_x - eps]
    assert worse, f"every translate+x gait is within {eps} of the best: the check cannot fail"
    near, err = _learn(url, tmp_path, "near", "--adaptive", "--tasks", ",".join(near_tasks),
                       "--epsilon", f"{eps:g}")
    meta = _adaptive(near)
    n_near = _transitions(near)
    line = _report(f"midline-s rotate±,translate+x --epsilon {eps:g}", n_fixed, n_near, meta)
    assert meta["confident"], line
    ga = _gaits(near, near_tasks)
    for t in near_tasks:
        got, best = _cost(rf, t, ga[t]), _cost(rf, t, gf[t])
        assert got >= best - eps, (t, ga[t], got, gf[t], best)
    assert n_near < n_fixed, line

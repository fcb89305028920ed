"""Wiring of --adaptive to a policy: a scripted stand-in, then host.adaptive's own."""

import json

import pytest

from host.learning.adaptive_driver import AdaptivePlanner
from host.learning.rundir import RunDir
from host.learning.session import make_learner, new_meta
from tests.learning.fakes import FakeDevice, FakePose

STATES = ["00", "01", "10", "11"]


class Scripted:
    """Wants 10->11 and 11->01 until each has `need` samples; hops there from anywhere."""

    def __init__(self, need=4):
        self.need = need
        self.seen = {}
        self.observed = []

    def observe(self, i, j, dx, dy, dtheta):
        self.observed.append((i, j, dx))
        self.seen[(i, j)] = self.seen.get((i, j), 0) + 1

    def _wanted(self):
        return [t for t in (("10", "11"), ("11", "01")) if self.seen.get(t, 0) < self.need]

    def done(self):
        return not self._wanted()

    def next_transition(self, current):
        src, dst = self._wanted()[0]
        return (src, dst) if current == src else (current, src)

    def confidence(self):
        return {"translate+x": 0.97 if self.done() else 0.5}

    def best(self):
        return {"translate+x": ["01", "10", "11"]}

    def summary(self):
        return {"confidence": self.confidence()}


def _run(tmp_path, dev, policy, budget=200):
    run = RunDir.create("a", tmp_path)
    pose = FakePose(dev)
    meta = new_meta(dev, "a", rounds=20, weights={"x": 2, "y": 1, "theta": 1}, settle_s=0.1,
                    pose=pose, mode="adaptive", extra={"adaptive": {"confidence": 0.95}})
    run.write_meta(meta)
    planner = AdaptivePlanner(STATES, ["translate+x"], 0.95, None, budget, "00", policy=policy,
                              weights=meta["weights"])
    return run, meta, pose, planner


def test_warm_up_round_then_policy_then_stop(tmp_path):
    dev = FakeDevice()
    policy = Scripted()
    run, meta, pose, planner = _run(tmp_path, dev, policy)
    learner = make_learner(dev, pose, run, meta, planner=planner)
    learner.learn()
    learn = [t for t in run.read_trials() if t["kind"] == "learn"]
    assert [t["slot"] for t in learn[:12]] == list(range(12))  # one Euler round first
    after = [(t["from"], t["to"]) for t in learn[12:]]
    # the robot ends round 1 at 00; 10->11 needs 3 more: it hops 00->10 first, a trial
    assert after[0] == ("00", "10") and learn[12]["slot"] is None
    assert learner.est.n("10", "11") == 4 and learner.est.n("11", "01") == 4
    assert learner.est.n("00", "10") == 2  # the chained hop counted as a sample
    assert len(policy.observed) == len(learn)  # every sample reached the policy once
    assert policy.observed[2][2] == pytest.approx(2 * learn[2]["dx_mm"])  # weighted
    assert "confidence asked" in planner.summary() and "0.970" in planner.summary()
    assert '"adaptive"' in run.rewards_path.read_text()


def test_budget_stops_an_unsure_policy(tmp_path):
    dev = FakeDevice()
    run, meta, pose, planner = _run(tmp_path, dev, Scripted(need=1000), budget=20)
    make_learner(dev, pose, run, meta, planner=planner).learn()
    assert planner.done(run.read_trials()) == 20 and "budget" in planner.summary()
    # it says that it is not sure, how sure it is, and what it used
    text = planner.summary()
    assert "before the confidence asked (0.95) was reached" in text
    assert "translate+x: 01 → 10 → 11 → 01; confidence 0.500" in text
    assert "below the 0.95 asked" in text
    assert "used 20 learning trials and 1 repositioning move " in text  # the move to 00
    assert "20 fixed rounds: 240 learning trials" in text
    a = json.loads(run.rewards_path.read_text())["meta"]["adaptive"]
    assert a["confident"] is False and a["learning_trials"] == 20
    assert "budget" in a["stopped_because"]


def test_confident_on_the_last_trial_of_the_budget_is_reported_as_confident(tmp_path):
    """Scripted(need=4) is done after 12 warm-up + 8 more samples (see the first test):
    a budget of exactly that is spent by the same trial that makes it confident."""
    dev = FakeDevice()
    policy = Scripted()
    run, meta, pose, planner = _run(tmp_path, dev, policy, budget=200)
    make_learner(dev, pose, run, meta, planner=planner).learn()
    needed = planner.done(run.read_trials())
    dev2, policy2 = FakeDevice(), Scripted()
    run2, meta2, pose2, planner2 = _run(tmp_path / "2", dev2, policy2, budget=needed)
    make_learner(dev2, pose2, run2, meta2, planner=planner2).learn()
    assert planner2.done(run2.read_trials()) == needed
    assert planner2.confident and "confidence asked (0.95)" in planner2.summary()
    assert "below" not in planner2.summary()


def test_summary_with_epsilon_says_what_the_confidence_is(tmp_path):
    dev = FakeDevice()
    run = RunDir.create("e", tmp_path)
    pose = FakePose(dev)
    meta = new_meta(dev, "e", rounds=20, weights={"x": 1, "y": 1, "theta": 1}, settle_s=0.1,
                    pose=pose, mode="adaptive", extra={"adaptive": {"confidence": 0.9}})
    planner = AdaptivePlanner(STATES, ["translate+x"], 0.9, 0.5, 200, "00", policy=Scripted())
    make_learner(dev, pose, run, meta, planner=planner).learn()
    text = planner.summary()
    assert "confidence asked (0.9, epsilon 0.5)" in text
    assert "P(within epsilon of the best)" in text


def test_resume_gives_the_policy_every_recorded_sample(tmp_path):
    dev = FakeDevice()
    run, meta, pose, planner = _run(tmp_path, dev, Scripted())
    real = dev.set_state

    def dies(dst, timeout_s=None):
        if dev.calls == 16:
            raise KeyboardInterrupt
        return real(dst)

    dev.set_state = dies
    with pytest.raises(KeyboardInterrupt):
        make_learner(dev, pose, run, meta, planner=planner).learn()
    dev.set_state = real
    fresh = Scripted()
    again = AdaptivePlanner(STATES, ["translate+x"], 0.95, None, 200, "00", policy=fresh)
    learner = make_learner(dev, pose, run, run.read_meta(), planner=again)
    learner.learn()
    assert learner.est.n("10", "11") == 4 and learner.est.n("11", "01") == 4
    assert len(fresh.observed) == planner.done(run.read_trials())


def test_with_the_real_policy_on_the_paper_table(tmp_path):
    dev = FakeDevice(noise=0.3, seed=5)  # S_I1 beats S_I2 by 1 mm per cycle
    run = RunDir.create("real", tmp_path)
    pose = FakePose(dev)
    meta = new_meta(dev, "real", rounds=20, weights={"x": 1, "y": 1, "theta": 1},
                    settle_s=0.1, pose=pose, mode="adaptive",
                    extra={"adaptive": {"confidence": 0.95, "epsilon": None,
                                        "tasks": ["translate+x", "rotate+"]}})
    run.write_meta(meta)
    planner = AdaptivePlanner.from_meta(meta)
    make_learner(dev, pose, run, meta, planner=planner).learn()
    n = planner.done(run.read_trials())
    assert 12 <= n < 240 and "confidence asked" in planner.summary()
    from host.gaits import optimize
    from host.rewards import load

    r = load(run.rewards_path)
    assert sorted(optimize(r, task="translate+x").best.states) == ["01", "10", "11"]  # S_I1
    assert sorted(optimize(r, task="rotate+").best.states) == ["00", "11"]  # the hop S_H

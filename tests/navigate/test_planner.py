"""The planner without a device: optimal on its lattice (against an exhaustive search of the
same lattice), never through an obstacle, unreachable goals reported with their reason."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.errors import UsageError
from host.navigate import Arena, Settings, Unreachable, build_library, plan
from host.navigate.arena import arena_from_dict
from host.navigate.planner import GOAL, Lattice, search_area
from host.navigate.poses import compose, error
from host.synthetic import paper_rewards, random_rewards

SMALL = Settings(tolerance=(25.0, 30.0), lattice=(40.0, 45.0), cycles=(1, 2, 3),
                 max_nodes=1_000_000, clearance=2.0)
BOUNDS = (-120.0, -120.0, 200.0, 200.0)


def brute_force(lat: Lattice, start: np.ndarray, s0: int) -> float:
    """The cheapest cost to the goal by relaxing every move of every reachable node until
    nothing changes (no heuristic, no ordering: Bellman-Ford over the whole lattice)."""
    if lat.reaches(start)[0]:
        return 0.0
    best = {None: 0.0}
    todo = [None]
    goal = math.inf
    while todo:
        nxt = []
        for key in todo:
            pose, s = (start, s0) if key is None else lat.pose(key)
            _, costs, keys, _ = lat.expand(pose, s)
            for c, k in zip((best[key] + costs).tolist(), keys.tolist(), strict=True):
                if k == GOAL:
                    goal = min(goal, c)
                elif c < best.get(k, math.inf) - 1e-12:
                    best[k] = c
                    nxt.append(k)
        todo = list(dict.fromkeys(nxt))
    return goal


def _lattice(lib, arena, start, goal, s: Settings) -> Lattice:
    return Lattice(lib, arena, np.asarray(goal, float), s,
                   search_area(arena, np.asarray(start, float), np.asarray(goal, float)))


def _circles(draw_circles: list[tuple[float, float, float]]) -> Arena:
    return arena_from_dict({"obstacles": [{"circle": {"x": x, "y": y, "r": r}}
                                          for x, y, r in draw_circles],
                            "bounds": list(BOUNDS)})


circles = st.lists(st.tuples(st.floats(-80, 160), st.floats(-80, 160), st.floats(5, 30)),
                   max_size=3)
goals = st.tuples(st.floats(-80, 160), st.floats(-80, 160), st.floats(-180, 180))


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), obstacles=circles, goal=goals,
       aim=st.sampled_from([0.0, 0.0, 3.0]))
def test_cost_equals_an_exhaustive_search_of_the_lattice(seed, obstacles, goal, aim):
    """With ``aim`` the cost minimised includes the moves into the goal's aim charge."""
    lib = build_library(random_rewards(seed=seed, with_durations=seed % 2 == 0), top=1)
    arena = _circles(obstacles)
    start = np.zeros(3)
    s = replace(SMALL, aim=aim)
    if not arena.clear(start, 0.0)[0] or not arena.clear(np.asarray(goal), 0.0)[0]:
        with pytest.raises(UsageError):
            plan(lib, arena, start, 0, goal, s)
        return
    exhaustive = brute_force(_lattice(lib, arena, start, goal, s), start, 0)
    try:
        p = plan(lib, arena, start, 0, goal, s)
    except Unreachable as e:
        if e.lattice_cost is not None:  # the lattice's plan does not hold composed exactly
            assert e.lattice_cost == pytest.approx(exhaustive, rel=1e-9, abs=1e-9)
            return
        assert exhaustive == math.inf, f"A* said {e.reason}, the lattice has {exhaustive}"
        return
    assert p.lattice_cost == pytest.approx(exhaustive, rel=1e-9, abs=1e-9)
    assert_exact(p, arena, s)


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), obstacles=circles, goal=goals,
       weight=st.sampled_from([1.25, 1.5, 2.0, 4.0]))
def test_a_weighted_search_costs_at_most_weight_times_the_optimum(seed, obstacles, goal,
                                                                   weight):
    lib = build_library(random_rewards(seed=seed, with_durations=seed % 2 == 1), top=1)
    arena = _circles(obstacles)
    start = np.zeros(3)
    if not arena.clear(start, 0.0)[0] or not arena.clear(np.asarray(goal), 0.0)[0]:
        return
    s = replace(SMALL, weight=weight)
    exhaustive = brute_force(_lattice(lib, arena, start, goal, s), start, 0)
    try:
        p = plan(lib, arena, start, 0, goal, s)
    except Unreachable as e:
        if e.lattice_cost is None:
            assert exhaustive == math.inf, f"A* said {e.reason}, the lattice has {exhaustive}"
        else:
            assert exhaustive - 1e-9 <= e.lattice_cost <= weight * exhaustive + 1e-9
        return
    assert exhaustive - 1e-9 <= p.lattice_cost <= weight * exhaustive + 1e-9
    assert_exact(p, arena, s)


def test_a_weighted_search_expands_fewer_nodes_round_an_obstacle():
    """One circle on the straight way: the I-shape must turn away from the goal and back,
    which the bound cannot see; the optimal search expands every node below the optimum."""
    lib = build_library(paper_rewards("i-shape"), top=1)
    arena = arena_from_dict({"obstacles": [{"circle": {"x": 200, "y": 0, "r": 50}}]})
    s = Settings(lattice=(20.0, 15.0), cycles=(1, 2, 4, 8))
    best = plan(lib, arena, np.zeros(3), 0, (400, 0, 0), s)
    fast = plan(lib, arena, np.zeros(3), 0, (400, 0, 0), replace(s, weight=1.5))
    assert best.lattice_cost <= fast.lattice_cost <= 1.5 * best.lattice_cost + 1e-9
    assert fast.expanded < best.expanded / 2, (fast.expanded, best.expanded)


@settings(max_examples=12, suppress_health_check=[HealthCheck.too_slow])
@given(obstacles=circles, goal=goals, s0=st.integers(0, 3))
def test_the_i_shape_plan_costs_what_an_exhaustive_search_finds(obstacles, goal, s0):
    """The paper's I-shape is where the progress bound is strongest (it translates along
    its own axis only, and its switches add a stride): still the cheapest plan."""
    lib = build_library(paper_rewards("i-shape"), top=2)
    arena = _circles(obstacles)
    start = np.zeros(3)
    s = Settings(tolerance=(25.0, 20.0), lattice=(40.0, 30.0), cycles=(1, 2, 3),
                 max_nodes=1_000_000, clearance=2.0)
    if not arena.clear(start, 0.0)[0] or not arena.clear(np.asarray(goal), 0.0)[0]:
        return
    exhaustive = brute_force(_lattice(lib, arena, start, goal, s), start, s0)
    try:
        p = plan(lib, arena, start, s0, goal, s)
    except Unreachable as e:
        if e.lattice_cost is not None:  # the lattice's plan does not hold composed exactly
            assert e.lattice_cost == pytest.approx(exhaustive, rel=1e-9, abs=1e-9)
            return
        assert exhaustive == math.inf, f"A* said {e.reason}, the lattice has {exhaustive}"
        return
    assert p.lattice_cost == pytest.approx(exhaustive, rel=1e-9, abs=1e-9)
    assert_exact(p, arena, s)


@settings(max_examples=15, suppress_health_check=[HealthCheck.too_slow])
@given(obstacles=circles, goal=goals)
def test_the_plan_never_touches_an_obstacle(obstacles, goal):
    lib = build_library(paper_rewards("i-shape"), top=2)
    arena = _circles(obstacles)
    start = np.zeros(3)
    s = Settings(tolerance=(20.0, 20.0), lattice=(20.0, 30.0), cycles=(1, 2, 4, 8),
                 max_nodes=20_000)
    if not arena.clear(start, 0.0)[0] or not arena.clear(np.asarray(goal), 0.0)[0]:
        return
    try:
        p = plan(lib, arena, start, 0, goal, s)
    except Unreachable:
        return
    for seg in p.segments:  # the lattice path the planner checked
        assert min_clearance(arena, seg.lattice_start, seg.move) > 0.0
    assert_exact(p, arena, s)


def assert_exact(p, arena: Arena, s: Settings) -> None:
    """The plan as the robot is predicted to run it (its moves composed from the exact
    start): every segment's swept path from its exact start is clear, and it reaches the
    goal unless the plan says it does not (``exact`` False: no repair held on a lattice
    this coarse)."""
    d, a = error(p.predicted_final, p.goal)
    reaches = d <= s.tolerance[0] + 1e-9 and a <= s.tolerance[1] + 1e-9
    assert reaches == p.exact, (d, a, p.exact)
    pose = p.start
    for seg in p.segments:
        assert min_clearance(arena, pose, seg.move) > 0.0
        pose = seg.predicted


def test_a_plan_composed_exactly_still_reaches_the_goal():
    """A translation gait that turns a little each cycle (1.2 degrees here): on a 5 degree
    lattice a short move of it snaps back to its heading bin, so a lattice path can cancel
    the turn move after move. Composed from the start, such a plan missed (300, 150, 90)
    by 21 mm here (by 28 mm and 8 degrees on a learned I-shape) before the plan was made
    exact."""
    r = paper_rewards("i-shape")
    th = r.T["Ttheta"].copy()
    for a, b in ((1, 2), (2, 3), (3, 1)):  # 01 -> 10 -> 11 -> 01, S_I1 and its rotations
        th[a, b] += 0.4
    lib = build_library(replace(r, T={**r.T, "Ttheta": th}))
    s = Settings()
    p = plan(lib, Arena(), np.zeros(3), 0, (300.0, 150.0, 90.0), s)
    assert p.exact
    assert_exact(p, Arena(), s)


def min_clearance(arena: Arena, pose: np.ndarray, move) -> float:
    """The footprint's least distance to obstacles and walls along the move, every
    transition interpolated in 20 steps."""
    steps = ([move.switch] if move.switch else []) + list(move.primitive.steps) * move.cycles
    p, worst = np.asarray(pose, float), math.inf
    for s in steps:
        q = compose(p, np.asarray(s.d))
        t = np.linspace(0.0, 1.0, 21)[:, None]
        worst = min(worst, float(arena.footprint_distance(p + t * (q - p)).min()))
        p = q
    return worst


def test_a_goal_ringed_by_obstacles_is_unreachable_at_once():
    ring = [{"circle": {"x": 400 + 130 * math.cos(a), "y": 130 * math.sin(a), "r": 45}}
            for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)]
    arena = arena_from_dict({"obstacles": ring})
    lib = build_library(paper_rewards("i-shape"))
    with pytest.raises(Unreachable, match="an obstacle closes the way") as e:
        plan(lib, arena, np.zeros(3), 0, (400, 0, 0), Settings())
    assert "disk" in e.value.reason


def test_a_robot_that_cannot_turn_is_told_so():
    r = paper_rewards("i-shape")
    r.T["Ttheta"][:] = 0.0
    lib = build_library(r)
    with pytest.raises(Unreachable, match="no gait turns this robot"):
        plan(lib, Arena(), np.zeros(3), 0, (100, 0, 90), Settings())


def test_the_search_is_bounded():
    lib = build_library(paper_rewards("i-shape"))
    with pytest.raises(Unreachable, match="stopped after 5 lattice nodes"):
        plan(lib, Arena(), np.zeros(3), 0, (300, 150, 90), Settings(max_nodes=5))


def test_a_walled_in_goal_is_searched_to_the_end_and_reported():
    wall = {"polygon": [[150, -400], [170, -400], [170, 400], [150, 400]]}
    arena = arena_from_dict({"obstacles": [wall], "bounds": [-150, -200, 400, 200]})
    lib = build_library(paper_rewards("i-shape"))
    with pytest.raises(Unreachable, match="obstacle closes the way"):
        plan(lib, arena, np.zeros(3), 0, (300, 0, 0), Settings())


def test_bad_poses_and_files_are_usage_errors():
    lib = build_library(paper_rewards("i-shape"))
    arena = arena_from_dict({"obstacles": [{"circle": {"x": 200, "y": 0, "r": 30}}]})
    with pytest.raises(UsageError, match="goal .* inside an obstacle"):
        plan(lib, arena, np.zeros(3), 0, (200, 0, 0), Settings())
    with pytest.raises(UsageError, match="start pose .* in collision"):
        plan(lib, arena, np.array([150.0, 0, 0]), 0, (400, 0, 0), Settings())
    dead = paper_rewards("i-shape")
    for a in dead.T:
        dead.T[a][:] = 0.0
    with pytest.raises(UsageError, match="no productive gait"):
        build_library(dead)


def test_the_straight_translation_is_one_segment_of_the_translation_gait():
    lib = build_library(paper_rewards("i-shape"))
    p = plan(lib, Arena(), np.zeros(3), 2, (170, -20, 0), Settings())  # start in 10
    # Table I: 10 -> 11 moves +8 mm, the cycle 11,01,10 +17 mm and -2 mm: the switch and 9
    # cycles (28 transitions) end 9 mm short, within 10; 10 cycles from 10 would take 30
    assert [s.move.primitive.task for s in p.segments] == ["translate+x"]
    assert p.states()[:2] == ["10", "11"] and p.segments[0].move.cycles == 9
    assert p.cost == 28 and p.unit == "transitions"
    assert p.predicted_final == pytest.approx([161, -19, 0], abs=1e-9)


@settings(max_examples=20, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), obstacles=circles, goal=goals, picks=st.integers(0, 2**32),
       aim=st.sampled_from([0.0, 3.0]))
def test_the_heuristic_is_consistent_on_every_move(seed, obstacles, goal, picks, aim):
    """h(u) <= c(u, v) + h(v) on every move from random lattice nodes (and h(u) <= c on
    the moves that reach the goal): what the progress bound's proof claims, and what
    makes A* with a closed set return a cheapest path."""
    lib = build_library(random_rewards(seed=seed, with_durations=seed % 2 == 0), top=1)
    arena = _circles(obstacles)
    lat = _lattice(lib, arena, np.zeros(3), goal, replace(SMALL, aim=aim))
    rng = np.random.default_rng(picks)
    size = lat.nx * lat.ny * lat.nbins * lat.k
    for key in rng.integers(0, size, 40).tolist():
        pose, s = lat.pose(key)
        if not arena.clear(pose, 0.0)[0]:
            continue
        _, costs, keys, cells = lat.expand(pose, s)
        node = keys != GOAL
        for h in (lat.h, lambda p, k: lat.progress.h(p, (k // lat.k) % lat.nbins, k % lat.k,
                                                      lat.goal, SMALL.tolerance)):
            hu = float(h(np.atleast_2d(pose), np.array([key]))[0])
            hv = np.zeros(len(keys))
            if node.any():
                hv[node] = h(cells[node], keys[node])
            assert np.all(hu <= costs + hv + 1e-9), (hu, (costs + hv).min())


@settings(max_examples=30, suppress_health_check=[HealthCheck.too_slow])
@given(obstacles=circles, picks=st.integers(0, 2**32), bounded=st.booleans())
def test_the_distance_field_decides_as_the_exact_test(obstacles, picks, bounded):
    arena = _circles(obstacles) if bounded else arena_from_dict(
        {"obstacles": [{"circle": {"x": x, "y": y, "r": r}} for x, y, r in obstacles]})
    if arena.empty:
        return
    field = arena.field(BOUNDS)
    rng = np.random.default_rng(picks)
    poses = np.stack([rng.uniform(-400, 480, 400), rng.uniform(-400, 480, 400),
                      rng.uniform(-180, 180, 400)], axis=1)
    margins = rng.uniform(0, 40, 400)
    ok, bad = field.classify(poses, margins)
    exact = arena.clear(poses, margins)
    assert not (ok & bad).any()
    assert exact[ok].all() and not exact[bad].any()


def test_a_library_planned_on_two_lattices_keeps_a_bound_per_heading_bin():
    lib = build_library(paper_rewards("i-shape"), top=1)
    goal = (100.0, 50.0, 90.0)
    coarse = _lattice(lib, Arena(), np.zeros(3), goal, SMALL)
    finer = _lattice(lib, Arena(), np.zeros(3), goal, replace(SMALL, lattice=(40.0, 30.0)))
    assert (coarse.progress.nbins, finer.progress.nbins) == (8, 12)


def test_an_aimed_plan_ends_nearer_the_goals_centre():
    """A cheapest plan ends on the tolerance's edge; with ``aim`` it pays some time to end
    nearer the centre, and says what its end's miss costs (``aim_charge``)."""
    lib = build_library(paper_rewards("i-shape"), top=1)
    s = Settings(tolerance=(15.0, 15.0), lattice=(10.0, 10.0))
    goal = np.array([120.0, 0.0, 30.0])  # the cheapest plan ends 13 mm off, the aimed 6
    cheapest = plan(lib, Arena(), np.zeros(3), 0, goal, s)
    aimed = plan(lib, Arena(), np.zeros(3), 0, goal, replace(s, aim=3.0))
    lat = _lattice(lib, Arena(), np.zeros(3), goal, replace(s, aim=1.0))
    miss = [float(lat.aim_charge(p.predicted_final[None, :])[0]) for p in (cheapest, aimed)]
    assert miss[1] < 0.5 * miss[0], (cheapest.predicted_final, aimed.predicted_final)
    assert cheapest.cost <= aimed.cost
    assert cheapest.aim_charge == 0.0 and aimed.aim_charge == pytest.approx(3.0 * miss[1])
    assert aimed.to_json()["aim_charge"] == aimed.aim_charge

"""OMPL comparison planners: validity against an independent numpy footprint
test, the Dubins turning radius, budgets, determinism, dispatch and bad input."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import mmnav
from mmnav.evaluation import evaluate_path
from mmnav.ompl import OMPL_ALGORITHMS, OmplConfig, plan_ompl, state_space, turning_radius
from mmnav.planning import PlannerConfig, build_graph, heightmap_to_map, plan


def wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def robot(**kw) -> mmnav.RobotProfile:
    base = dict(name="small", length=0.4, width=0.2, height=0.5, max_step=0.12)
    base.update(kw)
    return mmnav.RobotProfile(**base)


def wall(xa: float, ya: float, xb: float, yb: float) -> np.ndarray:
    n = max(1, math.ceil(math.hypot(xb - xa, yb - ya) / 0.05))
    t = np.linspace(0, 1, n + 1)
    z = np.arange(0.0, 1.01, 0.1)
    xy = np.stack([xa + (xb - xa) * t, ya + (yb - ya) * t], axis=1)
    return np.array([[x, y, zz] for x, y in xy for zz in z])


@pytest.fixture(scope="module")
def door_graph():
    """6 x 4 m room, wall at x = 3 with a 0.5 m door at y = 2."""
    pts = np.vstack([wall(3.0, 0.0, 3.0, 1.75), wall(3.0, 2.25, 3.0, 4.0)])
    m = heightmap_to_map(np.zeros((40, 60)), resolution=0.1, obstacle_points=pts)
    return build_graph(m, robot())


def poses_hit(g, path: np.ndarray, headings: np.ndarray, step: float) -> int:
    """Independent check: number of densely resampled poses whose L x W box (body z band) contains an obstacle point."""
    r = g.robot
    obs = g.obstacles
    hits = 0
    for i in range(1, len(path)):
        a, b = path[i - 1], path[i]
        d = wrap(headings[i] - headings[i - 1])
        n = max(1, math.ceil(np.linalg.norm(b - a) / step))
        for t in np.linspace(0.0, 1.0, n + 1):
            p = a + t * (b - a)
            yaw = headings[i - 1] + t * d
            band = (obs[:, 2] >= p[2] + r.max_step) & (obs[:, 2] <= p[2] + r.height)
            q = obs[band, :2] - p[:2]
            bx = math.cos(yaw) * q[:, 0] + math.sin(yaw) * q[:, 1]
            by = -math.sin(yaw) * q[:, 0] + math.cos(yaw) * q[:, 1]
            hits += int(np.any((np.abs(bx) <= r.length / 2) & (np.abs(by) <= r.width / 2)))
    return hits


@pytest.mark.parametrize("algorithm", OMPL_ALGORITHMS)
def test_every_returned_path_is_collision_free(door_graph, algorithm):
    g = door_graph
    found = 0
    for seed in (1, 2):
        r = plan_ompl(g, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm=algorithm, config=OmplConfig(budget=0.3, seed=seed))
        assert r.status in ("found", "limit"), r.message
        if not r.found:
            continue
        found += 1
        assert poses_hit(g, r.path, r.headings, g.resolution / 8) == 0
        pc = evaluate_path(g, r.path, r.headings)
        assert pc.collision_free and pc.on_graph, pc.message
        assert pc.total == pytest.approx(r.cost, rel=1e-9)
        assert 0 < r.time_to_first_solution <= r.time_s
        # through the door only
        cross = np.nonzero((r.path[:-1, 0] - 3.0) * (r.path[1:, 0] - 3.0) <= 0)[0]
        assert np.all(np.abs(r.path[cross + 1, 1] - 2.0) < 0.25)
    if algorithm in ("ompl:rrtconnect", "ompl:rrtstar"):
        assert found >= 1


def test_dubins_respects_turning_radius():
    rb = robot(omnidirectional=False, unicycle=True, min_turning_radius=0.6)
    g = build_graph(heightmap_to_map(np.zeros((50, 50)), resolution=0.1), rb)
    assert state_space(g) == "dubins"
    assert turning_radius(rb) == pytest.approx(0.6)
    r = plan_ompl(g, (2.5, 1.5, 0.0), (1.0, 3.5, 0.0), start_heading=0.0, goal_heading=math.pi,
                  algorithm="ompl:rrtconnect", config=OmplConfig(budget=0.3, seed=3))
    assert r.found, r.message
    ds = np.linalg.norm(np.diff(r.path[:, :2], axis=0), axis=1)
    dpsi = np.abs(wrap(np.diff(r.headings)))
    # chord ds of an arc of radius rho subtends 2 asin(ds / 2 rho) <= 1.05 ds / rho (ds <= rho / 2)
    assert np.all(dpsi <= 1.05 * ds / 0.6 + 1e-6)
    assert dpsi.sum() > 0.8 * math.pi
    # Derived radius when min_turning_radius = 0: max_speed / max_yaw_rate.
    assert turning_radius(robot(max_speed=0.9, max_yaw_rate=1.5)) == pytest.approx(0.6)


def scheduler_gap(seconds: float = 0.5) -> float:
    """[s] longest this process was kept off the CPU while spinning: the
    scheduling delay any deadline check can suffer right now (the machine is
    shared; idle, this is well under 1 ms)."""
    t0 = prev = time.perf_counter()
    worst = 0.0
    while prev - t0 < seconds:
        now = time.perf_counter()
        worst = max(worst, now - prev)
        prev = now
    return worst


@pytest.mark.parametrize("algorithm", ["ompl:rrtstar", "ompl:bitstar", "ompl:prmstar"])
def test_budget_honoured_within_ten_percent(door_graph, algorithm):
    plan_ompl(door_graph, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm="ompl:rrtconnect",
              config=OmplConfig(budget=0.1))  # warm-up: first OMPL query of the process
    for budget in (0.1, 0.25):
        slack = 0.02 + 2.0 * scheduler_gap()
        times = sorted(plan_ompl(door_graph, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm=algorithm,
                                 config=OmplConfig(budget=budget, seed=seed)).time_s for seed in (5, 6, 7))
        # Median of 3 within 10 % plus 20 ms (resampling and scoring the result) plus twice the
        # scheduling gap seen now (the machine is shared); every query uses at least 90 % of its budget.
        assert times[0] >= 0.9 * budget
        assert times[1] <= 1.1 * budget + slack, (times, slack)


@pytest.mark.parametrize("algorithm", ["ompl:rrtstar", "ompl:bitstar", "ompl:prmstar", "ompl:rrtconnect"])
def test_a_budget_spent_before_the_solve_starts_is_a_limit_not_a_bad_endpoint(door_graph, algorithm):
    """A budget that setup alone uses up: past the deadline the validity
    checker refuses every state, so OMPL reports the (valid) start or the goal
    as invalid; mmnav reports that as the budget running out."""
    r = plan_ompl(door_graph, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm=algorithm,
                  config=OmplConfig(budget=1e-7))
    assert r.status == "limit", (r.status, r.message)


def test_same_seed_same_rrtconnect_path(door_graph):
    cfg = OmplConfig(budget=0.5, seed=11)
    a = plan_ompl(door_graph, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm="ompl:rrtconnect", config=cfg)
    b = plan_ompl(door_graph, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm="ompl:rrtconnect", config=cfg)
    assert a.found and b.found
    np.testing.assert_array_equal(a.path, b.path)


def test_dispatch_through_mmnav_plan(door_graph):
    r = plan(door_graph, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm="ompl:rrtconnect",
             config=OmplConfig(budget=0.3, seed=2))
    assert r.algorithm == "ompl:rrtconnect"
    assert hasattr(r, "time_to_first_solution")
    # A PlannerConfig: its time_limit is the budget.
    r2 = plan(door_graph, (1.0, 2.0, 0.0), (5.0, 1.0, 0.0), algorithm="ompl:rrtstar",
              config=PlannerConfig(time_limit=0.15))
    assert r2.time_s <= 1.1 * 0.15 + 0.02 + 2.0 * scheduler_gap()
    assert set(OMPL_ALGORITHMS) <= set(mmnav._core.planner_algorithms())


def test_bad_input(door_graph):
    s, t = (1.0, 2.0, 0.0), (5.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="ompl:rrtstar"):
        plan_ompl(door_graph, s, t, algorithm="ompl:rrt")
    with pytest.raises(ValueError, match="ompl:bitstar"):
        plan(door_graph, s, t, algorithm="ompl:rrt")
    for b in (0.0, -0.5, float("nan")):
        with pytest.raises(ValueError, match="ompl.budget"):
            plan_ompl(door_graph, s, t, config=OmplConfig(budget=b))
    with pytest.raises(ValueError, match="'se2'"):
        plan_ompl(door_graph, s, t, config=OmplConfig(state_space="hilbert"))
    with pytest.raises(ValueError, match="'xyz'"):
        plan_ompl(door_graph, s, t, config=OmplConfig(state_space="xyz"))
    with pytest.raises(ValueError, match="ompl.seed"):
        OmplConfig(seed=-1)
    with pytest.raises(ValueError, match="ompl.budget"):
        OmplConfig(budget="fast")
    with pytest.raises(ValueError, match="start"):
        plan_ompl(door_graph, (math.nan, 0, 0), t)
    # Expected outcomes are statuses.
    assert plan_ompl(door_graph, (30.0, 2.0, 0.0), t, config=OmplConfig(budget=0.1)).status == "start_invalid"
    assert plan_ompl(door_graph, s, (5.0, 9.0, 0.0), config=OmplConfig(budget=0.1)).status == "goal_invalid"


def test_turning_radius_that_cannot_be_derived():
    core = robot(unicycle=True, omnidirectional=False).to_core()  # the core struct skips RobotProfile's validation
    core.max_yaw_rate = 0.0
    with pytest.raises(ValueError, match="robot.min_turning_radius"):
        turning_radius(core)
    assert turning_radius(core, OmplConfig(turning_radius=0.7)) == pytest.approx(0.7)


def test_multilevel_goal_on_the_deck_is_never_reached_from_below():
    """The multilevel scene's goal is on a bridge deck (z = 0.9) above ground
    the start can reach directly in xy: a 2D state space must not report the
    ground under the deck as the goal."""
    pytest.importorskip("mujoco")
    from mmnav.sim.planner_bench import sim_case

    c = sim_case("multilevel")
    gz = c.graph.positions[c.graph.nearest_vertex(c.goal, 0.5)[0], 2]
    assert gz > 0.5
    for algorithm in OMPL_ALGORITHMS:
        r = plan_ompl(c.graph, c.start, c.goal, start_heading=c.start_heading, goal_heading=c.goal_heading,
                      algorithm=algorithm, config=OmplConfig(budget=0.2, seed=1))
        if r.found:
            assert abs(r.path[-1, 2] - gz) < 0.2, algorithm
            assert np.all(np.abs(np.diff(r.path[:, 2])) <= c.graph.robot.max_step + 0.1 * math.tan(c.graph.robot.max_slope))
        else:
            assert r.status in ("no_path", "limit"), r.message

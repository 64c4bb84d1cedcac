"""The goal heading survives from plan() into the trajectory: PlanResult carries
it and its mode, and rollout / the controller end by turning in place to it
(docs/controller.md, "Goal"; docs/planner.md, "Goal heading modes")."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import mmnav
from mmnav.controller import ControllerConfig, ReferencePath
from mmnav.ompl import OMPL_ALGORITHMS, OmplConfig

TOL = ControllerConfig().goal_heading_tolerance  # [rad] the controller's final-turn tolerance
START = [1.0, 1.0, 0.0]  # [m] world frame
GOAL = [4.5, 3.0, 0.0]  # [m] the lattice arrives at 45 degrees here (0.785 rad)


def wrap(a: float) -> float:
    """Angle [rad] wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@pytest.fixture(scope="module")
def artaban() -> mmnav.RobotProfile:
    return mmnav.RobotProfile.builtin("artaban")


@pytest.fixture(scope="module")
def flat_graph(artaban):
    """6 x 6 m flat floor, 0.1 m cells, no obstacles."""
    return mmnav.build_graph(mmnav.heightmap_to_map(np.zeros((60, 60)), resolution=0.1), artaban)


def plan(graph, goal_heading, mode="soft", **kw):
    p = mmnav.plan(graph, START, GOAL, start_heading=0.0, goal_heading=goal_heading,
                   config=mmnav.PlannerConfig(goal_heading_mode=mode), **kw)
    assert p.found, p.message
    return p


def assert_ends_at_goal(tr, p, heading: float) -> None:
    assert tr.status == "goal_reached"
    assert np.hypot(*(tr.position[-1, :2] - p.path[-1, :2])) < ControllerConfig().goal_tolerance
    assert abs(wrap(float(tr.yaw[-1]) - heading)) < TOL


@pytest.mark.parametrize("mode", ["soft", "hard", "ignore"])
@pytest.mark.parametrize("algorithm", ["heading_astar", "dijkstra", "astar"])
def test_plan_result_exposes_goal_heading_and_mode(flat_graph, mode, algorithm):
    p = plan(flat_graph, 2.0 + 2.0 * math.pi, mode, algorithm=algorithm)
    assert p.goal_heading_mode == mode
    assert p.goal_heading == pytest.approx(2.0, abs=1e-12)  # wrapped to (-pi, pi]
    assert plan(flat_graph, -math.pi, mode, algorithm=algorithm).goal_heading == math.pi
    none = plan(flat_graph, None, mode, algorithm=algorithm)
    assert none.goal_heading is None and none.goal_heading_mode == mode


def test_default_mode_is_soft(flat_graph):
    p = mmnav.plan(flat_graph, START, GOAL, goal_heading=2.0)
    assert p.goal_heading_mode == "soft" and p.goal_heading == 2.0


@pytest.mark.parametrize("mode", ["soft", "hard"])
@pytest.mark.parametrize("goal_heading", [2.0, -2.5])
def test_rollout_ends_at_the_goal_heading(flat_graph, artaban, mode, goal_heading):
    p = plan(flat_graph, goal_heading, mode)
    tr = mmnav.rollout(p, artaban)
    assert_ends_at_goal(tr, p, goal_heading)
    assert tr.meta["goal_heading"] == pytest.approx(goal_heading)
    # the last turn is made in place: zero linear velocity while the goal phase turns
    turning = tr.goal_phase & (np.abs(tr.yaw_rate) > 0)
    assert turning.any()
    assert np.all(tr.body_velocity[turning] == 0.0)


def test_soft_mode_arrival_heading_differs_so_the_turn_is_the_controllers(flat_graph, artaban):
    """In soft mode the lattice arrives at 45 degrees; only the controller's final turn reaches 2.0 rad."""
    p = plan(flat_graph, 2.0, "soft")
    assert abs(wrap(float(p.headings[-1]) - 2.0)) > 1.0
    assert_ends_at_goal(mmnav.rollout(p, artaban), p, 2.0)


def test_without_goal_heading_the_rollout_ends_at_the_arrival_heading(flat_graph, artaban):
    p = plan(flat_graph, None)
    tr = mmnav.rollout(p, artaban)
    assert_ends_at_goal(tr, p, float(p.headings[-1]))
    assert tr.meta["goal_heading"] == pytest.approx(float(p.headings[-1]))


@pytest.mark.parametrize("goal_heading", [2.0, -2.5])
def test_ignore_mode_does_not_turn_to_the_goal_heading(flat_graph, artaban, goal_heading):
    p = plan(flat_graph, goal_heading, "ignore")
    tr = mmnav.rollout(p, artaban)
    assert_ends_at_goal(tr, p, float(p.headings[-1]))
    assert abs(wrap(float(tr.yaw[-1]) - goal_heading)) > 1.0
    assert ReferencePath.from_any(p).goal_heading == pytest.approx(float(p.headings[-1]))
    # bit-identical to following the same path without any goal heading
    ref = mmnav.rollout(dataclasses.replace(p, goal_heading=None), artaban)
    assert np.array_equal(tr.yaw, ref.yaw) and np.array_equal(tr.position, ref.position)


def test_rollout_argument_overrides_the_plans_goal_heading(flat_graph, artaban):
    p = plan(flat_graph, 2.0)
    assert_ends_at_goal(mmnav.rollout(p, artaban, goal_heading=-1.0), p, -1.0)


def test_controller_step_uses_the_plans_goal_heading(flat_graph, artaban):
    p = plan(flat_graph, 2.0)
    ctrl = mmnav.MultiModelPurePursuit(artaban)
    at_goal = mmnav.RobotState(position=p.path[-1].copy(), yaw=float(p.headings[-1]))
    cmd = ctrl.step(at_goal, p)
    assert cmd.goal_phase and not cmd.goal_reached
    assert cmd.v == 0.0 and cmd.omega > 0.0  # turning left, from 0.785 rad towards 2.0 rad
    assert ctrl.path.goal_heading == pytest.approx(2.0)


def test_unicycle_only_robot_turns_in_place_at_the_goal(artaban):
    diff = dataclasses.replace(artaban, omnidirectional=False)
    g = mmnav.build_graph(mmnav.heightmap_to_map(np.zeros((60, 60)), resolution=0.1), diff)
    p = plan(g, 2.0, "soft")
    tr = mmnav.rollout(p, diff)
    assert_ends_at_goal(tr, p, 2.0)
    assert set(tr.model.tolist()) == {"unicycle"}


def test_unicycle_with_a_turning_radius_skips_the_final_turn(artaban):
    car = dataclasses.replace(artaban, omnidirectional=False, min_turning_radius=0.5)
    g = mmnav.build_graph(mmnav.heightmap_to_map(np.zeros((60, 60)), resolution=0.1), car)
    p = plan(g, 2.0, "soft")
    tr = mmnav.rollout(p, car)
    assert tr.status == "goal_reached"
    assert not np.any(tr.goal_phase & (np.abs(tr.yaw_rate) > 0))  # no turn on the spot
    assert abs(wrap(float(tr.yaw[-1]) - 2.0)) > 1.0


@pytest.mark.skipif(not OMPL_ALGORITHMS, reason="built without OMPL")
@pytest.mark.parametrize("mode", ["soft", "hard"])
def test_ompl_plans_carry_the_goal_heading_and_end_there(flat_graph, artaban, mode):
    cfg = OmplConfig(budget=0.2, seed=1, stop_at_first_solution=True,
                     planner=mmnav.PlannerConfig(goal_heading_mode=mode))
    p = mmnav.plan(flat_graph, START, GOAL, start_heading=0.0, goal_heading=-2.5,
                   algorithm=OMPL_ALGORITHMS[0], config=cfg)
    assert p.goal_heading == -2.5 and p.goal_heading_mode == mode
    assert p.found, p.message
    assert_ends_at_goal(mmnav.rollout(p, artaban), p, -2.5)

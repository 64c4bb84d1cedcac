"""evaluate_path: agrees with heading_astar's PlanResult.cost, with numpy
recomputations of its terms, and with an analytic ramp slope; flags collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mmnav
from mmnav.evaluation import evaluate_path
from mmnav.planning import GraphConfig, PlannerConfig, build_graph, heightmap_to_map, plan


def robot(**kw) -> mmnav.RobotProfile:
    base = dict(name="small", length=0.4, width=0.2, height=0.5, max_step=0.12, max_slope=1.0)
    base.update(kw)
    return mmnav.RobotProfile(**base)


def wall(xa: float, ya: float, xb: float, yb: float) -> np.ndarray:
    n = max(1, math.ceil(math.hypot(xb - xa, yb - ya) / 0.05))
    t = np.linspace(0, 1, n + 1)
    return np.array([[xa + (xb - xa) * s, ya + (yb - ya) * s, z] for s in t for z in np.arange(0, 1.01, 0.1)])


@pytest.fixture(scope="module", params=[8, 16, 32])
def bumpy_graph(request):
    x = np.arange(50) * 0.1
    y = np.arange(40) * 0.1
    z = 0.15 * np.sin(0.8 * x)[None, :] + 0.1 * np.cos(1.1 * y)[:, None]
    pts = np.vstack([wall(2.0, 0.0, 2.0, 2.5), wall(3.5, 1.5, 3.5, 4.0)])
    pts[:, 2] += 0.3
    m = heightmap_to_map(z, resolution=0.1, obstacle_points=pts)
    return build_graph(m, robot(), GraphConfig(collision_penalty=1.5, collision_decay=0.3, headings=request.param))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(sx=st.floats(0.2, 4.8), sy=st.floats(0.2, 3.8), gx=st.floats(0.2, 4.8), gy=st.floats(0.2, 3.8),
       sh=st.one_of(st.none(), st.floats(-3.1, 3.1)), gh=st.one_of(st.none(), st.floats(-3.1, 3.1)),
       w_psi=st.floats(0.0, 1.0), w_t=st.floats(0.0, 2.0))
def test_total_equals_heading_astar_cost(bumpy_graph, sx, sy, gx, gy, sh, gh, w_psi, w_t):
    g = bumpy_graph
    cfg = PlannerConfig(heading_weight=w_psi, terrain_weight=w_t, goal_heading_mode="soft")
    zs = g.positions[g.nearest_vertex((sx, sy, 0.0), 1.0)[0], 2] if g.nearest_vertex((sx, sy, 0.0), 1.0)[0] >= 0 else 0
    zg = g.positions[g.nearest_vertex((gx, gy, 0.0), 1.0)[0], 2] if g.nearest_vertex((gx, gy, 0.0), 1.0)[0] >= 0 else 0
    r = plan(g, (sx, sy, zs), (gx, gy, zg), start_heading=sh, goal_heading=gh, config=cfg)
    if not r.found:
        return
    e = evaluate_path(g, r.path, r.headings, config=cfg, goal_heading=gh)
    assert e.total == pytest.approx(r.cost, rel=1e-9, abs=1e-12)
    assert e.base_cost == pytest.approx(r.cost_base, rel=1e-9, abs=1e-12)
    assert e.heading_cost == pytest.approx(r.cost_heading, rel=1e-9, abs=1e-12)
    assert e.slope_cost == pytest.approx(r.cost_slope, rel=1e-9, abs=1e-12)
    np.testing.assert_array_equal(e.vertices, r.vertices)
    # numpy recomputation of the terms
    seg = np.linalg.norm(np.diff(r.path, axis=0), axis=1)
    assert e.length == pytest.approx(seg.sum(), rel=1e-12)
    turn = np.abs((np.diff(r.headings) + np.pi) % (2 * np.pi) - np.pi)
    assert e.total_turning == pytest.approx(turn.sum(), abs=1e-9)
    # a knight (or longer) move stands for max(|dx|, |dy|) lattice steps, each charged c(v)
    steps = np.maximum(1, np.rint(np.abs(np.diff(r.path[:, :2], axis=0)).max(axis=1) / 0.1)) \
        if g.num_headings > 8 else np.ones(len(r.path) - 1)
    assert e.node_cost == pytest.approx((steps * g.cost[r.vertices[1:]]).sum(), rel=1e-12, abs=1e-12)
    assert e.total == pytest.approx(e.base_cost + e.heading_cost + e.slope_cost, rel=1e-12)
    assert e.min_clearance <= np.min(g.clearance[e.vertices])  # the samples include every waypoint


def test_ramp_slope_term_is_analytic():
    x = 0.05 + 0.1 * np.arange(40)
    z = np.tile(0.2 * x, (20, 1))
    g = build_graph(heightmap_to_map(z, resolution=0.1), robot(max_step=0.1))
    cfg = PlannerConfig(terrain_weight=1.0, uphill_bias=0.5)
    xs = 1.05 + 0.1 * np.arange(11)
    up = np.stack([xs, np.full(11, 1.05), 0.2 * xs], axis=1)
    e = evaluate_path(g, up, np.zeros(11), config=cfg)
    s = math.sin(math.atan(0.2))
    assert e.slope_cost == pytest.approx(10 * s * 1.5, rel=1e-6)
    d = evaluate_path(g, up[::-1], np.full(11, math.pi), config=cfg)
    assert d.slope_cost == pytest.approx(10 * s * 0.5, rel=1e-6)
    assert e.collision_free and d.collision_free


def test_collisions_and_leaving_the_graph_are_flagged():
    pts = np.vstack([wall(3.0, 0.0, 3.0, 1.825), wall(3.0, 2.175, 3.0, 4.0)])  # 0.35 m door at y = 2
    g = build_graph(heightmap_to_map(np.zeros((40, 60)), resolution=0.1, obstacle_points=pts), robot())
    through_wall = evaluate_path(g, [[2.0, 1.0, 0.0], [4.0, 1.0, 0.0]], [0.0, 0.0])
    assert not through_wall.collision_free and through_wall.first_invalid_segment == 1 and through_wall.message
    aligned = evaluate_path(g, [[2.5, 2.0, 0.0], [3.5, 2.0, 0.0]], [0.0, 0.0])
    sideways = evaluate_path(g, [[2.5, 2.0, 0.0], [3.5, 2.0, 0.0]], [math.pi / 2, math.pi / 2])
    assert aligned.collision_free and not sideways.collision_free
    off = evaluate_path(g, [[1.0, 1.0, 0.0], [1.0, -2.0, 0.0]], [0.0, 0.0])
    assert not off.on_graph and not off.collision_free


def test_bad_input():
    g = build_graph(heightmap_to_map(np.zeros((10, 10)), resolution=0.1), robot())
    with pytest.raises(ValueError, match="headings"):
        evaluate_path(g, np.zeros((3, 3)), np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        evaluate_path(g, np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="at least 1"):
        evaluate_path(g, np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match="finite"):
        evaluate_path(g, [[0.1, 0.1, 0.0], [np.nan, 0.2, 0.0]], [0.0, 0.0])
    with pytest.raises(ValueError, match="config"):
        evaluate_path(g, np.zeros((1, 3)), np.zeros(1), config="fast")
    with pytest.raises(ValueError, match="planner.heading_weight"):
        evaluate_path(g, np.zeros((1, 3)), np.zeros(1), config=PlannerConfig(heading_weight=-1.0))

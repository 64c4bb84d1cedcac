"""Traversability graph and heading-aware A*: properties against independent references."""

from __future__ import annotations

import dataclasses
import heapq
import math
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mmnav
from mmnav import scenes
from mmnav.planning import (
    GraphConfig,
    PlannerConfig,
    TraversabilityGraph,
    build_graph,
    heightmap_to_map,
    plan,
)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi if abs(a) != math.pi else math.pi


def small_robot(**kw) -> mmnav.RobotProfile:
    base = dict(name="small", length=0.3, width=0.15, height=0.5, max_step=0.12, max_slope=1.2)
    base.update(kw)
    return mmnav.RobotProfile(**base)


# ---------------------------------------------------------------- reference search
def brute_force(g: TraversabilityGraph, s: int, t: int, psi_s, psi_g, c: PlannerConfig) -> float:
    """Dijkstra over the explicit (vertex, incoming edge) state graph; inf if unreachable."""
    E = g.edges
    P, cost, slope, normals = g.positions, g.cost, g.slope, g.normals
    w_dist = g._core.config.distance_weight
    out: dict[int, list[int]] = {}
    for e, (u, _v) in enumerate(E):
        out.setdefault(int(u), []).append(e)
    head = [math.atan2(P[v, 1] - P[u, 1], P[v, 0] - P[u, 0]) for u, v in E]

    def step(e: int) -> float:
        u, v = E[e]
        d = P[v] - P[u]
        nxy = math.hypot(normals[u, 0], normals[u, 1])
        sl = 0.0
        if nxy > 1e-12:
            cosphi = -(d[0] * normals[u, 0] + d[1] * normals[u, 1]) / (math.hypot(d[0], d[1]) * nxy)
            sl = c.terrain_weight * math.sin(slope[u]) * (1 + c.uphill_bias * cosphi)
        steps = round(max(abs(d[0]), abs(d[1])) / g.resolution)  # a move of n lattice steps pays c(v) n times
        return steps * cost[v] + w_dist * float(np.linalg.norm(d)) + sl

    def terminal(psi) -> float:
        if psi_g is None or c.goal_heading_mode == "ignore" or psi is None:
            return 0.0
        dpsi = abs(wrap(psi - psi_g))
        if c.goal_heading_mode == "soft":
            return c.goal_heading_weight * dpsi
        if dpsi <= c.goal_heading_tolerance:
            return 0.0
        if (c.goal_turn_in_place and g.robot.omnidirectional and g.footprint_free(t, psi_g)
                and g.rotation_free(t, psi, psi_g)):
            return c.heading_weight * dpsi
        return math.inf

    start = len(E)
    dist = {start: 0.0}
    pq = [(0.0, start)]
    best = math.inf
    while pq:
        d, stt = heapq.heappop(pq)
        if d > dist.get(stt, math.inf):
            continue
        v = s if stt == start else int(E[stt][1])
        psi = psi_s if stt == start else head[stt]
        if v == t:
            best = min(best, d + terminal(psi))
        for e in out.get(v, []):
            turn = 0.0
            if psi is not None:
                if not g.rotation_free(v, psi, head[e]):
                    continue
                turn = abs(wrap(head[e] - psi))
            nd = d + step(e) + c.heading_weight * turn
            if nd < dist.get(e, math.inf):
                dist[e] = nd
                heapq.heappush(pq, (nd, e))
    return best


def random_graph(data) -> TraversabilityGraph:
    nx = data.draw(st.integers(4, 9), label="nx")
    ny = data.draw(st.integers(4, 9), label="ny")
    z = np.array(data.draw(st.lists(st.floats(0.0, 0.25), min_size=nx * ny, max_size=nx * ny), label="z"))
    z = z.reshape(ny, nx)
    holes = np.array(data.draw(st.lists(st.booleans(), min_size=nx * ny, max_size=nx * ny), label="holes"))
    z[holes.reshape(ny, nx) & (np.arange(nx * ny).reshape(ny, nx) % 5 == 0)] = np.nan
    n_obs = data.draw(st.integers(0, 5), label="n_obs")
    obs = np.array([[data.draw(st.floats(0, nx * 0.1)), data.draw(st.floats(0, ny * 0.1)),
                     data.draw(st.floats(0.15, 0.45))] for _ in range(n_obs)]).reshape(-1, 3)
    cfg = GraphConfig(collision_penalty=data.draw(st.floats(0, 2)), collision_decay=data.draw(st.floats(0.05, 0.4)),
                      slope_weight=data.draw(st.floats(0, 1)), clearance_search_radius=0.4,
                      headings=data.draw(st.sampled_from([8, 16, 32]), label="headings"))
    robot = small_robot(omnidirectional=data.draw(st.booleans(), label="omni"))
    return build_graph(heightmap_to_map(z, obstacle_points=obs), robot, cfg)


# ---------------------------------------------------------------- configs
def test_config_defaults_come_from_the_core() -> None:
    for cls, core in ((GraphConfig, mmnav._core.GraphConfig()), (PlannerConfig, mmnav._core.PlannerConfig())):
        for f in dataclasses.fields(cls):
            assert getattr(cls(), f.name) == getattr(core, f.name), f.name


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: PlannerConfig(heading_weight=-1.0).validate(), r"planner\.heading_weight must be >= 0"),
        (lambda: PlannerConfig(goal_heading_mode="strict").validate(), "goal_heading_mode must be one of"),
        (lambda: PlannerConfig(uphill_bias=1.5).validate(), "uphill_bias"),
        (lambda: PlannerConfig(heuristic_inflation=0.5).validate(), "heuristic_inflation must be >= 1"),
        (lambda: PlannerConfig(max_expansions=0).validate(), "max_expansions"),
        (lambda: PlannerConfig(time_limit="fast"), "planner.time_limit must be a number"),
        (lambda: GraphConfig(collision_decay=-0.1).validate(), r"graph\.collision_decay must be > 0 \[m\], got -0.1"),
        (lambda: GraphConfig(distance_weight=-2.0).validate(), r"graph\.distance_weight must be >= 0"),
        (lambda: GraphConfig(num_threads=1.5), "must be an integer"),
        (lambda: GraphConfig(headings=12).validate(), r"graph\.headings must be one of 8, 16, 32, got 12"),
    ],
)
def test_bad_configs_raise_value_error(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_config_reaches_plan_as_value_error() -> None:
    g = build_graph(heightmap_to_map(np.zeros((10, 10))), small_robot())
    with pytest.raises(ValueError, match="heading_weight"):
        plan(g, [0.15, 0.15, 0], [0.85, 0.85, 0], config=PlannerConfig(heading_weight=-1.0))
    with pytest.raises(ValueError, match="algorithm must be one of"):
        plan(g, [0.15, 0.15, 0], [0.85, 0.85, 0], algorithm="rrt")  # type: ignore[arg-type]


# ---------------------------------------------------------------- optimality
@settings(max_examples=90, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_heading_astar_equals_dijkstra_and_explicit_state_brute_force(data) -> None:
    g = random_graph(data)
    if g.num_vertices < 2:
        return
    s = data.draw(st.integers(0, g.num_vertices - 1), label="s")
    t = data.draw(st.integers(0, g.num_vertices - 1), label="t")
    c = PlannerConfig(
        heading_weight=data.draw(st.floats(0, 2)),
        terrain_weight=data.draw(st.floats(0, 2)),
        uphill_bias=data.draw(st.floats(0, 1)),
        goal_heading_weight=data.draw(st.floats(0, 2)),
        goal_heading_mode=data.draw(st.sampled_from(["soft", "hard", "ignore"])),
        goal_heading_tolerance=data.draw(st.floats(0, 0.8)),
        distance_heuristic=data.draw(st.sampled_from(["grid", "euclidean"])),
        snap_tolerance=1e-6,
    )
    hs = data.draw(st.one_of(st.none(), st.floats(-math.pi, math.pi)), label="start_heading")
    hg = data.draw(st.one_of(st.none(), st.floats(-math.pi, math.pi)), label="goal_heading")
    P = g.positions
    a = plan(g, P[s], P[t], start_heading=hs, goal_heading=hg, config=c)
    d = plan(g, P[s], P[t], start_heading=hs, goal_heading=hg, algorithm="dijkstra", config=c)
    if hs is not None and not g.footprint_free(s, hs):
        assert a.status == "start_invalid" and "start heading" in a.message
        return
    ref = brute_force(g, s, t, hs, hg, c)
    assert a.found == d.found == math.isfinite(ref), a.message
    if a.found:
        assert a.lattice_cost == pytest.approx(ref, rel=1e-9, abs=1e-9)
        assert d.lattice_cost == pytest.approx(ref, rel=1e-9, abs=1e-9)
        assert a.cost == pytest.approx(sum(a.breakdown.values()), rel=1e-12, abs=1e-12)
    else:
        assert a.status == "no_path"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_near_ties_finer_than_the_queue_resolution_are_still_exactly_optimal(data) -> None:
    # Flat ground with sub-millimetre height noise: thousands of paths whose
    # costs agree to ~1e-6 relative, finer than the search queue's coarse key
    # (2.4e-4 relative, planner.cpp BucketQueue), so the queue pops them in
    # no particular order.  The label-correcting searches must still return
    # the exact optimum of the brute force (a search that stopped at the
    # first goal it reached fails this).
    n = data.draw(st.integers(8, 16), label="n")
    rng = np.random.default_rng(data.draw(st.integers(0, 2**31 - 1), label="seed"))
    z = rng.uniform(0.0, 3e-4, (n, n))  # [m]: edge lengths differ by ~1e-7 m
    cfg = GraphConfig(collision_penalty=0.0, slope_weight=data.draw(st.sampled_from([0.0, 1e-4]), label="w_slope"))
    g = build_graph(heightmap_to_map(z), small_robot(), cfg)
    # From a corner to the middle of the far side: many lattice-shortest
    # paths (the corner-to-corner diagonal would be unique), told apart only
    # by the height noise.
    s = 0
    t = int(np.argmin(np.linalg.norm(g.positions[:, :2] - [(n - 0.5) * 0.1, (n // 2 + 0.5) * 0.1], axis=1)))
    c = PlannerConfig(heading_weight=data.draw(st.sampled_from([0.0, 1e-5]), label="w_psi"),
                      terrain_weight=data.draw(st.sampled_from([0.0, 1e-3]), label="w_terrain"),
                      snap_tolerance=1e-6)
    P = g.positions
    ref = brute_force(g, s, t, None, None, c)
    for alg in ("heading_astar", "dijkstra"):
        r = plan(g, P[s], P[t], algorithm=alg, config=c)
        assert r.lattice_cost == pytest.approx(ref, rel=1e-12), alg
    if c.heading_weight == 0.0 and c.terrain_weight == 0.0:
        r = plan(g, P[s], P[t], algorithm="astar", config=c)
        assert r.lattice_cost == pytest.approx(vertex_dijkstra(g, s, t), rel=1e-12)


@pytest.mark.parametrize("direction", [k * math.pi / 4 for k in range(8)])
def test_steps_that_cancel_to_minus_zero_do_not_end_the_search_early(direction: float) -> None:
    # Regression (found in review): with w_dist = 0 and uphill_bias = 1 a
    # step straight downhill costs sin(theta)(1 - 1) = 0, which rounding can
    # make -1e-17.  The queue orders keys by their bit pattern, where a
    # negative key sorted after every positive one, so a search could stop
    # with that entry still queued: dijkstra and astar returned 0.087 on a
    # plane where going straight downhill costs 0.  Keys are now clamped at 0.
    n = 20
    xs = (np.arange(n) + 0.5) * 0.1
    X, Y = np.meshgrid(xs, xs)
    z = -0.15 * (X * math.cos(direction) + Y * math.sin(direction))  # downhill along `direction`
    cfg = GraphConfig(collision_weight=0.0, slope_weight=0.0, distance_weight=0.0, collision_penalty=0.0)
    g = build_graph(heightmap_to_map(z), small_robot(max_slope=1.0), cfg)
    c = PlannerConfig(heading_weight=0.0, terrain_weight=1.0, uphill_bias=1.0, goal_heading_weight=0.0,
                      snap_tolerance=1e-6)
    P = g.positions
    for s, t in [(0, g.num_vertices - 1), (g.num_vertices - 1, 0), (n - 1, g.num_vertices - n)]:
        ref = brute_force(g, s, t, None, None, c)
        for alg in ("heading_astar", "dijkstra", "astar"):
            r = plan(g, P[s], P[t], algorithm=alg, config=c)
            assert r.lattice_cost == pytest.approx(ref, rel=1e-9, abs=1e-12), (alg, s, t)


def vertex_dijkstra(g: TraversabilityGraph, s: int, t: int) -> float:
    P, cost = g.positions, g.cost
    w = g._core.config.distance_weight
    dist = {s: 0.0}
    pq = [(0.0, s)]
    while pq:
        d, v = heapq.heappop(pq)
        if v == t:
            return d
        if d > dist[v]:
            continue
        for n in g.neighbors[v]:
            if n < 0:
                continue
            steps = round(float(np.max(np.abs(P[n, :2] - P[v, :2]))) / g.resolution)  # lattice steps of the move
            nd = d + steps * cost[n] + w * float(np.linalg.norm(P[n] - P[v]))
            if nd < dist.get(int(n), math.inf):
                dist[int(n)] = nd
                heapq.heappush(pq, (nd, int(n)))
    return math.inf


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_without_heading_and_slope_terms_cost_is_plain_vertex_dijkstra(data) -> None:
    g = random_graph(data)
    if g.num_vertices < 2:
        return
    s = data.draw(st.integers(0, g.num_vertices - 1))
    t = data.draw(st.integers(0, g.num_vertices - 1))
    c = PlannerConfig(heading_weight=0.0, terrain_weight=0.0, goal_heading_weight=0.0)
    ref = vertex_dijkstra(g, s, t)
    all_free = bool(np.all(g.clearance > g.robot.circumscribed_radius))  # every turn free
    for alg in ("heading_astar", "astar", "dijkstra"):
        r = plan(g, g.positions[s], g.positions[t], algorithm=alg, config=c)
        if not math.isfinite(ref):
            assert r.status == "no_path"
        elif all_free or alg == "astar":
            assert r.lattice_cost == pytest.approx(ref, rel=1e-9, abs=1e-12), alg
        elif r.found:  # blocked headings only restrict turns: never cheaper than the vertex search
            assert r.lattice_cost >= ref - 1e-9


# ---------------------------------------------------------------- scenes
@pytest.fixture(scope="module")
def doorway_graphs():
    sc = scenes.doorway(seed=0)
    m = mmnav.build_map(sc.points, "artaban")
    wide = dataclasses.replace(mmnav.RobotProfile.builtin("artaban"), name="wide", width=0.8)
    return sc, build_graph(m, "artaban"), build_graph(m, wide)


def test_doorway_quadruped_passes_aligned_with_less_turning_than_astar(doorway_graphs) -> None:
    sc, g, _ = doorway_graphs
    cfg = PlannerConfig(heading_weight=0.3, smoothing="none")  # the search's own path
    r = plan(g, sc.start, sc.goal, start_heading=0.0, config=cfg)
    assert r.found, r.message
    x0, x1 = sc.params["wall_x"]
    in_door = (r.path[:, 0] > x0 - 0.05) & (r.path[:, 0] < x1 + 0.05)
    assert in_door.any()
    # Through the door the heading is along the door axis (+x), and every
    # path vertex is free for its heading (exact FCL check).
    assert np.allclose(np.abs([wrap(h) for h in r.headings[in_door]]), 0.0, atol=1e-9)
    assert np.all(np.abs(r.path[in_door, 1] - sc.params["door_offset"]) < 0.5 * sc.params["door_width"])
    assert all(g.footprint_free(int(v), float(h)) for v, h in zip(r.vertices, r.headings))
    a = plan(g, sc.start, sc.goal, start_heading=0.0, algorithm="astar", config=cfg)
    assert a.found
    assert r.total_turning < a.total_turning
    assert r.cost <= a.cost + 1e-9


def test_doorway_robot_wider_than_the_door_finds_no_path(doorway_graphs) -> None:
    sc, _, wide = doorway_graphs
    r = plan(wide, sc.start, sc.goal)
    assert r.status == "no_path", r.message


def test_ramp_scene_path_climbs_the_ramp_and_uphill_costs_more() -> None:
    sc = scenes.ramp(slope_deg=15.0)
    g = build_graph(mmnav.build_map(sc.points, "artaban"), "artaban")
    up = plan(g, sc.start, sc.goal)
    assert up.found, up.message
    h = sc.params["height"]
    assert up.path[-1, 2] == pytest.approx(h, abs=0.05)
    on_ramp = (up.path[:, 0] > 0.5) & (up.path[:, 0] < sc.params["run"] - 0.5)
    assert on_ramp.any()
    down = plan(g, up.path[-1], up.path[0])
    assert down.found
    assert up.cost_slope > down.cost_slope >= 0.0
    assert up.cost > down.cost
    assert up.lattice_cost > down.lattice_cost


def test_bridge_scene_deck_is_reached_over_a_ramp_and_the_passage_under_it() -> None:
    sc = scenes.bridge()
    g = build_graph(mmnav.build_map(sc.points, "artaban"), "artaban")
    r = plan(g, sc.start, sc.goal)
    assert r.found, r.message
    assert r.path[-1, 2] == pytest.approx(sc.params["deck_height"], abs=0.05)
    # The deck is reached over a ramp: the path rises steadily, never jumps.
    assert np.all(np.abs(np.diff(r.path[:, 2])) <= mmnav.RobotProfile.builtin("artaban").max_step + 1e-9)
    half = 0.5 * sc.params["passage_width"]
    on_ramp = (np.abs(r.path[:, 0]) > half + 0.5) & (r.path[:, 2] > 0.2) & (r.path[:, 2] < sc.params["deck_height"] - 0.2)
    assert on_ramp.any()
    # The passage under the deck is a separate level, reached on the floor.
    under = plan(g, sc.start, [0.0, 0.0, 0.0])
    assert under.found and under.path[:, 2].max() < 0.2


def test_hard_goal_heading_is_honoured() -> None:
    g_omni = build_graph(heightmap_to_map(np.zeros((30, 30))), small_robot())
    g_uni = build_graph(heightmap_to_map(np.zeros((30, 30))), small_robot(omnidirectional=False))
    cfg = PlannerConfig(goal_heading_mode="hard", goal_heading_tolerance=0.05)
    for g in (g_omni, g_uni):
        for psi_g in (math.pi / 2, math.pi, -2.0):
            r = plan(g, [0.55, 1.55, 0], [2.55, 1.55, 0], start_heading=0.0, goal_heading=psi_g, config=cfg)
            if g is g_uni and psi_g == -2.0:
                # No edge heading (k * 45 deg) lies within 0.05 rad of -2.0 and a
                # unicycle cannot turn in place: the hard goal is unreachable.
                assert r.status == "no_path"
                continue
            assert r.found, r.message
            assert abs(wrap(r.headings[-1] - psi_g)) <= 0.05 + 1e-12
    # The unicycle-only robot cannot turn in place at the goal.
    r = plan(g_uni, [0.55, 1.55, 0], [2.55, 1.55, 0], start_heading=0.0, goal_heading=math.pi, config=cfg)
    assert r.goal_turn == 0.0


# ---------------------------------------------------------------- statuses and errors
def test_a_limit_after_the_goal_was_reached_returns_the_best_path_so_far(doorway_graphs) -> None:
    """Dijkstra reaches the goal long before it has proven the path optimal:
    a limit in between gives status "limit" with that path, valid and exactly
    costed (evaluate_path agrees), never cheaper than the optimum."""
    sc, g, _ = doorway_graphs
    s, t = sc.start, sc.goal
    full = plan(g, s, t, algorithm="dijkstra", config=PlannerConfig(smoothing="none"))
    assert full.found
    r = plan(g, s, t, algorithm="dijkstra", config=PlannerConfig(max_expansions=full.expansions - 1, smoothing="none"))
    assert r.status == "limit" and not r.found and not r and r.has_path
    assert "best found so far, not proven optimal" in r.message
    assert r.vertices[0] == full.start_vertex and r.vertices[-1] == full.goal_vertex
    for a, b in zip(r.vertices[:-1], r.vertices[1:]):
        assert b in g.neighbors[a]
    pc = mmnav.evaluate_path(g, r.path, r.headings)
    assert pc.collision_free and pc.total == pytest.approx(r.cost, rel=1e-9)
    assert r.cost >= full.cost * (1 - 1e-12)
    # Following it takes an explicit choice.
    with pytest.raises(ValueError, match="best found so far, not proven optimal"):
        mmnav.rollout(r, mmnav.RobotProfile.builtin("artaban"))


def test_bad_queries_get_statuses_and_bad_input_raises() -> None:
    g = build_graph(heightmap_to_map(np.zeros((20, 20))), small_robot())
    r = plan(g, [10.0, 1.0, 0.0], [1.0, 1.0, 0.0])
    assert r.status == "start_invalid" and not r
    assert "start" in r.message and "m from the nearest valid vertex" in r.message
    assert r.start_distance == pytest.approx(math.hypot(10.0 - 1.95, 0.05))
    r = plan(g, [1.0, 1.0, 0.0], [1.0, 1.0, 5.0])
    assert r.status == "goal_invalid" and "goal" in r.message
    with pytest.raises(ValueError, match="start must be finite"):
        plan(g, [math.nan, 1.0, 0.0], [1.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        plan(g, [1.0, 1.0], [1.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="goal_heading must be finite"):
        plan(g, [1.0, 1.0, 0.0], [1.5, 1.0, 0.0], goal_heading=math.inf)
    r = plan(g, [0.05, 0.05, 0], [1.95, 1.95, 0], algorithm="dijkstra", config=PlannerConfig(max_expansions=7))
    assert r.status == "limit" and r.expansions == 7 and not r.has_path
    empty = build_graph(heightmap_to_map(np.full((5, 5), np.nan)), small_robot())
    assert empty.num_vertices == 0
    r = plan(empty, [0, 0, 0], [1, 1, 0])
    assert r.status == "start_invalid" and "empty" in r.message


def test_arrays_are_read_only_views() -> None:
    g = build_graph(heightmap_to_map(np.zeros((6, 7))), small_robot())
    assert g.positions.shape == (42, 3) and g.positions.dtype == np.float64
    assert g.cost.shape == (42,) and g.slope.shape == (42,) and g.clearance.shape == (42,)
    assert g.normals.shape == (42, 3)
    assert g.edges.shape == (g.num_edges, 2)
    with pytest.raises(ValueError):
        g.positions[0, 0] = 1.0


# ---------------------------------------------------------------- threads and files
def test_concurrent_queries_from_python_threads_match_serial_ones(doorway_graphs) -> None:
    sc, g, _ = doorway_graphs
    rng = np.random.default_rng(0)
    goals = [np.array([rng.uniform(2, 9), rng.uniform(-4, 4), 0.0]) for _ in range(16)]
    serial = [plan(g, sc.start, q) for q in goals]
    seen_threads: set[int] = set()

    def run(q):
        seen_threads.add(threading.get_ident())
        return plan(g, sc.start, q)

    with ThreadPoolExecutor(max_workers=8) as ex:
        par = list(ex.map(run, goals * 3))
    assert len(seen_threads) > 1
    for i, r in enumerate(par):
        s = serial[i % len(goals)]
        assert r.status == s.status
        assert r.cost == s.cost
        assert np.array_equal(r.vertices, s.vertices)


def test_save_load_roundtrip_and_clear_errors(tmp_path, doorway_graphs) -> None:
    sc, g, _ = doorway_graphs
    p = tmp_path / "door.graph"
    g.save(p)
    h = TraversabilityGraph.load(p)
    assert np.array_equal(h.positions, g.positions) and np.array_equal(h.neighbors, g.neighbors)
    assert plan(h, sc.start, sc.goal).cost == plan(g, sc.start, sc.goal).cost
    with pytest.raises(FileNotFoundError, match="graph file not found"):
        TraversabilityGraph.load(tmp_path / "missing.graph")
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "bad.graph"
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="checksum"):
        TraversabilityGraph.load(bad)
    bad.write_bytes(b"hello")
    with pytest.raises(ValueError, match="not an mmnav graph"):
        TraversabilityGraph.load(bad)


# ---------------------------------------------------------------- aerial
def test_aerial_graph_for_the_drone_climbs_through_the_window() -> None:
    pts = [(x, y, 0.0) for x in np.arange(0, 4.01, 0.1) for y in np.arange(0, 2.01, 0.1)]
    pts += [(2.0, y, z) for y in np.arange(0, 2.01, 0.05) for z in np.arange(0, 3.01, 0.05)
            if not (1.5 < z < 2.5 and 0.5 < y < 1.5)]
    pts = np.array(pts)
    m = heightmap_to_map(np.full((1, 1), np.nan), obstacle_points=pts)  # a map holding just the points
    x3 = mmnav.RobotProfile.builtin("x3")
    g = build_graph(m, x3, GraphConfig(aerial_max_altitude=2.8))
    assert g.kind == "aerial" and g.neighbors.shape[1] == 26
    # Inflated clearance holds against a brute-force nearest point.
    d = np.min(np.linalg.norm(g.positions[:, None, :] - pts[None, :, :], axis=2), axis=1)
    assert np.all(d > x3.circumscribed_radius)
    r = plan(g, [0.6, 1.0, 0.8], [3.4, 1.0, 0.8])
    assert r.found, r.message
    assert r.path[:, 2].max() > 1.5

"""Property-based fuzzing (hypothesis) of build_map, build_graph and plan.

Random terrain clouds (tilted planes with boxes on them), then made hostile:
NaN and Inf rows, huge and UTM-sized coordinates, duplicated points, and
degenerate geometry (all collinear, all on one vertical line, a single point
repeated, a vertical wall, a handful of points).  Random start/goal queries
land on free ground, on obstacles, off the map, or on top of each other.

The only allowed outcomes are a result that satisfies its invariants, or a
documented exception (ValueError).  The invariants are checked against
independent references: the map's point count bookkeeping, the graph's
adjacency as plain arrays, and for plan() the Dijkstra reference (same state
space, no heuristic: its cost is the optimum, which heading A* with an
admissible heuristic must match).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, note, settings
from hypothesis import strategies as st

import mmnav
from mmnav.evaluation import evaluate_path

planning = pytest.importorskip("mmnav.planning", reason="graph and planner Python API not in this build")

ARTABAN = mmnav.RobotProfile.builtin("artaban")
X3 = mmnav.RobotProfile.builtin("x3")
STATUSES = {"found", "no_path", "start_invalid", "goal_invalid", "limit"}
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ---------------------------------------------------------------- cloud strategies


@st.composite
def terrain(draw: st.DrawFn) -> np.ndarray:
    """A tilted, noisy ground plane of 0.5..3.5 m with 0..3 boxes: float64 (N, 3) [m]."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    size = draw(st.floats(0.5, 3.5))
    spacing = draw(st.sampled_from([0.03, 0.05]))
    slope_x, slope_y = draw(st.floats(-0.6, 0.6)), draw(st.floats(-0.6, 0.6))
    xs = np.arange(0.0, size, spacing)
    gx, gy = np.meshgrid(xs, xs)
    gx, gy = gx.ravel(), gy.ravel()
    gz = slope_x * gx + slope_y * gy + rng.normal(0.0, draw(st.sampled_from([0.0, 0.003, 0.02])), gx.size)
    parts = [np.column_stack([gx, gy, gz])]
    for _ in range(draw(st.integers(0, 3))):
        cx, cy = rng.uniform(0, size, 2)
        half, height = rng.uniform(0.05, 0.4), rng.uniform(0.05, 1.0)
        zb = slope_x * cx + slope_y * cy
        # four vertical faces sampled at the cloud spacing
        t = np.arange(-half, half + 1e-9, spacing)
        h = np.arange(0.0, height + 1e-9, spacing)
        tt, hh = np.meshgrid(t, h)
        tt, hh = tt.ravel(), hh.ravel()
        for fx, fy in ((cx + tt, cy - half + 0 * tt), (cx + tt, cy + half + 0 * tt),
                       (cx - half + 0 * tt, cy + tt), (cx + half + 0 * tt, cy + tt)):
            parts.append(np.column_stack([fx, fy, zb + hh]))
    return np.concatenate(parts)


@st.composite
def degenerate(draw: st.DrawFn) -> np.ndarray:
    """Geometry with no surface to fit: collinear, vertical line, one repeated point, wall, a few points."""
    kind = draw(st.sampled_from(["collinear", "vertical_line", "repeated", "wall", "few", "two_clusters"]))
    n = draw(st.integers(1, 3000))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    p0 = np.array(draw(st.tuples(*[st.floats(-1e3, 1e3)] * 3)))
    if kind == "collinear":
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        return p0 + np.outer(rng.uniform(0, 5, n), d)
    if kind == "vertical_line":
        return p0 + np.column_stack([np.zeros(n), np.zeros(n), rng.uniform(0, 5, n)])
    if kind == "repeated":
        return np.tile(p0, (n, 1))
    if kind == "wall":
        return p0 + np.column_stack([rng.uniform(0, 3, n), np.zeros(n), rng.uniform(0, 3, n)])
    if kind == "few":
        return p0 + rng.uniform(-1, 1, (min(n, 6), 3))
    return np.concatenate([p0 + rng.normal(0, 0.01, (n, 3)), p0 + 50.0 + rng.normal(0, 0.01, (n, 3))])


@st.composite
def hostile(draw: st.DrawFn, base: st.SearchStrategy[np.ndarray]) -> np.ndarray:
    """``base`` with NaN/Inf rows, a huge or UTM offset, huge outliers and duplicates mixed in."""
    pts = draw(base).copy()
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    n = len(pts)
    if draw(st.booleans()):  # non-finite rows (one coordinate or all three)
        k = draw(st.integers(1, max(1, n // 4)))
        rows = rng.integers(0, n, k)
        cols = rng.integers(0, 3, k)
        pts[rows, cols] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    offset = draw(st.sampled_from([0.0, 0.0, 5.4e6, -3.0e5, 1e9, 1e15]))
    pts = pts + np.array([offset, -offset, 0.5 * offset])
    if draw(st.booleans()):  # a few far outliers, up to 1e300 away
        k = draw(st.integers(1, 5))
        pts = np.concatenate([pts, rng.choice([-1.0, 1.0], (k, 3)) * draw(st.sampled_from([1e4, 1e8, 1e300]))])
    if draw(st.booleans()):  # duplicated points
        reps = draw(st.integers(2, 4))
        pts = np.repeat(pts, reps, axis=0)
    return pts


CLOUDS = hostile(terrain() | degenerate()) | terrain()


# ---------------------------------------------------------------- invariants


def check_map(m: mmnav.TraversabilityMap, num_input: int) -> None:
    n = m.points.shape[0]
    assert m.num_input == num_input
    assert m.points.dtype == np.float64 and m.points.shape == (n, 3)
    assert np.isfinite(m.points).all()
    assert m.labels.shape == (n,) and set(np.unique(m.labels).tolist()) <= {mmnav.FREE, mmnav.OBSTACLE}
    assert m.normals.shape == (n, 3) and np.isfinite(m.normals).all()
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-6)
    assert m.slope.shape == (n,) and ((m.slope >= 0) & (m.slope <= math.pi / 2 + 1e-9)).all()
    # Point bookkeeping: every input row is accounted for by exactly one stage.
    assert m.num_nonfinite_dropped + m.num_height_filtered <= num_input
    assert m.num_after_downsample <= num_input - m.num_nonfinite_dropped - m.num_height_filtered
    assert n == m.num_after_downsample - m.num_outliers_dropped
    g = m.grid
    levels = g.num_levels
    start = np.asarray(g.cell_start)
    assert g.nx >= 1 and g.ny >= 1 and start.shape == (g.nx * g.ny + 1,)
    assert start[0] == 0 and start[-1] == levels and (np.diff(start) >= 0).all()
    assert ((m.point_level >= 0) & (m.point_level < levels)).all()
    cell = np.asarray(g.cell)
    assert (np.repeat(np.arange(g.nx * g.ny), np.diff(start)) == cell).all()
    assert np.isfinite(g.elevation).all() and (g.elevation >= g.bottom - 1e-9).all()


def check_graph(graph: planning.TraversabilityGraph) -> None:
    v = graph.num_vertices
    pos, nb = graph.positions, graph.neighbors
    assert pos.shape == (v, 3) and np.isfinite(pos).all()
    assert nb.shape[0] == v and nb.shape[1] in (8, 26)
    assert ((nb >= -1) & (nb < v)).all()
    assert (nb != np.arange(v)[:, None]).all()  # no self loops
    assert np.isfinite(graph.cost).all() and (graph.cost >= 0).all()
    assert graph.num_edges == int((nb >= 0).sum())
    graph._core.check()  # the C++ invariant checker agrees


def check_plan(graph: planning.TraversabilityGraph, r: planning.PlanResult, cfg: planning.PlannerConfig) -> None:
    assert r.status in STATUSES
    assert r.message if r.status != "found" else True
    if r.status == "limit":
        assert r.expansions <= cfg.max_expansions
    if not r.found and not (r.status == "limit" and r.has_path):
        assert r.path.shape == (0, 3) or len(r.path) == 0
        return
    # "found", or "limit" with the best path so far: the same path properties, of the
    # search's own path (lattice_*) and of the smoothed one (docs/planner.md, "Smoothing").
    k = len(r.lattice_vertices)
    assert k >= 1 and r.lattice_path.shape == (k, 3) and r.lattice_headings.shape == (k,)
    assert np.array_equal(r.lattice_path, graph.positions[r.lattice_vertices])
    assert r.lattice_vertices[0] == r.start_vertex and r.lattice_vertices[-1] == r.goal_vertex
    assert r.start_distance <= cfg.snap_tolerance + 1e-12 and r.goal_distance <= cfg.snap_tolerance + 1e-12
    nb = graph.neighbors
    for a, b in zip(r.lattice_vertices[:-1], r.lattice_vertices[1:]):
        assert b in nb[a], f"path step {a} -> {b} is not an edge"
    assert np.array_equal(r.path[0], r.lattice_path[0]) and np.array_equal(r.path[-1], r.lattice_path[-1])
    if r.smoothing == "none":
        assert np.array_equal(r.path, r.lattice_path) and r.cost == r.lattice_cost
    else:
        pc = evaluate_path(graph, r.path, r.headings, config=cfg)
        lattice_length = float(np.linalg.norm(np.diff(r.lattice_path, axis=0), axis=1).sum())
        assert pc.collision_free and pc.length <= lattice_length + 1e-9, pc.message
    assert np.isfinite(r.cost) and r.cost >= 0 and np.isfinite(r.lattice_cost) and r.lattice_cost >= 0
    assert math.isclose(r.cost, r.cost_base + r.cost_heading + r.cost_slope, rel_tol=1e-9, abs_tol=1e-9)
    for h in (r.headings, r.lattice_headings):
        assert np.isfinite(h).all() and (np.abs(h) <= math.pi + 1e-12).all()
    assert r.expansions <= cfg.max_expansions


def _build(points: np.ndarray, robot: mmnav.RobotProfile) -> tuple[mmnav.TraversabilityMap | None, object]:
    try:
        return mmnav.build_map(points, robot), None
    except ValueError as exc:
        return None, exc


# ---------------------------------------------------------------- properties


@SETTINGS
@given(points=CLOUDS, aerial=st.booleans())
def test_build_map_and_graph_give_valid_results_or_value_errors(points: np.ndarray, aerial: bool) -> None:
    robot = X3 if aerial else ARTABAN
    m, err = _build(points, robot)
    note(f"{len(points)} points, robot {robot.name}, map error: {err}")
    event("map: ValueError" if m is None else "map: built")
    if m is None:
        assert str(err), "a ValueError must say what is wrong"
        return
    check_map(m, len(points))
    try:
        graph = planning.build_graph(m, robot)
    except ValueError as exc:
        event("graph: ValueError")
        assert str(exc)
        return
    event("graph: empty" if graph.num_vertices == 0 else "graph: built")
    check_graph(graph)


def _query(draw: st.DrawFn, graph: planning.TraversabilityGraph, m: mmnav.TraversabilityMap) -> np.ndarray:
    kind = draw(st.sampled_from(["vertex", "near_vertex", "obstacle", "far", "random"]))
    if kind in ("vertex", "near_vertex") and graph.num_vertices:
        p = graph.positions[draw(st.integers(0, graph.num_vertices - 1))].copy()
        if kind == "near_vertex":
            p += np.array(draw(st.tuples(*[st.floats(-0.6, 0.6)] * 3)))
        return p
    if kind == "obstacle" and len(m.obstacle_points):
        return m.obstacle_points[draw(st.integers(0, len(m.obstacle_points) - 1))].copy()
    if kind == "far":
        return np.array(draw(st.tuples(*[st.sampled_from([-1e12, -50.0, 50.0, 1e12])] * 3)))
    lo, hi = m.points.min(axis=0), m.points.max(axis=0)
    return lo + (hi - lo) * np.array(draw(st.tuples(*[st.floats(0, 1)] * 3)))


@SETTINGS
@given(data=st.data(), cloud=terrain(), dup=st.booleans())
def test_plan_returns_a_status_and_a_valid_path(data: st.DataObject, cloud: np.ndarray, dup: bool) -> None:
    pts = np.repeat(cloud, 2, axis=0) if dup else cloud
    m, _ = _build(pts, ARTABAN)
    assume(m is not None)
    graph = planning.build_graph(m, ARTABAN)
    check_graph(graph)
    start = _query(data.draw, graph, m)
    goal = start.copy() if data.draw(st.booleans()) and data.draw(st.booleans()) else _query(data.draw, graph, m)
    heading = data.draw(st.none() | st.floats(-10.0, 10.0))  # any finite angle: wrapped by the planner
    goal_heading = data.draw(st.none() | st.floats(-math.pi, math.pi))
    mode = data.draw(st.sampled_from(["soft", "hard", "ignore"]))
    cfg = planning.PlannerConfig(goal_heading_mode=mode, smoothing=data.draw(st.sampled_from(["arcs", "none"])))
    results = {}
    for algorithm in ("heading_astar", "dijkstra", "astar"):
        r = planning.plan(graph, start, goal, start_heading=heading, goal_heading=goal_heading,
                          algorithm=algorithm, config=cfg)
        note(f"{algorithm}: {r.status} {r.message} cost {r.cost}")
        check_plan(graph, r, cfg)
        results[algorithm] = r
        event(f"{algorithm}: {r.status}")
    # Same state space and costs: heading A* (admissible heuristic) and Dijkstra agree on
    # the outcome and the optimal cost.  The vertex-only A* ignores turning (heading A*
    # also needs the footprint free through each turn), so every heading path is one of
    # its candidates: it finds a path whenever heading A* does, and its own objective
    # (base + slope terms) is no larger.
    ha, dj, va = results["heading_astar"], results["dijkstra"], results["astar"]
    assert ha.status == dj.status
    if ha.found:
        assert math.isclose(ha.lattice_cost, dj.lattice_cost, rel_tol=1e-9, abs_tol=1e-9)
        if mode == "ignore" or goal_heading is None:
            assert va.found
            if cfg.smoothing == "none":  # the breakdown is then the search's own
                assert va.cost_base + va.cost_slope <= ha.cost_base + ha.cost_slope + 1e-9 * (1 + ha.cost)
    # Snapping is a pure function of the query: an invalid endpoint is reported as such.
    if ha.status == "start_invalid":
        assert ha.start_distance > cfg.snap_tolerance or heading is not None


@SETTINGS
@given(cloud=terrain(), max_expansions=st.integers(1, 50), data=st.data())
def test_expansion_limit_is_honoured(cloud: np.ndarray, max_expansions: int, data: st.DataObject) -> None:
    m, _ = _build(cloud, ARTABAN)
    assume(m is not None)
    graph = planning.build_graph(m, ARTABAN)
    assume(graph.num_vertices >= 2)
    i, j = data.draw(st.integers(0, graph.num_vertices - 1)), data.draw(st.integers(0, graph.num_vertices - 1))
    cfg = planning.PlannerConfig(max_expansions=max_expansions)
    for algorithm in ("heading_astar", "dijkstra", "astar"):
        r = planning.plan(graph, graph.positions[i], graph.positions[j], algorithm=algorithm, config=cfg)
        check_plan(graph, r, cfg)
        assert r.expansions <= max_expansions
        if r.status == "limit":
            assert r.expansions == max_expansions


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_queries_are_value_errors(bad: float) -> None:
    xs = np.arange(0, 2, 0.05)
    gx, gy = np.meshgrid(xs, xs)
    m = mmnav.build_map(np.column_stack([gx.ravel(), gy.ravel(), 0 * gx.ravel()]), ARTABAN)
    graph = planning.build_graph(m, ARTABAN)
    ok = graph.positions[0]
    for start, goal in (([bad, 0, 0], ok), (ok, [0, bad, 0])):
        with pytest.raises(ValueError, match=r"(start|goal) must be finite"):
            planning.plan(graph, start, goal)
    with pytest.raises(ValueError, match=r"start_heading must be finite"):
        planning.plan(graph, ok, ok, start_heading=bad)


@pytest.fixture(scope="module")
def graph_file_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    xs = np.arange(0, 1.5, 0.05)
    gx, gy = np.meshgrid(xs, xs)
    cloud = np.column_stack([gx.ravel(), gy.ravel(), 0.2 * gx.ravel()])
    graph = planning.build_graph(mmnav.build_map(cloud, ARTABAN), ARTABAN)
    path = tmp_path_factory.mktemp("graph") / "g.graph"
    graph.save(path)
    return path.read_bytes()


@SETTINGS
@given(data=st.data())
def test_corrupt_graph_files_give_value_errors_or_valid_graphs(
        data: st.DataObject, graph_file_bytes: bytes, tmp_path_factory: pytest.TempPathFactory) -> None:
    raw = bytearray(graph_file_bytes)
    mode = data.draw(st.sampled_from(["flip", "truncate", "extend", "splice"]))
    if mode == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    elif mode == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif mode == "extend":
        raw += data.draw(st.binary(min_size=1, max_size=64))
    else:
        i = data.draw(st.integers(0, len(raw)))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=64))
    path = tmp_path_factory.mktemp("bad") / "bad.graph"
    path.write_bytes(bytes(raw))
    try:
        g = planning.TraversabilityGraph.load(path)
    except ValueError as exc:
        assert "bad.graph" in str(exc)
        return
    check_graph(g)  # only an unchanged payload may load (the checksum guards the rest)

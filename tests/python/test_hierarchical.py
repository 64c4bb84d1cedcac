"""Hierarchical planning (issue 14, item 2): ``plan(..., hierarchical=True)``
against the flat search on the same graph, the coarse graph cache, a graph
of a TiledMap, the fallback, determinism and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mmnav
from mmnav.planning import build_graph, heightmap_to_map, plan

RES = 0.1


def _robot() -> mmnav.RobotProfile:
    return mmnav.RobotProfile(length=0.3, width=0.15, height=0.5, max_step=0.12)


def _field(seed: int, side: float = 24.0, boxes: int = 80) -> mmnav.TraversabilityGraph:
    """Gentle hills with random square obstacle cells (0.3-1.5 m)."""
    rng = np.random.default_rng(seed)
    n = int(round(side / RES))
    x = (np.arange(n) + 0.5) * RES
    X, Y = np.meshgrid(x, x)
    z = 0.3 * np.sin(X / 4.0) * np.cos(Y / 5.0)
    obs = np.zeros((n, n), dtype=bool)
    for _ in range(boxes):
        cx, cy = rng.uniform(1.0, side - 1.0, 2)
        s = rng.uniform(0.3, 1.5)
        obs[int((cy - s / 2) / RES):int((cy + s / 2) / RES), int((cx - s / 2) / RES):int((cx + s / 2) / RES)] = True
    return build_graph(heightmap_to_map(z, resolution=RES, obstacle=obs), _robot())


def _walls(segments: list[tuple[float, float, float, float]]) -> np.ndarray:
    pts = []
    for xa, ya, xb, yb in segments:
        n = max(1, int(math.ceil(math.hypot(xb - xa, yb - ya) / 0.05)))
        for t in np.linspace(0.0, 1.0, n + 1):
            for zz in np.arange(0.0, 1.01, 0.1):
                pts.append((xa + (xb - xa) * t, ya + (yb - ya) * t, zz))
    return np.array(pts)


def _config(mode: str = "on", block: int = 8, corridor: int = 2) -> mmnav.PlannerConfig:
    return mmnav.PlannerConfig(hierarchical=mode, hierarchical_block=block, hierarchical_corridor=corridor,
                               smoothing="none")


def _check_against_flat(g: mmnav.TraversabilityGraph, queries: int, seed: int, cfg: mmnav.PlannerConfig) -> int:
    rng = np.random.default_rng(seed)
    pos = g.positions
    found = 0
    for q in range(queries):
        s, t = pos[rng.integers(len(pos))], pos[rng.integers(len(pos))]
        hs = float(rng.uniform(-math.pi, math.pi))
        flat = plan(g, s, t, start_heading=hs, config=cfg, hierarchical=False)
        hier = plan(g, s, t, start_heading=hs, config=cfg)
        assert not flat.hierarchical and hier.hierarchical
        assert hier.status == flat.status, q
        if not flat.found:
            continue
        found += 1
        assert hier.cost <= 1.02 * flat.cost + 1e-9, q
        assert hier.cost >= flat.cost * (1 - 1e-9) - 1e-9, q  # the flat search is optimal
        ev = mmnav.evaluate_path(g, hier.path, hier.headings, config=cfg)
        assert ev.collision_free, (q, ev.message)
        assert ev.total == pytest.approx(hier.cost, rel=1e-6, abs=1e-6)
    return found


def test_within_two_percent_of_flat_on_obstacle_fields():
    for seed in (11, 12):
        g = _field(seed)
        assert _check_against_flat(g, 15, seed, _config(block=8, corridor=2)) >= 8


def test_maze_route_inside_the_corridor():
    # Walls across x every 4 m with a 1.5 m gap at alternating ends: bottom to top snakes.
    segs = [(0.0, 4.0 * i, 22.5, 4.0 * i) if i % 2 else (1.5, 4.0 * i, 24.0, 4.0 * i) for i in range(1, 6)]
    z = np.zeros((240, 240))
    g = build_graph(heightmap_to_map(z, resolution=RES, obstacle_points=_walls(segs)), _robot())
    cfg = _config(block=8, corridor=1)
    flat = plan(g, (12.0, 1.0, 0.0), (12.0, 23.0, 0.0), config=cfg, hierarchical=False)
    hier = plan(g, (12.0, 1.0, 0.0), (12.0, 23.0, 0.0), config=cfg)
    assert flat.found and hier.found and not hier.hierarchical_fallback
    assert hier.cost <= 1.02 * flat.cost
    assert hier.corridor_vertices < g.num_vertices
    assert hier.expansions < flat.expansions
    assert _check_against_flat(g, 10, 3, cfg) >= 5


def test_coarse_graph_is_built_once_per_graph_and_block():
    g = _field(13, side=12.0, boxes=20)
    c = g.coarse_graph(8)
    assert g.coarse_graph(8) is c
    assert g.coarse_graph(4) is not c
    assert c.matches(g._core) and c.block == 8 and c.build_time_s >= 0.0
    f2c = np.asarray(c.fine_to_coarse)
    assert f2c.shape == (g.num_vertices,) and f2c.min() >= 0 and f2c.max() == c.num_vertices - 1


def test_no_path_is_proven_on_the_whole_graph():
    # A wall across a 4 m room in one 40-cell block: no coarse route, the
    # fallback searches the whole graph, and both say no_path.
    g = build_graph(heightmap_to_map(np.zeros((40, 40)), resolution=RES, obstacle_points=_walls([(2.0, 0.0, 2.0, 4.0)])),
                    _robot())
    cfg = _config(block=40, corridor=0)
    flat = plan(g, (1.0, 2.0, 0.0), (3.0, 2.0, 0.0), config=cfg, hierarchical=False)
    hier = plan(g, (1.0, 2.0, 0.0), (3.0, 2.0, 0.0), config=cfg)
    assert flat.status == hier.status == "no_path"
    assert hier.hierarchical and hier.hierarchical_fallback


def test_narrow_corridors_keep_the_flat_status():
    # A wall with two doors; narrow corridors (down to one-cell blocks, r = 0) and start headings that
    # point away from the goal: the status is the flat one, the cost never below it, and where the
    # query fell back its answer is the whole graph's exactly.
    segs = [(10.0, 0.0, 10.0, 9.5), (10.0, 10.5, 10.0, 17.0), (10.0, 19.0, 10.0, 20.0)]
    g = build_graph(heightmap_to_map(np.zeros((200, 200)), resolution=RES, obstacle_points=_walls(segs)), _robot())
    for block, corridor in ((1, 0), (2, 0), (4, 0), (8, 1)):
        cfg = _config(block=block, corridor=corridor)
        for s, t, hs in (((5.0, 10.0, 0.0), (15.0, 10.0, 0.0), math.pi), ((5.0, 3.0, 0.0), (15.0, 18.0, 0.0), -2.0)):
            flat = plan(g, s, t, start_heading=hs, config=cfg, hierarchical=False)
            hier = plan(g, s, t, start_heading=hs, config=cfg)
            assert hier.status == flat.status == "found"
            assert hier.cost >= flat.cost * (1 - 1e-12)
            if hier.hierarchical_fallback:  # the answer is then the whole graph's, exactly
                assert hier.cost == pytest.approx(flat.cost, rel=1e-12)
                np.testing.assert_array_equal(hier.path, flat.path)


def test_plans_on_the_graph_of_a_tiled_map():
    scene = mmnav.scenes.flat_boxes(seed=4)
    tiled = mmnav.build_map_tiled(scene.points, "artaban", tile_size=4.0)
    assert len(tiled.tiles) > 1
    g = build_graph(tiled, "artaban")
    assert _check_against_flat(g, 10, 5, _config(block=8, corridor=3)) >= 3


def test_deterministic():
    g = _field(14, side=16.0, boxes=40)
    cfg = _config()
    a = plan(g, (1.0, 1.0, 0.0), (15.0, 14.0, 0.0), start_heading=0.4, config=cfg)
    b = plan(g, (1.0, 1.0, 0.0), (15.0, 14.0, 0.0), start_heading=0.4, config=cfg)
    fresh = build_graph(heightmap_to_map(np.zeros((10, 10)), resolution=RES), _robot())  # another graph between
    plan(fresh, (0.2, 0.2, 0.0), (0.8, 0.8, 0.0), config=cfg)
    c = plan(g._core, (1.0, 1.0, 0.0), (15.0, 14.0, 0.0), start_heading=0.4, config=cfg)  # core graph: no cache
    assert a.found
    for r in (b, c):
        np.testing.assert_array_equal(a.path, r.path)
        assert a.cost == r.cost and a.expansions == r.expansions and a.corridor_vertices == r.corridor_vertices


def test_auto_keeps_small_maps_flat():
    g = _field(15, side=16.0, boxes=10)
    r = plan(g, (1.0, 1.0, 0.0), (15.0, 15.0, 0.0))
    assert not r.hierarchical  # default "auto": the graph is far below the threshold
    cfg = mmnav.PlannerConfig(hierarchical_min_vertices=0, hierarchical_min_distance=5.0)
    assert plan(g, (1.0, 1.0, 0.0), (15.0, 15.0, 0.0), config=cfg).hierarchical
    assert not plan(g, (1.0, 1.0, 0.0), (3.0, 3.0, 0.0), config=cfg).hierarchical
    assert plan(g, (1.0, 1.0, 0.0), (3.0, 3.0, 0.0), config=cfg, hierarchical=True).hierarchical


@pytest.mark.parametrize("kwargs, match", [
    (dict(hierarchical="sometimes"), "planner.hierarchical"),
    (dict(hierarchical=2), "hierarchical"),
    (dict(config=mmnav.PlannerConfig(hierarchical_block=0)), "planner.hierarchical_block"),
    (dict(config=mmnav.PlannerConfig(hierarchical_corridor=-1)), "planner.hierarchical_corridor"),
    (dict(config=mmnav.PlannerConfig(hierarchical_min_distance=-1.0)), "planner.hierarchical_min_distance"),
    (dict(config=mmnav.PlannerConfig(hierarchical_min_vertices=-5)), "planner.hierarchical_min_vertices"),
    (dict(hierarchical=True, algorithm="ompl:rrtconnect"), "hierarchical"),
])
def test_bad_input(kwargs, match):
    g = _field(16, side=6.0, boxes=2)
    with pytest.raises(ValueError, match=match):
        plan(g, (1.0, 1.0, 0.0), (5.0, 5.0, 0.0), **kwargs)


def test_bad_block():
    g = _field(17, side=4.0, boxes=0)
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="block"):
            g.coarse_graph(bad)
    with pytest.raises(ValueError, match="block"):
        mmnav._core.build_coarse_graph(g._core, 0)

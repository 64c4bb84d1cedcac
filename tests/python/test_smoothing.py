"""plan()'s smoothing of the graph searches' path (docs/planner.md, "Smoothing").

On the built-in scenes (mmnav.scenes, and the simulation scenes mapped from
their simulated LiDAR survey): the smoothed ``path`` and the search's
``lattice_path`` both pass evaluate_path's footprint check, the smoothed one
is never longer, has the same endpoints, valid headings, less turning and
no more sharp heading changes, its z lies on the interpolated surface, and
``lattice_cost`` stays the search's optimum.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import mmnav
from mmnav import _core, scenes
from mmnav.evaluation import evaluate_path
from mmnav.planning import PlannerConfig, plan

SHARP = 0.3  # [rad] a heading change between two waypoints counts as sharp when larger


def _task(name: str) -> tuple[Any, np.ndarray, np.ndarray, float | None, float | None]:
    """(graph, start, goal, start heading, goal heading) of a built-in scene."""
    if name.startswith("sim:"):
        from mmnav.sim import lidar
        from mmnav.sim import scenes as sim_scenes

        sc = sim_scenes.make_scene(name[4:], 0)
        pts = lidar.scan_scene(sc).points
        g = mmnav.build_graph(mmnav.build_map(pts, sc.robot), sc.robot)
        return g, sc.start, sc.goal, sc.start_heading, sc.goal_heading
    if name == "terrain":
        ts = scenes.terrain(n_points=150_000, size=20.0, n_boxes=8, seed=1)
        g = mmnav.build_graph(mmnav.build_map(ts.points, "artaban"), "artaban")
        return g, np.array([-8.0, -8.0, 0.0]), np.array([8.0, 7.0, 0.0]), None, None
    sc = getattr(scenes, name)()
    g = mmnav.build_graph(mmnav.build_map(sc.points, "artaban"), "artaban")
    return g, sc.start, sc.goal, None, None


SCENES = ["doorway", "stairs", "ramp", "bridge", "terrain", "sim:doorway", "sim:corridor", "sim:slalom",
          "sim:multilevel", "sim:stairs"]
_CACHE: dict[str, Any] = {}


@pytest.fixture(params=SCENES)
def task(request: pytest.FixtureRequest) -> Any:
    name = request.param
    if name not in _CACHE:
        _CACHE[name] = _task(name)
    return (name, *_CACHE[name])


def _turning(h: np.ndarray) -> np.ndarray:
    return np.abs((np.diff(h) + math.pi) % (2 * math.pi) - math.pi)


def _snap_to_surface(g: Any, r: Any) -> np.ndarray:
    """Largest |z - surface_height(x, y)| [m] over the inner waypoints."""
    inner = r.path[1:-1]
    return np.array([abs(p[2] - _core.surface_height(g._core, p[0], p[1], p[2])) for p in inner])


def test_smoothed_path_keeps_every_property_on_the_built_in_scenes(task: Any) -> None:
    name, g, s, t, hs, hg = task
    for mode in ("shortcut", "arcs"):
        cfg = PlannerConfig(smoothing=mode)
        r = plan(g, s, t, start_heading=hs, goal_heading=hg, config=cfg)
        if name.startswith("terrain") and not r.found:
            pytest.skip(f"{name}: {r.status}")
        assert r.found, (name, r.message)
        e = evaluate_path(g, r.path, r.headings, config=cfg, goal_heading=hg)
        el = evaluate_path(g, r.lattice_path, r.lattice_headings, config=cfg, goal_heading=hg)
        assert e.collision_free, (name, mode, e.message)
        assert el.collision_free, (name, mode, el.message)
        assert e.length <= el.length + 1e-9, (name, mode)
        np.testing.assert_array_equal(r.path[0], r.lattice_path[0])
        np.testing.assert_array_equal(r.path[-1], r.lattice_path[-1])
        assert r.cost == pytest.approx(e.total, rel=1e-9, abs=1e-12)
        assert np.all(np.isfinite(r.headings)) and np.all(r.headings > -math.pi) and np.all(r.headings <= math.pi)
        assert r.headings[0] == r.lattice_headings[0]
        assert e.total_turning <= el.total_turning + 1e-9, (name, mode)
        assert np.all(r.vertices >= 0) and not np.isnan(r.clearance).any()  # inf: beyond the search radius
        if mode == "arcs":
            # fewer sharp heading changes (> SHARP between waypoints): the arcs spread the turns
            sharp = int((_turning(r.headings) > SHARP).sum())
            lattice_sharp = int((_turning(r.lattice_headings) > SHARP).sum())
            assert sharp <= lattice_sharp, (name, sharp, lattice_sharp)
        if r.smoothing != "none":
            assert _snap_to_surface(g, r).max(initial=0.0) < 1e-9, (name, mode)
        base = plan(g, s, t, start_heading=hs, goal_heading=hg, config=PlannerConfig(smoothing="none"))
        assert r.lattice_cost == base.cost and np.array_equal(r.lattice_path, base.path)


def test_smoothing_shortens_and_straightens_the_doorway_path() -> None:
    g, s, t, _, _ = _CACHE.get("doorway") or _task("doorway")
    lattice = plan(g, s, t, config=PlannerConfig(smoothing="none"))
    for mode in ("shortcut", "arcs"):
        r = plan(g, s, t, config=PlannerConfig(smoothing=mode))
        assert r.smoothing == mode
        assert r.length < lattice.length - 0.05
        assert r.total_turning < 0.7 * lattice.total_turning
    again = plan(g, s, t)
    np.testing.assert_array_equal(again.path, plan(g, s, t).path)  # deterministic


def test_none_returns_the_lattice_path_and_the_search_cost() -> None:
    g, s, t, _, _ = _CACHE.get("doorway") or _task("doorway")
    r = plan(g, s, t, config=PlannerConfig(smoothing="none"))
    assert r.smoothing == "none" and r.smoothing_time_s == 0.0
    np.testing.assert_array_equal(r.path, r.lattice_path)
    np.testing.assert_array_equal(r.headings, r.lattice_headings)
    np.testing.assert_array_equal(r.vertices, r.lattice_vertices)
    assert r.cost == r.lattice_cost
    d = plan(g, s, t, algorithm="dijkstra")
    assert d.lattice_cost == pytest.approx(r.lattice_cost, rel=1e-9)  # the optimum, smoothed or not


def test_the_smoothed_z_is_continuous_where_the_lattice_z_steps() -> None:
    """On the scanned doorway floor the lattice path's z is a staircase of
    vertex elevations; the surface under the smoothed path is continuous:
    sampled every 1 cm it moves far less per sample than the lattice z per waypoint."""
    g, s, t, hs, hg = _CACHE.get("sim:doorway") or _task("sim:doorway")
    r = plan(g, s, t, start_heading=hs, goal_heading=hg)
    lattice_jump = np.abs(np.diff(r.lattice_path[:, 2])).max()
    assert lattice_jump > 1e-3
    z = []
    for a, b in zip(r.path[:-1], r.path[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b[:2] - a[:2]) / 0.01)))
        for k in range(n):
            p = a + (b - a) * k / n
            z.append(_core.surface_height(g._core, p[0], p[1], p[2]))
    assert np.abs(np.diff(z)).max() < 0.25 * lattice_jump


def test_bad_smoothing_values_are_refused() -> None:
    with pytest.raises(ValueError, match=r"planner.smoothing must be one of 'arcs', 'shortcut', 'none', got 'spline'"):
        PlannerConfig(smoothing="spline").validate()  # type: ignore[arg-type]
    g, s, t, _, _ = _CACHE.get("doorway") or _task("doorway")
    with pytest.raises(ValueError, match="planner.smoothing"):
        plan(g, s, t, config=PlannerConfig(smoothing="Arcs"))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="smoothing"):
        PlannerConfig(smoothing=1)  # type: ignore[arg-type]
    assert PlannerConfig().smoothing == "arcs"
    assert PlannerConfig.from_dict({"smoothing": "none"}).smoothing == "none"


def test_ompl_results_carry_their_own_path_as_the_lattice_path() -> None:
    g, s, t, _, _ = _CACHE.get("doorway") or _task("doorway")
    r = plan(g, s, t, algorithm="ompl:rrtconnect", config=mmnav.OmplConfig(budget=2.0, seed=1))
    assert r.smoothing == "none"
    np.testing.assert_array_equal(r.lattice_path, r.path)
    assert r.lattice_cost == r.cost

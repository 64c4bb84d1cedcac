"""mmnav.OnlinePlanner from Python: replan equals a fresh build_graph + plan on the same map, the
triggers, the defaults mirrored from C++, and bad input refused with ValueError."""

from __future__ import annotations

import numpy as np
import pytest

import mmnav


def floor(rng: np.random.Generator, boxes: list[tuple[float, float, float, float, float]], centre=(0.0, 0.0),
          radius: float = 100.0, density: float = 800.0) -> np.ndarray:
    """Floor [-5, 5] x [-3, 3] m with boxes (x0, x1, y0, y1, height), points within `radius` of `centre`."""
    n = int(60 * density)
    p = np.c_[rng.uniform(-5, 5, n), rng.uniform(-3, 3, n), np.zeros(n)]
    keep = np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1]) <= radius
    parts = []
    for x0, x1, y0, y1, h in boxes:
        keep &= ~((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1))
        m = int((x1 - x0) * (y1 - y0) * density)
        parts.append(np.c_[rng.uniform(x0, x1, m), rng.uniform(y0, y1, m), np.full(m, h)])
        for t in np.linspace(0, 1, 40):
            for z in np.linspace(0, h, 8):
                parts.append(np.array([[x0 + t * (x1 - x0), y0, z], [x0 + t * (x1 - x0), y1, z],
                                       [x0, y0 + t * (y1 - y0), z], [x1, y0 + t * (y1 - y0), z]]))
    return np.ascontiguousarray(np.vstack([p[keep], *parts]))


def pose(x: float, y: float, z: float) -> np.ndarray:
    return np.array([x, y, z, 1.0, 0.0, 0.0, 0.0])


def test_replan_equals_a_fresh_build_and_plan_and_a_new_box_blocks_the_path() -> None:
    rng = np.random.default_rng(3)
    op = mmnav.OnlinePlanner("artaban")
    op.insert_prior(floor(rng, []))
    start = np.array([-4.0, 0.0, 0.0])
    op.set_goal([4.0, 0.0, 0.0])
    assert op.needs_replan(start) == "new_goal"
    first = op.replan(start, 0.0)
    assert first.found, first.message
    assert op.needs_replan(start) == "none"
    assert op.replan_reason(start) is None
    box = (0.0, 0.8, -1.0, 1.0, 0.6)
    op.insert(floor(rng, [box], centre=(-1.0, 0.0), radius=3.0), pose(-1.0, 0.0, 1.0), stamp=1.0)
    st = op.update_graph()
    assert st.updated and not st.full_rebuild and st.num_cells_changed > 0
    assert st.num_vertices_recomputed < st.num_vertices
    assert op.path_blocked(20.0, start)
    assert op.needs_replan([-2.0, 0.0, 0.0]) == "blocked"
    second = op.replan(start, 0.0)
    assert not op.last_update.updated  # the graph was up to date already
    assert 0.0 < op.last_plan_time < 60.0 and op.last_graph_time > 0.0
    assert second.found and second.cost > first.cost
    fresh = mmnav.plan(mmnav.build_graph(op.map(), "artaban"), start, [4.0, 0.0, 0.0], start_heading=0.0)
    assert fresh.status == second.status
    assert second.cost == pytest.approx(fresh.cost, rel=1e-9)
    assert mmnav.evaluate_path(op.graph(), second.path, second.headings).collision_free
    assert op.current_plan is second and op.last_plan is second
    assert op.graph().num_vertices == st.num_vertices
    assert op.needs_replan([-4.0, 2.0, 0.0]) == "strayed"


def test_goal_off_the_map_is_a_status() -> None:
    rng = np.random.default_rng(4)
    op = mmnav.OnlinePlanner("artaban")
    op.set_goal([2.0, 0.0, 0.0])
    assert op.replan([-2.0, 0.0, 0.0]).status == "start_invalid"  # nothing mapped yet
    op.insert(floor(rng, []), pose(0.0, 0.0, 1.0))
    op.set_goal([50.0, 0.0, 0.0])
    r = op.replan([-2.0, 0.0, 0.0])
    assert r.status == "goal_invalid" and "goal" in r.message
    assert op.current_plan is None


def test_config_mirrors_the_core_defaults_and_validates() -> None:
    core = mmnav._core.OnlinePlannerConfig()
    cfg = mmnav.OnlinePlannerConfig()
    assert (cfg.horizon, cfg.stray_tolerance) == (core.horizon, core.stray_tolerance)
    with pytest.raises(ValueError, match="stray_tolerance"):
        mmnav.OnlinePlannerConfig(stray_tolerance=0.0).validate()
    with pytest.raises(ValueError, match="horizon"):
        mmnav.OnlinePlanner("artaban", config=mmnav.OnlinePlannerConfig(horizon=-1.0))
    with pytest.raises(ValueError, match="horizon"):
        mmnav.OnlinePlannerConfig(horizon="far")  # type: ignore[arg-type]


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="algorithm"):
        mmnav.OnlinePlanner("artaban", algorithm="no_such_planner")
    with pytest.raises(ValueError, match="graph_config"):
        mmnav.OnlinePlanner("artaban", graph_config=mmnav.PlannerConfig())  # type: ignore[arg-type]
    op = mmnav.OnlinePlanner("artaban")
    with pytest.raises(ValueError, match="goal"):
        op.replan([0.0, 0.0, 0.0])  # no goal yet
    with pytest.raises(ValueError, match="goal"):
        op.set_goal([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="goal"):
        op.set_goal([1.0, 0.0])
    op.set_goal([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="start"):
        op.replan([np.inf, 0.0, 0.0])
    with pytest.raises(ValueError, match="horizon"):
        op.path_blocked(-1.0)
    with pytest.raises(ValueError, match="position"):
        op.needs_replan([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="points"):
        op.insert(np.zeros((4, 2)), pose(0, 0, 1))
    with pytest.raises(ValueError, match="dtype"):
        op.insert(np.zeros((4, 3), np.float32), pose(0, 0, 1))
    with pytest.raises(ValueError, match="sensor_pose"):
        op.insert(np.zeros((4, 3)), np.zeros(5))
    with pytest.raises(ValueError):
        op.insert(np.zeros((4, 3)), pose(np.nan, 0, 1))
    op.insert(np.zeros((3, 3)), pose(0, 0, 1), stamp=2.0)
    with pytest.raises(ValueError, match="stamp"):
        op.insert(np.zeros((3, 3)), pose(0, 0, 1), stamp=1.0)
    assert op.insert(np.zeros((0, 3)), pose(0, 0, 1)).num_points == 0
    with pytest.raises(ValueError, match="prior"):
        op.insert_prior("cloud.pcd")

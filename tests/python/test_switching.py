"""The footprint guard of the multi-model switching (docs/controller.md, "Footprint guard")."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mmnav
from mmnav import scenes, switching
from mmnav.controller import ControllerConfig, ReferencePath
from mmnav.robot import as_robot
from mmnav.trajectory import rollout

ARTABAN = as_robot("artaban")


def _brute_force_collides(points: np.ndarray, fp: switching.ObstacleFootprint, x: float, y: float, z: float,
                          yaw: float) -> bool:
    lo, hi = z + fp.band[0], z + fp.band[1]
    c, s = math.cos(yaw), math.sin(yaw)
    for px, py, pz in points:
        bx = max(abs(c * (px - x) + s * (py - y)) - fp.half_length, 0.0)
        by = max(abs(-s * (px - x) + c * (py - y)) - fp.half_width, 0.0)
        bz = max(lo - pz, pz - hi, 0.0)
        if bx * bx + by * by + bz * bz <= fp.margin * fp.margin:
            return True
    return False


def test_footprint_test_matches_brute_force_at_random_poses() -> None:
    rng = np.random.default_rng(7)
    points = np.column_stack([rng.uniform(-3, 3, 400), rng.uniform(-3, 3, 400), rng.uniform(-0.2, 0.8, 400)])
    fp = switching.ObstacleFootprint(points, ARTABAN, margin=0.05, band=(0.1, 0.6))
    for _ in range(400):
        x, y, z, yaw = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-0.1, 0.1), rng.uniform(-math.pi, math.pi)
        assert fp.collides(x, y, z, yaw) == _brute_force_collides(points, fp, x, y, z, yaw)


def test_footprint_test_agrees_with_the_graphs_fcl_check_at_vertices() -> None:
    sc = scenes.doorway()
    graph = mmnav.build_graph(mmnav.build_map(sc.points, ARTABAN), ARTABAN)
    fp = switching.ObstacleFootprint.from_graph(graph, ARTABAN)
    rng = np.random.default_rng(3)
    near = np.flatnonzero(np.asarray(graph.clearance) < ARTABAN.circumscribed_radius)
    agree = 0
    trials = 300
    for v in rng.choice(near, trials):
        heading = float(rng.uniform(-math.pi, math.pi))
        x, y, z = (float(c) for c in graph.positions[v])
        agree += fp.collides(x, y, z, heading) == (not graph.footprint_free(int(v), heading))
    assert agree >= trials - 3  # borderline poses only (FCL's tolerance)


def test_bad_footprint_input_raises() -> None:
    with pytest.raises(ValueError, match="margin"):
        switching.ObstacleFootprint(np.zeros((1, 3)), ARTABAN, margin=-0.1, band=(0.0, 1.0))
    with pytest.raises(ValueError, match="finite"):
        switching.ObstacleFootprint(np.array([[0.0, np.nan, 0.0]]), ARTABAN, margin=0.1, band=(0.0, 1.0))


def _l_path(step: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """A lattice L: 2 m east, then 2 m north, with the arrival headings."""
    east = [(k * step, 0.0, 0.0) for k in range(21)]
    north = [(2.0, k * step, 0.0) for k in range(1, 21)]
    pts = np.array(east + north)
    head = np.array([0.0] * 21 + [math.pi / 2] * 20)
    return pts, head


def _deviation(traj: mmnav.Trajectory, pts: np.ndarray) -> float:
    """Largest distance [m] of the trajectory from the polyline ``pts``."""
    a, b = pts[:-1, :2], pts[1:, :2]
    worst = 0.0
    for p in traj.position[:, :2]:
        u = b - a
        t = np.clip(((p - a) * u).sum(1) / np.maximum((u * u).sum(1), 1e-12), 0, 1)
        worst = max(worst, float(np.min(np.linalg.norm(a + t[:, None] * u - p, axis=1))))
    return worst


def test_guarded_law_follows_the_polyline_and_turns_in_place() -> None:
    pts, head = _l_path()
    guarded = ReferencePath(pts, head, guard=[(0.0, 10.0)], exact_turns=[(0.0, 10.0)])
    traj = rollout(guarded, ARTABAN)
    assert traj.status == "goal_reached"
    assert set(traj.model) == {"omni"}
    assert _deviation(traj, pts) < 0.03
    turning = np.abs(np.diff(np.unwrap(traj.yaw))) / traj.dt > 0.3
    corner = np.linalg.norm(traj.position[1:, :2] - [2.0, 0.0], axis=1)
    assert turning.any() and corner[turning].max() < 0.15  # the yaw changes at the corner only
    free = rollout(ReferencePath(pts, head, guard=[]), ARTABAN)
    assert _deviation(free, pts) > 2 * _deviation(traj, pts)  # pure pursuit cuts the corner
    speed = np.linalg.norm(traj.world_velocity[:-1, :2], axis=1)
    assert speed[corner < 0.02].min() < 0.06  # it stops at the vertex to turn
    without_blend = rollout(ReferencePath(pts, head, guard=[(0.0, 10.0)]), ARTABAN,
                            config=ControllerConfig(guard_turn_blend=0.0))
    assert np.array_equal(without_blend.yaw, traj.yaw)  # b_g = 0 turns in place everywhere


def _heading_reference(s: float, turns: list[tuple[float, float]], h0: float, blend: float) -> float:
    """ψ*(s): the planned heading step function averaged over [s - b_g, s + b_g] (numerically)."""
    grid = np.linspace(s - blend, s + blend, 20001)
    return h0 + sum(d * float(np.mean(grid >= si)) for si, d in turns)


def test_guarded_law_spreads_each_turn_over_the_blend_and_keeps_moving() -> None:
    """Outside exact-turn intervals the heading reference is the plan's heading averaged over
    ±b_g of arc length (each turn a linear ramp centred on its vertex); the robot tracks it at the
    yaw-rate bound ρ ω_max / |dψ*/ds| instead of stopping, so the corner costs less time."""
    pts, head = _l_path()
    blend = 0.3
    cfg = ControllerConfig(guard_turn_blend=blend)
    spread = ReferencePath(pts, head, guard=[(0.0, 10.0)])
    traj = rollout(spread, ARTABAN, config=cfg)
    exact = rollout(ReferencePath(pts, head, guard=[(0.0, 10.0)], exact_turns=[(0.0, 10.0)]), ARTABAN, config=cfg)
    assert traj.status == "goal_reached" and set(traj.model) == {"omni"}
    speed = np.linalg.norm(traj.world_velocity[:-1, :2], axis=1)
    assert speed[20:-20].min() > 0.25  # no stop at the vertex
    assert traj.t[-1] < exact.t[-1] - 0.5
    ctrl = mmnav.MultiModelPurePursuit(ARTABAN, cfg)
    ctrl.set_path(spread)
    turns = [(2.0, math.pi / 2)]
    for k in range(0, len(traj.t), 5):
        s = float(traj.progress[k])
        want = _heading_reference(s, turns, 0.0, blend)
        if abs(s - 2.0) > blend:
            assert want in (0.0, math.pi / 2)
        assert abs(mmnav.controller.wrap_angle(want - traj.yaw[k])) < 0.2  # tracked with a small lag
        assert 1.7 - 0.05 <= s <= 2.3 + 0.05 or np.abs(traj.yaw_rate[k]) < 0.05  # turning only on the ramp
    rate = ARTABAN.max_yaw_rate * 0.8 / ((math.pi / 2) / (2 * blend))  # ρ ω_max / |g| on the ramp
    on_ramp = (traj.progress[:-1] > 1.75) & (traj.progress[:-1] < 2.25)
    assert speed[on_ramp].max() <= rate + 0.03  # and the k_v correction at the vertex
    assert np.abs(traj.yaw_rate).max() <= ARTABAN.max_yaw_rate + 1e-12


def test_empty_guard_is_exactly_the_unguarded_controller() -> None:
    pts, head = _l_path()
    clearance = np.full(len(pts), 0.3)  # tight everywhere: the fallback rule would guard all of it
    a = rollout(ReferencePath(pts, head, clearance=clearance, guard=[]), ARTABAN)
    b = rollout(ReferencePath(pts, head, clearance=clearance), ARTABAN, config=ControllerConfig(footprint_guard=False))
    assert np.array_equal(a.position, b.position) and np.array_equal(a.yaw, b.yaw)
    assert list(a.model) == list(b.model)


def test_clearance_fallback_guards_tight_paths_only() -> None:
    pts, head = _l_path()
    tight = rollout(ReferencePath(pts, head, clearance=np.full(len(pts), 0.3)), ARTABAN)
    assert set(tight.model) == {"omni"} and _deviation(tight, pts) < 0.03
    wide = rollout(ReferencePath(pts, head, clearance=np.full(len(pts), 2.0)), ARTABAN)
    plain = rollout(ReferencePath(pts, head), ARTABAN, config=ControllerConfig(footprint_guard=False))
    assert np.array_equal(wide.position, plain.position)


def test_guard_intervals_make_the_kinematic_rollout_clear_of_obstacles() -> None:
    sc = scenes.doorway()
    graph = mmnav.build_graph(mmnav.build_map(sc.points, ARTABAN), ARTABAN)
    plan = mmnav.plan(graph, sc.start, sc.goal)
    assert plan.found
    cfg = ControllerConfig()
    fp = switching.ObstacleFootprint.from_graph(graph, ARTABAN, cfg.guard_margin)
    intervals = switching.guard_intervals(plan, ARTABAN, graph, cfg, terrain=graph)
    for a, b in intervals:
        assert 0.0 <= a < b
    ref = switching.guarded_path(plan, ARTABAN, graph, cfg, terrain=graph)
    assert ref.guard == tuple(intervals)
    assert (list(ref.guard), list(ref.exact_turns or ())) == switching.guard_stretches(plan, ARTABAN, graph, cfg,
                                                                                       terrain=graph)
    traj = rollout(ref, ARTABAN, config=cfg, terrain=graph)
    assert traj.status == "goal_reached"
    exact = ref.exact_turns or ()
    bare = switching.ObstacleFootprint.from_graph(graph, ARTABAN)  # the planner's own footprint check
    for k in range(len(traj.t)):
        inside_exact = any(a <= traj.progress[k] <= b for a, b in exact)
        if not inside_exact:  # spread turns and Eq. 18 keep the margin m_g everywhere else
            assert not fp.collides(*traj.position[k], traj.yaw[k]) or k % 2
        if bare.collides(*traj.position[k], traj.yaw[k]):  # only where the plan is within m_g of an obstacle
            x, y, z, j = ref.point_at(float(traj.progress[k]))
            assert fp.collides(x, y, z, ref.segment_plan_heading[j])
            assert inside_exact and any(a <= traj.progress[k] <= b for a, b in intervals)
    unguarded = rollout(plan, ARTABAN, config=ControllerConfig(footprint_guard=False), terrain=graph)
    assert intervals and switching.first_collision(unguarded, fp) >= 0
    again = switching.guard_intervals(plan, ARTABAN, graph, cfg, terrain=graph)
    assert again == intervals  # deterministic


def test_bad_guard_settings_and_intervals_raise() -> None:
    with pytest.raises(ValueError, match="guard_margin"):
        ControllerConfig(guard_margin=-0.01)
    with pytest.raises(ValueError, match="guard_deceleration"):
        ControllerConfig(guard_deceleration=0.0)
    with pytest.raises(ValueError, match="guard_hysteresis"):
        ControllerConfig(guard_hysteresis=-1.0)
    with pytest.raises(ValueError, match="guard_turn_blend"):
        ControllerConfig(guard_turn_blend=-0.1)
    with pytest.raises(ValueError, match="guard_turn_blend"):
        ControllerConfig(guard_turn_blend=math.inf)
    pts, head = _l_path()
    with pytest.raises(ValueError, match="guard"):
        ReferencePath(pts, head, guard=[(1.0, 0.5)])
    with pytest.raises(ValueError, match="guard"):
        ReferencePath(pts, head, guard=[(0.0, math.nan)])
    with pytest.raises(ValueError, match="exact_turns"):
        ReferencePath(pts, head, guard=[(0.0, 1.0)], exact_turns=[(-1.0, 0.5)])
    assert ControllerConfig.paper().footprint_guard is False

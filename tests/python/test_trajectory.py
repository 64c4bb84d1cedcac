"""Tests of the closed-loop rollout (paper Eqs. 8-13 with the controller of Eqs. 14-22)
and of the trajectory export formats."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mmnav
from mmnav.controller import ControllerConfig, RobotState
from mmnav.trajectory import CSV_COLUMNS, TerrainSurface, rollout

ARTABAN = mmnav.RobotProfile.builtin("artaban")
X3 = mmnav.RobotProfile.builtin("x3")
DIFF_DRIVE = dataclasses.replace(ARTABAN, name="diffdrive", omnidirectional=False)


def line(length: float = 10.0, step: float = 0.1) -> np.ndarray:
    x = np.linspace(0.0, length, int(round(length / step)) + 1)
    return np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])


def densify(path: np.ndarray, per_segment: int = 40) -> np.ndarray:
    a = np.linspace(0.0, 1.0, per_segment, endpoint=False)[None, :, None]
    seg = path[:-1, None, :] * (1 - a) + path[1:, None, :] * a
    return np.vstack([seg.reshape(-1, 3), path[-1:]])


def cross_track(traj_xy: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Brute-force horizontal distance from each trajectory point to a densely sampled path."""
    dense = densify(path)[:, :2]
    out = np.empty(len(traj_xy))
    for i in range(0, len(traj_xy), 512):
        chunk = traj_xy[i:i + 512]
        out[i:i + 512] = np.sqrt(((chunk[:, None, :] - dense[None, :, :]) ** 2).sum(-1)).min(1)
    return out


# --------------------------------------------------------------------------- tracking
def test_converges_to_a_straight_line_from_off_the_line():
    path = line(20.0)
    start = RobotState(position=[0.0, 1.5, 0.0], yaw=0.6)
    tr = rollout(path, ARTABAN, initial_state=start)
    assert tr.reached
    y = np.abs(tr.position[:, 1])
    assert y.max() <= 1.5 + 1e-9
    assert y[tr.position[:, 0] > 8.0].max() < 0.01
    assert abs(tr.yaw[tr.position[:, 0] > 8.0]).max() < 0.02
    # both models were used: omni to close the lateral gap, unicycle once aligned
    assert set(tr.model.tolist()) == {"omni", "unicycle"}


@pytest.mark.parametrize("lookahead", [0.4, 0.6, 1.0])
def test_curved_path_cross_track_bound(lookahead):
    """Cross-track bound on an arc of radius R (curvature κ = 1/R), derived from L_d.

    Linearise the unicycle loop about the arc: e = cross-track error
    (outward +), θ = heading minus path tangent.  The lookahead point is L_d
    ahead along the arc, so it sits e + L_d² κ / 2 (the sagitta) to the left
    of the tangent line and Δψ ≈ (e + L_d² κ / 2) / L_d - θ (Eq. 16).  With
    ė = -u θ and θ' = ω - u κ, ω = k_ω Δψ (Eq. 22):

        ë + k_ω ė + (u k_ω / L_d) e = u κ (u - k_ω L_d / 2).

    * Steady state: e_ss = L_d κ (u / k_ω - L_d / 2).
    * Entering the arc is a step in κ, so the peak is e_ss (1 + M_p) with the
      second-order overshoot M_p = exp(-π ζ / sqrt(1 - ζ²)),
      ζ = sqrt(k_ω L_d / u) / 2 (M_p = 0 for ζ >= 1).
    * Inside: pure pursuit cuts a corner by at most the sagitta L_d² κ / 2
      (the omni law's steady state, Eqs. 19-20, is exactly there).
    So |e| <= B = max(|e_ss| (1 + M_p), L_d² κ / 2) + u_max dt (one step of
    the discrete loop).  The steady value is also checked mid-arc, against
    the exact steady circle of the law solved here without linearising.
    """
    R = 3.0
    s1 = np.column_stack([np.linspace(-3, 0, 31), np.zeros(31)])
    th = np.linspace(0, math.pi, 95)[1:]
    arc = np.column_stack([R * np.sin(th), R - R * np.cos(th)])
    s2 = np.column_stack([np.linspace(0, -3, 31)[1:], np.full(30, 2 * R)])
    xy = np.vstack([s1, arc, s2])
    path = np.column_stack([xy, np.zeros(len(xy))])
    headings = np.concatenate(([0.0], np.arctan2(np.diff(xy[:, 1]), np.diff(xy[:, 0]))))
    plan = SimpleNamespace(path=path, headings=headings, found=True, status="found")
    cfg = ControllerConfig(lookahead_distance=lookahead)
    dt = 0.02
    tr = rollout(plan, ARTABAN, config=cfg, dt=dt)
    assert tr.reached
    u, kw, ld = ARTABAN.max_speed, cfg.k_omega, lookahead
    zeta = 0.5 * math.sqrt(kw * ld / u)
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)) if zeta < 1 else 0.0
    e_lin = (ld / R) * (u / kw - ld / 2)
    bound = max(abs(e_lin) * (1 + overshoot), ld ** 2 / (2 * R)) + u * dt
    ct = cross_track(tr.position[:, :2], path)
    assert ct.max() <= bound, (ct.max(), bound)

    # exact steady circle of the unicycle law: k_ω Δψ(r) = u(r) / r, solved by bisection
    phi = ld / R

    def f(r: float) -> float:
        ex, ey = R * math.sin(phi), r - R * math.cos(phi)
        dpsi = math.atan2(ey, ex)
        v = min(cfg.k_v * math.hypot(ex, ey) * math.cos(dpsi), u)
        return kw * dpsi - v / r

    lo, hi = 0.5 * R, 2.0 * R
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    e_ss = 0.5 * (lo + hi) - R
    ang = np.arctan2(tr.position[:, 0], R - tr.position[:, 1])
    middle = (tr.position[:, 0] > 0) & (ang > 1.2) & (ang < 2.0) & (tr.model == "unicycle")
    assert middle.sum() > 50
    radius = np.hypot(tr.position[middle, 0], tr.position[middle, 1] - R)
    np.testing.assert_allclose(radius - R, e_ss, atol=0.15 * abs(e_ss) + u * dt)


def test_stops_at_the_goal_and_turns_to_the_goal_heading():
    path = line(6.0)
    cfg = ControllerConfig()
    for robot in (ARTABAN, DIFF_DRIVE, X3):
        p = path + [0, 0, 1.0] if robot.aerial else path
        tr = rollout(p, robot, config=cfg, goal_heading=-2.5)
        assert tr.reached, robot.name
        assert np.linalg.norm(tr.position[-1] - p[-1]) < cfg.goal_tolerance
        assert abs(math.remainder(tr.yaw[-1] + 2.5, 2 * math.pi)) < cfg.goal_heading_tolerance
        assert np.all(tr.body_velocity[-1] == 0.0) and tr.yaw_rate[-1] == 0.0
        gp = tr.goal_phase
        assert gp[-1] and np.all(tr.body_velocity[gp] == 0.0)  # stopped while turning


def test_plan_headings_give_the_goal_heading():
    path = line(4.0)
    headings = np.zeros(len(path))
    headings[-1] = 1.2  # a final in-place turn carries the goal heading
    plan = SimpleNamespace(path=np.vstack([path, path[-1:]]), headings=np.append(headings, 1.2), found=True)
    tr = rollout(plan, ARTABAN)
    assert tr.reached and abs(tr.yaw[-1] - 1.2) < 0.05


def test_hairpin_rollout_progress_is_monotone_and_goes_round_the_tip():
    xs = np.linspace(0, 5, 51)
    a = np.linspace(-math.pi / 2, math.pi / 2, 16)[1:-1]
    gap = 0.4
    tip = np.column_stack([5 + gap / 2 * np.cos(a), gap / 2 + gap / 2 * np.sin(a)])
    xy = np.vstack([np.column_stack([xs, 0 * xs]), tip, np.column_stack([xs[::-1], np.full(51, gap)])])
    path = np.column_stack([xy, np.zeros(len(xy))])
    tr = rollout(path, ARTABAN)
    assert tr.reached
    assert np.all(np.diff(tr.progress) >= 0.0)
    assert tr.position[:, 0].max() > 4.9  # it went round the tip instead of crossing over
    # the projection never advanced more than the search window (L_d) in one step
    assert np.diff(tr.progress).max() <= ControllerConfig().lookahead_distance + 1e-9
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert tr.duration >= 0.9 * length / ARTABAN.max_speed


def test_same_input_same_trajectory():
    path = np.array([[0, 0, 0], [3, 1, 0], [5, -1, 0.3], [8, 2, 0.3]], float)
    a = rollout(path, ARTABAN, initial_state=RobotState(position=[0, 0.7, 0], yaw=1.0))
    b = rollout(path, ARTABAN, initial_state=RobotState(position=[0, 0.7, 0], yaw=1.0))
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray):
            assert np.array_equal(va, vb), f.name
        else:
            assert va == vb, f.name


SWITCHY = np.array([[0, 0, 0], [4, 0, 0], [4, 3, 0], [6, 3, 0], [6, 3, 0.25], [9, 3, 0.25], [9, -1, 0.25]],
                   float)


def test_logged_switches_match_eq18_recomputed():
    """Corners, a z step and an off-line start force switches; with the guard off every
    non-goal row's model must be the one Eq. 18 gives for its logged Δψ and z_disp."""
    path = SWITCHY
    cfg = ControllerConfig(hysteresis=0.0)
    tr = rollout(path, ARTABAN, config=cfg, initial_state=RobotState(position=[0, -1.0, 0], yaw=-1.0))
    assert tr.reached
    rows = ~tr.goal_phase
    expected = np.where((np.abs(tr.delta_psi) < cfg.delta_psi) & (np.abs(tr.z_disp) < cfg.delta_z),
                        "unicycle", "omni")
    assert np.array_equal(tr.model[rows], expected[rows])
    assert tr.switches >= 4
    # the logged errors are Eqs. 15-17 of the logged e_R
    np.testing.assert_allclose(tr.d, np.hypot(tr.error[:, 0], tr.error[:, 1]), atol=1e-12)
    np.testing.assert_allclose(tr.delta_psi, np.arctan2(tr.error[:, 1], tr.error[:, 0]), atol=1e-12)
    np.testing.assert_allclose(tr.z_disp, tr.error[:, 2], atol=1e-12)


def test_default_hysteresis_decisions_match_the_rule_recomputed():
    """Default config (hysteresis h = 0.2): recompute the guarded Eq. 18 as a state machine from
    the logged errors -- leave the unicycle at |Δψ| >= δ_ψ or |z_disp| >= δ_z, return to it only
    below (1 - h) times the thresholds -- and compare with every logged non-goal decision."""
    cfg = ControllerConfig()
    assert cfg.hysteresis == 0.2
    tr = rollout(SWITCHY, ARTABAN, config=cfg, initial_state=RobotState(position=[0, -1.0, 0], yaw=-1.0))
    assert tr.reached and tr.switches >= 2
    prev = None
    for k in np.flatnonzero(~tr.goal_phase):
        a, z = abs(tr.delta_psi[k]), abs(tr.z_disp[k])
        f = 1.0 - cfg.hysteresis if prev == "omni" else 1.0
        expected = "unicycle" if (a < f * cfg.delta_psi and z < f * cfg.delta_z) else "omni"
        assert tr.model[k] == expected, k
        prev = expected


def test_hysteresis_reduces_switching():
    path = np.array([[0, 0, 0], [4, 0, 0], [4, 3, 0], [6, 3, 0], [6, 0, 0], [9, 0, 0]], float)
    plain = rollout(path, ARTABAN, config=ControllerConfig(delta_psi=0.5, hysteresis=0.0))
    default = rollout(path, ARTABAN, config=ControllerConfig(delta_psi=0.5))
    guarded = rollout(path, ARTABAN, config=ControllerConfig(delta_psi=0.5, hysteresis=0.5, min_dwell_time=0.5))
    assert plain.reached and default.reached and guarded.reached
    assert guarded.switches <= default.switches < plain.switches / 2  # pure Eq. 18 chatters at corners
    # dwell: no two switches closer than 0.5 s
    k = np.flatnonzero(guarded.model[1:] != guarded.model[:-1])
    assert np.all(np.diff(guarded.t[k]) >= 0.5 - 1e-9)


def test_robot_lacking_a_model_never_gets_it_in_a_rollout():
    path = np.array([[0, 0, 0], [3, 0, 0], [3, 0, 0.3], [3, 3, 0.3]], float)
    uni = rollout(path, DIFF_DRIVE, initial_state=RobotState(position=[0, 1.0, 0]))
    assert set(uni.model.tolist()) == {"unicycle"} and uni.reached
    assert np.all(uni.body_velocity[:, 1:] == 0.0)  # never a sideways or vertical command
    drone = rollout(path + [0, 0, 1.0], X3)
    assert set(drone.model.tolist()) == {"omni"} and drone.reached
    assert np.abs(drone.position[-1] - (path[-1] + [0, 0, 1.0])).max() < 0.05  # flew the climb


def test_world_velocity_and_kinematics_are_consistent():
    path = np.array([[0, 0, 0], [3, 1, 0], [5, 4, 0]], float)
    tr = rollout(path, ARTABAN, initial_state=RobotState(position=[0, 0.8, 0], yaw=0.0))
    dt = tr.dt
    np.testing.assert_allclose(tr.world_velocity[:-1], np.diff(tr.position, axis=0) / dt, atol=1e-12)
    np.testing.assert_allclose(np.diff(tr.t), dt)
    # Eqs. 8-10 (unicycle rows) and 11-13 (omni rows, rotated by yaw) on flat ground
    c, s = np.cos(tr.yaw[:-1]), np.sin(tr.yaw[:-1])
    vb = tr.body_velocity[:-1]
    wx = c * vb[:, 0] - s * vb[:, 1]
    wy = s * vb[:, 0] + c * vb[:, 1]
    np.testing.assert_allclose(tr.world_velocity[:-1, 0], wx, atol=1e-9)
    np.testing.assert_allclose(tr.world_velocity[:-1, 1], wy, atol=1e-9)
    dyaw = np.remainder(np.diff(tr.yaw) + math.pi, 2 * math.pi) - math.pi
    np.testing.assert_allclose(dyaw, tr.yaw_rate[:-1] * dt, atol=1e-9)
    assert np.all(tr.yaw > -math.pi) and np.all(tr.yaw <= math.pi)


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-0.3, 0.3)), min_size=2, max_size=6),
    robot=st.sampled_from([ARTABAN, DIFF_DRIVE, X3]),
    h=st.sampled_from([0.0, 0.2]),
)
def test_random_paths_end_in_a_status_within_limits(pts, robot, h):
    """Any finite polyline, acute corners and reversals included: the rollout reaches the goal,
    progress never decreases, every command respects its saturation, and the robot only uses
    the models it has."""
    path = np.array(pts, dtype=np.float64)
    cfg = ControllerConfig(hysteresis=h)
    tr = rollout(path, robot, config=cfg)
    assert tr.status in ("goal_reached", "timeout")
    assert tr.reached  # every polyline here is reachable well within the default time limit
    assert np.all(np.diff(tr.progress) >= 0.0)
    assert set(tr.model.tolist()) <= set(robot.models)
    uni = tr.model == "unicycle"
    assert np.all(np.abs(tr.body_velocity[uni, 0]) <= robot.max_speed + 1e-12)
    assert np.all(np.linalg.norm(tr.body_velocity[~uni], axis=1) <= robot.max_speed + 1e-12)
    assert np.all(np.abs(tr.yaw_rate) <= robot.max_yaw_rate + 1e-12)
    assert np.isfinite(tr.position).all() and np.isfinite(tr.yaw).all()
    if tr.reached:  # a ground robot's goal distance is horizontal (the terrain sets its z)
        err = tr.position[-1] - path[-1]
        assert np.linalg.norm(err if robot.aerial else err[:2]) < cfg.goal_tolerance


# --------------------------------------------------------------------------- terrain
def plane_terrain(zfun, grad, x=(-2, 12), y=(-3, 3), res=0.1):
    gx, gy = np.meshgrid(np.arange(x[0], x[1], res), np.arange(y[0], y[1], res), indexing="ij")
    pos = np.column_stack([gx.ravel(), gy.ravel(), zfun(gx.ravel(), gy.ravel())])
    n = np.column_stack([-grad[0] * np.ones(len(pos)), -grad[1] * np.ones(len(pos)), np.ones(len(pos))])
    return SimpleNamespace(positions=pos, normals=n / np.linalg.norm(n, axis=1, keepdims=True))


def test_terrain_following_on_a_ramp():
    alpha = math.radians(20)
    g = math.tan(alpha)
    terrain = plane_terrain(lambda x, y: g * x, (g, 0.0))
    xs = np.linspace(0, 8, 81)
    path = np.column_stack([xs, 0 * xs, g * xs])
    tr = rollout(path, ARTABAN, terrain=terrain)
    assert tr.reached
    np.testing.assert_allclose(tr.position[:, 2], g * tr.position[:, 0], atol=1e-9)  # on the surface
    np.testing.assert_allclose(tr.pitch, -alpha, atol=1e-9)  # nose up: negative pitch (REP-103)
    np.testing.assert_allclose(tr.roll, 0.0, atol=1e-9)
    # with the full rotation the ramp is level in the robot frame: unicycle all the way
    assert set(tr.model[~tr.goal_phase].tolist()) == {"unicycle"}
    # without terrain, zero pitch: the lookahead sits L_d sin(α) above, over δ_z -> omni
    flat = rollout(path, ARTABAN)
    assert np.all(flat.pitch == 0.0)
    assert (flat.model == "omni").mean() > 0.5


def test_terrain_roll_on_a_side_slope():
    beta = math.radians(15)
    g = math.tan(beta)
    terrain = plane_terrain(lambda x, y: g * y, (0.0, g))
    path = line(6.0)
    tr = rollout(path, ARTABAN, terrain=terrain)
    assert tr.reached
    np.testing.assert_allclose(tr.roll, beta, atol=1e-6)  # left side up: positive roll
    np.testing.assert_allclose(tr.position[:, 2], g * tr.position[:, 1], atol=1e-9)


def test_terrain_multilevel_keeps_the_level_of_the_path():
    ground = plane_terrain(lambda x, y: 0 * x, (0.0, 0.0))
    bridge = plane_terrain(lambda x, y: 0 * x + 2.0, (0.0, 0.0), x=(2, 5))
    terrain = TerrainSurface(np.vstack([ground.positions, bridge.positions]),
                             np.vstack([ground.normals, bridge.normals]))
    tr = rollout(line(8.0), ARTABAN, terrain=terrain)
    assert tr.reached and np.abs(tr.position[:, 2]).max() < 1e-9  # stayed under the bridge
    assert terrain.nearest(3.0, 0.0, 1.9) >= len(ground.positions)  # a query near the deck finds the deck


def test_terrain_nearest_matches_brute_force():
    rng = np.random.default_rng(7)
    # clustered, multi-level and sparse vertices; queries inside, between and far outside
    pos = np.vstack([rng.uniform([0, 0, 0], [5, 5, 0.2], (2000, 3)),
                     rng.uniform([1, 1, 2], [3, 3, 2.1], (300, 3)),
                     rng.uniform([-20, -20, -1], [25, 25, 1], (30, 3))])
    surf = TerrainSurface(pos, np.tile([0.0, 0.0, 1.0], (len(pos), 1)))
    q = np.vstack([rng.uniform([-1, -1, -0.5], [6, 6, 2.5], (500, 3)), rng.uniform(-40, 40, (100, 3))])
    for x, y, z in q.tolist():
        k = surf.nearest(x, y, z)
        d2 = ((pos - [x, y, z]) ** 2).sum(axis=1)
        assert d2[k] == pytest.approx(d2.min(), abs=1e-12)


def wavy_terrain(res=0.1, noise=0.0, seed=0, blend_cells=2):
    """z = 0.3 sin(x) + 0.2 cos(0.7 y) on a ``res`` grid, vertex heights with N(0, noise) [m] added;
    exact normals.  |grad z| <= hypot(0.3, 0.14)."""
    gx, gy = np.meshgrid(np.arange(-1, 7, res), np.arange(-3, 3, res), indexing="ij")
    x, y = gx.ravel(), gy.ravel()
    z = 0.3 * np.sin(x) + 0.2 * np.cos(0.7 * y) + np.random.default_rng(seed).normal(0, noise, len(x))
    n = np.column_stack([-0.3 * np.cos(x), 0.14 * np.sin(0.7 * y), np.ones(len(x))])
    return TerrainSurface(np.column_stack([x, y, z]), n, cell_size=res, blend_cells=blend_cells)


@pytest.mark.parametrize("blend_cells", [1, 2, 3])
def test_terrain_height_and_normal_are_continuous(blend_cells):
    """Walking 1 mm at a time, the ground height changes by no more than the slope allows and the
    normal turns by no more than the curvature allows: no jumps where the nearest vertex changes."""
    s = wavy_terrain(blend_cells=blend_cells)
    t = np.linspace(0, 1, 4001)
    xs, ys = 0.3 + 5.0 * t, -1.9 + 3.1 * t  # 5.9 m, 1.5 mm steps
    g = np.array([s.ground(x, y, 0.0) for x, y in zip(xs, ys)])
    step = math.hypot(xs[1] - xs[0], ys[1] - ys[0])
    assert np.abs(np.diff(g[:, 0])).max() <= 0.33 * step * 1.2 + 1e-9
    turn = np.arccos(np.clip((g[1:, 1:] * g[:-1, 1:]).sum(axis=1), -1, 1))
    assert turn.max() <= 0.3 * step * 3 + 1e-9  # |d n / d s| <= max |Hessian| (0.3) with margin
    # and it is the surface: first-order tangent planes within the blend radius
    truth = 0.3 * np.sin(xs) + 0.2 * np.cos(0.7 * ys)
    assert np.abs(g[:, 0] - truth).max() <= 0.5 * 0.3 * s.blend_radius ** 2 + 1e-9


def test_terrain_blend_is_exact_on_a_plane_and_averages_noise():
    tilted = plane_terrain(lambda x, y: 0.2 * x - 0.1 * y, (0.2, -0.1))
    s = TerrainSurface(tilted.positions, tilted.normals, cell_size=0.1)
    rng = np.random.default_rng(3)
    for x, y in rng.uniform([0, -2], [10, 2], (300, 2)).tolist():
        zg, nx, ny, nz = s.ground(x, y, 0.0)
        assert zg == pytest.approx(0.2 * x - 0.1 * y, abs=1e-9)
        np.testing.assert_allclose([nx, ny, nz], tilted.normals[0], atol=1e-12)
    # vertex heights with 5 mm noise: the blended height is closer to the truth than a vertex is
    noisy = wavy_terrain(noise=0.005, seed=1)
    q = rng.uniform([0, -2], [6, 2], (400, 2))
    err = [noisy.ground(x, y, 0.0)[0] - (0.3 * math.sin(x) + 0.2 * math.cos(0.7 * y)) for x, y in q.tolist()]
    assert float(np.std(err)) < 0.6 * 0.005


def test_terrain_blend_keeps_levels_apart_and_rejects_bad_settings():
    floor = plane_terrain(lambda x, y: 0 * x, (0.0, 0.0))
    deck = plane_terrain(lambda x, y: 0 * x + 0.6, (0.0, 0.0), x=(2, 5))
    s = TerrainSurface(np.vstack([floor.positions, deck.positions]), np.vstack([floor.normals, deck.normals]),
                       cell_size=0.1)
    assert s.ground(3.0, 0.0, 0.1)[0] == pytest.approx(0.0, abs=1e-12)
    assert s.ground(3.0, 0.0, 0.5)[0] == pytest.approx(0.6, abs=1e-12)
    for bad in ({"level_gap": 0.0}, {"level_gap": math.nan}, {"blend_cells": 0}, {"blend_cells": 5},
                {"blend_cells": 1.5}, {"blend_cells": True}):
        with pytest.raises(ValueError, match="terrain.(level_gap|blend_cells)"):
            TerrainSurface(floor.positions, floor.normals, **bad)


def test_reference_on_a_scanned_floor_has_no_height_steps():
    """Regression: with the nearest vertex's tangent plane, this floor (4 mm height noise, 0.6°
    normal noise) gave the reference z steps of 17 mm per 20 ms tick and roll/pitch jumps of 2-2.5°
    where the nearest vertex changed; blended over two cells: 0.6 mm and 0.12°."""
    rng = np.random.default_rng(4)
    gx, gy = np.meshgrid(np.arange(0, 8, 0.1), np.arange(-2, 2, 0.1), indexing="ij")
    pos = np.column_stack([gx.ravel(), gy.ravel(), rng.normal(0, 0.004, gx.size)])
    nrm = np.column_stack([rng.normal(0, 0.01, (gx.size, 2)), np.ones(gx.size)])
    s = TerrainSurface(pos, nrm, cell_size=0.1)
    tr = rollout(np.array([[0.5, 0.0, 0.0], [7.5, 0.3, 0.0]]), ARTABAN, terrain=s)
    assert tr.reached
    assert np.abs(np.diff(tr.position[:, 2])).max() < 0.002
    assert np.degrees(np.abs(np.diff(tr.roll))).max() < 0.25
    assert np.degrees(np.abs(np.diff(tr.pitch))).max() < 0.25


@pytest.mark.parametrize("path", [
    [[0, 0, 0], [0, 0, 0.25]],  # found by hypothesis: a purely vertical path
    [[0, 0, 0], [3, 0, 0], [3, 0, 0.2]],  # a step at the goal
    [[0, 0, 0], [2, 0, 0], [2, 0, 0.1], [2, 0, 0.2], [4, 0, 0.2]],  # a two-segment step
])
def test_ground_robot_reaches_goals_across_vertical_steps(path):
    """Regression: a ground robot (z from the path) climbs a vertical step when it reaches it,
    so a step at the goal does not leave it below the goal level for ever."""
    p = np.array(path, float)
    tr = rollout(p, ARTABAN)
    assert tr.reached
    assert tr.position[-1, 2] == pytest.approx(p[-1, 2])
    assert tr.duration < 2 * np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum() / 0.6 + 1.0


@pytest.mark.skipif(not all(hasattr(mmnav, n) for n in ("build_map", "build_graph", "plan")),
                    reason="the map/graph/plan stages are not in this build")
def test_rollout_of_a_real_plan_follows_the_graph_ramp():
    """Whole chain on a synthetic scan: flat ground, a 12° ramp, a plateau.  The rollout of the
    heading-aware plan, with the graph as terrain, pitches with the ramp (REP-103: nose-up is
    negative pitch) and ends on the plateau."""
    rng = np.random.default_rng(0)
    gx, gy = np.meshgrid(np.arange(0, 10, 0.04), np.arange(0, 6, 0.04), indexing="ij")
    x, y = gx.ravel(), gy.ravel()
    slope = math.radians(12)
    z = np.clip((x - 4) * math.tan(slope), 0, 3 * math.tan(slope))
    cloud = np.column_stack([x, y, z + rng.normal(0, 0.003, len(x))])
    graph = mmnav.build_graph(mmnav.build_map(cloud, ARTABAN), ARTABAN)
    plan = mmnav.plan(graph, np.array([1.0, 3.0, 0.0]), np.array([9.0, 3.0, z.max()]))
    assert plan.found
    tr = rollout(plan, ARTABAN, terrain=graph)
    assert tr.reached
    assert tr.position[-1, 2] == pytest.approx(z.max(), abs=0.05)
    on_ramp = (tr.position[:, 0] > 4.6) & (tr.position[:, 0] < 6.4)
    assert on_ramp.sum() > 50
    np.testing.assert_allclose(tr.pitch[on_ramp], -slope, atol=0.03)
    np.testing.assert_allclose(tr.roll[on_ramp], 0.0, atol=0.03)


def test_path_z_without_terrain_follows_the_path():
    path = np.array([[0, 0, 0], [2, 0, 0], [2, 0, 0.2], [5, 0, 0.2]], float)
    tr = rollout(path, ARTABAN)
    assert tr.reached
    before = tr.position[:, 0] < 1.95
    after = tr.position[:, 0] > 2.05
    assert np.all(tr.position[before, 2] == 0.0) and np.allclose(tr.position[after, 2], 0.2)
    assert "omni" in set(tr.model[before & (tr.position[:, 0] > 1.5)].tolist())  # the z step switches


def test_initial_state_far_along_a_sloped_path_takes_the_path_z():
    xs = np.linspace(0, 10, 101)
    path = np.column_stack([xs, 0 * xs, 0.1 * xs])
    tr = rollout(path, ARTABAN, initial_state=RobotState(position=[6.0, 0.0, 0.0]))
    assert tr.position[0, 2] == pytest.approx(0.6)
    assert tr.progress[0] == pytest.approx(math.hypot(6.0, 0.6), abs=0.05)
    np.testing.assert_allclose(tr.position[:, 2], 0.1 * tr.position[:, 0], atol=1e-9)


# --------------------------------------------------------------------------- exports
@pytest.fixture(scope="module")
def traj():
    path = np.array([[0, 0, 0], [2, 0, 0], [3, 1, 0.1], [5, 1, 0.1]], float)
    return rollout(path, ARTABAN, goal_heading=0.5, initial_state=RobotState(position=[0, 0.3, 0]))


def test_csv_round_trip(traj, tmp_path):
    f = tmp_path / "t.csv"
    traj.to_csv(f)
    with open(f, newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) - 1 == len(traj)
    col = {name: [r[i] for r in rows[1:]] for i, name in enumerate(rows[0])}
    np.testing.assert_array_equal(np.array(col["x"], float), traj.position[:, 0])
    np.testing.assert_array_equal(np.array(col["yaw"], float), traj.yaw)
    np.testing.assert_array_equal(np.array(col["vy_world"], float), traj.world_velocity[:, 1])
    assert col["model"] == traj.model.tolist()


def test_json_round_trip(traj, tmp_path):
    f = tmp_path / "t.json"
    traj.to_json(f)
    d = json.loads(f.read_text())
    np.testing.assert_array_equal(np.array(d["position"]), traj.position)
    assert d["model"] == traj.model.tolist() and d["status"] == traj.status


def quat_yaw(q):
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_nav_path_shape(traj):
    msg = traj.to_nav_path(frame_id="odom", stamp=100.25)
    assert msg["header"]["frame_id"] == "odom" and msg["header"]["stamp"] == {"sec": 100, "nanosec": 250000000}
    assert len(msg["poses"]) == len(traj)
    for k in (0, len(traj) // 2, len(traj) - 1):
        p = msg["poses"][k]["pose"]
        q = p["orientation"]
        assert math.isclose(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2, 1.0, abs_tol=1e-12)
        assert math.isclose(math.remainder(quat_yaw(q) - traj.yaw[k], 2 * math.pi), 0.0, abs_tol=1e-9)
        assert p["position"]["x"] == traj.position[k, 0]
    ros1 = traj.to_nav_path(ros_version=1)
    assert set(ros1["poses"][3]["header"]) == {"seq", "stamp", "frame_id"}
    assert set(ros1["poses"][3]["header"]["stamp"]) == {"secs", "nsecs"}
    with pytest.raises(ValueError, match="ros_version"):
        traj.to_nav_path(ros_version=3)


def test_twist_stream_matches_commands(traj):
    stream = traj.to_twist_stream()
    assert len(stream) == len(traj)
    k = len(traj) // 3
    tw = stream[k]["twist"]
    assert [tw["linear"]["x"], tw["linear"]["y"], tw["linear"]["z"]] == traj.body_velocity[k].tolist()
    assert tw["angular"]["z"] == traj.yaw_rate[k]
    assert stream[k]["header"]["frame_id"] == "base_link"


def test_quad_sdk_plan_layout(traj):
    plan = traj.to_quad_sdk_plan(frame_id="map", body_height=0.3, mass=30.0)
    n = len(plan["states"])
    assert n == int(math.floor(traj.duration / 0.03 + 1e-9)) + 1
    assert len(plan["grfs"]) == n and plan["plan_indices"] == list(range(n))
    assert plan["primitive_ids"] == [0] * n  # CONNECT
    ts = [s["header"]["stamp"]["secs"] + 1e-9 * s["header"]["stamp"]["nsecs"] for s in plan["states"]]
    np.testing.assert_allclose(np.diff(ts), 0.03, atol=1e-9)
    k = n // 2
    body = plan["states"][k]["body"]
    tk = 0.03 * k
    assert body["pose"]["position"]["x"] == pytest.approx(np.interp(tk, traj.t, traj.position[:, 0]))
    assert body["pose"]["position"]["z"] == pytest.approx(np.interp(tk, traj.t, traj.position[:, 2]) + 0.3)
    # twist is world-frame: matches the trajectory's world velocity away from kinks
    v = body["twist"]["linear"]
    expected = math.hypot(np.interp(tk, traj.t, traj.world_velocity[:, 0]),
                          np.interp(tk, traj.t, traj.world_velocity[:, 1]))
    assert math.hypot(v["x"], v["y"]) == pytest.approx(expected, rel=0.05, abs=0.02)
    assert plan["grfs"][k]["vectors"][0]["z"] == pytest.approx(30.0 * 9.80665)
    assert plan["states"][k]["traj_index"] == k and body["traj_index"] == k


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs,match", [
    ({"dt": 0.0}, r"dt must be > 0"), ({"dt": -0.02}, r"dt must be > 0"), ({"dt": float("nan")}, "dt must be finite"),
    ({"max_time": 0.0}, "max_time must be > 0"),
    ({"terrain": object()}, "terrain must have"),
    ({"terrain": SimpleNamespace(positions=np.zeros((4, 3)), normals=np.zeros((3, 3)))}, "terrain.normals"),
    ({"terrain": SimpleNamespace(positions=np.full((4, 3), np.nan), normals=np.ones((4, 3)))}, "finite"),
    ({"config": ControllerConfig(model="omni"), "robot": DIFF_DRIVE}, "controller.model"),
    ({"initial_state": RobotState(position=[0.0, np.nan, 0.0])}, r"state.position\[1\]"),
    ({"initial_state": RobotState(position=[0.0, 0.0, 0.0], yaw=np.inf)}, "state.yaw"),
    ({"goal_heading": float("nan")}, "path.goal_heading"),
])
def test_rollout_bad_input(kwargs, match):
    robot = kwargs.pop("robot", ARTABAN)
    with pytest.raises(ValueError, match=match):
        rollout(line(2.0), robot, **kwargs)


@pytest.mark.parametrize("path", [np.zeros((1, 3)), np.array([[0, 0, 0], [np.nan, 1, 0]])])
def test_rollout_bad_path(path):
    with pytest.raises(ValueError, match="path"):
        rollout(path, ARTABAN)


def test_timeout_is_a_status():
    tr = rollout(line(10.0), ARTABAN, max_time=1.0)
    assert tr.status == "timeout" and not tr.reached
    assert tr.duration == pytest.approx(1.0)


def test_trajectory_reads_no_private_name_of_another_module() -> None:
    """trajectory.py uses the public surface of the controller and the path: no ``obj._name``
    except on ``self``, and no underscore name imported from another module."""
    import ast
    from pathlib import Path

    import mmnav.trajectory

    tree = ast.parse(Path(mmnav.trajectory.__file__).read_text(encoding="utf-8"))
    private = [f"line {n.lineno}: {ast.unparse(n)}" for n in ast.walk(tree)
               if isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.startswith("__")
               and not (isinstance(n.value, ast.Name) and n.value.id == "self")]
    private += [f"line {n.lineno}: import {a.name}" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                for a in n.names if a.name.startswith("_")]
    assert private == []

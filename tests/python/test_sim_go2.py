"""The Unitree Go2 with its model-based trot (mmnav.sim.legged): model, stance QP,
gait, tracking, falls, saturation, the closed loop."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("daqp")

import mmnav  # noqa: E402
from mmnav.sim import harness, lidar, scenes  # noqa: E402
from mmnav.sim.legged import GaitConfig, Go2, StanceQP, StanceQPConfig, TrotGait  # noqa: E402
from mmnav.sim.legged.footstep import raibert_foothold, swing_reference  # noqa: E402
from mmnav.sim.legged.go2 import HIP_OFFSETS  # noqa: E402
from mmnav.sim.legged.stance_qp import tangents, wrench_matrix  # noqa: E402
from mmnav.sim.robots import build_world  # noqa: E402

QUICK = harness.SimConfig(lidar=lidar.LidarConfig(num_azimuth=360, num_ground_beams=64, num_upper_beams=24))


def _flat(goal: tuple[float, float] = (4.0, 0.0)) -> scenes.Scene:
    return scenes.Scene(name="flat", seed=0, boxes=[], start=np.zeros(3), goal=np.array([goal[0], goal[1], 0.0]),
                        start_heading=0.0, goal_heading=None, sensor_poses=np.zeros((1, 3)),
                        floor_half_extent=(30.0, 30.0))


def _go2(profile: mmnav.RobotProfile | None = None) -> Go2:
    robot = Go2(profile or mmnav.RobotProfile.builtin("go2"))
    build_world(_flat(), robot)
    return robot


def _walk(robot: Go2, commands: list[tuple[float, float, float, float]]) -> list[np.ndarray]:
    """Each (vx, vy, yaw_rate, seconds) in turn; the mean measured (vx, vy, yaw rate) of each
    segment's second half (heading frame).  Stops at a fall."""
    means = []
    for vx, vy, wz, seconds in commands:
        rows = []
        n = round(seconds / 0.02)
        for k in range(n):
            robot.set_command(vx, vy, 0.0, wz)
            robot.advance(0.02)
            assert not robot.fallen(), f"fell at command {(vx, vy, wz)}"
            s = robot.state()
            if k >= n // 2:
                c, si = math.cos(s.rpy[2]), math.sin(s.rpy[2])
                v = s.velocity_world
                rows.append([c * v[0] + si * v[1], -si * v[0] + c * v[1], s.omega_body[2]])
        means.append(np.mean(rows, axis=0))
    return means


# ---------------------------------------------------------------- the model
def test_vendored_model_loads_and_the_profile_box_holds_its_body() -> None:
    robot = _go2()
    m, d = robot.model, robot.data
    assert m.nu == 12 and abs(float(m.body_subtreemass[robot.body_id]) - 15.2) < 0.1
    knee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "FL_calf_joint")
    assert np.allclose(m.jnt_range[knee], [-2.7227, -0.83776], atol=1e-4)  # radians kept through the scene
    # every collision geom of the standing robot (the corners of its bounding box) lies inside the profile's box
    prof = robot.profile
    r = robot.state().rotation
    base = d.xpos[robot.body_id]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    corners = []
    for g in robot.geom_ids:
        centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        local = centre[None, :] + signs * half[None, :]  # geom frame
        corners.append((d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T - base) @ r)  # base frame
    pts = np.vstack(corners)
    assert np.all(np.abs(pts[:, 0]) <= 0.5 * prof.length)
    assert np.all(np.abs(pts[:, 1]) <= 0.5 * prof.width)
    ground = float(d.geom_xpos[robot.foot_geoms, 2].min()) - 0.022
    assert float(np.max(pts[:, 2] + base[2])) - ground <= prof.height
    assert "go2" in mmnav.RobotProfile.builtin_names()


# ------------------------------------------------------------------ stance QP
def test_qp_forces_satisfy_unilateral_contact_and_friction_cones() -> None:
    rng = np.random.default_rng(3)
    cfg = StanceQPConfig()
    qp = StanceQP(cfg)
    for trial in range(60):
        n = int(rng.integers(1, 5))
        r = rng.uniform([-0.25, -0.2, -0.33], [0.25, 0.2, -0.25], size=(n, 3))
        normals = rng.normal([0, 0, 1], 0.25, size=(n, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        wrench = np.concatenate([rng.normal([0, 0, 150], [60, 60, 80]), rng.normal(0, 15, 3)])
        f = qp.solve(r, normals, wrench)
        fn = np.einsum("ij,ij->i", f, normals)
        ft = np.linalg.norm(f - fn[:, None] * normals, axis=1)
        assert np.all(fn >= cfg.f_min - 1e-6) and np.all(fn <= cfg.f_max + 1e-6), trial
        for i in range(n):  # each pyramid face: |t_k . f| <= mu n . f
            t1, t2 = tangents(normals[i])
            assert abs(t1 @ f[i]) <= cfg.mu * fn[i] + 1e-6 and abs(t2 @ f[i]) <= cfg.mu * fn[i] + 1e-6, trial
        # inside the pyramid, whose faces touch the Coulomb cone of mu: |f_t| <= sqrt(2) mu f_n
        assert np.all(ft <= math.sqrt(2) * cfg.mu * fn + 1e-6), trial
    assert qp.failures == 0


def test_qp_optimum_matches_an_independent_solver() -> None:
    quadprog = pytest.importorskip("quadprog")
    from mmnav.sim.legged.stance_qp import cone_constraints

    rng = np.random.default_rng(7)
    cfg = StanceQPConfig(beta=0.0)
    qp = StanceQP(cfg)
    s = np.diag(cfg.weights)
    for _ in range(20):
        r = rng.uniform([-0.25, -0.2, -0.33], [0.25, 0.2, -0.25], size=(2, 3))
        normals = np.tile([0.0, 0.0, 1.0], (2, 1))
        wrench = np.concatenate([rng.normal([0, 0, 150], [80, 80, 50]), rng.normal(0, 20, 3)])
        f = qp.solve(r, normals, wrench).ravel()
        a = wrench_matrix(r)
        h = a.T @ s @ a + cfg.alpha * np.eye(6)
        cm, lo, hi = cone_constraints(normals, cfg.mu, cfg.f_min, cfg.f_max)
        fin = np.isfinite(hi)
        c = np.vstack([cm, -cm[fin]])
        b = np.concatenate([lo, -hi[fin]])
        ref = quadprog.solve_qp(h, a.T @ s @ wrench, c.T, b, 0)[0]
        cost = lambda x: float((a @ x - wrench) @ s @ (a @ x - wrench) + cfg.alpha * x @ x)  # noqa: E731
        assert cost(f) <= cost(ref) * (1 + 1e-6) + 1e-6


def test_missing_solver_raises_an_import_error_naming_the_package_and_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "daqp", None)
    with pytest.raises(ImportError, match=r"'daqp'.*pip install mmnav\[sim\]"):
        StanceQP()


# ----------------------------------------------------------------- gait, feet
def test_trot_moves_diagonal_pairs_together_and_stops_on_four_feet() -> None:
    g = TrotGait(GaitConfig(period=0.4))
    no = np.zeros(4, dtype=bool)
    g.update(0.002, False, no)
    assert g.stance.all() and not g.walking
    swung = np.zeros(4, dtype=bool)
    for _ in range(300):
        g.update(0.002, True, no)
        assert (~g.stance).sum() <= 2
        assert g.stance[0] == g.stance[3] and g.stance[1] == g.stance[2]  # FL+RR, FR+RL
        swung |= ~g.stance
    assert swung.all()
    ticks = 0
    while g.walking:
        g.update(0.002, False, no)
        ticks += 1
        assert ticks <= 0.5 * 0.4 / 0.002 + 1  # at most half a cycle to finish the swing in the air
    assert g.stance.all()


def test_early_contact_ends_a_swing() -> None:
    g = TrotGait(GaitConfig(period=0.4, early_touchdown=0.6))
    g.update(0.002, True, np.zeros(4, dtype=bool))
    while g.swing_phase[0] < 0.7:
        g.update(0.002, True, np.zeros(4, dtype=bool))
    g.update(0.002, True, np.array([True, False, False, False]))
    assert g.stance[0] and not g.stance[3]


def test_swing_curve_clears_both_ends_and_lands_on_the_foothold() -> None:
    p0 = np.array([[0.0, 0.0, 0.02], [0.0, 0.0, 0.12]])
    p1 = np.array([[0.2, 0.05, 0.12], [0.2, 0.0, 0.02]])
    s = np.linspace(0, 1, 201)
    pos = np.array([swing_reference(p0, p1, np.full(2, x), 0.2, 0.08)[0] for x in s])
    assert np.allclose(pos[0], p0) and np.allclose(pos[-1], p1)
    assert np.allclose(pos[:, :, 2].max(axis=0), 0.12 + 0.08)
    v_end = swing_reference(p0, p1, np.array([1.0, 1.0]), 0.2, 0.08)[1]
    assert np.allclose(v_end, 0.0)
    # the foot lifts before it moves: no horizontal progress until it has risen
    early = np.array([swing_reference(p0, p1, np.full(2, x), 0.2, 0.08)[0] for x in s[s <= 0.2]])
    assert np.allclose(early[:, :, :2], p0[None, :, :2])
    assert np.all(early[-1, :, 2] > p0[:, 2] + 0.03)
    # numerical derivative matches the reported velocity
    ds = 1e-6
    pa = swing_reference(p0, p1, np.full(2, 0.3), 0.2, 0.08)
    pb = swing_reference(p0, p1, np.full(2, 0.3 + ds), 0.2, 0.08)
    assert np.allclose((pb[0] - pa[0]) / (ds * 0.2), pa[1], atol=1e-3)


def test_footholds_sit_under_the_hips_at_rest_and_move_with_the_velocity_error() -> None:
    zero = np.zeros(2)
    at_rest = raibert_foothold(zero, 0.0, zero, zero, 0.0, HIP_OFFSETS, np.zeros(4), 0.2, 0.3, 0.08, 0.14)
    assert np.allclose(at_rest, HIP_OFFSETS)
    fast = raibert_foothold(zero, 0.0, np.array([0.4, 0.0]), np.array([0.2, 0.0]), 0.0, HIP_OFFSETS, np.zeros(4),
                            0.2, 0.3, 0.08, 0.14)
    assert np.all(fast[:, 0] > at_rest[:, 0])  # faster than wanted: step further ahead
    far = raibert_foothold(zero, 0.0, np.array([5.0, 0.0]), zero, 0.0, HIP_OFFSETS, np.zeros(4), 0.2, 0.3, 0.08,
                           0.14)
    assert np.allclose(np.linalg.norm(far - HIP_OFFSETS, axis=1), 0.14)


# -------------------------------------------------------------- walking
@pytest.mark.slow
def test_tracks_body_velocity_commands_on_flat_ground() -> None:
    robot = _go2()
    commands = [(0.4, 0.0, 0.0, 3.0), (0.0, 0.25, 0.0, 3.0), (0.2, 0.0, 0.6, 3.0)]
    means = _walk(robot, [(0.0, 0.0, 0.0, 0.4)] + commands)[1:]
    for (vx, vy, wz, _), m in zip(commands, means):
        want = np.array([vx, vy, wz])
        tol = 0.1 * np.abs(want) + np.array([0.03, 0.03, 0.05])
        assert np.all(np.abs(m - want) <= tol), (want, m)
    # and it stops in place: half a second after a zero command it stands on four feet
    before = robot.state().position.copy()
    _walk(robot, [(0.0, 0.0, 0.0, 1.0)])
    assert not robot.gait.walking and robot.gait.stance.all()
    assert np.linalg.norm(robot.state().velocity_world[:2]) < 0.05
    assert np.linalg.norm(robot.state().position[:2] - before[:2]) < 0.25


@pytest.mark.slow
def test_random_bounded_commands_never_fall_and_runs_are_deterministic() -> None:
    rng = np.random.default_rng(11)
    cmds = [(float(rng.uniform(-0.3, 0.5)), float(rng.uniform(-0.25, 0.25)), float(rng.uniform(-0.8, 0.8)), 1.0)
            for _ in range(6)]
    a = _go2()
    _walk(a, cmds)  # asserts no fall at every tick
    assert a.qp.failures == 0
    b = _go2()
    _walk(b, cmds[:1])
    c = _go2()
    _walk(c, cmds[:1])
    assert np.array_equal(b.data.qpos, c.data.qpos)


def test_commands_beyond_the_limits_are_saturated_and_counted() -> None:
    robot = _go2()
    robot.set_command(3.0, -2.0, 0.0, 5.0)
    assert robot.command_saturated and robot.saturated_commands == 1
    assert np.allclose(robot.command[[0, 1, 3]], [robot.limits_high[0], robot.limits_low[1], robot.limits_high[2]])
    robot.set_command(0.1, 0.0, 0.0, 0.0)
    assert not robot.command_saturated and robot.saturated_commands == 1
    with pytest.raises(ValueError, match="go2 command must be finite"):
        robot.set_command(float("nan"), 0.0, 0.0, 0.0)


def test_tilt_or_trunk_contact_is_a_fall() -> None:
    robot = _go2()
    assert not robot.fallen()
    d = robot.data
    q = d.qpos[robot.qadr + 3:robot.qadr + 7]
    q[:] = [math.cos(0.5), math.sin(0.5), 0.0, 0.0]  # 1 rad roll
    mujoco.mj_forward(robot.model, d)
    assert robot.fallen()
    q[:] = [1.0, 0.0, 0.0, 0.0]
    d.qpos[robot.qadr + 2] = 0.05  # trunk on the floor
    mujoco.mj_forward(robot.model, d)
    assert robot.fallen()


@pytest.mark.slow
def test_closed_loop_logs_saturation_in_the_result() -> None:
    """A profile faster than the Go2's controller allows: pure pursuit asks for more than the
    robot can do, the robot clips it, and the log and result say how often."""
    prof = dataclasses.replace(mmnav.RobotProfile.builtin("go2"), max_speed=0.9)
    path = np.column_stack([np.linspace(0.0, 2.5, 26), np.zeros(26), np.zeros(26)])
    log, summary = harness.closed_loop(_flat((2.5, 0.0)), prof, path, controller="unicycle",
                                       config=harness.SimConfig(time_limit=12.0))
    assert summary["status"] == "goal", summary["status"]
    assert log.saturated.shape == log.t.shape and log.saturated.any()
    assert np.all(np.abs(log.command[log.saturated, 0]) > 0.6 - 1e-9)


@pytest.mark.slow
def test_go2_passes_the_doorway_end_to_end() -> None:
    s = scenes.make_scene("doorway", 0)
    wx, dy = s.extra["wall_x"], s.extra["door_y"]
    short = dataclasses.replace(s, start=np.array([wx - 1.2, dy, 0.0]), start_heading=0.0,
                                goal=np.array([wx + 1.5, dy, 0.0]), goal_heading=None,
                                boxes=[b for b in s.boxes if b.name.startswith("wall")])
    r = harness.run(short, "go2", seed=0, config=QUICK)
    assert r.plan.found
    assert r.success, r.status
    assert r.contact_time == 0.0 and r.status != "fell"
    assert r.robot == "go2" and r.saturated_commands == 0


@pytest.mark.slow
def test_climbs_a_15_degree_ramp_with_heights_from_its_own_map() -> None:
    """Up the ramp, over its crest and onto the platform, with the heights from the map built from a
    simulated LiDAR scan (the planner's graph), not from the scene; on a flat-ground assumption the
    same walk fails on the ramp."""
    h, x0 = 0.4, 0.6
    run = h / math.tan(math.radians(15.0))
    boxes = [scenes._ramp("ramp", x0, x0 + run, 0.0, 1.6, 0.0, h),
             scenes.Box("top", (x0 + run + 1.0, 0.0, 0.5 * h), (1.0, 0.8, 0.5 * h), scenes.GROUND)]
    sc = scenes.Scene(name="ramp", seed=0, boxes=boxes, start=np.zeros(3), goal=np.array([x0 + run + 0.8, 0.0, h]),
                      start_heading=0.0, goal_heading=None,
                      sensor_poses=np.array([[-0.5, 0.0, 1.8], [x0 + run, 0.0, 1.8 + h]]), floor_half_extent=(6.0, 6.0))
    graph = harness.prepare(sc, "go2", seed=0, config=QUICK).graph
    stop_x = x0 + run + 0.6  # trunk centre: over the crest, all four feet on the platform

    def walk(terrain: object) -> tuple[bool, np.ndarray]:
        robot = Go2(mmnav.RobotProfile.builtin("go2"), terrain=terrain)
        build_world(sc, robot)
        for _ in range(round(9.0 / 0.02)):
            robot.set_command(0.4, 0.0, 0.0, 0.0)
            robot.advance(0.02)
            if robot.fallen() or robot.state().position[0] > stop_x:
                break
        return robot.fallen(), robot.state().position

    fell, p = walk(graph)
    assert not fell and p[0] > stop_x
    assert p[2] > h + 0.25  # standing on the platform
    fell_flat, p_flat = walk(None)
    assert fell_flat or p_flat[0] < stop_x


@pytest.fixture(scope="module")
def terrain_seed0() -> tuple[scenes.Scene, object]:
    """The terrain scene sized for the go2 at tuning seed 0 and the graph the planner builds from its
    simulated LiDAR scan (the robot's own map)."""
    sc = scenes.make_scene("terrain", 0, robot="go2")
    return sc, harness.prepare(sc, "go2", seed=0, config=QUICK).graph


def _walk_on(sc: scenes.Scene, graph: object, start: np.ndarray, vx: float, seconds: float,
             stop_x: float) -> tuple[Go2, set[str]]:
    """A Go2 on ``sc`` with the heights from ``graph``, commanded straight ahead (+x) at ``vx`` until it
    passes ``stop_x`` or falls; also the names of the scene geoms a robot geom other than a foot touched."""
    robot = Go2(mmnav.RobotProfile.builtin("go2"), terrain=graph)
    build_world(sc, robot, position=start)
    m, d = robot.model, robot.data
    feet = set(robot.foot_geoms.tolist())
    ours = set(robot.geom_ids.tolist())
    touched: set[str] = set()
    for _ in range(round(seconds / 0.02)):
        robot.set_command(vx, 0.0, 0.0, 0.0)
        robot.advance(0.02)
        for k in range(d.ncon):
            for a, b in ((d.contact[k].geom1, d.contact[k].geom2), (d.contact[k].geom2, d.contact[k].geom1)):
                if a in ours and a not in feet and b not in ours:
                    touched.add(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, b) or str(b))
        if robot.fallen() or robot.state().position[0] > stop_x:
            break
    return robot, touched


@pytest.mark.slow
def test_walks_off_the_rough_ground_of_the_sized_terrain_scene(terrain_seed0: tuple[scenes.Scene, object]) -> None:
    """From the terrain scene's start, on its height-field bumps, straight ahead: no fall, no foot held
    in the height field (it used to stand still there, 0.2 m from the start, and tip over)."""
    sc, graph = terrain_seed0
    robot, touched = _walk_on(sc, graph, np.asarray(sc.start, dtype=np.float64), 0.4, 5.0, math.inf)
    assert not robot.fallen() and not touched
    assert robot.state().position[0] - sc.start[0] > 1.4  # 2 m commanded over 5 s, the first 0.5 s ramping


@pytest.mark.slow
def test_climbs_the_stairs_of_the_sized_terrain_scene_with_heights_from_its_own_map(
        terrain_seed0: tuple[scenes.Scene, object]) -> None:
    """Up the four 6.7 cm risers onto the platform with the heights, step edges and footholds from the
    planner's graph: no fall, and nothing but the feet touches the stairs (the lower legs used to
    catch the step edges at the first riser)."""
    sc, graph = terrain_seed0
    top = sc.extra["platform_height"]
    robot, touched = _walk_on(sc, graph, np.array([3.0, sc.extra["y_easy"], 0.0]), 0.4, 12.0, 5.4)
    assert not robot.fallen() and not touched
    p = robot.state().position
    assert p[0] > 5.4 and p[2] > top + 0.25  # the trunk over the platform, standing on it
    assert robot.saturated_commands > 0  # the stairs' speed limit applied on the steps


def test_footholds_move_off_step_edges_of_the_map() -> None:
    """A graph-like grid of two levels with a 6 cm riser at x = 1.0 m: a foothold in either cell
    beside the riser moves to the nearest cell off the edge; one on a tread stays; heights are the
    cells' own."""
    from mmnav.sim.legged.terrain_cells import StepCells

    res = 0.1
    xs, ys = np.meshgrid(np.arange(0.05, 2.0, res), np.arange(-0.45, 0.5, res), indexing="ij")
    z = np.where(xs > 1.0, 0.06, 0.0)
    pts = np.column_stack([xs.ravel(), ys.ravel(), z.ravel()])
    cells = StepCells(pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1)), res)
    assert cells.foothold(0.52, 0.03, 0.0, 0.12) == (0.52, 0.03)  # mid-tread: unchanged
    below = cells.foothold(0.97, 0.03, 0.0, 0.12)  # in the last low cell, 3 cm from the riser
    assert below is not None and below[0] <= 0.9 - cells.margin + 1e-9 and below[1] == 0.03
    above = cells.foothold(1.04, 0.03, 0.06, 0.12)  # in the first high cell
    assert above is not None and above[0] >= 1.1 + cells.margin - 1e-9
    assert cells.height(*above, 0.06) == pytest.approx(0.06) and cells.height(0.5, 0.0, 0.0) == pytest.approx(0.0)
    assert cells.foothold(0.97, 0.03, 0.0, 0.02) is None  # no cell off the edge within 2 cm
    assert cells.height(5.0, 0.0, 0.0) is None  # no vertex there
    assert cells.max_height(0.5, 0.0, 1.5, 0.0, 0.0, 0.05) == pytest.approx(0.06)


def test_a_fall_ends_the_closed_loop_with_status_fell(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(Go2, "fallen", lambda self: float(self.data.time) > 1.0)
    path = np.column_stack([np.linspace(0.0, 3.0, 31), np.zeros(31), np.zeros(31)])
    log, summary = harness.closed_loop(_flat((3.0, 0.0)), mmnav.RobotProfile.builtin("go2"), path,
                                       config=harness.SimConfig(time_limit=5.0))
    assert summary["status"] == "fell"
    assert 1.0 <= log.t[-1] + 0.5 <= 1.1  # the tick after the fall, settle time (0.5 s) excluded from log.t


# ------------------------------------------------------- legged figures
@pytest.fixture(scope="module")
def straight_walk() -> harness.SimResult:
    """A 1.6 m straight walk on flat ground (about 5 s of sim), as a SimResult holding the robot."""
    path = np.column_stack([np.linspace(0.0, 1.6, 17), np.zeros(17), np.zeros(17)])
    scene = _flat((1.6, 0.0))
    log, summary = harness.closed_loop(scene, mmnav.RobotProfile.builtin("go2"), path, controller="unicycle",
                                       config=harness.SimConfig(time_limit=8.0))
    assert summary["status"] == "goal", summary["status"]
    nan3 = np.full(3, np.nan)
    return harness.SimResult(scene="flat", robot="go2", planner="given", controller="unicycle", seed=0,
                             status=summary["status"], success=True, time_to_goal=summary["goal_time"],
                             path_length=1.6, travelled_length=1.6, goal_error=summary["goal_error"],
                             position_rmse=nan3, orientation_rmse=nan3, mode_switches=0, energy=summary["energy"],
                             min_clearance=math.inf, contact_time=0.0, stage_times={}, sim_time=summary["sim_time"],
                             real_time_factor=math.nan, log=log, scene_obj=scene,
                             extra={"model": summary["model"], "data": summary["data"], "robot": summary["robot"]})


def test_the_gait_trace_holds_every_control_cycle_on_the_logs_clock(straight_walk: harness.SimResult) -> None:
    from mmnav.sim import figures

    robot = straight_walk.extra["robot"]
    trace, offset = figures.gait_trace(straight_walk)
    assert np.allclose(np.diff(trace.t), 1.0 / robot.cfg.control_rate)
    assert offset == pytest.approx(harness.SimConfig().settle_time, abs=1e-9)
    # the trace holds the 50 Hz log's own samples: same trunk pose at the same instants
    log = straight_walk.log
    inside = log.t + offset <= trace.t[-1] + 1e-9  # the last log sample may follow the last control cycle
    assert inside.sum() >= len(log.t) - 1
    k = np.searchsorted(trace.t, log.t[inside] + offset - 1e-9)
    assert np.allclose(trace.t[k], log.t[inside] + offset, atol=1e-9)
    assert np.allclose(trace.position[k] - [0.0, 0.0, robot.reference_offset()], log.position[inside], atol=1e-12)
    assert np.allclose(trace.rpy[k], log.rpy[inside], atol=1e-9)


def test_the_gait_trace_resolves_the_trot(straight_walk: harness.SimResult) -> None:
    """While walking, the trunk's roll oscillates at the trot's frequency (1 / 0.4 s): the strongest
    frequency of the 250 Hz trace, and the stance pattern alternates diagonal pairs."""
    from mmnav.sim import figures

    trace, _ = figures.gait_trace(straight_walk)
    walking = ~trace.stance.all(axis=1)
    idx = np.nonzero(walking)[0]
    roll = trace.rpy[idx[0]:idx[-1], 0]
    roll = roll - roll.mean()
    freq = np.fft.rfftfreq(len(roll), np.median(np.diff(trace.t)))
    power = np.abs(np.fft.rfft(roll)) ** 2
    band = freq > 0.8  # above the turn-in and the ramp-up
    peak = freq[band][np.argmax(power[band])]
    assert peak == pytest.approx(1.0 / GaitConfig().period, abs=0.35)
    swinging = trace.stance[walking & (trace.stance.sum(axis=1) == 2)]
    assert np.all(swinging[:, 0] == swinging[:, 3]) and np.all(swinging[:, 1] == swinging[:, 2])


def test_tracking_figures_of_a_legged_run_add_a_close_up(straight_walk: harness.SimResult) -> None:
    from mmnav.sim import figures

    for fn in (figures.plot_position, figures.plot_orientation):
        fig = fn(straight_walk)
        assert len(fig.axes) == 6  # x/y/z or roll/pitch/yaw, each over the run and over 2 s
        lo, hi = fig.axes[1].get_xlim()
        assert hi - lo == pytest.approx(2.0)
        line = fig.axes[0].get_lines()[-1]
        assert len(line.get_xdata()) > 4 * len(straight_walk.log.t)  # the 250 Hz series, not the 50 Hz log


def test_mid_stride_moment_and_its_render(straight_walk: harness.SimResult, tmp_path: object) -> None:
    import os

    from mmnav.sim import figures

    t = figures.mid_stride_time(straight_walk)
    assert t is not None and 0.0 < t < straight_walk.log.t[-1] + 0.1
    trace, offset = figures.gait_trace(straight_walk)
    k = int(np.argmin(np.abs(trace.t - offset - t)))
    assert trace.stance[k].sum() == 2 and np.all(np.abs(trace.swing_phase[k][~trace.stance[k]] - 0.5) < 0.1)
    with pytest.raises(ValueError, match="t must lie in the run"):
        figures.render_moment(straight_walk, -1.0, "x.png")
    with pytest.raises(ValueError, match="gait trace"):
        figures.render_moment(dataclasses.replace(straight_walk, extra={}), t, "x.png")
    if not os.environ.get("MUJOCO_GL"):
        pytest.skip("rendering needs MUJOCO_GL (egl or osmesa)")
    out = figures.render_moment(straight_walk, t, os.path.join(str(tmp_path), "mid_stride.png"), 320, 240)
    if out is None:
        pytest.skip("no OpenGL context")
    import matplotlib.image

    image = matplotlib.image.imread(out)
    assert image.shape[:2] == (240, 320) and image[..., :3].std() > 0.02  # a picture, not a blank frame


def test_go2_gets_scenes_sized_for_it() -> None:
    """The go2's doorway is narrower than the artaban's, in the same place between width and diameter."""
    go2 = mmnav.RobotProfile.builtin("go2")
    s = scenes.make_scene("doorway", 0, robot="go2")
    assert s.robot == "go2" and go2.width < s.extra["door_width"] < 2 * go2.circumscribed_radius
    assert s.extra["door_width"] < scenes.DOOR_WIDTH


def test_bench_grid_runs_the_go2_on_scenes_sized_for_it() -> None:
    """``mmnav bench --robot go2 --controllers ...``: heading_astar with those controllers only, each task
    naming the go2 (run_scene_task builds its scene sized for it); a bad controller name is a ValueError."""
    from mmnav.sim import bench

    tasks = bench.grid_tasks([1000, 1001], ["terrain", "bay"], drone=False, robot="go2", controllers=["multi"])
    assert [(t.scene, t.robot, t.seed, t.pairs) for t in tasks] == [
        (sc, "go2", s, (("heading_astar", "multi"),)) for sc in ("terrain", "bay") for s in (1000, 1001)]
    assert len(bench.configurations(["bay"], drone=False)) == 4  # the default grid keeps astar x multi
    with pytest.raises(ValueError, match="'walk'"):
        bench.configurations(["bay"], drone=False, robot="go2", controllers=["walk"])

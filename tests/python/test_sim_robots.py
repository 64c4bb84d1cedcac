"""Robot models: the quadruped proxy tracks body velocities on flat ground, the
quadrotor hovers, follows a velocity step and yaws the right way."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import mmnav  # noqa: E402
from mmnav.sim import robots, scenes  # noqa: E402


def _flat(start_z: float = 0.0) -> scenes.Scene:
    return scenes.Scene(name="flat", seed=0, boxes=[], start=np.array([0.0, 0.0, start_z]), goal=np.ones(3),
                        start_heading=0.3, goal_heading=None, sensor_poses=np.zeros((1, 3)),
                        floor_half_extent=(30.0, 30.0))


def _hold(robot: robots.SimRobot, duration: float, cmd: tuple[float, float, float, float]) -> list[robots.SimState]:
    robot.set_command(*cmd)
    out = []
    for _ in range(round(duration / 0.02)):
        robot.advance(0.02)
        out.append(robot.state())
    return out


@pytest.fixture(scope="module")
def quadruped_run() -> dict[str, list[robots.SimState]]:
    robot = robots.QuadrupedProxy(mmnav.RobotProfile.builtin("artaban"))
    robots.build_world(_flat(), robot)
    runs = {"stand": _hold(robot, 1.0, (0, 0, 0, 0))}
    for name, cmd in [("vx", (0.6, 0, 0, 0)), ("vy", (0, 0.3, 0, 0)), ("yaw", (0, 0, 0, 0.8)),
                      ("arc", (0.5, 0, 0, 0.5)), ("back", (-0.3, -0.2, 0, -0.4))]:
        runs[name] = _hold(robot, 2.5, cmd)
    return runs


def test_quadruped_stands_level_at_its_height(quadruped_run: dict) -> None:
    s = quadruped_run["stand"][-1]
    cfg = robots.QuadrupedConfig()
    assert s.position[2] == pytest.approx(cfg.stand_height, abs=0.02)
    assert abs(s.rpy[0]) < 0.01 and abs(s.rpy[1]) < 0.01
    assert np.linalg.norm(s.velocity_world) < 0.01


@pytest.mark.parametrize("name,cmd", [("vx", (0.6, 0, 0.0)), ("vy", (0, 0.3, 0)), ("yaw", (0, 0, 0.8)),
                                      ("arc", (0.5, 0, 0.5)), ("back", (-0.3, -0.2, -0.4))])
def test_quadruped_tracks_body_velocity(quadruped_run: dict, name: str, cmd: tuple) -> None:
    settled = quadruped_run[name][50:]  # after 1 s
    meas = np.array([[s.velocity_body[0], s.velocity_body[1], s.omega_body[2]] for s in settled])
    mean_err = np.abs(meas.mean(axis=0) - np.asarray(cmd))
    assert np.all(mean_err < np.array([0.05, 0.05, 0.08])), (meas.mean(axis=0), cmd)
    # the gait makes it oscillate, but it stays a bounded ripple
    assert np.all(meas.std(axis=0) < np.array([0.08, 0.08, 0.15]))
    # and the trunk stays upright
    assert max(abs(s.rpy[0]) for s in settled) < 0.3 and max(abs(s.rpy[1]) for s in settled) < 0.3


def test_quadruped_feels_terrain_pitch_on_a_ramp() -> None:
    """On a 12 deg ramp the trunk pitches with the ground (nose up = negative pitch)."""
    ramp = scenes._ramp("ramp", 1.0, 6.0, 0.0, 3.0, 0.0, 5.0 * math.tan(math.radians(12.0)))
    scene = _flat()
    scene.boxes = [ramp]
    scene.start_heading = 0.0
    robot = robots.QuadrupedProxy(mmnav.RobotProfile.builtin("artaban"))
    robots.build_world(scene, robot)
    _hold(robot, 0.5, (0, 0, 0, 0))
    states = _hold(robot, 6.0, (0.6, 0, 0, 0))
    on_ramp = [s for s in states if 2.2 < s.position[0] < 4.8]
    assert on_ramp, "never reached the ramp"
    pitch = np.mean([s.rpy[1] for s in on_ramp])
    assert pitch == pytest.approx(-math.radians(12.0), abs=math.radians(3.0))
    # the height follows the ramp surface: trunk z - ground(x) ~ standing height
    ground = np.array([(s.position[0] - 1.0) * math.tan(math.radians(12.0)) for s in on_ramp])
    clearance = np.array([s.position[2] for s in on_ramp]) - ground
    assert np.all(np.abs(clearance - robots.QuadrupedConfig().stand_height) < 0.08)


@pytest.fixture(scope="module")
def drone_run() -> dict:
    robot = robots.Quadrotor(mmnav.RobotProfile.builtin("x3"))
    robots.build_world(_flat(2.0), robot)
    return {"robot": robot, "hover": _hold(robot, 2.0, (0, 0, 0, 0)), "step": _hold(robot, 4.0, (1.0, 0.0, 0, 0)),
            "climb": _hold(robot, 3.0, (0, 0, 0.5, 0)), "yaw": _hold(robot, 3.0, (0, 0, 0, 0.8))}


def test_drone_hovers_stably(drone_run: dict) -> None:
    hover = drone_run["hover"]
    pos = np.array([s.position for s in hover])
    assert np.abs(pos - [0.0, 0.0, 2.0]).max() < 0.02
    assert max(max(abs(s.rpy[0]), abs(s.rpy[1])) for s in hover) < 0.01
    assert abs(hover[-1].rpy[2] - 0.3) < 0.01  # holds the initial heading


def test_drone_follows_a_velocity_step(drone_run: dict) -> None:
    step = drone_run["step"]
    yaw = 0.3
    along = np.array([s.velocity_world[:2] @ [math.cos(yaw), math.sin(yaw)] for s in step])
    t = np.arange(1, len(step) + 1) * 0.02
    # rise to 90% of the step within 1.5 s, settle within 10%, hold altitude
    assert t[np.argmax(along > 0.9)] < 1.5
    assert np.all(np.abs(along[t > 2.0] - 1.0) < 0.1)
    assert max(abs(s.position[2] - 2.0) for s in step) < 0.05
    climb = drone_run["climb"]
    vz = np.array([s.velocity_world[2] for s in climb])
    assert np.all(np.abs(vz[75:] - 0.5) < 0.06)


def test_drone_yaw_rate_command_and_reaction_torque_sign(drone_run: dict) -> None:
    yaw = drone_run["yaw"]
    rate = np.array([s.omega_body[2] for s in yaw])
    assert np.all(np.abs(rate[50:] - 0.8) < 0.08)
    # open loop: more thrust on the clockwise pair (FL, RR) must yaw the body counter-clockwise (+z)
    robot = robots.Quadrotor(mmnav.RobotProfile.builtin("x3"))
    model, data = robots.build_world(_flat(2.0), robot)
    hover = robot.mass * robots.GRAVITY / 4
    names = [n for n, *_ in robots.Quadrotor.ROTORS]
    for k, n in enumerate(names):
        data.ctrl[k] = hover + (0.3 if n in ("FL", "RR") else -0.3)
    for _ in range(100):
        mujoco.mj_step(model, data)
    assert robot.state().omega_body[2] > 0.1
    assert abs(robot.state().omega_body[0]) < 1e-6 and abs(robot.state().omega_body[1]) < 1e-6


@pytest.mark.parametrize("rise,climbs", [(0.10, True), (0.25, False)])
def test_quadruped_climbs_steps_within_its_limit_only(rise: float, climbs: bool) -> None:
    """0.10 m stairs (within the artaban's 0.15 m step limit) are climbed; a 0.25 m step is not."""
    n = round(0.5 / rise) - 1
    boxes = scenes._stairs("s", 3.0 - n * 0.3, 0.0, 1.6, rise, 0.3, n)
    boxes.append(scenes.Box("platform", (6.0, 0.0, 0.25), (3.0, 1.5, 0.25), scenes.GROUND))
    scene = _flat()
    scene.boxes = boxes
    scene.start_heading = 0.0
    scene.start = np.array([3.0 - n * 0.3 - 1.0, 0.0, 0.0])
    robot = robots.QuadrupedProxy(mmnav.RobotProfile.builtin("artaban"))
    robots.build_world(scene, robot)
    _hold(robot, 0.5, (0, 0, 0, 0))
    states = _hold(robot, 14.0, (0.5, 0, 0, 0))
    final = states[-1]
    on_platform = final.position[2] - robots.QuadrupedConfig().stand_height > 0.4
    assert on_platform == climbs, final.position
    assert max(max(abs(s.rpy[0]), abs(s.rpy[1])) for s in states) < 0.6  # never near tipping over
    if climbs:
        assert robot.stumbles >= 4  # the feet stepped up by the stumble reflex


def _random_pose(robot: robots.SimRobot, rng: np.random.Generator) -> None:
    """A random base orientation (unnormalised quaternion, as integration leaves it) and velocity."""
    d = robot.data
    d.qpos[robot.qadr + 3:robot.qadr + 7] = rng.normal(size=4) * rng.uniform(0.9, 1.1)
    d.qvel[robot.vadr:robot.vadr + 6] = rng.normal(size=6)


def test_quadrotor_attitude_loop_matches_the_matrix_form() -> None:
    """The attitude loop on floats gives the rotor commands of the geometric controller written with
    numpy matrices (M = -k_R e_R - k_W e_W + W x J W, e_R = vee((R_d^T R - R^T R_d) / 2))."""
    rng = np.random.default_rng(3)
    robot = robots.Quadrotor(mmnav.RobotProfile.builtin("x3"))
    robots.build_world(_flat(1.5), robot)
    for _ in range(50):
        _random_pose(robot, rng)
        robot.set_command(*rng.uniform(-1.0, 1.0, size=4))
        robot._velocity_loop(0.02)
        robot._attitude_loop()
        s = robot.state()
        r = robots.quat_to_matrix(s.quat)
        f_des = robot.mass * (robot._acc_des + np.array([0.0, 0.0, robots.GRAVITY]))
        b3 = f_des / np.linalg.norm(f_des)
        b2 = np.cross(b3, [math.cos(robot._yaw_des), math.sin(robot._yaw_des), 0.0])
        b2 /= np.linalg.norm(b2)
        rd = np.column_stack([np.cross(b2, b3), b2, b3])
        e = 0.5 * (rd.T @ r - r.T @ rd)
        w = s.omega_body
        e_w = w - r.T @ rd @ np.array([0.0, 0.0, robot._yaw_rate_des])
        moment = -robot.k_r * np.array([e[2, 1], e[0, 2], e[1, 0]]) - robot.k_w * e_w + np.cross(w, robot.inertia * w)
        thrust = np.linalg.solve(robot.allocation, np.concatenate([[f_des @ r[:, 2]], moment]))
        np.testing.assert_allclose(robot.data.ctrl, np.clip(thrust, 0.0, robot.cfg.max_thrust), rtol=1e-12, atol=1e-12)


def test_quadruped_servo_and_balance_inputs_match_the_matrix_form() -> None:
    """The proxy's velocity servos see v_body = R^T v_world and its balance torque is k R^T (z_B x n)
    (n the stance-feet normal), as written with numpy matrices."""
    rng = np.random.default_rng(4)
    robot = robots.QuadrupedProxy(mmnav.RobotProfile.builtin("artaban"))
    robots.build_world(_flat(), robot)
    robot.set_command(0.4, 0.1, 0.0, 0.2)
    for _ in range(50):
        _random_pose(robot, rng)
        before = list(robot._integral)
        robot._update_control(0.01)
        s = robot.state()
        r = robots.quat_to_matrix(s.quat)
        v_body = r.T @ s.velocity_world
        measured = np.array([v_body[0], v_body[1], s.omega_body[2]])
        scale = robot.cfg.swing_speed_scale if robot._swing_leg >= 0 else 1.0
        command = np.array([0.4 * scale, 0.1 * scale, 0.2])
        raw = np.array(before) + (command - measured) * 0.01
        np.testing.assert_allclose(np.array(robot._integral)[2], np.clip(raw[2], -0.6, 0.6), rtol=0, atol=1e-12)
        err = r.T @ np.cross(r[:, 2], robot._feet_normal)
        np.testing.assert_allclose(robot.data.ctrl[7:9], robot.cfg.balance_stiffness * err[:2], rtol=0, atol=1e-9)

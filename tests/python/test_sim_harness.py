"""The closed loop: quadruped through the doorway, and the full chain end to end."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import mmnav  # noqa: E402
from mmnav.sim import harness, lidar, scenes  # noqa: E402

QUICK = harness.SimConfig(lidar=lidar.LidarConfig(num_azimuth=360, num_ground_beams=64, num_upper_beams=24))
needs_planner = pytest.mark.skipif(not all(hasattr(mmnav, n) for n in ("build_map", "build_graph", "plan")),
                                   reason="the map/graph/plan stages are not in this build")


def _walls_only_doorway() -> scenes.Scene:
    s = scenes.make_scene("doorway", 0)
    walls = [b for b in s.boxes if b.name.startswith("wall")]
    dy = s.extra["door_y"]
    return dataclasses.replace(s, boxes=walls, start=np.array([0.6, dy, 0.0]), goal=np.array([5.0, dy, 0.0]),
                               start_heading=0.0, goal_heading=None)


def test_quadruped_passes_the_door_aligned_without_contact() -> None:
    """Straight line through the 0.70 m door: the 0.45 m-wide body fits only aligned."""
    scene = _walls_only_doorway()
    path = np.linspace(scene.start, scene.goal, 45)
    robot = mmnav.RobotProfile.builtin("artaban")
    log, summary = harness.closed_loop(scene, robot, path, controller="multi", config=harness.SimConfig(
        time_limit=25.0))
    assert summary["status"] == "goal", summary["status"]
    assert summary["goal_error"] <= scene.goal_tolerance
    assert not log.contact.any()
    # it really went through the door: crossed the wall plane within the opening
    wx, dy = scene.extra["wall_x"], scene.extra["door_y"]
    k = np.argmin(np.abs(log.position[:, 0] - wx))
    assert abs(log.position[k, 1] - dy) < 0.5 * scenes.DOOR_WIDTH - 0.5 * robot.width
    assert abs(math.degrees(log.rpy[k, 2])) < 10.0
    # clearance is exact geometry: at the door, the body is within the door's slack of the frame
    slack = 0.5 * (scenes.DOOR_WIDTH - robot.width)
    assert 0.0 < log.clearance.min() <= slack + 0.01


def test_a_misaligned_body_touches_the_door_frame() -> None:
    """The contact monitor is not blind: driving the body across the wall sideways hits it."""
    scene = _walls_only_doorway()
    scene = dataclasses.replace(scene, start=np.array([1.5, scene.extra["door_y"], 0.0]), start_heading=math.pi / 2,
                                goal=np.array([5.0, scene.extra["door_y"], 0.0]))
    path = np.linspace(scene.start, scene.goal, 40)
    cfg = harness.SimConfig(time_limit=10.0,
                            controller_config=mmnav.ControllerConfig(yaw_policy="hold"))
    log, summary = harness.closed_loop(scene, mmnav.RobotProfile.builtin("artaban"), path, controller="omni",
                                       config=cfg)
    assert log.contact.any()
    assert log.clearance.min() <= 0.0


def test_bad_choices_raise_naming_them() -> None:
    with pytest.raises(ValueError, match="planner must be one of"):
        harness.run("doorway", planner="rrt")
    with pytest.raises(ValueError, match="controller must be one of"):
        harness.run("doorway", controller="bicycle")
    with pytest.raises(ValueError, match="scene must be one of"):
        harness.run("moon")
    with pytest.raises(ValueError, match="control_rate"):
        harness.SimConfig(control_rate=0).validate()


@needs_planner
def test_short_doorway_run_reaches_goal_without_contact() -> None:
    """Full chain (scan, map, graph, plan, pursuit, physics) from 1.5 m before the door to 2 m past it.

    The whole doorway scene, from its seeded starts, is the experiment (success rate in
    benchmarks/results/sim_experiments.md); this short run is the one that must always pass."""
    s = scenes.make_scene("doorway", 0)
    wx, dy = s.extra["wall_x"], s.extra["door_y"]
    short = dataclasses.replace(s, start=np.array([wx - 1.5, dy, 0.0]), start_heading=0.0,
                                goal=np.array([wx + 2.0, dy, 0.0]), goal_heading=None,
                                boxes=[b for b in s.boxes if b.name.startswith("wall")])
    r = harness.run(short, "artaban", seed=0, config=QUICK)
    assert r.plan.found
    assert r.success, r.status
    assert r.contact_time == 0.0 and r.min_clearance > 0.0
    assert r.goal_error <= short.goal_tolerance
    assert set(r.stage_times) >= {"lidar", "map", "graph", "plan", "reference", "simulate"}
    assert np.all(np.isfinite(r.position_rmse)) and np.all(np.isfinite(r.orientation_rmse))
    # determinism: the same inputs give the same ground truth
    r2 = harness.run(short, "artaban", seed=0, config=QUICK)
    assert np.array_equal(r.log.position, r2.log.position)


@needs_planner
def test_demo_command_writes_its_files(tmp_path: os.PathLike) -> None:
    """``mmnav demo`` runs the doorway scene end to end and writes figures, trajectories and the report."""
    from mmnav import cli

    out = os.path.join(os.fspath(tmp_path), "demo")
    assert cli.main(["demo", "--out", out]) == 0
    for name in ("report.md", "truth.csv", "reference.csv", "path.csv", "metrics.json", "topdown.png",
                 "position.png", "orientation.png"):
        assert os.path.getsize(os.path.join(out, name)) > 0, name
    with open(os.path.join(out, "report.md"), encoding="utf-8") as fh:
        report = fh.read()
    assert "mmnav simulation: doorway" in report and "time to goal" in report and "mode switches" in report
    import json

    with open(os.path.join(out, "metrics.json"), encoding="utf-8") as fh:
        metrics = json.load(fh)
    assert metrics["success"] is True  # the demo's doorway run reaches the goal without contact
    truth = np.genfromtxt(os.path.join(out, "truth.csv"), delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert len(truth) > 100
    # the logged ground truth ends at the goal that metrics.json reports
    goal = scenes.make_scene("doorway", 0).goal
    end = np.array([truth["x_m"][-1], truth["y_m"][-1], truth["z_m"][-1]])
    assert np.linalg.norm(end - goal) == pytest.approx(metrics["goal_error_m"], abs=1e-3)


@needs_planner
def test_plan_command_on_a_users_cloud(tmp_path: os.PathLike) -> None:
    """``mmnav plan CLOUD``: the path starts and ends where asked, the files exist."""
    import argparse

    from mmnav.sim import cli_commands

    scene = scenes.make_scene("doorway", 3)
    cloud = lidar.scan_scene(scene, QUICK.lidar).points
    cloud_path = os.path.join(os.fspath(tmp_path), "scan.npy")
    np.save(cloud_path, cloud)
    out = os.path.join(os.fspath(tmp_path), "plan", "path.csv")
    parser = argparse.ArgumentParser(prog="mmnav")
    cli_commands.add_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["plan", cloud_path, "--start", *map(str, scene.start), "--goal", *map(str, scene.goal),
                              "--goal-heading", "1.0", "-o", out, "--no-progress"])
    assert args.func(args) == 0
    path = np.loadtxt(out, delimiter=",", skiprows=1)
    assert path.shape[1] == 4
    assert np.linalg.norm(path[0, :2] - scene.start[:2]) < 0.2
    assert np.linalg.norm(path[-1, :2] - scene.goal[:2]) < 0.2
    # the path never enters an obstacle box (ground truth from the scene definition)
    assert scene.obstacle_distance(path[:, :3] + [0.0, 0.0, 0.3]).min() > 0.0
    assert os.path.getsize(out.replace(".csv", "_trajectory.csv")) > 0
    assert os.path.getsize(out.replace(".csv", ".png")) > 0
    # an unreachable goal is a status (exit 2), not a crash
    args = parser.parse_args(["plan", cloud_path, "--start", *map(str, scene.start), "--goal", "50", "50", "0",
                              "-o", out, "--no-progress"])
    assert args.func(args) == 2


@pytest.mark.parametrize("gap", [0.05, 0.3, 0.55, 2.0])
def test_clearance_is_the_exact_body_to_wall_distance(gap: float) -> None:
    """The monitor's clearance equals the analytic gap between the trunk's front face and a wall."""
    from mmnav.sim import robots

    wall = scenes._wall("wall", 3.0, -2.0, 3.0, 2.0, 1.5, thickness=0.2)
    robot = robots.QuadrupedProxy(mmnav.RobotProfile.builtin("artaban"))
    x = 3.0 - 0.1 - gap - 0.5 * robot.profile.length
    scene = scenes.Scene(name="wall", seed=0, boxes=[wall], start=np.array([x, 0.0, 0.0]), goal=np.ones(3),
                         start_heading=0.0, goal_heading=None, sensor_poses=np.zeros((1, 3)))
    model, data = robots.build_world(scene, robot)
    monitor = harness._ContactMonitor(scene, model, data, robot, margin=0.6)
    clearance = monitor.clearance(robot.state().position)
    if gap <= 0.6:
        assert clearance == pytest.approx(gap, abs=1e-6)
    else:  # beyond the margin the monitor reports a lower bound
        assert 0.0 < clearance <= gap
    assert not monitor.contact()


def test_energy_proxy_grows_with_motion() -> None:
    """Standing still costs (almost) nothing in the |F v| proxy; walking costs more."""
    from mmnav.sim import robots

    flat = scenes.Scene(name="flat", seed=0, boxes=[], start=np.zeros(3), goal=np.ones(3), start_heading=0.0,
                        goal_heading=None, sensor_poses=np.zeros((1, 3)), floor_half_extent=(20.0, 20.0))
    robot = robots.QuadrupedProxy(mmnav.RobotProfile.builtin("artaban"))
    robots.build_world(flat, robot)
    robot.set_command(0, 0, 0, 0)
    robot.advance(1.0)
    standing = robot.advance(2.0)
    robot.set_command(0.6, 0, 0, 0)
    robot.advance(1.0)
    walking = robot.advance(2.0)
    assert standing < 1.0  # [J] over 2 s
    # walking at 0.6 m/s against the feet's sliding friction (mu = 0.08) costs about mu m g v t
    mu, mass = robots.QuadrupedConfig().foot_friction, robot.model.body_subtreemass[robot.body_id]
    expected = mu * mass * robots.GRAVITY * 0.6 * 2.0
    assert 0.5 * expected < walking < 2.0 * expected


def test_plan_command_on_a_ros_bag_with_settings(tmp_path: os.PathLike) -> None:
    """``mmnav plan run.bag --topic /points --config FILE --set ...``: the bag's
    scan gives the same path as the same points from a file; two cloud topics
    need --topic; a bad --set key is exit 2 before any work."""
    import argparse

    pytest.importorskip("rosbags")
    from test_io_rosbag import ROS2, _pointcloud2, _write_bag

    from mmnav import cli
    from mmnav.sim import cli_commands

    scene = scenes.make_scene("doorway", 3)
    cloud = lidar.scan_scene(scene, QUICK.lidar).points.astype(np.float32).astype(np.float64)
    tmp = Path(os.fspath(tmp_path))
    bag = _write_bag(tmp, "sqlite3", {"/points": ("sensor_msgs/msg/PointCloud2", [_pointcloud2(ROS2, cloud)]),
                                      "/other": ("sensor_msgs/msg/PointCloud2", [_pointcloud2(ROS2, cloud[:10])])})
    np.save(tmp / "scan.npy", cloud)
    (tmp / "run.yaml").write_text("planner:\n  heading_weight: 0.5\n")
    parser = argparse.ArgumentParser(prog="mmnav")
    cli_commands.add_commands(parser.add_subparsers(dest="command"))
    common = ["--start", *map(str, scene.start), "--goal", *map(str, scene.goal), "--no-progress",
              "--config", str(tmp / "run.yaml"), "--set", "controller.model=omni"]
    paths = []
    for source, extra in ((str(bag), ["--topic", "/points"]), (str(tmp / "scan.npy"), [])):
        out = str(tmp / f"{len(paths)}" / "path.csv")
        args = parser.parse_args(["plan", source, *extra, *common, "-o", out])
        assert args.func(args) == 0
        paths.append(np.loadtxt(out, delimiter=",", skiprows=1))
    np.testing.assert_array_equal(paths[0], paths[1])
    with pytest.raises(ValueError, match=r"/points.*/other|/other.*/points"):
        args = parser.parse_args(["plan", str(bag), *common, "-o", str(tmp / "x.csv")])
        args.func(args)
    assert cli.main(["plan", str(bag), "--topic", "/points", *common, "--set", "planner.bogus=1",
                     "-o", str(tmp / "x.csv")]) == 2

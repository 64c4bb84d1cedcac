"""Online sensing in the MuJoCo harness: onboard LiDAR, replanning, the changed-world scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import mmnav  # noqa: E402
from mmnav.sim import harness, lidar, online, robots, scenes  # noqa: E402

QUICK_LIDAR = {"num_azimuth": 360, "num_ground_beams": 64, "num_upper_beams": 24}
QUICK = harness.SimConfig(lidar=lidar.LidarConfig(**QUICK_LIDAR))


def _survey(scene: scenes.Scene, seed: int) -> np.ndarray:
    cfg = lidar.LidarConfig(**QUICK_LIDAR, max_range=scene.lidar_max_range)
    return lidar.scan_scene(scene, cfg, seed=seed).points


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, int], tuple[harness.SimResult, harness.SimResult]]:
    """(online, static survey) results of each changed scene on two seeds, computed once."""
    out = {}
    for name in scenes.CHANGED_SCENES:
        for seed in (0, 1):
            sc = scenes.make_scene(name, seed)
            prior = _survey(sc, seed)
            on = harness.run(sc, sensing="online", cloud=prior, seed=seed, config=QUICK)
            static = harness.run(sc, cloud=prior, seed=seed, config=QUICK)
            out[(name, seed)] = (on, static)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", scenes.CHANGED_SCENES)
@pytest.mark.parametrize("seed", [0, 1])
def test_online_run_reaches_the_goal_and_the_survey_run_does_not(runs, name: str, seed: int) -> None:  # noqa: ANN001
    on, static = runs[(name, seed)]
    assert on.success, (on.status, on.replan_reasons)
    assert on.contact_time == 0.0 and on.min_clearance > 0.0
    assert on.goal_error <= on.scene_obj.goal_tolerance
    # the change was found while driving: replans happened, each timed
    assert on.replans > 0 and "blocked" in on.replan_reasons
    assert len(on.replan_times) == on.replans and np.all(on.replan_times > 0)
    assert on.scans >= 10 * on.sim_time * 0.9  # the onboard LiDAR ran at 10 Hz
    assert on.stale_distance >= 0.0 and on.stale_distance < on.travelled_length
    # the static survey predates the change: its plan runs into it
    assert not static.success
    assert static.contact_time > 0.0 or static.status.startswith(("no_plan", "timeout"))


@pytest.mark.slow
def test_online_run_detours_through_the_open_door(runs) -> None:  # noqa: ANN001
    on, static = runs[("unknown_door", 0)]
    ex = on.scene_obj.extra
    k = int(np.argmin(np.abs(on.log.position[:, 0] - ex["wall_x"])))
    assert abs(on.log.position[k, 1] - ex["open_door_y"]) < 0.5 * ex["door_width"]
    first = np.asarray(on.snapshots[0][2])  # the first plan went through the (then open) nearer door
    k0 = int(np.argmin(np.abs(first[:, 0] - ex["wall_x"])))
    assert abs(first[k0, 1] - ex["closed_door_y"]) < 0.5 * ex["door_width"]


def test_start_cannot_see_the_change() -> None:
    """No onboard ray from the start pose hits a box that appeared since the survey."""
    for name in scenes.CHANGED_SCENES:
        for seed in range(5):
            sc = scenes.make_scene(name, seed)
            robot = robots.make_robot(mmnav.RobotProfile.builtin(sc.robot))
            model, data = robots.build_world(sc, robot)
            sensor = lidar.OnboardLidar(model, data, robot.geom_ids, lidar.onboard_config(0.6), 0.15)
            hits = sensor.cast(sensor.origin(robot.state().position)).geom
            appeared = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in sc.appeared}
            assert appeared and not appeared & set(hits.tolist()), (name, seed)


def test_onboard_rays_exclude_the_robot_geoms() -> None:
    sc = scenes.make_scene("boxes_dropped", 0)
    robot = robots.make_robot(mmnav.RobotProfile.builtin("artaban"))
    model, data = robots.build_world(sc, robot)
    origin = robot.state().position + np.array([0.0, 0.0, 0.15])
    cfg = lidar.onboard_config(0.6)
    # without the exclusion the downward rays hit the trunk and the legs
    dirs = cfg.directions()
    gid, dist = np.zeros(len(dirs), np.int32), np.zeros(len(dirs))
    mujoco.mj_multiRay(model, data, origin, np.ascontiguousarray(dirs.ravel()), None, 1, -1, gid, dist, None,
                       len(dirs), cfg.max_range)
    assert set(gid[gid >= 0].tolist()) & set(robot.geom_ids.tolist())
    sensor = lidar.OnboardLidar(model, data, robot.geom_ids, cfg, 0.15)
    scan = sensor.cast(origin)
    assert len(scan.points) > 1000
    assert not set(scan.geom.tolist()) & set(robot.geom_ids.tolist())
    assert np.all(np.linalg.norm(scan.points - origin, axis=1) >= cfg.min_range - 0.05)


def test_survey_world_drops_appeared_and_restores_vanished_boxes() -> None:
    sc = scenes.make_scene("boxes_dropped", 3)
    before = sc.survey_world()
    names_now, names_before = {b.name for b in sc.boxes}, {b.name for b in before.boxes}
    assert set(sc.appeared) <= names_now and not set(sc.appeared) & names_before
    assert {b.name for b in sc.vanished} <= names_before - names_now
    assert scenes.make_scene("doorway", 0).survey_world().boxes == scenes.make_scene("doorway", 0).boxes


def test_changed_scenes_are_seeded() -> None:
    for name in scenes.CHANGED_SCENES:
        a, b = scenes.make_scene(name, 0), scenes.make_scene(name, 1)
        assert scenes.make_scene(name, 0).extra == a.extra
        assert a.extra != b.extra
        assert name in scenes.SCENE_NAMES


def _box_faces(edge: float, height: float, n: int = 3000) -> np.ndarray:
    """Points on the four sides and the top of a box standing at the origin [m]."""
    g = np.random.default_rng(0)
    u, v = g.uniform(-0.5 * edge, 0.5 * edge, n), g.uniform(0.0, height, n)
    h = 0.5 * edge
    sides = [np.column_stack([np.full(n, s * h), u, v]) for s in (-1, 1)]
    sides += [np.column_stack([u, np.full(n, s * h), v]) for s in (-1, 1)]
    top = np.column_stack([u, g.uniform(-h, h, n), np.full(n, height)])
    return np.ascontiguousarray(np.vstack([*sides, top]))


def test_triggers() -> None:
    """blocked, strayed and new_goal from the Python online planner, on a synthetic cloud."""
    robot = mmnav.RobotProfile.builtin("artaban")
    sc = mmnav.scenes.flat_boxes(size=(8.0, 6.0), n_boxes=0, seed=0)
    planner = online.PyOnlinePlanner(robot)
    planner.insert_prior(sc.points)
    planner.set_goal([3.0, 0.0, 0.0])
    assert planner.replan_reason([-3.0, 0.0, 0.0]) == "new_goal"
    plan = planner.replan([-3.0, 0.0, 0.0], 0.0)
    assert plan.found
    assert planner.replan_reason([-3.0, 0.0, 0.0]) is None
    assert planner.replan_reason([-1.0, 1.2, 0.0]) == "strayed"
    # a box appears on the path 1 m ahead: blocked within the 3 m horizon, not from 5 m back
    planner.insert(_box_faces(0.6, 0.6), np.array([-2.0, 0.0, 0.6, 1.0, 0.0, 0.0, 0.0]))
    assert planner.replan_reason([-1.0, 0.0, 0.0]) == "blocked"
    planner.horizon = 0.5
    assert planner.replan_reason([-2.9, 0.0, 0.0]) is None
    assert planner.replan([-1.0, 0.0, 0.0], 0.0).found
    planner.set_goal([3.0, 1.0, 0.0])
    assert planner.replan_reason([-1.0, 0.0, 0.0]) == "new_goal"


def test_bad_input() -> None:
    with pytest.raises(ValueError, match=r"sensing must be one of \['survey', 'online'\]"):
        harness.run("doorway", sensing="bogus")
    with pytest.raises(ValueError, match="scan_rate"):
        harness.SimConfig(scan_rate=0.0).validate()
    with pytest.raises(ValueError, match="replan_check_period"):
        harness.SimConfig(replan_check_period=0.01).validate()
    with pytest.raises(ValueError, match="online prior"):
        harness.run("doorway", sensing="online", cloud=np.zeros((5, 2)))
    with pytest.raises(ValueError, match="algorithm"):
        online.PyOnlinePlanner("artaban", algorithm="dijkstra")
    with pytest.raises(ValueError, match="set_goal"):
        online.PyOnlinePlanner("artaban").replan([0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="goal"):
        online.PyOnlinePlanner("artaban").set_goal([0.0, math.nan, 0.0])


def test_path_progress() -> None:
    path = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 0.0]])
    s, d, cum = online.path_progress(path, np.array([1.0, 0.3, 0.0]))
    assert s == pytest.approx(1.0) and d == pytest.approx(0.3) and cum[-1] == pytest.approx(4.0)
    s, d, _ = online.path_progress(path, np.array([2.5, 1.0, 0.0]))
    assert s == pytest.approx(3.0) and d == pytest.approx(0.5)


@pytest.mark.slow
def test_demo_online_stage_writes_the_three_moments(tmp_path) -> None:  # noqa: ANN001
    from mmnav.cli import DemoContext, demo_stages
    from mmnav.sim.cli_commands import demo_sim_online

    assert demo_sim_online in demo_stages()
    ctx = DemoContext(out_dir=tmp_path, seed=0, robot=mmnav.RobotProfile.builtin("artaban"))
    demo_sim_online(ctx)
    png = tmp_path / "online_moments.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "online" / "metrics.json").is_file()
    report = "".join(ctx.report)
    assert "unknown_door" in report and "replans (triggers)" in report and "online_moments.png" in report


def test_cli_no_prior_needs_online(capsys: pytest.CaptureFixture[str]) -> None:
    from mmnav import cli

    assert cli.main(["sim", "boxes_dropped", "--no-prior"]) == 2
    assert "--no-prior needs --online" in capsys.readouterr().err


def test_bench_runs_changed_scenes_with_both_sensings() -> None:
    from mmnav.sim import bench

    assert set(scenes.CHANGED_SCENES) <= set(bench.BENCH_SCENES)
    assert bench.configurations(["unknown_door"], drone=False) == [("unknown_door", "artaban", "heading_astar",
                                                                    "multi")]
    rows = [{"scene": "unknown_door", "planner": "heading_astar", "controller": "multi", "seed": s,
             "sensing": sensing, "success": sensing == "online", "status": "success" if sensing == "online"
             else "contact", "contact_s": 0.0 if sensing == "online" else 1.0, "replans": 1.0,
             "stale_distance_m": 0.08, "replan_time_median_s": 0.01, "time_to_goal_s": 20.0, "path_length_m": 13.0,
             "energy_J": 800.0, "rmse_x_m": math.nan, "rmse_y_m": math.nan, "rmse_z_m": math.nan,
             "rmse_yaw_rad": math.nan, "rmse_roll_rad": math.nan, "rmse_pitch_rad": math.nan, "mode_switches": 0,
             "min_clearance_m": 0.1, "real_time_factor": 0.3} for s in (0, 1) for sensing in ("survey", "online")]
    summary = {r["sensing"]: r for r in bench.summarise(rows)}
    assert summary["online"]["success_rate"] == 1.0 and summary["survey"]["success_rate"] == 0.0
    assert summary["survey"]["contact_runs"] == 2 and summary["online"]["replans"] == 1.0


@pytest.mark.slow
def test_online_map_adds_the_dropped_boxes_and_clears_the_gone_crate(runs) -> None:  # noqa: ANN001
    on, static = runs[("boxes_dropped", 0)]
    sc = on.scene_obj

    def points_in(tmap: mmnav.TraversabilityMap, box: scenes.Box, label: int, margin: float) -> int:
        pts = np.asarray(tmap.points)[np.asarray(tmap.labels) == label]
        inside = box.signed_distance(pts * [1.0, 1.0, 0.0] + [0.0, 0.0, box.center[2]]) < margin
        return int(np.count_nonzero(inside))

    gone = sc.vanished[0]
    # the survey mapped the crate: obstacle, no free floor under it; the onboard scans saw the floor
    # where it stood (free now) and cleared part of its faces (docs/simulation.md: the voxels that
    # near-horizontal rays pass on their way to the wall behind stay, within the map's clear_tolerance)
    assert points_in(static.tmap, gone, mmnav.FREE, -0.05) == 0
    assert points_in(on.tmap, gone, mmnav.FREE, -0.05) > 100
    assert points_in(on.tmap, gone, mmnav.OBSTACLE, 0.05) < 0.75 * points_in(static.tmap, gone, mmnav.OBSTACLE, 0.05)
    for name in sc.appeared:
        box = next(b for b in sc.boxes if b.name == name)
        assert points_in(static.tmap, box, mmnav.OBSTACLE, 0.05) == 0
        assert points_in(on.tmap, box, mmnav.OBSTACLE, 0.05) > 50


def test_online_runs_are_deterministic() -> None:
    sc = scenes.make_scene("boxes_dropped", 2)
    prior = _survey(sc, 2)
    cfg = harness.SimConfig(time_limit=3.0)
    a = harness.run(sc, sensing="online", cloud=prior, seed=2, config=cfg)
    b = harness.run(sc, sensing="online", cloud=prior, seed=2, config=cfg)
    assert a.scans == b.scans == 30 and len(a.log.t) == len(b.log.t)  # t = 0, 0.1, ..., 2.9 s
    np.testing.assert_array_equal(a.log.position, b.log.position)
    assert a.replan_reasons == b.replan_reasons


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        return next(int(x.split()[1]) for x in fh if x.startswith("VmRSS:")) / 1024.0


class _PatrolProbe(harness.OnlineSensing):
    """Online sensing that records (map points, RSS [MB]) as each goal but the last is reached."""

    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003
        super().__init__(*args, **kwargs)
        self.marks: list[tuple[int, float]] = []

    def next_goal(self, t: float) -> None:
        self.marks.append((len(self.planner.map().points), _rss_mb()))
        super().next_goal(t)


@pytest.mark.slow
def test_patrol_reaches_its_goals_in_order_with_bounded_memory() -> None:
    """Five legs back and forth near the start of unknown_door: each goal reached in turn, and re-observing
    the same floor neither grows the map by much (the growth per leg falls) nor the resident set."""
    sc = scenes.make_scene("unknown_door", 0)
    cfg = harness.SimConfig(lidar=lidar.LidarConfig(**QUICK_LIDAR), scan_rate=5.0)
    goals = online.patrol_goals([0.0, -0.3, 0.0], [2.0, 0.3, 0.0], 5)
    session = _PatrolProbe(sc, mmnav.RobotProfile.builtin(sc.robot), "heading_astar", "multi", cfg, _survey(sc, 0),
                           0, False, goals=online.goal_sequence(goals))
    log, summary = harness.closed_loop(sc, session.profile, None, config=cfg, online=session)
    assert summary["status"] == "goal" and not np.any(log.contact)
    assert session.goal_index == len(goals) - 1 and len(session.goal_times) == len(goals) - 1
    times = [*session.goal_times, summary["goal_time"] if math.isfinite(summary["goal_time"]) else log.t[-1]]
    assert np.all(np.diff(times) > 0)
    tol = sc.goal_tolerance
    for g, t in zip(goals, times):
        k = min(int(np.searchsorted(log.t, t)), len(log.t) - 1)
        assert np.linalg.norm(log.position[k] - g) <= tol + 1e-9
    # between two reach times the robot left the earlier goal and drove to the next
    for g, t0, t1 in zip(goals[:-1], times[:-1], times[1:]):
        span = (log.t > t0) & (log.t < t1)
        assert np.max(np.linalg.norm(log.position[span] - g, axis=1)) > tol
    assert session.replan_reasons.count("new_goal") >= len(goals) - 1  # each new goal replanned
    pts = [m[0] for m in session.marks]
    assert pts[3] <= 1.05 * pts[1] and pts[3] - pts[2] <= pts[1] - pts[0], session.marks
    assert session.marks[3][1] - session.marks[1][1] < 20.0, session.marks  # [MB] over two legs of ~3 s


def test_patrol_bad_input() -> None:
    with pytest.raises(ValueError, match=r"goals \(a patrol\) needs sensing='online'"):
        harness.run("doorway", goals=[[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"goals must have shape \(G, 3\)"):
        harness.run("doorway", sensing="online", goals=[1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="at least one goal"):
        online.goal_sequence(np.zeros((0, 3)))
    with pytest.raises(ValueError, match=r"goals must be finite \[m\]; goal 1 is"):
        online.goal_sequence([[0.0, 0.0, 0.0], [math.inf, 0.0, 0.0]])
    with pytest.raises(ValueError, match="goals must be a"):
        online.goal_sequence([["a", "b", "c"]])
    with pytest.raises(ValueError, match="legs must be an integer >= 1"):
        online.patrol_goals([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0)
    with pytest.raises(ValueError, match="goals must be finite"):
        online.patrol_goals([0.0, 0.0, 0.0], [1.0, math.nan, 0.0], 2)
    g = online.patrol_goals([0.0, 0.0, 0.0], [1.0, 2.0, 0.0], 3)
    np.testing.assert_array_equal(g, [[1.0, 2.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 0.0]])

"""The corridor, slalom, bay and stairs scenes: seeded ranges, free start and goal, and plans."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

import mmnav
from mmnav.sim import scenes

NEW_SCENES = ("corridor", "slalom", "bay", "stairs")
MANY_SEEDS = range(60)
ROBOT = mmnav.RobotProfile.builtin("artaban")


def _ground_height(scene: scenes.Scene, xy: np.ndarray) -> float:
    """[m] the top of the highest unrotated ground box under (x, y), else 0 (the floor)."""
    z = 0.0
    for b in scene.ground_boxes:
        assert b.yaw == 0.0 and b.pitch == 0.0  # the new scenes use axis-aligned ground boxes only
        if abs(xy[0] - b.center[0]) <= b.half_size[0] and abs(xy[1] - b.center[1]) <= b.half_size[1]:
            z = max(z, b.center[2] + b.half_size[2])
    return z


def _footprint_points(position: np.ndarray, heading: float) -> np.ndarray:
    """(N,3) [m] points filling the artaban's body box at ``heading``, from 0.05 m above its feet
    up to its height (the band an obstacle must stay out of)."""
    u = np.linspace(-0.5 * ROBOT.length, 0.5 * ROBOT.length, 10)
    v = np.linspace(-0.5 * ROBOT.width, 0.5 * ROBOT.width, 6)
    h = np.linspace(0.05, ROBOT.height, 4)
    uu, vv, hh = (a.ravel() for a in np.meshgrid(u, v, h))
    c, s = math.cos(heading), math.sin(heading)
    return np.column_stack([position[0] + c * uu - s * vv, position[1] + s * uu + c * vv, position[2] + hh])


@pytest.mark.parametrize("name", NEW_SCENES)
def test_new_scenes_build_seeded_and_deterministic(name: str) -> None:
    assert name in scenes.SCENE_NAMES
    for seed in (0, 1, 7):
        a, b = scenes.make_scene(name, seed), scenes.make_scene(name, seed)
        assert a.name == name and a.seed == seed and a.robot == "artaban"
        assert a.extra == b.extra and a.boxes == b.boxes
        assert np.array_equal(a.start, b.start) and np.array_equal(a.goal, b.goal)
        assert a.sensor_poses.shape[1] == 3 and len(a.sensor_poses) >= 2
        assert "<geom" in a.to_mjcf()
    assert scenes.make_scene(name, 0).extra != scenes.make_scene(name, 1).extra


@pytest.mark.parametrize("name", NEW_SCENES)
def test_start_and_goal_lie_on_free_floor(name: str) -> None:
    """The body box at the start (start heading) and at the goal (goal heading) touches no obstacle,
    and both points are at the height of the ground under them."""
    for seed in range(12):
        s = scenes.make_scene(name, seed)
        for p, heading in ((s.start, s.start_heading), (s.goal, s.goal_heading)):
            assert p[2] == pytest.approx(_ground_height(s, p[:2]), abs=1e-9), (seed, p)
            assert s.obstacle_distance(_footprint_points(p, heading)).min() > 0.05, (name, seed, p)


def test_corridor_width_range_and_truth() -> None:
    widths = []
    for seed in MANY_SEEDS:
        s = scenes.make_scene("corridor", seed)
        w, side = s.extra["width"], s.extra["side"]
        assert scenes.CORRIDOR_WIDTH[0] <= w <= scenes.CORRIDOR_WIDTH[1]
        widths.append(w)
        # truth: on both legs the centre line is w/2 from the nearest wall
        mid1 = np.array([[0.5 * s.extra["leg1"], 0.0, 0.5]])
        mid2 = np.array([[s.extra["leg1"], side * 0.5 * s.extra["leg2"] + side * 0.5, 0.5]])
        assert s.obstacle_distance(mid1)[0] == pytest.approx(0.5 * w, abs=1e-9)
        assert s.obstacle_distance(mid2)[0] == pytest.approx(0.5 * w, abs=1e-9)
        # it really turns: the goal is on the second leg, heading along it
        assert s.goal[0] == pytest.approx(s.extra["leg1"]) and side * s.goal[1] > 2.5
        assert s.goal_heading == pytest.approx(side * math.pi / 2)
    # the low end is narrower than the artaban's circumscribed diameter, and both ends occur
    assert scenes.CORRIDOR_WIDTH[0] < 2 * ROBOT.circumscribed_radius < scenes.CORRIDOR_WIDTH[1]
    assert min(widths) < 0.9 and max(widths) > 1.15


def test_slalom_gaps_alternate_and_stay_in_range() -> None:
    for seed in MANY_SEEDS:
        s = scenes.make_scene("slalom", seed)
        xs, gaps, sides = s.extra["gate_x"], s.extra["gaps"], s.extra["gate_sides"]
        half = 0.5 * s.extra["lane_width"]
        assert all(sides[k] == -sides[k + 1] for k in range(len(sides) - 1))
        assert all(scenes.SLALOM_SPACING[0] <= b - a <= scenes.SLALOM_SPACING[1] for a, b in zip(xs, xs[1:]))
        for x, g, side in zip(xs, gaps, sides):
            assert scenes.SLALOM_GAP[0] <= g <= scenes.SLALOM_GAP[1]
            # truth: the gap is on the -side of the lane, g wide between the wall's end and the side wall
            centre = np.array([[x, -side * (half - 0.5 * g), 0.5]])
            assert s.obstacle_distance(centre)[0] == pytest.approx(0.5 * g, abs=1e-9)
            assert s.obstacle_distance(np.array([[x, 0.0, 0.5], [x, side * (half - 0.2), 0.5]])).max() < 0.0


def test_bay_width_range_and_goal_heading_into_the_bay() -> None:
    for seed in MANY_SEEDS:
        s = scenes.make_scene("bay", seed)
        w, side, depth = s.extra["bay_width"], s.extra["side"], s.extra["bay_depth"]
        assert scenes.BAY_WIDTH[0] <= w <= scenes.BAY_WIDTH[1] < 2 * ROBOT.circumscribed_radius
        mouth = 0.5 * s.extra["lane_width"]
        # the goal is inside the bay, the whole body behind its mouth
        assert side * s.goal[1] - 0.5 * ROBOT.length > mouth
        assert s.goal[0] == pytest.approx(s.extra["bay_x"])
        assert s.obstacle_distance(s.goal[None, :] + [0.0, 0.0, 0.5])[0] == pytest.approx(0.5 * w, abs=1e-9)
        # heading into the bay: the unit heading vector points from the mouth towards the back wall
        assert side * math.sin(s.goal_heading) == pytest.approx(1.0)
        assert side * s.goal[1] < mouth + depth


def test_stairs_rise_within_the_step_limit_and_beyond_delta_z() -> None:
    delta_z = mmnav.ControllerConfig().delta_z
    lookahead = mmnav.ControllerConfig().lookahead_distance
    for seed in MANY_SEEDS:
        s = scenes.make_scene("stairs", seed)
        rise, tread, n = s.extra["rise"], s.extra["tread"], s.extra["risers"]
        assert scenes.STAIR_RISE[0] <= rise <= scenes.STAIR_RISE[1] < ROBOT.max_step
        assert scenes.STAIR_TREAD[0] <= tread <= scenes.STAIR_TREAD[1]
        steps = sorted(b.center[2] + b.half_size[2] for b in s.ground_boxes)
        assert np.allclose(np.diff([0.0, *steps]), rise)  # every riser, the landing's included
        assert len(steps) == n and steps[-1] == pytest.approx(s.goal[2])
        # Eq. 18's delta_z branch: a lookahead from the foot of a riser spans 1 + floor(L_d / tread) risers
        assert rise * (1 + math.floor(lookahead / tread)) > delta_z
        # the landing's front beside the flight is a riser too high to step on
        assert s.goal[2] > ROBOT.max_step


def test_unknown_scene_and_bad_seed_raise_naming_the_input() -> None:
    with pytest.raises(ValueError, match="'hallway'"):
        scenes.make_scene("hallway", 0)
    with pytest.raises(ValueError, match="-3"):
        scenes.make_scene("corridor", -3)


needs_planner = pytest.mark.skipif(
    importlib.util.find_spec("mujoco") is None
    or not all(hasattr(mmnav, n) for n in ("build_map", "build_graph", "plan")),
    reason="needs mujoco (the simulated LiDAR) and the map/graph/plan stages")


def _plan_on_scan(scene: scenes.Scene):  # noqa: ANN202
    """Simulated LiDAR (reduced resolution) -> map -> graph -> heading_astar from the scene's task."""
    from mmnav.sim import lidar

    cfg = lidar.LidarConfig(num_azimuth=360, num_ground_beams=64, num_upper_beams=24)
    cloud = lidar.scan_scene(scene, cfg, seed=scene.seed).points
    graph = mmnav.build_graph(mmnav.build_map(cloud, ROBOT), ROBOT)
    return graph, mmnav.plan(graph, scene.start, scene.goal, start_heading=scene.start_heading,
                             goal_heading=scene.goal_heading)


@needs_planner
def test_wide_corridor_plan_turns_the_corner_without_touching_a_wall() -> None:
    s = scenes.make_scene("corridor", 4)
    assert s.extra["width"] > 1.15
    _, p = _plan_on_scan(s)
    assert p.status == "found", p.message
    path = np.asarray(p.path)
    assert np.linalg.norm(path[-1, :2] - s.goal[:2]) < 0.15
    # it goes round the corner along the legs, and the body box clears the walls (truth) at every vertex
    assert (s.extra["side"] * path[:, 1]).max() > 2.5
    assert np.abs(path[:, 0] - s.extra["leg1"]).min() < 0.3
    headings = np.asarray(p.headings)
    for q, h in zip(path, headings):
        assert s.obstacle_distance(_footprint_points(np.array([q[0], q[1], 0.0]), h)).min() > 0.0


@needs_planner
def test_stairs_plan_climbs_the_flight_and_switches_on_delta_z() -> None:
    """The plan climbs the flight to the landing; rolled out, the pure pursuit meets |z_disp| >= delta_z
    while its heading error is small, i.e. the omni model comes from Eq. 18's delta_z branch."""
    s = scenes.make_scene("stairs", 0)
    graph, p = _plan_on_scan(s)
    assert p.status == "found", p.message
    path = np.asarray(p.path)
    assert path[-1, 2] == pytest.approx(s.extra["landing_height"], abs=0.05)
    on_flight = (path[:, 0] > s.extra["flight_x"]) & (path[:, 0] < s.extra["landing_x"])
    assert np.all(np.abs(path[on_flight, 1] - s.extra["flight_y"]) < 0.8)  # on the flight, not beside it
    assert np.max(np.abs(np.diff(path[:, 2]))) <= ROBOT.max_step
    cfg = mmnav.ControllerConfig()
    traj = mmnav.rollout(p, ROBOT, config=cfg, terrain=graph, goal_heading=s.goal_heading)
    assert traj.status == "goal_reached"
    dz_branch = (np.abs(traj.z_disp) >= cfg.delta_z) & (np.abs(traj.delta_psi) < cfg.delta_psi)
    assert dz_branch.any()
    assert np.all(traj.model[dz_branch] == mmnav.OMNI)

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


def _footprint_points(position: np.ndarray, heading: float, robot: mmnav.RobotProfile = ROBOT) -> np.ndarray:
    """(N,3) [m] points filling the robot's (default: the artaban's) body box at ``heading``, from
    0.05 m above its feet up to its height (the band an obstacle must stay out of)."""
    u = np.linspace(-0.5 * robot.length, 0.5 * robot.length, 10)
    v = np.linspace(-0.5 * robot.width, 0.5 * robot.width, 6)
    h = np.linspace(0.05, robot.height, 4)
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


# ------------------------------------------------------------------ scenes sized to the robot
#: sha256 (first 16 hex) of every scene's boxes, start, goal, survey poses and height field for seeds
#: 0, 1 and 1000, as built before the sizes were derived from the robot (commit bb4dd48): the artaban's
#: scenes, on which the published tables were run, must stay these exact boxes.
PUBLISHED = {
    "doorway": ("43b6bbcc943dcea4", "a4a47aedc41282a4", "c46f3656fca6dd31"),
    "terrain": ("651d64f7dc322433", "861f9bb541750bb0", "e313f4c17c5be2ab"),
    "multilevel": ("4346d7d4c3c21a73", "b3b7fb4de822b4b7", "a5c45fa00297b3f7"),
    "drone": ("83e5a08f03350e01", "3c95582d007b5ba6", "91b5fa8b9e81191a"),
    "corridor": ("91aec3100bce7112", "513efe4fb78658ad", "54428b1f1bf3ac0f"),
    "slalom": ("76114e074aae0535", "5aa31d3a8e558b36", "5cdee610e8c89085"),
    "bay": ("fd6c9309307ec4cd", "54472c08c524daa0", "64411e4d044074ae"),
    "stairs": ("4d9965357d9027fd", "fda949a13388e503", "33178c1ab0160fbd"),
    "unknown_door": ("498abd04e3949d96", "849f63a5a7e17b15", "43b84e76b2950484"),
    "boxes_dropped": ("c8e177fae51a770e", "405956a01724e0ed", "e118857939f5c81f"),
}
GROUND_ROBOTS = ("artaban", "go2")


def _digest(s: scenes.Scene) -> str:
    import hashlib

    h = hashlib.sha256()
    for b in list(s.boxes) + list(s.vanished):
        h.update(f"{b.name}|{b.kind}".encode())
        h.update(np.array([*b.center, *b.half_size, b.yaw, b.pitch], dtype=np.float64).tobytes())
    for a in (s.start, s.goal, s.sensor_poses):
        h.update(np.asarray(a, dtype=np.float64).tobytes())
    if s.heightfield is not None:
        h.update(np.asarray(s.heightfield.heights, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("name", scenes.SCENE_NAMES)
def test_the_artabans_scenes_are_the_published_boxes(name: str) -> None:
    own = "x3" if name == "drone" else "artaban"
    for seed, want in zip((0, 1, 1000), PUBLISHED[name]):
        default = scenes.make_scene(name, seed)
        assert _digest(default) == want, (name, seed)
        for robot in (own, mmnav.RobotProfile.builtin(own)):
            same = scenes.make_scene(name, seed, robot=robot)
            assert same.boxes == default.boxes and same.description == default.description
            assert same.robot == own


def _gap_between(a: scenes.Box, b: scenes.Box) -> float:
    """[m] clear gap between two wall slabs along the same line (y faces of yaw = +-pi/2 walls)."""
    lo, hi = sorted((a, b), key=lambda box: box.center[1])
    return (hi.center[1] - hi.half_size[0]) - (lo.center[1] + lo.half_size[0])


@pytest.mark.parametrize("robot", GROUND_ROBOTS)
def test_doors_are_narrower_than_the_circumscribed_diameter_and_wider_than_the_body(robot: str) -> None:
    p = mmnav.RobotProfile.builtin(robot)
    d = 2 * p.circumscribed_radius
    for seed in range(5):
        s = scenes.make_scene("doorway", seed, robot=robot)
        boxes = {b.name: b for b in s.boxes}
        door = _gap_between(boxes["wall_door_a"], boxes["wall_door_b"])
        assert door == pytest.approx(s.extra["door_width"], abs=1e-9)
        assert p.width < door < d
        assert s.robot == robot
        u = scenes.make_scene("unknown_door", seed, robot=robot)
        ub = {b.name: b for b in u.boxes}
        closed = 2 * ub["door_closed"].half_size[0]
        assert closed == pytest.approx(u.extra["door_width"], abs=1e-9)
        assert p.width < closed <= d  # both doors let the body through; 0.99 of the way to D
    # the same fraction of the way from the width to the diameter for every robot
    a = scenes.RobotSizes.of("artaban")
    f = (scenes.door_width(robot) - p.width) / (d - p.width)
    assert f == pytest.approx((scenes.DOOR_WIDTH - a.width) / (a.diameter - a.width), rel=1e-12)


@pytest.mark.parametrize("robot", GROUND_ROBOTS)
def test_corridor_band_straddles_the_diameter_above_the_corner_bound(robot: str) -> None:
    p = mmnav.RobotProfile.builtin(robot)
    d = 2 * p.circumscribed_radius
    corner = (0.5 * p.length + p.width) / math.sqrt(2)  # L <= 2 (sqrt(2) w - W): the box turns the corner
    lo, hi = scenes.corridor_width_range(robot)
    assert corner < lo < d < hi
    widths = []
    for seed in range(40):
        s = scenes.make_scene("corridor", seed, robot=robot)
        w = s.extra["width"]
        assert lo <= w <= hi
        mid1 = np.array([[0.5 * s.extra["leg1"], 0.0, 0.5]])
        assert s.obstacle_distance(mid1)[0] == pytest.approx(0.5 * w, abs=1e-9)
        widths.append(w)
    assert min(widths) < d < max(widths)  # both sides of the diameter occur


@pytest.mark.parametrize("robot", GROUND_ROBOTS)
def test_slalom_gaps_and_bay_widths_lie_between_the_width_and_the_diameter(robot: str) -> None:
    p = mmnav.RobotProfile.builtin(robot)
    d = 2 * p.circumscribed_radius
    for seed in range(20):
        s = scenes.make_scene("slalom", seed, robot=robot)
        half = 0.5 * s.extra["lane_width"]
        for x, g, side in zip(s.extra["gate_x"], s.extra["gaps"], s.extra["gate_sides"]):
            assert p.width < g < d
            centre = np.array([[x, -side * (half - 0.5 * g), 0.5]])
            assert s.obstacle_distance(centre)[0] == pytest.approx(0.5 * g, abs=1e-9)
        b = scenes.make_scene("bay", seed, robot=robot)
        w, side = b.extra["bay_width"], b.extra["side"]
        assert p.width < w < d
        mouth, back = 0.5 * b.extra["lane_width"], 0.5 * b.extra["lane_width"] + b.extra["bay_depth"]
        # the whole body inside the bay, its front 0.15 m from the back wall
        assert side * b.goal[1] - 0.5 * p.length > mouth
        assert back - (side * b.goal[1] + 0.5 * p.length) == pytest.approx(0.15, abs=1e-9)


@pytest.mark.parametrize("robot", GROUND_ROBOTS)
def test_rises_and_slopes_lie_within_the_robots_limits(robot: str) -> None:
    p = mmnav.RobotProfile.builtin(robot)
    for seed in range(20):
        s = scenes.make_scene("stairs", seed, robot=robot)
        assert s.extra["rise"] <= p.max_step
        steps = sorted(b.center[2] + b.half_size[2] for b in s.ground_boxes)
        assert np.allclose(np.diff([0.0, *steps]), s.extra["rise"])
        assert s.goal[2] > p.max_step  # the landing's front face: too high to step on
    for seed in range(3):
        t = scenes.make_scene("terrain", seed, robot=robot)
        boxes = {b.name: b for b in t.boxes}
        assert abs(boxes["ramp"].pitch) <= p.max_slope
        tops = sorted(b.center[2] + b.half_size[2] for b in t.ground_boxes if b.name.startswith("stairs_ok"))
        rises = np.diff([0.0, *tops, t.extra["platform_height"]])
        assert np.allclose(rises, rises[0]) and rises[0] <= p.max_step  # 5 equal rises up to the platform
        steep = boxes["stairs_steep0"].half_size[2] * 2
        assert steep > p.max_step and t.extra["platform_height"] - steep > p.max_step  # both risers too high
        assert t.heightfield is not None and t.heightfield.heights.max() < p.max_step
        m = scenes.make_scene("multilevel", seed, robot=robot)
        for b in m.ground_boxes:
            assert abs(b.pitch) <= p.max_slope


@pytest.mark.parametrize("name", NEW_SCENES + ("doorway", "unknown_door", "boxes_dropped"))
def test_go2_scenes_start_and_goal_are_free(name: str) -> None:
    go2 = mmnav.RobotProfile.builtin("go2")
    for seed in range(6):
        s = scenes.make_scene(name, seed, robot="go2")
        for q, heading in ((s.start, s.start_heading), (s.goal, s.goal_heading)):
            pts = _footprint_points(q, heading or 0.0, go2)
            assert s.obstacle_distance(pts).min() > 0.05, (name, seed, q)


def test_dropped_boxes_leave_a_diameter_free_beside_them() -> None:
    for robot in GROUND_ROBOTS:
        d = 2 * mmnav.RobotProfile.builtin(robot).circumscribed_radius
        for seed in range(10):
            s = scenes.make_scene("boxes_dropped", seed, robot=robot)
            ymin, ymax = -2.5, 2.5
            for b in s.boxes:
                if b.name in s.appeared:
                    reach = b.half_size[0] * abs(math.sin(b.yaw)) + b.half_size[1] * abs(math.cos(b.yaw))
                    assert max(b.center[1] - reach - ymin, ymax - b.center[1] - reach) > d


def test_a_bad_robot_raises_naming_it() -> None:
    with pytest.raises(ValueError, match="'robodog'"):
        scenes.make_scene("doorway", 0, robot="robodog")
    with pytest.raises(ValueError, match="aerial.*'go2'"):
        scenes.make_scene("drone", 0, robot="go2")
    with pytest.raises(ValueError, match="scene robot"):
        scenes.make_scene("corridor", 0, robot=3.5)

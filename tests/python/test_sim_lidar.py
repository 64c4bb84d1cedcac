"""Simulated LiDAR: the cloud of a known box lies on its faces within the noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from mmnav.sim import lidar, scenes  # noqa: E402


def _box_scene() -> scenes.Scene:
    box = scenes.Box("box", (2.0, 0.5, 0.4), (0.3, 0.5, 0.4), scenes.OBSTACLE, yaw=0.4)
    return scenes.Scene(name="box", seed=0, boxes=[box], start=np.zeros(3), goal=np.ones(3), start_heading=0.0,
                        goal_heading=None, sensor_poses=np.array([[0.0, 0.0, 1.2], [4.0, 1.0, 1.2]]),
                        floor_half_extent=(6.0, 6.0))


@pytest.mark.parametrize("sigma", [0.0, 0.01])
def test_box_points_lie_on_box_faces_within_noise(sigma: float) -> None:
    scene = _box_scene()
    model = scene.compile()
    cfg = lidar.LidarConfig(range_noise_std=sigma, max_range=8.0, num_azimuth=360)
    sc = lidar.scan(model, scene.sensor_poses, cfg, seed=3)
    assert sc.points.dtype == np.float64 and sc.points.shape[1] == 3
    box_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "box")
    on_box = sc.points[sc.geom == box_id]
    assert len(on_box) > 500  # both poses see the box
    # The noise moves a point along its ray, so its distance to the surface is at most |noise|.
    bound = 5.0 * sigma + 1e-6
    dist_box = np.abs(scene.boxes[0].signed_distance(on_box))
    assert dist_box.max() <= bound
    # every other return lies on the floor (z = 0) within the same bound
    floor = sc.points[sc.geom != box_id]
    assert np.abs(floor[:, 2]).max() <= bound
    # the box is seen from several sides: points on >= 3 distinct faces
    local = (on_box - np.asarray(scene.boxes[0].center)) @ scene.boxes[0].rotation
    faces = set()
    for axis in range(3):
        for sign in (-1, 1):
            if np.any(np.abs(local[:, axis] - sign * scene.boxes[0].half_size[axis]) < bound + 1e-3):
                faces.add((axis, sign))
    assert len(faces) >= 3
    if sigma > 0:  # the noise is really there, with the configured spread
        ranges_err = scene.boxes[0].signed_distance(on_box)
        assert 0.3 * sigma < np.std(ranges_err) < 1.5 * sigma


def test_scan_is_seeded_and_deterministic() -> None:
    scene = _box_scene()
    model = scene.compile()
    a = lidar.scan(model, scene.sensor_poses, seed=1).points
    b = lidar.scan(model, scene.sensor_poses, seed=1).points
    c = lidar.scan(model, scene.sensor_poses, seed=2).points
    assert np.array_equal(a, b)
    assert a.shape == c.shape and not np.array_equal(a, c)


def test_ground_rings_cover_the_floor_evenly() -> None:
    cfg = lidar.LidarConfig()
    el = cfg.beam_elevations()
    ground = el[: cfg.num_ground_beams]
    ranges = cfg.mount_height / np.tan(-ground)
    assert np.allclose(np.diff(ranges), np.diff(ranges)[0])
    assert np.all(np.diff(el) > 0) and el[-1] == pytest.approx(cfg.max_elevation)


@pytest.mark.parametrize("field,value", [("num_azimuth", 0), ("range_noise_std", -0.1), ("max_range", 0.1),
                                         ("ground_range", (2.0, 1.0)), ("max_elevation", math.pi)])
def test_bad_config_raises_naming_the_field(field: str, value: object) -> None:
    cfg = lidar.LidarConfig(**{field: value})
    name = field.split("_")[0] if field in ("max_range",) else field
    with pytest.raises(ValueError, match=name):
        cfg.validate()


def test_bad_poses_raise() -> None:
    model = _box_scene().compile()
    with pytest.raises(ValueError, match="poses"):
        lidar.scan(model, np.array([[0.0, np.nan, 1.0]]))
    with pytest.raises(ValueError, match="poses"):
        lidar.scan(model, np.zeros((2, 2)))


def test_every_scene_compiles_and_scans() -> None:
    for name in scenes.SCENE_NAMES:
        scene = scenes.make_scene(name, seed=1)
        sc = lidar.scan_scene(scene, lidar.LidarConfig(num_azimuth=90, num_ground_beams=16, num_upper_beams=8))
        assert len(sc.points) > 1000
        assert np.all(np.isfinite(sc.points))


def test_scene_seed_changes_layout_and_bad_names_raise() -> None:
    a, b = scenes.make_scene("doorway", 0), scenes.make_scene("doorway", 1)
    assert a.extra["door_y"] != b.extra["door_y"]
    assert scenes.make_scene("doorway", 0).extra == a.extra
    with pytest.raises(ValueError, match="scene must be one of"):
        scenes.make_scene("moon")
    with pytest.raises(ValueError, match="seed"):
        scenes.make_scene("doorway", -1)


def test_doorway_width_is_between_robot_width_and_diameter() -> None:
    import mmnav

    robot = mmnav.RobotProfile.builtin("artaban")
    assert robot.width < scenes.DOOR_WIDTH < 2 * robot.circumscribed_radius
    s = scenes.make_scene("doorway", 0)
    # truth: the door's centre is free and points 0.36 m to either side are inside the wall
    wx, dy = s.extra["wall_x"], s.extra["door_y"]
    d = s.obstacle_distance(np.array([[wx, dy, 0.5], [wx, dy + 0.45, 0.5], [wx, dy - 0.45, 0.5]]))
    assert d[0] == pytest.approx(scenes.DOOR_WIDTH / 2, abs=1e-9)
    assert d[1] < 0 and d[2] < 0


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=15, deadline=None)
@given(cx=st.floats(1.5, 4.0), cy=st.floats(-2.0, 2.0), hx=st.floats(0.05, 0.8), hy=st.floats(0.05, 0.8),
       hz=st.floats(0.05, 1.0), yaw=st.floats(-math.pi, math.pi), pitch=st.floats(-0.6, 0.6),
       sensor_z=st.floats(0.3, 2.5), sigma=st.sampled_from([0.0, 0.005, 0.02]), seed=st.integers(0, 1000))
def test_any_box_returns_lie_on_its_faces(cx: float, cy: float, hx: float, hy: float, hz: float, yaw: float,
                                         pitch: float, sensor_z: float, sigma: float, seed: int) -> None:
    """For random box poses and sizes, every return off the box is within the noise of its surface and
    every other return is on the floor; MuJoCo's geometry and the scene's truth agree."""
    box = scenes.Box("box", (cx, cy, hz + 0.3), (hx, hy, hz), scenes.OBSTACLE, yaw=yaw, pitch=pitch)
    scene = scenes.Scene(name="b", seed=0, boxes=[box], start=np.zeros(3), goal=np.ones(3), start_heading=0.0,
                         goal_heading=None, sensor_poses=np.array([[0.0, 0.0, sensor_z]]), floor_half_extent=(8, 8))
    model = scene.compile()
    cfg = lidar.LidarConfig(num_azimuth=180, num_ground_beams=32, num_upper_beams=16, range_noise_std=sigma)
    sc = lidar.scan(model, scene.sensor_poses, cfg, seed=seed)
    box_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "box")
    # 6 sigma of range noise, plus 10 um for the ray arithmetic at ~10 m range
    # (seen: 5e-6 m on a noise-free floor return).
    bound = 6.0 * sigma + 1e-5
    on_box = sc.points[sc.geom == box_id]
    if len(on_box):
        assert np.abs(box.signed_distance(on_box)).max() <= bound
    assert np.abs(sc.points[sc.geom != box_id][:, 2]).max() <= bound

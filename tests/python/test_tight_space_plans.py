"""Tight spaces from the default graph (issue 11, item 2): in the narrowest of the seeded corridor,
slalom and bay scenes, ``plan_refined`` finds a path from the simulated LiDAR's map, and the outline
of the robot's body box (sampled every 2 cm, at the bottom and top of the body band), at every vertex
and through every in-place turn (every 1 deg) and move (every 5 cm), stays clear of the scene's true
obstacle boxes."""

from __future__ import annotations

import functools
import importlib.util
import math

import numpy as np
import pytest

import corridor_reference as cr
import mmnav
from mmnav.sim import scenes

ROBOT = mmnav.RobotProfile.builtin("artaban")
SEEDS = range(60)

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None,
                                reason="needs mujoco (the simulated LiDAR)")


def _tightness(name: str, seed: int) -> float:
    """[m] the scene's narrowest passage: corridor width, smallest slalom gap, bay width."""
    extra = scenes.make_scene(name, seed).extra
    return {"corridor": lambda: extra["width"], "slalom": lambda: min(extra["gaps"]),
            "bay": lambda: extra["bay_width"]}[name]()


def _narrowest(name: str, k: int = 2) -> list[int]:
    return sorted(SEEDS, key=lambda s: _tightness(name, s))[:k]


def _body_outline(spacing: float = 0.02) -> np.ndarray:
    """(N,2) [m] body-frame points along the body box's outline, at most ``spacing`` apart."""
    hl, hw = 0.5 * ROBOT.length, 0.5 * ROBOT.width
    u = np.linspace(-hl, hl, int(math.ceil(ROBOT.length / spacing)) + 1)
    v = np.linspace(-hw, hw, int(math.ceil(ROBOT.width / spacing)) + 1)
    return np.vstack([np.column_stack([u, np.full_like(u, -hw)]), np.column_stack([u, np.full_like(u, hw)]),
                      np.column_stack([np.full_like(v, -hl), v]), np.column_stack([np.full_like(v, hl), v])])


def _body_points(poses: np.ndarray, z: float) -> np.ndarray:
    """(K*N*2, 3) [m] the outline at each pose (x, y, theta) (K,3), 0.05 m above the feet and at the
    body's height (the scenes' obstacles are vertical prisms through that band)."""
    o = _body_outline()
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x = poses[:, :1] + c * o[:, 0] - s * o[:, 1]
    y = poses[:, 1:2] + s * o[:, 0] + c * o[:, 1]
    xy = np.column_stack([x.ravel(), y.ravel()])
    return np.vstack([np.column_stack([xy, np.full(len(xy), z + h)]) for h in (0.05, ROBOT.height)])


#: [m] how far the true walls may reach into the body box at obstacle_margin 0: the map sees the walls
#: as LiDAR samples, and between samples the true surface lies a few mm nearer (as in
#: test_corridor_completeness.py).
SAMPLING_TOLERANCE = 0.01


@functools.lru_cache(maxsize=None)
def _map(name: str, seed: int) -> mmnav.TraversabilityMap:
    from mmnav.sim import lidar

    scene = scenes.make_scene(name, seed)
    cfg = lidar.LidarConfig(num_azimuth=360, num_ground_beams=64, num_upper_beams=24)
    return mmnav.build_map(lidar.scan_scene(scene, cfg, seed=seed).points, ROBOT)


def _deepest_reach(scene: scenes.Scene, r: mmnav.PlanResult) -> float:
    """[m] how far the scene's true obstacle boxes reach into the body box over the path's motion
    (vertices, in-place turns, moves); <= 0 when the body stays clear."""
    path = np.asarray(r.lattice_path)
    poses = cr.motion_poses(path, np.asarray(r.lattice_headings), step_deg=1.0, step_m=0.05)
    return float(-scene.obstacle_distance(_body_points(poses, float(np.median(path[:, 2])))).min())


@pytest.mark.parametrize("margin, tolerance", [(0.0, SAMPLING_TOLERANCE), (0.02, 0.0)])
@pytest.mark.parametrize("name", ["corridor", "slalom", "bay"])
def test_the_narrowest_seeds_are_planned_and_the_body_clears_the_true_boxes(name: str, margin: float,
                                                                            tolerance: float) -> None:
    for seed in _narrowest(name):
        scene = scenes.make_scene(name, seed)
        r, graph = mmnav.plan_refined(_map(name, seed), ROBOT, None, scene.start, scene.goal,
                                      graph_config=mmnav.GraphConfig(obstacle_margin=margin),
                                      start_heading=scene.start_heading, goal_heading=scene.goal_heading)
        assert r.status == "found", f"{name} seed {seed} ({_tightness(name, seed):.3f} m): {r.message}"
        ev = mmnav.evaluate_path(graph, r.path, r.headings)
        assert ev.collision_free and ev.on_graph, ev.message
        reach = _deepest_reach(scene, r)
        assert reach < tolerance, f"{name} seed {seed}: the body box reaches {reach:.4f} m into an obstacle"

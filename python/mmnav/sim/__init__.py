"""MuJoCo simulation harness: scenes, simulated LiDAR, robot models, closed loop.

``mmnav.sim.run(scene, robot, *, planner="heading_astar", controller="multi",
seed=0) -> SimResult`` runs LiDAR -> map -> graph -> plan -> pure pursuit at
50 Hz -> MuJoCo physics and measures the run (see docs/simulation.md);
``sensing="online"`` maps with the onboard LiDAR and replans while driving.
Needs the optional ``mujoco`` package (``pip install mmnav[sim]``); it is
imported only when a scene is compiled.
"""

from __future__ import annotations

from .harness import (CONTROLLERS, PLANNERS, SENSING, Prepared, SimConfig, SimLog, SimResult, prepare, run,
                      run_online, run_prepared, save_run)
from .lidar import LidarConfig, OnboardLidar, Scan, scan, scan_scene
from .robots import Quadrotor, QuadrotorConfig, QuadrupedConfig, QuadrupedProxy, SimState
from .scenes import SCENE_NAMES, Box, HeightField, Scene, make_scene

__all__ = [
    "CONTROLLERS", "PLANNERS", "SCENE_NAMES", "SENSING", "Box", "HeightField", "LidarConfig", "OnboardLidar",
    "Prepared", "Quadrotor", "QuadrotorConfig", "QuadrupedConfig", "QuadrupedProxy", "Scan", "Scene", "SimConfig",
    "SimLog", "SimResult", "SimState", "make_scene", "prepare", "run", "run_online", "run_prepared", "save_run",
    "scan", "scan_scene",
]

"""mmnav: global path planner with multi-model switching (Gori et al.).

Pipeline (paper Fig. 1): point cloud -> traversability map -> traversability
graph -> heading-aware A* -> multi-model pure pursuit -> time-stamped
trajectory.  Frames follow ROS REP-103 (x forward, y left, z up; ENU world);
SI units and radians throughout; points are (N, 3) float64 arrays.
"""

from __future__ import annotations

from . import _core, scenes
from .io import load_cloud, save_cloud
from .mapping import (FREE, OBSTACLE, OnlineMap, OnlineMapConfig, TraversabilityConfig, TraversabilityMap,
                      build_map)
from .robot import OMNI, UNICYCLE, RobotProfile
from .controller import Command, ControllerConfig, ControllerModel, MultiModelPurePursuit, ReferencePath, RobotState
from .trajectory import TerrainSurface, Trajectory, rollout
from .planning import (Algorithm, GoalHeadingMode, GraphConfig, PlannerConfig, PlanResult, TraversabilityGraph,
                       build_graph, heightmap_to_map, plan, plan_refined)
from .evaluation import PathCost, evaluate_path
from .ompl import OmplConfig, plan_ompl
from .online import OnlinePlanner, OnlinePlannerConfig
from .tiled import TiledMap, build_map_tiled

__version__ = "0.1.0"

__all__ = ["OMNI", "UNICYCLE", "RobotProfile", "_core", "__version__", "load_cloud", "save_cloud", "scenes",
           "FREE", "OBSTACLE", "TraversabilityConfig", "TraversabilityMap", "build_map", "OnlineMap", "OnlineMapConfig",
           "Command", "ControllerConfig", "ControllerModel", "MultiModelPurePursuit", "ReferencePath", "RobotState",
           "TerrainSurface", "Trajectory", "rollout",
           "Algorithm", "GoalHeadingMode", "GraphConfig", "PlannerConfig", "PlanResult", "TraversabilityGraph",
           "build_graph", "heightmap_to_map", "plan", "plan_refined", "PathCost", "evaluate_path", "OmplConfig", "plan_ompl",
           "OnlinePlanner", "OnlinePlannerConfig", "TiledMap", "build_map_tiled"]

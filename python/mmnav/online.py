"""Online planning: an online map, a graph patched as scans arrive, and replanning (C++ ``mmnav::OnlinePlanner``).

:class:`OnlinePlanner` feeds scans to an :class:`~mmnav.OnlineMap`, keeps
the ground graph up to date by rebuilding only the region a scan changed
(the result equals :func:`~mmnav.build_graph` on the map's snapshot), and
replans to a goal with :func:`~mmnav.plan`'s statuses.  Triggers
(:meth:`OnlinePlanner.needs_replan`), in this order: ``"new_goal"``,
``"blocked"`` (the path within ``config.horizon`` [m] ahead is no longer
collision-free under :func:`~mmnav.evaluate_path`), ``"strayed"`` (farther
than ``config.stray_tolerance`` [m] from the path), else ``"none"``.
Design and speed: ``docs/online.md``.  Frames: world ENU, metres, radians.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core
from ._config import ConfigMixin, check_field_types, coerce_config, core_default, to_core
from ._plan_common import PlannerConfig, PlanResult, as_heading, as_point, result_from_core
from .mapping import OnlineMapConfig, TraversabilityMap
from .planning import GraphConfig, TraversabilityGraph
from .robot import RobotProfile, as_robot, robot_core

__all__ = ["OnlinePlanner", "OnlinePlannerConfig"]

_OPC = _core.OnlinePlannerConfig


@dataclass
class OnlinePlannerConfig(ConfigMixin):
    """Replanning triggers of an :class:`OnlinePlanner` (mirrors C++ ``mmnav::OnlinePlannerConfig``)."""

    horizon: float = core_default(_OPC, "horizon")  # [m] path length ahead checked for blocking
    stray_tolerance: float = core_default(_OPC, "stray_tolerance")  # [m] xy distance from the path

    def __post_init__(self) -> None:
        check_field_types(self, "online")

    def to_core(self) -> Any:
        return to_core(self, _OPC)

    def validate(self) -> None:
        self.to_core().validate()


class OnlinePlanner:
    """Online map + incrementally patched graph + replanning (C++ ``mmnav::OnlinePlanner``).

    ``robot``: a profile, a built-in name or a ``.yaml`` path; the configs
    are those of :class:`~mmnav.OnlineMap`, :func:`~mmnav.build_graph` and
    :func:`~mmnav.plan` (``None``: defaults).  Long calls release the GIL
    and Ctrl-C cancels them.
    """

    def __init__(self, robot: RobotProfile | str, map_config: OnlineMapConfig | None = None,
                 graph_config: GraphConfig | None = None, planner_config: PlannerConfig | None = None,
                 algorithm: str = "heading_astar", config: OnlinePlannerConfig | None = None) -> None:
        self.robot = as_robot(robot)
        self.map_config = coerce_config(map_config, OnlineMapConfig, "map_config")
        self.graph_config = coerce_config(graph_config, GraphConfig, "graph_config")
        self.planner_config = coerce_config(planner_config, PlannerConfig, "planner_config")
        self.config = coerce_config(config, OnlinePlannerConfig)
        if not isinstance(algorithm, str):
            raise ValueError(f"algorithm must be a string, got {type(algorithm).__name__}")
        self.algorithm = algorithm
        self._core = _core.OnlinePlanner(robot_core(self.robot), self.map_config.to_core(),
                                         self.graph_config.to_core(), self.planner_config.to_core(), algorithm,
                                         self.config.to_core())
        self._last: PlanResult | None = None
        self._current: PlanResult | None = None
        self.last_plan_time = math.nan  # [s] wall time of the last replan's search

    # ------------------------------------------------------------------ sensing
    def insert(self, points: np.ndarray, sensor_pose: npt.ArrayLike, stamp: float | None = None) -> Any:
        """Insert a scan (float64 (N, 3) [m] world; pose (7,) or (4, 4) sensor to world); its ``InsertStats``.

        Raises ``ValueError`` as :meth:`mmnav.OnlineMap.insert` does."""
        return self._core.insert(points, sensor_pose, stamp)

    def insert_prior(self, prior: npt.ArrayLike | TraversabilityMap) -> Any:
        """Seed with a prior cloud float64 (N, 3) [m] or a :class:`~mmnav.TraversabilityMap`'s points."""
        return self._core.insert_prior(prior._core if isinstance(prior, TraversabilityMap) else prior)

    # ------------------------------------------------------------------ planning
    def set_goal(self, goal: npt.ArrayLike, goal_heading: float | None = None) -> None:
        """New goal (3,) [m] and optional heading [rad]; the next :meth:`needs_replan` says ``"new_goal"``."""
        self._core.set_goal(as_point(goal, "goal"), as_heading(goal_heading, "goal_heading"))

    def update_graph(self) -> Any:
        """Bring the graph up to date with the map (snapshot, then a patch); its ``GraphUpdateStats``."""
        return self._core.update_graph()

    def replan(self, start: npt.ArrayLike, start_heading: float | None = None) -> PlanResult:
        """Update the graph, then plan from ``start`` (3,) [m] to the goal: a :class:`~mmnav.PlanResult`
        with :func:`~mmnav.plan`'s statuses (a goal off the map is ``"goal_invalid"``).

        Raises ``ValueError`` before :meth:`set_goal` or for a non-finite start or heading."""
        s, h = as_point(start, "start"), as_heading(start_heading, "start_heading")
        self._core.update_graph()
        t0 = time.perf_counter()
        r = self._core.replan(s, h)
        self.last_plan_time = time.perf_counter() - t0
        self._last = result_from_core(r, self._core.graph(), self._core.goal_heading,
                                      self.planner_config.goal_heading_mode, PlanResult)
        if self._last.found:
            self._current = self._last
        return self._last

    def path_blocked(self, horizon_m: float, from_point: npt.ArrayLike | None = None) -> bool:
        """Is the current path, over ``horizon_m`` [m] ahead of ``from_point`` (3,) [m], no longer collision-free?"""
        p = None if from_point is None else as_point(from_point, "from_point")
        return bool(self._core.path_blocked(float(horizon_m), p))

    def needs_replan(self, position: npt.ArrayLike, heading: float | None = None) -> str:
        """``"new_goal"``, ``"blocked"``, ``"strayed"`` or ``"none"`` for the robot at ``position`` (3,) [m]."""
        return str(self._core.needs_replan(as_point(position, "position"), as_heading(heading, "heading")))

    def replan_reason(self, position: npt.ArrayLike) -> str | None:
        """:meth:`needs_replan` with ``None`` for ``"none"``."""
        reason = self.needs_replan(position)
        return None if reason == "none" else reason

    # ------------------------------------------------------------------ state
    def map(self) -> TraversabilityMap:
        """The map the current graph was built from (a copy)."""
        return TraversabilityMap(self._core.map_snapshot())

    def graph(self) -> TraversabilityGraph:
        """The current graph (an update replaces it; one taken earlier stays as it was)."""
        return TraversabilityGraph(self._core.graph())

    @property
    def last_plan(self) -> PlanResult | None:
        """The last :meth:`replan`'s result (None before the first)."""
        return self._last

    @property
    def current_plan(self) -> PlanResult | None:
        """The last found plan (the path to follow; a failed replan leaves it), or None."""
        return self._current

    @property
    def last_update(self) -> Any:
        """``GraphUpdateStats`` of the last graph update (snapshot and graph times, cells and vertices redone)."""
        return self._core.last_update

    @property
    def last_graph_time(self) -> float:
        """[s] the last graph update: snapshot plus patch (or build)."""
        st = self._core.last_update
        return float(st.seconds_snapshot + st.seconds_graph)

    @property
    def num_replans(self) -> int:
        """:meth:`replan` calls that ran a search."""
        return int(self._core.num_replans)

"""Online mapping and replanning on the Python API, for the harness's online sensing.

:class:`PyOnlinePlanner` has the method names of the C++
``mmnav.OnlinePlanner`` (``insert``, ``insert_prior``, ``set_goal``,
``replan``, ``replan_reason``, ``graph``, ``map``) and builds them from
``mmnav.OnlineMap`` (insert, snapshot), ``mmnav.build_graph`` and
``mmnav.plan``: every graph update is a full rebuild of the snapshot's
graph, and every replan a fresh search.  It is the peer the C++ planner
is compared with; :func:`make_online_planner`, the one place the harness
chooses the implementation, gives the C++ one.

Replanning triggers (:meth:`PyOnlinePlanner.replan_reason`), in this order:

- ``"new_goal"``: :meth:`set_goal` was called since the last replan;
- ``"blocked"``: on the newest graph, a pose of the current path within
  ``horizon`` [m] of arc length ahead of the robot's projection on it is no
  longer collision-free (``mmnav.evaluate_path`` on that stretch);
- ``"strayed"``: the robot's horizontal distance to the current path
  exceeds ``stray_tolerance`` [m].

Patrols (repeated goals): ``mmnav.sim.run(..., sensing="online", goals=G)``
visits the goals of :func:`goal_sequence` in order; each is declared
reached by the rule of the scene's goal (docs/simulation.md, "Online
sensing"), and the next one is set on the planner at once.

Frames: world ENU, metres, radians.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .. import GraphConfig, OnlineMap, OnlineMapConfig, PlannerConfig, TraversabilityMap, build_graph, evaluate_path
from ..planning import plan as plan_query
from ..robot import as_robot

TRIGGERS = ("new_goal", "blocked", "strayed")


def goal_sequence(goals: Any) -> np.ndarray:
    """The patrol goals ``goals`` (G, 3) [m] world, G >= 1, as a float64 array (a copy).

    Raises ValueError naming ``goals`` when the shape is not (G, 3), it is
    empty, or a coordinate is not finite."""
    try:
        g = np.array(goals, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"goals must be a (G, 3) array of goal points [m], got {goals!r}") from exc
    if g.ndim != 2 or g.shape[1] != 3:
        raise ValueError(f"goals must have shape (G, 3) [m], got shape {g.shape}")
    if len(g) == 0:
        raise ValueError("goals must hold at least one goal point, got none")
    bad = np.nonzero(~np.all(np.isfinite(g), axis=1))[0]
    if len(bad):
        raise ValueError(f"goals must be finite [m]; goal {int(bad[0])} is {g[bad[0]].tolist()}")
    return g


def patrol_goals(start: Any, goal: Any, legs: int) -> np.ndarray:
    """``legs`` (>= 1) goals that go back and forth between ``goal`` and ``start`` (3,) [m]:
    goal, start, goal, ... (a patrol of a scene's route)."""
    if isinstance(legs, bool) or not isinstance(legs, (int, np.integer)) or legs < 1:
        raise ValueError(f"legs must be an integer >= 1, got {legs!r}")
    ends = goal_sequence([goal, start])
    return ends[np.arange(int(legs)) % 2].copy()


def path_progress(path: np.ndarray, position: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Projection of ``position`` (3,) [m] on the polyline ``path`` (K,3) [m], in xy:
    (arc length [m] at the projection, horizontal distance [m], cumulative arc length (K,))."""
    p = np.asarray(path, dtype=np.float64)
    seg = np.diff(p, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    if len(p) < 2:
        return 0.0, float(np.linalg.norm(p[0, :2] - position[:2])) if len(p) else math.inf, s
    d2 = seg[:, :2]
    rel = position[None, :2] - p[:-1, :2]
    den = np.maximum(np.einsum("ij,ij->i", d2, d2), 1e-12)
    tau = np.clip(np.einsum("ij,ij->i", rel, d2) / den, 0.0, 1.0)
    foot = p[:-1, :2] + tau[:, None] * d2
    dist = np.linalg.norm(position[None, :2] - foot, axis=1)
    k = int(np.argmin(dist))
    return float(s[k] + tau[k] * (s[k + 1] - s[k])), float(dist[k]), s


class PyOnlinePlanner:
    """Online map, graph and replanning on the Python API (the peer of the C++ ``mmnav.OnlinePlanner``).

    ``robot``: a profile or built-in name; the configs are those of
    :class:`mmnav.OnlineMap`, :func:`mmnav.build_graph` and
    :func:`mmnav.plan`; ``algorithm``: ``"heading_astar"`` or ``"astar"``.
    ``horizon`` [m] and ``stray_tolerance`` [m] set the triggers (module
    docstring).  Timings of the last graph update and replan are in
    ``last_graph_time`` and ``last_plan_time`` [s].
    """

    def __init__(self, robot: Any, map_config: OnlineMapConfig | None = None, graph_config: GraphConfig | None = None,
                 planner_config: PlannerConfig | None = None, algorithm: str = "heading_astar", *,
                 horizon: float = 3.0, stray_tolerance: float = 0.5) -> None:
        if algorithm not in ("heading_astar", "astar"):
            raise ValueError(f"algorithm must be one of ['heading_astar', 'astar'], got {algorithm!r}")
        if not horizon > 0 or not stray_tolerance > 0:
            raise ValueError(f"horizon and stray_tolerance must be > 0 [m], got {horizon}, {stray_tolerance}")
        self.robot = as_robot(robot)
        self._map = OnlineMap(self.robot, map_config)
        self.graph_config = graph_config
        self.planner_config = planner_config
        self.algorithm = algorithm
        self.horizon, self.stray_tolerance = float(horizon), float(stray_tolerance)
        self._graph: Any = None
        self._tmap: TraversabilityMap | None = None
        self._dirty = True
        self._goal: np.ndarray | None = None
        self._goal_heading: float | None = None
        self._new_goal = False
        self._plan: Any = None
        self.last_graph_time = math.nan
        self.last_plan_time = math.nan

    # ------------------------------------------------------------------ sensing
    def insert(self, points: np.ndarray, sensor_pose: Any, stamp: float | None = None) -> Any:
        """Insert one scan (see :meth:`mmnav.OnlineMap.insert`); the graph is rebuilt on next use."""
        stats = self._map.insert(points, sensor_pose, stamp)
        self._dirty = True
        return stats

    def insert_prior(self, cloud_or_map: Any) -> Any:
        """Seed the map with a prior cloud (N,3) [m] or a :class:`mmnav.TraversabilityMap`."""
        stats = self._map.insert_prior(cloud_or_map)
        self._dirty = True
        return stats

    # ------------------------------------------------------------------ state
    def map(self) -> TraversabilityMap:
        """The current map snapshot (rebuilt after an insert)."""
        self._update()
        assert self._tmap is not None
        return self._tmap

    def graph(self) -> Any:
        """The graph of the current map (rebuilt after an insert)."""
        self._update()
        return self._graph

    @property
    def current_plan(self) -> Any:
        """The PlanResult of the last :meth:`replan` (None before)."""
        return self._plan

    def _update(self) -> None:
        """Graph update: snapshot and a full :func:`mmnav.build_graph` when scans came in."""
        if not self._dirty:
            return
        t0 = time.perf_counter()
        self._tmap = self._map.snapshot()
        self._graph = build_graph(self._tmap, self.robot, self.graph_config)
        self._dirty = False
        self.last_graph_time = time.perf_counter() - t0

    # ------------------------------------------------------------------ planning
    def set_goal(self, goal: Any, goal_heading: float | None = None) -> None:
        """New goal (3,) [m] world and optional heading [rad]; the next trigger query says ``"new_goal"``."""
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"goal must be 3 finite numbers [m], got {goal!r}")
        if goal_heading is not None and not math.isfinite(float(goal_heading)):
            raise ValueError(f"goal_heading must be finite [rad] or None, got {goal_heading!r}")
        self._goal, self._goal_heading, self._new_goal = g, goal_heading, True

    def replan(self, start: Any, start_heading: float | None) -> Any:
        """Plan from ``start`` (3,) [m] at ``start_heading`` [rad] to the goal on the current graph.

        Always a ``PlanResult`` with :func:`mmnav.plan`'s status rules; the
        new plan becomes the current one only when it has a path."""
        if self._goal is None:
            raise ValueError("set_goal() must be called before replan()")
        graph = self.graph()
        t0 = time.perf_counter()
        kwargs: dict[str, Any] = {"start_heading": start_heading, "goal_heading": self._goal_heading,
                                  "algorithm": self.algorithm}
        if self.planner_config is not None:
            kwargs["config"] = self.planner_config
        result = plan_query(graph, np.asarray(start, dtype=np.float64), self._goal, **kwargs)
        self.last_plan_time = time.perf_counter() - t0
        self._new_goal = False
        if result.found:
            self._plan = result
        return result

    # ------------------------------------------------------------------ triggers
    def replan_reason(self, position: Any) -> str | None:
        """Why the robot at ``position`` (3,) [m] should replan now (one of :data:`TRIGGERS`), or None."""
        if self._new_goal or self._plan is None:
            return "new_goal"
        pos = np.asarray(position, dtype=np.float64)
        path = np.asarray(self._plan.path)
        s_robot, offset, s = path_progress(path, pos)
        if self.path_blocked_ahead(s_robot, s):
            return "blocked"
        if offset > self.stray_tolerance:
            return "strayed"
        return None

    def path_blocked_ahead(self, s_robot: float, s: np.ndarray) -> bool:
        """Whether the current path's stretch from arc length ``s_robot`` to ``s_robot + horizon`` [m]
        fails :func:`mmnav.evaluate_path` on the current graph (``s``: its cumulative arc length)."""
        path, headings = np.asarray(self._plan.path), np.asarray(self._plan.headings)
        i0 = max(int(np.searchsorted(s, s_robot, side="right")) - 1, 0)
        i1 = int(np.searchsorted(s, s_robot + self.horizon, side="right"))
        i1 = min(max(i1, i0 + 2), len(path))
        if i1 - i0 < 2:
            return False
        cost = evaluate_path(self.graph(), path[i0:i1], headings[i0:i1], config=self.planner_config)
        return not cost.collision_free


def make_online_planner(robot: Any, map_config: OnlineMapConfig | None = None,
                        graph_config: GraphConfig | None = None, planner_config: PlannerConfig | None = None,
                        algorithm: str = "heading_astar", *, horizon: float = 3.0,
                        stray_tolerance: float = 0.5) -> Any:
    """The online planner the harness drives: the C++ ``mmnav.OnlinePlanner`` (graph patched in the
    changed region), with the triggers' ``horizon`` and ``stray_tolerance`` [m]."""
    from .. import OnlinePlanner, OnlinePlannerConfig

    return OnlinePlanner(robot, map_config, graph_config, planner_config, algorithm,
                         config=OnlinePlannerConfig(horizon=horizon, stray_tolerance=stray_tolerance))

"""One cost to judge every path (issue 6): :func:`evaluate_path`.

Scores any path on a :class:`~mmnav.planning.TraversabilityGraph`, whichever
planner made it, with the heading-aware A*'s step cost (paper Eq. 6 = Eq. 1
node + Eq. 2 distance + Eq. 4 heading + non-negative Eq. 5 slope), and checks
its oriented footprint densely (spacing resolution/2, FCL).  For a
``heading_astar`` path ``evaluate_path(...).total == PlanResult.cost``.
Definitions and the waypoint-density caveat: ``docs/ompl.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core
from ._config import coerce_config
from ._plan_common import PlannerConfig


@dataclass(frozen=True)
class PathCost:
    """Score of one path (all costs dimensionless, lengths [m], angles [rad])."""

    length: float  # [m] 3D polyline length
    total_turning: float  # [rad] sum of |wrap(psi_i - psi_{i-1})|
    node_cost: float  # sum of c(v_i), waypoints i >= 1 (Eq. 1 vertex part)
    distance_cost: float  # w_dist * length (Eq. 2)
    heading_cost: float  # w_psi * total_turning + soft goal-heading term (Eq. 4)
    slope_cost: float  # sum of the non-negative Eq. 5 term
    base_cost: float  # node_cost + distance_cost
    total: float  # base_cost + heading_cost + slope_cost
    min_clearance: float  # [m] smallest vertex clearance under the samples (inf = none near)
    on_graph: bool  # every sample lies on the graph's surface / in a free voxel
    collision_free: bool  # on_graph and every sampled footprint clear
    first_invalid_segment: int  # first failing segment i (p_{i-1} -> p_i), -1 if none
    samples: int  # collision samples checked
    vertices: np.ndarray  # int32 (K,) surface vertex of each waypoint, -1 off the graph
    message: str  # what failed, where; "" when valid

    @classmethod
    def _from_core(cls, c: _core.PathCost) -> PathCost:
        scalars: dict[str, Any] = {name: getattr(c, name) for name in cls.__dataclass_fields__ if name != "vertices"}
        return cls(vertices=np.asarray(c.vertices).reshape(-1), **scalars)


def evaluate_path(graph: object, path: npt.ArrayLike, headings: npt.ArrayLike, *,
                  config: PlannerConfig | None = None, goal_heading: float | None = None) -> PathCost:
    """Score ``path`` on ``graph`` with the heading-aware A* cost (Eq. 6).

    Args:
        graph: a :class:`~mmnav.planning.TraversabilityGraph`.
        path: float64 (K, 3) [m] waypoints, world frame.
        headings: float64 (K,) [rad] heading at each waypoint.
        config: :class:`~mmnav.planning.PlannerConfig` (weights w_psi,
            w_slope, beta, w_goal, goal mode); ``None`` for the defaults.
        goal_heading: [rad]; adds w_goal |wrap(psi_{K-1} - psi_g)| in "soft" mode.

    Raises:
        ValueError: mis-shaped or non-finite input, an empty path, an empty
            graph or a bad config value.
    """
    core_graph = getattr(graph, "_core", graph)
    if not isinstance(core_graph, _core.TraversabilityGraph):
        raise ValueError(f"graph must be a TraversabilityGraph, got {type(graph).__name__}")
    cfg = coerce_config(config, PlannerConfig)
    try:
        p = np.ascontiguousarray(path, dtype=np.float64)
        h = np.ascontiguousarray(headings, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"path must be (K, 3) and headings (K,) numbers: {exc}") from exc
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"path must have shape (K, 3) [m], got shape {p.shape}")
    if goal_heading is not None and not math.isfinite(float(goal_heading)):
        raise ValueError(f"goal_heading must be finite [rad], got {goal_heading!r}")
    gh = None if goal_heading is None else float(goal_heading)
    return PathCost._from_core(_core.evaluate_path(core_graph, p, h, cfg.to_core(), gh))

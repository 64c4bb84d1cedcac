"""What every planner shares: :class:`PlannerConfig`, :class:`PlanResult`
and the checks of a query's endpoints and headings.

:mod:`mmnav.planning` (the heading-aware A* and its baselines) and
:mod:`mmnav.ompl` (the OMPL comparison planners) both build on this module,
and :mod:`mmnav.planning` dispatches ``"ompl:*"`` algorithms to
:mod:`mmnav.ompl`; neither imports the other the other way round.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Literal, TypeVar

import numpy as np
import numpy.typing as npt

from . import _core
from ._config import ConfigMixin, check_field_types, core_default, to_core

_P = _core.PlannerConfig

#: Status values of :class:`PlanResult`.
STATUSES = ("found", "no_path", "start_invalid", "goal_invalid", "limit")
Status = Literal["found", "no_path", "start_invalid", "goal_invalid", "limit"]
#: Goal heading modes of :attr:`PlannerConfig.goal_heading_mode`.
GoalHeadingMode = Literal["soft", "hard", "ignore"]
#: Distance terms of the heuristic (Eq. 7): lattice (octile) or straight-line distance.
DistanceHeuristic = Literal["grid", "euclidean"]
#: Post-processes of a graph search's path (:attr:`PlannerConfig.smoothing`).
Smoothing = Literal["arcs", "shortcut", "none"]
#: Hierarchical planning modes (:attr:`PlannerConfig.hierarchical`).
HierarchicalMode = Literal["auto", "on", "off"]
R = TypeVar("R", bound="PlanResult")


@dataclass
class PlannerConfig(ConfigMixin):
    """Parameters of :func:`plan` (mirrors C++ ``mmnav::PlannerConfig``).

    * ``heading_weight`` w_psi (Eq. 4) [cost/rad]; ``terrain_weight`` w_slope
      of Eq. 5; ``uphill_bias`` beta in [0, 1]: C_slope = w_slope sin(theta)
      (1 + beta cos(phi)), phi from the uphill direction, never negative.
    * ``goal_heading_weight`` w_goal (Eq. 7); ``goal_heading_mode``
      ``"soft"`` (terminal cost w_goal |dpsi|), ``"hard"`` (within
      ``goal_heading_tolerance``; omnidirectional robots may turn in place at
      the goal when ``goal_turn_in_place``), or ``"ignore"``.
    * The heuristic is admissible (optimal paths) with
      ``heuristic_inflation == 1``: its distance term weighs w_dist, the
      cheapest cost per metre, and its heading term min(w_goal, w_psi).
    * ``max_expansions`` and ``time_limit`` [s] end the search with status
      ``"limit"``; if it had reached the goal by then, the result also carries
      the best path found so far (see :class:`PlanResult`).
    * ``smoothing``: the post-process of a graph search's path
      (``docs/planner.md``, "Smoothing"): ``"arcs"`` (line-of-sight shortcuts
      under evaluate_path's footprint check, then corners rounded by arcs
      within the robot's turning limits), ``"shortcut"`` (shortcuts only) or
      ``"none"`` (``path`` is the lattice path).  The OMPL planners ignore it.
    * ``hierarchical`` (``docs/planner.md``, "Hierarchical planning"):
      ``"on"`` plans a graph search on a coarse graph of blocks of
      ``hierarchical_block`` x ``hierarchical_block`` cells first, then runs it
      inside the corridor of blocks within ``hierarchical_corridor`` blocks of
      the coarse route, and on the whole graph when the corridor holds no
      path; ``"off"`` always searches the whole graph; ``"auto"`` is ``"on"``
      for graphs of at least ``hierarchical_min_vertices`` vertices and
      queries whose start and goal lie at least ``hierarchical_min_distance``
      [m] apart in xy.
    """

    heading_weight: float = core_default(_P, "heading_weight")  # w_psi [cost/rad]
    terrain_weight: float = core_default(_P, "terrain_weight")  # w_slope of Eq. 5
    uphill_bias: float = core_default(_P, "uphill_bias")  # beta in [0, 1]
    goal_heading_weight: float = core_default(_P, "goal_heading_weight")  # w_goal [cost/rad]
    goal_heading_mode: GoalHeadingMode = core_default(_P, "goal_heading_mode")
    goal_heading_tolerance: float = core_default(_P, "goal_heading_tolerance")  # [rad] for "hard"
    goal_turn_in_place: bool = core_default(_P, "goal_turn_in_place")
    distance_heuristic: DistanceHeuristic = core_default(_P, "distance_heuristic")
    heuristic_inflation: float = core_default(_P, "heuristic_inflation")  # eps >= 1
    snap_tolerance: float = core_default(_P, "snap_tolerance")  # [m]
    max_expansions: int = core_default(_P, "max_expansions")
    time_limit: float = core_default(_P, "time_limit")  # [s]
    smoothing: Smoothing = core_default(_P, "smoothing")  # "arcs", "shortcut" or "none"
    hierarchical: HierarchicalMode = core_default(_P, "hierarchical")  # "auto", "on" or "off"
    hierarchical_block: int = core_default(_P, "hierarchical_block")  # k [cells per block side]
    hierarchical_corridor: int = core_default(_P, "hierarchical_corridor")  # r [blocks]
    hierarchical_min_vertices: int = core_default(_P, "hierarchical_min_vertices")  # "auto" threshold [vertices]
    hierarchical_min_distance: float = core_default(_P, "hierarchical_min_distance")  # "auto" threshold [m]

    def __post_init__(self) -> None:
        check_field_types(self, "planner")

    def to_core(self) -> Any:
        return to_core(self, _P)

    def validate(self) -> None:
        self.to_core().validate()



@dataclass(frozen=True)
class PlanResult:
    """Outcome of :func:`plan`.

    ``status`` is one of ``"found"``, ``"no_path"``, ``"start_invalid"``,
    ``"goal_invalid"``, ``"limit"``; ``message`` explains it (for an invalid
    endpoint: which one, and how far it lies from the nearest valid vertex).
    ``cost == cost_base + cost_heading + cost_slope`` (Eq. 6 summed over the
    path, plus the goal heading term in ``cost_heading``), evaluated the same
    way for every algorithm.

    ``path`` / ``headings`` / ``vertices`` are the path to follow: for a graph
    search with ``PlannerConfig.smoothing`` on, the smoothed path (its
    ``cost`` is :func:`~mmnav.evaluate_path`'s total, ``vertices`` the surface
    vertex under each waypoint); ``lattice_path`` / ``lattice_headings`` /
    ``lattice_vertices`` are the search's own path and ``lattice_cost`` its
    cost, the optimum of ``"heading_astar"`` and ``"dijkstra"``.  Without
    smoothing (``smoothing == "none"``: off, an OMPL planner, or no smoothed
    path passed the checks) the two are equal.

    With ``"limit"`` the path is empty, unless the search had reached the
    goal before the limit: then ``path`` and the costs are those of the best
    path found so far, collision-free and exactly costed but not proven
    optimal (``found`` stays False; :attr:`has_path` tells).

    ``goal_heading`` [rad] (wrapped to (-pi, pi], None when none was given)
    and ``goal_heading_mode`` (the config's ``"soft"``, ``"hard"`` or
    ``"ignore"``) record the goal heading request.  ``headings[-1]`` is the
    arrival heading, which in ``"soft"`` mode may differ from it; a rollout
    ends at ``goal_heading`` unless it is None or the mode is ``"ignore"``
    (then at ``headings[-1]``), see ``docs/controller.md``.
    """

    status: Status
    message: str
    algorithm: str
    path: np.ndarray  # float64 (K, 3) [m] vertex positions, start to goal
    headings: np.ndarray  # float64 (K,) [rad] heading at each vertex
    vertices: np.ndarray  # int32 (K,) vertex indices
    cost: float
    cost_base: float  # sum of c(v_n) + w_dist * l
    cost_heading: float  # sum of w_psi |dpsi| (+ goal heading term)
    cost_slope: float  # sum of the non-negative Eq. 5 term
    goal_turn: float  # [rad] signed in-place turn at the goal ("hard" mode)
    expansions: int
    time_s: float  # [s] query wall time
    start_vertex: int
    goal_vertex: int
    start_distance: float  # [m] start point to its snapped (or nearest) vertex
    goal_distance: float  # [m] goal point to its snapped (or nearest) vertex
    scratch_bytes: int = 0  # bytes of the per-state search buffers of the thread that ran the query
    # (K,) [m] the graph's obstacle clearance at each path vertex (NaN off the graph); the
    # controller shortens its lookahead where it is small (ControllerConfig.lookahead_min)
    clearance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # [rad] the goal heading asked of plan(), wrapped to (-pi, pi]; None when none was given.
    # rollout() and the controller end by turning in place to it, except in mode "ignore".
    goal_heading: float | None = None
    goal_heading_mode: GoalHeadingMode = core_default(_P, "goal_heading_mode")
    # the search's own path (lattice vertices; OMPL: its path), its headings, vertices and cost
    lattice_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # float64 (L, 3) [m]
    lattice_headings: np.ndarray = field(default_factory=lambda: np.zeros(0))  # float64 (L,) [rad]
    lattice_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))  # int32 (L,)
    lattice_cost: float = 0.0
    smoothing: Smoothing = "none"  # stage ``path`` comes from: "arcs", "shortcut" or "none"
    smoothing_time_s: float = 0.0  # [s] wall time of the smoothing (not in time_s)
    # hierarchical planning (PlannerConfig.hierarchical): planned so; fell back to the whole graph
    # because the corridor held no path; coarse search time [s] (in time_s), its expansions, the
    # fine vertices of the corridor
    hierarchical: bool = False
    hierarchical_fallback: bool = False
    coarse_time_s: float = 0.0
    coarse_expansions: int = 0
    corridor_vertices: int = 0

    @property
    def found(self) -> bool:
        return self.status == "found"

    def __bool__(self) -> bool:
        return self.found

    @property
    def has_path(self) -> bool:
        """A path is present: ``"found"``, or ``"limit"`` with the best path so far."""
        return len(self.path) > 0

    @property
    def breakdown(self) -> dict[str, float]:
        """``{"base", "heading", "slope"}`` terms of :attr:`cost`."""
        return {"base": self.cost_base, "heading": self.cost_heading, "slope": self.cost_slope}

    @property
    def length(self) -> float:
        """[m] 3D length of the path."""
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum()) if len(self.path) > 1 else 0.0

    @property
    def total_turning(self) -> float:
        """[rad] sum of |heading changes| along the path (incl. an in-place goal turn)."""
        if len(self.headings) < 2:
            return 0.0
        d = np.diff(self.headings)
        return float(np.abs((d + np.pi) % (2 * np.pi) - np.pi).sum())


def path_clearance(graph: Any, vertices: np.ndarray) -> np.ndarray:
    """(K,) [m] ``graph.clearance`` (a graph or its core object) at each of ``vertices`` (NaN where a vertex is -1)."""
    out = np.full(len(vertices), np.nan)
    ok = vertices >= 0
    out[ok] = np.asarray(graph.clearance)[vertices[ok]]
    return out


def as_point(p: npt.ArrayLike, name: str) -> np.ndarray:
    try:
        arr = np.asarray(p, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be 3 numbers (x, y, z) [m]: {exc}") from exc
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) (x, y, z) [m], got {arr.size} values")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite [m], got {arr.tolist()}")
    return arr


def as_heading(h: float | None, name: str) -> float | None:
    if h is None:
        return None
    if isinstance(h, (bool, np.bool_)) or not isinstance(h, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number [rad] or None, got {h!r}")
    if not math.isfinite(float(h)):
        raise ValueError(f"{name} must be finite [rad], got {h!r}")
    return float(h)


def wrap_heading(h: float | None) -> float | None:
    """Heading [rad] wrapped to (-pi, pi]; None stays None."""
    if h is None:
        return None
    w = math.remainder(float(h), 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def result_from_core(r: Any, core_graph: Any, goal_heading: float | None, goal_heading_mode: GoalHeadingMode,
                     cls: type[R], **extra: Any) -> R:
    """A ``cls`` (:class:`PlanResult` or a subclass) from the C++ result ``r``.

    Every field of ``cls`` that the core result carries is copied; the path
    clearance comes from ``core_graph``; ``extra`` gives the subclass's own fields.
    """
    arrays = {"path": (-1, 3), "headings": (-1,), "vertices": (-1,), "lattice_path": (-1, 3),
              "lattice_headings": (-1,), "lattice_vertices": (-1,)}
    values: dict[str, Any] = {}
    for f in fields(cls):
        if f.name in arrays:
            values[f.name] = np.asarray(getattr(r, f.name)).reshape(arrays[f.name])
        elif f.name not in ("clearance", "goal_heading", "goal_heading_mode") and hasattr(r, f.name):
            values[f.name] = type(getattr(r, f.name))(getattr(r, f.name))
    if not hasattr(r, "lattice_path") or (len(values["lattice_path"]) == 0 and len(values["path"]) > 0):
        for name in ("path", "headings", "vertices", "cost"):
            values[f"lattice_{name}"] = values[name]
    values["clearance"] = path_clearance(core_graph, values["vertices"])
    values["goal_heading"] = wrap_heading(goal_heading)
    values["goal_heading_mode"] = str(goal_heading_mode)
    values.update(extra)
    return cls(**values)

"""Traversability graph and heading-aware A* (paper Sec. 2.1-2.2, Eqs. 1-7).

Python face of the C++ ``mmnav::build_graph`` and ``mmnav::plan``:

* :func:`build_graph` turns a :class:`~mmnav.TraversabilityMap` into a
  :class:`TraversabilityGraph` (ground graph on every free level, or a 3D
  free-voxel graph for an aerial robot).
* :func:`plan` searches it with the heading-aware A* over (vertex, arrival
  heading) states, or a baseline (``"astar"``, ``"dijkstra"``).

Cost definitions, the admissibility condition of the heuristic, the goal
heading modes and the state space: ``docs/planner.md``.  Frames: REP-103 /
ENU, metres, radians; headings in (-pi, pi] from +x towards +y.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from . import _core
from ._config import core_default, to_core
from .robot import RobotProfile

_G = _core.GraphConfig
_P = _core.PlannerConfig

#: Status values of :class:`PlanResult`.
STATUSES = ("found", "no_path", "start_invalid", "goal_invalid", "limit")
Algorithm = Literal["heading_astar", "astar", "dijkstra"]


def _check_numbers(obj: Any, prefix: str) -> None:
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.type in ("str", str):
            if not isinstance(v, str):
                raise ValueError(f"{prefix}.{f.name} must be a string, got {v!r}")
        elif f.type in ("bool", bool):
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{prefix}.{f.name} must be true or false, got {v!r}")
            setattr(obj, f.name, bool(v))
        else:
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"{prefix}.{f.name} must be a number, got {v!r}")
            if f.type in ("int", int):
                if not math.isfinite(float(v)) or float(v) != int(v):
                    raise ValueError(f"{prefix}.{f.name} must be an integer, got {v!r}")
                setattr(obj, f.name, int(v))
            else:
                setattr(obj, f.name, float(v))


@dataclass
class GraphConfig:
    """Parameters of :func:`build_graph` (mirrors C++ ``mmnav::GraphConfig``).

    Vertex cost, paper Eq. 1: ``c(v) = w_coll * A * exp(-(clearance/sigma)^2)
    + w_slope * theta / robot.max_slope``; the distance term ``w_dist * l``
    (Eq. 2, the edge length) is added per edge by the search.  Invalid values
    raise ``ValueError`` naming the field, its bound and the value.
    """

    collision_weight: float = core_default(_G, "collision_weight")  # w_coll [-]
    distance_weight: float = core_default(_G, "distance_weight")  # w_dist [cost/m]
    slope_weight: float = core_default(_G, "slope_weight")  # w_slope (Eq. 1) [-]
    collision_penalty: float = core_default(_G, "collision_penalty")  # A [-]
    collision_decay: float = core_default(_G, "collision_decay")  # sigma [m]
    clearance_search_radius: float = core_default(_G, "clearance_search_radius")  # [m]
    obstacle_margin: float = core_default(_G, "obstacle_margin")  # [m] obstacle sphere radius
    obstacle_min_height: float = core_default(_G, "obstacle_min_height")  # [m] < 0: robot.max_step
    aerial_resolution: float = core_default(_G, "aerial_resolution")  # [m] voxel edge
    aerial_min_altitude: float = core_default(_G, "aerial_min_altitude")  # [m] above ground reference
    aerial_max_altitude: float = core_default(_G, "aerial_max_altitude")  # [m] above ground reference
    num_threads: int = core_default(_G, "num_threads")  # OpenMP threads, 0 = default

    def __post_init__(self) -> None:
        _check_numbers(self, "graph")

    def to_core(self) -> Any:
        return to_core(self, _G)

    def validate(self) -> None:
        self.to_core().validate()


@dataclass
class PlannerConfig:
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
    """

    heading_weight: float = core_default(_P, "heading_weight")  # w_psi [cost/rad]
    terrain_weight: float = core_default(_P, "terrain_weight")  # w_slope of Eq. 5
    uphill_bias: float = core_default(_P, "uphill_bias")  # beta in [0, 1]
    goal_heading_weight: float = core_default(_P, "goal_heading_weight")  # w_goal [cost/rad]
    goal_heading_mode: str = core_default(_P, "goal_heading_mode")  # "soft" | "hard" | "ignore"
    goal_heading_tolerance: float = core_default(_P, "goal_heading_tolerance")  # [rad] for "hard"
    goal_turn_in_place: bool = core_default(_P, "goal_turn_in_place")
    distance_heuristic: str = core_default(_P, "distance_heuristic")  # "grid" | "euclidean"
    heuristic_inflation: float = core_default(_P, "heuristic_inflation")  # eps >= 1
    snap_tolerance: float = core_default(_P, "snap_tolerance")  # [m]
    max_expansions: int = core_default(_P, "max_expansions")
    time_limit: float = core_default(_P, "time_limit")  # [s]

    def __post_init__(self) -> None:
        _check_numbers(self, "planner")

    def to_core(self) -> Any:
        return to_core(self, _P)

    def validate(self) -> None:
        self.to_core().validate()


def _robot_core(robot: RobotProfile | str) -> Any:
    if isinstance(robot, str):
        robot = RobotProfile.builtin(robot)
    if isinstance(robot, _core.RobotProfile):
        return robot
    if not isinstance(robot, RobotProfile):
        raise ValueError(f"robot must be a RobotProfile or a built-in name, got {type(robot).__name__}")
    return robot.to_core()


def _graph_path(path: str | os.PathLike[str]) -> str:
    """``os.fspath(path)``, refusing an embedded NUL (C++ would silently cut the name there)."""
    p = os.fsdecode(os.fspath(path))
    if "\0" in p:
        raise ValueError(f"graph file path must not contain a NUL byte, got {p!r}")
    return p


class TraversabilityGraph:
    """The traversability graph T_G = (V, E) (paper Sec. 2.1).

    Arrays are read-only numpy views into the C++ graph (``._core``).  The
    graph is immutable; :func:`plan` may run on it from several threads at
    once.
    """

    def __init__(self, core: Any) -> None:
        if not isinstance(core, _core.TraversabilityGraph):
            raise ValueError(f"expected a core TraversabilityGraph, got {type(core).__name__}")
        self._core = core

    # ------------------------------------------------------------------ arrays
    @property
    def positions(self) -> np.ndarray:
        """float64 (V, 3) [m]: cell centre in xy and surface z (ground), or voxel centre (aerial)."""
        return self._core.positions

    @property
    def cost(self) -> np.ndarray:
        """float64 (V,): vertex part of Eq. 1 (collision + slope), >= 0."""
        return self._core.cost

    @property
    def slope(self) -> np.ndarray:
        """float64 (V,) [rad]: theta of Eq. 3 (0 for aerial graphs)."""
        return self._core.slope

    @property
    def normals(self) -> np.ndarray:
        """float64 (V, 3): unit upward surface normals."""
        return self._core.normals

    @property
    def clearance(self) -> np.ndarray:
        """float64 (V,) [m]: distance to the nearest relevant obstacle minus the margin; inf beyond the search radius."""
        return self._core.clearance

    @property
    def heading_mask(self) -> np.ndarray:
        """uint8 (V,): bit k set when the oriented footprint is free at heading k*pi/4."""
        return self._core.heading_mask

    @property
    def neighbors(self) -> np.ndarray:
        """int32 (V, D): neighbour in lattice direction d, or -1 (D = 8 ground, 26 aerial)."""
        return self._core.neighbors

    @property
    def edges(self) -> np.ndarray:
        """int32 (E, 2): directed edges (u, v)."""
        return np.asarray(self._core.edges())

    @property
    def obstacles(self) -> np.ndarray:
        """float64 (M, 3) [m]: obstacle points the footprint is checked against."""
        return self._core.obstacles

    # ------------------------------------------------------------------ scalars
    @property
    def kind(self) -> str:
        """``"ground"`` or ``"aerial"``."""
        return str(self._core.kind)

    @property
    def num_vertices(self) -> int:
        return int(self._core.num_vertices)

    @property
    def num_edges(self) -> int:
        return int(self._core.num_edges)

    @property
    def resolution(self) -> float:
        """[m] lattice spacing."""
        return float(self._core.resolution)

    @property
    def robot(self) -> RobotProfile:
        r = self._core.robot
        return RobotProfile(**{f.name: getattr(r, f.name) for f in dataclasses.fields(RobotProfile)})

    def memory_bytes(self) -> int:
        """Bytes held by the graph's arrays."""
        return int(self._core.memory_bytes())

    def __len__(self) -> int:
        return self.num_vertices

    def __repr__(self) -> str:
        return (f"TraversabilityGraph(kind={self.kind!r}, vertices={self.num_vertices}, edges={self.num_edges}, "
                f"resolution={self.resolution:g} m)")

    # ------------------------------------------------------------------ queries
    def nearest_vertex(self, point: npt.ArrayLike, radius: float = math.inf) -> tuple[int, float]:
        """(vertex, distance [m]) of the vertex nearest ``point`` (3,) within ``radius`` [m]; vertex -1 if none."""
        p = _as_point(point, "point")
        v, d = self._core.nearest_vertex(p, float(min(radius, 1e6)))
        return int(v), float(d)

    def footprint_free(self, vertex: int, heading: float) -> bool:
        """Exact (FCL) test: the robot's oriented footprint at ``vertex``, ``heading`` [rad] is clear."""
        return bool(self._core.footprint_free(int(vertex), float(heading)))

    def rotation_free(self, vertex: int, from_heading: float, to_heading: float) -> bool:
        """The searches' turning rule: the robot can rotate in place at ``vertex``
        from ``from_heading`` to ``to_heading`` [rad], the shorter way round,
        with its footprint clear at every heading of the arc (exact sweep)."""
        return bool(self._core.rotation_free(int(vertex), float(from_heading), float(to_heading)))

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the graph to a binary file (format in ``docs/planner.md``)."""
        _core.save_graph(self._core, _graph_path(path))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TraversabilityGraph:
        """Read a graph file.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a graph file, truncated, corrupt (checksum) or inconsistent.
        """
        p = _graph_path(path)
        if os.path.isdir(p):
            raise ValueError(f"graph file '{p}' is a directory, not a file")
        if not os.path.isfile(p):
            raise FileNotFoundError(f"graph file not found: {p}")
        return cls(_core.load_graph(p))


def build_graph(tmap: Any, robot: RobotProfile | str, config: GraphConfig | None = None) -> TraversabilityGraph:
    """Build the traversability graph of a map (paper Sec. 2.1, Eqs. 1-3).

    Args:
        tmap: a :class:`~mmnav.TraversabilityMap` (from :func:`~mmnav.build_map`
            or :func:`heightmap_to_map`), or its C++ core object.
        robot: a :class:`RobotProfile` or a built-in name.  An aerial robot
            (``robot.aerial``) gets the 3D free-voxel graph of the map's points
            (26-connected, obstacles inflated by its circumscribed radius,
            ``config.aerial_*`` altitude band); any other robot the ground
            graph on every free level (8-connected; edges within
            ``robot.max_step`` / ``robot.max_slope``; oriented footprint).
        config: :class:`GraphConfig`; ``None`` for the defaults.

    Raises:
        ValueError: a bad config or profile, or a map with inconsistent arrays.
    """
    core_map = getattr(tmap, "_core", tmap)
    if not isinstance(core_map, _core.TraversabilityMap):
        raise ValueError(f"tmap must be a TraversabilityMap, got {type(tmap).__name__}")
    cfg = config if config is not None else GraphConfig()
    if not isinstance(cfg, GraphConfig):
        raise ValueError(f"config must be a GraphConfig, got {type(cfg).__name__}")
    return TraversabilityGraph(_core.build_graph(core_map, _robot_core(robot), cfg.to_core()))


def heightmap_to_map(
    elevation: npt.ArrayLike,
    *,
    resolution: float = 0.1,
    x0: float = 0.0,
    y0: float = 0.0,
    obstacle: npt.ArrayLike | None = None,
    obstacle_points: npt.ArrayLike | None = None,
) -> Any:
    """A single-level :class:`~mmnav.TraversabilityMap` from a height grid.

    Args:
        elevation: (ny, nx) [m]; row ``iy``, column ``ix`` is the cell
            ``[x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, ...)``; NaN = no surface.
        obstacle: (ny, nx) bool/int, nonzero = the cell is an obstacle (it also
            gets a 2 m pillar of obstacle points at its centre, so it blocks
            the robot's body, not only its feet).
        obstacle_points: (M, 3) [m] obstacle points (walls, clutter).

    Slope (Eq. 3) and normals come from central differences of the elevation.
    """
    from .mapping import TraversabilityMap

    z = np.asarray(elevation, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"elevation must have shape (ny, nx), got shape {z.shape}")
    obs = None if obstacle is None else np.ascontiguousarray(np.asarray(obstacle) != 0, dtype=np.uint8)
    pts = None
    if obstacle_points is not None:
        pts = np.ascontiguousarray(obstacle_points, dtype=np.float64).reshape(-1, 3)
    return TraversabilityMap(_core.heightmap_to_map(z, obs, float(resolution), float(x0), float(y0), pts))


@dataclass(frozen=True)
class PlanResult:
    """Outcome of :func:`plan`.

    ``status`` is one of ``"found"``, ``"no_path"``, ``"start_invalid"``,
    ``"goal_invalid"``, ``"limit"``; ``message`` explains it (for an invalid
    endpoint: which one, and how far it lies from the nearest valid vertex).
    ``cost == cost_base + cost_heading + cost_slope`` (Eq. 6 summed over the
    path, plus the goal heading term in ``cost_heading``), evaluated the same
    way for every algorithm.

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

    status: str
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
    goal_heading_mode: str = core_default(_P, "goal_heading_mode")  # "soft" | "hard" | "ignore"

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


def path_clearance(graph: TraversabilityGraph, vertices: np.ndarray) -> np.ndarray:
    """(K,) [m] ``graph.clearance`` at each of ``vertices`` (NaN where a vertex is -1)."""
    out = np.full(len(vertices), np.nan)
    ok = vertices >= 0
    out[ok] = np.asarray(graph.clearance)[vertices[ok]]
    return out


def _as_point(p: npt.ArrayLike, name: str) -> np.ndarray:
    try:
        arr = np.asarray(p, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be 3 numbers (x, y, z) [m]: {exc}") from exc
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) (x, y, z) [m], got {arr.size} values")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite [m], got {arr.tolist()}")
    return arr


def _as_heading(h: float | None, name: str) -> float | None:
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


def plan(
    graph: TraversabilityGraph,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    start_heading: float | None = None,
    goal_heading: float | None = None,
    algorithm: Algorithm = "heading_astar",
    config: PlannerConfig | None = None,
) -> PlanResult:
    """Plan a path on ``graph`` (paper Algorithm 1).

    Args:
        graph: from :func:`build_graph` or :meth:`TraversabilityGraph.load`.
        start, goal: (3,) [m] world frame; each snaps to the nearest vertex
            within ``config.snap_tolerance`` (3D distance).
        start_heading, goal_heading: [rad] or ``None``.
        algorithm: ``"heading_astar"`` (states (vertex, arrival heading),
            step cost Eq. 6, heuristic Eq. 7), ``"dijkstra"`` (same states and
            costs, no heuristic: the optimality reference) or ``"astar"``
            (vertices only, no heading state).
        config: :class:`PlannerConfig`; ``None`` for the defaults.

    Returns:
        A :class:`PlanResult`; expected failures (no path, an endpoint off the
        graph, limits) are statuses.  Runs without the GIL.

    Raises:
        ValueError: non-finite or mis-shaped coordinates/headings, an unknown
            algorithm, or a bad config value.
    """
    if isinstance(algorithm, str) and algorithm.startswith("ompl:"):
        # OMPL comparison planners (mmnav/ompl.py, docs/ompl.md); config may be an OmplConfig.
        from .ompl import plan_ompl

        return plan_ompl(graph, start, goal, start_heading=start_heading, goal_heading=goal_heading,
                         algorithm=algorithm, config=config)
    core_graph = getattr(graph, "_core", graph)
    if not isinstance(core_graph, _core.TraversabilityGraph):
        raise ValueError(f"graph must be a TraversabilityGraph, got {type(graph).__name__}")
    cfg = config if config is not None else PlannerConfig()
    if not isinstance(cfg, PlannerConfig):
        raise ValueError(f"config must be a PlannerConfig, got {type(cfg).__name__}")
    if algorithm not in _core.planner_algorithms():
        raise ValueError(f"algorithm must be one of {list(_core.planner_algorithms())}, got {algorithm!r}")
    s = _as_point(start, "start")
    g = _as_point(goal, "goal")
    gh = _as_heading(goal_heading, "goal_heading")
    r = _core.plan(core_graph, s, g, _as_heading(start_heading, "start_heading"), gh, algorithm, cfg.to_core())
    return PlanResult(
        status=r.status,
        message=r.message,
        algorithm=r.algorithm,
        path=np.asarray(r.path).reshape(-1, 3),
        headings=np.asarray(r.headings).reshape(-1),
        vertices=np.asarray(r.vertices).reshape(-1),
        cost=float(r.cost),
        cost_base=float(r.cost_base),
        cost_heading=float(r.cost_heading),
        cost_slope=float(r.cost_slope),
        goal_turn=float(r.goal_turn),
        expansions=int(r.expansions),
        time_s=float(r.time_s),
        start_vertex=int(r.start_vertex),
        goal_vertex=int(r.goal_vertex),
        start_distance=float(r.start_distance),
        goal_distance=float(r.goal_distance),
        scratch_bytes=int(r.scratch_bytes),
        clearance=path_clearance(core_graph, np.asarray(r.vertices).reshape(-1)),
        goal_heading=wrap_heading(gh),
        goal_heading_mode=str(cfg.goal_heading_mode),
    )

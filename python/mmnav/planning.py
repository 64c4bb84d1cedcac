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
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
import numpy.typing as npt

from . import _core
from ._config import ConfigMixin, check_field_types, coerce_config, core_default, from_core, to_core
from ._plan_common import (STATUSES, GoalHeadingMode, HierarchicalMode, PlannerConfig, PlanResult, Status, as_heading,
                           as_point, path_clearance, result_from_core, wrap_heading)
from .ompl import OmplConfig, plan_ompl
from .robot import RobotProfile, robot_core
from .tiled import TiledMap

_G = _core.GraphConfig

#: Algorithms of :func:`plan`: the heading-aware A* and its baselines, and the OMPL planners.
Algorithm = Literal["heading_astar", "astar", "dijkstra", "ompl:rrtstar", "ompl:bitstar", "ompl:prmstar",
                    "ompl:rrtconnect"]
__all__ = ["STATUSES", "Algorithm", "GoalHeadingMode", "GraphConfig", "PlannerConfig", "PlanResult", "Status",
           "TraversabilityGraph", "build_graph", "heightmap_to_map", "path_clearance", "plan", "plan_refined",
           "wrap_heading", "HEADING_REFINEMENT"]


@dataclass
class GraphConfig(ConfigMixin):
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
    #: ground heading slots H, one of 8, 16, 32: the lattice moves are the
    #: 8-neighbourhood, plus knight moves (16), plus (1, 3) and (2, 3) moves (32)
    headings: int = core_default(_G, "headings")

    def __post_init__(self) -> None:
        check_field_types(self, "graph")

    def to_core(self) -> Any:
        return to_core(self, _G)

    def validate(self) -> None:
        self.to_core().validate()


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
        self._coarse: dict[int, Any] = {}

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
        """uint32 (V,): bit k set when the oriented footprint is free at heading slot k (:meth:`slot_heading`)."""
        return self._core.heading_mask

    @property
    def num_headings(self) -> int:
        """H: heading slots (``config.headings`` for a ground graph, 8 for an aerial one)."""
        return int(self._core.num_headings)

    def slot_heading(self, k: int) -> float:
        """[rad] heading of slot ``k`` in (-pi, pi]: atan2 of lattice direction k's cell offset (ground)."""
        return float(self._core.slot_heading(int(k)))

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
    def config(self) -> GraphConfig:
        """The :class:`GraphConfig` the graph was built with (a copy)."""
        return from_core(self._core.config, GraphConfig)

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
        p = as_point(point, "point")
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

    def coarse_graph(self, block: int | None = None) -> Any:
        """The coarse graph of hierarchical planning (C++ ``mmnav::CoarseGraph``) with blocks of ``block``
        cells per side (``None``: the default ``PlannerConfig.hierarchical_block``), built on first use
        and kept with the graph, so :func:`plan` builds it once per graph and block size.

        Its ``build_time_s`` [s], ``num_vertices``, ``num_edges`` and ``memory_bytes()`` describe it.

        Raises:
            ValueError: ``block`` < 1 or not an integer.
        """
        k = PlannerConfig().hierarchical_block if block is None else block
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"block must be an integer >= 1 [cells], got {block!r}")
        k = int(k)
        if k not in self._coarse:
            self._coarse[k] = _core.build_coarse_graph(self._core, k)
        return self._coarse[k]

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
            or :func:`heightmap_to_map`), or its C++ core object, or a
            :class:`~mmnav.TiledMap` (stitched whole by ``to_map()`` first:
            the graph and the stitched map must fit in memory).
        robot: a :class:`RobotProfile` or a built-in name.  An aerial robot
            (``robot.aerial``) gets the 3D free-voxel graph of the map's points
            (26-connected, obstacles inflated by its circumscribed radius,
            ``config.aerial_*`` altitude band); any other robot the ground
            graph on every free level (``config.headings`` lattice moves; edges within
            ``robot.max_step`` / ``robot.max_slope``; oriented footprint).
        config: :class:`GraphConfig`; ``None`` for the defaults.

    Raises:
        ValueError: a bad config or profile, or a map with inconsistent arrays.
    """
    if isinstance(tmap, TiledMap):
        tmap = tmap.to_map()
    core_map = getattr(tmap, "_core", tmap)
    if not isinstance(core_map, _core.TraversabilityMap):
        raise ValueError(f"tmap must be a TraversabilityMap, got {type(tmap).__name__}")
    cfg = coerce_config(config, GraphConfig)
    return TraversabilityGraph(_core.build_graph(core_map, robot_core(robot), cfg.to_core()))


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


def plan(
    graph: TraversabilityGraph,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    start_heading: float | None = None,
    goal_heading: float | None = None,
    algorithm: Algorithm = "heading_astar",
    config: PlannerConfig | OmplConfig | None = None,
    hierarchical: bool | HierarchicalMode | None = None,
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
        config: :class:`PlannerConfig`; ``None`` for the defaults.  For an
            ``"ompl:*"`` algorithm an :class:`~mmnav.OmplConfig` (or a
            :class:`PlannerConfig`, see :func:`~mmnav.plan_ompl`).
        hierarchical: overrides ``config.hierarchical`` for this query:
            ``True`` (``"on"``), ``False`` (``"off"``) or ``"auto"``; ``None``
            keeps the config's (default ``"auto"``).  A hierarchical query plans a
            coarse route on :meth:`TraversabilityGraph.coarse_graph` (built once per
            graph) and runs the search in a corridor around it, on the whole graph
            when the corridor holds no path (``docs/planner.md``, "Hierarchical
            planning"); the result's ``hierarchical`` and ``hierarchical_fallback``
            say which happened.

    Returns:
        A :class:`PlanResult`; expected failures (no path, an endpoint off the
        graph, limits) are statuses.  For the graph searches ``path`` is the
        smoothed path (``config.smoothing``, default ``"arcs"``: shortcuts and
        arcs checked like :func:`~mmnav.evaluate_path`) and ``lattice_path`` /
        ``lattice_cost`` the search's own path and optimum.  Runs without the GIL.

    Raises:
        ValueError: non-finite or mis-shaped coordinates/headings, an unknown
            algorithm, or a bad config value.
    """
    if isinstance(algorithm, str) and algorithm.startswith("ompl:"):
        if config is not None and not isinstance(config, (OmplConfig, PlannerConfig)):
            raise ValueError(f"config must be an mmnav.OmplConfig or mmnav.PlannerConfig, got {type(config).__name__}")
        if hierarchical not in (None, False, "auto", "off"):
            raise ValueError(f"hierarchical must be False, 'auto' or None for an OMPL algorithm, got {hierarchical!r}")
        return plan_ompl(graph, start, goal, start_heading=start_heading, goal_heading=goal_heading,
                         algorithm=algorithm, config=config)
    core_graph = getattr(graph, "_core", graph)
    if not isinstance(core_graph, _core.TraversabilityGraph):
        raise ValueError(f"graph must be a TraversabilityGraph, got {type(graph).__name__}")
    cfg = _with_hierarchical(coerce_config(config, PlannerConfig), hierarchical)
    if algorithm not in _core.planner_algorithms():
        raise ValueError(f"algorithm must be one of {list(_core.planner_algorithms())}, got {algorithm!r}")
    s = as_point(start, "start")
    g = as_point(goal, "goal")
    gh = as_heading(goal_heading, "goal_heading")
    core_cfg = cfg.to_core()
    coarse = None
    if isinstance(graph, TraversabilityGraph) and _core.uses_hierarchical(core_graph, s, g, algorithm, core_cfg):
        coarse = graph.coarse_graph(cfg.hierarchical_block)
    r = _core.plan(core_graph, s, g, as_heading(start_heading, "start_heading"), gh, algorithm, core_cfg, coarse)
    return result_from_core(r, core_graph, gh, cfg.goal_heading_mode, PlanResult)


def _with_hierarchical(cfg: PlannerConfig, hierarchical: bool | str | None) -> PlannerConfig:
    """``cfg`` with :func:`plan`'s ``hierarchical`` argument applied (True -> "on", False -> "off")."""
    if hierarchical is None:
        return cfg
    mode: HierarchicalMode
    if isinstance(hierarchical, (bool, np.bool_)):
        mode = "on" if hierarchical else "off"
    elif isinstance(hierarchical, str):
        mode = cast(HierarchicalMode, hierarchical)
    else:
        raise ValueError(f"hierarchical must be True, False, 'auto', 'on', 'off' or None, got {hierarchical!r}")
    return dataclasses.replace(cfg, hierarchical=mode)


#: Heading counts (``GraphConfig.headings``) that :func:`plan_refined` tries, coarse to fine.
HEADING_REFINEMENT = (8, 16, 32)


def _refinable(graph: TraversabilityGraph, result: PlanResult) -> bool:
    """A ``no_path`` of the heading search on a ground graph below the finest heading count: finer slots
    add moves and turns (a corner that only headings between the slots get round), so a path may exist."""
    return (result.status == "no_path" and result.algorithm in ("heading_astar", "dijkstra")
            and graph.kind == "ground" and graph.num_headings < HEADING_REFINEMENT[-1])


def plan_refined(tmap: Any, robot: RobotProfile | str, graph: TraversabilityGraph | None, start: npt.ArrayLike,
                 goal: npt.ArrayLike, *, graph_config: GraphConfig | None = None,
                 start_heading: float | None = None, goal_heading: float | None = None,
                 algorithm: Algorithm = "heading_astar",
                 config: PlannerConfig | None = None) -> tuple[PlanResult, TraversabilityGraph]:
    """:func:`plan`, refining the heading lattice where it is what blocks the path.

    Plans on ``graph`` (built from ``tmap`` with ``graph_config`` when ``graph`` is None; otherwise
    ``graph_config`` is not used).  When the heading search reports ``no_path`` on a ground graph, a
    corner or door may need headings between the lattice's slots: the graph is rebuilt from ``tmap`` at
    the next count of :data:`HEADING_REFINEMENT` (16, then 32) with the rest of the graph's own
    :attr:`~TraversabilityGraph.config` unchanged, and the query is planned again.  A goal that no
    heading count reaches thus costs up to two more graph builds and searches before ``no_path`` is
    final.  Other statuses, and ``"astar"``, aerial or OMPL queries, are returned as :func:`plan` gives
    them.  A refined result's
    ``message`` names the heading count it was planned at.

    Returns:
        ``(result, graph)``: the result and the graph it was planned on (``graph`` itself unless refined).

    Raises:
        ValueError: as :func:`build_graph` and :func:`plan`.
    """
    cfg = coerce_config(config, PlannerConfig)
    g = graph if graph is not None else build_graph(tmap, robot, graph_config)
    kwargs: dict[str, Any] = dict(start_heading=start_heading, goal_heading=goal_heading, algorithm=algorithm,
                                  config=cfg)
    result = plan(g, start, goal, **kwargs)
    coarse = g.num_headings
    while _refinable(g, result):
        finer = next(h for h in HEADING_REFINEMENT if h > g.num_headings)
        g = build_graph(tmap, robot, dataclasses.replace(g.config, headings=finer))
        result = plan(g, start, goal, **kwargs)
    if g.num_headings != coarse:
        note = f"planned with GraphConfig.headings={g.num_headings} after no path with {coarse} heading slots"
        result = dataclasses.replace(result, message=f"{result.message}; {note}" if result.message else note)
    return result, g

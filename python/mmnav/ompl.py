"""OMPL comparison planners (issue 6): RRT*, BIT*, PRM* and RRT-Connect on
the traversability graph's map, with the graph's footprint check and scored
by :func:`~mmnav.evaluation.evaluate_path`.

``mmnav.plan(graph, start, goal, algorithm="ompl:rrtstar", config=OmplConfig(...))``
reaches them; so does :func:`plan_ompl`.  State spaces (SE2 for
omnidirectional robots, Dubins for unicycle-only ones, xyz for the aerial
graph), validity, the turning-radius derivation, what is timed for PRM* and
the limits of determinism: ``docs/ompl.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy.typing as npt

from . import _core
from ._config import ConfigMixin, check_field_types, coerce_config, core_default
from .robot import robot_core
from ._plan_common import PlannerConfig, PlanResult, as_heading, as_point, result_from_core

_O = _core.OmplConfig
#: State spaces of :attr:`OmplConfig.state_space`.
StateSpace = Literal["auto", "se2", "dubins", "reeds_shepp", "xyz"]
#: Objectives of :attr:`OmplConfig.objective`.
Objective = Literal["mmnav", "length"]

#: Algorithm names of the OMPL planners.
OMPL_ALGORITHMS = tuple(_core.ompl_algorithms())


@dataclass
class OmplConfig(ConfigMixin):
    """Parameters of the OMPL planners (mirrors C++ ``mmnav::OmplConfig``).

    * ``budget`` [s]: wall time of the whole query (> 0).
    * ``seed``: seeds the query's samplers, goal sampling and planner
      generators (see ``docs/ompl.md`` for what stays nondeterministic).
    * ``state_space``: ``"auto"`` (aerial -> ``"xyz"``, omnidirectional ->
      ``"se2"``, unicycle-only -> ``"dubins"``), or one of ``"se2"``,
      ``"dubins"``, ``"reeds_shepp"``, ``"xyz"``.
    * ``turning_radius`` [m]: 0 derives it (robot.min_turning_radius, else
      robot.max_speed / robot.max_yaw_rate).
    * ``objective``: ``"mmnav"`` (the Eq. 6 cost as a density) or ``"length"``.
    * ``planner``: the :class:`PlannerConfig` whose weights, snap tolerance
      and goal-heading mode the query and its scoring use.
    """

    budget: float = core_default(_O, "budget")  # [s]
    seed: int = core_default(_O, "seed")
    state_space: StateSpace = core_default(_O, "state_space")
    turning_radius: float = core_default(_O, "turning_radius")  # [m]
    objective: Objective = core_default(_O, "objective")
    range: float = core_default(_O, "range")  # [m] 0 = OMPL default
    goal_bias: float = core_default(_O, "goal_bias")  # [-]
    goal_tolerance: float = core_default(_O, "goal_tolerance")  # [m] < 0: resolution / 2
    stop_at_first_solution: bool = core_default(_O, "stop_at_first_solution")
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.planner, PlannerConfig):
            raise ValueError(f"ompl.planner must be a PlannerConfig, got {type(self.planner).__name__}")
        check_field_types(self, "ompl")
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"ompl.seed must be an integer in [0, 2**32), got {self.seed!r}")

    def to_core(self) -> Any:
        core = _O()
        for f in dataclasses.fields(self):
            if f.name != "planner":
                setattr(core, f.name, getattr(self, f.name))
        return core

    def validate(self) -> None:
        self.to_core().validate()
        self.planner.validate()


@dataclass(frozen=True)
class OmplPlanResult(PlanResult):
    """:class:`~mmnav.planning.PlanResult` plus ``time_to_first_solution``.

    ``time_to_first_solution`` [s] from the query's start (NaN without a
    solution); ``expansions`` counts state validity checks; the cost fields
    are :func:`~mmnav.evaluate_path`'s.
    """

    time_to_first_solution: float = math.nan


def state_space(graph: Any, config: OmplConfig | None = None) -> str:
    """The state space ``config.state_space`` resolves to on ``graph``."""
    cfg = coerce_config(config, OmplConfig)
    return str(_core.ompl_state_space(getattr(graph, "_core", graph), cfg.to_core()))


def turning_radius(robot: Any, config: OmplConfig | None = None) -> float:
    """[m] Dubins / Reeds-Shepp turning radius derived for ``robot`` (see ``docs/ompl.md``)."""
    cfg = coerce_config(config, OmplConfig)
    return float(_core.ompl_turning_radius(robot_core(robot), cfg.to_core()))


def plan_ompl(
    graph: Any,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    start_heading: float | None = None,
    goal_heading: float | None = None,
    algorithm: str = "ompl:rrtstar",
    config: OmplConfig | PlannerConfig | None = None,
) -> OmplPlanResult:
    """Plan with an OMPL planner on ``graph``'s map.

    ``config`` may be an :class:`OmplConfig`, or a :class:`PlannerConfig`
    (then its ``time_limit`` is the budget and the rest are OMPL defaults).
    Expected outcomes (no solution in the budget -> ``"limit"``, an endpoint
    off the graph) are statuses.  Runs without the GIL.

    Raises:
        ValueError: an unknown algorithm (the message lists the choices), a
            budget <= 0, a turning radius that cannot be derived, bad
            coordinates or config values.
    """
    core_graph = getattr(graph, "_core", graph)
    if not isinstance(core_graph, _core.TraversabilityGraph):
        raise ValueError(f"graph must be a TraversabilityGraph, got {type(graph).__name__}")
    cfg = OmplConfig(budget=config.time_limit, planner=config) if isinstance(config, PlannerConfig) \
        else coerce_config(config, OmplConfig)
    if algorithm not in OMPL_ALGORITHMS:
        raise ValueError(f"algorithm must be one of {list(_core.planner_algorithms())}, got {algorithm!r}")
    s = as_point(start, "start")
    g = as_point(goal, "goal")
    gh = as_heading(goal_heading, "goal_heading")
    r = _core.plan_ompl(core_graph, s, g, as_heading(start_heading, "start_heading"), gh, algorithm,
                        cfg.to_core(), cfg.planner.to_core())
    return result_from_core(r, core_graph, gh, cfg.planner.goal_heading_mode, OmplPlanResult)

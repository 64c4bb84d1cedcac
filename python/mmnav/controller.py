"""Multi-model pure pursuit controller (paper Sec. 2.3, Eqs. 14-22).

The controller follows a path (K, 3) in the world frame (REP-103 ENU: x
forward, y left, z up).  Each call of ``MultiModelPurePursuit.step`` (or
``command_fields`` on floats) runs one method per stage:

1. ``_project_forward``: projects the robot onto the path, searching forward
   from the previous projection only (monotone progress, bounded window;
   ``_project_on_whole_path`` on the first call on a path);
2. ``_lookahead_point``: the lookahead point p_l at arc length L past the
   projection, interpolated between path points (L = L_d, shorter near
   obstacles; moved on where the path folds back);
3. ``_robot_frame_error``: the error in the robot frame,
   e_R = R_RW^T (p_l - p_r), with the full ZYX (roll, pitch, yaw) rotation
   (Eq. 14), and d, Δψ and z_disp (Eqs. 15-17);
4. ``_goal_latch`` and ``_goal_phase``: stops at the goal and turns to the
   goal heading;
5. ``_choose_model``: the unicycle model when |Δψ| < δ_ψ and |z_disp| < δ_z,
   the omnidirectional model otherwise (Eq. 18), restricted to the models
   the robot profile has;
6. ``_omnidirectional_law`` (u = S e_R, Eqs. 19-20) or ``_unicycle_law``
   (u = k_v d cos Δψ, ω = k_ω Δψ, Eqs. 21-22), saturated.

Design notes and the reasons for each default are in ``docs/controller.md``.
The class keeps per-path progress, so one instance follows one robot; it is
not thread-safe.  The forward projection, the longest loop of a step, runs
in the C++ core (``mmnav._core.PathProjector``, the same arithmetic as the
Python loop it replaced, kept as the reference in
``tests/python/test_controller_kernels.py``); the rest of the hot path is
on Python floats (the 3x3 rotation is written out), which is several times
faster than numpy on 3-vectors.
"""

from __future__ import annotations

import math
import sys
from bisect import bisect_right
from math import atan2, cos, sin, sqrt
from dataclasses import dataclass, field
from typing import Any, Literal, Optional, Union, cast

import numpy as np

from ._core import PathProjector
from ._config import ConfigMixin, coerce_config, finite_number
from .robot import OMNI, UNICYCLE, RobotProfile

MULTI = "multi"
#: Controller model names: Eq. 18 switching, or one model forced (the single-model baselines).
ControllerModel = Literal["multi", "unicycle", "omni"]
#: Omni-mode yaw policies.
YawPolicy = Literal["tangent", "hold"]
MODEL_CHOICES = (MULTI, UNICYCLE, OMNI)
YAW_POLICIES = ("tangent", "hold")

_TWO_PI = 2.0 * math.pi
#: ρ: the share of ω_max that the guarded law's spread turns may take, the rest is left to the feedback
_TURN_RATE_SHARE = 0.8
# slots make the per-step objects cheaper; dataclass(slots=...) needs Python 3.10
_SLOTS: dict[str, bool] = {"slots": True} if sys.version_info >= (3, 10) else {}


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] into (-π, π]."""
    w = math.remainder(a, _TWO_PI)
    return math.pi if w == -math.pi else w


# --------------------------------------------------------------------------- config
@dataclass
class ControllerConfig(ConfigMixin):
    """Parameters of :class:`MultiModelPurePursuit` (paper Sec. 2.3).

    Validation lives here (there is no C++ mirror): :meth:`validate` raises
    ``ValueError`` naming the field, the bound and the value, e.g.
    ``controller.lookahead_distance must be > 0 [m], got -0.1``.  It runs on
    construction and again when a controller is built from the config.

    Fields left ``None`` take the robot profile's limit when the controller
    is built: ``u_max_uni`` and ``u_max_omni`` from ``robot.max_speed``,
    ``omega_max`` from ``robot.max_yaw_rate``, ``search_window`` from L_d.

    Chattering guard: with ``hysteresis = h`` (default **0.2, on**), the
    omnidirectional model returns to the unicycle only once
    |Δψ| < (1 - h) δ_ψ and |z_disp| < (1 - h) δ_z; leaving the unicycle uses
    Eq. 18's thresholds unchanged, and the first decision on a path is plain
    Eq. 18.  ``hysteresis = 0`` gives exactly Eq. 18 at every step (pure Eq. 18
    flips model every step or two at a sharp corner: 84 switches on the
    4-corner test path vs 24 with h = 0.2, see ``docs/controller.md``).  With
    ``min_dwell_time = T`` (default 0, off: it needs ``RobotState.t``) a
    model, once chosen, is kept at least T seconds.

    Lookahead near obstacles (default **on**): a path that carries clearance
    (``PlanResult.clearance``, the graph's obstacle distance at each vertex)
    lets the lookahead shrink where the smallest clearance over the next L_d
    of path is small, from L_d down to ``lookahead_min`` at a clearance of
    the robot's circumscribed radius or less.  Pure pursuit cuts corners and
    turns early by about L_d; in a door only a little wider than the robot
    that swings the body into the frame.  A shorter lookahead tracks tighter
    and, since Eqs. 19-22 scale speed with the lookahead distance, also
    slows the robot there.  ``lookahead_min = None`` keeps L_d everywhere.

    Footprint guard (default **on**, ``footprint_guard``): on the stretches
    of a path where Eq. 18's choice would bring the robot's oriented
    footprint within ``guard_margin`` of an obstacle (the path's ``guard``
    intervals, found by :func:`mmnav.switching.guard_intervals`; without
    them, where the plan's clearance ahead is below the circumscribed radius
    plus ``guard_margin``), the controller follows the planned polyline at
    the planned headings in the omnidirectional model and brakes for the
    turns in place; elsewhere Eq. 18 is the rule.  ``docs/controller.md``,
    "Footprint guard", gives the law as equations.
    """

    lookahead_distance: float = 0.6  # [m] L_d, arc length from the projection to the lookahead point
    delta_psi: float = 0.8  # [rad] δ_ψ, Eq. 18 heading-error threshold for the unicycle model
    delta_z: float = 0.1  # [m] δ_z, Eq. 18 vertical-displacement threshold for the unicycle model
    k_v: float = 2.0  # [1/s] k_v, unicycle linear gain (Eq. 21)
    k_omega: float = 1.5  # [1/s] k_ω, yaw-rate gain (Eq. 22; also the omni "tangent" yaw policy)
    u_max_uni: Optional[float] = None  # [m/s] u_max^uni, unicycle speed bound; None -> robot.max_speed
    u_max_omni: Optional[float] = None  # [m/s] u_max^omni, omni speed bound (Eq. 20); None -> robot.max_speed
    omega_max: Optional[float] = None  # [rad/s] yaw-rate bound; None -> robot.max_yaw_rate
    epsilon: float = 1e-3  # [m] ε, omni dead zone: u = 0 when D = ||e_R|| < ε (Eq. 19)
    goal_tolerance: float = 0.05  # [m] stop when the robot is this close to the last path point
    goal_heading_tolerance: float = 0.05  # [rad] final-turn tolerance on the goal heading
    hysteresis: float = 0.2  # [-] in [0, 1): re-enter the unicycle below (1 - h) δ_ψ, (1 - h) δ_z; 0 = pure Eq. 18
    min_dwell_time: float = 0.0  # [s] keep a model at least this long after a switch; 0 = off
    yaw_policy: YawPolicy = "tangent"  # omni-mode yaw: "tangent" (turn to path direction at k_ω) or "hold"
    model: ControllerModel = "multi"  # "multi" (Eq. 18 switching), or a forced baseline: "unicycle" or "omni"
    search_window: Optional[float] = None  # [m] forward arc-length window of the projection search; None -> L_d
    # [m] L_d near obstacles: where the path's clearance ahead is at most the robot's circumscribed
    # radius r, the lookahead shrinks to this (capped at L_d), growing linearly back to L_d at
    # r + lookahead_clearance.
    # Needs a path that carries clearance (a PlanResult does); None = L_d everywhere.
    lookahead_min: Optional[float] = 0.4
    lookahead_clearance: float = 0.25  # [m] width of that ramp in clearance
    footprint_guard: bool = True  # follow the plan where Eq. 18 would bring the footprint near an obstacle
    guard_margin: float = 0.03  # [m] m_g, footprint margin of the guard (and of its clearance rule)
    guard_hysteresis: float = 0.05  # [m] h_g, the clearance rule leaves the guard above r + m_g + h_g
    guard_deceleration: float = 1.0  # [m/s^2] a_g, braking of the guarded law for turns in place and the goal
    guard_heading_tolerance: float = 0.4  # [rad] δ_g, the guarded law stops translating beyond this heading error
    # [m] b_g, half-width in arc length over which the guarded law spreads a planned turn in place
    # (on stretches the guard's rollout checked; 0 = turn in place at every vertex, as planned)
    guard_turn_blend: float = 0.3

    def __post_init__(self) -> None:
        self.validate()

    @classmethod
    def paper(cls, **overrides: Any) -> ControllerConfig:
        """The paper-faithful preset (Sec. 2.3): Eq. 18 exactly at every step
        (``hysteresis = 0``, no dwell time, no footprint guard), a fixed lookahead L_d
        (``lookahead_min = None``), and the omnidirectional model of Eqs.
        11-13, which commands no yaw (``yaw_policy = "hold"``).  Gains,
        thresholds and bounds keep their defaults; ``overrides`` set fields
        by name (e.g. ``model="omni"`` for a single-model baseline)."""
        preset: dict[str, Any] = dict(hysteresis=0.0, min_dwell_time=0.0, lookahead_min=None, yaw_policy="hold",
                                      footprint_guard=False)
        return cls.from_dict({**preset, **overrides}, source="ControllerConfig.paper")

    def validate(self, robot: Optional[RobotProfile] = None) -> None:
        """Check every field; with ``robot``, also that a forced model is one it has."""

        def positive(name: str, unit: str) -> None:
            v = finite_number(f"controller.{name}", getattr(self, name))
            if not v > 0.0:
                raise ValueError(f"controller.{name} must be > 0 [{unit}], got {v}")

        positive("lookahead_distance", "m")
        d_psi = finite_number("controller.delta_psi", self.delta_psi)
        if not 0.0 < d_psi <= math.pi:
            raise ValueError(f"controller.delta_psi must be in (0, pi] [rad], got {d_psi}")
        positive("delta_z", "m")
        positive("k_v", "1/s")
        positive("k_omega", "1/s")
        for name, unit in (("u_max_uni", "m/s"), ("u_max_omni", "m/s"), ("omega_max", "rad/s"),
                           ("search_window", "m"), ("lookahead_min", "m")):
            if getattr(self, name) is not None:
                positive(name, unit)
        positive("lookahead_clearance", "m")
        positive("guard_deceleration", "m/s^2")
        positive("guard_heading_tolerance", "rad")
        for name in ("guard_margin", "guard_hysteresis", "guard_turn_blend"):
            if not finite_number(f"controller.{name}", getattr(self, name)) >= 0.0:
                raise ValueError(f"controller.{name} must be >= 0 [m], got {getattr(self, name)}")
        if not isinstance(self.footprint_guard, bool):
            raise ValueError(f"controller.footprint_guard must be true or false, got {self.footprint_guard!r}")
        positive("epsilon", "m")
        positive("goal_tolerance", "m")
        positive("goal_heading_tolerance", "rad")
        h = finite_number("controller.hysteresis", self.hysteresis)
        if not 0.0 <= h < 1.0:
            raise ValueError(f"controller.hysteresis must be in [0, 1) [-], got {h}")
        dwell = finite_number("controller.min_dwell_time", self.min_dwell_time)
        if not dwell >= 0.0:
            raise ValueError(f"controller.min_dwell_time must be >= 0 [s], got {dwell}")
        if self.yaw_policy not in YAW_POLICIES:
            raise ValueError(f"controller.yaw_policy must be one of {list(YAW_POLICIES)}, got {self.yaw_policy!r}")
        if self.model not in MODEL_CHOICES:
            raise ValueError(f"controller.model must be one of {list(MODEL_CHOICES)}, got {self.model!r}")
        if robot is not None and self.model != MULTI and self.model not in robot.models:
            raise ValueError(
                f"controller.model is {self.model!r} but robot '{robot.name}' only has the models "
                f"{list(robot.models)}"
            )


def _plan_goal_heading(plan: Any) -> Optional[float]:
    """[rad] a plan-like object's ``.goal_heading``, or None when it has none or its
    ``.goal_heading_mode`` is ``"ignore"`` (the planner did not honour it)."""
    if getattr(plan, "goal_heading_mode", None) == "ignore":
        return None
    return getattr(plan, "goal_heading", None)


def _plan_clearance(plan: Any) -> Any:
    """A plan-like object's per-point ``.clearance`` when it has one for every path point, else None."""
    clearance = getattr(plan, "clearance", None)
    return clearance if clearance is not None and len(clearance) == len(plan.path) else None


# --------------------------------------------------------------------------- state / command
@dataclass(**_SLOTS)
class RobotState:
    """Robot pose and velocity in the world frame (REP-103 ENU).

    ``position`` [m] float64 (3,); ``roll``, ``pitch``, ``yaw`` [rad], ZYX
    Euler angles of R_RW (body to world); ``linear_velocity`` [m/s] (3,) and
    ``angular_velocity`` [rad/s] (3,) in the body frame (carried for logging;
    the pure pursuit law uses the pose only); ``t`` [s] time stamp, used only
    by ``ControllerConfig.min_dwell_time`` (it must not go backwards).
    """

    position: np.ndarray
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    linear_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position", "linear_velocity", "angular_velocity"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != (3,):
                raise ValueError(f"state.{name} must be a float64 array of shape (3,), got shape {a.shape}")
            setattr(self, name, a)


#: The fields of a :class:`Command` in order, as :meth:`MultiModelPurePursuit.command_fields` returns
#: them: model, vx, vy, vz [m/s], yaw_rate [rad/s], lookahead [m] and error [m] as 3-tuples, d [m],
#: delta_psi [rad], z_disp [m], progress [m], goal_phase, goal_reached.
CommandFields = tuple[str, float, float, float, float, tuple[float, float, float], tuple[float, float, float],
                       float, float, float, float, bool, bool]


class Command:
    """One controller output.  Velocities are in the robot (body) frame.

    ``model``: "unicycle" or "omni".  ``vx, vy, vz`` [m/s] body-frame linear
    velocity (unicycle: ``vx = v``, ``vy = vz = 0``); ``yaw_rate`` [rad/s]
    (unicycle: ω of Eq. 22; omni: the yaw policy).  ``lookahead`` [m] (3,)
    world point p_l; ``error`` [m] (3,) e_R of Eq. 14; ``d`` [m], ``delta_psi``
    [rad], ``z_disp`` [m] of Eqs. 15-17; ``progress`` [m] arc length of the
    robot's projection on the path; ``goal_phase``: the robot is at the goal
    position (stopped, possibly turning to the goal heading); ``goal_reached``:
    position and, if given, heading within tolerance: the run is over.

    Built from the fields in order (:data:`CommandFields`); ``lookahead`` and
    ``error`` may be given as 3-sequences and become float64 arrays when first
    read (a control loop that reads neither pays for no array).
    """

    __slots__ = ("model", "vx", "vy", "vz", "yaw_rate", "_lookahead", "_error", "d", "delta_psi", "z_disp",
                 "progress", "goal_phase", "goal_reached")
    _FIELDS = ("model", "vx", "vy", "vz", "yaw_rate", "lookahead", "error", "d", "delta_psi", "z_disp", "progress",
               "goal_phase", "goal_reached")

    def __init__(self, model: str, vx: float, vy: float, vz: float, yaw_rate: float, lookahead: Any, error: Any,
                 d: float, delta_psi: float, z_disp: float, progress: float, goal_phase: bool,
                 goal_reached: bool) -> None:
        self.model = model
        self.vx = vx
        self.vy = vy
        self.vz = vz
        self.yaw_rate = yaw_rate
        self._lookahead = lookahead
        self._error = error
        self.d = d
        self.delta_psi = delta_psi
        self.z_disp = z_disp
        self.progress = progress
        self.goal_phase = goal_phase
        self.goal_reached = goal_reached

    @property
    def lookahead(self) -> np.ndarray:
        """[m] float64 (3,): the lookahead point p_l (world frame)."""
        a = self._lookahead
        if type(a) is not np.ndarray:
            a = self._lookahead = np.array(a, dtype=np.float64)
        return cast(np.ndarray, a)

    @lookahead.setter
    def lookahead(self, value: Any) -> None:
        self._lookahead = value

    @property
    def error(self) -> np.ndarray:
        """[m] float64 (3,): e_R of Eq. 14 (robot frame)."""
        a = self._error
        if type(a) is not np.ndarray:
            a = self._error = np.array(a, dtype=np.float64)
        return cast(np.ndarray, a)

    @error.setter
    def error(self, value: Any) -> None:
        self._error = value

    def __repr__(self) -> str:
        return "Command(" + ", ".join(f"{name}={getattr(self, name)!r}" for name in self._FIELDS) + ")"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Command):
            return NotImplemented
        return all(np.array_equal(getattr(self, name), getattr(other, name)) if name in ("lookahead", "error")
                   else getattr(self, name) == getattr(other, name) for name in self._FIELDS)

    __hash__ = None  # type: ignore[assignment]  # mutable, like the dataclass it replaces

    @property
    def v(self) -> float:
        """[m/s] unicycle forward speed u^uni (Eq. 21); equals ``vx``."""
        return self.vx

    @property
    def omega(self) -> float:
        """[rad/s] yaw rate ω (Eq. 22); equals ``yaw_rate``."""
        return self.yaw_rate

    @property
    def e_R(self) -> np.ndarray:
        """[m] float64 (3,): the tracking error e_R of Eq. 14 (same array as ``error``)."""
        return self.error

    @property
    def body_velocity(self) -> np.ndarray:
        """[m/s] float64 (3,): (vx, vy, vz) in the body frame."""
        return np.array([self.vx, self.vy, self.vz])


# --------------------------------------------------------------------------- path
PathLike = Union["ReferencePath", np.ndarray, Any]


class ReferencePath:
    """A path prepared for tracking: points, cumulative arc length, headings.

    ``points`` float64 (K, 3) [m] world frame (REP-103 ENU), K >= 2, finite.
    ``headings`` optional float64 (K,) [rad].  ``goal_heading`` [rad] or None:
    explicit, else the last entry of ``headings`` when given (a plan that ends
    with an in-place turn carries the goal heading there), else no final
    turn.  ``clearance`` optional float64 (K,) [m], obstacle clearance at each
    point (NaN = unknown).  ``guard`` optional intervals ((s0, s1), ...) [m]
    of arc length (0 <= s0 <= s1, finite) on which the multi-model controller
    follows the plan (the footprint guard, :mod:`mmnav.switching`); None
    lets the controller fall back on the clearance.  ``exact_turns``
    optional intervals [m] (same form) inside which the guarded law turns in
    place at the planned vertices instead of spreading the turns over
    ``ControllerConfig.guard_turn_blend``.

    Consecutive duplicate points (closer than 1 nm) are merged for the
    geometry: the ``merged_*`` and ``segment_*`` attributes describe the K'
    merged points and the K' - 1 segments between them, as tuples of floats
    for per-step loops.  Every attribute is read-only (assigning one raises
    ``AttributeError``; the arrays are not writeable).
    """

    __slots__ = ("_points", "_headings", "_goal_heading", "_clearance", "_arc_length", "_length",
                 "_merged_x", "_merged_y", "_merged_z", "_merged_arc_length", "_merged_clearance",
                 "_segment_count", "_segment_length", "_segment_horizontal_length", "_segment_heading",
                 "_direction_x", "_direction_y", "_direction_z", "_constant_z", "_segments",
                 "_guard", "_exact_turns", "_segment_plan_heading", "_projector")
    _merged_clearance: Optional[tuple[float, ...]]
    #: per segment (arc length at its start, start x, y, z, unit direction x, y, z, length), for the projection
    _segments: tuple[tuple[float, float, float, float, float, float, float, float], ...]

    def __init__(self, points: Any, headings: Any = None, goal_heading: Optional[float] = None,
                 clearance: Any = None, guard: Any = None, exact_turns: Any = None) -> None:
        p = np.array(points, dtype=np.float64, copy=True)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"path must be a float64 array of shape (K, 3), got shape {p.shape}")
        if p.shape[0] < 2:
            raise ValueError(f"path must have at least 2 points, got {p.shape[0]}")
        if not np.isfinite(p).all():
            bad = int(np.argwhere(~np.isfinite(p).all(axis=1))[0, 0])
            raise ValueError(f"path must be finite, got {p[bad].tolist()} at row {bad}")
        h = None
        if headings is not None:
            h = np.array(headings, dtype=np.float64, copy=True).reshape(-1)
            if h.shape[0] != p.shape[0]:
                raise ValueError(f"path headings must have shape ({p.shape[0]},), got {h.shape}")
            if not np.isfinite(h).all():
                raise ValueError("path headings must be finite, got NaN or Inf")
            h.setflags(write=False)
        c = None
        if clearance is not None:
            c = np.array(clearance, dtype=np.float64, copy=True).reshape(-1)
            if c.shape[0] != p.shape[0]:
                raise ValueError(f"path clearance must have shape ({p.shape[0]},), got {c.shape}")
            if (c < 0).any():
                raise ValueError(f"path clearance must be >= 0 [m] (NaN = unknown), got {float(c[c < 0][0])}")
            c.setflags(write=False)
        if goal_heading is None and h is not None:
            goal_heading = float(h[-1])
        if goal_heading is not None:
            goal_heading = wrap_angle(finite_number("path.goal_heading", goal_heading))
        p.setflags(write=False)
        self._points = p
        self._headings = h
        self._goal_heading = goal_heading
        self._clearance = c
        self._guard = _guard_intervals(guard)
        self._exact_turns = _guard_intervals(exact_turns, "exact_turns")
        self._merge_geometry(p, c)

    def _merge_geometry(self, p: np.ndarray, clearance: Optional[np.ndarray]) -> None:
        """The merged points, their arc length and clearance, and the segments between them."""
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        keep = np.concatenate(([True], step > 1e-9))
        q = p[keep]
        seg = np.diff(q, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        s = np.concatenate(([0.0], np.cumsum(seg_len)))
        s.setflags(write=False)
        self._arc_length = s
        self._length = float(s[-1])
        self._merged_x, self._merged_y, self._merged_z = (tuple(q[:, i].tolist()) for i in range(3))
        self._merged_arc_length = tuple(s.tolist())
        self._segment_length = tuple(seg_len.tolist())
        self._segment_count = len(seg_len)
        if self._segment_count:
            u = seg / seg_len[:, None]
            hl = np.hypot(seg[:, 0], seg[:, 1])
        else:
            u = np.zeros((0, 3))
            hl = np.zeros(0)
        self._direction_x, self._direction_y, self._direction_z = (tuple(u[:, i].tolist()) for i in range(3))
        self._segment_horizontal_length = tuple(hl.tolist())
        self._segment_heading = tuple(math.atan2(sy, sx) if hh > 1e-9 else None
                                      for sx, sy, hh in zip(seg[:, 0].tolist(), seg[:, 1].tolist(), hl.tolist()))
        self._constant_z = bool(np.ptp(q[:, 2]) == 0.0)
        self._segments = tuple(zip(self._merged_arc_length, self._merged_x, self._merged_y, self._merged_z,
                                   self._direction_x, self._direction_y, self._direction_z, self._segment_length))
        n = self._segment_count
        self._projector = PathProjector(self._merged_arc_length[:n], self._merged_x[:n], self._merged_y[:n],
                                              self._merged_z[:n], self._direction_x, self._direction_y,
                                              self._direction_z, self._segment_length)
        self._merged_clearance = (
            tuple(np.minimum.reduceat(np.nan_to_num(clearance, nan=np.inf), np.flatnonzero(keep)).tolist())
            if clearance is not None else None)
        self._segment_plan_heading = self._plan_headings(np.flatnonzero(keep))

    def _plan_headings(self, kept: np.ndarray) -> tuple[float, ...]:
        """[rad] per segment: the planned heading at its end (the arrival heading of the last point
        merged into it), else the direction of travel of the last non-vertical segment so far."""
        n = self._segment_count
        if self._headings is not None:
            ends = np.append(kept[1:] - 1, len(self._points) - 1)
            return tuple(float(self._headings[ends[j + 1]]) for j in range(n))
        out = []
        last = 0.0
        for tangent in self._segment_heading:
            last = tangent if tangent is not None else last
            out.append(last)
        return tuple(out)

    # ------------------------------------------------------------------ as given
    @property
    def points(self) -> np.ndarray:
        """[m] float64 (K, 3), the path as given (world frame), not writeable."""
        return self._points

    @property
    def headings(self) -> Optional[np.ndarray]:
        """[rad] float64 (K,) planned heading at each point, not writeable; or None."""
        return self._headings

    @property
    def goal_heading(self) -> Optional[float]:
        """[rad] heading to turn to at the goal, in (-π, π]; or None (no final turn)."""
        return self._goal_heading

    @property
    def clearance(self) -> Optional[np.ndarray]:
        """[m] float64 (K,) obstacle clearance at each point (NaN = unknown), not writeable; or None."""
        return self._clearance

    # ------------------------------------------------------------------ merged points
    @property
    def arc_length(self) -> np.ndarray:
        """[m] float64 (K',) cumulative arc length at each merged point (0 first), not writeable."""
        return self._arc_length

    @property
    def length(self) -> float:
        """[m] total arc length."""
        return self._length

    @property
    def merged_x(self) -> tuple[float, ...]:
        """[m] x of each of the K' merged points (world frame)."""
        return self._merged_x

    @property
    def merged_y(self) -> tuple[float, ...]:
        """[m] y of each merged point (world frame)."""
        return self._merged_y

    @property
    def merged_z(self) -> tuple[float, ...]:
        """[m] z of each merged point (world frame, up)."""
        return self._merged_z

    @property
    def merged_arc_length(self) -> tuple[float, ...]:
        """[m] cumulative arc length at each merged point: :attr:`arc_length` as floats."""
        return self._merged_arc_length

    @property
    def merged_clearance(self) -> Optional[tuple[float, ...]]:
        """[m] clearance of each merged point (the smallest of the points merged into it; NaN -> inf),
        or None when the path carries no clearance."""
        return self._merged_clearance

    @property
    def guard(self) -> Optional[tuple[tuple[float, float], ...]]:
        """[m] arc-length intervals ((s0, s1), ...) of the footprint guard, or None (see the class)."""
        return self._guard

    @property
    def exact_turns(self) -> Optional[tuple[tuple[float, float], ...]]:
        """[m] arc-length intervals in which the guarded law turns in place exactly as planned, or None."""
        return self._exact_turns

    @property
    def segment_plan_heading(self) -> tuple[float, ...]:
        """[rad] planned heading of each segment: the arrival heading at its end when the path has
        headings, else its direction of travel (a vertical segment keeps the previous one)."""
        return self._segment_plan_heading

    @property
    def constant_z(self) -> bool:
        """True when every point has the same z."""
        return self._constant_z

    # ------------------------------------------------------------------ segments
    @property
    def segment_count(self) -> int:
        """K' - 1, the number of segments between merged points (0 when all points coincide)."""
        return self._segment_count

    @property
    def segment_length(self) -> tuple[float, ...]:
        """[m] 3D length of each segment (> 1 nm)."""
        return self._segment_length

    @property
    def segment_horizontal_length(self) -> tuple[float, ...]:
        """[m] length of each segment projected on the x-y plane."""
        return self._segment_horizontal_length

    @property
    def segment_heading(self) -> tuple[Optional[float], ...]:
        """[rad] direction of travel of each segment in the x-y plane, atan2(dy, dx) in (-π, π];
        None for a vertical segment (horizontal length <= 1 nm)."""
        return self._segment_heading

    @property
    def direction_x(self) -> tuple[float, ...]:
        """x component of each segment's unit direction (world frame)."""
        return self._direction_x

    @property
    def direction_y(self) -> tuple[float, ...]:
        """y component of each segment's unit direction (world frame)."""
        return self._direction_y

    @property
    def direction_z(self) -> tuple[float, ...]:
        """z component of each segment's unit direction (world frame)."""
        return self._direction_z

    # ------------------------------------------------------------------ construction, queries
    @classmethod
    def from_any(cls, path: PathLike, headings: Any = None, goal_heading: Optional[float] = None) -> ReferencePath:
        """Accept a ``ReferencePath``, an array (K, 3), or a plan-like object with ``.path``.

        A plan-like object (``mmnav.PlanResult``) must be ``found`` when it has
        that attribute; its ``.headings``, ``.goal_heading`` and ``.clearance``
        (if any) are used.  Its ``.goal_heading`` is skipped when its
        ``.goal_heading_mode`` is ``"ignore"``: the path then ends at the
        last entry of ``.headings``, like a plan without a goal heading.
        """
        if isinstance(path, ReferencePath):
            if headings is None and goal_heading is None:
                return path
            return cls(path.points, headings if headings is not None else path.headings,
                       goal_heading if goal_heading is not None else path.goal_heading, path.clearance,
                       path.guard, path.exact_turns)
        if hasattr(path, "path"):
            found = getattr(path, "found", True)
            if not found:
                status = getattr(path, "status", "?")
                if len(getattr(path, "path", ())) > 0:  # "limit" with the best path so far
                    raise ValueError(f"path: the plan's status is {status!r}: its path is the best found so far, "
                                     "not proven optimal; pass plan.path and plan.headings to follow it anyway")
                raise ValueError(f"path: the plan has no path to follow (status {status!r})")
            if headings is None:
                headings = getattr(path, "headings", None)
            if goal_heading is None:
                goal_heading = _plan_goal_heading(path)
            return cls(path.path, headings, goal_heading, _plan_clearance(path))
        return cls(path, headings, goal_heading)

    def point_at(self, s: float) -> tuple[float, float, float, int]:
        """World point [m] at arc length ``s`` [m] (clamped to the path) and its segment index."""
        x, y, z = self._merged_x, self._merged_y, self._merged_z
        if self._segment_count == 0 or s <= 0.0:
            return x[0], y[0], z[0], 0
        j = min(int(np.searchsorted(self._arc_length, s, side="right")) - 1, self._segment_count - 1)
        tau = min(s - self._merged_arc_length[j], self._segment_length[j])
        return (x[j] + tau * self._direction_x[j], y[j] + tau * self._direction_y[j],
                z[j] + tau * self._direction_z[j], j)


def _guard_intervals(guard: Any, name: str = "guard") -> Optional[tuple[tuple[float, float], ...]]:
    """``guard`` as a tuple of (s0, s1) [m], 0 <= s0 <= s1, finite; ValueError naming ``name`` and
    the bad interval."""
    if guard is None:
        return None
    out = []
    for item in guard:
        try:
            a, b = (float(v) for v in item)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"path {name} intervals must be pairs (s0, s1) [m], got {item!r}") from exc
        if not (math.isfinite(a) and math.isfinite(b) and 0.0 <= a <= b):
            raise ValueError(f"path {name} interval must be finite with 0 <= s0 <= s1 [m], got ({a}, {b})")
        out.append((a, b))
    return tuple(out)


def _parse_state(state: Any) -> tuple[float, float, float, float, float, float, float]:
    """Slow path of :meth:`MultiModelPurePursuit.step`: read ``state`` with clear errors."""
    if not all(hasattr(state, a) for a in ("position", "roll", "pitch", "yaw")):
        raise ValueError(f"state must be an mmnav.RobotState, got {type(state).__name__}")
    try:
        p = np.asarray(state.position, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"state.position must be a float64 array of shape (3,), got {state.position!r}") from exc
    if p.shape != (3,):
        raise ValueError(f"state.position must be a float64 array of shape (3,), got shape {p.shape}")
    vals = []
    for name in ("roll", "pitch", "yaw", "t"):
        v = getattr(state, name, 0.0)
        vals.append(finite_number(f"state.{name}", v) if not isinstance(v, float) else v)
    x, y, z = p.tolist()
    return x, y, z, vals[0], vals[1], vals[2], vals[3]


# --------------------------------------------------------------------------- controller
class MultiModelPurePursuit:
    """Pure pursuit that switches between the unicycle and omnidirectional models.

    ``robot``: :class:`mmnav.RobotProfile` (its ``models`` decide which
    models may be used; its ``max_speed``/``max_yaw_rate`` are the default
    bounds; ``min_turning_radius > 0`` limits |ω| <= |u| / r_min in unicycle
    mode and disables the final in-place turn).  ``config``:
    :class:`ControllerConfig` (default-constructed when None).  With
    ``config.model = "unicycle"`` or ``"omni"`` the same class is the
    single-model baseline.

    Call :meth:`step` once per control cycle (or :meth:`command_fields` on
    floats, after :meth:`set_path`).  Progress along the path is kept
    between calls and never goes back.  Passing the same object again costs
    nothing; an equal copy (same points, headings, goal heading; found by
    comparing them) keeps the progress; a different path starts over on it
    (projection searched over the whole new path).  :meth:`reset` forgets
    the progress.  The path is read when first seen: modifying the same
    array in place afterwards is not noticed (pass a new one).

    One cycle is one method per stage (``docs/controller.md``): the
    projection, :meth:`_lookahead_point`, :meth:`_robot_frame_error` (Eqs.
    14-17), the goal phase, :meth:`_choose_model` (Eq. 18), and
    :meth:`_omnidirectional_law` (Eqs. 19-20) or :meth:`_unicycle_law`
    (Eqs. 21-22).
    """

    def __init__(self, robot: RobotProfile, config: Optional[ControllerConfig] = None) -> None:
        if not hasattr(robot, "models"):
            raise ValueError(f"robot must be an mmnav.RobotProfile, got {type(robot).__name__}")
        self.robot = robot
        self.config = coerce_config(config, ControllerConfig)
        self.config.validate(robot)
        c = self.config
        self._lookahead_distance = float(c.lookahead_distance)
        self._delta_psi = float(c.delta_psi)
        self._delta_z = float(c.delta_z)
        self._k_v = float(c.k_v)
        self._k_omega = float(c.k_omega)
        self._u_max_uni = float(c.u_max_uni if c.u_max_uni is not None else robot.max_speed)
        self._u_max_omni = float(c.u_max_omni if c.u_max_omni is not None else robot.max_speed)
        self._omega_max = float(c.omega_max if c.omega_max is not None else robot.max_yaw_rate)
        self._epsilon = float(c.epsilon)
        self._goal_tolerance = float(c.goal_tolerance)
        self._goal_heading_tolerance = float(c.goal_heading_tolerance)
        self._hysteresis = float(c.hysteresis)
        self._min_dwell_time = float(c.min_dwell_time)
        self._hold_yaw = c.yaw_policy == "hold"
        self._search_window = float(c.search_window if c.search_window is not None else c.lookahead_distance)
        self._min_turning_radius = float(robot.min_turning_radius) if robot.unicycle else 0.0
        self._aerial = bool(robot.aerial)
        self._lookahead_min = (min(float(c.lookahead_min), self._lookahead_distance)
                               if c.lookahead_min is not None else None)
        self._lookahead_clearance = float(c.lookahead_clearance)
        self._circumscribed_radius = float(robot.circumscribed_radius)
        self._guard_enter = self._circumscribed_radius + float(c.guard_margin)
        self._guard_leave = self._guard_enter + float(c.guard_hysteresis)
        self._guard_deceleration = float(c.guard_deceleration)
        self._guard_heading_tolerance = float(c.guard_heading_tolerance)
        self._guard_turn_blend = float(c.guard_turn_blend)
        models = robot.models if c.model == MULTI else (c.model,)
        self.models: tuple[str, ...] = tuple(models)  # models this controller may command
        self._can_unicycle = UNICYCLE in models
        self._can_omni = OMNI in models
        self._footprint_guard = bool(c.footprint_guard) and self._can_unicycle and self._can_omni
        self._guard_clearance: Optional[list[float]] = None
        self._heading_pieces: tuple[list[float], list[float], list[float], list[float]] = ([], [], [], [])
        self._speed_limits: tuple[list[float], list[float]] = ([], [])
        self._path_key: Any = None
        self._path: Optional[ReferencePath] = None
        self.reset()

    # ------------------------------------------------------------------ public
    def reset(self) -> None:
        """Forget progress, the current model and the goal latch (keeps the path)."""
        self._segment = 0
        self._progress = 0.0
        self._projected = False
        self._model: Optional[str] = None
        self._model_since = -math.inf
        self._last_time = -math.inf
        self._at_goal = False
        self._guarded = False

    @property
    def path(self) -> Optional[ReferencePath]:
        """The prepared path being followed (None before the first step)."""
        return self._path

    @property
    def progress(self) -> float:
        """[m] arc length of the latest projection on the path."""
        return self._progress

    @property
    def segment(self) -> int:
        """Index of the path segment (between merged points) that holds the latest projection."""
        return self._segment

    @property
    def u_max_uni(self) -> float:
        """[m/s] unicycle speed bound u_max^uni (config, else the robot's ``max_speed``)."""
        return self._u_max_uni

    @property
    def u_max_omni(self) -> float:
        """[m/s] omnidirectional speed bound u_max^omni of Eq. 20 (config, else ``max_speed``)."""
        return self._u_max_omni

    @property
    def omega_max(self) -> float:
        """[rad/s] yaw-rate bound (config, else the robot's ``max_yaw_rate``)."""
        return self._omega_max

    @property
    def speed_bound(self) -> float:
        """[m/s] the lowest speed bound among the models this controller may command."""
        return min(self._u_max_uni if self._can_unicycle else math.inf,
                   self._u_max_omni if self._can_omni else math.inf)

    @property
    def search_window(self) -> float:
        """[m] forward arc-length window of the projection search."""
        return self._search_window

    @property
    def goal_tolerance(self) -> float:
        """[m] distance to the last path point within which the robot stops."""
        return self._goal_tolerance

    def set_path(self, path: PathLike, headings: Any = None, goal_heading: Optional[float] = None) -> ReferencePath:
        """Prepare ``path`` (see :meth:`ReferencePath.from_any`) and start over on it."""
        ref = ReferencePath.from_any(path, headings, goal_heading)
        self._path_key = path
        self._path = ref
        self._prepare_guard(ref)
        self.reset()
        return ref

    def step(self, state: RobotState, path: PathLike) -> Command:
        """One control cycle: the command that tracks ``path`` from ``state``.

        ``path``: (K, 3) float64 array [m], a plan-like object with ``.path``
        (and optional ``.headings`` (K,) [rad], ``.goal_heading``), or a
        :class:`ReferencePath`.  Raises ``ValueError`` for a bad path or a
        non-finite state; reaching the goal is reported in the command.
        """
        if path is not self._path_key:
            if self._same_path(path):
                self._path_key = path  # an equal copy (e.g. np.asarray each cycle): keep the progress
            else:
                self.set_path(path)
        try:
            x, y, z = state.position.tolist()
            roll, pitch, yaw, t = float(state.roll), float(state.pitch), float(state.yaw), float(state.t)
        except (AttributeError, TypeError, ValueError):
            x, y, z, roll, pitch, yaw, t = _parse_state(state)
        return Command(*self.command_fields(x, y, z, roll, pitch, yaw, t))

    def check_state(self, x: float, y: float, z: float, roll: float, pitch: float, yaw: float, t: float) -> None:
        """Raise ``ValueError`` naming the first non-finite value of a pose [m, rad] and time [s]."""
        for name, v in (("position[0]", x), ("position[1]", y), ("position[2]", z), ("roll", roll),
                        ("pitch", pitch), ("yaw", yaw), ("t", t)):
            if not math.isfinite(v):
                raise ValueError(f"state.{name} must be finite, got {v}")

    def command_fields(self, x: float, y: float, z: float, roll: float, pitch: float, yaw: float,
                       t: float) -> CommandFields:
        """One control cycle on floats, on the path of the last :meth:`set_path` or :meth:`step`.

        ``x, y, z`` [m] world position, ``roll, pitch, yaw`` [rad] ZYX Euler
        angles of R_RW, ``t`` [s] time stamp.  Returns the fields of
        :class:`Command` in order, with the lookahead and the error as
        3-tuples (no numpy per call: the fast path of closed-loop loops such
        as :func:`mmnav.rollout`).  Raises ``ValueError`` as :meth:`step`.
        """
        if (x + y + z + roll + pitch + yaw + t) * 0.0 != 0.0:  # NaN or inf when any of them is
            self.check_state(x, y, z, roll, pitch, yaw, t)
        path = self._path
        if path is None:
            raise ValueError("path: no path set; pass one to step() or set_path()")
        if self._min_dwell_time > 0.0:
            self._check_time(t)
        if self._projected:
            self._project_forward(path, x, y, z)
        else:
            self._project_on_whole_path(path, x, y, z)
            self._projected = True
        segment, lx, ly, lz, at_end = self._lookahead_point(path, x, y, z)
        ex, ey, ez, d, delta_psi, z_disp = self._robot_frame_error(lx - x, ly - y, lz - z, roll, pitch, yaw)
        at_goal = self._at_goal = at_end and self._goal_latch(path, x, y, z)
        if at_goal:
            model, yaw_rate, reached = self._goal_phase(path, yaw)
            return (model, 0.0, 0.0, 0.0, yaw_rate, (lx, ly, lz), (ex, ey, ez), d, delta_psi, z_disp,
                    self._progress, True, reached)
        if self._guard_clearance is not None and self._guard_active():
            if self._model != OMNI:
                self._model_since = t
            self._model = OMNI
            vx, vy, yaw_rate = self._guarded_law(path, x, y, yaw)
            return (OMNI, vx, vy, 0.0, yaw_rate, (lx, ly, lz), (ex, ey, ez), d, delta_psi, z_disp,
                    self._progress, False, False)
        model = self._choose_model(path, delta_psi, z_disp, t)
        if model == UNICYCLE:
            v, yaw_rate = self._unicycle_law(d, delta_psi)
            return (model, v, 0.0, 0.0, yaw_rate, (lx, ly, lz), (ex, ey, ez), d, delta_psi, z_disp,
                    self._progress, False, False)
        vx, vy, vz, yaw_rate = self._omnidirectional_law(path, segment, ex, ey, ez, yaw)
        return (model, vx, vy, vz, yaw_rate, (lx, ly, lz), (ex, ey, ez), d, delta_psi, z_disp,
                self._progress, False, False)

    # ------------------------------------------------------------------ path bookkeeping
    def _same_path(self, path: PathLike) -> bool:
        """True when ``path`` holds the same points, headings, goal heading and clearance as the current path."""
        ref = self._path
        if ref is None:
            return False
        cl = None
        if isinstance(path, ReferencePath):
            if path.guard != ref.guard or path.exact_turns != ref.exact_turns:
                return False
            pts, hd, gh, cl = path.points, path.headings, path.goal_heading, path.clearance
        elif hasattr(path, "path"):
            pts, hd, gh = path.path, getattr(path, "headings", None), _plan_goal_heading(path)
            if gh is None and hd is not None:
                gh = ref.goal_heading  # derived from the headings, compared with them below
            cl = _plan_clearance(path)
        else:
            pts, hd, gh = path, None, None
        try:
            p = np.asarray(pts, dtype=np.float64)
        except (TypeError, ValueError):
            return False
        if p.shape != ref.points.shape or not np.array_equal(p, ref.points):
            return False
        ref_hd, ref_cl = ref.headings, ref.clearance
        if (hd is None) != (ref_hd is None):
            return False
        if hd is not None and ref_hd is not None:
            h = np.asarray(hd, dtype=np.float64).reshape(-1)
            if h.shape != ref_hd.shape or not np.array_equal(h, ref_hd):
                return False
        if (cl is None) != (ref_cl is None):
            return False
        if cl is not None and ref_cl is not None and not np.array_equal(
                np.asarray(cl, dtype=np.float64).reshape(-1), ref_cl, equal_nan=True):
            return False
        gh = None if gh is None else wrap_angle(float(gh))
        return gh == ref.goal_heading

    def _check_time(self, t: float) -> None:
        """With a dwell time: ``t`` [s] must not go backwards; remember it."""
        if t < self._last_time:
            raise ValueError(f"state.t must not go backwards when min_dwell_time > 0, got {t} after {self._last_time}")
        self._last_time = t

    # ------------------------------------------------------------------ 1. projection
    def _project_on_whole_path(self, path: ReferencePath, x: float, y: float, z: float) -> None:
        """First projection on a new path: nearest point over the whole path (earliest on ties)."""
        if path._segment_count == 0:
            self._segment, self._progress = 0, 0.0
            return
        px = np.asarray(path._merged_x)
        py = np.asarray(path._merged_y)
        pz = np.asarray(path._merged_z)
        a = np.stack([px[:-1], py[:-1], pz[:-1]], axis=1)
        u = np.stack([path._direction_x, path._direction_y, path._direction_z], axis=1)
        ln = np.asarray(path._segment_length)
        rel = np.array([x, y, z]) - a
        tau = np.clip((rel * u).sum(axis=1), 0.0, ln)
        dist2 = ((rel - tau[:, None] * u) ** 2).sum(axis=1)
        j = int(np.argmin(dist2))
        self._segment = j
        self._progress = path._merged_arc_length[j] + float(tau[j])

    def _project_forward(self, path: ReferencePath, x: float, y: float, z: float) -> None:
        """Monotone projection: nearest point on the segments within the forward search window (the
        C++ kernel ``mmnav._core.PathProjector.project_forward``)."""
        if path._segment_count:
            self._segment, self._progress = path._projector.project_forward(
                self._segment, self._progress, self._search_window, x, y, z)

    # ------------------------------------------------------------------ 2. lookahead point
    def _lookahead_point(self, path: ReferencePath, x: float, y: float,
                         z: float) -> tuple[int, float, float, float, bool]:
        """The lookahead point p_l [m] (world) at arc length L past the projection.

        Returns (segment holding p_l, x, y, z, at_end); at_end when p_l is
        clamped to the last point.  L is L_d, or shorter near obstacles
        (:meth:`_lookahead_distance_near_obstacles`); where p_l lands closer
        than L / 2 to the robot, :meth:`_unfold_lookahead` moves it on.
        """
        n = path._segment_count
        progress = self._progress
        distance = self._lookahead_distance
        if self._lookahead_min is not None and path._merged_clearance is not None and n:
            distance = self._lookahead_distance_near_obstacles(path, progress)
        s_l = progress + distance
        if n == 0 or s_l >= path._length:
            return n - 1 if n else 0, path._merged_x[-1], path._merged_y[-1], path._merged_z[-1], True
        S = path._merged_arc_length
        j = self._segment
        while S[j + 1] < s_l:
            j += 1
        sj, ax, ay, az, ux, uy, uz, _ = path._segments[j]
        tau = s_l - sj
        lx = ax + tau * ux
        ly = ay + tau * uy
        lz = az + tau * uz
        dx = lx - x
        dy = ly - y
        dz = lz - z if self._aerial else 0.0
        if dx * dx + dy * dy + dz * dz < 0.25 * distance * distance:
            return self._unfold_lookahead(path, j, tau, x, y, z, distance)
        return j, lx, ly, lz, False

    def _lookahead_distance_near_obstacles(self, path: ReferencePath, progress: float) -> float:
        """[m] L: from L_d down to ``lookahead_min`` as the smallest clearance over [s, s + L_d] of
        path falls from r + ``lookahead_clearance`` to the circumscribed radius r."""
        clearance = path._merged_clearance
        assert clearance is not None
        distance = self._lookahead_distance
        segment = self._segment
        # merged points from the segment's start to the first one past progress + L_d (or the last)
        end = bisect_right(path._merged_arc_length, progress + distance, segment + 1)
        c = min(clearance[segment:end + 1])
        f = (c - self._circumscribed_radius) / self._lookahead_clearance
        if f < 1.0:
            shortest = self._lookahead_min
            assert shortest is not None
            distance = shortest + (distance - shortest) * (f if f > 0.0 else 0.0)
        return distance

    def _unfold_lookahead(self, path: ReferencePath, j: int, tau: float, x: float, y: float, z: float,
                          distance: float) -> tuple[int, float, float, float, bool]:
        """Where the path folds back within L (``distance`` [m]), the lookahead walks on to the first
        path point at least L / 2 from the robot, or to the goal, and the progress rises to L
        before it.  Returns what :meth:`_lookahead_point` returns."""
        j, tau, lx, ly, lz, at_end = self._first_point_beyond(path, j, tau, x, y, z, 0.25 * distance * distance)
        S = path._merged_arc_length
        s_floor = (S[j] + tau if not at_end else path._length) - distance
        if s_floor > self._progress:
            k = self._segment
            n = path._segment_count
            while k + 1 < n and S[k + 1] <= s_floor:
                k += 1
            self._segment = k
            self._progress = s_floor
        return j, lx, ly, lz, at_end

    def _first_point_beyond(self, path: ReferencePath, j: int, tau: float, x: float, y: float, z: float,
                            r2: float) -> tuple[int, float, float, float, float, bool]:
        """From (segment j, offset tau [m]) walk on to the first path point >= sqrt(r2) [m] from the robot.

        Returns (segment, offset, x, y, z, at_end); at_end when there is none (then the goal).
        Distances are horizontal for a ground robot, 3D for an aerial one.
        """
        n = path._segment_count
        px, py, pz, L = path._merged_x, path._merged_y, path._merged_z, path._segment_length
        ux, uy, uz = path._direction_x, path._direction_y, path._direction_z
        wz = 1.0 if self._aerial else 0.0
        while j < n:
            ax = px[j] - x
            ay = py[j] - y
            az = (pz[j] - z) * wz
            ex = ux[j]
            ey = uy[j]
            ez = uz[j] * wz
            qx = ax + tau * ex
            qy = ay + tau * ey
            qz = az + tau * ez
            if qx * qx + qy * qy + qz * qz >= r2:
                return j, tau, px[j] + tau * ex, py[j] + tau * ey, pz[j] + tau * uz[j], False
            # inside at tau: the segment's line leaves the circle at the larger root of
            # |A + t e|^2 = r^2, i.e. a t^2 + 2 b t + c = 0
            a = ex * ex + ey * ey + ez * ez
            if a > 1e-12:
                b = ax * ex + ay * ey + az * ez
                c = ax * ax + ay * ay + az * az - r2
                t_out = (-b + sqrt(max(b * b - a * c, 0.0))) / a
                if t_out <= L[j]:
                    return j, t_out, px[j] + t_out * ex, py[j] + t_out * ey, pz[j] + t_out * uz[j], False
            j += 1
            tau = 0.0
        return n - 1, L[n - 1], px[-1], py[-1], pz[-1], True

    # ------------------------------------------------------------------ 3. error, Eqs. 14-17
    def _robot_frame_error(self, dx: float, dy: float, dz: float, roll: float, pitch: float,
                           yaw: float) -> tuple[float, float, float, float, float, float]:
        """Eq. 14: e_R = R_RW^T (p_l - p_r) [m] from the world offset (dx, dy, dz) = p_l - p_r [m],
        with R_RW = Rz(yaw) Ry(pitch) Rx(roll) [rad]; and Eqs. 15-17: d = ||(e_x, e_y)|| [m],
        Δψ = atan2(e_y, e_x) [rad], z_disp = e_z [m].  Returns (e_x, e_y, e_z, d, Δψ, z_disp)."""
        cr = cos(roll)
        sr = sin(roll)
        cp = cos(pitch)
        sp = sin(pitch)
        cy = cos(yaw)
        sy = sin(yaw)
        ex = cy * cp * dx + sy * cp * dy + -sp * dz
        ey = (cy * sp * sr - sy * cr) * dx + (sy * sp * sr + cy * cr) * dy + cp * sr * dz
        ez = (cy * sp * cr + sy * sr) * dx + (sy * sp * cr - cy * sr) * dy + cp * cr * dz
        return ex, ey, ez, sqrt(ex * ex + ey * ey), atan2(ey, ex), ez

    # ------------------------------------------------------------------ 4. goal phase
    def _goal_latch(self, path: ReferencePath, x: float, y: float, z: float) -> bool:
        """With the lookahead clamped to the goal: latch within ``goal_tolerance`` of the last point,
        release beyond twice that.  Distance in 3D for an aerial robot; horizontal for a ground
        robot, and only on the goal's level (|dz| < δ_z)."""
        gx = path._merged_x[-1] - x
        gy = path._merged_y[-1] - y
        gz = path._merged_z[-1] - z
        if self._aerial:
            distance = sqrt(gx * gx + gy * gy + gz * gz)
        else:
            distance = sqrt(gx * gx + gy * gy) if abs(gz) < self._delta_z else math.inf
        if self._at_goal:
            return not distance > 2.0 * self._goal_tolerance
        return distance < self._goal_tolerance

    def _goal_phase(self, path: ReferencePath, yaw: float) -> tuple[str, float, bool]:
        """Stopped at the goal: (model, yaw rate [rad/s], goal reached), turning in place to the goal
        heading at ω = sat(k_ω wrap(ψ_goal - ψ)) where the robot can turn on the spot."""
        model = self._model
        if model is None:
            model = UNICYCLE if self._can_unicycle else OMNI
            self._model = model
        yaw_rate = 0.0
        reached = True
        goal_heading = path._goal_heading
        if goal_heading is not None and (self._can_omni or self._min_turning_radius == 0.0):
            heading_error = wrap_angle(goal_heading - yaw)
            if abs(heading_error) >= self._goal_heading_tolerance:
                reached = False
                yaw_rate = self._k_omega * heading_error
                if yaw_rate > self._omega_max:
                    yaw_rate = self._omega_max
                elif yaw_rate < -self._omega_max:
                    yaw_rate = -self._omega_max
        return model, yaw_rate, reached

    # ------------------------------------------------------------------ 5a. footprint guard
    def _prepare_guard(self, path: ReferencePath) -> None:
        """Per segment, the clearance the guard compares with its thresholds (0 / inf from the path's
        guard intervals, else the plan's clearance rule), and the heading reference of the guarded law
        (:meth:`_heading_reference_pieces`); None / empty when the guard is off."""
        self._guard_clearance = None
        self._heading_pieces = ([], [], [], [])
        self._speed_limits = ([], [])
        n = path.segment_count
        if not self._footprint_guard or n == 0 or (path.guard is None and path.merged_clearance is None):
            return
        S = path.merged_arc_length
        if path.guard is not None:
            self._guard_clearance = [0.0 if any(a < S[j + 1] and S[j] < b for a, b in path.guard) else math.inf
                                     for j in range(n)]
        else:
            self._guard_clearance = self._clearance_ahead(path)
        self._heading_reference_pieces(path)

    def _planned_turns(self, path: ReferencePath) -> tuple[list[tuple[float, float, float]],
                                                             list[tuple[float, float]]]:
        """The planned turns at the merged points: ramps (s_i - b_g, s_i + b_g, Δψ_i) where they are
        spread (a path with guard intervals, outside its ``exact_turns``), jumps (s_i - 1 cm, Δψ_i)
        where the robot turns in place.  Arc lengths [m], turns [rad] (unwrapped)."""
        S = path.merged_arc_length
        h = np.unwrap(np.asarray(path.segment_plan_heading, dtype=np.float64)).tolist()
        blend = self._guard_turn_blend if path.guard is not None else 0.0
        exact = path.exact_turns or ()
        ramps: list[tuple[float, float, float]] = []
        jumps: list[tuple[float, float]] = []
        for i in range(1, path.segment_count):
            turn = h[i] - h[i - 1]
            if turn == 0.0:
                continue
            if blend > 0.0 and not any(a <= S[i] <= b for a, b in exact):
                ramps.append((S[i] - blend, S[i] + blend, turn))
            else:
                jumps.append((S[i] - 0.01, turn))
        return ramps, jumps

    def _heading_reference_pieces(self, path: ReferencePath) -> None:
        """ψ*(s), the guarded law's heading reference: the planned heading of each segment with every
        turn either spread linearly over its ramp or made as a jump (:meth:`_planned_turns`).  Stores
        its pieces (start σ_m [m], ψ*(σ_m) [rad], slope g_m [rad/m], speed bound v_m [m/s]) and the
        speed bounds ahead (start [m], v^2 [m^2/s^2]): v_m = min(u_max, ρ ω_max / |g_m|) on a ramp,
        κ(Δψ_i) u_max at a jump."""
        ramps, jumps = self._planned_turns(path)
        h0 = float(np.unwrap(np.asarray(path.segment_plan_heading, dtype=np.float64))[0])
        starts = sorted({a for a, _, _ in ramps} | {b for _, b, _ in ramps} | {a for a, _ in jumps})
        starts.insert(0, min([0.0] + starts) - 1.0)  # the first piece holds every progress s_p >= 0
        umax = self._u_max_omni
        psi, slope, speed = [], [], []
        for sigma in starts:
            value = h0 + sum(d * min(max((sigma - a) / (b - a), 0.0), 1.0) for a, b, d in ramps)
            value += sum(d for a, d in jumps if a <= sigma)
            g = sum(d / (b - a) for a, b, d in ramps if a <= sigma < b)
            psi.append(value)
            slope.append(g)
            speed.append(min(umax, _TURN_RATE_SHARE * self._omega_max / abs(g)) if g != 0.0 else umax)
        self._heading_pieces = (starts, psi, slope, speed)
        limits = sorted([(sigma, v * v) for sigma, v in zip(starts[1:], speed[1:])]
                        + [(a, (self._turn_factor(d) * umax) ** 2) for a, d in jumps])
        self._speed_limits = ([a for a, _ in limits], [v2 for _, v2 in limits])

    def _clearance_ahead(self, path: ReferencePath) -> list[float]:
        """[m] per segment j: the smallest merged-point clearance from s_j - r to s_{j+1} + L_d + r."""
        S = np.asarray(path.merged_arc_length)
        c = np.asarray(path.merged_clearance)
        r = self._circumscribed_radius
        lo = np.searchsorted(S, S[:-1] - r, side="left")
        hi = np.searchsorted(S, S[1:] + self._lookahead_distance + r, side="right")
        return [float(c[a:b].min()) for a, b in zip(lo.tolist(), hi.tolist())]

    def _turn_factor(self, heading_error: float) -> float:
        """κ = max(0, 1 - |wrap(e_ψ)| / δ_g): the share of the guarded speed allowed at a heading error [rad]."""
        k = 1.0 - abs(wrap_angle(heading_error)) / self._guard_heading_tolerance
        return k if k > 0.0 else 0.0

    def _guard_active(self) -> bool:
        """Whether the segment holding the projection is guarded (with the clearance rule's hysteresis)."""
        assert self._guard_clearance is not None
        clearance = self._guard_clearance[self._segment]
        self._guarded = clearance < (self._guard_leave if self._guarded else self._guard_enter)
        return self._guarded

    def _guarded_law(self, path: ReferencePath, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """The guarded law: v_W = sat(κ(e_ψ) u_j t_j + k_v (q - p), u_max^omni) along the planned
        polyline (segment j holds the projection q, the next one once q is within 1 cm of its end),
        ω = sat(κ(e_ψ) u_j g(s_p) + k_ω e_ψ) with e_ψ = wrap(ψ*(s_p) - ψ) and ψ*, g the heading
        reference and its slope (:meth:`_heading_reference_pieces`); body (vx, vy) [m/s], ω [rad/s]."""
        j = self._segment
        s_p = self._progress
        tau = s_p - path._merged_arc_length[j]
        if tau > path._segment_length[j] - 0.01 and j + 1 < path._segment_count:
            j += 1
            tau = 0.0
        qx = path._merged_x[j] + tau * path._direction_x[j]
        qy = path._merged_y[j] + tau * path._direction_y[j]
        horizontal = path._segment_horizontal_length[j]
        tx = ty = 0.0
        if horizontal > 1e-9:
            tx = path._direction_x[j] * path._segment_length[j] / horizontal
            ty = path._direction_y[j] * path._segment_length[j] / horizontal
        starts, psi, slope, bound = self._heading_pieces
        m = bisect_right(starts, s_p) - 1
        heading_error = wrap_angle(psi[m] + slope[m] * (s_p - starts[m]) - yaw)
        speed = self._turn_factor(heading_error) * self._guarded_speed(path, s_p, bound[m])
        vwx = speed * tx + self._k_v * (qx - x)
        vwy = speed * ty + self._k_v * (qy - y)
        norm = math.hypot(vwx, vwy)
        if norm > self._u_max_omni:
            vwx *= self._u_max_omni / norm
            vwy *= self._u_max_omni / norm
        yaw_rate = max(-self._omega_max, min(self._omega_max, speed * slope[m] + self._k_omega * heading_error))
        c, s = math.cos(yaw), math.sin(yaw)
        return c * vwx + s * vwy, -s * vwx + c * vwy, yaw_rate

    def _guarded_speed(self, path: ReferencePath, s_p: float, bound: float) -> float:
        """u_j [m/s] at progress ``s_p`` [m]: the bound of the heading reference's piece there
        (``bound``), braking at a_g for the path's end and for every speed bound ahead within braking
        distance (the ramps' yaw-rate bounds, the turns in place); at least 0.05 m/s."""
        a2 = 2.0 * self._guard_deceleration
        umax = self._u_max_omni
        speed = min(bound, math.sqrt(a2 * max(path._length - s_p, 0.0)))
        at, v2 = self._speed_limits
        reach = s_p + umax * umax / a2
        i = bisect_right(at, s_p)
        while i < len(at) and at[i] <= reach:
            allowed = math.sqrt(v2[i] + a2 * (at[i] - s_p))
            if allowed < speed:
                speed = allowed
            i += 1
        return speed if speed > 0.05 else 0.05

    # ------------------------------------------------------------------ 5. model choice, Eq. 18
    def _choose_model(self, path: ReferencePath, delta_psi: float, z_disp: float, t: float) -> str:
        """Eq. 18: the unicycle model when |Δψ| < δ_ψ [rad] and |z_disp| < δ_z [m], else the
        omnidirectional one, restricted to the models this controller may command.

        Leaving omni needs (1 - hysteresis) times both thresholds; a switch
        within ``min_dwell_time`` [s] of the last one (by ``t`` [s]) is
        deferred.  ``path`` and the progress (``self._progress`` [m],
        ``self._segment``) are where the robot is, for rules that look at the
        path ahead.  Stores and returns the model.
        """
        model = self._model
        if self._can_unicycle and self._can_omni:
            if model == OMNI and self._hysteresis > 0.0:
                k = 1.0 - self._hysteresis
                unicycle = abs(delta_psi) < self._delta_psi * k and abs(z_disp) < self._delta_z * k
            else:
                unicycle = abs(delta_psi) < self._delta_psi and abs(z_disp) < self._delta_z
            wanted = UNICYCLE if unicycle else OMNI
            if wanted != model:
                if model is not None and t - self._model_since < self._min_dwell_time:
                    wanted = model
                else:
                    self._model_since = t
            model = wanted
        elif self._can_unicycle:
            model = UNICYCLE
        else:
            model = OMNI
        self._model = model
        return model

    # ------------------------------------------------------------------ 6. control laws
    def _omnidirectional_law(self, path: ReferencePath, segment: int, ex: float, ey: float, ez: float,
                             yaw: float) -> tuple[float, float, float, float]:
        """Eqs. 19-20: body velocity u = S e_R [m/s], S = min(u_max^omni / D, 1), D = ||e_R||, zero when
        D < ε; and the yaw policy's rate [rad/s]: "tangent" turns to the heading of ``segment`` (the
        lookahead's) at k_ω, saturated; "hold" (or a vertical segment) gives 0.
        Returns (vx, vy, vz, yaw rate)."""
        norm = sqrt(ex * ex + ey * ey + ez * ez)
        if norm < self._epsilon:
            vx = vy = vz = 0.0
        else:
            scale = self._u_max_omni / norm
            if scale > 1.0:
                scale = 1.0
            vx = scale * ex
            vy = scale * ey
            vz = scale * ez
        yaw_rate = 0.0
        if not self._hold_yaw:
            tangent = path._segment_heading[segment] if path._segment_count else None
            if tangent is not None:
                yaw_rate = self._k_omega * wrap_angle(tangent - yaw)
                if yaw_rate > self._omega_max:
                    yaw_rate = self._omega_max
                elif yaw_rate < -self._omega_max:
                    yaw_rate = -self._omega_max
        return vx, vy, vz, yaw_rate

    def _unicycle_law(self, d: float, delta_psi: float) -> tuple[float, float]:
        """Eqs. 21-22: u = sat(k_v d cos Δψ, ±u_max^uni) [m/s], ω = sat(k_ω Δψ, ±ω_max) [rad/s], and
        |ω| <= |u| / r_min for a robot with a minimum turning radius.  Returns (u, ω)."""
        v = self._k_v * d * cos(delta_psi)
        bound = self._u_max_uni
        if v > bound:
            v = bound
        elif v < -bound:
            v = -bound
        yaw_rate = self._k_omega * delta_psi
        limit = self._omega_max
        if self._min_turning_radius > 0.0:
            limit = min(limit, abs(v) / self._min_turning_radius)
        if yaw_rate > limit:
            yaw_rate = limit
        elif yaw_rate < -limit:
            yaw_rate = -limit
        return v, yaw_rate

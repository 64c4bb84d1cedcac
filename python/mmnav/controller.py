"""Multi-model pure pursuit controller (paper Sec. 2.3, Eqs. 14-22).

The controller follows a path (K, 3) in the world frame (REP-103 ENU: x
forward, y left, z up).  At each call it

1. projects the robot onto the path, searching forward from the previous
   projection only (monotone progress, bounded window);
2. takes the lookahead point at arc length L_d past the projection,
   interpolated between path points;
3. expresses the error in the robot frame, e_R = R_RW^T (p_l - p_r), with the
   full ZYX (roll, pitch, yaw) rotation (Eq. 14), and derives d, Δψ and
   z_disp (Eqs. 15-17);
4. selects the unicycle model when |Δψ| < δ_ψ and |z_disp| < δ_z, the
   omnidirectional model otherwise (Eq. 18), restricted to the models the
   robot profile has;
5. applies the omnidirectional law u = S e_R (Eqs. 19-20) or the unicycle
   law u = k_v d cos Δψ, ω = k_ω Δψ (Eqs. 21-22), saturated;
6. stops at the goal and turns to the goal heading.

Design notes and the reasons for each default are in ``docs/controller.md``.
The class keeps per-path progress, so one instance follows one robot; it is
not thread-safe.  All arithmetic in the hot path is on Python floats (the
3x3 rotation is written out), which is several times faster than numpy on
3-vectors.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Any, Literal, Optional, Union

import numpy as np

from ._config import ConfigMixin, coerce_config
from .robot import OMNI, UNICYCLE, RobotProfile

MULTI = "multi"
#: Controller model names: Eq. 18 switching, or one model forced (the single-model baselines).
ControllerModel = Literal["multi", "unicycle", "omni"]
#: Omni-mode yaw policies.
YawPolicy = Literal["tangent", "hold"]
MODEL_CHOICES = (MULTI, UNICYCLE, OMNI)
YAW_POLICIES = ("tangent", "hold")

_TWO_PI = 2.0 * math.pi
# slots make the per-step objects cheaper; dataclass(slots=...) needs Python 3.10
_SLOTS: dict[str, bool] = {"slots": True} if sys.version_info >= (3, 10) else {}


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] into (-π, π]."""
    w = math.remainder(a, _TWO_PI)
    return math.pi if w == -math.pi else w


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"controller.{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"controller.{name} must be finite, got {v}")
    return v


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
    """

    lookahead_distance: float = 0.6  # [m] L_d, arc length from the projection to the lookahead point
    delta_psi: float = 0.5  # [rad] δ_ψ, Eq. 18 heading-error threshold for the unicycle model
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

    def __post_init__(self) -> None:
        self.validate()

    @classmethod
    def paper(cls, **overrides: Any) -> ControllerConfig:
        """The paper-faithful preset (Sec. 2.3): Eq. 18 exactly at every step
        (``hysteresis = 0``, no dwell time), a fixed lookahead L_d
        (``lookahead_min = None``), and the omnidirectional model of Eqs.
        11-13, which commands no yaw (``yaw_policy = "hold"``).  Gains,
        thresholds and bounds keep their defaults; ``overrides`` set fields
        by name (e.g. ``model="omni"`` for a single-model baseline)."""
        preset: dict[str, Any] = dict(hysteresis=0.0, min_dwell_time=0.0, lookahead_min=None, yaw_policy="hold")
        return cls.from_dict({**preset, **overrides}, source="ControllerConfig.paper")

    def validate(self, robot: Optional[RobotProfile] = None) -> None:
        """Check every field; with ``robot``, also that a forced model is one it has."""

        def positive(name: str, unit: str) -> None:
            v = _number(name, getattr(self, name))
            if not v > 0.0:
                raise ValueError(f"controller.{name} must be > 0 [{unit}], got {v}")

        positive("lookahead_distance", "m")
        d_psi = _number("delta_psi", self.delta_psi)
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
        positive("epsilon", "m")
        positive("goal_tolerance", "m")
        positive("goal_heading_tolerance", "rad")
        h = _number("hysteresis", self.hysteresis)
        if not 0.0 <= h < 1.0:
            raise ValueError(f"controller.hysteresis must be in [0, 1) [-], got {h}")
        dwell = _number("min_dwell_time", self.min_dwell_time)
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


#: The fields of a :class:`Command` as the control law returns them (lookahead and error as 3-tuples).
_CommandFields = tuple[str, float, float, float, float, tuple[float, float, float], tuple[float, float, float],
                       float, float, float, float, bool, bool]


@dataclass(**_SLOTS)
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
    """

    model: str
    vx: float
    vy: float
    vz: float
    yaw_rate: float
    lookahead: np.ndarray
    error: np.ndarray
    d: float
    delta_psi: float
    z_disp: float
    progress: float
    goal_phase: bool
    goal_reached: bool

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

    ``points`` float64 (K, 3) [m] world frame, K >= 2, finite.  ``headings``
    optional float64 (K,) [rad].  ``goal_heading`` [rad] or None: explicit,
    else the last entry of ``headings`` when given (a plan that ends with an
    in-place turn carries the goal heading there), else no final turn.
    Consecutive duplicate points are merged for the geometry.
    """

    __slots__ = ("points", "headings", "goal_heading", "arc_length", "length",
                 "_px", "_py", "_pz", "_s", "_len", "_ux", "_uy", "_uz", "_tan", "_nseg", "_flat_z",
                 "_hlen", "clearance", "_clr")
    # merged geometry as plain floats for the per-step loops: point coordinates, arc length at each
    # point, per-segment length, unit direction and horizontal length
    _px: list[float]
    _py: list[float]
    _pz: list[float]
    _s: list[float]
    _len: list[float]
    _ux: list[float]
    _uy: list[float]
    _uz: list[float]
    _hlen: list[float]
    _tan: list[Optional[float]]
    _clr: Optional[list[float]]

    def __init__(self, points: Any, headings: Any = None, goal_heading: Optional[float] = None,
                 clearance: Any = None) -> None:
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
        c = None
        if clearance is not None:
            c = np.array(clearance, dtype=np.float64, copy=True).reshape(-1)
            if c.shape[0] != p.shape[0]:
                raise ValueError(f"path clearance must have shape ({p.shape[0]},), got {c.shape}")
            if (c < 0).any():
                raise ValueError(f"path clearance must be >= 0 [m] (NaN = unknown), got {float(c[c < 0][0])}")
        if goal_heading is None and h is not None:
            goal_heading = float(h[-1])
        if goal_heading is not None:
            goal_heading = _number_field("path.goal_heading", goal_heading)
            goal_heading = wrap_angle(goal_heading)
        p.setflags(write=False)
        self.points = p
        self.headings = h
        self.goal_heading = goal_heading
        self.clearance = c  # (K,) [m] obstacle clearance at each point, or None; NaN = unknown

        # geometry without zero-length segments
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        keep = np.concatenate(([True], step > 1e-9))
        q = p[keep]
        seg = np.diff(q, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        s = np.concatenate(([0.0], np.cumsum(seg_len)))
        self.arc_length = s  # [m] (K',) cumulative arc length of the merged points
        self.length = float(s[-1])  # [m] total arc length
        self._px, self._py, self._pz = (q[:, 0].tolist(), q[:, 1].tolist(), q[:, 2].tolist())
        self._s = s.tolist()
        self._len = seg_len.tolist()
        self._nseg = len(seg_len)
        if self._nseg:
            u = seg / seg_len[:, None]
            hl = np.hypot(seg[:, 0], seg[:, 1])
        else:
            u = np.zeros((0, 3))
            hl = np.zeros(0)
        self._ux, self._uy, self._uz = u[:, 0].tolist(), u[:, 1].tolist(), u[:, 2].tolist()
        self._hlen = hl.tolist()  # [m] horizontal length of each segment
        # [rad] direction of travel of each segment; None for vertical segments
        self._tan = [math.atan2(sy, sx) if hh > 1e-9 else None
                     for sx, sy, hh in zip(seg[:, 0].tolist(), seg[:, 1].tolist(), hl.tolist())]
        self._flat_z = bool(np.ptp(q[:, 2]) == 0.0)
        # [m] clearance of each merged point (the smallest of the points merged into it; NaN -> inf)
        self._clr = (np.minimum.reduceat(np.nan_to_num(c, nan=np.inf), np.flatnonzero(keep)).tolist()
                     if c is not None else None)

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
                       goal_heading if goal_heading is not None else path.goal_heading, path.clearance)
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
        """World point at arc length ``s`` [m] (clamped to the path) and its segment index."""
        if self._nseg == 0:
            return self._px[0], self._py[0], self._pz[0], 0
        if s <= 0.0:
            return self._px[0], self._py[0], self._pz[0], 0
        j = min(int(np.searchsorted(self.arc_length, s, side="right")) - 1, self._nseg - 1)
        tau = min(s - self._s[j], self._len[j])
        return (self._px[j] + tau * self._ux[j], self._py[j] + tau * self._uy[j],
                self._pz[j] + tau * self._uz[j], j)


def _number_field(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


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
        vals.append(_number_field(f"state.{name}", v) if not isinstance(v, float) else v)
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

    Call :meth:`step` once per control cycle.  Progress along the path is
    kept between calls and never goes back.  Passing the same object again
    costs nothing; an equal copy (same points, headings, goal heading; found
    by comparing them) keeps the progress; a different path starts over on
    it (projection searched over the whole new path).  :meth:`reset` forgets
    the progress.  The path is read when first seen: modifying the same
    array in place afterwards is not noticed (pass a new one).
    """

    def __init__(self, robot: RobotProfile, config: Optional[ControllerConfig] = None) -> None:
        if not hasattr(robot, "models"):
            raise ValueError(f"robot must be an mmnav.RobotProfile, got {type(robot).__name__}")
        self.robot = robot
        self.config = coerce_config(config, ControllerConfig)
        self.config.validate(robot)
        c = self.config
        self._ld = float(c.lookahead_distance)
        self._dpsi = float(c.delta_psi)
        self._dz = float(c.delta_z)
        self._kv = float(c.k_v)
        self._kw = float(c.k_omega)
        self._umax_uni = float(c.u_max_uni if c.u_max_uni is not None else robot.max_speed)
        self._umax_omni = float(c.u_max_omni if c.u_max_omni is not None else robot.max_speed)
        self._wmax = float(c.omega_max if c.omega_max is not None else robot.max_yaw_rate)
        self._eps = float(c.epsilon)
        self._gtol = float(c.goal_tolerance)
        self._ghtol = float(c.goal_heading_tolerance)
        self._hyst = float(c.hysteresis)
        self._dwell = float(c.min_dwell_time)
        self._hold = c.yaw_policy == "hold"
        self._window = float(c.search_window if c.search_window is not None else c.lookahead_distance)
        self._rmin = float(robot.min_turning_radius) if robot.unicycle else 0.0
        self._aerial = bool(robot.aerial)
        # (capped at L_d: a short L_d is never lengthened)
        self._lmin = min(float(c.lookahead_min), self._ld) if c.lookahead_min is not None else None
        self._lramp = float(c.lookahead_clearance)
        self._r_out = float(robot.circumscribed_radius)
        if c.model == MULTI:
            models = robot.models
        else:
            models = (c.model,)
        self.models: tuple[str, ...] = tuple(models)  # models this controller may command
        self._can_uni = UNICYCLE in models
        self._can_omni = OMNI in models
        self._path_key: Any = None
        self._ref: Optional[ReferencePath] = None
        self.reset()

    # ------------------------------------------------------------------ public
    def reset(self) -> None:
        """Forget progress, the current model and the goal latch (keeps the path)."""
        self._seg = 0
        self._s = 0.0
        self._started = False
        self._model: Optional[str] = None
        self._since = -math.inf
        self._last_t = -math.inf
        self._at_goal = False

    @property
    def path(self) -> Optional[ReferencePath]:
        """The prepared path being followed (None before the first step)."""
        return self._ref

    @property
    def progress(self) -> float:
        """[m] arc length of the latest projection on the path."""
        return self._s

    def set_path(self, path: PathLike, headings: Any = None, goal_heading: Optional[float] = None) -> ReferencePath:
        """Prepare ``path`` (see :meth:`ReferencePath.from_any`) and start over on it."""
        ref = ReferencePath.from_any(path, headings, goal_heading)
        self._path_key = path
        self._ref = ref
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
        r = self._compute(x, y, z, roll, pitch, yaw, t)
        return Command(r[0], r[1], r[2], r[3], r[4], np.array(r[5]), np.array(r[6]), r[7], r[8], r[9],
                       r[10], r[11], r[12])

    # ------------------------------------------------------------------ internals
    def _same_path(self, path: PathLike) -> bool:
        """True when ``path`` holds the same points, headings, goal heading and clearance as the current path."""
        ref = self._ref
        if ref is None:
            return False
        cl = None
        if isinstance(path, ReferencePath):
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

    def _check_state(self, x: float, y: float, z: float, roll: float, pitch: float, yaw: float, t: float) -> None:
        for name, v in (("position[0]", x), ("position[1]", y), ("position[2]", z), ("roll", roll),
                        ("pitch", pitch), ("yaw", yaw), ("t", t)):
            if not math.isfinite(v):
                raise ValueError(f"state.{name} must be finite, got {v}")

    def _project_global(self, x: float, y: float, z: float) -> None:
        """First projection on a new path: nearest point over the whole path (earliest on ties)."""
        ref = self._ref
        assert ref is not None
        if ref._nseg == 0:
            self._seg, self._s = 0, 0.0
            return
        px = np.asarray(ref._px)
        py = np.asarray(ref._py)
        pz = np.asarray(ref._pz)
        a = np.stack([px[:-1], py[:-1], pz[:-1]], axis=1)
        u = np.stack([ref._ux, ref._uy, ref._uz], axis=1)
        ln = np.asarray(ref._len)
        rel = np.array([x, y, z]) - a
        tau = np.clip((rel * u).sum(axis=1), 0.0, ln)
        dist2 = ((rel - tau[:, None] * u) ** 2).sum(axis=1)
        j = int(np.argmin(dist2))
        self._seg = j
        self._s = ref._s[j] + float(tau[j])

    def _project(self, x: float, y: float, z: float) -> None:
        """Monotone projection: nearest point on segments within the forward window."""
        ref = self._ref
        n = ref._nseg  # type: ignore[union-attr]
        if n == 0:
            return
        px, py, pz, S, L = ref._px, ref._py, ref._pz, ref._s, ref._len  # type: ignore[union-attr]
        ux, uy, uz = ref._ux, ref._uy, ref._uz  # type: ignore[union-attr]
        j = self._seg
        s0 = self._s
        s_lim = s0 + self._window
        best = math.inf
        bj = j
        bs = s0
        while j < n:
            sj = S[j]
            if sj > s_lim:
                break
            ax = px[j]
            ay = py[j]
            az = pz[j]
            dx = x - ax
            dy = y - ay
            dz = z - az
            ex = ux[j]
            ey = uy[j]
            ez = uz[j]
            tau = dx * ex + dy * ey + dz * ez
            lo = s0 - sj
            if lo < 0.0:
                lo = 0.0
            if tau < lo:
                tau = lo
            hi = s_lim - sj
            lj = L[j]
            if hi > lj:
                hi = lj
            if tau > hi:
                tau = hi
            rx = dx - tau * ex
            ry = dy - tau * ey
            rz = dz - tau * ez
            dd = rx * rx + ry * ry + rz * rz
            if dd < best:
                best = dd
                bj = j
                bs = sj + tau
            j += 1
        self._seg = bj
        if bs > s0:
            self._s = bs

    def _walk_lookahead(self, j: int, tau: float, x: float, y: float, z: float,
                        r2: float) -> tuple[int, float, float, float, float, bool]:
        """From (segment j, offset tau [m]) walk on to the first path point >= sqrt(r2) = L / 2 from the robot.

        Returns (segment, offset, x, y, z, at_end); at_end when there is none (then the goal).
        Distances are horizontal for a ground robot, 3D for an aerial one.
        """
        ref = self._ref
        assert ref is not None
        n = ref._nseg
        px, py, pz, L = ref._px, ref._py, ref._pz, ref._len
        ux, uy, uz = ref._ux, ref._uy, ref._uz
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
                t_out = (-b + math.sqrt(max(b * b - a * c, 0.0))) / a
                if t_out <= L[j]:
                    return j, t_out, px[j] + t_out * ex, py[j] + t_out * ey, pz[j] + t_out * uz[j], False
            j += 1
            tau = 0.0
        return n - 1, L[n - 1], px[-1], py[-1], pz[-1], True

    def _compute(self, x: float, y: float, z: float, roll: float, pitch: float, yaw: float,
                 t: float) -> _CommandFields:
        """The control law on floats; returns the fields of :class:`Command` as a tuple."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(roll)
                and math.isfinite(pitch) and math.isfinite(yaw) and math.isfinite(t)):
            self._check_state(x, y, z, roll, pitch, yaw, t)
        ref = self._ref
        if ref is None:
            raise ValueError("path: no path set; pass one to step() or set_path()")
        if self._dwell > 0.0:
            if t < self._last_t:
                raise ValueError(f"state.t must not go backwards when min_dwell_time > 0, got {t} after {self._last_t}")
            self._last_t = t

        # 1. projection (monotone) ------------------------------------------------
        if not self._started:
            self._project_global(x, y, z)
            self._started = True
        else:
            self._project(x, y, z)
        s_p = self._s
        n = ref._nseg
        total = ref.length

        # 2. lookahead point at arc length L past the projection ------------------
        ld = self._ld
        if self._lmin is not None and ref._clr is not None and n:
            # L shrinks towards lookahead_min where the path's clearance over [s_p, s_p + L_d] is small
            clr = ref._clr
            S = ref._s
            c = clr[self._seg]
            j = self._seg + 1
            while j <= n:
                if clr[j] < c:
                    c = clr[j]
                if S[j] > s_p + ld:
                    break
                j += 1
            f = (c - self._r_out) / self._lramp
            if f < 1.0:
                ld = self._lmin + (ld - self._lmin) * (f if f > 0.0 else 0.0)
        min_look2 = 0.25 * ld * ld  # [m^2] closest the lookahead point may be to the robot
        s_l = s_p + ld
        if n == 0 or s_l >= total:
            at_end = True
            jl = n - 1 if n else 0
            lx = ref._px[-1]
            ly = ref._py[-1]
            lz = ref._pz[-1]
        else:
            at_end = False
            S = ref._s
            jl = self._seg
            while S[jl + 1] < s_l:
                jl += 1
            tau = s_l - S[jl]
            lx = ref._px[jl] + tau * ref._ux[jl]
            ly = ref._py[jl] + tau * ref._uy[jl]
            lz = ref._pz[jl] + tau * ref._uz[jl]
            # Where the path folds back within L_d (an acute corner, a reversal) the point at arc
            # length L_d can sit on the robot, leaving nothing to steer by.  Then the lookahead
            # walks on along the path to the first point at least L_d / 2 away (horizontally for
            # a ground robot, in 3D for an aerial one), or to the goal, and the progress is
            # raised to L_d before it.  Progress stays monotone, so this cannot oscillate.
            ddx = lx - x
            ddy = ly - y
            ddz = lz - z if self._aerial else 0.0
            if ddx * ddx + ddy * ddy + ddz * ddz < min_look2:
                jl, tl, lx, ly, lz, at_end = self._walk_lookahead(jl, tau, x, y, z, min_look2)
                s_floor = (S[jl] + tl if not at_end else total) - ld
                if s_floor > s_p:
                    j = self._seg
                    while j + 1 < n and S[j + 1] <= s_floor:
                        j += 1
                    self._seg = j
                    self._s = s_p = s_floor

        # 3. error in the robot frame, e_R = R_RW^T (p_l - p_r), R = Rz(yaw) Ry(pitch) Rx(roll)
        cr = math.cos(roll)
        sr = math.sin(roll)
        cp = math.cos(pitch)
        sp = math.sin(pitch)
        cy = math.cos(yaw)
        sy = math.sin(yaw)
        r00 = cy * cp
        r10 = sy * cp
        r20 = -sp
        r01 = cy * sp * sr - sy * cr
        r11 = sy * sp * sr + cy * cr
        r21 = cp * sr
        r02 = cy * sp * cr + sy * sr
        r12 = sy * sp * cr - cy * sr
        r22 = cp * cr
        dx = lx - x
        dy = ly - y
        dz = lz - z
        ex = r00 * dx + r10 * dy + r20 * dz
        ey = r01 * dx + r11 * dy + r21 * dz
        ez = r02 * dx + r12 * dy + r22 * dz
        d = math.sqrt(ex * ex + ey * ey)  # Eq. 15
        dpsi = math.atan2(ey, ex)  # Eq. 16
        zdisp = ez  # Eq. 17
        wmax = self._wmax

        # 4. goal: stop within tolerance of the last point, then turn to the goal heading.
        # An aerial robot measures the distance in 3D; a ground robot, whose z the terrain sets,
        # horizontally, and only on the goal's level (|dz| < δ_z).
        if at_end:
            gx = ref._px[-1] - x
            gy = ref._py[-1] - y
            gz = ref._pz[-1] - z
            if self._aerial:
                gdist = math.sqrt(gx * gx + gy * gy + gz * gz)
            else:
                gdist = math.sqrt(gx * gx + gy * gy) if abs(gz) < self._dz else math.inf
            if self._at_goal:
                if gdist > 2.0 * self._gtol:
                    self._at_goal = False
            elif gdist < self._gtol:
                self._at_goal = True
        else:
            self._at_goal = False
        model = self._model
        if self._at_goal:
            if model is None:
                model = UNICYCLE if self._can_uni else OMNI
                self._model = model
            w = 0.0
            done = True
            gh = ref.goal_heading
            if gh is not None and (self._can_omni or self._rmin == 0.0):
                herr = wrap_angle(gh - yaw)
                if abs(herr) >= self._ghtol:
                    done = False
                    w = self._kw * herr
                    if w > wmax:
                        w = wmax
                    elif w < -wmax:
                        w = -wmax
            return (model, 0.0, 0.0, 0.0, w, (lx, ly, lz), (ex, ey, ez), d, dpsi, zdisp, s_p, True, done)

        # 5. model selection, Eq. 18, restricted to the available models ---------
        if self._can_uni and self._can_omni:
            if model == OMNI and self._hyst > 0.0:
                k = 1.0 - self._hyst
                uni = abs(dpsi) < self._dpsi * k and abs(zdisp) < self._dz * k
            else:
                uni = abs(dpsi) < self._dpsi and abs(zdisp) < self._dz
            want = UNICYCLE if uni else OMNI
            if want != model:
                if model is not None and t - self._since < self._dwell:
                    want = model
                else:
                    self._since = t
            model = want
        elif self._can_uni:
            model = UNICYCLE
        else:
            model = OMNI
        self._model = model

        # 6. control laws ---------------------------------------------------------
        if model == UNICYCLE:  # Eqs. 21-22
            u = self._kv * d * math.cos(dpsi)
            um = self._umax_uni
            if u > um:
                u = um
            elif u < -um:
                u = -um
            w = self._kw * dpsi
            lim = wmax
            if self._rmin > 0.0:
                lim = min(wmax, abs(u) / self._rmin)
            if w > lim:
                w = lim
            elif w < -lim:
                w = -lim
            return (model, u, 0.0, 0.0, w, (lx, ly, lz), (ex, ey, ez), d, dpsi, zdisp, s_p, False, False)

        # omnidirectional, Eqs. 19-20
        D = math.sqrt(ex * ex + ey * ey + ez * ez)
        if D < self._eps:
            vx = vy = vz = 0.0
        else:
            S_ = self._umax_omni / D
            if S_ > 1.0:
                S_ = 1.0
            vx = S_ * ex
            vy = S_ * ey
            vz = S_ * ez
        w = 0.0
        if not self._hold:
            tan = ref._tan[jl] if n else None
            if tan is not None:
                w = self._kw * wrap_angle(tan - yaw)
                if w > wmax:
                    w = wmax
                elif w < -wmax:
                    w = -wmax
        return (model, vx, vy, vz, w, (lx, ly, lz), (ex, ey, ez), d, dpsi, zdisp, s_p, False, False)

"""The closed loop: LiDAR -> map -> graph -> plan -> pure pursuit -> MuJoCo.

:func:`run` is mmnav's main job end to end, on a simulated robot:

1. survey the scene with the simulated LiDAR (the only view of the scene);
2. ``mmnav.build_map`` on that cloud;
3. ``mmnav.build_graph``;
4. ``mmnav.plan_refined`` (heading-aware A* or a baseline; a heading search that
   finds no path is retried on a graph of 16, then 32 heading slots);
5. ``mmnav.MultiModelPurePursuit`` at 50 Hz on the simulated state, and the
   kinematic reference ``mmnav.rollout`` of the same controller on the same
   plan;
6. MuJoCo physics of the robot model (:mod:`mmnav.sim.robots`);
7. logging of the reference and of the ground truth, and the metrics.

Frames: world ENU, metres, radians.  The state given to the controller, and
the logged ground truth, is the robot's *reference point*: the body centre
for a drone, the point ``robot.reference_offset()`` below the trunk centre (ROS
``base_footprint``) for the quadrupeds, so that it is compared with the path,
which lies on the ground surface.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from .. import (ControllerConfig, GraphConfig, MultiModelPurePursuit, ReferencePath, RobotState, build_graph,
               build_map, rollout, switching)
from ..planning import plan_refined
from ..robot import as_robot
from . import lidar as lidar_mod
from . import robots as robots_mod
from . import scenes as scenes_mod
from .scenes import MjData, MjModel

PLANNERS = ("heading_astar", "astar")
CONTROLLERS = ("multi", "unicycle", "omni")
#: ``run(sensing=...)``: "survey" plans once on the static survey; "online" maps and replans while driving.
SENSING = ("survey", "online")


@dataclass
class SimConfig:
    """Closed-loop settings.  ``None`` configs mean the stage's defaults."""

    control_rate: float = 50.0  # [Hz] pure pursuit rate (the physics runs at 500 Hz)
    settle_time: float = 0.5  # [s] the robot stands/hovers before the run starts
    time_limit: float | None = None  # [s] default: 2 x reference duration + 20 s
    lidar: lidar_mod.LidarConfig | None = None
    map_config: Any = None  # mmnav.TraversabilityConfig
    graph_config: Any = None  # mmnav.GraphConfig; None: sim_graph_config (the defaults, 2 cm obstacle margin)
    planner_config: Any = None  # mmnav.PlannerConfig
    controller_config: Any = None  # mmnav.ControllerConfig (its ``model`` is overridden by ``controller=``)
    # [m] L_d used when controller_config is None; None = the controller's default (0.6 m).  A 0.4 m
    # variant was tried and measured (benchmarks/results/sim_experiments_lookahead_0.4.md): no better.
    lookahead_distance: float | None = None
    clearance_margin: float = 0.6  # [m] obstacles farther than this (centre distance - radius) skip the exact check
    fall_angle: float = 1.0  # [rad] |roll| or |pitch| beyond this ends the run as "fell"
    settle_at_goal: float = 1.5  # [s] inside the goal tolerance this long ends the run (if the controller has not)
    goal_heading_tolerance: float = 0.2  # [rad] heading tolerance of that check (ground robots with a goal heading)
    # online sensing (run(..., sensing="online"); docs/simulation.md, "Online sensing")
    scan_rate: float = 10.0  # [Hz] onboard LiDAR revolutions, each inserted into the online map
    replan_check_period: float = 0.5  # [s] graph update and trigger query period (a multiple of 1/scan_rate)
    replan_latency: float = 0.1  # [s] simulated time from a triggered replan to its plan taking over
    onboard_lidar: lidar_mod.LidarConfig | None = None  # None: lidar.onboard_config(mount height of the robot)
    online_map_config: Any = None  # mmnav.OnlineMapConfig; None = defaults with map_config as its map stages
    replan_horizon: float = 3.0  # [m] arc length ahead checked by the "blocked" trigger
    stray_tolerance: float = 0.5  # [m] horizontal distance to the path that triggers "strayed"

    def validate(self) -> None:
        if not self.control_rate > 0:
            raise ValueError(f"sim.control_rate must be > 0 [Hz], got {self.control_rate}")
        if not self.settle_time >= 0:
            raise ValueError(f"sim.settle_time must be >= 0 [s], got {self.settle_time}")
        if self.time_limit is not None and not self.time_limit > 0:
            raise ValueError(f"sim.time_limit must be > 0 [s] or None, got {self.time_limit}")
        if not self.scan_rate > 0:
            raise ValueError(f"sim.scan_rate must be > 0 [Hz], got {self.scan_rate}")
        if not self.replan_check_period >= 1.0 / self.scan_rate - 1e-9:
            raise ValueError(f"sim.replan_check_period must be >= 1/scan_rate = {1.0 / self.scan_rate} [s], "
                             f"got {self.replan_check_period}")
        if not self.replan_latency >= 0:
            raise ValueError(f"sim.replan_latency must be >= 0 [s], got {self.replan_latency}")
        for name in ("replan_horizon", "stray_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"sim.{name} must be > 0 [m], got {getattr(self, name)}")


@dataclass
class SimLog:
    """Time series at the control rate.  Ground truth (``position`` of the
    reference point, ``rpy``, body velocity) and the controller's outputs."""

    t: np.ndarray  # (T,) [s]
    position: np.ndarray  # (T,3) [m] world, reference point
    rpy: np.ndarray  # (T,3) [rad]
    velocity_body: np.ndarray  # (T,3) [m/s]
    omega_body: np.ndarray  # (T,3) [rad/s]
    command: np.ndarray  # (T,4) body vx, vy, vz [m/s], yaw rate [rad/s]
    model: np.ndarray  # (T,) str, active kinematic model
    lookahead: np.ndarray  # (T,3) [m]
    clearance: np.ndarray  # (T,) [m] robot geoms to nearest obstacle geom (inf if none near)
    contact: np.ndarray  # (T,) bool, a robot geom touches an obstacle geom
    power: np.ndarray  # (T,) [W] sum |F v| over actuators, averaged over the tick
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (T,) command clipped to limits


@dataclass
class SimResult:
    """Outcome and metrics of one closed-loop run.

    ``status``: "success", "no_plan:<planner status>", "contact", "timeout",
    "fell".  ``success``: the reference point ends within the scene's goal
    tolerance of the goal and no robot geom ever touched an obstacle.
    RMSEs compare the ground truth with the reference trajectory at equal
    time stamps (the shorter series is held at its last sample).
    """

    scene: str
    robot: str
    planner: str
    controller: str
    seed: int
    status: str
    success: bool
    time_to_goal: float  # [s] nan if the goal was not reached
    path_length: float  # [m] planned path
    travelled_length: float  # [m] ground truth
    goal_error: float  # [m] final distance of the reference point to the goal
    position_rmse: np.ndarray  # (3,) [m] x, y, z
    orientation_rmse: np.ndarray  # (3,) [rad] roll, pitch, yaw
    mode_switches: int
    energy: float  # [J] energy proxy: integral of sum |F v| over the actuators
    min_clearance: float  # [m]
    contact_time: float  # [s] time with robot/obstacle contact
    stage_times: dict[str, float]  # [s] wall-clock per stage
    sim_time: float  # [s] simulated time of the closed loop
    real_time_factor: float  # sim_time / wall-clock of the closed loop
    log: SimLog | None = None
    reference: Any = None  # mmnav.Trajectory
    plan: Any = None  # mmnav.PlanResult
    tmap: Any = None  # mmnav.TraversabilityMap
    graph: Any = None  # mmnav.TraversabilityGraph
    cloud: np.ndarray | None = None
    scene_obj: Any = None
    goal_heading_error: float = math.nan  # [rad] final |yaw - goal heading| (nan without a goal heading)
    real_time_factor_cpu: float = math.nan  # sim_time / CPU time of the closed loop (robust to a busy machine)
    saturated_commands: int = 0  # control ticks whose command the robot clipped to its limits (log.saturated)
    sensing: str = "survey"  # "survey" or "online"
    replans: int = 0  # online: replans after the first plan (triggered searches, found or not)
    replan_times: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (R,) [s] wall-clock of each search
    replan_reasons: tuple[str, ...] = ()  # online: the trigger of each replan (mmnav.sim.online.TRIGGERS)
    stale_distance: float = 0.0  # [m] online: distance driven on a stale plan (docs/simulation.md)
    scans: int = 0  # online: onboard LiDAR scans inserted
    goal_times: tuple[float, ...] = ()  # online: [s] sim time each goal of the run was reached (patrol: goals=)
    snapshots: list[Any] = field(default_factory=list)  # online: (t [s], map, path (K,3)): first plan, replans, end
    extra: dict[str, Any] = field(default_factory=dict)

    def metrics(self) -> dict[str, Any]:
        """Flat dict of the scalar metrics (for CSV rows and reports)."""
        return {
            "scene": self.scene, "robot": self.robot, "planner": self.planner, "controller": self.controller,
            "seed": self.seed, "status": self.status, "success": self.success,
            "time_to_goal_s": self.time_to_goal, "path_length_m": self.path_length,
            "travelled_m": self.travelled_length, "goal_error_m": self.goal_error,
            "rmse_x_m": self.position_rmse[0], "rmse_y_m": self.position_rmse[1], "rmse_z_m": self.position_rmse[2],
            "rmse_roll_rad": self.orientation_rmse[0], "rmse_pitch_rad": self.orientation_rmse[1],
            "rmse_yaw_rad": self.orientation_rmse[2], "goal_heading_error_rad": self.goal_heading_error,
            "mode_switches": self.mode_switches,
            "energy_J": self.energy, "min_clearance_m": self.min_clearance, "contact_s": self.contact_time,
            "sim_time_s": self.sim_time, "real_time_factor": self.real_time_factor,
            "real_time_factor_cpu": self.real_time_factor_cpu, "saturated_commands": self.saturated_commands,
            "sensing": self.sensing, "replans": self.replans,
            "replan_time_median_s": float(np.median(self.replan_times)) if len(self.replan_times) else math.nan,
            "replan_time_max_s": float(np.max(self.replan_times)) if len(self.replan_times) else math.nan,
            "stale_distance_m": self.stale_distance, "scans": self.scans,
            **{f"t_{k}_s": v for k, v in self.stage_times.items()},
        }


class _ContactMonitor:
    """Contacts and clearance between the robot's collision geoms and the
    scene's obstacle geoms, from MuJoCo's collision and distance queries."""

    def __init__(self, scene: scenes_mod.Scene, model: MjModel, data: MjData, robot: robots_mod.SimRobot,
                 margin: float) -> None:
        import mujoco

        self.mujoco = mujoco
        self.model, self.data, self.robot = model, data, robot
        self.obstacles = [b for b in scene.obstacle_boxes]
        self.obstacle_geoms = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, b.name)
                                        for b in self.obstacles], dtype=np.int32)
        self.is_obstacle = np.zeros(model.ngeom, dtype=bool)
        self.is_obstacle[self.obstacle_geoms] = True
        self.robot_geoms = np.array([g for g in robot.geom_ids if model.geom_contype[g] or model.geom_conaffinity[g]],
                                    dtype=np.int32)
        self.is_robot = np.zeros(model.ngeom, dtype=bool)
        self.is_robot[self.robot_geoms] = True
        # [m] radius of a ball around the base body's origin that holds every robot collision geom
        centre = data.xpos[robot.body_id]
        self.radius = float(np.max(np.linalg.norm(data.geom_xpos[self.robot_geoms] - centre, axis=1)
                                   + model.geom_rbound[self.robot_geoms]))
        self.margin = margin
        self._obstacle_geom_ids = self.obstacle_geoms.tolist()
        self._is_obstacle, self._is_robot = self.is_obstacle.tolist(), self.is_robot.tolist()
        self._robot_geom_ids = self.robot_geoms.tolist()
        # obstacle boxes stacked for one vectorised coarse distance query
        if self.obstacles:
            self._centres = np.array([b.center for b in self.obstacles])  # (B,3)
            self._rot = np.array([b.rotation for b in self.obstacles])  # (B,3,3) box -> world
            self._half = np.array([b.half_size for b in self.obstacles])  # (B,3)

    def contact(self) -> bool:
        """Whether a robot collision geom touches (distance <= 0) an obstacle geom now."""
        d = self.data
        n = d.ncon
        if n == 0:
            return False
        contact = d.contact
        dist = contact.dist[:n].tolist()
        touching = [i for i in range(n) if dist[i] <= 0]
        if not touching:
            return False
        g1 = contact.geom1[:n].tolist()
        g2 = contact.geom2[:n].tolist()
        robot, obstacle = self._is_robot, self._is_obstacle
        return any((robot[g1[i]] and obstacle[g2[i]]) or (robot[g2[i]] and obstacle[g1[i]]) for i in touching)

    def clearance(self, centre: np.ndarray) -> float:
        """[m] smallest distance between the robot's collision geoms and the obstacle geoms: exact
        (``mj_geomDistance``) for the boxes within ``margin`` of the robot's bounding ball around the
        base origin ``centre`` (3,) [m], else the ball's signed distance to the nearest box (a lower bound)."""
        if len(self.obstacles) == 0:
            return math.inf
        local = np.einsum("bji,bj->bi", self._rot, centre[None, :] - self._centres)  # world -> box frames
        q = np.abs(local) - self._half
        outside = np.maximum(q, 0.0)
        sd = np.sqrt(np.add.reduce(outside * outside, axis=1)) + np.minimum(q.max(axis=1), 0.0)
        coarse = sd - self.radius
        near = np.flatnonzero(coarse < self.margin).tolist()
        if not near:
            return float(coarse.min())  # a lower bound: every obstacle is farther than the margin
        best = math.inf
        cap = self.margin + self.radius
        distance, model, data = self.mujoco.mj_geomDistance, self.model, self.data
        for k in near:
            og = self._obstacle_geom_ids[k]
            for rg in self._robot_geom_ids:
                dk = distance(model, data, rg, og, cap, None)
                if dk < best:
                    best = dk
        return float(best)


#: [m] ``GraphConfig.obstacle_margin`` of a ground robot's graph when ``SimConfig.graph_config`` is None:
#: room for the proxy's tracking error beside walls, chosen on tuning seeds 0-49
#: (docs/simulation.md, "Obstacle margin").
SIM_OBSTACLE_MARGIN = 0.02


def sim_graph_config(cfg: SimConfig, profile: Any) -> Any:
    """The GraphConfig the closed loop builds ``profile``'s graphs with: ``cfg.graph_config`` when given,
    else the defaults with :data:`SIM_OBSTACLE_MARGIN` for a ground robot (an aerial one keeps the
    defaults)."""
    if cfg.graph_config is not None or profile.aerial:
        return cfg.graph_config
    return GraphConfig(obstacle_margin=SIM_OBSTACLE_MARGIN)


def _controller_config(cfg: SimConfig, controller: str) -> Any:
    import dataclasses

    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {list(CONTROLLERS)}, got {controller!r}")
    if cfg.controller_config is not None:
        base = cfg.controller_config
    elif cfg.lookahead_distance is not None:
        base = ControllerConfig(lookahead_distance=cfg.lookahead_distance)
    else:
        base = ControllerConfig()
    return dataclasses.replace(base, model=controller)


def closed_loop(scene: scenes_mod.Scene, profile: Any, path: Any, *, controller: str = "multi",
                config: SimConfig | None = None, reference_duration: float | None = None,
                progress: Callable[[float], None] | None = None, terrain: Any = None,
                online: Any = None) -> tuple[SimLog, dict[str, Any]]:
    """Run pure pursuit on ``path`` (anything ``mmnav.MultiModelPurePursuit.step``
    accepts: a PlanResult, (K,3) points, a ReferencePath) with the simulated
    robot in ``scene``.  ``terrain``: the robot's own map surface (a graph or
    ``mmnav.TerrainSurface``) for robots that step on it (the Go2), never the
    scene's truth.  ``online``: an :class:`OnlineSensing` that scans, replans
    and swaps the path while the robot drives (``path`` is then ignored; a
    failed first plan ends the run as ``"no_plan:<status>"``; with a patrol,
    ``online.goal`` is the current goal, and reaching one that is not the
    last sets the next instead of ending the run).  Returns the log and a
    summary dict (status, energy, wall time, goal time)."""
    cfg = config or SimConfig()
    cfg.validate()
    ctrl = MultiModelPurePursuit(profile, _controller_config(cfg, controller))
    robot_state = RobotState
    robot = robots_mod.make_robot(profile, terrain=terrain)
    model, data = robots_mod.build_world(scene, robot)
    offset = np.array([0.0, 0.0, robot.reference_offset()])
    monitor = _ContactMonitor(scene, model, data, robot, cfg.clearance_margin)
    dt = 1.0 / cfg.control_rate
    # settle: stand (or hover) still
    robot.set_command(0.0, 0.0, 0.0, 0.0)
    n_settle = round(cfg.settle_time / dt)
    for _ in range(n_settle):
        robot.advance(dt)
    t_offset = float(data.time)
    if online is not None:
        first = online.start(model, data, robot, robot.geom_ids)
        if first is None:
            return _empty_log(), {"status": f"no_plan:{online.first_status}", "energy": 0.0,
                                  "goal_heading_error": math.nan, "wall": 0.0, "cpu": 0.0, "sim_time": 0.0,
                                  "goal_time": math.nan, "goal_error": math.nan, "model": model, "data": data,
                                  "robot": robot}
        reference_duration = online.reference_duration
        ref_path = first
    else:
        ref_path = ReferencePath.from_any(path, goal_heading=scene.goal_heading)
    legs = online.goal_count if online is not None else 1
    limit = cfg.time_limit or (2.0 * (reference_duration or 30.0) + 20.0) * legs
    n_max = int(math.ceil(limit / dt))
    rows = _LogRows(n_max)
    energy = 0.0
    status = "timeout"
    goal_time = math.nan
    t0 = time.perf_counter()
    c0 = time.process_time()
    goal = np.asarray(scene.goal, dtype=np.float64)
    goal_heading = scene.goal_heading
    parked = 0
    leg_t0 = 0.0  # [s] when the current goal was set
    for k in range(n_max):
        s = robot.state()
        ref_point = s.position - offset
        t = float(data.time) - t_offset
        state = robot_state(position=ref_point, roll=float(s.rpy[0]), pitch=float(s.rpy[1]),
                                 yaw=float(s.rpy[2]), linear_velocity=s.velocity_body,
                                 angular_velocity=s.omega_body, t=t)
        if online is not None:
            ref_path = online.tick(t, s.position, ref_point, float(s.rpy[2]))
            goal, goal_heading = online.goal, online.goal_heading
        cmd = ctrl.step(state, ref_path) if ref_path is not None else _hold_command(ref_point)
        clr = monitor.clearance(s.position)
        con = monitor.contact()
        rows.add(t, ref_point, s, cmd, clr, con)
        if abs(s.rpy[0]) > cfg.fall_angle or abs(s.rpy[1]) > cfg.fall_angle or robot.fallen():
            status = "fell"
            break
        # the controller's goal_reached (on a path to this goal), or within the scene's tolerance (and
        # facing the goal heading, if any) for settle_at_goal: reached
        reached = cmd.goal_reached and (online is None or online.follows_goal)
        to_goal = ref_point - goal
        dist = math.sqrt(to_goal.dot(to_goal))
        near = dist <= scene.goal_tolerance
        if near and goal_heading is not None and not profile.aerial:
            near = abs(float(robots_mod.wrap_angle(s.rpy[2] - goal_heading))) <= cfg.goal_heading_tolerance
        parked = parked + 1 if near else 0
        settled = parked >= cfg.settle_at_goal * cfg.control_rate
        if (reached or settled) and online is not None and online.more_goals and dist <= scene.goal_tolerance:
            online.next_goal(t)  # a patrol goal: drive on to the next
            parked, leg_t0 = 0, t
        elif reached or settled:
            status = "goal"
            if reached:
                goal_time = t
            break
        robot.set_command(cmd.vx, cmd.vy, cmd.vz, cmd.yaw_rate)
        e = robot.advance(dt)
        energy += e
        rows.end_tick(robot.command_saturated, e / dt)
        if progress is not None and k % 25 == 0:
            progress(min(1.0, t / max(reference_duration or limit, 1e-6)))
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    log = rows.log()
    final_err = float(np.linalg.norm(log.position[-1] - goal))
    if status in ("goal", "timeout") and final_err <= scene.goal_tolerance:
        if math.isnan(goal_time):
            inside = np.nonzero((np.linalg.norm(log.position - goal, axis=1) <= scene.goal_tolerance)
                                & (log.t >= leg_t0))[0]
            goal_time = float(log.t[inside[0]]) if len(inside) else math.nan
        status = "goal"
    elif status == "goal":
        status = "missed_goal"  # the controller stopped, but not within the scene's tolerance
    heading_err = abs(float(robots_mod.wrap_angle(log.rpy[-1, 2] - goal_heading))) \
        if goal_heading is not None and len(log.t) else math.nan
    summary = {"status": status, "energy": energy, "goal_heading_error": heading_err, "wall": wall, "cpu": cpu,
               "sim_time": float(log.t[-1]) if len(log.t) else 0.0,
               "goal_time": goal_time, "goal_error": final_err, "model": model, "data": data, "robot": robot}
    return log, summary


class _LogRows:
    """The closed loop's log while it runs: one float64 row per control tick, at most
    ``capacity`` ticks (25 columns, 200 bytes a tick: a long patrol's log stays small),
    the active model's name as an index into the names seen."""

    _COLUMNS = 25  # t, position 3, rpy 3, velocity 3, omega 3, command 4, lookahead 3, clearance, contact,
    # saturated, power, model index

    def __init__(self, capacity: int) -> None:
        self._rows = np.empty((capacity, self._COLUMNS))  # pages become resident as ticks fill them
        self._n = 0
        self._models: list[str] = []
        self._model_index: dict[str, int] = {}

    def add(self, t: float, position: np.ndarray, s: Any, cmd: Any, clearance: float, contact: bool) -> None:
        """Log a tick (saturated False and power 0 until :meth:`end_tick`)."""
        code = self._model_index.get(cmd.model)
        if code is None:
            code = self._model_index[cmd.model] = len(self._models)
            self._models.append(cmd.model)
        look = cmd.lookahead
        row = self._rows[self._n]
        row[0] = t
        row[1:4] = position
        row[4:7] = s.rpy
        row[7:10] = s.velocity_body
        row[10:13] = s.omega_body
        row[13:24] = (cmd.vx, cmd.vy, cmd.vz, cmd.yaw_rate, look[0], look[1], look[2], clearance, contact,
                      0.0, 0.0)
        row[24] = code
        self._n += 1

    def end_tick(self, saturated: bool, power: float) -> None:
        """[W] power, and whether the robot clipped the command, for the last tick logged."""
        self._rows[self._n - 1, 22:24] = (saturated, power)

    def log(self) -> SimLog:
        r = self._rows[:self._n]
        names = np.array(self._models)
        model = names[r[:, 24].astype(np.intp)] if len(names) else np.array([])
        return SimLog(t=r[:, 0].copy(), position=r[:, 1:4].copy(), rpy=r[:, 4:7].copy(),
                      velocity_body=r[:, 7:10].copy(), omega_body=r[:, 10:13].copy(), command=r[:, 13:17].copy(),
                      model=model, lookahead=r[:, 17:20].copy(), clearance=r[:, 20].copy(),
                      contact=r[:, 21] != 0.0, power=r[:, 23].copy(), saturated=r[:, 22] != 0.0)


def _empty_log() -> SimLog:
    """The log of a run that never started (no first plan)."""
    z3 = np.zeros((0, 3))
    return SimLog(t=np.zeros(0), position=z3, rpy=z3, velocity_body=z3, omega_body=z3, command=np.zeros((0, 4)),
                  model=np.zeros(0, dtype=str), lookahead=z3, clearance=np.zeros(0), contact=np.zeros(0, dtype=bool),
                  power=np.zeros(0))


def _hold_command(position: np.ndarray) -> Any:
    """Stand still (online sensing while no collision-free plan is known)."""
    from ..controller import Command

    zero = np.zeros(3)
    return Command("hold", 0.0, 0.0, 0.0, 0.0, np.asarray(position, dtype=np.float64), zero, 0.0, 0.0, 0.0, 0.0,
                   False, False)


def _rmse_vs_reference(log: SimLog, reference: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis position and roll/pitch/yaw RMSE at equal time stamps."""
    if reference is None or len(log.t) == 0:
        return np.full(3, np.nan), np.full(3, np.nan)
    rt = np.asarray(reference.t)
    rp = np.asarray(reference.position)
    rr = np.column_stack([reference.roll, reference.pitch, reference.yaw])
    n = max(len(log.t), len(rt))
    idx_log = np.minimum(np.arange(n), len(log.t) - 1)
    idx_ref = np.minimum(np.arange(n), len(rt) - 1)
    dp = log.position[idx_log] - rp[idx_ref]
    da = robots_mod.wrap_angle(log.rpy[idx_log] - rr[idx_ref])
    return np.sqrt(np.mean(dp ** 2, axis=0)), np.sqrt(np.mean(np.asarray(da) ** 2, axis=0))


@dataclass
class Prepared:
    """The planning inputs of one scene and seed, shared by every planner and
    controller run on them: the scene, the profile, the LiDAR cloud, the map,
    the graph and the time each took."""

    scene: scenes_mod.Scene
    profile: Any
    seed: int
    cloud: np.ndarray
    tmap: Any
    graph: Any
    stage_times: dict[str, float]


def prepare(scene: str | scenes_mod.Scene, robot: Any = None, *, seed: int = 0, config: SimConfig | None = None,
            cloud: np.ndarray | None = None, progress: Callable[[str, float], None] | None = None) -> Prepared:
    """Stages 1-3: LiDAR scan (or the given ``cloud``), map and graph."""
    cfg = config or SimConfig()
    cfg.validate()
    sc = scenes_mod.make_scene(scene, seed, robot=robot) if isinstance(scene, str) else scene
    profile = as_robot(robot if robot is not None else sc.robot)
    report = progress or (lambda stage, frac: None)
    times: dict[str, float] = {}
    t = time.perf_counter()
    report("lidar", 0.0)
    if cloud is None:
        cloud = lidar_mod.scan_scene(sc, cfg.lidar, seed=seed).points
    t1 = time.perf_counter()
    times["lidar"] = t1 - t
    report("map", 0.1)
    tmap = build_map(cloud, profile, cfg.map_config)
    t2 = time.perf_counter()
    times["map"] = t2 - t1
    report("graph", 0.2)
    graph = build_graph(tmap, profile, sim_graph_config(cfg, profile))
    times["graph"] = time.perf_counter() - t2
    return Prepared(scene=sc, profile=profile, seed=seed, cloud=cloud, tmap=tmap, graph=graph, stage_times=times)


def run(scene: str | scenes_mod.Scene, robot: Any = None, *, planner: str = "heading_astar",
        controller: str = "multi", seed: int = 0, config: SimConfig | None = None, cloud: np.ndarray | None = None,
        progress: Callable[[str, float], None] | None = None, keep: bool = True,
        sensing: str = "survey", goals: Any = None) -> SimResult:
    """Run the whole chain on a simulated robot and measure it.

    ``scene``: a name from :data:`mmnav.sim.scenes.SCENE_NAMES` (built with
    ``seed``) or a :class:`Scene`.  ``robot``: a built-in profile name, an
    ``mmnav.RobotProfile``, or None for the scene's own robot.  ``planner``:
    "heading_astar" or "astar"; ``controller``: "multi" (Eq. 18 switching),
    "unicycle" or "omni" (forced baselines).  ``seed`` also seeds the LiDAR
    noise.  ``cloud`` (N,3) float64 [m] replaces the simulated scan.
    ``sensing``: "survey" (default) plans once on the static survey (or
    ``cloud``); "online" casts the onboard LiDAR from the robot at
    ``config.scan_rate`` and replans while driving (:func:`run_online`),
    with ``cloud`` as the prior that seeds its map.  ``goals`` (G,3) [m]
    (online sensing only): a patrol, the goals visited in order instead of
    the scene's goal (:func:`mmnav.sim.online.goal_sequence`).
    ``progress(stage, fraction)`` is called as the run advances.
    Deterministic for the same inputs and seed.
    """
    _check_choices(planner, controller)
    if sensing not in SENSING:
        raise ValueError(f"sensing must be one of {list(SENSING)}, got {sensing!r}")
    if goals is not None and sensing != "online":
        raise ValueError(f"goals (a patrol) needs sensing='online', got sensing={sensing!r}")
    if sensing == "online":
        return run_online(scene, robot, planner=planner, controller=controller, seed=seed, config=config,
                          prior=cloud, progress=progress, keep=keep, goals=goals)
    prep = prepare(scene, robot, seed=seed, config=config, cloud=cloud, progress=progress)
    return run_prepared(prep, planner=planner, controller=controller, config=config, progress=progress, keep=keep)


def run_online(scene: str | scenes_mod.Scene, robot: Any = None, *, planner: str = "heading_astar",
               controller: str = "multi", seed: int = 0, config: SimConfig | None = None,
               prior: np.ndarray | None = None, progress: Callable[[str, float], None] | None = None,
               keep: bool = True, goals: Any = None) -> SimResult:
    """The closed loop with online sensing (``run(..., sensing="online")``): the map
    starts from the first onboard scan, seeded by ``prior`` (N,3) [m] when given,
    and is updated by every scan while the robot drives; the plan is replanned on
    the triggers of :mod:`mmnav.sim.online`.  Position and orientation RMSEs are
    NaN: there is no single reference to compare with (``reference`` is the
    rollout of the first plan, which sets the time limit).  ``goals`` (G,3)
    [m]: a patrol (:func:`mmnav.sim.online.goal_sequence`): the goals in
    order, each reached by the scene goal's rule, the time limit G times a
    single goal's, ``goal_times`` the time each was reached; it ends at the
    last goal, or as ``"missed_goal"`` when the robot stops outside one."""
    from .online import goal_sequence

    cfg = config or SimConfig()
    cfg.validate()
    _check_choices(planner, controller)
    sc = scenes_mod.make_scene(scene, seed, robot=robot) if isinstance(scene, str) else scene
    profile = as_robot(robot if robot is not None else sc.robot)
    report = progress or (lambda stage, frac: None)
    if prior is not None:
        prior = np.asarray(prior, dtype=np.float64)
        if prior.ndim != 2 or prior.shape[1] != 3:
            raise ValueError(f"cloud (the online prior) must have shape (N, 3) [m], got {prior.shape}")
    session = OnlineSensing(sc, profile, planner, controller, cfg, prior, seed, keep,
                            goals=None if goals is None else goal_sequence(goals))
    report("simulate", 0.05)
    t0 = time.perf_counter()
    log, summary = closed_loop(sc, profile, None, controller=controller, config=cfg, online=session,
                               progress=lambda f: report("simulate", 0.05 + 0.9 * f))
    times = {"first_plan": getattr(session, "first_plan_time", math.nan),
             "map_updates": float(np.sum(session.map_times)), "checks": float(np.sum(session.check_times)),
             "replans": float(np.sum(session.replan_times)),
             "simulate": time.perf_counter() - t0}
    report("done", 1.0)
    plan = session.planner.current_plan if session.planner.current_plan is not None else session.first_plan
    tmap = session.planner.map() if keep and session.scans else None
    if tmap is not None and plan is not None and plan.found and len(log.t):
        session.snapshots.append((float(log.t[-1]), tmap, np.asarray(plan.path).copy()))  # the end of the run
    base = dict(scene=sc.name, robot=profile.name, planner=planner, controller=controller, seed=seed, plan=plan,
                tmap=tmap, graph=session.planner.graph() if keep and session.scans else None,
                cloud=prior if keep else None, scene_obj=sc, sensing="online",
                replans=len(session.replan_times), replan_times=np.asarray(session.replan_times),
                replan_reasons=tuple(session.replan_reasons), stale_distance=session.stale_distance,
                scans=session.scans, snapshots=session.snapshots if keep else [],
                goal_times=tuple(session.goal_times) + ((summary["goal_time"],) if summary["status"] == "goal"
                                                        else ()))
    if summary["status"].startswith("no_plan"):
        return SimResult(status=summary["status"], success=False, time_to_goal=math.nan, path_length=math.nan,
                         travelled_length=0.0, goal_error=math.nan, position_rmse=np.full(3, np.nan),
                         orientation_rmse=np.full(3, np.nan), mode_switches=0, energy=0.0, min_clearance=math.nan,
                         contact_time=0.0, stage_times=times, sim_time=0.0, real_time_factor=math.nan, **base)
    status, success, contact_time, switches = _loop_outcome(log, summary, cfg)
    return SimResult(
        status=status, success=success,
        time_to_goal=summary["goal_time"] if summary["status"] == "goal" else math.nan,
        path_length=_polyline_length(np.asarray(plan.path)),
        travelled_length=_polyline_length(log.position), goal_error=summary["goal_error"],
        position_rmse=np.full(3, np.nan), orientation_rmse=np.full(3, np.nan), mode_switches=switches,
        energy=summary["energy"], min_clearance=float(np.min(log.clearance)) if len(log.clearance) else math.nan,
        contact_time=contact_time, stage_times=times, sim_time=summary["sim_time"],
        real_time_factor=summary["sim_time"] / max(summary["wall"], 1e-9), log=log if keep else None,
        reference=session.reference if keep else None, goal_heading_error=summary["goal_heading_error"],
        real_time_factor_cpu=summary["sim_time"] / max(summary["cpu"], 1e-9),
        saturated_commands=int(np.sum(log.saturated)),
        extra={"model": summary["model"], "data": summary["data"], "robot": summary["robot"]} if keep else {},
        **base)


def _polyline_length(p: np.ndarray) -> float:
    """[m] length of a (K,3) polyline (0 for fewer than 2 points)."""
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def _loop_outcome(log: SimLog, summary: dict[str, Any], cfg: SimConfig) -> tuple[str, bool, float, int]:
    """(status, success, contact time [s], mode switches) of a closed loop's log and summary."""
    models = list(log.model)
    switches = sum(1 for a, b in zip(models, models[1:]) if a != b)
    contact_time = float(np.sum(log.contact)) / cfg.control_rate
    status = summary["status"]
    if contact_time > 0 and status == "goal":
        status = "contact"
    success = status == "goal" and contact_time == 0.0
    return ("success" if success else status), success, contact_time, switches


class OnlineSensing:
    """Online sensing of one run: the onboard LiDAR at ``cfg.scan_rate``, the
    online planner (:func:`mmnav.sim.online.make_online_planner`), its
    triggers every ``cfg.replan_check_period``, and the swap of the followed
    path ``cfg.replan_latency`` after a replan (the controller keeps driving
    meanwhile).  ``prior``: a cloud (N,3) [m] that seeds the map.
    ``goals``: a validated (G,3) patrol (:func:`mmnav.sim.online.goal_sequence`)
    or None for the scene's goal (and goal heading; patrol goals have none).

    Stale distance: the ground-truth distance driven while the followed
    plan is known to be stale, i.e. from the check whose trigger was
    ``"blocked"`` or ``"strayed"`` until a new plan takes over (the robot
    holds still, and drives no distance, while no collision-free plan is
    known)."""

    def __init__(self, scene: scenes_mod.Scene, profile: Any, planner: str, controller: str, cfg: SimConfig,
                 prior: np.ndarray | None, seed: int, keep: bool, goals: np.ndarray | None = None) -> None:
        from .online import make_online_planner

        self.scene, self.profile, self.controller, self.cfg, self.seed, self.keep = (
            scene, profile, controller, cfg, seed, keep)
        map_cfg = cfg.online_map_config
        if map_cfg is None and cfg.map_config is not None:
            from .. import OnlineMapConfig

            map_cfg = OnlineMapConfig(map=cfg.map_config)
        self.planner = make_online_planner(profile, map_cfg, sim_graph_config(cfg, profile), cfg.planner_config,
                                           planner, horizon=cfg.replan_horizon, stray_tolerance=cfg.stray_tolerance)
        self.prior = prior
        self.goals = [np.asarray(scene.goal, dtype=np.float64)] if goals is None else list(goals)
        self.goal_heading = scene.goal_heading if goals is None else None
        self.goal_index = 0
        self.goal_times: list[float] = []  # [s] sim time each goal but the last was reached
        self._follow_goal = 0  # the goal index the followed path leads to
        self.scan_period = 1.0 / cfg.scan_rate
        self.check_every = max(1, round(cfg.replan_check_period * cfg.scan_rate))
        self.first_status = ""
        self.first_plan: Any = None
        self.reference: Any = None
        self.reference_duration: float | None = None
        self.replan_times: list[float] = []
        self.replan_reasons: list[str] = []
        self.map_times: list[float] = []  # [s] wall-clock of each scan insert
        self.check_times: list[float] = []  # [s] wall-clock of each trigger query (graph rebuild included)
        self.snapshots: list[Any] = []
        self.stale_distance = 0.0
        self.scans = 0
        self._stale = False
        self._last: np.ndarray | None = None
        self._pending: tuple[float, Any, int] | None = None
        self._follow: Any = None

    @property
    def goal(self) -> np.ndarray:
        """The current goal (3,) [m]."""
        return self.goals[self.goal_index]

    @property
    def goal_count(self) -> int:
        return len(self.goals)

    @property
    def more_goals(self) -> bool:
        """Whether a goal follows the current one."""
        return self.goal_index + 1 < len(self.goals)

    @property
    def follows_goal(self) -> bool:
        """Whether the followed path leads to the current goal (not to one reached before)."""
        return self._follow_goal == self.goal_index

    def next_goal(self, t: float) -> None:
        """The current goal was reached at sim time ``t`` [s]: set the next on the planner."""
        self.goal_times.append(t)
        self.goal_index += 1
        self.planner.set_goal(self.goal, self.goal_heading)

    def start(self, model: MjModel, data: MjData, robot: robots_mod.SimRobot, robot_geoms: np.ndarray) -> Any:
        """First scan (with the prior) and first plan, from the settled robot; the path to follow or None."""
        offset = 0.15  # [m] sensor origin above the robot's base origin
        st = robot.state()
        mount = max(robot.reference_offset() + offset, 0.3)
        lcfg = self.cfg.onboard_lidar or lidar_mod.onboard_config(mount)
        self.lidar = lidar_mod.OnboardLidar(model, data, robot_geoms, lcfg, offset, seed=self.seed)
        self.ref_offset = np.array([0.0, 0.0, robot.reference_offset()])
        if self.prior is not None:
            self.planner.insert_prior(np.ascontiguousarray(self.prior, dtype=np.float64))
        self._scan(st.position, 0.0)
        self.planner.set_goal(self.goal, self.goal_heading)
        ref_point = st.position - self.ref_offset
        plan = self.planner.replan(ref_point, float(st.rpy[2]))
        self.first_plan, self.first_status = plan, plan.status
        self.first_plan_time = self.planner.last_plan_time
        if not plan.found:
            return None
        self._follow = self._follow_path(plan)
        ccfg = _controller_config(self.cfg, self.controller)
        self.reference = rollout(self._follow, self.profile, config=ccfg, dt=1.0 / self.cfg.control_rate,
                                 terrain=None if self.profile.aerial else self.planner.graph(),
                                 goal_heading=self.goal_heading)
        self.reference_duration = float(self.reference.t[-1]) if len(self.reference.t) else None
        self._snapshot(0.0, plan)
        self._next_scan = self.scan_period
        return self._follow

    def _scan(self, base_position: np.ndarray, t: float) -> None:
        origin = self.lidar.origin(base_position)
        points = self.lidar.cast(origin).points
        pose = np.array([*origin, 1.0, 0.0, 0.0, 0.0])
        t0 = time.perf_counter()
        self.planner.insert(points, pose, stamp=t)
        self.map_times.append(time.perf_counter() - t0)
        self.scans += 1

    def _snapshot(self, t: float, plan: Any) -> None:
        if self.keep:
            self.snapshots.append((t, self.planner.map(), np.asarray(plan.path).copy()))

    def _follow_path(self, plan: Any) -> Any:
        ccfg = _controller_config(self.cfg, self.controller)
        graph = self.planner.graph()
        follow = _guarded(plan, self.profile, graph, ccfg, self.cfg) if self.controller == "multi" else plan
        return ReferencePath.from_any(follow, goal_heading=self.goal_heading)

    def tick(self, t: float, base_position: np.ndarray, ref_point: np.ndarray, yaw: float) -> Any:
        """One control tick at sim time ``t`` [s]: account, swap, scan, check; the path to follow (None: hold)."""
        if self._stale and self._last is not None:
            self.stale_distance += float(np.linalg.norm(ref_point - self._last))
        self._last = ref_point
        if self._pending is not None and t >= self._pending[0] - 1e-9:
            self._follow, self._follow_goal, self._pending, self._stale = (
                self._pending[1], self._pending[2], None, False)
        if t >= self._next_scan - 1e-9:
            self._next_scan += self.scan_period
            self._scan(base_position, t)
            if self.scans % self.check_every == 0 and self._pending is None:
                self._check(t, ref_point, yaw)
        return self._follow

    def _check(self, t: float, ref_point: np.ndarray, yaw: float) -> None:
        t0 = time.perf_counter()
        reason = self.planner.replan_reason(ref_point)
        self.check_times.append(time.perf_counter() - t0)
        if reason is None:
            return
        t0 = time.perf_counter()
        plan = self.planner.replan(ref_point, yaw)
        self.replan_times.append(time.perf_counter() - t0)
        self.replan_reasons.append(reason)
        if plan.found:
            self._pending = (t + self.cfg.replan_latency, self._follow_path(plan), self.goal_index)
            self._stale = reason != "new_goal"
            self._snapshot(t, plan)
        elif reason == "blocked":
            self._follow, self._stale = None, False  # hold still until a collision-free plan is found


def _guarded(plan: Any, profile: Any, graph: Any, ccfg: Any, cfg: SimConfig) -> Any:
    """The path the multi-model controller follows: ``plan`` with its footprint-guard intervals
    (:func:`mmnav.switching.guarded_path`) when the guard is on and the robot walks, else ``plan``."""
    if not ccfg.footprint_guard or profile.aerial or len(profile.models) < 2:
        return plan
    return switching.guarded_path(plan, profile, graph, ccfg, dt=1.0 / cfg.control_rate, terrain=graph)


def _check_choices(planner: str, controller: str) -> None:
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {list(PLANNERS)}, got {planner!r}")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {list(CONTROLLERS)}, got {controller!r}")


def run_prepared(prep: Prepared, *, planner: str = "heading_astar", controller: str = "multi",
                 config: SimConfig | None = None, progress: Callable[[str, float], None] | None = None,
                 keep: bool = True) -> SimResult:
    """Stages 4-7 on prepared inputs: plan, reference rollout, closed loop, metrics."""
    cfg = config or SimConfig()
    cfg.validate()
    _check_choices(planner, controller)
    sc, profile, graph = prep.scene, prep.profile, prep.graph
    report = progress or (lambda stage, frac: None)
    times = dict(prep.stage_times)

    def tick(name: str, t0: float) -> float:
        t1 = time.perf_counter()
        times[name] = t1 - t0
        return t1

    t = time.perf_counter()
    report("plan", 0.3)
    plan_kwargs: dict[str, Any] = {"start_heading": sc.start_heading, "goal_heading": sc.goal_heading,
                                   "algorithm": planner}
    if cfg.planner_config is not None:
        plan_kwargs["config"] = cfg.planner_config
    plan, graph = plan_refined(prep.tmap, profile, graph, np.asarray(sc.start, dtype=np.float64),
                               np.asarray(sc.goal, dtype=np.float64), **plan_kwargs)
    t = tick("plan", t)
    base = dict(scene=sc.name, robot=profile.name, planner=planner, controller=controller, seed=prep.seed,
                plan=plan, tmap=prep.tmap if keep else None, graph=graph if keep else None,
                cloud=prep.cloud if keep else None, scene_obj=sc)
    if not plan.found:
        return SimResult(status=f"no_plan:{plan.status}", success=False, time_to_goal=math.nan,
                         path_length=math.nan, travelled_length=0.0, goal_error=math.nan,
                         position_rmse=np.full(3, np.nan), orientation_rmse=np.full(3, np.nan), mode_switches=0,
                         energy=0.0, min_clearance=math.nan, contact_time=0.0, stage_times=times, sim_time=0.0,
                         real_time_factor=math.nan, **base)
    report("reference", 0.35)
    ccfg = _controller_config(cfg, controller)
    follow = _guarded(plan, profile, graph, ccfg, cfg) if controller == "multi" else plan
    t = tick("guard", t)
    reference = rollout(follow, profile, config=ccfg, dt=1.0 / cfg.control_rate,
                                terrain=None if profile.aerial else graph, goal_heading=sc.goal_heading)
    t = tick("reference", t)
    report("simulate", 0.4)
    log, summary = closed_loop(sc, profile, follow, controller=controller, config=cfg,
                               reference_duration=float(reference.t[-1]) if len(reference.t) else None,
                               progress=lambda f: report("simulate", 0.4 + 0.55 * f),
                               terrain=None if profile.aerial else graph)
    t = tick("simulate", t)
    pos_rmse, ang_rmse = _rmse_vs_reference(log, reference)
    models = list(log.model)
    switches = sum(1 for a, b in zip(models, models[1:]) if a != b)
    dt = 1.0 / cfg.control_rate
    contact_time = float(np.sum(log.contact)) * dt
    status = summary["status"]
    if contact_time > 0 and status in ("goal", "timeout", "missed_goal"):
        status = "contact" if status == "goal" else status
    success = status == "goal" and contact_time == 0.0
    path = np.asarray(plan.path)
    tick("metrics", t)
    report("done", 1.0)
    return SimResult(
        status="success" if success else status, success=success,
        time_to_goal=summary["goal_time"] if summary["status"] == "goal" else math.nan,
        path_length=float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))) if len(path) > 1 else 0.0,
        travelled_length=float(np.sum(np.linalg.norm(np.diff(log.position, axis=0), axis=1))),
        goal_error=summary["goal_error"], position_rmse=pos_rmse, orientation_rmse=ang_rmse,
        mode_switches=switches, energy=summary["energy"],
        min_clearance=float(np.min(log.clearance)) if len(log.clearance) else math.nan,
        contact_time=contact_time, stage_times=times, sim_time=summary["sim_time"],
        real_time_factor=summary["sim_time"] / max(summary["wall"], 1e-9),
        log=log if keep else None, reference=reference if keep else None,
        goal_heading_error=summary["goal_heading_error"],
        real_time_factor_cpu=summary["sim_time"] / max(summary["cpu"], 1e-9),
        saturated_commands=int(np.sum(log.saturated)),
        extra={"model": summary["model"], "data": summary["data"], "robot": summary["robot"]} if keep else {},
        **base)


def _fmt(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return "nan" if not np.isfinite(v) and np.isnan(v) else f"{v:.4g}"
    return str(v)


def report_markdown(result: SimResult, figures: Sequence[str] = (), level: int = 1) -> str:
    """The run's metrics as markdown (what ``report.md`` holds); ``level`` is
    the heading level of its title."""
    import os

    figs = list(figures)
    out: list[str] = []
    h = "#" * level
    out.append(f"{h} mmnav simulation: {result.scene} (seed {result.seed})\n\n")
    if result.scene_obj is not None:
        out.append(f"Scene: {result.scene_obj.description}.\n\n")
    out.append(f"Robot `{result.robot}`, planner `{result.planner}`, controller `{result.controller}`. "
               f"Outcome: **{result.status}**.\n\n")
    out.append("| metric | value |\n|---|---|\n")
    rows = [
        ("success (goal within tolerance, no obstacle contact)", result.success),
        ("time to goal [s]", result.time_to_goal), ("planned path length [m]", result.path_length),
        ("travelled length [m]", result.travelled_length), ("final goal error [m]", result.goal_error),
        ("final goal heading error [deg]", math.degrees(result.goal_heading_error)),
        ("position RMSE x / y / z [m]", " / ".join(_fmt(v) for v in result.position_rmse)),
        ("orientation RMSE roll / pitch / yaw [deg]",
         " / ".join(_fmt(v) for v in np.degrees(result.orientation_rmse))),
        ("mode switches", result.mode_switches), ("energy proxy ∫Σ|F·v|dt [J]", result.energy),
        ("min clearance to obstacles [m]", result.min_clearance),
        ("time in contact with obstacles [s]", result.contact_time),
        ("simulated time [s]", result.sim_time), ("closed-loop real-time factor", result.real_time_factor),
    ]
    if result.sensing == "online":
        times = result.replan_times
        rows += [
            ("sensing", "online (onboard LiDAR, replanning)"), ("onboard scans inserted", result.scans),
            ("replans (triggers)", f"{result.replans} ({', '.join(result.replan_reasons) or '-'})"),
            ("replan search time median / max [ms]",
             f"{1e3 * np.median(times):.1f} / {1e3 * np.max(times):.1f}" if len(times) else "-"),
            ("distance driven on stale plans [m]", result.stale_distance),
        ]
    for k, v in rows:
        out.append(f"| {k} | {_fmt(v)} |\n")
    out.append(f"\n{h}# Wall-clock per stage [s]\n\n| stage | time |\n|---|---|\n")
    for k, v in result.stage_times.items():
        out.append(f"| {k} | {v:.3f} |\n")
    out.append(f"| total | {sum(result.stage_times.values()):.3f} |\n")
    if result.log is not None and len(result.log.model):
        names, counts = np.unique(result.log.model, return_counts=True)
        share = ", ".join(f"{n} {100.0 * c / len(result.log.model):.0f}%" for n, c in zip(names, counts))
        out.append(f"\nActive model share of control ticks: {share}.\n")
    if result.sensing == "online":
        out.append("\nOnline sensing: RMSEs are not defined (the plan changes while driving); stale distance: "
                   "driven from a blocked or strayed trigger until the new plan took over (docs/simulation.md).\n")
    out.append("\nRMSEs compare the ground truth with the kinematic reference rollout at equal time stamps; "
               "positions are the robot's reference point (ground contact point for the quadruped, body "
               "centre for the drone).\n")
    if figs:
        out.append(f"\n{h}# Figures\n\n"
                   + "\n".join(f"![{os.path.basename(f)}]({os.path.basename(f)})" for f in figs) + "\n")
    return "".join(out)


def save_run(result: SimResult, outdir: str, *, figures: bool = True, report: bool = True) -> list[str]:
    """Write a run's files into ``outdir``: ``truth.csv`` (ground truth at the
    control rate), ``reference.csv`` (the kinematic rollout), ``path.csv``
    (the planned path and headings), ``metrics.json``, ``report.md`` (unless
    ``report=False``) and,
    unless ``figures=False``, the PNG figures.  Returns the paths."""
    import json
    import os

    os.makedirs(outdir, exist_ok=True)
    written = []
    log = result.log
    if log is not None and len(log.t):
        p = os.path.join(outdir, "truth.csv")
        header = ("t_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad,vx_body_mps,vy_body_mps,vz_body_mps,yaw_rate_radps,"
                  "cmd_vx_mps,cmd_vy_mps,cmd_vz_mps,cmd_yaw_rate_radps,model,clearance_m,contact,power_W")
        with open(p, "w", encoding="utf-8") as fh:
            fh.write(header + "\n")
            for k in range(len(log.t)):
                row = [log.t[k], *log.position[k], *log.rpy[k], *log.velocity_body[k], log.omega_body[k, 2],
                       *log.command[k]]
                fh.write(",".join(f"{v:.6f}" for v in row) + f",{log.model[k]},{log.clearance[k]:.4f},"
                         f"{int(log.contact[k])},{log.power[k]:.3f}\n")
        written.append(p)
    if result.reference is not None:
        p = os.path.join(outdir, "reference.csv")
        result.reference.to_csv(p)
        written.append(p)
    if result.plan is not None and getattr(result.plan, "found", False):
        p = os.path.join(outdir, "path.csv")
        path = np.asarray(result.plan.path)
        headings = np.asarray(result.plan.headings) if getattr(result.plan, "headings", None) is not None \
            else np.full(len(path), np.nan)
        np.savetxt(p, np.column_stack([path, headings]), delimiter=",", header="x_m,y_m,z_m,heading_rad",
                   comments="", fmt="%.6f")
        written.append(p)
    metrics = {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in result.metrics().items()}
    metrics = {k: (bool(v) if isinstance(v, np.bool_) else int(v) if isinstance(v, np.integer) else v)
               for k, v in metrics.items()}
    p = os.path.join(outdir, "metrics.json")
    with open(p, "w", encoding="utf-8") as fh:
        json.dump(metrics, fh, indent=2, default=str, allow_nan=True)
    written.append(p)
    figs = []
    if figures:
        from . import figures as figures_mod

        figs = figures_mod.save_figures(result, outdir)
        written += figs
    if report:
        p = os.path.join(outdir, "report.md")
        with open(p, "w", encoding="utf-8") as fh:
            fh.write(report_markdown(result, figs))
        written.append(p)
    return written

"""The Unitree Go2 in the closed loop, walked by a model-based trot.

:class:`Go2` is a :class:`mmnav.sim.robots.SimRobot`: it takes the same
50 Hz body-velocity command as the trunk-servo proxy (vx, vy [m/s] in the
heading frame, yaw rate [rad/s]) and turns it into the 12 motor torques at
every physics step (500 Hz):

1. saturate the command to the robot's limits (logged) and ramp it;
2. trot scheduling (:mod:`.gait`), with early touchdown on contact;
3. the body's desired motion: heading-frame velocity, integrated yaw and
   xy position, trunk height above the terrain, pitch along the terrain;
4. stance legs: the wrench of a PD (PID on attitude) on that motion, distributed over the
   stance feet by the friction-cone QP (:mod:`.stance_qp`), tau = -J^T f;
5. swing legs: Raibert footholds and a swing curve with clearance
   (:mod:`.footstep`), tracked by a Cartesian PD through J^T plus the
   leg's gravity and Coriolis terms.

The controller reads the true simulator state (no state estimator).  The
terrain height under the feet comes from ``terrain``, the robot's own map
(:class:`mmnav.TerrainSurface` of the planner's graph), or a flat ground
at the height the robot started on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ...trajectory import TerrainSurface
from ..robots import GRAVITY, SimRobot
from . import model as go2_model
from .footstep import raibert_foothold, swing_reference
from .gait import GaitConfig, TrotGait
from .stance_qp import StanceQP, StanceQPConfig
from .terrain_cells import step_cells

if TYPE_CHECKING:
    from ...robot import RobotProfile
    from ..scenes import MjData, MjModel

HOME_POSE = np.array([0.0, 0.9, -1.8])  # [rad] hip, thigh, calf of every leg when standing up
FOOT_RADIUS = 0.022  # [m] from go2.xml
HIP_OFFSETS = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])  # [m] body xy


@dataclass
class Go2Config:
    """Locomotion controller settings (SI units, radians)."""

    body_height: float = 0.30  # [m] trunk origin above the terrain
    max_speed: float = 0.6  # [m/s] |vx| forward limit (the profile's max_speed may lower it)
    max_backward_speed: float = 0.4  # [m/s]
    max_lateral_speed: float = 0.4  # [m/s]
    max_yaw_rate: float = 1.2  # [rad/s] (the profile's max_yaw_rate may lower it)
    max_acceleration: float = 1.5  # [m/s^2] ramp of the commanded velocity
    max_yaw_acceleration: float = 4.0  # [rad/s^2]
    walk_threshold: float = 0.02  # [m/s] or [rad/s]: a command above this walks
    kp_position: tuple[float, float, float] = (40.0, 40.0, 300.0)  # [1/s^2] trunk x, y, z
    kd_velocity: tuple[float, float, float] = (12.0, 12.0, 30.0)  # [1/s]
    kp_attitude: tuple[float, float, float] = (250.0, 250.0, 150.0)  # [1/s^2] roll, pitch, yaw
    kd_attitude: tuple[float, float, float] = (25.0, 25.0, 20.0)  # [1/s]
    ki_attitude: tuple[float, float, float] = (500.0, 500.0, 0.0)  # [1/s^3] on the integrated attitude error
    terrain_probe: float = 0.25  # [m] the body height and pitch follow the map this far ahead of and behind the trunk
    position_error_limit: float = 0.08  # [m] the integrated xy set-point stays this close to the trunk
    yaw_error_limit: float = 0.3  # [rad] the integrated yaw set-point stays this close to the yaw
    raibert_gain: float = 0.08  # [s] foot placement velocity feedback
    max_reach: float = 0.14  # [m] foothold offset from the hip, at most
    step_clearance: float = 0.08  # [m] swing apex above the higher of lift-off and touchdown
    touchdown_depth: float = 0.015  # [m] the swing aims the foot's contact point this far below the map's surface
    late_touchdown_depth: float = 0.05  # [m] a foot still in the air at the end of its swing reaches this far below
    # its foothold, unloaded, until it touches
    edge_height: float = 0.035  # [m] a map cell beside a rise or drop of more than this is a step edge
    foothold_search: float = 0.12  # [m] a foothold on a step edge moves to the nearest cell off edges within this
    step_speed: float = 0.3  # [m/s] |vx| limit where the map shows step edges under or ahead of the trunk
    step_lateral_speed: float = 0.1  # [m/s] |vy| limit there
    step_yaw_rate: float = 0.4  # [rad/s] |yaw rate| limit there
    step_lookahead: tuple[float, ...] = (-0.2, 0.0, 0.2, 0.4)  # [m] along the heading from the trunk: where it looks
    foot_solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)  # the feet's contact
    # impedance (MuJoCo solimp: d0, d_width, width [m], midpoint, power), replacing go2.xml's (0.015, 1, 0.031)
    swing_kp: float = 2500.0  # [N/m]
    swing_kd: float = 40.0  # [N s/m]
    fall_tilt: float = 0.8  # [rad] roll or pitch beyond this is a fall
    control_rate: float = 250.0  # [Hz] torque updates; the physics runs at 500 Hz, torques are held in between
    trace: bool = True  # record the state at every control cycle (Go2.trace: the gait resolved)
    gait: GaitConfig = field(default_factory=GaitConfig)
    stance_qp: StanceQPConfig = field(default_factory=StanceQPConfig)

    def validate(self) -> None:
        for name in ("body_height", "max_speed", "max_backward_speed", "max_lateral_speed", "max_yaw_rate",
                     "max_acceleration", "max_yaw_acceleration", "max_reach", "step_clearance", "swing_kp",
                     "fall_tilt", "control_rate", "terrain_probe", "edge_height", "foothold_search",
                     "late_touchdown_depth", "step_speed", "step_lateral_speed", "step_yaw_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"go2.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.touchdown_depth < FOOT_RADIUS:
            raise ValueError(f"go2.touchdown_depth must be in [0, {FOOT_RADIUS}) [m], got {self.touchdown_depth}")
        d0, d1, width, mid, power = (float(v) for v in self.foot_solimp)
        if not (0 < d0 < 1 and 0 < d1 < 1 and width > 0 and 0 < mid < 1 and power >= 1):
            raise ValueError("go2.foot_solimp must be (d0, d_width in (0, 1), width > 0 [m], midpoint in (0, 1), "
                             f"power >= 1), got {self.foot_solimp}")
        self.gait.validate()
        self.stance_qp.validate()


@dataclass
class GaitTrace:
    """The Go2's state at every control cycle (``control_rate``, default 250 Hz),
    fine enough to resolve the 0.4 s trot that the 50 Hz harness log samples
    only 20 times a cycle.

    ``t`` (N,) [s] simulator time (``MjData.time``: it includes the harness's
    settle before its log starts); ``qpos`` (N, nq) the model's generalised
    positions (the trunk's free joint at ``qadr``: x, y, z [m] world, quaternion
    w, x, y, z); ``stance`` (N, 4) bool, FL FR RL RR on the ground by the
    schedule; ``swing_phase`` (N, 4) in [0, 1] for the swinging legs.
    """

    t: np.ndarray
    qpos: np.ndarray
    stance: np.ndarray
    swing_phase: np.ndarray
    qadr: int = 0

    @property
    def position(self) -> np.ndarray:
        """(N, 3) [m] trunk origin, world."""
        return self.qpos[:, self.qadr:self.qadr + 3]

    @property
    def rpy(self) -> np.ndarray:
        """(N, 3) [rad] trunk roll, pitch, yaw (ZYX), as :class:`mmnav.sim.robots.SimState`'s."""
        q = self.qpos[:, self.qadr + 3:self.qadr + 7]
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        w, x, y, z = q.T
        roll = np.arctan2(2 * (y * z + x * w), 1 - 2 * (x * x + y * y))
        pitch = -np.arcsin(np.clip(2 * (x * z - y * w), -1.0, 1.0))
        yaw = np.arctan2(2 * (x * y + z * w), 1 - 2 * (y * y + z * z))
        return np.column_stack([roll, pitch, yaw])


class Go2(SimRobot):
    """Unitree Go2 (vendored MJCF, 15.2 kg, 12 torque motors) with a trot controller.

    ``terrain``: a :class:`mmnav.TerrainSurface` of the robot's own map
    (``ground(x, y, z_hint) -> (z, nx, ny, nz)``); None means flat ground at
    the start height.
    Counters after a run: ``saturated_commands`` (50 Hz commands clipped),
    ``qp_failures``; ``fallen()`` says whether the trunk tilted past
    ``fall_tilt`` or touched anything.
    """

    name = "go2"

    def __init__(self, profile: RobotProfile, config: Go2Config | None = None, terrain: Any = None) -> None:
        super().__init__()
        self.profile = profile
        self.cfg = config or Go2Config()
        self.cfg.validate()
        self.terrain = TerrainSurface.from_any(terrain) if terrain is not None else None
        self.cells = step_cells(terrain, edge_height=self.cfg.edge_height)  # None without a graph's cells
        self.gait = TrotGait(self.cfg.gait)
        self.qp = StanceQP(self.cfg.stance_qp)
        c = self.cfg
        self.limits_high = np.array([min(c.max_speed, profile.max_speed), min(c.max_lateral_speed, profile.max_speed),
                                     min(c.max_yaw_rate, profile.max_yaw_rate)])
        self.limits_low = -np.array([min(c.max_backward_speed, profile.max_speed), self.limits_high[1],
                                     self.limits_high[2]])
        self._limits_low, self._limits_high = self.limits_low.tolist(), self.limits_high.tolist()
        self.saturated_commands = 0
        self.command_saturated = False  # the last command was clipped
        self.forces = np.zeros((4, 3))  # [N, world] last stance forces (zero for swing legs)
        self._trace: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []

    # ----------------------------------------------------------------- MJCF
    def xml(self, position: np.ndarray, yaw: float) -> tuple[str, str]:
        p = np.asarray(position, dtype=np.float64)
        self._ground_z = float(p[2])
        return go2_model.go2_fragments((float(p[0]), float(p[1]), float(p[2]) + self.cfg.body_height + 0.05), yaw)

    def attach(self, model: MjModel, data: MjData) -> None:
        import mujoco

        super().attach(model, data)
        self._mj = mujoco
        model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # go2.xml's <option>, which the scene's replaces
        model.opt.impratio = 100.0
        jid = [[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_{j}_joint") for j in go2_model.JOINTS]
               for leg in go2_model.LEGS]
        self.leg_qpos = np.array([[model.jnt_qposadr[j] for j in row] for row in jid])
        self.leg_dofs = np.array([[model.jnt_dofadr[j] for j in row] for row in jid])
        self.leg_act = np.array([[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{leg}_{j}")
                                  for j in go2_model.JOINTS] for leg in go2_model.LEGS])
        self.torque_limit = model.actuator_ctrlrange[self.leg_act, 1]
        self.foot_geoms = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, leg) for leg in go2_model.LEGS])
        model.geom_solimp[self.foot_geoms] = np.asarray(self.cfg.foot_solimp, dtype=np.float64)  # feet have priority 1
        self.trunk_geoms = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                                     for g in go2_model.TRUNK_GEOMS])
        self._foot_of_geom = np.full(model.ngeom, -1, dtype=np.int64)
        self._foot_of_geom[self.foot_geoms] = np.arange(4)
        self._is_robot = np.zeros(model.ngeom, dtype=bool)
        self._is_robot[self.geom_ids] = True
        self._foot_list, self._robot_list = self._foot_of_geom.tolist(), self._is_robot.tolist()
        self._is_trunk = np.zeros(model.ngeom, dtype=bool)
        self._is_trunk[self.trunk_geoms] = True
        self._jacp = np.zeros((4, 3, model.nv))  # the feet's position Jacobians, filled per cycle
        # views of MjData's fixed-size arrays (each attribute access makes a new view)
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._geom_xpos, self._com, self._bias = data.geom_xpos, data.subtree_com[self.body_id], data.qfrc_bias
        self._actuator_force, self._actuator_velocity = data.actuator_force, data.actuator_velocity
        self._quat = np.empty(4)
        self._rot = np.empty(9)
        self._leg_cols = (np.arange(4)[:, None, None], np.arange(3)[None, :, None], self.leg_dofs[:, None, :])
        self._stand_up()
        self.mass = float(model.body_subtreemass[self.body_id])
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        self.inertia_body = full[self.vadr + 3:self.vadr + 6, self.vadr + 3:self.vadr + 6].copy()
        s = self.state()
        self._yaw_des = float(s.rpy[2])
        self._xy_des = (float(s.position[0]), float(s.position[1]))  # [m] integrated desired xy
        self._cmd_ramped = np.zeros(3)
        self._tick = 0  # physics steps taken
        c = self.cfg
        self._gains = {name: np.asarray(getattr(c, name), dtype=np.float64)
                       for name in ("kp_position", "kd_velocity", "kp_attitude", "kd_attitude", "ki_attitude")}
        self._gains["gravity"] = np.array([0.0, 0.0, GRAVITY])
        self._position_gains = tuple(self._gains[k].tolist() for k in ("kp_position", "kd_velocity", "gravity"))
        self._attitude_gains = tuple(self._gains[k].tolist() for k in ("kp_attitude", "ki_attitude", "kd_attitude"))
        self._inertia_rows = self.inertia_body.tolist()
        self._gains["max_acceleration"] = np.array([c.max_acceleration, c.max_acceleration, c.max_yaw_acceleration])
        self._e_rot_integral = np.zeros(3)  # [rad s] body-frame attitude error, integrated
        self._dt = 1.0 / self.cfg.control_rate
        self._liftoff = data.geom_xpos[self.foot_geoms].copy()
        self._was_swing = np.zeros(4, dtype=bool)
        self._landed = np.ones(4, dtype=bool)
        self._touchdown = self._liftoff.copy()
        self._normals = np.array([self.ground(float(p[0]), float(p[1]), float(p[2]))[1] for p in self._liftoff])

    def trace(self) -> GaitTrace:
        """The state recorded at every control cycle so far (empty with ``trace=False``)."""
        nq = self.model.nq if self.model is not None else 0
        rows = self._trace
        stance = np.array([r[2] for r in rows], dtype=bool).reshape(-1, 4)
        phase = np.array([r[3] for r in rows], dtype=np.float64).reshape(-1, 4)
        return GaitTrace(t=np.array([r[0] for r in rows]), qpos=np.array([r[1] for r in rows]).reshape(-1, nq),
                         stance=stance, swing_phase=np.where(stance, 0.0, phase), qadr=int(self.qadr))

    def _stand_up(self) -> None:
        """Legs to the home pose, the highest foot's sphere on the scene's ground below it (a ray
        down from 0.1 m above each foot, its lower leg excluded: where the simulator puts the robot,
        not what the controller knows), so no foot starts inside a bump of a height field."""
        m, d, mj = self.model, self.data, self._mj
        d.qpos[self.leg_qpos] = HOME_POSE[None, :]
        d.qvel[:] = 0.0
        mj.mj_forward(m, d)
        lift = -math.inf
        geom = np.zeros(1, dtype=np.int32)
        for g, (x, y, z) in zip(self.foot_geoms.tolist(), d.geom_xpos[self.foot_geoms].tolist()):
            top = z + 0.1
            dist = mj.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, 1,
                             int(m.geom_bodyid[g]), geom)
            ground = top - dist if dist >= 0 and not self._is_robot[int(geom[0])] else self._ground_z
            lift = max(lift, ground + FOOT_RADIUS - z)
        d.qpos[self.qadr + 2] += lift
        mj.mj_forward(m, d)

    def reference_offset(self) -> float:
        """[m] the harness's reference point lies this far below the trunk origin."""
        return self.cfg.body_height

    # ------------------------------------------------------------- command
    def set_command(self, vx: float, vy: float, vz: float, yaw_rate: float) -> None:
        """Heading-frame velocity command [m/s, rad/s]; vz is ignored.  Beyond
        the limits it is clipped, and the clip is counted."""
        raw = (float(vx), float(vy), float(yaw_rate))
        if not all(math.isfinite(v) for v in raw):
            raise ValueError(f"go2 command must be finite, got vx={vx}, vy={vy}, yaw_rate={yaw_rate}")
        clipped = [min(max(v, lo), hi) for v, lo, hi in zip(raw, self._limits_low, self._limits_high)]
        if self._on_steps():
            c = self.cfg
            clipped = [min(max(v, -lim), lim) for v, lim in zip(clipped, (c.step_speed, c.step_lateral_speed,
                                                                            c.step_yaw_rate))]
        self.command_saturated = any(c != v for c, v in zip(clipped, raw))
        self.saturated_commands += int(self.command_saturated)
        self.command = np.array([clipped[0], clipped[1], 0.0, clipped[2]])

    # ------------------------------------------------------------- terrain
    def _on_steps(self) -> bool:
        """The map shows a step edge under the trunk or just ahead (``step_lookahead`` along the heading)."""
        if self.cells is None or self.data is None:
            return False
        a = self.qadr
        x, y, z = (float(v) for v in self._qpos[a:a + 3])
        w, qx, qy, qz = (float(v) for v in self._qpos[a + 3:a + 7])
        yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        c, s, hint = math.cos(yaw), math.sin(yaw), z - self.cfg.body_height
        cells = self.cells
        for d in self.cfg.step_lookahead:
            cell = cells.cell_of(x + d * c, y + d * s)
            h = cells.height(x + d * c, y + d * s, hint)
            if h is not None and cells.is_edge(cell, h):
                return True
        return False

    def ground(self, x: float, y: float, z_hint: float) -> tuple[float, np.ndarray]:
        """Terrain height [m] and unit normal at (x, y) from the robot's map (or flat)."""
        if self.terrain is None:
            return self._ground_z, np.array([0.0, 0.0, 1.0])
        z, nx, ny, nz = self.terrain.ground(x, y, z_hint)
        return float(z), np.array([nx, ny, nz])

    # -------------------------------------------------------------- checks
    def foot_contacts(self) -> np.ndarray:
        """(4,) bool: feet touching something that is not the robot."""
        d = self.data
        out = [False, False, False, False]
        n = d.ncon
        if n:
            foot, robot = self._foot_list, self._robot_list
            for a, b in zip(d.contact.geom1[:n].tolist(), d.contact.geom2[:n].tolist()):
                if foot[a] >= 0 and not robot[b]:
                    out[foot[a]] = True
                if foot[b] >= 0 and not robot[a]:
                    out[foot[b]] = True
        return np.array(out)

    def fallen(self) -> bool:
        """Trunk roll or pitch beyond ``fall_tilt``, or a trunk geom touching anything."""
        s = self.state()
        if abs(s.rpy[0]) > self.cfg.fall_tilt or abs(s.rpy[1]) > self.cfg.fall_tilt:
            return True
        d = self.data
        n = d.ncon
        if n == 0:
            return False
        g1, g2 = d.contact.geom1[:n], d.contact.geom2[:n]
        hit = (self._is_trunk[g1] & ~self._is_robot[g2]) | (self._is_trunk[g2] & ~self._is_robot[g1])
        return bool(np.any(hit & (d.contact.dist[:n] <= 0)))

    # -------------------------------------------------------- control cycle
    def _ramp_command(self, dt: float) -> np.ndarray:
        """The command, rate-limited by the acceleration limits: (vx, vy, yaw rate)."""
        c = self.command
        ramped = []
        for target, now, limit in zip((float(c[0]), float(c[1]), float(c[3])), self._cmd_ramped.tolist(),
                                      self._gains["max_acceleration"].tolist()):
            step = limit * dt
            ramped.append(now + min(max(target - now, -step), step))
        self._cmd_ramped = np.array(ramped)
        return self._cmd_ramped

    def _desired_motion(self, cmd: np.ndarray, yaw: float, pos: np.ndarray,
                        dt: float) -> tuple[tuple[float, float, float], tuple[float, float, float], np.ndarray,
                                            tuple[float, float, float]]:
        """Desired trunk position (3 floats), velocity (3), rotation (3, 3 array) and
        angular velocity (3), world frame, for the ramped command ``cmd``."""
        c = self.cfg
        vx, vy, wz = cmd.tolist()
        self._yaw_des += wz * dt
        self._yaw_des = yaw + min(max(math.remainder(self._yaw_des - yaw, 2 * math.pi), -c.yaw_error_limit),
                                  c.yaw_error_limit)
        ch, sh = math.cos(self._yaw_des), math.sin(self._yaw_des)
        v_des = (ch * vx - sh * vy, sh * vx + ch * vy, 0.0)  # Rz(yaw_des) (vx, vy, 0)
        px, py = float(pos[0]), float(pos[1])
        xd, yd = self._xy_des[0] + v_des[0] * dt, self._xy_des[1] + v_des[1] * dt
        ex, ey = xd - px, yd - py
        norm = float(np.hypot(ex, ey))
        if norm > c.position_error_limit:
            xd, yd = px + ex * (c.position_error_limit / norm), py + ey * (c.position_error_limit / norm)
        self._xy_des = (xd, yd)
        z_ground, pitch = self._terrain_under_body(pos, (ch, sh))
        cp, sp = math.cos(pitch), math.sin(pitch)
        r_des = np.array([[ch * cp, -sh, ch * sp], [sh * cp, ch, sh * sp], [-sp, 0.0, cp]])  # Rz(yaw_des) Ry(pitch)
        return (xd, yd, z_ground + c.body_height), v_des, r_des, (0.0, 0.0, wz)

    def _terrain_under_body(self, pos: np.ndarray, forward: tuple[float, float]) -> tuple[float, float]:
        """(ground height [m], desired pitch [rad]) from the map at ``terrain_probe`` ahead of and behind
        the trunk along the heading: their mean, and the pitch of the line through them (nose up uphill)."""
        if self.terrain is None:
            return self._ground_z, 0.0
        a = self.cfg.terrain_probe
        hint = float(pos[2]) - self.cfg.body_height
        z_front = self.ground(float(pos[0] + a * forward[0]), float(pos[1] + a * forward[1]), hint)[0]
        z_rear = self.ground(float(pos[0] - a * forward[0]), float(pos[1] - a * forward[1]), hint)[0]
        return 0.5 * (z_front + z_rear), -math.atan2(z_front - z_rear, 2.0 * a)

    def _body_wrench(self, pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, omega: list[float],
                     p_des: tuple[float, float, float], v_des: tuple[float, float, float], r_des: np.ndarray,
                     w_des: tuple[float, float, float]) -> np.ndarray:
        """Desired wrench (6,) on the trunk [N, N m, world]: PD on position, PID
        on attitude (the SO(3) error of R_des^T R, integral on roll and pitch), plus gravity."""
        kp, kd, gravity, mass = self._position_gains[0], self._position_gains[1], self._position_gains[2], self.mass
        force = [mass * (kp[i] * (p_des[i] - p) + kd[i] * (v_des[i] - v) + gravity[i])
                 for i, (p, v) in enumerate(zip(pos.tolist(), vel.tolist()))]
        (_, m01, m02), (m10, _, m12), (m20, m21, _) = (r_des.T @ rot).tolist()
        e_rot = [0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)]  # vee of R_des^T R - R^T R_des, body
        self._e_rot_integral = np.array([min(max(i + e * self._dt, -0.2), 0.2)
                                         for i, e in zip(self._e_rot_integral.tolist(), e_rot)])
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot.tolist()
        d0, d1, d2 = w_des[0] - omega[0], w_des[1] - omega[1], w_des[2] - omega[2]
        w_err = (r00 * d0 + r10 * d1 + r20 * d2, r01 * d0 + r11 * d1 + r21 * d2,
                 r02 * d0 + r12 * d1 + r22 * d2)  # R^T (w_des - w), body frame
        (kp0, kp1, kp2), (ki0, ki1, ki2), (kd0, kd1, kd2) = self._attitude_gains
        i0, i1, i2 = self._e_rot_integral.tolist()
        a0 = -kp0 * e_rot[0] - ki0 * i0 + kd0 * w_err[0]
        a1 = -kp1 * e_rot[1] - ki1 * i1 + kd1 * w_err[1]
        a2 = -kp2 * e_rot[2] - ki2 * i2 + kd2 * w_err[2]
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = self._inertia_rows
        b0, b1, b2 = j00 * a0 + j01 * a1 + j02 * a2, j10 * a0 + j11 * a1 + j12 * a2, j20 * a0 + j21 * a1 + j22 * a2
        torque = [r00 * b0 + r01 * b1 + r02 * b2, r10 * b0 + r11 * b1 + r12 * b2, r20 * b0 + r21 * b1 + r22 * b2]
        return np.array(force + torque)

    def _jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """(4, 3, 3) foot-position Jacobians w.r.t. each leg's own joints [m/rad], world frame,
        and (4, 3) foot velocities [m/s]."""
        mj, m, d, full = self._mj, self.model, self.data, self._jacp
        for k, geom in enumerate(self.foot_geoms.tolist()):
            mj.mj_jacGeom(m, d, full[k], None, geom)
        return full[self._leg_cols], full @ d.qvel

    def _footholds(self, legs: np.ndarray, pos: np.ndarray, yaw: float, vel: np.ndarray, cmd: np.ndarray,
                   v_des: tuple[float, float, float]) -> tuple[np.ndarray, list[float]]:
        """Touchdown points (len(legs), 3) [m] of the swinging ``legs`` (Raibert xy moved off step
        edges, z from the map) and the highest foot-centre height on each swing's way [m]."""
        g = self.gait
        remaining = (1.0 - g.swing_phase[legs]) * g.swing_time
        xy = raibert_foothold(pos[:2], yaw, vel[:2], v_des[:2], float(cmd[2]), HIP_OFFSETS[legs], remaining,
                              g.stance_time, self.cfg.body_height, self.cfg.raibert_gain, self.cfg.max_reach)
        out = np.empty((len(legs), 3))
        centre = FOOT_RADIUS - self.cfg.touchdown_depth  # [m] foot centre above the surface it aims at
        if self.terrain is None:
            out[:, :2] = xy
            out[:, 2] = self._ground_z + centre
            return out, [-math.inf] * len(legs)
        tops = []
        for row, (x, y), k in zip(out, xy.tolist(), legs.tolist()):
            lx, ly, lz = self._liftoff[k].tolist()
            hint = lz - FOOT_RADIUS
            z, top = None, -math.inf
            if self.cells is not None:
                moved = self.cells.foothold(x, y, hint, self.cfg.foothold_search)
                x, y = moved if moved is not None else (x, y)
                z = self.cells.height(x, y, hint)
                top = self.cells.max_height(lx, ly, x, y, hint, 0.5 * self.cells.resolution) + FOOT_RADIUS
            row[0], row[1] = x, y
            row[2] = (z if z is not None else self.ground(x, y, hint)[0]) + centre
            tops.append(top)
        return out, tops

    def _update_gait(self, dt: float, cmd: np.ndarray, feet: np.ndarray) -> np.ndarray:
        """Advance the trot; note lift-off points and touchdown normals. Returns the swinging legs."""
        c, asked = self.cfg, self.command
        want_walk = (max(abs(float(asked[0])), abs(float(asked[1])), abs(float(asked[3]))) > c.walk_threshold
                     or max(abs(v) for v in cmd.tolist()) > c.walk_threshold)
        contact = self.foot_contacts()
        self.gait.update(dt, want_walk, contact)
        swing = ~self.gait.stance
        lifted = swing & ~self._was_swing
        if lifted.any():
            self._liftoff[lifted] = feet[lifted]
        for k in np.flatnonzero(self._was_swing & ~swing).tolist():  # touchdown: the ground normal under that foot
            self._normals[k] = self.ground(float(feet[k, 0]), float(feet[k, 1]), float(feet[k, 2]))[1]
        self._was_swing = swing
        self._landed = self.gait.stance & (self._landed | contact)  # stance feet that have touched since lift-off
        return np.nonzero(swing)[0]

    def _loaded_legs(self) -> np.ndarray:
        """(4,) bool: the stance legs that carry load, those on the ground since their touchdown; all
        stance legs while fewer than two have landed (a foot the schedule put down early still helps)."""
        loaded = self._landed
        return loaded if int(loaded.sum()) >= 2 else self.gait.stance

    def _control(self, dt: float) -> None:
        """One control cycle: gait, desired motion, stance QP (tau = -J^T f), swing PD (tau = J^T F + bias)."""
        qpos, qvel, a, v = self._qpos, self._qvel, self.qadr, self.vadr
        pos = qpos[a:a + 3]
        quat = qpos[a + 3:a + 7]
        np.multiply(quat, 1.0 / math.sqrt(float(quat @ quat)), out=self._quat)
        self._mj.mju_quat2Mat(self._rot, self._quat)
        rot = self._rot.reshape(3, 3)
        yaw = math.atan2(float(self._rot[3]), float(self._rot[0]))
        vel = qvel[v:v + 3]
        omega = rot @ qvel[v + 3:v + 6]
        cmd = self._ramp_command(dt)
        feet = self._geom_xpos[self.foot_geoms]
        legs = self._update_gait(dt, cmd, feet)
        p_des, v_des, r_des, w_des = self._desired_motion(cmd, yaw, pos, dt)
        wrench = self._body_wrench(pos, vel, rot, omega.tolist(), p_des, v_des, r_des, w_des)
        jac, foot_vel = self._jacobians()
        loaded = self._loaded_legs()
        stance = np.flatnonzero(loaded)
        f = self.qp.solve(feet[stance] - self._com, self._normals[stance], wrench, self.forces[stance])
        self.forces[:] = 0.0
        self.forces[stance] = f
        push = -self.forces  # [N] what each foot applies: -f in stance, the swing PD's force in swing
        tau_bias = 0.0
        if len(legs):
            self._touchdown[legs], tops = self._footholds(legs, pos, yaw, vel, cmd, v_des)
            ref_p, ref_v = swing_reference(self._liftoff[legs], self._touchdown[legs], self.gait.swing_phase[legs],
                                           self.gait.swing_time, self.cfg.step_clearance, top=tops)
            push[legs] = self.cfg.swing_kp * (ref_p - feet[legs]) + self.cfg.swing_kd * (ref_v - foot_vel[legs])
        late = np.flatnonzero(~loaded)  # swinging, or down by the schedule but not yet on the ground
        if len(late):
            reaching = late[self.gait.stance[late]]
            if len(reaching):  # late touchdown: on down, below the foothold, until the foot meets the ground
                target = self._touchdown[reaching] - np.array([0.0, 0.0, self.cfg.late_touchdown_depth])
                push[reaching] = self.cfg.swing_kp * (target - feet[reaching]) - self.cfg.swing_kd * foot_vel[reaching]
            tau_bias = self._bias[self.leg_dofs] * (~loaded)[:, None]  # gravity and Coriolis, unloaded legs
        tau = np.einsum("kji,kj->ki", jac, push) + tau_bias  # J^T per leg
        self._ctrl[self.leg_act] = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        if self.cfg.trace:  # the gait makes new stance and phase arrays every cycle: no copies needed
            self._trace.append((float(self.data.time), qpos.copy(), self.gait.stance, self.gait.swing_phase))

    def power(self) -> float:
        """[W] sum over actuators of |force * velocity| (the energy-proxy integrand)."""
        return float(np.abs(self._actuator_force * self._actuator_velocity).sum())

    def advance(self, duration: float) -> float:
        """Physics (500 Hz) for ``duration`` [s], the controller every
        1 / ``control_rate`` (torques held in between); returns the energy proxy [J]."""
        m, d = self.model, self.data
        h = m.opt.timestep
        n = max(1, round(duration / h))
        every = max(1, round(1.0 / (self.cfg.control_rate * h)))
        energy = 0.0
        for _ in range(n):
            if self._tick % every == 0:
                self._control(every * h)
            self._tick += 1
            self._mj.mj_step(m, d)
            energy += self.power() * h
        return energy

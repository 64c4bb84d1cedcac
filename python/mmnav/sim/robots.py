"""Robot models for the MuJoCo harness and their low-level controllers.

Two models, each a MuJoCo body plus the controller that turns a body-frame
velocity command into actuator inputs (what the paper's robots get from
Quad-SDK and from the X3 flight controller):

- :class:`QuadrupedProxy`: a free-floating trunk with the profile's length and
  width on four compliant, actuated legs with sphere feet, driven by
  body-frame velocity servos in x, y and yaw and stepping in a crawl gait so
  that it climbs steps.  It feels the terrain: roll, pitch and height come
  from the foot contacts, not from a kinematic model.
- :class:`Quadrotor`: an X-configuration quadrotor with four thrust motors
  (first-order motor lag) whose yaw reaction torques have the right sign on
  the diagonal pairs, flown by a cascaded controller: a PI velocity loop at
  the control rate (50 Hz) commanding a geometric attitude loop (Lee et al.,
  SE(3)) at the physics rate (500 Hz).

Both accept an omnidirectional command (vx, vy, [vz], yaw rate) in the body
frame (x forward, y left, z up; m/s, rad/s); a unicycle command is (v, 0, ., w).
What each model leaves out is listed in docs/simulation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .scenes import MjData, MjModel

if TYPE_CHECKING:
    from ..robot import RobotProfile
    from .scenes import Scene

GRAVITY = 9.81  # [m/s^2]


@dataclass
class SimState:
    """Ground truth of the robot's base, world frame ENU.

    ``position`` (3,) [m]; ``quat`` (4,) w,x,y,z; ``rpy`` (3,) [rad] roll,
    pitch, yaw (ZYX); ``velocity_world`` (3,) [m/s]; ``velocity_body`` (3,)
    [m/s]; ``omega_body`` (3,) [rad/s].
    """

    t: float
    position: np.ndarray
    quat: np.ndarray
    rpy: np.ndarray
    velocity_world: np.ndarray
    velocity_body: np.ndarray
    omega_body: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        return quat_to_matrix(self.quat)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_rpy(r: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) [rad] of a rotation matrix."""
    (r00, _, _), (r10, _, _), (r20, r21, r22) = np.asarray(r).tolist()
    pitch = -math.asin(max(-1.0, min(1.0, r20)))
    roll = math.atan2(r21, r22)
    yaw = math.atan2(r10, r00)
    return np.array([roll, pitch, yaw])


def _cross(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> tuple[float, float, float]:
    """a x b on floats."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _rotation(quat: np.ndarray) -> tuple[float, float, float, float, float, float, float, float, float]:
    """R (row-major, 9 floats) of the quaternion ``quat`` (w, x, y, z), normalised on floats."""
    qw, qx, qy, qz = quat.tolist()
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw *= inv
    qx *= inv
    qy *= inv
    qz *= inv
    return (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
            2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
            2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy))


def _clamp_magnitude(v: float, limit: float) -> float:
    """min(|v|, limit) sign(v), with sign(0) = 0 (as numpy's)."""
    m = min(abs(v), limit)
    return m if v > 0 else -m if v < 0 else 0.0 * m


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2 * np.pi)


class SimRobot:
    """Common part: one free-joint base body named ``base``."""

    name = "robot"
    physics_dt = 0.002  # [s]

    def __init__(self) -> None:
        self.model: MjModel = None  # set by attach()
        self.data: MjData = None
        self.body_id = -1
        self.geom_ids: np.ndarray = np.zeros(0, dtype=np.int32)
        self.command = np.zeros(4)  # body frame: vx, vy, vz [m/s], yaw rate [rad/s]
        self.command_saturated = False  # the last set_command was clipped to the robot's limits
        self.saturated_commands = 0  # how many set_command calls were clipped

    # ----------------------------------------------------------------- MJCF
    def xml(self, position: np.ndarray, yaw: float) -> tuple[str, str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def attach(self, model: MjModel, data: MjData) -> None:
        import mujoco

        self.model, self.data = model, data
        self.body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
        root = self.body_id
        self.geom_ids = np.array([g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == root],
                                 dtype=np.int32)
        self.actuator_ids = np.arange(model.nu)
        self.qadr = model.jnt_qposadr[model.body_jntadr[root]]
        self.vadr = model.jnt_dofadr[model.body_jntadr[root]]

    def _base_motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position [m], unit quaternion w,x,y,z, R_WB (3,3), world velocity [m/s], body angular velocity
        [rad/s]) of the base, read from the free joint; R_WB from the quaternion in Python floats."""
        d = self.data
        a, v = self.qadr, self.vadr
        pos = d.qpos[a:a + 3].copy()
        quat = d.qpos[a + 3:a + 7].copy()
        quat /= math.sqrt(quat.dot(quat))
        w, x, y, z = quat.tolist()
        r = np.array([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                      2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                      2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]).reshape(3, 3)
        v_world = d.qvel[v:v + 3].copy()  # free joint: world-frame linear velocity
        omega = d.qvel[v + 3:v + 6].copy()  # free joint: body-frame angular velocity
        return pos, quat, r, v_world, omega

    def state(self) -> SimState:
        pos, quat, r, v_world, omega = self._base_motion()
        return SimState(t=float(self.data.time), position=pos, quat=quat, rpy=matrix_to_rpy(r), velocity_world=v_world,
                        velocity_body=r.T.dot(v_world), omega_body=omega)

    def set_command(self, vx: float, vy: float, vz: float, yaw_rate: float) -> None:
        """Body-frame velocity command: vx, vy, vz [m/s], yaw rate [rad/s]."""
        self.command = np.array([vx, vy, vz, yaw_rate], dtype=np.float64)

    def reference_offset(self) -> float:
        """[m] height of the base origin above the robot's reference point
        (the ground point below it for a walking robot, 0 for a drone)."""
        return 0.0

    def fallen(self) -> bool:
        """Whether the robot has fallen (the harness ends the run as "fell");
        the base class checks nothing: the harness's tilt limit applies."""
        return False

    def power(self) -> float:
        """[W] sum over actuators of |force * velocity| (the energy-proxy integrand)."""
        d = self.data
        return float(np.abs(d.actuator_force * d.actuator_velocity).sum())

    def advance(self, duration: float) -> float:  # pragma: no cover - abstract
        """Run physics (and the inner loops) for ``duration`` [s]; returns the
        energy proxy integral over that time [J]."""
        raise NotImplementedError


@dataclass
class QuadrupedConfig:
    """Quadruped proxy parameters.  Masses in kg, gains SI."""

    trunk_mass: float = 38.0  # [kg]
    trunk_height: float = 0.18  # [m] trunk box z extent
    stand_height: float = 0.45  # [m] trunk centre above flat ground when standing
    foot_radius: float = 0.05  # [m]
    foot_friction: float = 0.08  # Coulomb coefficient of the feet (low: the feet slide, servos give traction)
    leg_stiffness: float = 3000.0  # [N/m] leg position servo kp (the leg spring, preloaded to carry the weight)
    leg_damping: float = 180.0  # [N s/m] leg joint damping
    servo_gain_xy: float = 1500.0  # [N/(m/s)] body-frame x/y velocity servo
    servo_gain_yaw: float = 120.0  # [N m/(rad/s)] yaw-rate servo
    servo_force_limit: float = 300.0  # [N]
    servo_torque_limit: float = 120.0  # [N m]
    integral_gain: float = 3.0  # [1/s] integral action of the velocity servos (ctrl offset)
    gait: str = "reflex"  # "reflex": a foot swings when it stumbles on a riser; "crawl": periodic LF-RH-RF-LH too
    gait_period: float = 0.8  # [s] crawl cycle ("crawl" gait); each leg swings for a quarter of it
    swing_time: float = 0.45  # [s] duration of one reflex foot swing (raise 30%, hold 40%, lower 30%)
    step_height: float = 0.2  # [m] foot lift target in swing (the leg servo lag leaves ~0.16 m)
    moving_threshold: float = 0.03  # [m/s] (or rad/s) below this command the robot stands
    stumble_normal_z: float = 0.7  # a foot contact whose normal has |n_z| below this hits a riser: swing that foot now
    swing_speed_scale: float = 0.5  # the x/y velocity set-point is scaled by this while a stumbled foot swings
    # Stride compliance: each foot can give +-stride_range along the trunk's x on a spring, so a foot jammed
    # against a riser lets the trunk carry the swinging foot forward onto the step.
    stride_range: float = 0.15  # [m]
    stride_stiffness: float = 1200.0  # [N/m]
    stride_damping: float = 60.0  # [N s/m]
    # Balance (the locomotion controller's body-attitude control): roll/pitch torques pull the trunk's z axis
    # towards the normal of the plane through the stance feet, so lifting a foot does not tip the trunk.
    balance_stiffness: float = 600.0  # [N m/rad]
    balance_damping: float = 25.0  # [N m s/rad]
    balance_torque_limit: float = 150.0  # [N m]

    def validate(self) -> None:
        if self.gait not in ("reflex", "crawl"):
            raise ValueError(f"quadruped.gait must be 'reflex' or 'crawl', got {self.gait!r}")
        for name in ("trunk_mass", "stand_height", "foot_radius", "leg_stiffness", "servo_gain_xy",
                     "servo_gain_yaw", "gait_period", "swing_time"):
            if not getattr(self, name) > 0:
                raise ValueError(f"quadruped.{name} must be > 0, got {getattr(self, name)}")


class QuadrupedProxy(SimRobot):
    """Free-floating trunk (length x width from the profile) on 4 sprung legs.

    Actuators: 3 velocity servos on the trunk (body x, y, yaw), 4 leg position
    servos (vertical slide joints), preloaded so that each carries a quarter of
    the weight at zero compression, soft enough that a foot on a step tilts
    the trunk moderately.  A foot swings (one at a time) when it stumbles on
    a near-vertical face, read from its contact normals; the optional "crawl"
    gait also swings them periodically (LF, RH, RF, LH).
    """

    name = "quadruped"

    def __init__(self, profile: RobotProfile, config: QuadrupedConfig | None = None) -> None:
        super().__init__()
        self.profile = profile
        self.cfg = config or QuadrupedConfig()
        self._integral = [0.0, 0.0, 0.0]  # [m/s, m/s, rad/s] integral of the x, y, yaw velocity servo errors
        self._moving = False  # the last command exceeds moving_threshold
        self.cfg.validate()
        self._gait_phase = 0.0
        self._gait_amp = 0.0
        self._swing_leg = -1  # leg in a reflex swing, -1 if none
        self._swing_t = 0.0  # [s] time into that swing
        self.stumbles = 0  # number of stumble reflexes triggered
        self._last_swing = [-1.0] * 4  # [s] sim time each foot's last reflex swing began
        self._preload = 0.0

    def reference_offset(self) -> float:
        return self.cfg.stand_height

    def hip_positions(self) -> np.ndarray:
        hl, hw = 0.5 * self.profile.length - 0.1, 0.5 * self.profile.width - 0.05
        return np.array([[hl, hw], [-hl, -hw], [hl, -hw], [-hl, hw]])  # LF, RH, RF, LH (gait order)

    def xml(self, position: np.ndarray, yaw: float) -> tuple[str, str]:
        c = self.cfg
        hx, hy, hz = 0.5 * self.profile.length, 0.5 * self.profile.width, 0.5 * c.trunk_height
        leg_len = c.stand_height - hz - c.foot_radius  # preloaded: zero compression when standing
        total = c.trunk_mass + 4 * 1.1
        self._preload = (total - 4 * 1.1) * GRAVITY / 4 / c.leg_stiffness  # [m] servo target offset
        z0 = float(position[2]) + c.stand_height + 0.02
        q = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        legs = []
        for k, (x, y) in enumerate(self.hip_positions()):
            legs.append(f"""
      <body name="hip{k}" pos="{x:.4f} {y:.4f} {-hz:.4f}">
        <joint name="stride{k}" type="slide" axis="1 0 0" range="{-c.stride_range} {c.stride_range}"
               stiffness="{c.stride_stiffness}" damping="{c.stride_damping}"/>
        <geom type="sphere" size="0.03" mass="0.2" contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1"/>
        <body name="leg{k}">
          <joint name="leg{k}" type="slide" axis="0 0 1" range="-0.05 0.32" damping="{c.leg_damping}"/>
          <geom type="capsule" fromto="0 0 0 0 0 {-leg_len:.4f}" size="0.025" mass="0.6" contype="0"
                conaffinity="0" rgba="0.2 0.2 0.2 1"/>
          <geom name="foot{k}" type="sphere" pos="0 0 {-leg_len:.4f}" size="{c.foot_radius}" mass="0.3"
                priority="1" friction="{c.foot_friction} 0.005 0.0001" rgba="0.1 0.1 0.1 1"/>
        </body>
      </body>""")
        body = f"""
    <body name="base" pos="{position[0]:.4f} {position[1]:.4f} {z0:.4f}" quat="{q[0]:.6f} 0 0 {q[3]:.6f}">
      <freejoint name="base"/>
      <geom name="trunk" type="box" size="{hx:.4f} {hy:.4f} {hz:.4f}" mass="{c.trunk_mass}" rgba="0.85 0.6 0.1 1"/>
      <site name="imu" pos="0 0 0"/>{''.join(legs)}
    </body>"""
        act = [f'<velocity name="servo_x" site="imu" gear="1 0 0 0 0 0" kv="{c.servo_gain_xy}" '
               f'forcelimited="true" forcerange="{-c.servo_force_limit} {c.servo_force_limit}"/>',
               f'<velocity name="servo_y" site="imu" gear="0 1 0 0 0 0" kv="{c.servo_gain_xy}" '
               f'forcelimited="true" forcerange="{-c.servo_force_limit} {c.servo_force_limit}"/>',
               f'<velocity name="servo_yaw" site="imu" gear="0 0 0 0 0 1" kv="{c.servo_gain_yaw}" '
               f'forcelimited="true" forcerange="{-c.servo_torque_limit} {c.servo_torque_limit}"/>']
        act += [f'<position name="leg{k}" joint="leg{k}" kp="{c.leg_stiffness}"/>' for k in range(4)]
        lim = c.balance_torque_limit
        act += [f'<motor name="balance_{ax}" site="imu" gear="{g}" ctrllimited="true" ctrlrange="{-lim} {lim}"/>'
                for ax, g in (("roll", "0 0 0 1 0 0"), ("pitch", "0 0 0 0 1 0"))]
        act += [f'<velocity name="balance_damp_{ax}" site="imu" gear="{g}" kv="{c.balance_damping}"/>'
                for ax, g in (("roll", "0 0 0 1 0 0"), ("pitch", "0 0 0 0 1 0"))]
        return body, "<actuator>\n" + "\n".join(act) + "\n</actuator>"

    def set_command(self, vx: float, vy: float, vz: float, yaw_rate: float) -> None:
        super().set_command(vx, vy, 0.0, yaw_rate)

    def _update_control(self, dt: float) -> None:
        """The 10 ms low-level loop: velocity servos with integral action, leg lifts (gait, stumble
        reflex) and the balance torques, written into ``data.ctrl``."""
        d = self.data
        r = _rotation(d.qpos[self.qadr + 3:self.qadr + 7])
        vx, vy, vz, _, _, yaw_rate = d.qvel[self.vadr:self.vadr + 6].tolist()  # world linear, body angular
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
        servo = self._servo_targets(dt, r00 * vx + r10 * vy + r20 * vz, r01 * vx + r11 * vy + r21 * vz, yaw_rate)
        lifts = self._leg_lifts(dt)
        preload = self._preload
        e0, e1 = self._balance_error(r, lifts)
        k = self.cfg.balance_stiffness
        self.data.ctrl[0:9] = [*servo, lifts[0] - preload, lifts[1] - preload, lifts[2] - preload,
                               lifts[3] - preload, k * e0, k * e1]

    def _servo_targets(self, dt: float, vx: float, vy: float, yaw_rate: float) -> tuple[float, float, float]:
        """The x, y, yaw velocity servo set-points [m/s, m/s, rad/s]: the command (scaled down while a
        foot swings) plus the integral of its error against the measured body velocity ``vx, vy``
        [m/s] and ``yaw_rate`` [rad/s]; updates that integral and ``self._moving``."""
        c = self.cfg
        cx, cy, _, cw = self.command.tolist()
        thr = c.moving_threshold
        moving = abs(cx) > thr or abs(cy) > thr or abs(cw) > thr
        swinging = self._swing_leg >= 0
        if swinging:  # stepping up: push gently, or the jammed foot tips the trunk forward
            cx *= c.swing_speed_scale
            cy *= c.swing_speed_scale
        ix, iy, iw = self._integral
        ix += (cx - vx) * dt
        iy += (cy - vy) * dt
        iw += (cw - yaw_rate) * dt
        if moving:
            ix = min(max(ix, -0.4), 0.4)
            iy = min(max(iy, -0.4), 0.4)
            iw = min(max(iw, -0.6), 0.6)
        else:
            ix *= 0.9
            iy *= 0.9
            iw *= 0.9
        if swinging:
            ix = _clamp_magnitude(ix, 0.05)
            iy = _clamp_magnitude(iy, 0.05)
        self._integral = [ix, iy, iw]
        g = c.integral_gain
        self._moving = moving
        return cx + g * ix, cy + g * iy, cw + g * iw

    def _leg_lifts(self, dt: float) -> list[float]:
        """[m] lift of each leg (LF, RH, RF, LH): the optional crawl gait (amplitude fading in and out
        over ~0.25 s) and the stumble reflex, which swings a stance foot pushing against a
        near-vertical face (the direction of its contact force), one foot at a time."""
        c, d = self.cfg, self.data
        moving = self._moving
        target_amp = c.step_height if (moving and c.gait == "crawl") else 0.0
        rate = dt * c.step_height * 4
        self._gait_amp += min(max(target_amp - self._gait_amp, -rate), rate)
        self._gait_phase = (self._gait_phase + dt / c.gait_period) % 1.0
        lifts = [0.0, 0.0, 0.0, 0.0]
        if self._gait_amp > 0:
            for k in range(4):
                ph = (self._gait_phase - 0.25 * k) % 1.0
                lifts[k] = self._gait_amp * (math.sin(math.pi * ph / 0.25) ** 2 if ph < 0.25 else 0.0)
        if self._swing_leg >= 0:
            self._swing_t += dt
            if self._swing_t >= c.swing_time:
                self._swing_leg = -1
        if moving and self._swing_leg < 0:
            foot = self._riser_foot()
            if foot is not None:
                self._swing_leg, self._swing_t = foot, 0.0
                self._last_swing[foot] = float(d.time)
                self.stumbles += 1
                if c.gait == "crawl":  # re-phase the crawl so this leg is the swing leg
                    self._gait_phase = (0.25 * foot + 0.01) % 1.0
        if self._swing_leg >= 0:
            k = self._swing_leg
            tau = self._swing_t / c.swing_time
            shape = min(1.0, tau / 0.3, (1.0 - tau) / 0.3)
            lifts[k] = max(lifts[k], c.step_height * math.sin(0.5 * math.pi * max(shape, 0.0)) ** 2)
        return lifts

    def _balance_error(self, r: tuple[float, ...], lifts: list[float]) -> tuple[float, float]:
        """Body-frame x, y components [rad] of the rotation vector taking the trunk's z axis (column 2
        of R_WB, ``r`` row-major) to the normal of the plane through the stance feet (kept from the
        last tick when fewer than three feet stand)."""
        f = self.data.geom_xpos[self._feet_index].tolist()  # LF, RH, RF, LH
        stance = [k for k in range(4) if k != self._swing_leg and lifts[k] < 0.02]
        if len(stance) == 4:  # the diagonals span the feet's mean plane
            n = _cross(f[0][0] - f[1][0], f[0][1] - f[1][1], f[0][2] - f[1][2],
                       f[2][0] - f[3][0], f[2][1] - f[3][1], f[2][2] - f[3][2])
        elif len(stance) == 3:
            a, b, cc = f[stance[0]], f[stance[1]], f[stance[2]]
            n = _cross(b[0] - a[0], b[1] - a[1], b[2] - a[2], cc[0] - a[0], cc[1] - a[1], cc[2] - a[2])
        else:
            n = None
        if n is not None:
            norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
            if norm > 1e-9:
                if n[2] > 0:
                    self._feet_normal = (n[0] / norm, n[1] / norm, n[2] / norm)
                else:
                    self._feet_normal = (-n[0] / norm, -n[1] / norm, -n[2] / norm)
        nx, ny, nz = self._feet_normal
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
        cx, cy, cz = _cross(r02, r12, r22, nx, ny, nz)
        return r00 * cx + r10 * cy + r20 * cz, r01 * cx + r11 * cy + r21 * cz

    def _riser_foot(self) -> int | None:
        """Index of a foot touching a near-vertical surface (the one that swung longest ago), or None."""
        d = self.data
        n = d.ncon
        if n == 0:
            return None
        contact = d.contact
        normal_z = contact.frame[:n, 2].tolist()
        dist = contact.dist[:n].tolist()
        threshold = self.cfg.stumble_normal_z
        side = [i for i in range(n) if abs(normal_z[i]) < threshold and dist[i] <= 0.002]
        if not side:
            return None
        foot_of_geom = self._foot_of_geom
        g1 = contact.geom1[:n].tolist()
        g2 = contact.geom2[:n].tolist()
        jammed = sorted({k for i in side for k in (foot_of_geom[g1[i]], foot_of_geom[g2[i]]) if k >= 0})
        if not jammed:
            return None
        # the jammed foot that swung longest ago goes first, so no foot is starved
        return int(min(jammed, key=lambda k: self._last_swing[k]))

    def attach(self, model: MjModel, data: MjData) -> None:
        import mujoco

        super().attach(model, data)
        self.foot_geoms = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"foot{k}") for k in range(4)])
        foot_of_geom = [-1] * model.ngeom
        for k, g in enumerate(self.foot_geoms.tolist()):
            foot_of_geom[g] = k
        self._foot_of_geom = foot_of_geom  # foot index of each geom, -1 for the others
        first, step = int(self.foot_geoms[0]), int(self.foot_geoms[1] - self.foot_geoms[0])
        evenly = step > 0 and self.foot_geoms.tolist() == list(range(first, first + 4 * step, step))
        # the feet rows of data.geom_xpos: a strided slice (a view) when the ids are evenly spaced
        self._feet_index: Any = slice(first, first + 3 * step + 1, step) if evenly else self.foot_geoms
        self._feet_normal = (0.0, 0.0, 1.0)

    def advance(self, duration: float) -> float:
        """Physics for ``duration`` [s]; the servo set-points and the gait are
        refreshed every 10 ms (the low-level loop), the physics runs at 500 Hz."""
        import mujoco

        m, d = self.model, self.data
        inner = 0.01
        n_inner = max(1, round(duration / inner))
        h = m.opt.timestep
        sub = max(1, round(inner / h))
        energy = 0.0
        # the actuator forces and velocities change only in mj_step: one step's end power is the next's start
        p0 = self.power()
        for _ in range(n_inner):
            self._update_control(inner)
            mujoco.mj_step(m, d, sub)
            p1 = self.power()
            energy += 0.5 * (p0 + p1) * sub * h
            p0 = p1
        return energy


@dataclass
class QuadrotorConfig:
    """X-configuration quadrotor parameters (an X3-class 1.5 kg drone)."""

    mass: float = 1.5  # [kg] total
    arm_length: float = 0.17  # [m] centre to rotor
    rotor_radius: float = 0.065  # [m]
    max_thrust: float = 9.0  # [N] per rotor
    torque_coefficient: float = 0.016  # [m] yaw reaction torque per newton of thrust
    motor_time_constant: float = 0.02  # [s] first-order thrust lag
    # velocity loop (control rate): a_des = kp (v_cmd - v) + ki * integral
    velocity_kp: float = 3.0  # [1/s]
    velocity_ki: float = 1.0  # [1/s^2]
    max_tilt: float = math.radians(30.0)  # [rad]
    # geometric attitude loop (physics rate): M = -kR eR - kW eW + W x J W
    attitude_natural_frequency: float = 25.0  # [rad/s] roll/pitch
    yaw_natural_frequency: float = 8.0  # [rad/s]
    attitude_damping_ratio: float = 0.8


class Quadrotor(SimRobot):
    """X quadrotor: rotors FL, FR, RL, RR at (+-a, +-a) / sqrt(2).

    FR and RL spin counter-clockwise seen from above, so their drag reacts on
    the body as -k_m T about +z; FL and RR spin clockwise, reacting as +k_m T.
    A positive yaw moment therefore needs more thrust on FL and RR.
    """

    name = "quadrotor"
    ROTORS = (("FL", 1, 1, +1), ("FR", 1, -1, -1), ("RL", -1, 1, -1), ("RR", -1, -1, +1))

    def __init__(self, profile: RobotProfile, config: QuadrotorConfig | None = None) -> None:
        super().__init__()
        self.profile = profile
        self.cfg = config or QuadrotorConfig()
        a = self.cfg.arm_length / math.sqrt(2.0)
        km = self.cfg.torque_coefficient
        # rows: total thrust, roll moment Mx = sum y T, pitch moment My = -sum x T, yaw Mz = sum s km T
        self.allocation = np.array([
            [1.0] * 4,
            [sy * a for _, _, sy, _ in self.ROTORS],
            [-sx * a for _, sx, _, _ in self.ROTORS],
            [s * km for _, _, _, s in self.ROTORS],
        ])
        self.allocation_inv = np.linalg.inv(self.allocation)
        self._integral = np.zeros(3)
        self._yaw_des = 0.0
        self._acc_des = np.zeros(3)

    def xml(self, position: np.ndarray, yaw: float) -> tuple[str, str]:
        c = self.cfg
        a = c.arm_length / math.sqrt(2.0)
        hub = c.mass - 4 * 0.06 - 4 * 0.04
        q = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        parts = []
        for name, sx, sy, _ in self.ROTORS:
            x, y = sx * a, sy * a
            parts.append(f'<geom type="capsule" fromto="0 0 0 {x:.4f} {y:.4f} 0" size="0.012" mass="0.06" '
                         f'rgba="0.2 0.2 0.2 1"/>')
            parts.append(f'<geom name="rotor_{name}" type="cylinder" pos="{x:.4f} {y:.4f} 0.02" '
                         f'size="{c.rotor_radius} 0.005" mass="0.04" rgba="0.3 0.5 0.9 0.6"/>')
            parts.append(f'<site name="rotor_{name}" pos="{x:.4f} {y:.4f} 0.02"/>')
        body = f"""
    <body name="base" pos="{position[0]:.4f} {position[1]:.4f} {position[2]:.4f}" quat="{q[0]:.6f} 0 0 {q[3]:.6f}">
      <freejoint name="base"/>
      <geom name="hub" type="box" size="0.06 0.06 0.03" mass="{hub:.4f}" rgba="0.8 0.2 0.2 1"/>
      {chr(10).join('      ' + p for p in parts)}
    </body>"""
        km = c.torque_coefficient
        act = [f'<general name="thrust_{n}" site="rotor_{n}" gear="0 0 1 0 0 {s * km:.5f}" dyntype="filter" '
               f'dynprm="{c.motor_time_constant}" ctrllimited="true" ctrlrange="0 {c.max_thrust}"/>'
               for n, _, _, s in self.ROTORS]
        return body, "<actuator>\n" + "\n".join(act) + "\n</actuator>"

    def attach(self, model: MjModel, data: MjData) -> None:
        super().attach(model, data)
        self.mass = float(model.body_subtreemass[self.body_id])
        self.inertia = model.body_inertia[self.body_id].copy()  # principal, body frame (geoms are symmetric)
        c = self.cfg
        wn = np.array([c.attitude_natural_frequency, c.attitude_natural_frequency, c.yaw_natural_frequency])
        self.k_r = self.inertia * wn ** 2
        self.k_w = self.inertia * 2 * c.attitude_damping_ratio * wn
        self._gains = (tuple(self.k_r.tolist()), tuple(self.k_w.tolist()))
        self._inertia = tuple(self.inertia.tolist())
        self._allocation_rows = tuple(tuple(row) for row in self.allocation_inv.tolist())
        self._yaw_des = float(self.state().rpy[2])
        # hover thrust in the motor filters from the start
        hover = self.mass * GRAVITY / 4
        data.ctrl[:] = hover
        data.act[:] = hover

    def _velocity_loop(self, dt: float) -> None:
        """Outer loop (control rate): world-frame desired acceleration."""
        c = self.cfg
        s = self.state()
        yaw = s.rpy[2]
        cy, sy = math.cos(yaw), math.sin(yaw)
        vx, vy, vz, wz = self.command
        # The command is in the yaw-aligned body frame (level heading frame).
        v_cmd = np.array([cy * vx - sy * vy, sy * vx + cy * vy, vz])
        err = v_cmd - s.velocity_world
        self._integral = np.clip(self._integral + err * dt, -2.0, 2.0)
        acc = c.velocity_kp * err + c.velocity_ki * self._integral
        horiz = np.linalg.norm(acc[:2])
        max_h = GRAVITY * math.tan(c.max_tilt)
        if horiz > max_h:
            acc[:2] *= max_h / horiz
        self._acc_des = acc
        # yaw set-point integrates the yaw-rate command, kept within 0.5 rad of the yaw
        self._yaw_des = float(yaw + np.clip(wrap_angle(self._yaw_des + wz * dt - yaw), -0.5, 0.5))
        self._yaw_rate_des = float(wz)
        self._attitude_target = self._desired_attitude()

    def _desired_attitude(self) -> tuple[tuple[float, float, float], tuple[tuple[float, float, float], ...]]:
        """(f_des [N] world, R_d rows): the thrust vector and the attitude that the geometric loop
        tracks, fixed between two velocity-loop updates."""
        f_des = self.mass * (self._acc_des + np.array([0.0, 0.0, GRAVITY]))
        b3 = f_des / math.sqrt(f_des.dot(f_des))
        b1c = np.array([math.cos(self._yaw_des), math.sin(self._yaw_des), 0.0])
        b3x, b3y, b3z = b3.tolist()
        b1x, b1y, b1z = b1c.tolist()
        b2 = np.array(_cross(b3x, b3y, b3z, b1x, b1y, b1z))
        b2 /= math.sqrt(b2.dot(b2))
        b2x, b2y, b2z = b2.tolist()
        b1 = _cross(b2x, b2y, b2z, b3x, b3y, b3z)
        fx, fy, fz = f_des.tolist()
        return (fx, fy, fz), ((b1[0], b2x, b3x), (b1[1], b2y, b3y), (b1[2], b2z, b3z))

    def _attitude_loop(self) -> None:
        """Inner geometric attitude loop on SO(3) (physics rate): M = -k_R e_R - k_W e_W + W x J W
        towards the target of the last velocity-loop update, with e_R the vee map of
        (R_d^T R - R^T R_d) / 2 and W_d = R^T R_d (0, 0, yaw rate); allocated to the four rotors."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(self.data.qpos[self.qadr + 3:self.qadr + 7])
        wx, wy, wz = self.data.qvel[self.vadr + 3:self.vadr + 6].tolist()
        (f0, f1, f2), ((d00, d01, d02), (d10, d11, d12), (d20, d21, d22)) = self._attitude_target
        # the entries of M = R^T R_d that e_R (M^T - M antisymmetric part) and W_d (M's last column) use
        m21 = r02 * d01 + r12 * d11 + r22 * d21
        m12 = r01 * d02 + r11 * d12 + r21 * d22
        m20 = r02 * d00 + r12 * d10 + r22 * d20
        m02 = r00 * d02 + r10 * d12 + r20 * d22
        m01 = r00 * d01 + r10 * d11 + r20 * d21
        m10 = r01 * d00 + r11 * d10 + r21 * d20
        m22 = r02 * d02 + r12 * d12 + r22 * d22
        e_x, e_y, e_z = 0.5 * (m12 - m21), 0.5 * (m20 - m02), 0.5 * (m01 - m10)
        yaw_rate = self._yaw_rate_des
        jx, jy, jz = self._inertia
        gx, gy, gz = _cross(wx, wy, wz, jx * wx, jy * wy, jz * wz)
        (krx, kry, krz), (kwx, kwy, kwz) = self._gains
        wrench = (f0 * r02 + f1 * r12 + f2 * r22,  # total thrust [N] along the body z
                  -krx * e_x - kwx * (wx - m02 * yaw_rate) + gx,
                  -kry * e_y - kwy * (wy - m12 * yaw_rate) + gy,
                  -krz * e_z - kwz * (wz - m22 * yaw_rate) + gz)  # moment [N m]
        top = self.cfg.max_thrust
        self.data.ctrl[:] = [min(max(sum(c * u for c, u in zip(row, wrench)), 0.0), top)
                             for row in self._allocation_rows]

    def advance(self, duration: float) -> float:
        """Velocity loop once per call (at the control rate), then the attitude
        loop and physics at every physics step."""
        import mujoco

        m, d = self.model, self.data
        if not hasattr(self, "_yaw_rate_des"):
            self._yaw_rate_des = 0.0
        self._velocity_loop(duration)
        h = m.opt.timestep
        n = max(1, round(duration / h))
        energy = 0.0
        for _ in range(n):
            self._attitude_loop()
            mujoco.mj_step(m, d)
            energy += self.power() * h
        return energy


def make_robot(profile: RobotProfile, terrain: Any = None) -> SimRobot:
    """The simulation model for a profile: a quadrotor for an aerial profile,
    the Unitree Go2 with its trot controller for the ``"go2"`` profile (its
    ``terrain``, a :class:`mmnav.TerrainSurface` of the robot's map, gives the
    touchdown heights), the quadruped proxy otherwise."""
    if profile.aerial:
        return Quadrotor(profile)
    if profile.name == "go2":
        from .legged.go2 import Go2

        return Go2(profile, terrain=terrain)
    return QuadrupedProxy(profile)


def build_world(scene: Scene, robot: SimRobot, position: np.ndarray | None = None,
                yaw: float | None = None) -> tuple[MjModel, MjData]:
    """Compile ``scene`` with ``robot`` placed at ``position`` [m] (default the
    scene's start) and ``yaw`` [rad]; returns (model, data) with the robot attached."""
    import mujoco

    pos = np.asarray(scene.start if position is None else position, dtype=np.float64)
    body, act = robot.xml(pos, scene.start_heading if yaw is None else yaw)
    model = scene.compile(body, act, timestep=robot.physics_dt)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    robot.attach(model, data)
    return model, data

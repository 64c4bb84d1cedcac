"""The interpolated trajectory: closed-loop rollout of the pure pursuit on the
kinematic models (paper Sec. 2.3, Eqs. 8-13), and its export formats.

``rollout(path, robot)`` steps :class:`mmnav.MultiModelPurePursuit` at a
fixed ``dt`` and integrates the commanded body twist, p' = R_RW v_body
(Eqs. 8-10 for the unicycle, Eqs. 11-13 for the omnidirectional model; with
zero roll and pitch this is exactly the paper's planar form).  On the
ground, z, roll and pitch come from the terrain (the surface normals of the
traversability graph) when given, else z from the path and zero roll/pitch;
an aerial robot integrates z and keeps roll = pitch = 0.

Export formats (CSV, JSON, ``nav_msgs/Path``, ``geometry_msgs/Twist``
stream, a ROS 2 bag of both, Quad-SDK ``quad_msgs/RobotPlan``) are specified in
``docs/trajectory_formats.md``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from ._core import TerrainGround
from ._config import finite_number
from .controller import ControllerConfig, MultiModelPurePursuit, PathLike, ReferencePath, RobotState, wrap_angle
from .robot import RobotProfile

#: Quad-SDK phase label for a walking (non-leaping) plan segment (global_body_planner ``Phase``).
QUAD_SDK_CONNECT = 0
QUAD_SDK_PLAN_DT = 0.03  # [s] spacing of Quad-SDK global body plan states

_G = 9.80665  # [m/s^2] standard gravity


# --------------------------------------------------------------------------- terrain
class TerrainSurface:
    """Ground height and normal under the robot, from graph vertices and normals.

    ``positions`` float64 (V, 3) [m] surface points (e.g. ``TraversabilityGraph.positions``),
    ``normals`` float64 (V, 3) surface normals (flipped to point up).  A query
    takes the nearest vertex in 3D to pick the level (a 2D grid hash over x, y
    holds every level, so a bridge and the passage under it stay apart).  The
    height and normal are then the tangent planes of the vertices within one
    ``cell_size`` (horizontally) on that level, blended with the weight
    (1 - d²/cell²)²: continuous in (x, y), exact on a plane.  A vertex is on
    the level when its plane at (x, y) is within ``level_gap`` [m] of the
    nearest vertex's.  ``cell_size`` [m]: the hash cell and blend radius;
    default sqrt(xy bounding-box area / V) (:meth:`from_any` takes a graph's
    ``resolution``).  The query runs in the C++ core
    (``mmnav._core.TerrainGround``, the arithmetic of the Python query it
    replaced, kept as the reference in ``tests/python/test_controller_kernels.py``).
    """

    def __init__(self, positions: Any, normals: Any, cell_size: Optional[float] = None,
                 level_gap: float = 0.25, blend_cells: int = 2) -> None:
        p = np.asarray(positions, dtype=np.float64)
        nrm = np.asarray(normals, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
            raise ValueError(f"terrain.positions must be a float64 array of shape (V, 3), V >= 1, got shape {p.shape}")
        if nrm.shape != p.shape:
            raise ValueError(f"terrain.normals must have the shape of terrain.positions {p.shape}, got {nrm.shape}")
        if not (np.isfinite(p).all() and np.isfinite(nrm).all()):
            raise ValueError("terrain.positions and terrain.normals must be finite, got NaN or Inf")
        norm = np.linalg.norm(nrm, axis=1)
        if not (norm > 0).all():
            raise ValueError("terrain.normals must be non-zero vectors")
        nrm = nrm / norm[:, None]
        nrm = np.where(nrm[:, 2:3] < 0, -nrm, nrm)
        if cell_size is None:
            ext = np.ptp(p[:, :2], axis=0)
            area = max(float(ext[0] * ext[1]), 1e-6)
            cell_size = max(math.sqrt(area / p.shape[0]), 1e-3)
        cell = finite_number("terrain.cell_size", cell_size)
        if cell <= 0:
            raise ValueError(f"terrain.cell_size must be > 0 [m], got {cell}")
        gap = finite_number("terrain.level_gap", level_gap)
        if gap <= 0:
            raise ValueError(f"terrain.level_gap must be > 0 [m], got {gap}")
        if isinstance(blend_cells, bool) or not isinstance(blend_cells, int) or not 1 <= blend_cells <= 4:
            raise ValueError(f"terrain.blend_cells must be an integer in [1, 4], got {blend_cells!r}")
        self.cell = cell
        self.level_gap = gap
        self.blend_radius = blend_cells * cell
        self._kernel = TerrainGround(np.ascontiguousarray(p), np.ascontiguousarray(nrm), cell, gap, blend_cells)

    @classmethod
    def from_any(cls, terrain: Any) -> TerrainSurface:
        """Accept a ``TerrainSurface`` or any object with ``.positions`` and ``.normals``."""
        if isinstance(terrain, TerrainSurface):
            return terrain
        if not (hasattr(terrain, "positions") and hasattr(terrain, "normals")):
            raise ValueError(f"terrain must have .positions (V,3) and .normals (V,3), got {type(terrain).__name__}")
        return cls(terrain.positions, terrain.normals, cell_size=getattr(terrain, "resolution", None))

    def nearest(self, x: float, y: float, z: float) -> int:
        """Index of the vertex nearest (3D) to (x, y, z) [m] (the C++ kernel
        ``mmnav._core.TerrainGround``)."""
        return self._kernel.nearest(x, y, z)

    def ground(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """(z_ground [m], nx, ny, nz) at (x, y); ``z`` [m] picks the level (the C++ kernel
        ``mmnav._core.TerrainGround``)."""
        return self._kernel.ground(x, y, z)


def roll_pitch_from_normal(nx: float, ny: float, nz: float, yaw: float) -> tuple[float, float]:
    """ZYX roll, pitch [rad] that put the body z axis on the unit normal n at heading ``yaw``.

    With R = Rz(ψ) Ry(θ) Rx(φ), R e_z = Rz(ψ) (sinθ cosφ, -sinφ, cosθ cosφ);
    so with n' = Rz(-ψ) n: θ = atan2(n'_x, n'_z), φ = atan2(-n'_y, hypot(n'_x, n'_z)).
    """
    c = math.cos(yaw)
    s = math.sin(yaw)
    npx = c * nx + s * ny
    npy = -s * nx + c * ny
    pitch = math.atan2(npx, nz)
    roll = math.atan2(-npy, math.hypot(npx, nz))
    return roll, pitch


def rpy_to_quaternion(roll: Any, pitch: Any, yaw: Any) -> np.ndarray:
    """ZYX Euler angles [rad] -> unit quaternions (..., 4) ordered (x, y, z, w) as in ROS."""
    hr, hp, hy = np.asarray(roll) * 0.5, np.asarray(pitch) * 0.5, np.asarray(yaw) * 0.5
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)


def euler_rates_to_world_angular_velocity(roll: Any, pitch: Any, yaw: Any, droll: Any, dpitch: Any,
                                          dyaw: Any) -> np.ndarray:
    """World-frame angular velocity (..., 3) [rad/s] from ZYX Euler angles and their rates."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    return np.stack([cy * cp * droll - sy * dpitch,
                     sy * cp * droll + cy * dpitch,
                     dyaw - sp * droll], axis=-1)


# --------------------------------------------------------------------------- trajectory
def _stamp(t: float, ros_version: int) -> dict[str, int]:
    sec = int(math.floor(t))
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return {"secs": sec, "nsecs": nsec} if ros_version == 1 else {"sec": sec, "nanosec": nsec}


def _header(t: float, frame_id: str, ros_version: int, seq: int = 0) -> dict[str, Any]:
    h: dict[str, Any] = {"stamp": _stamp(t, ros_version), "frame_id": frame_id}
    if ros_version == 1:
        h = {"seq": seq, **h}
    return h


def _xyz(v: Any) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


CSV_COLUMNS = ("t", "x", "y", "z", "roll", "pitch", "yaw", "vx_body", "vy_body", "vz_body", "yaw_rate",
               "vx_world", "vy_world", "vz_world", "model", "e_x", "e_y", "e_z", "d", "delta_psi", "z_disp",
               "lookahead_x", "lookahead_y", "lookahead_z", "progress", "goal_phase")


@dataclass
class Trajectory:
    """A time-stamped closed-loop trajectory (one row per control step).

    All arrays are float64 unless noted; T rows; world frame ENU; SI units.
    ``t`` (T,) [s]; ``position`` (T, 3) [m]; ``roll``, ``pitch``, ``yaw`` (T,)
    [rad] ZYX of R_RW, yaw in (-π, π]; ``body_velocity`` (T, 3) [m/s] the
    commanded body twist applied over [t_k, t_k + dt); ``yaw_rate`` (T,)
    [rad/s]; ``world_velocity`` (T, 3) [m/s] (p_{k+1} - p_k) / dt, zero on
    the last row; ``model`` (T,) str, the active model; ``error`` (T, 3) [m]
    e_R (Eq. 14); ``d`` [m], ``delta_psi`` [rad], ``z_disp`` [m] (T,)
    (Eqs. 15-17); ``lookahead`` (T, 3) [m]; ``progress`` (T,) [m] arc length
    of the projection; ``goal_phase`` (T,) bool.  ``status`` is
    ``"goal_reached"`` or ``"timeout"``.
    """

    t: np.ndarray
    position: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    body_velocity: np.ndarray
    yaw_rate: np.ndarray
    world_velocity: np.ndarray
    model: np.ndarray
    error: np.ndarray
    d: np.ndarray
    delta_psi: np.ndarray
    z_disp: np.ndarray
    lookahead: np.ndarray
    progress: np.ndarray
    goal_phase: np.ndarray
    status: str
    dt: float
    path_length: float
    robot_name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def reached(self) -> bool:
        """True when the rollout ended at the goal (position and heading)."""
        return self.status == "goal_reached"

    @property
    def duration(self) -> float:
        """[s] time of the last row."""
        return float(self.t[-1])

    @property
    def switches(self) -> int:
        """Number of model changes between consecutive rows."""
        return int(np.count_nonzero(self.model[1:] != self.model[:-1]))

    @property
    def orientation(self) -> np.ndarray:
        """(T, 4) unit quaternions (x, y, z, w) of R_RW."""
        return rpy_to_quaternion(self.roll, self.pitch, self.yaw)

    # ------------------------------------------------------------------ tables
    def rows(self) -> list[list[Any]]:
        """Rows in the order of :data:`CSV_COLUMNS`."""
        num = np.column_stack([self.t, self.position, self.roll, self.pitch, self.yaw, self.body_velocity,
                               self.yaw_rate, self.world_velocity]).tolist()
        rest = np.column_stack([self.error, self.d, self.delta_psi, self.z_disp, self.lookahead,
                                self.progress]).tolist()
        models = self.model.tolist()
        goal = self.goal_phase.astype(int).tolist()
        return [a + [m] + b + [g] for a, m, b, g in zip(num, models, rest, goal)]

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write one row per step with the header :data:`CSV_COLUMNS` (SI units, radians)."""
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(CSV_COLUMNS)
            for r in self.rows():
                w.writerow([repr(v) if isinstance(v, float) else v for v in r])

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict of every field (arrays as nested lists)."""
        out: dict[str, Any] = {
            "format": "mmnav.trajectory/1",
            "frame": "world ENU (REP-103), SI units, radians",
            "status": self.status,
            "dt": self.dt,
            "path_length": self.path_length,
            "robot": self.robot_name,
            "meta": self.meta,
        }
        for name in ("t", "position", "roll", "pitch", "yaw", "body_velocity", "yaw_rate", "world_velocity",
                     "error", "d", "delta_psi", "z_disp", "lookahead", "progress"):
            out[name] = getattr(self, name).tolist()
        out["model"] = self.model.tolist()
        out["goal_phase"] = self.goal_phase.tolist()
        return out

    def to_json(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`to_dict` as JSON."""
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(self.to_dict(), fh)

    # ------------------------------------------------------------------ ROS shapes
    def to_nav_path(self, frame_id: str = "map", stamp: float = 0.0, ros_version: int = 2) -> dict[str, Any]:
        """A ``nav_msgs/Path``-shaped dict: header + one ``PoseStamped`` per row.

        ``stamp`` [s] is the time of row 0; row k is stamped ``stamp + t[k]``.
        ``ros_version`` 1 gives ``{secs, nsecs}`` stamps and ``seq``; 2 gives
        ``{sec, nanosec}``.
        """
        _check_ros(ros_version)
        q = self.orientation
        poses = []
        for k in range(len(self)):
            poses.append({
                "header": _header(stamp + float(self.t[k]), frame_id, ros_version, k),
                "pose": {"position": _xyz(self.position[k]),
                         "orientation": {"x": float(q[k, 0]), "y": float(q[k, 1]), "z": float(q[k, 2]),
                                         "w": float(q[k, 3])}},
            })
        return {"header": _header(stamp, frame_id, ros_version), "poses": poses}

    def to_twist_stream(self, frame_id: str = "base_link", stamp: float = 0.0,
                        ros_version: int = 2) -> list[dict[str, Any]]:
        """The commands as ``geometry_msgs/TwistStamped``-shaped dicts, one per step.

        ``["twist"]`` is the ``geometry_msgs/Twist`` to publish on ``cmd_vel``
        at ``header.stamp``: body-frame ``linear`` (unicycle: x = u, y = z = 0;
        omni: (vx, vy, vz)) [m/s] and ``angular.z`` = yaw rate [rad/s].
        """
        _check_ros(ros_version)
        out = []
        for k in range(len(self)):
            out.append({
                "header": _header(stamp + float(self.t[k]), frame_id, ros_version, k),
                "twist": {"linear": _xyz(self.body_velocity[k]),
                          "angular": {"x": 0.0, "y": 0.0, "z": float(self.yaw_rate[k])}},
            })
        return out

    def to_rosbag(self, path: str | os.PathLike[str], *, frame_id: str = "map", base_frame_id: str = "base_link",
                  stamp: float = 0.0) -> None:
        """Write a ROS 2 bag: ``/mmnav/path`` and ``/mmnav/cmd_vel`` (needs the ``rosbags`` package).

        ``/mmnav/path``: one ``nav_msgs/msg/Path`` (:meth:`to_nav_path`, poses
        in ``frame_id``) recorded at ``stamp`` [s].  ``/mmnav/cmd_vel``: one
        ``geometry_msgs/msg/TwistStamped`` per row (:meth:`to_twist_stream`,
        body-frame twist in ``base_frame_id``), recorded and stamped at
        ``stamp + t[k]``.  ``path`` ending in ``.mcap`` gives a single MCAP
        file; any other path a bag folder (metadata.yaml, sqlite3 storage,
        bag format version 8).  Raises ``ValueError`` if ``path`` exists or
        its directory does not.
        """
        stamp = finite_number("stamp", stamp)
        if stamp < 0:
            raise ValueError(f"stamp must be >= 0 [s], got {stamp}")
        p = os.fspath(path)
        if os.path.lexists(p):
            raise ValueError(f"rosbag '{p}' exists already; choose a new path")
        parent = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(parent):
            raise ValueError(f"rosbag '{p}' cannot be written: directory '{parent}' does not exist")
        try:
            from rosbags.rosbag2 import StoragePlugin, Writer
            from rosbags.typesys import Stores, get_typestore
        except ImportError:
            raise ValueError("Trajectory.to_rosbag needs the 'rosbags' package: pip install rosbags") from None
        store = get_typestore(Stores.ROS2_HUMBLE)
        path_msg = _ros2_message(store, "nav_msgs/msg/Path", self.to_nav_path(frame_id, stamp, ros_version=2))
        twists = [_ros2_message(store, "geometry_msgs/msg/TwistStamped", d)
                  for d in self.to_twist_stream(base_frame_id, stamp, ros_version=2)]
        if not p.lower().endswith(".mcap"):
            _write_ros2_bag(Writer, StoragePlugin.SQLITE3, store, p, stamp, path_msg, twists, self.t)
            return
        tmp = tempfile.mkdtemp(prefix=".mmnav-bag-", dir=parent)
        try:
            folder = os.path.join(tmp, "bag")
            _write_ros2_bag(Writer, StoragePlugin.MCAP, store, folder, stamp, path_msg, twists, self.t)
            os.replace(os.path.join(folder, "bag.mcap"), p)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def resample(self, dt: float) -> dict[str, np.ndarray]:
        """Poses and world-frame twists at even spacing ``dt`` [s] (linear interpolation).

        Returns ``t`` (N,), ``position`` (N, 3), ``roll``, ``pitch``, ``yaw``
        (N,), ``linear`` (N, 3) [m/s] and ``angular`` (N, 3) [rad/s], both in
        the world frame, by central differences of the resampled poses.
        """
        dt = finite_number("dt", dt)
        if dt <= 0:
            raise ValueError(f"dt must be > 0 [s], got {dt}")
        n = int(math.floor(self.duration / dt + 1e-9)) + 1
        tt = np.arange(n) * dt
        pos = np.column_stack([np.interp(tt, self.t, self.position[:, i]) for i in range(3)])
        roll = np.interp(tt, self.t, self.roll)
        pitch = np.interp(tt, self.t, self.pitch)
        yaw_u = np.interp(tt, self.t, np.unwrap(self.yaw))
        if n >= 2:
            lin = np.gradient(pos, dt, axis=0)
            dr, dp, dy = (np.gradient(a, dt) for a in (roll, pitch, yaw_u))
        else:
            lin = np.zeros((1, 3))
            dr = dp = dy = np.zeros(1)
        ang = euler_rates_to_world_angular_velocity(roll, pitch, yaw_u, dr, dp, dy)
        yaw = np.array([wrap_angle(a) for a in yaw_u.tolist()])
        return {"t": tt, "position": pos, "roll": roll, "pitch": pitch, "yaw": yaw, "linear": lin, "angular": ang}

    def to_quad_sdk_plan(self, frame_id: str = "map", stamp: float = 0.0, dt: float = QUAD_SDK_PLAN_DT,
                         body_height: float = 0.0, mass: float = 0.0, ros_version: int = 1) -> dict[str, Any]:
        """A ``quad_msgs/RobotPlan``-shaped dict, laid out like Quad-SDK's global body plan.

        States are evenly spaced at ``dt`` (0.03 s, Quad-SDK's body plan
        spacing); each carries ``body`` (a ``quad_msgs/BodyState``: pose, and
        a twist in the world frame, as Quad-SDK's planners fill it); every
        ``primitive_ids`` entry is CONNECT (0), i.e. walking, no leap.
        ``body_height`` [m] is added to z (the trajectory follows the ground
        surface; Quad-SDK plans the body at its nominal height).  ``grfs``
        carry the static support force (0, 0, mass g) [N] at the body
        position (zero when ``mass`` [kg] is 0, the default: mmnav plans
        kinematics only).  See ``docs/trajectory_formats.md``.
        """
        _check_ros(ros_version)
        body_height = finite_number("body_height", body_height)
        mass = finite_number("mass", mass)
        if mass < 0:
            raise ValueError(f"mass must be >= 0 [kg], got {mass}")
        r = self.resample(dt)
        q = rpy_to_quaternion(r["roll"], r["pitch"], r["yaw"])
        pos = r["position"].copy()
        pos[:, 2] += body_height
        states, grfs = [], []
        for k in range(pos.shape[0]):
            h = _header(stamp + float(r["t"][k]), frame_id, ros_version, k)
            body = {
                "header": h,
                "traj_index": k,
                "pose": {"position": _xyz(pos[k]),
                         "orientation": {"x": float(q[k, 0]), "y": float(q[k, 1]), "z": float(q[k, 2]),
                                         "w": float(q[k, 3])}},
                "twist": {"linear": _xyz(r["linear"][k]), "angular": _xyz(r["angular"][k])},
            }
            states.append({"header": h, "traj_index": k, "body": body})
            grfs.append({"header": h, "vectors": [{"x": 0.0, "y": 0.0, "z": mass * _G}],
                         "points": [_xyz(pos[k])], "contact_states": [True]})
        return {
            "header": _header(stamp, frame_id, ros_version),
            "global_plan_timestamp": _stamp(stamp, ros_version),
            "state_timestamp": _stamp(stamp, ros_version),
            "states": states,
            "grfs": grfs,
            "plan_indices": list(range(len(states))),
            "primitive_ids": [QUAD_SDK_CONNECT] * len(states),
            "compute_time": 0.0,
        }


def _ros2_message(store: Any, msgtype: str, value: Any) -> Any:
    """A rosbags message object of ``msgtype`` from a dict with its field names (nested dicts, lists)."""
    from rosbags.interfaces import Nodetype

    kwargs = {}
    for name, (kind, spec) in store.fielddefs[msgtype][1]:
        v = value[name]
        if kind == Nodetype.NAME:
            kwargs[name] = _ros2_message(store, spec, v)
        elif kind == Nodetype.SEQUENCE and spec[0][0] == Nodetype.NAME:
            kwargs[name] = [_ros2_message(store, spec[0][1], x) for x in v]
        else:
            kwargs[name] = v
    return store.types[msgtype](**kwargs)


def _write_ros2_bag(writer_cls: Any, storage: Any, store: Any, path: str, stamp: float, path_msg: Any,
                    twists: list[Any], t: np.ndarray) -> None:
    """The bag of :meth:`Trajectory.to_rosbag`; record times [ns] are the header stamps."""
    with writer_cls(path, version=8, storage_plugin=storage) as w:
        c_path = w.add_connection("/mmnav/path", "nav_msgs/msg/Path", typestore=store)
        c_cmd = w.add_connection("/mmnav/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=store)
        w.write(c_path, _ns(path_msg.header.stamp), store.serialize_cdr(path_msg, "nav_msgs/msg/Path"))
        for msg in twists:
            w.write(c_cmd, _ns(msg.header.stamp), store.serialize_cdr(msg, "geometry_msgs/msg/TwistStamped"))


def _ns(time_msg: Any) -> int:
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def _check_ros(v: int) -> None:
    if v not in (1, 2):
        raise ValueError(f"ros_version must be 1 or 2, got {v!r}")


# --------------------------------------------------------------------------- rollout
class _PathHeight:
    """Path z under (x, y) [m]: a horizontal projection on the path, forward from a given
    projection, and z interpolated on the segment found.

    Vertical segments (a step in z) have no horizontal extent and are
    skipped, so z changes where the robot comes within ``snap`` [m]
    (horizontally) of the step.
    """

    __slots__ = ("_x", "_y", "_z", "_arc_length", "_length", "_horizontal_length", "_direction_x", "_direction_y",
                 "_direction_z", "_count")

    def __init__(self, ref: ReferencePath) -> None:
        self._x, self._y, self._z = ref.merged_x, ref.merged_y, ref.merged_z
        self._arc_length = ref.merged_arc_length
        self._length = ref.segment_length
        self._horizontal_length = ref.segment_horizontal_length
        self._direction_x, self._direction_y, self._direction_z = ref.direction_x, ref.direction_y, ref.direction_z
        self._count = ref.segment_count

    def z_under(self, x: float, y: float, segment: int, progress: float, window: float, snap: float) -> float:
        """[m] path z under (x, y), searching from (``segment``, arc length ``progress`` [m]) over the
        segments that start within ``window`` [m] of arc length ahead."""
        n = self._count
        if n == 0:
            return self._z[0]
        j = segment
        px, py, pz, S, H = self._x, self._y, self._z, self._arc_length, self._horizontal_length
        ux, uy, uz, L = self._direction_x, self._direction_y, self._direction_z, self._length
        best = math.inf
        bj, btau = j, progress - S[j]
        s_lim = progress + window
        while j < n and S[j] <= s_lim:
            hj = H[j]
            if hj > 1e-9:
                lj = L[j]
                k2 = (lj / hj) ** 2  # horizontal run -> 3D arc length, squared with the projection
                tau = ((x - px[j]) * ux[j] + (y - py[j]) * uy[j]) * k2
                lo = progress - S[j]
                if lo < 0.0:
                    lo = 0.0
                if tau < lo:
                    tau = lo
                elif tau > lj:
                    tau = lj
                qx = px[j] + tau * ux[j] - x
                qy = py[j] + tau * uy[j] - y
                dd = qx * qx + qy * qy
                if dd < best:
                    best = dd
                    bj = j
                    btau = tau
            j += 1
        if best == math.inf:  # only vertical segments ahead in the window: the top of that run
            return pz[self._end_of_vertical_run(segment)]
        if bj + 1 < n and H[bj + 1] <= 1e-9 and (L[bj] - btau) * H[bj] <= snap * L[bj]:
            # within ``snap`` [m] (horizontal) of the end of a segment followed by a vertical step:
            # the robot is at the step, so on top of it (else a step at the goal is never reached)
            return pz[self._end_of_vertical_run(bj + 1)]
        return pz[bj] + btau * uz[bj]

    def _end_of_vertical_run(self, k: int) -> int:
        """The first merged point at or after ``k`` that starts a non-vertical segment (or the last point)."""
        H = self._horizontal_length
        while k < self._count and H[k] <= 1e-9:
            k += 1
        return k


#: Largest number of control steps one rollout may log (~11 h at 50 Hz; the log takes ~1.5 GB).
MAX_ROLLOUT_STEPS = 2_000_000


def rollout(path_or_plan: PathLike, robot: RobotProfile, *, config: Optional[ControllerConfig] = None,
            dt: float = 0.02, terrain: Any = None, max_time: Optional[float] = None,
            initial_state: Optional[RobotState] = None, goal_heading: Optional[float] = None) -> Trajectory:
    """Close the loop of the pure pursuit on the kinematic models (Eqs. 8-13).

    ``path_or_plan``: (K, 3) float64 [m], a plan-like object with ``.path``
    (``.headings`` (K,) [rad] optional), or a ``ReferencePath``.  ``robot``:
    ``RobotProfile``.  ``dt`` [s] control period (50 Hz default).
    ``terrain``: optional object with ``.positions`` (V, 3) and ``.normals``
    (V, 3) (a ``TraversabilityGraph``) or a :class:`TerrainSurface`; ground
    robots then take z, roll and pitch from it.  ``max_time`` [s] default
    3 L / u_max + 30 s.  ``initial_state`` default: at the first path point,
    heading = first planned heading, else the first segment's direction.
    ``goal_heading`` [rad]: the heading to end at, turning in place at the
    goal; None takes the plan's ``.goal_heading`` (unless its
    ``.goal_heading_mode`` is ``"ignore"``), else the last planned heading
    (``docs/controller.md``, step 4).  Deterministic: same inputs, same trajectory.
    """
    dt = finite_number("dt", dt)
    if dt <= 0:
        raise ValueError(f"dt must be > 0 [s], got {dt}")
    ctrl = MultiModelPurePursuit(robot, config)
    ref = ReferencePath.from_any(path_or_plan, goal_heading=goal_heading)
    ctrl.set_path(ref)
    max_time = _time_limit(max_time, ref.length, ctrl.speed_bound, dt)
    surf = TerrainSurface.from_any(terrain) if terrain is not None and not robot.aerial else None
    height = _PathHeight(ref)
    pose = _initial_pose(ref, ctrl, bool(robot.aerial), surf, height, initial_state)
    log, models, status = _close_loop(ctrl, ref, bool(robot.aerial), surf, height, pose, dt, max_time)
    a = np.array(log, dtype=np.float64)
    pos = a[:, 1:4]
    wv = np.zeros_like(pos)
    if pos.shape[0] > 1:
        wv[:-1] = np.diff(pos, axis=0) / dt
    return Trajectory(
        t=a[:, 0].copy(), position=np.ascontiguousarray(pos), roll=a[:, 4].copy(), pitch=a[:, 5].copy(),
        yaw=a[:, 6].copy(), body_velocity=np.ascontiguousarray(a[:, 7:10]), yaw_rate=a[:, 10].copy(),
        world_velocity=wv, model=np.array(models, dtype="<U8"), error=np.ascontiguousarray(a[:, 11:14]),
        d=a[:, 14].copy(), delta_psi=a[:, 15].copy(), z_disp=a[:, 16].copy(),
        lookahead=np.ascontiguousarray(a[:, 17:20]), progress=a[:, 20].copy(), goal_phase=a[:, 21] > 0.5,
        status=status, dt=dt, path_length=ref.length, robot_name=robot.name,
        meta={"models": list(ctrl.models), "controller": _config_dict(ctrl.config),
              "terrain": surf is not None, "goal_heading": ref.goal_heading},
    )


def _time_limit(max_time: Optional[float], length: float, speed_bound: float, dt: float) -> float:
    """[s] ``max_time`` checked, by default 3 ``length`` [m] / ``speed_bound`` [m/s] + 30 s."""
    if max_time is None:
        max_time = 3.0 * length / speed_bound + 30.0
    max_time = finite_number("max_time", max_time)
    if max_time <= 0:
        raise ValueError(f"max_time must be > 0 [s], got {max_time}")
    if max_time / dt > MAX_ROLLOUT_STEPS:  # the log would exhaust memory long before the loop ends
        raise ValueError(f"max_time / dt must be <= {MAX_ROLLOUT_STEPS} steps, got {max_time:g} s / {dt:g} s "
                         f"= {max_time / dt:.3g}; raise dt or lower max_time")
    return max_time


def _initial_pose(ref: ReferencePath, ctrl: MultiModelPurePursuit, aerial: bool, surf: Optional[TerrainSurface],
                  height: _PathHeight, initial_state: Optional[RobotState]) -> tuple[float, ...]:
    """Start pose (x, y, z [m], roll, pitch, yaw [rad]): ``initial_state``, else the first path point
    facing the first planned heading, else the first segment's direction.  A ground robot's z
    (and, on terrain, roll and pitch) then comes from the terrain, else from the path."""
    if initial_state is not None:
        x, y, z = (float(v) for v in initial_state.position)
        roll, pitch, yaw = float(initial_state.roll), float(initial_state.pitch), float(initial_state.yaw)
        ctrl.check_state(x, y, z, roll, pitch, yaw, 0.0)
    else:
        x, y, z = ref.merged_x[0], ref.merged_y[0], ref.merged_z[0]
        roll = pitch = 0.0
        if ref.headings is not None:
            yaw = float(ref.headings[0])
        else:
            yaw = next((a for a in ref.segment_heading if a is not None), 0.0)
    yaw = wrap_angle(yaw)
    if not aerial:
        if surf is not None:
            z, nx, ny, nz = surf.ground(x, y, z)
            roll, pitch = roll_pitch_from_normal(nx, ny, nz, yaw)
        elif not ref.constant_z:
            z = height.z_under(x, y, 0, 0.0, math.inf, 0.5 * ctrl.goal_tolerance)  # first call: the whole path
        else:
            z = ref.merged_z[0]
    return x, y, z, roll, pitch, yaw


def _close_loop(ctrl: MultiModelPurePursuit, ref: ReferencePath, aerial: bool, surf: Optional[TerrainSurface],
                height: _PathHeight, pose: tuple[float, ...], dt: float,
                max_time: float) -> tuple[list[tuple[float, ...]], list[str], str]:
    """Step the controller and integrate p' = R_RW v_body, ψ' = ω (explicit Euler, ``dt`` [s]) until
    the goal is reached or ``max_time`` [s].  Returns the logged rows (in :func:`rollout`'s column
    order), the model of each row, and the status."""
    x, y, z, roll, pitch, yaw = pose
    flat = ref.constant_z
    z_flat = ref.merged_z[0]
    zwin = ctrl.search_window + 5.0 * ctrl.speed_bound * dt  # [m] window of the z projection, past the controller's
    zsnap = 0.5 * ctrl.goal_tolerance  # [m] a vertical step counts as reached this close (horizontally)
    compute = ctrl.command_fields
    z_under = height.z_under
    log: list[tuple[float, ...]] = []
    models: list[str] = []
    append = log.append
    mappend = models.append
    t = 0.0
    k = 0
    cos = math.cos
    sin = math.sin
    pi = math.pi
    while True:
        r = compute(x, y, z, roll, pitch, yaw, t)
        vx = r[1]
        vy = r[2]
        vz = r[3]
        w = r[4]
        la = r[5]
        e = r[6]
        append((t, x, y, z, roll, pitch, yaw, vx, vy, vz, w, e[0], e[1], e[2], r[7], r[8], r[9],
                la[0], la[1], la[2], r[10], r[11]))
        mappend(r[0])
        if r[12]:
            return log, models, "goal_reached"
        if t >= max_time - 1e-12:
            return log, models, "timeout"
        # p' = R_RW v_body, R = Rz(yaw) Ry(pitch) Rx(roll)
        cr = cos(roll)
        sr = sin(roll)
        cp = cos(pitch)
        sp = sin(pitch)
        cy = cos(yaw)
        sy = sin(yaw)
        if vy == 0.0 and vz == 0.0:
            wx = cy * cp * vx
            wy = sy * cp * vx
            wz = -sp * vx
        else:
            wx = cy * cp * vx + (cy * sp * sr - sy * cr) * vy + (cy * sp * cr + sy * sr) * vz
            wy = sy * cp * vx + (sy * sp * sr + cy * cr) * vy + (sy * sp * cr - cy * sr) * vz
            wz = -sp * vx + cp * sr * vy + cp * cr * vz
        x += wx * dt
        y += wy * dt
        yaw += w * dt
        if yaw > pi or yaw <= -pi:
            yaw = wrap_angle(yaw)
        if aerial:
            z += wz * dt
        elif surf is not None:
            z, nx, ny, nz = surf.ground(x, y, z + wz * dt)
            roll, pitch = roll_pitch_from_normal(nx, ny, nz, yaw)
        elif flat:
            z = z_flat
        else:
            z = z_under(x, y, ctrl.segment, r[10], zwin, zsnap)  # from the controller's (monotone) projection
        k += 1
        t = k * dt


def _config_dict(c: ControllerConfig) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(c)


__all__ = ["Trajectory", "TerrainSurface", "rollout", "rpy_to_quaternion", "roll_pitch_from_normal",
           "QUAD_SDK_CONNECT", "QUAD_SDK_PLAN_DT", "CSV_COLUMNS"]

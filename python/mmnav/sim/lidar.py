"""Simulated spinning LiDAR on MuJoCo's ray caster (``mujoco.mj_multiRay``).

The scan is the pipeline's only view of a scene: it casts rays from one or
more sensor origins against the compiled MuJoCo model and returns the hit
points, with Gaussian range noise drawn from a seeded generator.  Nothing else
in the pipeline reads the scene's geometry.  Any (N,3) float64 cloud, for
example ``mmnav.load_cloud("scan.pcd")``, can replace it.

Frames: sensor origins and returned points are in the world frame (ENU, m).
The sensor's own frame is level (x east, z up); a spinning LiDAR mounted on
a survey mast or a tripod.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scenes import MjData, MjModel, Scene


@dataclass
class LidarConfig:
    """A spinning multi-beam LiDAR with a configurable beam table.

    The beams below the horizon are placed so that, from ``mount_height``
    above flat ground, they hit it on rings evenly spaced in range between
    ``ground_range[0]`` and ``ground_range[1]`` (a survey scanner's table is
    likewise denser towards the horizon); the beams above are spaced evenly
    in angle up to ``max_elevation``.  ``elevations`` [rad], if given,
    replaces the whole table.
    """

    num_ground_beams: int = 96  # channels below the horizon
    num_upper_beams: int = 40  # channels from the last ground ring up to max_elevation
    mount_height: float = 1.6  # [m] height the ground rings are laid out for
    ground_range: tuple[float, float] = (0.05, 9.0)  # [m] nearest and farthest ground ring
    max_elevation: float = math.radians(60.0)  # [rad] highest beam
    num_azimuth: int = 720  # horizontal samples per revolution
    max_range: float = 12.0  # [m] returns farther than this are dropped
    min_range: float = 0.2  # [m] returns nearer than this are dropped
    range_noise_std: float = 0.01  # [m] 1-sigma Gaussian range noise
    elevations: tuple[float, ...] | None = None  # [rad] explicit beam table

    def validate(self) -> None:
        if self.num_ground_beams < 1 or self.num_upper_beams < 0:
            raise ValueError(f"lidar.num_ground_beams must be >= 1 and num_upper_beams >= 0, got "
                             f"{self.num_ground_beams}, {self.num_upper_beams}")
        if self.num_azimuth < 1:
            raise ValueError(f"lidar.num_azimuth must be >= 1, got {self.num_azimuth}")
        if not self.mount_height > 0:
            raise ValueError(f"lidar.mount_height must be > 0 [m], got {self.mount_height}")
        if not 0 < self.ground_range[0] < self.ground_range[1]:
            raise ValueError(f"lidar.ground_range must satisfy 0 < near < far [m], got {self.ground_range}")
        if not -math.pi / 2 < self.max_elevation < math.pi / 2:
            raise ValueError(f"lidar.max_elevation must be in (-pi/2, pi/2) [rad], got {self.max_elevation}")
        if not self.max_range > self.min_range >= 0.0:
            raise ValueError(f"lidar ranges must satisfy max_range > min_range >= 0 [m], got "
                             f"min_range={self.min_range}, max_range={self.max_range}")
        if not self.range_noise_std >= 0.0:
            raise ValueError(f"lidar.range_noise_std must be >= 0 [m], got {self.range_noise_std}")
        if self.elevations is not None and (len(self.elevations) == 0 or not all(
                -math.pi / 2 < e < math.pi / 2 for e in self.elevations)):
            raise ValueError(f"lidar.elevations must be a non-empty list in (-pi/2, pi/2) [rad], got "
                             f"{self.elevations}")

    def beam_elevations(self) -> np.ndarray:
        """(B,) [rad] the elevation of each channel."""
        if self.elevations is not None:
            return np.asarray(self.elevations, dtype=np.float64)
        rings = np.linspace(self.ground_range[0], self.ground_range[1], self.num_ground_beams)
        ground = -np.arctan2(self.mount_height, rings)
        upper = np.linspace(ground[-1], self.max_elevation, self.num_upper_beams + 1)[1:]
        return np.concatenate([ground, upper])

    def directions(self) -> np.ndarray:
        """(B*num_azimuth, 3) unit ray directions in the sensor frame."""
        el = self.beam_elevations()
        az = np.arange(self.num_azimuth) * (2.0 * math.pi / self.num_azimuth)
        e, a = np.meshgrid(el, az, indexing="ij")
        return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)


@dataclass
class Scan:
    """Result of :func:`scan`: ``points`` (N,3) float64 world [m]; ``origin_index``
    (N,) the sensor pose of each point; ``geom`` (N,) MuJoCo geom id hit."""

    points: np.ndarray
    origin_index: np.ndarray
    geom: np.ndarray
    rays_cast: int
    time_s: float


def scan(model: MjModel, poses: np.ndarray, config: LidarConfig | None = None, *, seed: int = 0,
         data: MjData | None = None, exclude_body: int = -1) -> Scan:
    """Cast the LiDAR from each pose (K,3) [m] and return the noisy hits.

    ``model`` is a ``mujoco.MjModel`` (usually the scene without a robot);
    ``exclude_body`` is a body id the rays ignore (e.g. the robot carrying the
    sensor).  Range noise: r' = r + N(0, range_noise_std^2), drawn from
    ``numpy.random.default_rng(seed)``; the same seed gives the same cloud.
    """
    import time

    import mujoco

    cfg = config or LidarConfig()
    cfg.validate()
    poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    if poses.ndim != 2 or poses.shape[1] != 3 or not np.all(np.isfinite(poses)):
        raise ValueError(f"lidar poses must be a finite (K,3) array [m], got shape {poses.shape}")
    t0 = time.perf_counter()
    if data is None:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
    dirs = cfg.directions()
    n = len(dirs)
    flat = np.ascontiguousarray(dirs.ravel())
    rng = np.random.default_rng(seed)
    pts, idx, gids = [], [], []
    geomid = np.zeros(n, dtype=np.int32)
    dist = np.zeros(n, dtype=np.float64)
    for k, p in enumerate(poses):
        mujoco.mj_multiRay(model, data, p, flat, None, True, exclude_body, geomid, dist, None, n, cfg.max_range)
        hit = (dist >= cfg.min_range) & (dist <= cfg.max_range) & (geomid >= 0)
        r = dist[hit] + rng.normal(0.0, cfg.range_noise_std, size=int(hit.sum())) if cfg.range_noise_std > 0 \
            else dist[hit]
        pts.append(p + dirs[hit] * r[:, None])
        idx.append(np.full(int(hit.sum()), k, dtype=np.int32))
        gids.append(geomid[hit].copy())
    points = np.ascontiguousarray(np.vstack(pts), dtype=np.float64) if pts else np.zeros((0, 3))
    return Scan(points=points, origin_index=np.concatenate(idx) if idx else np.zeros(0, np.int32),
                geom=np.concatenate(gids) if gids else np.zeros(0, np.int32), rays_cast=n * len(poses),
                time_s=time.perf_counter() - t0)


def scan_scene(scene: Scene, config: LidarConfig | None = None, *, seed: int = 0) -> Scan:
    """Survey ``scene`` (a :class:`mmnav.sim.scenes.Scene`) from its sensor poses.

    The rays see only the compiled scene (no robot in it), as it was when
    surveyed (:meth:`Scene.survey_world`: a changed world's survey predates
    the change).  The range limit is the scene's ``lidar_max_range`` unless
    ``config`` is given.
    """
    cfg = config or LidarConfig(max_range=scene.lidar_max_range)
    return scan(scene.survey_world().compile(), scene.sensor_poses, cfg, seed=seed)


def onboard_config(mount_height: float, max_range: float = 6.0) -> LidarConfig:
    """The robot-mounted LiDAR of online sensing: 32 channels below the
    horizon with ground rings from 0.5 m to ``max_range``, 12 above up to
    30 deg, 360 azimuth samples (1 deg), ``mount_height`` [m] above the
    ground it is laid out for."""
    return LidarConfig(num_ground_beams=32, num_upper_beams=12, mount_height=mount_height,
                       ground_range=(0.5, max_range), max_elevation=math.radians(30.0), num_azimuth=360,
                       max_range=max_range, min_range=0.2)


#: MuJoCo geom group the robot's geoms are moved to, so that the onboard rays skip them.
ROBOT_GEOM_GROUP = 5


class OnboardLidar:
    """A LiDAR carried by the simulated robot: rays cast with ``mj_multiRay``
    in the robot's own world model (so it sees the world as it is now),
    skipping every geom of the robot.

    ``robot_geoms``: the robot's geom ids; they are moved to
    :data:`ROBOT_GEOM_GROUP` (a group nothing else uses; it only changes
    what the viewer draws) and the rays' group mask leaves that group out.
    ``offset`` [m]: sensor origin above the robot's base origin, world z.
    The sensor frame is level (a gimballed spinning LiDAR); its yaw follows
    the robot only in the returned pose.
    """

    def __init__(self, model: MjModel, data: MjData, robot_geoms: np.ndarray, config: LidarConfig,
                 offset: float, seed: int = 0) -> None:
        config.validate()
        self.model, self.data, self.config, self.offset = model, data, config, float(offset)
        self.robot_geoms = np.asarray(robot_geoms, dtype=np.int32)
        model.geom_group[self.robot_geoms] = ROBOT_GEOM_GROUP
        self.group_mask = np.ones(6, dtype=np.uint8)
        self.group_mask[ROBOT_GEOM_GROUP] = 0
        self.dirs = config.directions()
        self._flat = np.ascontiguousarray(self.dirs.ravel())
        self._geomid = np.zeros(len(self.dirs), dtype=np.int32)
        self._dist = np.zeros(len(self.dirs), dtype=np.float64)
        self.rng = np.random.default_rng(seed)

    def origin(self, base_position: np.ndarray) -> np.ndarray:
        """(3,) [m] world sensor origin for the robot base at ``base_position``."""
        return np.asarray(np.asarray(base_position, dtype=np.float64) + np.array([0.0, 0.0, self.offset]),
                          dtype=np.float64)

    def cast(self, origin: np.ndarray) -> Scan:
        """One revolution from ``origin`` (3,) [m] world: the noisy hits (N,3), the geoms hit."""
        import time

        import mujoco

        t0 = time.perf_counter()
        cfg, n = self.config, len(self.dirs)
        p = np.ascontiguousarray(origin, dtype=np.float64)
        mujoco.mj_multiRay(self.model, self.data, p, self._flat, self.group_mask, 1, -1, self._geomid, self._dist,
                           None, n, cfg.max_range)
        hit = (self._dist >= cfg.min_range) & (self._dist <= cfg.max_range) & (self._geomid >= 0)
        r = self._dist[hit]
        if cfg.range_noise_std > 0:
            r = r + self.rng.normal(0.0, cfg.range_noise_std, size=len(r))
        pts = np.ascontiguousarray(p + self.dirs[hit] * r[:, None], dtype=np.float64)
        return Scan(points=pts, origin_index=np.zeros(len(pts), np.int32), geom=self._geomid[hit].copy(),
                    rays_cast=n, time_s=time.perf_counter() - t0)

"""Traversability map: from a raw point cloud to free and obstacle terrain.

Python face of the C++ ``mmnav::build_map`` (paper Sec. 2.1, Fig. 1).  The
stages, each timed into :attr:`TraversabilityMap.timings`:

1. sanitise (drop NaN/Inf), 2. recentre on the centroid (float32 inside, the
input frame outside), 3. height filter around a local ground reference,
4. voxel grid, 5. RANSAC ground plane (a height reference only),
6. normals (PCL ``NormalEstimationOMP``) and isolated-outlier removal,
7. normal classification, 8. multi-level 2.5D grid checks (elevation, slope
θ of paper Eq. 3, step, roughness, clearance), 9. obstacle clustering.

Definitions and reasons: ``docs/traversability.md``.  Frames: REP-103 / ENU,
metres, radians.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from . import _core
from ._config import ConfigMixin, check_field_types, coerce_config, core_default, finite_number, to_core
from .robot import RobotProfile, as_robot, robot_core

_C = _core.TraversabilityConfig

#: Label of a traversable point or level (C_free, paper Sec. 2.1).
FREE = 0
#: Label of a non-traversable point or level (C_obs).
OBSTACLE = 1

#: Names accepted by :meth:`TraversabilityMap.layer`.
LAYERS = ("elevation", "bottom", "slope", "step", "roughness", "clearance", "num_points", "label")


def _validate_core(core: Any, robot: RobotProfile | str | None) -> None:
    """Run a core config's own checks; with ``robot``, also its robot-dependent ones."""
    if robot is None:
        core.validate()
    else:
        core.validate_for(robot_core(robot))


@dataclass
class TraversabilityConfig(ConfigMixin):
    """Parameters of each :func:`build_map` stage (mirrors C++ ``mmnav::TraversabilityConfig``).

    Defaults come from the C++ struct and suit a ~0.9 m quadruped on a dense
    (>= 100 points/m^2) ground-robot scan.  Airborne LiDAR (about 1 point/m^2)
    needs e.g. ``voxel_size=0, normal_radius=3, grid_resolution=1,
    slope_fit_radius=2.5, cluster_tolerance=3``.  Invalid values raise
    ``ValueError`` naming the field, its bound and the value (checked in C++
    when :func:`build_map` runs, or by :meth:`validate`).
    """

    # 3. height filter around a local ground reference
    height_filter_below: float = core_default(_C, "height_filter_below")  # [m] drop below ground - this
    height_filter_above: float = core_default(_C, "height_filter_above")  # [m] drop above ground + this
    height_filter_cell_size: float = core_default(_C, "height_filter_cell_size")  # [m] column of the reference
    height_reference_percentile: float = core_default(_C, "height_reference_percentile")  # [%] column ground
    # 4. voxel grid
    voxel_size: float = core_default(_C, "voxel_size")  # [m] voxel edge, 0 = off
    # 5. RANSAC ground plane
    ransac_distance_threshold: float = core_default(_C, "ransac_distance_threshold")  # [m] inlier distance
    ransac_max_iterations: int = core_default(_C, "ransac_max_iterations")
    ransac_max_plane_tilt: float = core_default(_C, "ransac_max_plane_tilt")  # [rad] plane normal vs +z
    ransac_max_points: int = core_default(_C, "ransac_max_points")  # [points] subsample size
    # 6. normals and outliers
    normal_radius: float = core_default(_C, "normal_radius")  # [m] neighbourhood radius
    outlier_min_neighbors: int = core_default(_C, "outlier_min_neighbors")  # [points] fewer = isolated
    # 7. normal classes
    obstacle_normal_tilt: float = core_default(_C, "obstacle_normal_tilt")  # [rad] tilt >= this: obstacle
    # 8. multi-level grid
    grid_resolution: float = core_default(_C, "grid_resolution")  # [m] cell edge
    slope_fit_radius: float = core_default(_C, "slope_fit_radius")  # [m] Eq. 3 fit neighbourhood
    max_roughness: float = core_default(_C, "max_roughness")  # [m] RMS residual limit
    max_grid_cells: int = core_default(_C, "max_grid_cells")  # [cells] memory guard
    # 9. clustering
    cluster_tolerance: float = core_default(_C, "cluster_tolerance")  # [m] Euclidean cluster tolerance
    min_obstacle_cluster_size: int = core_default(_C, "min_obstacle_cluster_size")  # [points]
    min_free_region_area: float = core_default(_C, "min_free_region_area")  # [m^2] 0 = robot L*W
    max_island_area: float = core_default(_C, "max_island_area")  # [m^2] box tops; 0 = 10 L*W
    num_threads: int = core_default(_C, "num_threads")  # OpenMP threads, 0 = default
    kdtree_search: bool = core_default(_C, "kdtree_search")  # PCL kd-tree instead of the column index

    def __post_init__(self) -> None:
        check_field_types(self, "config")

    @classmethod
    def for_cloud(cls, points: npt.ArrayLike, robot: RobotProfile | str, **overrides: Any) -> TraversabilityConfig:
        """Settings derived from the cloud's measured spacing and the robot (the ``"auto"`` config).

        ``s`` is the median distance from a point to its nearest neighbour
        (:func:`cloud_spacing`).  Each length is the default or the spacing
        rule below, whichever is larger, so a dense scan (s <= 0.033 m) keeps
        the defaults exactly and only a sparser cloud coarsens the map:

        * ``voxel_size``: 0 (off) when s >= the default voxel, else the default;
        * ``normal_radius`` and ``cluster_tolerance``: 4.5 s (about 60
          neighbours on a surface for the normals; obstacle returns 4.5 s
          apart still form one cluster);
        * ``grid_resolution``: 1.25 s (about 1.6 points per cell);
        * ``slope_fit_radius``: 1.5 cells (the Eq. 3 fit over the cell and
          its ring of neighbours);
        * ``height_filter_cell_size``: 15 s (a ground reference over
          about 100 points);
        * ``max_roughness``: the default scaled with the cell size (the fit
          spans more terrain curvature), capped at ``robot.max_step / 2``: a
          surface whose bumps stay within a climbable step about the plane
          has an RMS residual of at most half of it.

        ``overrides`` then set fields by name.  Reasons and the airborne
        results: ``docs/traversability.md``.  Raises ``ValueError`` for a bad
        cloud (fewer than 2 finite points) or robot, or a bad override.
        """
        from ._spatial import median_spacing

        spacing = median_spacing(_as_points(points))
        prof = as_robot(robot)
        d = cls()
        res = max(d.grid_resolution, 1.25 * spacing)
        roughness_cap = max(d.max_roughness, 0.5 * prof.max_step)
        derived = dict(
            voxel_size=0.0 if spacing >= d.voxel_size else d.voxel_size,
            normal_radius=max(d.normal_radius, 4.5 * spacing),
            cluster_tolerance=max(d.cluster_tolerance, 4.5 * spacing),
            grid_resolution=res,
            slope_fit_radius=max(d.slope_fit_radius, 1.5 * res),
            height_filter_cell_size=max(d.height_filter_cell_size, 15.0 * spacing),
            max_roughness=min(roughness_cap, d.max_roughness * (res / d.grid_resolution)),
        )
        return cls.from_dict({**derived, **overrides}, source="TraversabilityConfig.for_cloud")

    def to_core(self) -> Any:
        return to_core(self, _C)

    def validate(self, robot: RobotProfile | str | None = None) -> None:
        """Raise ``ValueError`` for a bad field; with ``robot``, also the robot-dependent checks."""
        _validate_core(self.to_core(), robot)


@dataclass(frozen=True)
class Grid:
    """The multi-level 2.5D grid (read-only numpy views into the C++ result).

    Cell ``(ix, iy)`` has linear index ``c = iy*nx + ix`` and covers
    ``[x0 + ix*resolution, x0 + (ix+1)*resolution) x [y0 + iy*resolution, ...)``
    in the input frame.  The levels of cell ``c`` are
    ``cell_start[c]:cell_start[c+1]``, by increasing elevation; per-level
    arrays have shape ``(L,)`` (``normal``: ``(L, 3)``).
    """

    resolution: float  # [m]
    x0: float  # [m] min-x corner, input frame
    y0: float  # [m] min-y corner, input frame
    nx: int
    ny: int
    cell_start: np.ndarray  # int32 (nx*ny + 1,)
    cell: np.ndarray  # int32 (L,) linear cell index
    elevation: np.ndarray  # float64 (L,) [m] top surface z
    bottom: np.ndarray  # float64 (L,) [m] lowest point z
    slope: np.ndarray  # float64 (L,) [rad] theta of Eq. 3
    normal: np.ndarray  # float64 (L, 3) unit upward plane normal
    step: np.ndarray  # float64 (L,) [m] largest height difference to the 8 neighbours
    roughness: np.ndarray  # float64 (L,) [m] RMS residual of the plane fit
    clearance: np.ndarray  # float64 (L,) [m] free height above, inf = open sky
    num_points: np.ndarray  # int32 (L,)
    label: np.ndarray  # uint8 (L,) FREE / OBSTACLE

    @property
    def num_levels(self) -> int:
        return int(self.elevation.shape[0])

    @property
    def levels_per_cell(self) -> np.ndarray:
        """int (ny, nx): number of levels in each cell."""
        return np.diff(self.cell_start).reshape(self.ny, self.nx)

    def cell_index(self, x: float, y: float) -> int:
        """Linear cell index of world (x, y) [m], or -1 outside the grid."""
        ix = int(np.floor((x - self.x0) / self.resolution))
        iy = int(np.floor((y - self.y0) / self.resolution))
        if 0 <= ix < self.nx and 0 <= iy < self.ny:
            return iy * self.nx + ix
        return -1

    def extent(self) -> tuple[float, float, float, float]:
        """[m] (xmin, xmax, ymin, ymax) of the grid, for ``imshow(extent=...)``."""
        return (self.x0, self.x0 + self.nx * self.resolution, self.y0, self.y0 + self.ny * self.resolution)


class TraversabilityMap:
    """Result of :func:`build_map`.

    Arrays are read-only views into the C++ result (``._core``), which the
    graph stage takes directly.  ``points`` are the filtered, downsampled
    points without isolated outliers (N'), in the input frame.
    """

    def __init__(self, core: _core.TraversabilityMap) -> None:
        self._core = core
        g = core.grid
        self.grid = Grid(
            resolution=float(g.resolution),
            x0=float(g.x0),
            y0=float(g.y0),
            nx=int(g.nx),
            ny=int(g.ny),
            cell_start=g.cell_start,
            cell=g.cell,
            elevation=g.elevation,
            bottom=g.bottom,
            slope=g.slope,
            normal=g.normal,
            step=g.step,
            roughness=g.roughness,
            clearance=g.clearance,
            num_points=g.num_points,
            label=g.label,
        )

    # ------------------------------------------------------------------ per point
    @property
    def points(self) -> npt.NDArray[np.float64]:
        """float64 (N', 3) [m], input frame."""
        return self._core.points

    @property
    def labels(self) -> npt.NDArray[np.uint8]:
        """uint8 (N',): FREE (0) or OBSTACLE (1)."""
        return self._core.labels

    @property
    def normals(self) -> npt.NDArray[np.float64]:
        """float64 (N', 3) unit normals oriented to +z."""
        return self._core.normals

    @property
    def slope(self) -> npt.NDArray[np.float64]:
        """float64 (N',) [rad] tilt of each point's normal from +z."""
        return self._core.slope

    @property
    def point_level(self) -> npt.NDArray[np.int32]:
        """int32 (N',) index of each point's grid level."""
        return self._core.point_level

    @property
    def free_points(self) -> npt.NDArray[np.float64]:
        """float64 (F, 3) [m] the FREE points (a copy)."""
        return self._points_labelled(FREE)

    @property
    def obstacle_points(self) -> npt.NDArray[np.float64]:
        """float64 (O, 3) [m] the OBSTACLE points (a copy)."""
        return self._points_labelled(OBSTACLE)

    def _points_labelled(self, label: int) -> npt.NDArray[np.float64]:
        mask: npt.NDArray[np.bool_] = self.labels == label
        return self.points[mask]

    # ------------------------------------------------------------------ map-wide
    @property
    def ground_plane(self) -> npt.NDArray[np.float64] | None:
        """float64 (4,) RANSAC plane (a, b, c, d), ``a x + b y + c z + d = 0``, unit upward normal; None if none."""
        return self._core.ground_plane if self._core.ground_plane_found else None

    @property
    def centroid(self) -> npt.NDArray[np.float64]:
        """float64 (3,) [m] internal recentring offset."""
        return self._core.centroid

    @property
    def timings(self) -> dict[str, float]:
        """[s] wall-clock seconds per stage, in pipeline order."""
        return dict(self._core.timings)

    @property
    def total_time(self) -> float:
        """[s] sum of the stage timings."""
        return float(sum(t for _, t in self._core.timings))

    @property
    def num_input(self) -> int:
        """Points given to build_map."""
        return int(self._core.num_input)

    @property
    def num_nonfinite_dropped(self) -> int:
        """NaN/Inf rows dropped."""
        return int(self._core.num_nonfinite_dropped)

    @property
    def num_height_filtered(self) -> int:
        """Points cut by the height filter."""
        return int(self._core.num_height_filtered)

    @property
    def num_after_downsample(self) -> int:
        """Points after the voxel grid."""
        return int(self._core.num_after_downsample)

    @property
    def num_outliers_dropped(self) -> int:
        """Isolated points dropped."""
        return int(self._core.num_outliers_dropped)

    @property
    def num_tops_filled(self) -> int:
        """Undersampled levels whose top was raised to their neighbours'."""
        return int(self._core.num_tops_filled)

    @property
    def num_noise_reclassified(self) -> int:
        """Obstacle points made free (tiny clusters)."""
        return int(self._core.num_noise_reclassified)

    @property
    def num_small_regions_blocked(self) -> int:
        """Free levels made obstacles (small regions)."""
        return int(self._core.num_small_regions_blocked)

    @property
    def num_wall_foot_freed(self) -> int:
        """Floor points at the foot of a wall made free."""
        return int(self._core.num_wall_foot_freed)

    @property
    def downsample_method(self) -> str:
        """'pcl', 'hashed' or 'none'."""
        return str(self._core.downsample_method)

    def layer(self, name: str, level: Literal["top", "bottom"] = "top") -> np.ndarray:
        """A grid layer as a float64 (ny, nx) image, row iy / column ix, NaN for empty cells.

        ``name`` is one of :data:`LAYERS`; ``level`` picks the highest
        (``"top"``) or lowest (``"bottom"``) level of each cell.  Draw with
        ``imshow(a, origin="lower", extent=map.grid.extent())``.
        """
        if name not in LAYERS:
            raise ValueError(f"layer name must be one of {list(LAYERS)}, got {name!r}")
        if level not in ("top", "bottom"):
            raise ValueError(f"level must be 'top' or 'bottom', got {level!r}")
        g = self.grid
        start = np.asarray(g.cell_start)
        count = np.diff(start)
        occupied = count > 0
        pick = np.where(level == "top", start[1:] - 1, start[:-1])[occupied]
        values = np.asarray(getattr(g, name), dtype=np.float64)
        out = np.full(g.nx * g.ny, np.nan)
        out[occupied] = values[pick]
        return out.reshape(g.ny, g.nx)

    def __repr__(self) -> str:
        n = self.labels.shape[0]
        free = int(np.count_nonzero(self.labels == FREE))
        return (
            f"TraversabilityMap({n} points: {free} free, {n - free} obstacle; grid {self.grid.nx}x{self.grid.ny} "
            f"@ {self.grid.resolution} m, {self.grid.num_levels} levels; {self.total_time * 1e3:.1f} ms)"
        )


def _as_points(points: npt.ArrayLike) -> np.ndarray:
    """C-contiguous float64 (N, 3) copy-or-view of ``points``; ValueError naming what was wrong."""
    try:
        arr = np.asarray(points)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"points must be an (N, 3) array of numbers: {exc}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise ValueError(f"points must be numeric, got dtype {arr.dtype}")
    if arr.dtype == np.bool_ or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"points must be real numbers (float or int), got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got shape {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def build_map(
    points: npt.ArrayLike,
    robot: RobotProfile | str,
    config: TraversabilityConfig | Literal["auto"] | None = None,
) -> TraversabilityMap:
    """Build the traversability map of a point cloud (paper Sec. 2.1).

    Args:
        points: (N, 3) array-like of x, y, z [m] in the world (ENU) frame;
            converted to C-contiguous float64.  NaN/Inf rows are dropped.
        robot: a :class:`RobotProfile` or a built-in name (``"artaban"``, ``"x3"``).
        config: stage parameters; ``None`` for the defaults; ``"auto"`` for
            :meth:`TraversabilityConfig.for_cloud` of these points and robot.

    Returns:
        The map, in the input frame.

    Raises:
        ValueError: wrong shape/dtype, an empty or all-NaN cloud, fewer than 3
            usable points, a cloud too sparse for ``config.normal_radius``,
            or a bad config value (the message names the field and bound).
    """
    arr = _as_points(points)
    core_robot = robot_core(robot)
    if isinstance(config, str) and config == "auto":
        cfg = TraversabilityConfig.for_cloud(arr, robot)
    else:
        cfg = coerce_config(config, TraversabilityConfig)
    return TraversabilityMap(_core.build_map(arr, core_robot, cfg.to_core()))


_OC = _core.OnlineMapConfig


@dataclass
class OnlineMapConfig(ConfigMixin):
    """Settings of an :class:`OnlineMap` (mirrors C++ ``mmnav::OnlineMapConfig``).

    ``map`` holds the map stages as for :func:`build_map`; the online map needs
    ``voxel_size > 0`` and ``grid_resolution`` an integer multiple of it.
    Rules: ``docs/traversability.md``, "Online map".
    """

    map: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    window_size: float = core_default(_OC, "window_size")  # [m] rolling window edge around the sensor
    clear_seen_through: bool = core_default(_OC, "clear_seen_through")  # ray casting clears seen-through voxels
    clear_tolerance: float = core_default(_OC, "clear_tolerance")  # [m] rays keep voxels this near their end height
    update_tolerance: float = core_default(_OC, "update_tolerance")  # [m] centroid move that triggers a recompute
    anchor: tuple[float, float, float] | None = None  # [m] frame anchor, world; None = from the first points

    def __post_init__(self) -> None:
        if isinstance(self.map, dict):
            self.map = TraversabilityConfig.from_dict(self.map, source="OnlineMapConfig.map")
        if not isinstance(self.map, TraversabilityConfig):
            raise ValueError(f"config.map must be a TraversabilityConfig, got {type(self.map).__name__}")
        if self.anchor is not None:
            a = np.asarray(self.anchor, dtype=np.float64)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise ValueError(f"config.anchor must be None or 3 finite numbers [m], got {self.anchor!r}")
            self.anchor = (float(a[0]), float(a[1]), float(a[2]))
        for name in ("window_size", "clear_tolerance", "update_tolerance"):
            setattr(self, name, finite_number(f"config.{name}", getattr(self, name)))
        if not isinstance(self.clear_seen_through, (bool, np.bool_)):
            raise ValueError(f"config.clear_seen_through must be a bool, got {self.clear_seen_through!r}")

    def to_core(self) -> Any:
        core = _OC()
        core.map = self.map.to_core()
        core.window_size = self.window_size
        core.clear_seen_through = bool(self.clear_seen_through)
        core.clear_tolerance = self.clear_tolerance
        core.update_tolerance = self.update_tolerance
        core.has_anchor = self.anchor is not None
        if self.anchor is not None:
            core.anchor = np.asarray(self.anchor, dtype=np.float64)
        return core

    def validate(self, robot: RobotProfile | str | None = None) -> None:
        """Raise ``ValueError`` for a bad field; with ``robot``, also the robot-dependent checks."""
        _validate_core(self.to_core(), robot)


class OnlineMap:
    """A traversability map updated scan by scan (C++ ``mmnav::OnlineMap``).

    ``insert`` stores a world-frame scan as voxel centroids, clears what its
    rays saw through, and recomputes the map stages 6-8 of the cells the scan
    can change; ``snapshot`` returns a :class:`TraversabilityMap` of the
    rolling window (``config.window_size`` around the latest sensor position).
    ``prior``: a cloud (N, 3) or a :class:`TraversabilityMap` to start from
    (a map's recentring offset then anchors the frame unless ``config.anchor`` is set).
    Rules and differences from :func:`build_map`: ``docs/traversability.md``.
    """

    def __init__(self, robot: RobotProfile | str, config: OnlineMapConfig | None = None, *,
                 prior: npt.ArrayLike | TraversabilityMap | None = None) -> None:
        self.config = coerce_config(config, OnlineMapConfig)
        if isinstance(prior, TraversabilityMap) and self.config.anchor is None:
            # the prior's own frame: its voxels stay voxels
            c = prior.centroid
            self.config = dataclasses.replace(self.config, anchor=(float(c[0]), float(c[1]), float(c[2])))
        self._core = _core.OnlineMap(robot_core(robot), self.config.to_core())
        if prior is not None:
            self.insert_prior(prior)

    def insert(self, points: np.ndarray, sensor_pose: npt.ArrayLike, stamp: float | None = None) -> Any:
        """Insert a scan and return its ``InsertStats``.

        Args:
            points: float64 array (N, 3) [m], world frame; NaN/Inf rows are
                dropped and counted; an empty (0, 3) scan changes nothing.
            sensor_pose: (7,) ``[x, y, z, qw, qx, qy, qz]`` or (4, 4)
                sensor-to-world transform; its position is the rays' origin.
            stamp: [s] optional; must not be earlier than the last one given.

        Raises:
            ValueError: wrong shape or dtype, a non-finite or non-rigid pose,
                a stamp going backwards.
        """
        return self._core.insert(points, sensor_pose, stamp)

    def insert_prior(self, prior: npt.ArrayLike | TraversabilityMap) -> Any:
        """Seed with a prior cloud (N, 3) [m] or a :class:`TraversabilityMap`'s points, without ray casting."""
        pts = prior.points if isinstance(prior, TraversabilityMap) else _as_points(prior)
        return self._core.insert_prior(np.ascontiguousarray(pts, dtype=np.float64))

    def snapshot(self) -> TraversabilityMap:
        """The map of the window's stored points (raises ValueError when fewer than 3 are stored)."""
        return TraversabilityMap(self._core.snapshot())

    @property
    def num_voxels(self) -> int:
        return int(self._core.num_voxels)

    @property
    def num_cells(self) -> int:
        return int(self._core.num_cells)

    @property
    def num_nonfinite_dropped(self) -> int:
        """NaN/Inf rows dropped over all inserts."""
        return int(self._core.num_nonfinite_dropped)

    @property
    def num_voxels_cleared(self) -> int:
        """Voxels removed by ray casting over all inserts."""
        return int(self._core.num_voxels_cleared)

    @property
    def num_scans(self) -> int:
        return int(self._core.num_scans)

    @property
    def anchor(self) -> npt.NDArray[np.float64] | None:
        """[m] (3,) internal frame anchor, world; None before the first points."""
        return np.array(self._core.anchor) if self._core.anchored else None

    @property
    def window(self) -> tuple[float, float, float]:
        """[m] (x_min, y_min, edge) of the rolling window."""
        w = self._core.window
        return float(w[0]), float(w[1]), float(w[2])

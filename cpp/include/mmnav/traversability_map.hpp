// Traversability map: from a raw point cloud to free and obstacle terrain
// (paper Sec. 2.1, Fig. 1, first box).  Public API only; PCL stays inside
// cpp/src.  Frames: everything in and out is in the caller's (input) world
// frame, ENU, metres.  Internally the cloud is recentred on its centroid so
// UTM-sized coordinates keep their precision in PCL's float32.
//
// The exact definitions (levels, elevation, Eq. 3 slope, step, roughness,
// clearance, labelling rules) and the reasons for them are in
// docs/traversability.md.
//
// Thread safety: build_map() is reentrant; it keeps no global state and may
// run concurrently on different inputs.  It uses OpenMP internally
// (TraversabilityConfig::num_threads).
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/robot_profile.hpp"
#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace mmnav {

/// Parameters of each build_map() stage.  Defaults suit a ~0.9 m quadruped on
/// a dense (>= 100 points/m^2) ground-robot scan; airborne LiDAR (about
/// 1 point/m^2) needs a coarser voxel, normal radius and grid, e.g.
/// voxel_size 0, normal_radius 3, grid_resolution 1, slope_fit_radius 2.5,
/// cluster_tolerance 3.  validate() is the one place they are checked
/// (build_map() also checks the ones that depend on the robot).
struct TraversabilityConfig {
  // 3. Height filter, relative to a local ground reference: the cloud's xy
  //    extent is cut into square columns of height_filter_cell_size; each
  //    column's reference is the height_reference_percentile-th percentile of
  //    its z.  A point is dropped if it lies more than height_filter_below
  //    under the lowest reference of its 3x3 columns, or more than
  //    height_filter_above over the highest (so hills are followed, not cut).
  double height_filter_below = 5.0;   ///< [m] drop points lower than ground - this
  double height_filter_above = 30.0;  ///< [m] drop points higher than ground + this
  double height_filter_cell_size = 10.0;  ///< [m] column edge of the local ground reference
  double height_reference_percentile = 5.0;  ///< [%] percentile of z that defines a column's ground
  // 4. Voxel-grid downsampling (pcl::VoxelGrid; voxel centroids).  When the
  //    cloud's extent / voxel_size would overflow PCL's int32 voxel index, an
  //    exact 64-bit sort-based voxel grid with the same output is used instead.
  double voxel_size = 0.05;  ///< [m] voxel edge; 0 disables downsampling
  // 5. RANSAC ground plane (PCL SACSegmentation, plane perpendicular to z).
  //    Height reference only (reported as ground_plane); it never labels points.
  double ransac_distance_threshold = 0.05;  ///< [m] inlier distance
  int ransac_max_iterations = 200;
  double ransac_max_plane_tilt = 0.35;  ///< [rad] ground plane normal must be within this of +z
  int ransac_max_points = 50000;  ///< [points] RANSAC runs on an evenly strided subsample of at most this many
  // 6. Normals (PCL NormalEstimationOMP), oriented towards +z.
  double normal_radius = 0.15;  ///< [m] neighbourhood radius (also the outlier test radius)
  /// [points] a point with fewer other points than this within normal_radius
  /// is an isolated outlier: dropped, counted in num_outliers_dropped.
  int outlier_min_neighbors = 3;
  // 7. Normal classification.  Tilt = angle between the normal and +z.
  //    tilt <= robot.max_slope            -> navigable candidate
  //    tilt >= obstacle_normal_tilt       -> obstacle (unless the grid shows a
  //                                          face lower than robot.max_step)
  //    otherwise                          -> decided by the grid checks
  double obstacle_normal_tilt = 1.2217304763960306;  ///< [rad] (70 deg)
  // 8. Multi-level 2.5D grid checks.
  double grid_resolution = 0.1;    ///< [m] cell edge
  double slope_fit_radius = 0.25;  ///< [m] neighbourhood radius of the Eq. 3 plane fit (cell centres)
  double max_roughness = 0.05;     ///< [m] RMS residual of the plane fit beyond which a cell is an obstacle
  /// [cells] guard against a grid too fine for the cloud's extent (memory).
  std::int64_t max_grid_cells = 40000000;
  // 9. Obstacle clustering (PCL Euclidean clustering) and noise reclassification.
  double cluster_tolerance = 0.15;    ///< [m] neighbour distance within one obstacle cluster
  int min_obstacle_cluster_size = 8;  ///< [points] smaller obstacle clusters surrounded by free ground become free
  /// [m^2] connected free regions smaller than this (hemmed in by obstacles,
  /// cliffs or unknown space) become obstacles; 0 means "the robot's
  /// footprint area L*W".
  double min_free_region_area = 0.0;
  /// [m^2] free levels on an elevated island (a surface the robot cannot
  /// step onto or off: a drop of more than max_step on every side) of at
  /// most this area become obstacles, e.g. box and crate tops; 0 means
  /// "10 times the footprint area L*W".  Larger islands (a roof, a deck) keep
  /// their labels.
  double max_island_area = 0.0;
  int num_threads = 0;  ///< OpenMP threads; 0 = library default
  /// Spatial index of the normal, outlier and clustering neighbour searches:
  /// false = mmnav's exact xy-column index (fast on 2.5D clouds), true =
  /// PCL's FLANN kd-tree (the stock reference; same neighbours, slower).
  bool kdtree_search = false;

  /// Throws std::invalid_argument naming the field, the bound and the value,
  /// e.g. "config.voxel_size must be >= 0 [m], got -1".
  void validate() const;
  /// The checks that involve the robot, e.g. obstacle_normal_tilt must exceed
  /// robot.max_slope.  Calls validate() first.
  void validate(const RobotProfile& robot) const;
};

/// The 2.5D multi-level grid.  Cell (ix, iy) covers
/// [x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, y0 + (iy+1)*res), with
/// linear index c = iy*nx + ix.  A cell holds zero or more *levels*: surfaces
/// at the same (x, y) separated vertically by more than robot.height (e.g. a
/// bridge deck and the passage under it).  Levels are stored structure-of-
/// arrays, grouped by cell: the levels of cell c are
/// [cell_start[c], cell_start[c+1]), ordered by increasing elevation.
struct TraversabilityGrid {
  double resolution = 0.0;  ///< [m]
  double x0 = 0.0;          ///< [m] min-x corner of cell (0, 0), half a cell below the lowest point x, input frame
  double y0 = 0.0;          ///< [m] min-y corner, input frame
  int nx = 0;
  int ny = 0;
  Eigen::VectorXi cell_start;  ///< (nx*ny + 1,) CSR offsets into the level arrays

  // One entry per level (L levels in total):
  Eigen::VectorXi cell;          ///< (L,) linear cell index of the level
  /// (L,) [m] top surface z of the level, input frame: its highest point, or
  /// its neighbours' top where its own top got no sample (num_tops_filled).
  Eigen::VectorXd elevation;
  Eigen::VectorXd bottom;        ///< (L,) [m] lowest point z of the level, input frame
  /// (L,) [rad] theta of Eq. 3 from the least-squares plane fit of the
  /// top-surface points of the cells within slope_fit_radius.
  Eigen::VectorXd slope;
  Points3 normal;                ///< (L,3) unit upward normal (-a, -b, 1)/|.| of the fitted plane
  /// (L,) [m] largest |elevation difference| to the nearest-in-elevation
  /// level of each 8-neighbour cell (overhangs, whose bottom is more than
  /// robot.height above, excluded).
  Eigen::VectorXd step;
  Eigen::VectorXd roughness;     ///< (L,) [m] RMS residual of the plane fit
  Eigen::VectorXd clearance;     ///< (L,) [m] next level's bottom - this elevation (inf if open sky)
  Eigen::VectorXi num_points;    ///< (L,) points supporting the level
  LabelVector label;             ///< (L,) Free or Obstacle after all checks

  int num_levels() const { return static_cast<int>(elevation.size()); }
  int num_cells() const { return nx * ny; }
  /// Linear cell index of world (x, y) [m, input frame], or -1 if outside the grid.
  int cell_index(double x, double y) const;
  /// [m] world (x, y) of the centre of linear cell c (input frame).
  Eigen::Vector2d cell_center(int c) const;
};

/// Result of build_map().  Points are the filtered, downsampled cloud (N')
/// without the isolated outliers.
struct TraversabilityMap {
  Points3 points;            ///< (N',3) [m] input frame
  LabelVector labels;        ///< (N',) Label values
  Points3 normals;           ///< (N',3) unit normals, oriented to +z
  Eigen::VectorXd slope;     ///< (N',) [rad] tilt of the point normal from +z
  Eigen::VectorXi point_level;  ///< (N',) index of the grid level the point belongs to (every point has one)
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  ///< [m] recentring offset used internally
  /// Ground plane n.p + d = 0 in the input frame, n unit and upward
  /// (a, b, c, d); zeros when RANSAC found no plane.
  Eigen::Vector4d ground_plane = Eigen::Vector4d::Zero();
  bool ground_plane_found = false;
  TraversabilityGrid grid;

  std::size_t num_input = 0;             ///< points given to build_map()
  std::size_t num_nonfinite_dropped = 0; ///< NaN/Inf points dropped (sanitise), and points beyond float range of the median (recentre)
  std::size_t num_height_filtered = 0;   ///< points dropped by the height filter
  std::size_t num_after_downsample = 0;  ///< points left by the voxel grid
  std::size_t num_outliers_dropped = 0;  ///< isolated points dropped (see outlier_min_neighbors)
  std::size_t num_tops_filled = 0;          ///< undersampled levels whose top was raised to their neighbours' (stage 8)
  std::size_t num_noise_reclassified = 0;   ///< obstacle points made free by stage 9 (tiny clusters)
  std::size_t num_small_regions_blocked = 0; ///< free levels made obstacles by stage 9 (small regions)
  std::size_t num_wall_foot_freed = 0;      ///< floor points at the foot of a wall made free by stage 10
  /// "pcl" (pcl::VoxelGrid), "hashed" (64-bit fallback, PCL's index would
  /// overflow) or "none" (voxel_size 0).
  std::string downsample_method;
  /// Wall-clock seconds per stage, in pipeline order: sanitise, recentre,
  /// height_filter, downsample, ground_plane, normals, classify_normals,
  /// grid, clustering, wall_foot, assemble.
  std::vector<std::pair<std::string, double>> timings;
};

/// Builds the traversability map of `points` ((N,3), input frame) for
/// `robot`.  Throws std::invalid_argument for an empty cloud, all-non-finite
/// points, too few points for a plane fit, a cloud too sparse for
/// config.normal_radius (over half the points isolated), a grid too large
/// (max_grid_cells), or an invalid config/profile.  Deterministic: the same
/// input and config give the same output for any num_threads.
/// `cancel` (optional, cancel.hpp) is polled between the stages and within
/// the long ones (normals in chunks of 65536 points, the grid's loops) on the
/// calling thread; when it says stop, build_map() throws mmnav::Cancelled.
TraversabilityMap build_map(const Eigen::Ref<const Points3>& points, const RobotProfile& robot,
                            const TraversabilityConfig& config = {}, const CancelCheck& cancel = {});

}  // namespace mmnav

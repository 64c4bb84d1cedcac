// Traversability map: from a raw point cloud to free and obstacle terrain
// (paper Sec. 2.1, Fig. 1, first box).  Public API only; PCL stays inside
// cpp/src.  Frames: everything in and out is in the caller's (input) world
// frame, ENU, metres.  Internally the cloud is recentred on its centroid so
// UTM-sized coordinates keep their precision in PCL's float32.
#pragma once

#include "mmnav/robot_profile.hpp"
#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

namespace mmnav {

/// Parameters of each build_map() stage.  Defaults suit a ~0.9 m quadruped on
/// a dense (>= 100 points/m^2) ground-robot scan; airborne LiDAR needs a
/// coarser grid.  validate() is the one place they are checked.
struct TraversabilityConfig {
  // 3. Height filter, relative to the ground reference height (the RANSAC
  //    ground plane when one is found, else the 5th percentile of z).
  double height_filter_below = 5.0;   ///< [m] drop points lower than ground - this
  double height_filter_above = 30.0;  ///< [m] drop points higher than ground + this
  // 4. Voxel-grid downsampling.
  double voxel_size = 0.05;  ///< [m] voxel edge; 0 disables downsampling
  // 5. RANSAC ground plane (PCL SACSegmentation, plane perpendicular to z).
  double ransac_distance_threshold = 0.05;  ///< [m] inlier distance
  int ransac_max_iterations = 200;
  double ransac_max_plane_tilt = 0.35;  ///< [rad] ground plane normal must be within this of +z
  // 6. Normals (PCL NormalEstimationOMP), oriented towards +z.
  double normal_radius = 0.15;  ///< [m] neighbourhood radius
  // 7. Normal classification.  Tilt = angle between the normal and +z.
  //    tilt <= robot.max_slope            -> navigable candidate
  //    tilt >= obstacle_normal_tilt       -> obstacle
  //    otherwise                          -> decided by the grid checks
  double obstacle_normal_tilt = 1.2217304763960306;  ///< [rad] (70 deg)
  // 8. Multi-level 2.5D grid checks.
  double grid_resolution = 0.1;    ///< [m] cell edge
  double slope_fit_radius = 0.25;  ///< [m] neighbourhood radius of the Eq. 3 plane fit
  double max_roughness = 0.05;     ///< [m] RMS residual of the plane fit beyond which a cell is an obstacle
  // 9. Obstacle clustering (PCL Euclidean clustering) and noise reclassification.
  double cluster_tolerance = 0.15;    ///< [m] neighbour distance within one obstacle cluster
  int min_obstacle_cluster_size = 8;  ///< [points] smaller obstacle clusters surrounded by free ground become free
  /// [m^2] free regions smaller than this that are enclosed by obstacles
  /// become obstacles; 0 means "the robot's footprint area L*W".
  double min_free_region_area = 0.0;
  int num_threads = 0;  ///< OpenMP threads; 0 = library default

  /// Throws std::invalid_argument naming the field, the bound and the value.
  void validate() const;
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
  double x0 = 0.0;          ///< [m] min-x corner, input frame
  double y0 = 0.0;          ///< [m] min-y corner, input frame
  int nx = 0;
  int ny = 0;
  Eigen::VectorXi cell_start;  ///< (nx*ny + 1,) CSR offsets into the level arrays

  // One entry per level (L levels in total):
  Eigen::VectorXi cell;          ///< (L,) linear cell index of the level
  Eigen::VectorXd elevation;     ///< (L,) [m] surface height z, input frame
  Eigen::VectorXd slope;         ///< (L,) [rad] theta of Eq. 3 from the least-squares plane fit
  Points3 normal;                ///< (L,3) unit upward normal of the fitted plane
  Eigen::VectorXd step;          ///< (L,) [m] largest height difference to a neighbouring level
  Eigen::VectorXd roughness;     ///< (L,) [m] RMS residual of the plane fit
  Eigen::VectorXd clearance;     ///< (L,) [m] free height above the surface (inf if open sky)
  Eigen::VectorXi num_points;    ///< (L,) points supporting the level
  LabelVector label;             ///< (L,) Free or Obstacle after all checks

  int num_levels() const { return static_cast<int>(elevation.size()); }
  /// Linear cell index of world (x, y), or -1 if outside the grid.
  int cell_index(double x, double y) const;
};

/// Result of build_map().  Points are the downsampled, filtered cloud (N').
struct TraversabilityMap {
  Points3 points;            ///< (N',3) [m] input frame
  LabelVector labels;        ///< (N',) Label values
  Points3 normals;           ///< (N',3) unit normals, oriented to +z
  Eigen::VectorXd slope;     ///< (N',) [rad] tilt of the point normal from +z
  Eigen::VectorXi point_level;  ///< (N',) index of the grid level the point belongs to, -1 if none
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  ///< [m] recentring offset used internally
  /// Ground plane n.p + d = 0 in the input frame, n unit and upward
  /// (a, b, c, d); zeros when RANSAC found no plane.
  Eigen::Vector4d ground_plane = Eigen::Vector4d::Zero();
  bool ground_plane_found = false;
  TraversabilityGrid grid;

  std::size_t num_input = 0;             ///< points given to build_map()
  std::size_t num_nonfinite_dropped = 0; ///< NaN/Inf points dropped by the sanitise stage
  std::size_t num_height_filtered = 0;   ///< points dropped by the height filter
  /// Wall-clock seconds per stage, in pipeline order.
  std::vector<std::pair<std::string, double>> timings;
};

/// Builds the traversability map of `points` ((N,3), input frame) for
/// `robot`.  Throws std::invalid_argument for an empty cloud, all-non-finite
/// points, too few points for a plane fit, or an invalid config/profile.
TraversabilityMap build_map(const Eigen::Ref<const Points3>& points, const RobotProfile& robot,
                            const TraversabilityConfig& config = {});

}  // namespace mmnav

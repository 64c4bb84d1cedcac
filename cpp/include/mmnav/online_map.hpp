// Online traversability map: a rolling 2.5D map updated scan by scan while
// the robot drives (issue 12).  Public API only; PCL stays inside cpp/src.
// Frames: scans and poses in the world frame (ENU, metres); snapshot() is in
// the same frame.  The update rules (which cells a scan changes, how seen-
// through space is cleared, what a snapshot computes, how it differs from
// build_map) are in docs/traversability.md, "Online map".
//
// Thread safety: one OnlineMap must not be used from two threads at once;
// different OnlineMaps are independent.  insert() and snapshot() use OpenMP
// (config.map.num_threads).
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/robot_profile.hpp"
#include "mmnav/traversability_map.hpp"
#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <limits>
#include <memory>

namespace mmnav {

/// Settings of an OnlineMap.  validate() is the one place they are checked.
struct OnlineMapConfig {
  /// The map stages, as for build_map.  OnlineMap needs voxel_size > 0 (the
  /// voxels are what it stores) and grid_resolution an integer multiple of
  /// voxel_size (so every voxel lies in one grid cell).  The height filter
  /// (stage 3) is not applied.
  TraversabilityConfig map;
  /// [m] edge of the square window, centred on the latest sensor position,
  /// that the map keeps; cells that leave it are dropped (bounded memory).
  double window_size = 100.0;
  /// Ray casting from the sensor: stored voxels that a scan's rays pass
  /// through are removed (cells seen through become free space).
  bool clear_seen_through = true;
  /// [m] a ray removes no voxel whose height lies within this of the ray's
  /// own endpoint height: grazing rays over a floor do not carve it.
  double clear_tolerance = 0.1;
  /// [m] a re-observed voxel's centroid (the running mean of its points) is
  /// taken over, and its cell recomputed, when it has moved more than this
  /// since it was last taken over; 0 = on every change (the snapshot then
  /// equals build_map on the accumulated points).
  double update_tolerance = 0.005;
  /// Frame anchor: when has_anchor, the internal float32 frame is centred on
  /// `anchor` [m, world] (cells and voxels lie on multiples of their edge
  /// from it); otherwise on the first points inserted, by build_map's rule
  /// (the median point, shifted by half a cell in x and y).
  bool has_anchor = false;
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();

  /// Throws std::invalid_argument naming the field, bound and value.
  void validate() const;
  /// validate() plus the checks of map.validate(robot).
  void validate(const RobotProfile& robot) const;
};

/// What one insert() did.
struct InsertStats {
  std::size_t num_points = 0;             ///< rows given
  std::size_t num_nonfinite_dropped = 0;  ///< rows with a NaN or Inf coordinate, dropped
  std::size_t num_outside_window = 0;     ///< finite rows outside the window, dropped
  std::size_t num_voxels_cleared = 0;     ///< stored voxels removed by ray casting
  std::size_t num_cells_changed = 0;      ///< cells whose voxels changed
  std::size_t num_cells_updated = 0;      ///< cells whose levels were recomputed (changed cells and their halo)
  /// cells whose stored levels the recomputation replaced (it moved them by
  /// more than update_tolerance; the others keep their levels bit for bit)
  std::size_t num_cells_replaced = 0;
  double seconds = 0.0;                   ///< [s] wall-clock time of the call
  double seconds_clear = 0.0;             ///< [s] of which ray casting
  double seconds_region = 0.0;            ///< [s] of which stages 6-8 over the changed region
  double seconds_normals = 0.0;           ///< [s] of which (within seconds_region) outliers and normals
};

/// A traversability map that grows scan by scan.  insert() stores the scan's
/// points as voxel centroids, clears what the rays saw through, and
/// recomputes stages 6-8 of build_map (outliers, normals, levels, Eq. 3
/// slope, step, roughness, clearance, level and point labels) for the cells
/// whose result can change.  snapshot() adds the two region-wide rules of
/// stage 9, stage 10 and the ground plane, and returns a TraversabilityMap.
class OnlineMap {
 public:
  /// Throws std::invalid_argument for an invalid robot or config.
  explicit OnlineMap(const RobotProfile& robot, const OnlineMapConfig& config = {});
  ~OnlineMap();
  OnlineMap(OnlineMap&&) noexcept;
  OnlineMap& operator=(OnlineMap&&) noexcept;
  OnlineMap(const OnlineMap&) = delete;
  OnlineMap& operator=(const OnlineMap&) = delete;

  /// Inserts a scan: `points` (N,3) [m] world frame, `sensor_to_world` the
  /// 4x4 homogeneous transform of the sensor (its translation is the ray
  /// origin).  `stamp` [s] is optional (NaN = none); stamps that go
  /// backwards are refused.  An empty scan changes nothing.  Throws
  /// std::invalid_argument for a non-finite or non-rigid pose or a stamp
  /// earlier than the last one; NaN/Inf rows are dropped and counted.
  InsertStats insert(const Eigen::Ref<const Points3>& points, const Eigen::Matrix4d& sensor_to_world,
                     double stamp = std::numeric_limits<double>::quiet_NaN(), const CancelCheck& cancel = {});
  /// As above with the pose as [x, y, z, qw, qx, qy, qz] (quaternion
  /// normalised; a zero quaternion is refused).
  InsertStats insert(const Eigen::Ref<const Points3>& points, const Eigen::Matrix<double, 7, 1>& pose_xyz_wxyz,
                     double stamp = std::numeric_limits<double>::quiet_NaN(), const CancelCheck& cancel = {});
  /// Seeds the map with a prior cloud (N,3) [m], world frame, without ray
  /// casting (no sensor pose); later scans update it.
  InsertStats insert_prior(const Eigen::Ref<const Points3>& points, const CancelCheck& cancel = {});
  /// Seeds the map with a prior map's points (TraversabilityMap::points).
  InsertStats insert_prior(const TraversabilityMap& prior, const CancelCheck& cancel = {});

  /// The map of the window's stored points.  Equal to build_map on those
  /// points up to the differences listed in docs/traversability.md.
  TraversabilityMap snapshot(const CancelCheck& cancel = {}) const;

  std::size_t num_voxels() const;               ///< voxels stored in the window
  std::size_t num_cells() const;                ///< occupied cells in the window
  std::size_t num_nonfinite_dropped() const;    ///< NaN/Inf rows dropped over all inserts
  std::size_t num_voxels_cleared() const;       ///< voxels removed by ray casting over all inserts
  std::size_t num_scans() const;                ///< insert() calls that stored points
  bool anchored() const;                        ///< whether the frame anchor is set (after the first points)
  Eigen::Vector3d anchor() const;               ///< [m] frame anchor, world (zeros before the first points)
  /// [m] window min corner (x, y) and edge; the window follows the sensor.
  Eigen::Vector3d window() const;
  const OnlineMapConfig& config() const;
  const RobotProfile& robot() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mmnav

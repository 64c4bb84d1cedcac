// Windows of a cloud mapped in the frame of the whole cloud, so that maps of
// overlapping windows (tiles with a halo) agree with build_map() of the whole
// cloud on the cells a window owns.  Used by mmnav.build_map_tiled
// (python/mmnav/tiled.py); the stage-by-stage analysis of what is local and
// what is global is in docs/tiled_maps.md.  Public API only, Eigen only.
// Frames: points in and out are in the caller's (input) world frame, ENU, metres.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/robot_profile.hpp"
#include "mmnav/traversability_map.hpp"
#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <string>

namespace mmnav {

/// What build_map() derives from the whole cloud before it maps it: the
/// recentring offset (stage 2), the height filter's columns and bands
/// (stage 3) and the voxel grid method (stage 4).  A caller that streams a
/// cloud computes these once (python/mmnav/tiled.py) and maps each window
/// with them.
struct MapFrame {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  ///< [m] recentring offset c of the whole cloud, input frame
  /// [m] recentred (float32) min x, min y of the whole cloud's finite points:
  /// the corner of height filter column (0, 0).
  double column_x0 = 0.0;
  double column_y0 = 0.0;
  double column_cell = 0.0;  ///< [m] column edge (config.height_filter_cell_size, doubled while over 2^22 columns)
  int ncx = 0;               ///< columns along x
  int ncy = 0;               ///< columns along y
  /// (ncx*ncy,) [m] recentred band of each column: a point is kept when
  /// lo <= z <= hi (the 3x3 references minus height_filter_below, plus
  /// height_filter_above; +inf/-inf for a column without neighbours).
  Eigen::VectorXf column_lo;
  Eigen::VectorXf column_hi;
  /// Stage 4 method of the whole cloud: "pcl", "hashed" or "none".
  std::string downsample_method = "pcl";

  /// Throws std::invalid_argument naming the field and the problem.
  void validate(const TraversabilityConfig& config) const;
};

/// build_map() of `points` ((N,3), input frame; a window of a larger cloud,
/// all finite) with stages 2-4 taken from `frame` instead of from `points`.
/// Stage 5 (the ground plane) is not run (ground_plane_found = false): it is
/// global, fit_ground_plane_in_frame() fits it from a subsample of the whole
/// cloud.  Stages 6-10 are build_map()'s own.  A window with fewer than 3
/// points left after the height filter or the voxel grid gives an empty map
/// (no points, no grid cells) instead of an error.  Throws
/// std::invalid_argument for a bad config, profile or frame.
TraversabilityMap build_map_window(const Eigen::Ref<const Points3>& points, const RobotProfile& robot,
                                   const TraversabilityConfig& config, const MapFrame& frame,
                                   const CancelCheck& cancel = {});

/// Stage 5 of build_map() on `points` ((N,3), input frame; a subsample of
/// the whole cloud after stages 3-4) recentred by `centroid` [m]: sets
/// out.ground_plane (input frame) and out.ground_plane_found.
void fit_ground_plane_in_frame(const Eigen::Ref<const Points3>& points, const TraversabilityConfig& config,
                               const Eigen::Vector3d& centroid, TraversabilityMap& out);

}  // namespace mmnav

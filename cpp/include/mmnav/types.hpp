// Common value types of mmnav.  Frames follow ROS REP-103: x forward, y left,
// z up, in an ENU world frame; all lengths in metres, all angles in radians.
#pragma once

#include <Eigen/Core>

#include <cstdint>

namespace mmnav {

/// N x 3 points, one per row, in the world (input) frame [m].  This is the
/// layout numpy's (N, 3) float64 C-contiguous arrays have, so bindings map it
/// without copying.
using Points3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// Per-point / per-cell traversability label.
enum class Label : std::uint8_t {
  Free = 0,      ///< navigable: belongs to C_free (paper Sec. 2.1)
  Obstacle = 1,  ///< not navigable: belongs to C_obs
};

/// Vector of labels, one byte each (values of Label).
using LabelVector = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, 1>;

}  // namespace mmnav

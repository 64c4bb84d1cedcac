// Helpers shared by the C++ tests: obstacle geometry and angle wrapping,
// written once so that every test builds its scenes the same way.
#pragma once

#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace mmnav_test {

/// (ny, nx) obstacle / free mask for heightmap_to_map().
using Mask = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>;

/// Angle [rad] normalised to (-pi, pi].
inline double wrap(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a <= -M_PI) a += 2 * M_PI;
  return a;
}

inline mmnav::Points3 to_points(const std::vector<Eigen::Vector3d>& v) {
  mmnav::Points3 p(static_cast<Eigen::Index>(v.size()), 3);
  for (std::size_t i = 0; i < v.size(); ++i) p.row(static_cast<Eigen::Index>(i)) = v[i].transpose();
  return p;
}

/// Points of a vertical wall from (xa, ya) to (xb, yb) [m], `step` [m] apart
/// along it and 0.1 m apart in z over [z0, z1] [m].
inline void add_wall(std::vector<Eigen::Vector3d>& pts, double xa, double ya, double xb, double yb, double z0 = 0.0,
                     double z1 = 1.0, double step = 0.05) {
  const double len = std::hypot(xb - xa, yb - ya);
  const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
  for (int i = 0; i <= n; ++i)
    for (double z = z0; z <= z1 + 1e-9; z += 0.1)
      pts.emplace_back(xa + (xb - xa) * i / n, ya + (yb - ya) * i / n, z);
}

}  // namespace mmnav_test

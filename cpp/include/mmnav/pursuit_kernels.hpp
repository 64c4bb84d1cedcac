// Per-step kernels of the Python pure pursuit controller and its rollout
// (python/mmnav/controller.py, python/mmnav/trajectory.py; docs/controller.md,
// "Speed").  The controller's logic stays in Python; these are the two loops
// that dominate its time, written out with the same arithmetic in the same
// order as the Python reference kept in the tests (bit-identical on x86-64
// without FMA contraction; tests/python/test_pursuit_kernels.py checks them
// to 1e-12).
//
// Frames: world ENU (REP-103), metres.  Neither class holds Python objects;
// both are read-only after construction, so concurrent queries are safe.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

namespace mmnav {

/// The segments of a reference path (its merged points), for the monotone
/// forward projection of the controller (docs/controller.md, step 1).
class PathProjector {
 public:
  /// Segment j runs from (x[j], y[j], z[j]) along the unit direction
  /// (ux[j], uy[j], uz[j]) for length[j] > 0 [m]; arc_start[j] [m] is the
  /// arc length at its start.  All vectors have the same size (the segment
  /// count, possibly 0).  Throws std::invalid_argument otherwise.
  PathProjector(std::vector<double> arc_start, std::vector<double> x, std::vector<double> y,
                std::vector<double> z, std::vector<double> ux, std::vector<double> uy, std::vector<double> uz,
                std::vector<double> length);

  /// Nearest point to (px, py, pz) [m] on the segments from `segment` on whose
  /// start lies within `window` [m] of arc length past `progress` [m], each
  /// clamped to arc lengths in [progress, progress + window] (earliest segment
  /// on ties).  Returns (segment of the nearest point, max(progress, its arc
  /// length)); (segment, progress) unchanged for a path without segments.
  std::pair<std::int64_t, double> project_forward(std::int64_t segment, double progress, double window, double px,
                                                  double py, double pz) const;

  std::size_t size() const { return arc_start_.size(); }
  const std::vector<double>& arc_start() const { return arc_start_; }
  const std::vector<double>& x() const { return x_; }
  const std::vector<double>& y() const { return y_; }
  const std::vector<double>& z() const { return z_; }
  const std::vector<double>& ux() const { return ux_; }
  const std::vector<double>& uy() const { return uy_; }
  const std::vector<double>& uz() const { return uz_; }
  const std::vector<double>& length() const { return length_; }

 private:
  std::vector<double> arc_start_, x_, y_, z_, ux_, uy_, uz_, length_;
};

/// Ground height and normal under a robot from surface vertices and unit
/// normals (mmnav.TerrainSurface's query; docs/controller.md, "Rollout").
/// The nearest vertex in 3D (3x3 cells of a 2D grid hash, then rings up to
/// 4 cells, then all vertices) picks the level; the tangent planes of the
/// vertices within blend_cells cells (horizontally) whose height at (x, y) is
/// within level_gap of that vertex's plane are blended with the weight
/// (1 - d^2/R^2)^2, R = blend_cells * cell.
class TerrainGround {
 public:
  using Points = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

  /// positions (V, 3) [m], V >= 1, and normals (V, 3), unit and pointing up
  /// (nz >= 0); cell [m] > 0; level_gap [m] > 0; blend_cells in [1, 4].  The
  /// grid origin is the smallest x and y.  Throws std::invalid_argument.
  TerrainGround(const Points& positions, const Points& normals, double cell, double level_gap, int blend_cells);

  /// Index of the vertex nearest (3D) to (x, y, z) [m] (the first on ties, in
  /// cell order then vertex order).
  std::int64_t nearest(double x, double y, double z) const;

  /// (z_ground [m], nx, ny, nz) at (x, y) [m]; z [m] picks the level.
  std::array<double, 4> ground(double x, double y, double z) const;

  double cell() const { return cell_; }
  std::size_t size() const { return static_cast<std::size_t>(px_.size()); }

 private:
  const std::vector<std::int32_t>* bucket(std::int64_t i, std::int64_t j) const;
  /// Lowers `best` [m^2] and `bk` to the vertex of `cell` nearest (x, y, z), the first on ties.
  void scan_bucket(const std::vector<std::int32_t>& cell, double x, double y, double z, double& best,
                   std::int64_t& bk) const;
  std::int64_t nearest_far(double x, double y, double z, std::int64_t ci, std::int64_t cj, double best,
                           std::int64_t bk) const;
  std::array<double, 4> blend_planes(double x, double y, double z_level, std::int64_t k_level) const;

  double cell_, level_gap_, blend_radius_, x0_, y0_;
  int blend_ring_;
  std::vector<double> px_, py_, pz_, nx_, ny_, nz_, inv_nz_;
  std::unordered_map<std::int64_t, std::vector<std::int32_t>> buckets_;
};

}  // namespace mmnav

#include "mmnav/pursuit_kernels.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mmnav {
namespace {

std::int64_t cell_key(std::int64_t i, std::int64_t j) {
  return static_cast<std::int64_t>((static_cast<std::uint64_t>(i) << 32) ^ static_cast<std::uint32_t>(j));
}

}  // namespace

PathProjector::PathProjector(std::vector<double> arc_start, std::vector<double> x, std::vector<double> y,
                             std::vector<double> z, std::vector<double> ux, std::vector<double> uy,
                             std::vector<double> uz, std::vector<double> length)
    : arc_start_(std::move(arc_start)),
      x_(std::move(x)),
      y_(std::move(y)),
      z_(std::move(z)),
      ux_(std::move(ux)),
      uy_(std::move(uy)),
      uz_(std::move(uz)),
      length_(std::move(length)) {
  const std::size_t n = arc_start_.size();
  if (x_.size() != n || y_.size() != n || z_.size() != n || ux_.size() != n || uy_.size() != n ||
      uz_.size() != n || length_.size() != n) {
    throw std::invalid_argument("PathProjector: every segment array must have " + std::to_string(n) +
                                " entries (the size of arc_start)");
  }
}

std::pair<std::int64_t, double> PathProjector::project_forward(std::int64_t segment, double progress, double window,
                                                               double px, double py, double pz) const {
  const auto n = static_cast<std::int64_t>(arc_start_.size());
  if (n == 0) return {segment, progress};
  if (segment < 0 || segment >= n) {
    throw std::invalid_argument("PathProjector.project_forward: segment must be in [0, " + std::to_string(n - 1) +
                                "], got " + std::to_string(segment));
  }
  const double s0 = progress;
  const double s_lim = s0 + window;
  double best = std::numeric_limits<double>::infinity();
  std::int64_t bj = segment;
  double bs = s0;
  for (std::int64_t j = segment; j < n; ++j) {
    const double sj = arc_start_[j];
    if (sj > s_lim) break;
    const double ex = ux_[j], ey = uy_[j], ez = uz_[j];
    const double dx = px - x_[j];
    const double dy = py - y_[j];
    const double dz = pz - z_[j];
    double tau = dx * ex + dy * ey + dz * ez;
    double lo = s0 - sj;
    if (lo < 0.0) lo = 0.0;
    if (tau < lo) tau = lo;
    double hi = s_lim - sj;
    if (hi > length_[j]) hi = length_[j];
    if (tau > hi) tau = hi;
    const double rx = dx - tau * ex;
    const double ry = dy - tau * ey;
    const double rz = dz - tau * ez;
    const double dd = rx * rx + ry * ry + rz * rz;
    if (dd < best) {
      best = dd;
      bj = j;
      bs = sj + tau;
    }
  }
  return {bj, bs > s0 ? bs : s0};
}

TerrainGround::TerrainGround(const Points& positions, const Points& normals, double cell, double level_gap,
                             int blend_cells)
    : cell_(cell), level_gap_(level_gap), blend_radius_(blend_cells * cell), blend_ring_(blend_cells) {
  const auto v = positions.rows();
  if (v < 1) throw std::invalid_argument("TerrainGround: positions must hold at least one vertex, got 0");
  if (normals.rows() != v) {
    throw std::invalid_argument("TerrainGround: normals must have " + std::to_string(v) + " rows (as positions), got " +
                                std::to_string(normals.rows()));
  }
  if (v > std::numeric_limits<std::int32_t>::max()) {
    throw std::invalid_argument("TerrainGround: at most 2^31 - 1 vertices, got " + std::to_string(v));
  }
  if (!(cell > 0.0) || !std::isfinite(cell)) {
    throw std::invalid_argument("TerrainGround: cell must be > 0 [m], got " + std::to_string(cell));
  }
  if (!(level_gap > 0.0) || !std::isfinite(level_gap)) {
    throw std::invalid_argument("TerrainGround: level_gap must be > 0 [m], got " + std::to_string(level_gap));
  }
  if (blend_cells < 1 || blend_cells > 4) {
    throw std::invalid_argument("TerrainGround: blend_cells must be in [1, 4], got " + std::to_string(blend_cells));
  }
  if (!positions.allFinite() || !normals.allFinite()) {
    throw std::invalid_argument("TerrainGround: positions and normals must be finite, got NaN or Inf");
  }
  x0_ = positions.col(0).minCoeff();
  y0_ = positions.col(1).minCoeff();
  px_.resize(v);
  py_.resize(v);
  pz_.resize(v);
  nx_.resize(v);
  ny_.resize(v);
  nz_.resize(v);
  inv_nz_.resize(v);
  for (Eigen::Index k = 0; k < v; ++k) {
    px_[k] = positions(k, 0);
    py_[k] = positions(k, 1);
    pz_[k] = positions(k, 2);
    nx_[k] = normals(k, 0);
    ny_[k] = normals(k, 1);
    nz_[k] = normals(k, 2);
    inv_nz_[k] = 1.0 / std::max(nz_[k], 1e-3);
    const auto i = static_cast<std::int64_t>(std::floor((px_[k] - x0_) / cell));
    const auto j = static_cast<std::int64_t>(std::floor((py_[k] - y0_) / cell));
    buckets_[cell_key(i, j)].push_back(static_cast<std::int32_t>(k));  // ascending vertex order per cell
  }
}

const std::vector<std::int32_t>* TerrainGround::bucket(std::int64_t i, std::int64_t j) const {
  const auto it = buckets_.find(cell_key(i, j));
  return it == buckets_.end() ? nullptr : &it->second;
}

void TerrainGround::scan_bucket(const std::vector<std::int32_t>& cell, double x, double y, double z, double& best,
                                std::int64_t& bk) const {
  for (const std::int32_t k : cell) {
    const double dx = px_[k] - x;
    const double dy = py_[k] - y;
    const double dz = pz_[k] - z;
    const double dd = dx * dx + dy * dy + dz * dz;
    if (dd < best) {
      best = dd;
      bk = k;
    }
  }
}

std::int64_t TerrainGround::nearest(double x, double y, double z) const {
  const double c = cell_;
  const auto ci = static_cast<std::int64_t>(std::floor((x - x0_) / c));
  const auto cj = static_cast<std::int64_t>(std::floor((y - y0_) / c));
  double best = std::numeric_limits<double>::infinity();
  std::int64_t bk = -1;
  for (std::int64_t i = ci - 1; i <= ci + 1; ++i) {
    for (std::int64_t j = cj - 1; j <= cj + 1; ++j) {
      const auto* b = bucket(i, j);
      if (b == nullptr) continue;
      scan_bucket(*b, x, y, z, best, bk);
    }
  }
  // the query lies in the centre cell of the 3x3 block: any vertex outside is >= cell away
  if (bk >= 0 && best <= c * c) return bk;
  return nearest_far(x, y, z, ci, cj, best, bk);
}

std::int64_t TerrainGround::nearest_far(double x, double y, double z, std::int64_t ci, std::int64_t cj, double best,
                                        std::int64_t bk) const {
  const double c = cell_;
  for (std::int64_t ring = 2; ring <= 4; ++ring) {
    for (std::int64_t i = ci - ring; i <= ci + ring; ++i) {
      const bool edge_i = i == ci - ring || i == ci + ring;
      for (std::int64_t j = cj - ring; j <= cj + ring; ++j) {
        if (!edge_i && j != cj - ring && j != cj + ring) continue;
        const auto* b = bucket(i, j);
        if (b == nullptr) continue;
        scan_bucket(*b, x, y, z, best, bk);
      }
    }
    // every vertex outside ring r lies >= r * cell away in x or y
    const double reach = static_cast<double>(ring) * c;
    if (bk >= 0 && best <= reach * reach) return bk;
  }
  best = std::numeric_limits<double>::infinity();
  bk = 0;
  for (std::size_t k = 0; k < px_.size(); ++k) {
    const double dx = px_[k] - x;
    const double dy = py_[k] - y;
    const double dz = pz_[k] - z;
    const double dd = dx * dx + dy * dy + dz * dz;
    if (dd < best) {
      best = dd;
      bk = static_cast<std::int64_t>(k);
    }
  }
  return bk;
}

std::array<double, 4> TerrainGround::ground(double x, double y, double z) const {
  const std::int64_t k = nearest(x, y, z);
  const double dz = (nx_[k] * (x - px_[k]) + ny_[k] * (y - py_[k])) / std::max(nz_[k], 1e-3);
  return blend_planes(x, y, pz_[k] - dz, k);
}

std::array<double, 4> TerrainGround::blend_planes(double x, double y, double z_level, std::int64_t k_level) const {
  const double c = cell_;
  const auto ci = static_cast<std::int64_t>(std::floor((x - x0_) / c));
  const auto cj = static_cast<std::int64_t>(std::floor((y - y0_) / c));
  const double r2 = blend_radius_ * blend_radius_;
  const std::int64_t m = blend_ring_;
  double sw = 0.0, sz = 0.0, sx = 0.0, sy = 0.0, snz = 0.0;
  for (std::int64_t i = ci - m; i <= ci + m; ++i) {
    for (std::int64_t j = cj - m; j <= cj + m; ++j) {
      const auto* b = bucket(i, j);
      if (b == nullptr) continue;
      for (const std::int32_t k : *b) {
        const double dx = x - px_[k];
        const double dy = y - py_[k];
        const double dd = dx * dx + dy * dy;
        if (dd >= r2) continue;
        const double h = pz_[k] - (nx_[k] * dx + ny_[k] * dy) * inv_nz_[k];
        if (std::abs(h - z_level) > level_gap_) continue;
        double w = 1.0 - dd / r2;
        w *= w;
        sw += w;
        sz += w * h;
        sx += w * nx_[k];
        sy += w * ny_[k];
        snz += w * nz_[k];
      }
    }
  }
  if (sw <= 0.0) return {z_level, nx_[k_level], ny_[k_level], nz_[k_level]};
  const double norm = std::sqrt(sx * sx + sy * sy + snz * snz);
  return {sz / sw, sx / norm, sy / norm, snz / norm};
}

}  // namespace mmnav

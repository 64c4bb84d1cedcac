// Column-bucketed exact radius search and the 64-bit voxel grid used by the
// traversability map (see map_internal.hpp).
#include "map_internal.hpp"

#include <pcl/common/common.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

namespace mmnav::detail {

namespace {
/// First entry of the z-sorted range [b, e) with z >= zlo.
template <class It>
It lower_z(It b, It e, float zlo) {
  return std::lower_bound(b, e, zlo, [](const auto& entry, float z) { return entry.z < z; });
}
}  // namespace

ColumnSearch::ColumnSearch(double cell, std::int64_t max_columns)
    : pcl::search::Search<pcl::PointXYZ>("ColumnSearch", false), cell_(cell), max_columns_(max_columns) {}

void ColumnSearch::setInputCloud(const PointCloudConstPtr& cloud, const IndicesConstPtr& indices) {
  input_ = cloud;
  indices_ = indices;
  const auto& pts = *cloud;
  const std::size_t n = indices ? indices->size() : pts.size();
  auto at = [&](std::size_t k) -> const pcl::PointXYZ& { return pts[indices ? (*indices)[k] : k]; };
  sorted_.assign(n, Entry{0.f, 0.f, 0.f, 0});
  if (n == 0) {
    ncx_ = ncy_ = 0;
    col_start_.assign(1, 0);
    return;
  }
  double xmin = std::numeric_limits<double>::infinity(), ymin = xmin;
  double xmax = -xmin, ymax = -xmin;
  for (std::size_t k = 0; k < n; ++k) {
    const auto& p = at(k);
    xmin = std::min<double>(xmin, p.x);
    xmax = std::max<double>(xmax, p.x);
    ymin = std::min<double>(ymin, p.y);
    ymax = std::max<double>(ymax, p.y);
  }
  xmin_ = xmin;
  ymin_ = ymin;
  // Enlarge the column edge until the column count fits the cap.
  for (;;) {
    const double fx = std::floor((xmax - xmin) / cell_) + 1.0;
    const double fy = std::floor((ymax - ymin) / cell_) + 1.0;
    if (fx * fy <= static_cast<double>(max_columns_)) {
      ncx_ = static_cast<int>(fx);
      ncy_ = static_cast<int>(fy);
      break;
    }
    cell_ *= std::sqrt(fx * fy / static_cast<double>(max_columns_)) * 1.01;
  }
  const std::size_t ncol = static_cast<std::size_t>(ncx_) * static_cast<std::size_t>(ncy_);
  std::vector<int> col(n);
  col_start_.assign(ncol + 1, 0);
  for (std::size_t k = 0; k < n; ++k) {
    const auto& p = at(k);
    const int ix = std::min(ncx_ - 1, static_cast<int>((p.x - xmin_) / cell_));
    const int iy = std::min(ncy_ - 1, static_cast<int>((p.y - ymin_) / cell_));
    col[k] = iy * ncx_ + ix;
    ++col_start_[col[k] + 1];
  }
  std::partial_sum(col_start_.begin(), col_start_.end(), col_start_.begin());
  std::vector<int> fill(col_start_.begin(), col_start_.end() - 1);
  std::vector<int> order(n);
  for (std::size_t k = 0; k < n; ++k) order[fill[col[k]]++] = static_cast<int>(k);
  // Sort each column by z (then by index, so ties are deterministic).
  for (std::size_t c = 0; c < ncol; ++c) {
    auto b = order.begin() + col_start_[c], e = order.begin() + col_start_[c + 1];
    if (e - b > 1)
      std::sort(b, e, [&](int a, int bb) {
        const float za = at(a).z, zb = at(bb).z;
        return za < zb || (za == zb && a < bb);
      });
  }
  for (std::size_t s = 0; s < n; ++s) {
    const auto& p = at(static_cast<std::size_t>(order[s]));
    sorted_[s] = Entry{p.x, p.y, p.z, indices ? (*indices)[static_cast<std::size_t>(order[s])] : order[s]};
  }
}

int ColumnSearch::radiusSearch(const pcl::PointXYZ& point, double radius, pcl::Indices& k_indices,
                               std::vector<float>& k_sqr_distances, unsigned int max_nn) const {
  k_indices.clear();
  k_sqr_distances.clear();
  if (ncx_ == 0 || !std::isfinite(point.x) || !std::isfinite(point.y) || !std::isfinite(point.z)) return 0;
  const float r = static_cast<float>(radius), r2 = r * r;
  const int ix0 = std::max(0, static_cast<int>(std::floor((point.x - radius - xmin_) / cell_)));
  const int ix1 = std::min(ncx_ - 1, static_cast<int>(std::floor((point.x + radius - xmin_) / cell_)));
  const int iy0 = std::max(0, static_cast<int>(std::floor((point.y - radius - ymin_) / cell_)));
  const int iy1 = std::min(ncy_ - 1, static_cast<int>(std::floor((point.y + radius - ymin_) / cell_)));
  if (ix0 > ix1 || iy0 > iy1) return 0;
  const float zlo = point.z - r, zhi = point.z + r;
  // Size the outputs for every candidate, then fill them branch-free: each
  // candidate is written and kept (count advanced) only if within radius.
  std::size_t total = 0;
  for (int iy = iy0; iy <= iy1; ++iy)
    total += static_cast<std::size_t>(col_start_[iy * ncx_ + ix1 + 1] - col_start_[iy * ncx_ + ix0]);
  k_indices.resize(total);
  k_sqr_distances.resize(total);
  std::size_t count = 0;
  for (int iy = iy0; iy <= iy1; ++iy) {
    // The columns ix0..ix1 of one row are contiguous in sorted_.
    for (int ix = ix0; ix <= ix1; ++ix) {
      const int c = iy * ncx_ + ix;
      auto b = sorted_.begin() + col_start_[c];
      const auto e = sorted_.begin() + col_start_[c + 1];
      if (e - b > 24) b = lower_z(b, e, zlo);  // tall columns (walls): skip to the z window
      for (auto it = b; it != e && it->z <= zhi; ++it) {
        const float dx = it->x - point.x, dy = it->y - point.y, dz = it->z - point.z;
        const float d2 = dx * dx + dy * dy + dz * dz;
        k_indices[count] = it->index;
        k_sqr_distances[count] = d2;
        count += d2 <= r2;
      }
    }
  }
  if (max_nn > 0 && count > max_nn) count = max_nn;
  k_indices.resize(count);
  k_sqr_distances.resize(count);
  if (sorted_results_) sortResults(k_indices, k_sqr_distances);
  return static_cast<int>(count);
}

int ColumnSearch::nearestKSearch(const pcl::PointXYZ& point, int k, pcl::Indices& k_indices,
                                 std::vector<float>& k_sqr_distances) const {
  k_indices.clear();
  k_sqr_distances.clear();
  if (k <= 0 || sorted_.empty() || !std::isfinite(point.x) || !std::isfinite(point.y) || !std::isfinite(point.z))
    return 0;
  const std::size_t want = std::min<std::size_t>(static_cast<std::size_t>(k), sorted_.size());
  // Grow the radius until it holds k points; the k nearest then lie inside it.
  double radius = cell_;
  pcl::Indices idx;
  std::vector<float> d2;
  for (;;) {
    radiusSearch(point, radius, idx, d2, 0);
    if (idx.size() >= want) break;
    radius *= 2.0;
  }
  std::vector<std::size_t> order(idx.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(want), order.end(),
                    [&](std::size_t a, std::size_t b) { return d2[a] < d2[b] || (d2[a] == d2[b] && idx[a] < idx[b]); });
  for (std::size_t i = 0; i < want; ++i) {
    k_indices.push_back(idx[order[i]]);
    k_sqr_distances.push_back(d2[order[i]]);
  }
  return static_cast<int>(want);
}

int ColumnSearch::countNeighbors(int index, double radius, int cap) const {
  const pcl::PointXYZ& point = (*input_)[static_cast<std::size_t>(index)];
  const float r = static_cast<float>(radius), r2 = r * r;
  const int ix0 = std::max(0, static_cast<int>(std::floor((point.x - radius - xmin_) / cell_)));
  const int ix1 = std::min(ncx_ - 1, static_cast<int>(std::floor((point.x + radius - xmin_) / cell_)));
  const int iy0 = std::max(0, static_cast<int>(std::floor((point.y - radius - ymin_) / cell_)));
  const int iy1 = std::min(ncy_ - 1, static_cast<int>(std::floor((point.y + radius - ymin_) / cell_)));
  const int own_x = std::min(ncx_ - 1, std::max(0, static_cast<int>((point.x - xmin_) / cell_)));
  const int own_y = std::min(ncy_ - 1, std::max(0, static_cast<int>((point.y - ymin_) / cell_)));
  const float zlo = point.z - r, zhi = point.z + r;
  int count = 0;
  auto scan = [&](int c) {
    auto b = sorted_.begin() + col_start_[c];
    const auto e = sorted_.begin() + col_start_[c + 1];
    if (e - b > 24) b = lower_z(b, e, zlo);
    for (auto it = b; it != e && it->z <= zhi; ++it) {
      if (it->index == index) continue;
      const float dx = it->x - point.x, dy = it->y - point.y, dz = it->z - point.z;
      if (dx * dx + dy * dy + dz * dz <= r2 && ++count >= cap) return true;
    }
    return false;
  };
  // The point's own column first: on a dense surface it settles the answer.
  if (scan(own_y * ncx_ + own_x)) return count;
  for (int iy = iy0; iy <= iy1; ++iy)
    for (int ix = ix0; ix <= ix1; ++ix)
      if ((ix != own_x || iy != own_y) && scan(iy * ncx_ + ix)) return count;
  return count;
}

bool pcl_voxel_grid_would_overflow(const pcl::PointCloud<pcl::PointXYZ>& cloud, float leaf) {
  if (cloud.empty()) return false;
  Eigen::Vector4f mn, mx;
  pcl::getMinMax3D(cloud, mn, mx);
  const float inv = 1.0f / leaf;
  // pcl::VoxelGrid's own test (voxel count > INT32_MAX) ...
  double count = 1.0;
  for (int a = 0; a < 3; ++a) count *= std::floor(static_cast<double>((mx[a] - mn[a]) * inv)) + 1.0;
  if (count > static_cast<double>(std::numeric_limits<std::int32_t>::max())) return true;
  // ... and its int casts of floor(min/leaf), floor(max/leaf).
  for (int a = 0; a < 3; ++a)
    if (std::fabs(static_cast<double>(mn[a]) * inv) > 1e9 || std::fabs(static_cast<double>(mx[a]) * inv) > 1e9)
      return true;
  return false;
}

void voxel_grid_hashed(const pcl::PointCloud<pcl::PointXYZ>& in, float leaf, pcl::PointCloud<pcl::PointXYZ>& out) {
  out.clear();
  const std::size_t n = in.size();
  if (n == 0) return;
  const float inv = 1.0f / leaf;
  Eigen::Vector4f mn, mx;
  pcl::getMinMax3D(in, mn, mx);
  std::int64_t min_b[3];
  for (int a = 0; a < 3; ++a) min_b[a] = static_cast<std::int64_t>(std::floor(mn[a] * inv));
  struct Key {
    std::int64_t k, j, i;  // PCL's linear index orders by z, then y, then x voxel
    int idx;
  };
  std::vector<Key> keys(n);
  for (std::size_t q = 0; q < n; ++q) {
    const auto& p = in[q];
    keys[q] = {static_cast<std::int64_t>(std::floor(p.z * inv)) - min_b[2],
               static_cast<std::int64_t>(std::floor(p.y * inv)) - min_b[1],
               static_cast<std::int64_t>(std::floor(p.x * inv)) - min_b[0], static_cast<int>(q)};
  }
  std::sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) {
    if (a.k != b.k) return a.k < b.k;
    if (a.j != b.j) return a.j < b.j;
    if (a.i != b.i) return a.i < b.i;
    return a.idx < b.idx;
  });
  for (std::size_t b = 0; b < n;) {
    std::size_t e = b;
    double sx = 0, sy = 0, sz = 0;
    while (e < n && keys[e].k == keys[b].k && keys[e].j == keys[b].j && keys[e].i == keys[b].i) {
      const auto& p = in[static_cast<std::size_t>(keys[e].idx)];
      sx += p.x;
      sy += p.y;
      sz += p.z;
      ++e;
    }
    const double m = static_cast<double>(e - b);
    out.push_back(pcl::PointXYZ(static_cast<float>(sx / m), static_cast<float>(sy / m), static_cast<float>(sz / m)));
    b = e;
  }
  out.width = static_cast<std::uint32_t>(out.size());
  out.height = 1;
  out.is_dense = true;
}

}  // namespace mmnav::detail

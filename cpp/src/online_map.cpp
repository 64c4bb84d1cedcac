// OnlineMap (online_map.hpp): voxel store in a rolling window of grid cells,
// ray casting, and the recomputation of build_map's stages 6-8 over the
// region a scan changed; snapshot() runs stages 9, 10 and the ground plane
// over the whole window.  Rules and their reasons: docs/traversability.md,
// "Online map".
#include "mmnav/online_map.hpp"

#include "map_internal.hpp"
#include "pcl_quiet.hpp"
#include "mmnav/validation.hpp"

#include <Eigen/Geometry>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace mmnav {
namespace {

using detail::Cloud;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kNoCell = INT_MIN;

/// One stored voxel: the sum of the recentred float32 coordinates of its
/// points, and what stages 6-8 last said about it.
struct Voxel {
  int kx = 0, ky = 0, kz = 0;  ///< voxel key, floor(p / voxel_size) in the recentred frame
  std::uint32_t count = 0;
  double sx = 0, sy = 0, sz = 0;  ///< [m] sums, recentred frame
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  std::uint8_t nclass = detail::kNoNormal;
  std::uint8_t isolated = 1;  ///< stage 6 outlier (not part of any level)
  std::uint8_t label = 1;     ///< stage 8 point label
  int level = -1;             ///< index into its cell's levels
  /// [m] the centroid the map uses: the running mean, refreshed when it
  /// moves more than config.update_tolerance (then the cell is recomputed).
  Eigen::Vector3f used = Eigen::Vector3f::Zero();
  Eigen::Vector3f mean() const {
    return {static_cast<float>(sx / count), static_cast<float>(sy / count), static_cast<float>(sz / count)};
  }
};

/// One level of a cell after stage 8, recentred heights [m].
struct Level {
  double elevation = 0, bottom = 0, slope = 0, step = 0, roughness = 0, clearance = 0;
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  int num_points = 0;
  std::uint8_t label = 1;
  bool top_filled = false;
};

/// A grid cell of the rolling window; (gx, gy) is the global cell it holds.
struct Slot {
  int gx = kNoCell, gy = kNoCell;
  std::vector<Voxel> vox;
  std::vector<Level> lev;
  float zlo = 0.f, zhi = -1.f;  ///< [m] z range of the voxel centroids (empty when zlo > zhi)
  std::uint32_t dirty = 0;      ///< insert counter of the last change
};

int floor_div(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

double elapsed(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Square dilation of a (w x h) mask by r cells (Chebyshev), separable.
std::vector<std::uint8_t> dilate(const std::vector<std::uint8_t>& in, int w, int h, int r) {
  std::vector<std::uint8_t> rows(in.size(), 0), out(in.size(), 0);
  std::vector<int> pre(static_cast<std::size_t>(std::max(w, h)) + 1);
  for (int y = 0; y < h; ++y) {
    pre[0] = 0;
    for (int x = 0; x < w; ++x) pre[x + 1] = pre[x] + in[static_cast<std::size_t>(y) * w + x];
    for (int x = 0; x < w; ++x) rows[static_cast<std::size_t>(y) * w + x] = pre[std::min(w, x + r + 1)] > pre[std::max(0, x - r)];
  }
  for (int x = 0; x < w; ++x) {
    pre[0] = 0;
    for (int y = 0; y < h; ++y) pre[y + 1] = pre[y] + rows[static_cast<std::size_t>(y) * w + x];
    for (int y = 0; y < h; ++y) out[static_cast<std::size_t>(y) * w + x] = pre[std::min(h, y + r + 1)] > pre[std::max(0, y - r)];
  }
  return out;
}

}  // namespace

// ------------------------------------------------------------------ config

void OnlineMapConfig::validate() const {
  using namespace validation;
  map.validate();
  require_positive("config.map.voxel_size", map.voxel_size, "m");
  const double ratio = map.grid_resolution / map.voxel_size;
  if (!(std::fabs(ratio - std::round(ratio)) <= 1e-9 * ratio))
    fail("config.map.grid_resolution must be an integer multiple of config.map.voxel_size (" + validation::format_number(map.voxel_size) +
         " m) for OnlineMap, got " + validation::format_number(map.grid_resolution));
  require_positive("config.window_size", window_size, "m");
  require_non_negative("config.clear_tolerance", clear_tolerance, "m");
  require_non_negative("config.update_tolerance", update_tolerance, "m");
  if (has_anchor && !anchor.allFinite()) fail("config.anchor must be finite, got a NaN or Inf coordinate");
  const double cells = std::ceil(window_size / map.grid_resolution);
  if (cells * cells > static_cast<double>(map.max_grid_cells))
    fail("config.window_size = " + validation::format_number(window_size) + " m gives " + validation::format_number(cells) + " x " + validation::format_number(cells) +
         " cells, more than config.map.max_grid_cells = " + std::to_string(map.max_grid_cells));
}

void OnlineMapConfig::validate(const RobotProfile& robot) const {
  validate();
  map.validate(robot);
}

// ------------------------------------------------------------------ state

struct OnlineMap::Impl {
  RobotProfile robot;
  OnlineMapConfig cfg;
  double res = 0.0, leaf = 0.0;
  float inv_leaf = 0.f;
  int per_cell = 1;  ///< voxels per cell edge
  int W = 0;         ///< window edge [cells]
  int halo = 0;      ///< [cells] reach of a changed cell on stage 8's results
  int normal_cells = 0;  ///< [cells] reach of a changed cell on normals and outlier tests
  double seconds_clear = 0, seconds_normals = 0;  ///< [s] of the current insert
  int nthreads = 1;
  std::vector<Slot> slots;
  /// (W*W,) [m] z range of each slot's voxels (lo > hi when empty): the ray
  /// casting's first test, without touching the slot.
  std::vector<Eigen::Vector2f> zrange;
  bool anchored = false, placed = false;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  int wx0 = 0, wy0 = 0;  ///< window min cell, global
  double last_stamp = std::numeric_limits<double>::quiet_NaN();
  std::uint32_t tick = 0;
  std::size_t total_nonfinite = 0, total_cleared = 0, total_input = 0, scans = 0;
  std::vector<std::pair<int, int>> dirty;
  std::size_t levels_replaced = 0;  ///< cells of the current insert whose stored levels were replaced

  Impl(const RobotProfile& r, const OnlineMapConfig& config) : robot(r), cfg(config) {
    cfg.validate(robot);
    res = cfg.map.grid_resolution;
    leaf = cfg.map.voxel_size;
    inv_leaf = 1.0f / static_cast<float>(leaf);  // as pcl::VoxelGrid
    per_cell = static_cast<int>(std::lround(res / leaf));
    W = static_cast<int>(std::ceil(cfg.window_size / res));
    const int rn = static_cast<int>(std::ceil(cfg.map.normal_radius / res));
    const int rf = static_cast<int>(std::floor(cfg.map.slope_fit_radius / res));
    halo = std::max(rf, 2) + 1 + rn;
    normal_cells = rn;
    nthreads = cfg.map.num_threads > 0 ? cfg.map.num_threads : omp_get_max_threads();
    slots.resize(static_cast<std::size_t>(W) * static_cast<std::size_t>(W));
    zrange.assign(slots.size(), Eigen::Vector2f(1.f, -1.f));
  }

  bool in_window(int gx, int gy) const { return gx >= wx0 && gy >= wy0 && gx - wx0 < W && gy - wy0 < W; }
  std::size_t slot_index(int gx, int gy) const {
    return static_cast<std::size_t>(((gx % W) + W) % W) + static_cast<std::size_t>(((gy % W) + W) % W) * W;
  }
  Slot* find(int gx, int gy) {
    if (!in_window(gx, gy)) return nullptr;
    Slot& s = slots[slot_index(gx, gy)];
    return (s.gx == gx && s.gy == gy) ? &s : nullptr;
  }
  const Slot* find(int gx, int gy) const { return const_cast<Impl*>(this)->find(gx, gy); }
  Slot& claim(int gx, int gy) {
    Slot& s = slots[slot_index(gx, gy)];
    if (s.gx != gx || s.gy != gy) {
      s = Slot{};
      s.gx = gx;
      s.gy = gy;
    }
    return s;
  }
  void mark(Slot& s) {
    if (s.dirty != tick) {
      s.dirty = tick;
      dirty.emplace_back(s.gx, s.gy);
    }
  }
  void place_window(double x, double y) {  // recentred [m]
    wx0 = static_cast<int>(std::floor(x / res)) - W / 2;
    wy0 = static_cast<int>(std::floor(y / res)) - W / 2;
    placed = true;
  }

  void set_anchor(const Eigen::Ref<const Points3>& points, const std::vector<Eigen::Index>& finite);
  InsertStats insert(const Eigen::Ref<const Points3>& points, const Eigen::Vector3d* sensor, double stamp,
                     const CancelCheck& cancel);
  void clear_ray(const Eigen::Vector3d& s, const Eigen::Vector3f& p, std::size_t& cleared);
  void add_points(const std::vector<Eigen::Vector3f>& q);
  std::size_t update_region(CancelToken& cancel);
  std::vector<int> non_isolated(const Cloud& cloud, const pcl::search::Search<pcl::PointXYZ>& search,
                                const detail::ColumnSearch* columns, const std::vector<int>& candidates,
                                CancelToken& cancel) const;
  void refresh_z_range(Slot& s);
  bool levels_moved(const std::vector<Level>& stored, const std::vector<Level>& fresh) const;
  TraversabilityMap snapshot(const CancelCheck& cancel) const;
  std::vector<std::pair<const Slot*, const Voxel*>> voxels_in_grid_order() const;
};

void OnlineMap::Impl::set_anchor(const Eigen::Ref<const Points3>& points, const std::vector<Eigen::Index>& finite) {
  if (cfg.has_anchor) {
    c = cfg.anchor;
  } else {  // build_map's recentring rule on the first points
    c = detail::recentring_offset(points, finite, res);
  }
  anchored = true;
}

/// Ray casting in the 2.5D grid: the ray from the sensor s to the return p
/// (recentred) is walked cell by cell (Amanatides-Woo in xy); in each cell it
/// crosses, the voxels whose centroid height lies within the ray's height
/// span over that cell (widened by half a voxel) and more than
/// clear_tolerance from p.z are removed: something the ray went through is
/// not there any more.
void OnlineMap::Impl::clear_ray(const Eigen::Vector3d& s, const Eigen::Vector3f& p, std::size_t& cleared) {
  const double dx = p.x() - s.x(), dy = p.y() - s.y(), dz = p.z() - s.z();
  int gx = static_cast<int>(std::floor(s.x() / res)), gy = static_cast<int>(std::floor(s.y() / res));
  const int ex = static_cast<int>(std::floor(p.x() / res)), ey = static_cast<int>(std::floor(p.y() / res));
  const int sx = dx > 0 ? 1 : -1, sy = dy > 0 ? 1 : -1;
  double tx = dx != 0 ? ((gx + (dx > 0)) * res - s.x()) / dx : kInf;
  double ty = dy != 0 ? ((gy + (dy > 0)) * res - s.y()) / dy : kInf;
  const double tdx = dx != 0 ? res / std::fabs(dx) : kInf, tdy = dy != 0 ? res / std::fabs(dy) : kInf;
  const double half = 0.5 * leaf, tol = cfg.clear_tolerance;
  double t = 0.0;
  const int max_steps = std::abs(ex - gx) + std::abs(ey - gy) + 1;
  int mx = ((gx % W) + W) % W, my = ((gy % W) + W) % W;  // slot coordinates, stepped with the cell
  for (int step = 0; step < max_steps; ++step) {
    const double t1 = std::min({tx, ty, 1.0});
    const Eigen::Vector2f& zr = zrange[static_cast<std::size_t>(my) * W + mx];
    const double za = s.z() + dz * t, zb = s.z() + dz * t1;
    const bool maybe = zr.y() >= std::min(za, zb) - half && zr.x() <= std::max(za, zb) + half;
    if (Slot* sl = maybe ? find(gx, gy) : nullptr; sl && !sl->vox.empty()) {
      const double lo = std::min(za, zb) - half, hi = std::max(za, zb) + half;
      if (sl->zhi >= lo && sl->zlo <= hi) {
        for (std::size_t v = 0; v < sl->vox.size();) {
          const double z = sl->vox[v].used.z();
          if (z >= lo && z <= hi && std::fabs(z - p.z()) > tol) {
            sl->vox[v] = sl->vox.back();
            sl->vox.pop_back();
            ++cleared;
            mark(*sl);
          } else {
            ++v;
          }
        }
      }
    }
    if (gx == ex && gy == ey) break;
    if (tx < ty) {
      gx += sx;
      mx += sx;
      mx = mx == W ? 0 : (mx < 0 ? W - 1 : mx);
      t = tx;
      tx += tdx;
    } else {
      gy += sy;
      my += sy;
      my = my == W ? 0 : (my < 0 ? W - 1 : my);
      t = ty;
      ty += tdy;
    }
  }
}

/// Adds recentred points to their voxels (creating cells and voxels).
void OnlineMap::Impl::add_points(const std::vector<Eigen::Vector3f>& q) {
  for (const auto& p : q) {
    const int kx = static_cast<int>(std::floor(p.x() * inv_leaf)), ky = static_cast<int>(std::floor(p.y() * inv_leaf));
    const int kz = static_cast<int>(std::floor(p.z() * inv_leaf));
    Slot& sl = claim(floor_div(kx, per_cell), floor_div(ky, per_cell));
    auto it = std::find_if(sl.vox.begin(), sl.vox.end(),
                           [&](const Voxel& v) { return v.kx == kx && v.ky == ky && v.kz == kz; });
    const bool fresh = it == sl.vox.end();
    if (fresh) {
      sl.vox.emplace_back();
      it = sl.vox.end() - 1;
      it->kx = kx;
      it->ky = ky;
      it->kz = kz;
    }
    ++it->count;
    it->sx += p.x();
    it->sy += p.y();
    it->sz += p.z();
    const Eigen::Vector3f now = it->mean();
    if (fresh || (now - it->used).cwiseAbs().maxCoeff() > cfg.update_tolerance) {
      it->used = now;
      mark(sl);
    }
  }
}

void OnlineMap::Impl::refresh_z_range(Slot& s) {
  s.zlo = std::numeric_limits<float>::infinity();
  s.zhi = -std::numeric_limits<float>::infinity();
  for (const Voxel& v : s.vox) {
    const float z = v.used.z();
    s.zlo = std::min(s.zlo, z);
    s.zhi = std::max(s.zhi, z);
  }
  zrange[slot_index(s.gx, s.gy)] = Eigen::Vector2f(s.zlo, s.zhi);
}

InsertStats OnlineMap::Impl::insert(const Eigen::Ref<const Points3>& points, const Eigen::Vector3d* sensor,
                                    double stamp, const CancelCheck& cancel) {
  const auto t0 = std::chrono::steady_clock::now();
  InsertStats st;
  if (!std::isnan(stamp)) {
    if (!std::isfinite(stamp)) validation::fail("stamp must be finite or NaN (none), got " + validation::format_number(stamp));
    if (!std::isnan(last_stamp) && stamp < last_stamp)
      validation::fail("stamp goes backwards: " + validation::format_number(stamp) + " s after " + validation::format_number(last_stamp) + " s");
  }
  const Eigen::Index n = points.rows();
  st.num_points = static_cast<std::size_t>(n);
  std::vector<Eigen::Index> finite;
  finite.reserve(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i)
    if (std::isfinite(points(i, 0)) && std::isfinite(points(i, 1)) && std::isfinite(points(i, 2))) finite.push_back(i);
  st.num_nonfinite_dropped = static_cast<std::size_t>(n) - finite.size();
  total_nonfinite += st.num_nonfinite_dropped;
  if (finite.empty()) {
    st.seconds = elapsed(t0);
    return st;
  }
  const detail::QuietPcl quiet_pcl;
  CancelToken cancel_token(cancel);
  if (!anchored) set_anchor(points, finite);
  if (sensor)
    place_window(sensor->x() - c.x(), sensor->y() - c.y());
  else if (!placed)
    place_window(0.0, 0.0);
  if (!std::isnan(stamp)) last_stamp = stamp;
  ++tick;
  dirty.clear();
  levels_replaced = 0;
  std::vector<Eigen::Vector3f> q;
  q.reserve(finite.size());
  for (Eigen::Index i : finite) {
    const Eigen::Vector3f p(static_cast<float>(points(i, 0) - c.x()), static_cast<float>(points(i, 1) - c.y()),
                            static_cast<float>(points(i, 2) - c.z()));
    if (!p.allFinite()) {
      ++st.num_nonfinite_dropped;
      ++total_nonfinite;
      continue;
    }
    const int gx = floor_div(static_cast<int>(std::floor(p.x() * inv_leaf)), per_cell);
    const int gy = floor_div(static_cast<int>(std::floor(p.y() * inv_leaf)), per_cell);
    if (!in_window(gx, gy) || std::fabs(p.x()) > 1e9f || std::fabs(p.y()) > 1e9f) {
      ++st.num_outside_window;
      continue;
    }
    q.push_back(p);
  }
  seconds_normals = 0.0;
  const auto t_clear = std::chrono::steady_clock::now();
  if (sensor && cfg.clear_seen_through) {
    const Eigen::Vector3d s = *sensor - c;
    for (std::size_t i = 0; i < q.size(); ++i) {
      if (cancel_token.cancelled_at(i)) cancel_token.throw_if_cancelled();
      clear_ray(s, q[i], st.num_voxels_cleared);
    }
  }
  total_cleared += st.num_voxels_cleared;
  st.seconds_clear = elapsed(t_clear);
  add_points(q);
  total_input += q.size();
  if (!q.empty()) ++scans;
  st.num_cells_changed = dirty.size();
  for (const auto& [gx, gy] : dirty) refresh_z_range(*find(gx, gy));
  const auto t_region = std::chrono::steady_clock::now();
  st.num_cells_updated = update_region(cancel_token);
  st.num_cells_replaced = levels_replaced;
  st.seconds_region = elapsed(t_region);
  st.seconds_normals = seconds_normals;
  st.seconds = elapsed(t0);
  return st;
}

/// Stage 6a (outlier test) for the points `candidates` of `cloud`: those
/// with at least outlier_min_neighbors others within normal_radius, in order.
std::vector<int> OnlineMap::Impl::non_isolated(const Cloud& cloud, const pcl::search::Search<pcl::PointXYZ>& search,
                                               const detail::ColumnSearch* columns, const std::vector<int>& candidates,
                                               CancelToken& cancel_token) const {
  const int need = cfg.map.outlier_min_neighbors, n = static_cast<int>(candidates.size());
  if (need <= 0) return candidates;
  std::vector<char> ok(candidates.size(), 0);
#pragma omp parallel num_threads(nthreads)
  {
    pcl::Indices nn;
    std::vector<float> d2;
#pragma omp for schedule(dynamic, 1024)
    for (int j = 0; j < n; ++j) {
      if (cancel_token.cancelled_at(j)) continue;
      const int i = candidates[static_cast<std::size_t>(j)];
      const int found = columns ? columns->countNeighbors(i, cfg.map.normal_radius, need)
                                : search.radiusSearch(cloud[static_cast<std::size_t>(i)], cfg.map.normal_radius, nn,
                                                      d2, static_cast<unsigned>(need + 1)) - 1;
      ok[static_cast<std::size_t>(j)] = found >= need;
    }
  }
  cancel_token.throw_if_cancelled();
  std::vector<int> kept;
  for (int j = 0; j < n; ++j)
    if (ok[static_cast<std::size_t>(j)]) kept.push_back(candidates[static_cast<std::size_t>(j)]);
  return kept;
}

/// The level change rule: a cell's recomputed levels replace its stored ones
/// when their number, a label or a top-filled flag differs, when a height
/// (elevation, bottom, step, roughness, clearance) moved by more than
/// update_tolerance [m], or when the Eq. 3 slope or a normal component moved
/// by more than update_tolerance / slope_fit_radius [rad]; otherwise the
/// stored levels stay (docs/traversability.md, "Online map").
bool OnlineMap::Impl::levels_moved(const std::vector<Level>& stored, const std::vector<Level>& fresh) const {
  if (stored.size() != fresh.size()) return true;
  const double tol = cfg.update_tolerance, tol_angle = cfg.update_tolerance / cfg.map.slope_fit_radius;
  auto far = [](double a, double b, double t) { return !(a == b || std::fabs(a - b) <= t); };
  for (std::size_t k = 0; k < stored.size(); ++k) {
    const Level &a = stored[k], &b = fresh[k];
    if (a.label != b.label || a.top_filled != b.top_filled) return true;
    if (far(a.elevation, b.elevation, tol) || far(a.bottom, b.bottom, tol) || far(a.step, b.step, tol) ||
        far(a.roughness, b.roughness, tol) || far(a.clearance, b.clearance, tol) || far(a.slope, b.slope, tol_angle))
      return true;
    for (int d = 0; d < 3; ++d)
      if (far(a.normal[d], b.normal[d], tol_angle)) return true;
  }
  return false;
}

/// Stages 6-8 over the changed cells' neighbourhood.  A cell's stage-8
/// results depend on the points within `halo` cells of it (normals reach
/// ceil(normal_radius / res), the top filling and the step one and two
/// cells more, Eq. 3 floor(slope_fit_radius / res)), so the cells within
/// `halo` of a changed cell are recomputed from the points within 2 * halo.
/// Returns the number of cells recomputed.
std::size_t OnlineMap::Impl::update_region(CancelToken& cancel_token) {
  if (dirty.empty()) return 0;
  int x0 = INT_MAX, y0 = INT_MAX, x1 = INT_MIN, y1 = INT_MIN;
  for (const auto& [gx, gy] : dirty) {
    x0 = std::min(x0, gx);
    x1 = std::max(x1, gx);
    y0 = std::min(y0, gy);
    y1 = std::max(y1, gy);
  }
  const int H = halo, rn = normal_cells;
  x0 = std::max(wx0, x0 - 2 * H);
  y0 = std::max(wy0, y0 - 2 * H);
  x1 = std::min(wx0 + W - 1, x1 + 2 * H);
  y1 = std::min(wy0 + W - 1, y1 + 2 * H);
  const int bw = x1 - x0 + 1, bh = y1 - y0 + 1;
  std::vector<std::uint8_t> changed(static_cast<std::size_t>(bw) * bh, 0);
  for (const auto& [gx, gy] : dirty) changed[static_cast<std::size_t>(gy - y0) * bw + (gx - x0)] = 1;
  const std::vector<std::uint8_t> near = dilate(changed, bw, bh, rn);  // normals and outlier tests may change
  const std::vector<std::uint8_t> written = dilate(changed, bw, bh, H);
  const std::vector<std::uint8_t> input = dilate(written, bw, bh, std::max(H - rn, rn));
  // The region's points, with the voxel each came from.
  auto cloud = std::make_shared<Cloud>();
  std::vector<Voxel*> source;
  std::vector<int> local_cell, redo;
  for (int y = 0; y < bh; ++y)
    for (int x = 0; x < bw; ++x) {
      const int lc = y * bw + x;
      if (!input[static_cast<std::size_t>(lc)]) continue;
      Slot* sl = find(x0 + x, y0 + y);
      if (!sl) continue;
      for (Voxel& v : sl->vox) {
        if (near[static_cast<std::size_t>(lc)]) redo.push_back(static_cast<int>(cloud->size()));
        cloud->push_back(pcl::PointXYZ(v.used.x(), v.used.y(), v.used.z()));
        source.push_back(&v);
        local_cell.push_back(lc);
      }
    }
  const auto t_collect = std::chrono::steady_clock::now();
  // Stages 6-7 for the points near a change; the others keep theirs.
  if (!redo.empty()) {
    std::shared_ptr<detail::ColumnSearch> columns;
    const auto search = detail::make_search(cfg.map, cfg.map.normal_radius, &columns);
    search->setInputCloud(cloud);
    const std::vector<int> kept = non_isolated(*cloud, *search, columns.get(), redo, cancel_token);
    const auto normals = detail::point_normals(cloud, search, kept, cfg.map, nthreads, cancel_token);
    const detail::ClassifiedPoints sub = detail::classify_normals(*cloud, kept, normals, robot, cfg.map);
    for (int k : redo) source[static_cast<std::size_t>(k)]->isolated = 1;
    for (std::size_t j = 0; j < kept.size(); ++j) {
      Voxel& v = *source[static_cast<std::size_t>(kept[j])];
      v.isolated = 0;
      v.normal = sub.nrm[j];
      v.nclass = sub.nclass[j];
    }
  }
  const auto t_normals = std::chrono::steady_clock::now();
  seconds_normals += std::chrono::duration<double>(t_normals - t_collect).count();
  std::size_t updated = 0;
  detail::GridWork w;
  detail::ClassifiedPoints cp;
  std::vector<int> kept;
  for (std::size_t k = 0; k < source.size(); ++k) {
    const Voxel& v = *source[k];
    if (v.isolated) continue;
    kept.push_back(static_cast<int>(k));
    cp.pts.push_back(v.used);
    cp.nrm.push_back(v.normal);
    cp.nclass.push_back(v.nclass);
  }
  w.g.nx = bw;
  w.g.ny = bh;
  w.g.resolution = res;
  w.xmin = x0 * res;
  w.ymin = y0 * res;
  w.pcell.resize(kept.size());
  for (std::size_t k = 0; k < kept.size(); ++k) w.pcell[k] = local_cell[static_cast<std::size_t>(kept[k])];
  detail::grid_levels(cp, robot, nthreads, cancel_token, w);
  // Only what the written cells need: their fits, and the tops filled within
  // the reach of their Eq. 3 fit and step test.
  const int rf = static_cast<int>(std::floor(cfg.map.slope_fit_radius / res));
  const std::vector<std::uint8_t> fill_cells = dilate(written, bw, bh, std::max(rf, 2));
  detail::fill_undersampled_tops(robot, nthreads, cancel_token, w, &fill_cells);
  w.g.slope.setZero();
  w.g.normal.setZero();
  w.g.step.setZero();
  w.g.roughness.setZero();
  w.g.clearance.setZero();
  w.g.label.setOnes();
  detail::fit_levels(robot, cfg.map, nthreads, cancel_token, w, &written);
  detail::label_points(cp, robot, w);
  // Write back the cells whose results are exact.
  for (std::size_t k = 0; k < kept.size(); ++k) {
    const int lc = w.pcell[k];
    if (!written[static_cast<std::size_t>(lc)]) continue;
    Voxel& v = *source[static_cast<std::size_t>(kept[k])];
    v.label = w.plabel[k];
    v.level = w.plevel[k] - w.g.cell_start[lc];
  }
  const TraversabilityGrid& g = w.g;
  std::vector<Level> fresh;
  for (int y = 0; y < bh; ++y)
    for (int x = 0; x < bw; ++x) {
      const int lc = y * bw + x;
      if (!written[static_cast<std::size_t>(lc)]) continue;
      Slot* sl = find(x0 + x, y0 + y);
      if (!sl) continue;
      ++updated;
      fresh.clear();
      for (int l = g.cell_start[lc]; l < g.cell_start[lc + 1]; ++l) {
        Level lv;
        lv.elevation = g.elevation[l];
        lv.bottom = g.bottom[l];
        lv.slope = g.slope[l];
        lv.normal = g.normal.row(l).transpose();
        lv.step = g.step[l];
        lv.roughness = g.roughness[l];
        lv.clearance = g.clearance[l];
        lv.num_points = g.num_points[l];
        lv.label = g.label[l];
        lv.top_filled = w.moments[static_cast<std::size_t>(l)].n == 0;
        fresh.push_back(lv);
      }
      if (levels_moved(sl->lev, fresh)) {
        sl->lev.swap(fresh);
        ++levels_replaced;
      }
    }
  return updated;
}

// ------------------------------------------------------------------ snapshot

/// Every voxel of the window, in pcl::VoxelGrid's output order (z, y, x
/// key): sorted by the three keys packed into 64 bits (21 bits each, offset
/// by their minimum), or by the key tuple where a range does not fit.
std::vector<std::pair<const Slot*, const Voxel*>> OnlineMap::Impl::voxels_in_grid_order() const {
  std::vector<std::pair<const Slot*, const Voxel*>> all;
  int lo[3] = {INT_MAX, INT_MAX, INT_MAX}, hi[3] = {INT_MIN, INT_MIN, INT_MIN};
  for (const Slot& s : slots) {
    if (s.gx == kNoCell || s.vox.empty() || !in_window(s.gx, s.gy)) continue;
    for (const Voxel& v : s.vox) {
      all.emplace_back(&s, &v);
      const int k[3] = {v.kx, v.ky, v.kz};
      for (int d = 0; d < 3; ++d) {
        lo[d] = std::min(lo[d], k[d]);
        hi[d] = std::max(hi[d], k[d]);
      }
    }
  }
  constexpr long long kSpan = 1LL << 21;
  bool packs = true;
  for (int d = 0; d < 3; ++d) packs = packs && (all.empty() || static_cast<long long>(hi[d]) - lo[d] < kSpan);
  if (!packs) {
    std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
      const Voxel &u = *a.second, &v = *b.second;
      return std::tie(u.kz, u.ky, u.kx) < std::tie(v.kz, v.ky, v.kx);
    });
    return all;
  }
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keys(all.size());
  for (std::size_t i = 0; i < all.size(); ++i) {
    const Voxel& v = *all[i].second;
    const auto bits = [&](int k, int d) { return static_cast<std::uint64_t>(static_cast<long long>(k) - lo[d]); };
    keys[i] = {(bits(v.kz, 2) << 42) | (bits(v.ky, 1) << 21) | bits(v.kx, 0), static_cast<std::uint32_t>(i)};
  }
  std::sort(keys.begin(), keys.end());
  std::vector<std::pair<const Slot*, const Voxel*>> sorted(all.size());
  for (std::size_t i = 0; i < keys.size(); ++i) sorted[i] = all[keys[i].second];
  return sorted;
}

TraversabilityMap OnlineMap::Impl::snapshot(const CancelCheck& cancel) const {
  const detail::QuietPcl quiet_pcl;
  CancelToken cancel_token(cancel);
  TraversabilityMap out;
  auto t0 = std::chrono::steady_clock::now();
  auto lap = [&](const char* name) {
    out.timings.emplace_back(name, elapsed(t0));
    t0 = std::chrono::steady_clock::now();
    cancel_token.throw_if_cancelled();
  };
  const std::vector<std::pair<const Slot*, const Voxel*>> all = voxels_in_grid_order();
  out.num_input = total_input;
  out.num_nonfinite_dropped = total_nonfinite;
  out.num_after_downsample = all.size();
  out.downsample_method = "online";
  out.centroid = c;
  if (all.size() < 3)
    validation::fail("OnlineMap.snapshot: only " + std::to_string(all.size()) +
                     " voxel(s) stored in the window, a map needs at least 3 points");
  Cloud cloud;
  cloud.reserve(all.size());
  detail::ClassifiedPoints cp;
  std::vector<const Slot*> pslot;
  std::vector<const Voxel*> pvox;
  for (const auto& [s, v] : all) {
    const Eigen::Vector3f p = v->used;
    cloud.push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
    if (v->isolated) continue;
    cp.pts.push_back(p);
    cp.nrm.push_back(v->normal);
    cp.nclass.push_back(v->nclass);
    pslot.push_back(s);
    pvox.push_back(v);
  }
  out.num_outliers_dropped = all.size() - cp.pts.size();
  if (cp.pts.size() < 3)
    validation::fail("OnlineMap.snapshot: only " + std::to_string(cp.pts.size()) +
                     " non-isolated point(s) in the window, a map needs at least 3");
  lap("collect");
  detail::fit_ground_plane(cloud, cfg.map, c, out);
  lap("ground_plane");
  // The grid of stage 8 from the stored levels.
  detail::GridWork w;
  detail::grid_frame(cp.pts, cfg.map, w);
  TraversabilityGrid& g = w.g;
  const int nx = g.nx, ny = g.ny, ncell = nx * ny, m = static_cast<int>(cp.pts.size());
  const int ix0 = static_cast<int>(std::lround(w.xmin / res)), iy0 = static_cast<int>(std::lround(w.ymin / res));
  std::vector<const Slot*> cell_slot(static_cast<std::size_t>(ncell), nullptr);
  w.pcell.resize(static_cast<std::size_t>(m));
  for (int k = 0; k < m; ++k) {
    const Slot* s = pslot[static_cast<std::size_t>(k)];
    const int ix = std::clamp(s->gx - ix0, 0, nx - 1), iy = std::clamp(s->gy - iy0, 0, ny - 1);
    w.pcell[static_cast<std::size_t>(k)] = iy * nx + ix;
    cell_slot[static_cast<std::size_t>(iy * nx + ix)] = s;
  }
  g.cell_start.resize(ncell + 1);
  g.cell_start[0] = 0;
  for (int cc = 0; cc < ncell; ++cc)
    g.cell_start[cc + 1] = g.cell_start[cc] + (cell_slot[static_cast<std::size_t>(cc)]
                                                   ? static_cast<int>(cell_slot[static_cast<std::size_t>(cc)]->lev.size())
                                                   : 0);
  const int L = g.cell_start[ncell];
  g.cell.resize(L);
  g.elevation.resize(L);
  g.bottom.resize(L);
  g.slope.resize(L);
  g.normal.resize(L, 3);
  g.step.resize(L);
  g.roughness.resize(L);
  g.clearance.resize(L);
  g.num_points.resize(L);
  g.label.resize(L);
  for (int cc = 0; cc < ncell; ++cc) {
    const Slot* s = cell_slot[static_cast<std::size_t>(cc)];
    if (!s) continue;
    for (std::size_t j = 0; j < s->lev.size(); ++j) {
      const int l = g.cell_start[cc] + static_cast<int>(j);
      const Level& lv = s->lev[j];
      g.cell[l] = cc;
      g.elevation[l] = lv.elevation;
      g.bottom[l] = lv.bottom;
      g.slope[l] = lv.slope;
      g.normal.row(l) = lv.normal.transpose();
      g.step[l] = lv.step;
      g.roughness[l] = lv.roughness;
      g.clearance[l] = lv.clearance;
      g.num_points[l] = lv.num_points;
      g.label[l] = lv.label;
      out.num_tops_filled += lv.top_filled;
    }
  }
  w.plevel.resize(static_cast<std::size_t>(m));
  w.plabel.resize(static_cast<std::size_t>(m));
  for (int k = 0; k < m; ++k) {
    const int cc = w.pcell[static_cast<std::size_t>(k)];
    w.plevel[static_cast<std::size_t>(k)] =
        std::min(g.cell_start[cc] + pvox[static_cast<std::size_t>(k)]->level, g.cell_start[cc + 1] - 1);
    w.plabel[static_cast<std::size_t>(k)] = pvox[static_cast<std::size_t>(k)]->label;
  }
  // Points by cell, each cell by z (stage 10's buckets).
  w.cstart.assign(static_cast<std::size_t>(ncell) + 1, 0);
  for (int k = 0; k < m; ++k) ++w.cstart[static_cast<std::size_t>(w.pcell[static_cast<std::size_t>(k)]) + 1];
  std::partial_sum(w.cstart.begin(), w.cstart.end(), w.cstart.begin());
  w.order.resize(static_cast<std::size_t>(m));
  {
    std::vector<int> fill(w.cstart.begin(), w.cstart.end() - 1);
    for (int k = 0; k < m; ++k) w.order[static_cast<std::size_t>(fill[static_cast<std::size_t>(w.pcell[static_cast<std::size_t>(k)])]++)] = k;
  }
  for (int cc = 0; cc < ncell; ++cc)
    std::sort(w.order.begin() + w.cstart[static_cast<std::size_t>(cc)], w.order.begin() + w.cstart[static_cast<std::size_t>(cc) + 1],
              [&](int a, int b) {
                const float za = cp.pts[static_cast<std::size_t>(a)].z(), zb = cp.pts[static_cast<std::size_t>(b)].z();
                return za < zb || (za == zb && a < b);
              });
  lap("grid");
  out.num_noise_reclassified = detail::reclassify_noise_clusters(cp, robot, cfg.map, w);
  out.num_small_regions_blocked = detail::block_small_regions(robot, cfg.map, w);
  lap("clustering");
  out.num_wall_foot_freed = detail::free_wall_foot(cp, robot, w);
  lap("wall_foot");
  detail::assemble_map(cp, w, c, out);
  lap("assemble");
  return out;
}

// ------------------------------------------------------------------ public

namespace {

Eigen::Vector3d sensor_position(const Eigen::Matrix4d& T) {
  if (!T.allFinite()) validation::fail("sensor_pose must be finite, got a NaN or Inf entry");
  if ((T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
    validation::fail("sensor_pose (4, 4) must have last row [0, 0, 0, 1]");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-4 || R.determinant() < 0.0)
    validation::fail("sensor_pose (4, 4) must be a rigid transform: its 3x3 block is not a rotation");
  return T.topRightCorner<3, 1>();
}

Eigen::Matrix4d pose_matrix(const Eigen::Matrix<double, 7, 1>& p) {
  if (!p.allFinite()) validation::fail("sensor_pose must be finite, got a NaN or Inf entry");
  Eigen::Quaterniond q(p(3), p(4), p(5), p(6));
  if (!(q.norm() > 1e-9)) validation::fail("sensor_pose quaternion [qw, qx, qy, qz] must be non-zero, got zeros");
  q.normalize();
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = q.toRotationMatrix();
  T.topRightCorner<3, 1>() = p.head<3>();
  return T;
}

}  // namespace

OnlineMap::OnlineMap(const RobotProfile& robot, const OnlineMapConfig& config)
    : impl_(std::make_unique<Impl>(robot, config)) {}
OnlineMap::~OnlineMap() = default;
OnlineMap::OnlineMap(OnlineMap&&) noexcept = default;
OnlineMap& OnlineMap::operator=(OnlineMap&&) noexcept = default;

InsertStats OnlineMap::insert(const Eigen::Ref<const Points3>& points, const Eigen::Matrix4d& sensor_to_world,
                              double stamp, const CancelCheck& cancel) {
  const Eigen::Vector3d s = sensor_position(sensor_to_world);
  return impl_->insert(points, &s, stamp, cancel);
}

InsertStats OnlineMap::insert(const Eigen::Ref<const Points3>& points, const Eigen::Matrix<double, 7, 1>& pose,
                              double stamp, const CancelCheck& cancel) {
  return insert(points, pose_matrix(pose), stamp, cancel);
}

InsertStats OnlineMap::insert_prior(const Eigen::Ref<const Points3>& points, const CancelCheck& cancel) {
  return impl_->insert(points, nullptr, std::numeric_limits<double>::quiet_NaN(), cancel);
}

InsertStats OnlineMap::insert_prior(const TraversabilityMap& prior, const CancelCheck& cancel) {
  return insert_prior(prior.points, cancel);
}

TraversabilityMap OnlineMap::snapshot(const CancelCheck& cancel) const { return impl_->snapshot(cancel); }

std::size_t OnlineMap::num_voxels() const {
  std::size_t n = 0;
  for (const Slot& s : impl_->slots)
    if (s.gx != kNoCell && impl_->in_window(s.gx, s.gy)) n += s.vox.size();
  return n;
}

std::size_t OnlineMap::num_cells() const {
  std::size_t n = 0;
  for (const Slot& s : impl_->slots)
    if (s.gx != kNoCell && impl_->in_window(s.gx, s.gy) && !s.vox.empty()) ++n;
  return n;
}

std::size_t OnlineMap::num_nonfinite_dropped() const { return impl_->total_nonfinite; }
std::size_t OnlineMap::num_voxels_cleared() const { return impl_->total_cleared; }
std::size_t OnlineMap::num_scans() const { return impl_->scans; }
bool OnlineMap::anchored() const { return impl_->anchored; }
Eigen::Vector3d OnlineMap::anchor() const { return impl_->c; }
Eigen::Vector3d OnlineMap::window() const {
  return {impl_->wx0 * impl_->res + impl_->c.x(), impl_->wy0 * impl_->res + impl_->c.y(), impl_->W * impl_->res};
}
const OnlineMapConfig& OnlineMap::config() const { return impl_->cfg; }
const RobotProfile& OnlineMap::robot() const { return impl_->robot; }

}  // namespace mmnav

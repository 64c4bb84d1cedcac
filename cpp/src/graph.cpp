// Traversability graph: config validation, lattice helpers, queries,
// invariants, and the height-grid map helper.
#include "mmnav/graph.hpp"

#include "graph_detail.hpp"
#include "mmnav/footprint.hpp"
#include "mmnav/validation.hpp"

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <new>
#include <numeric>
#include <sstream>
#include <string>

namespace mmnav {

using detail::kInf;

void GraphConfig::validate() const {
  using namespace validation;
  require_non_negative("graph.collision_weight", collision_weight, "-");
  require_non_negative("graph.distance_weight", distance_weight, "cost/m");
  require_non_negative("graph.slope_weight", slope_weight, "-");
  require_non_negative("graph.collision_penalty", collision_penalty, "-");
  require_positive("graph.collision_decay", collision_decay, "m");
  require_positive("graph.clearance_search_radius", clearance_search_radius, "m");
  require_in_range("graph.clearance_search_radius", clearance_search_radius, 0.0, 100.0, "m");
  require_non_negative("graph.obstacle_margin", obstacle_margin, "m");
  require_finite("graph.obstacle_min_height", obstacle_min_height, "m");
  require_positive("graph.aerial_resolution", aerial_resolution, "m");
  require_finite("graph.aerial_min_altitude", aerial_min_altitude, "m");
  require_finite("graph.aerial_max_altitude", aerial_max_altitude, "m");
  if (!(aerial_max_altitude > aerial_min_altitude))
    fail("graph.aerial_max_altitude must be > graph.aerial_min_altitude (" + std::to_string(aerial_min_altitude) +
         ") [m], got " + std::to_string(aerial_max_altitude));
  require_at_least("graph.num_threads", num_threads, 0);
  if (headings != 8 && headings != 16 && headings != 32)
    fail("graph.headings must be one of 8, 16, 32, got " + std::to_string(headings));
}

namespace detail {

const Dirs26& dirs26() {
  static const Dirs26 d;
  return d;
}

GroundLattice::GroundLattice(int headings) : H(headings) {
  // First octant's offsets (0 <= dy <= dx), in increasing angle; the other
  // octants follow by the symmetries of the square.
  std::vector<std::pair<int, int>> octant = {{1, 0}, {1, 1}};
  if (headings >= 16) octant = {{1, 0}, {2, 1}, {1, 1}};
  if (headings >= 32) octant = {{1, 0}, {3, 1}, {2, 1}, {3, 2}, {1, 1}};
  std::vector<std::pair<int, int>> all;
  for (const auto& [a, b] : octant)
    for (int sx : {1, -1})
      for (int sy : {1, -1})
        for (bool swap : {false, true}) {
          const int x = sx * (swap ? b : a), y = sy * (swap ? a : b);
          if (std::find(all.begin(), all.end(), std::make_pair(x, y)) == all.end()) all.emplace_back(x, y);
        }
  auto angle = [](const std::pair<int, int>& o) {
    const double t = std::atan2(double(o.second), double(o.first));
    return t < 0 ? t + 2.0 * kPi : t;
  };
  std::sort(all.begin(), all.end(), [&](const auto& a, const auto& b) { return angle(a) < angle(b); });
  if (static_cast<int>(all.size()) != headings) validation::fail("internal: ground lattice size mismatch");
  for (int d = 0; d < headings; ++d) {
    dx[d] = all[d].first;
    dy[d] = all[d].second;
    heading[d] = std::atan2(double(dy[d]), double(dx[d]));
    for (int k = 0; k < 8; ++k)  // the 8-neighbourhood's headings exactly as slot_heading gives them
      if (kDx8[k] == dx[d] && kDy8[k] == dy[d]) heading[d] = slot_heading(k);
    length[d] = std::hypot(double(dx[d]), double(dy[d]));
    // Midpoints of 64 equal pieces: a piece lies in one cell unless it meets
    // a cell boundary, and every cell the segment crosses holds a piece.
    for (int j = 0; j < 64; ++j) {
      const double t = (j + 0.5) / 64.0;
      const int cx = static_cast<int>(std::floor(0.5 + t * dx[d])), cy = static_cast<int>(std::floor(0.5 + t * dy[d]));
      const std::pair<int, int> c{cx, cy};
      if (c == std::make_pair(0, 0) || c == std::make_pair(dx[d], dy[d])) continue;
      if (std::find(crossed[d].begin(), crossed[d].end(), c) == crossed[d].end()) crossed[d].push_back(c);
    }
  }
}

const GroundLattice& ground_lattice(int headings) {
  static const GroundLattice l8(8), l16(16), l32(32);
  if (headings == 8) return l8;
  if (headings == 16) return l16;
  if (headings == 32) return l32;
  validation::fail("headings must be one of 8, 16, 32, got " + std::to_string(headings));
}

std::optional<PlanStatus> snap_endpoints(const TraversabilityGraph& g, const Eigen::Vector3d& start,
                                         const Eigen::Vector3d& goal, double snap_tolerance, PlanResult& res,
                                         std::string& message) {
  const int V = g.num_vertices();
  double ds = kInf, dg = kInf;
  res.start_vertex = g.nearest_vertex(start, snap_tolerance, &ds);
  res.start_distance = ds;
  if (res.start_vertex < 0) {
    message = snap_failure_message("start", start, ds, V, snap_tolerance);
    return PlanStatus::StartInvalid;
  }
  res.goal_vertex = g.nearest_vertex(goal, snap_tolerance, &dg);
  res.goal_distance = dg;
  if (res.goal_vertex < 0) {
    message = snap_failure_message("goal", goal, dg, V, snap_tolerance);
    return PlanStatus::GoalInvalid;
  }
  return std::nullopt;
}

namespace {
// 1D squared EDT (lower envelope of parabolas) of f (n samples, +inf =
// empty) into d; v, z scratch of n and n+1 entries.
void edt_1d(const double* f, int n, double* d, int* v, double* z) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!std::isfinite(f[q])) continue;
    if (k < 0) {
      k = 0;
      v[0] = q;
      z[0] = -inf;
      z[1] = inf;
      continue;
    }
    double s;
    while (true) {  // z[0] = -inf stops this at k = 0
      const int p = v[k];
      s = ((f[q] + double(q) * q) - (f[p] + double(p) * p)) / (2.0 * (q - p));
      if (s <= z[k]) {
        --k;
        continue;
      }
      break;
    }
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = inf;
  }
  if (k < 0) {
    for (int q = 0; q < n; ++q) d[q] = inf;
    return;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[k + 1] < q) ++k;
    const double dq = q - v[k];
    d[q] = dq * dq + f[v[k]];
  }
}
}  // namespace

void squared_edt(std::vector<float>& grid, const std::vector<int>& dims, CancelToken* cancel) {
  const int nd = static_cast<int>(dims.size());
  std::size_t total = 1;
  for (int n : dims) total *= static_cast<std::size_t>(n);
  if (total == 0) return;
  int maxn = 0;
  for (int n : dims) maxn = std::max(maxn, n);
  std::vector<double> f(maxn), d(maxn), z(maxn + 1);
  std::vector<int> v(maxn);
  for (int axis = 0; axis < nd; ++axis) {
    const int n = dims[axis];
    std::size_t stride = 1;
    for (int a = axis + 1; a < nd; ++a) stride *= static_cast<std::size_t>(dims[a]);
    const std::size_t outer = total / (stride * n);
    for (std::size_t o = 0; o < outer; ++o)
      for (std::size_t in = 0; in < stride; ++in) {
        if (cancel) cancel->throw_if_cancelled();
        const std::size_t base = o * stride * n + in;
        for (int q = 0; q < n; ++q) f[q] = grid[base + q * stride];
        edt_1d(f.data(), n, d.data(), v.data(), z.data());
        for (int q = 0; q < n; ++q) grid[base + q * stride] = static_cast<float>(d[q]);
      }
  }
}

void build_cell_index(TraversabilityGraph& g) {
  const std::size_t ncell = static_cast<std::size_t>(g.nx) * g.ny * g.nz;
  g.cell_start = Eigen::VectorXi::Zero(static_cast<Eigen::Index>(ncell + 1));
  for (Eigen::Index v = 0; v < g.vertex_cell.size(); ++v) ++g.cell_start[g.vertex_cell[v] + 1];
  for (std::size_t c = 0; c < ncell; ++c) g.cell_start[c + 1] += g.cell_start[c];
}

void check_map(const TraversabilityMap& map) {
  using validation::fail;
  const TraversabilityGrid& gr = map.grid;
  const auto L = gr.elevation.size();
  auto need = [&](const char* name, Eigen::Index got, Eigen::Index want) {
    if (got != want)
      fail(std::string("tmap.grid.") + name + " has " + std::to_string(got) + " entries, expected " +
           std::to_string(want));
  };
  if (gr.nx < 0 || gr.ny < 0) fail("tmap.grid.nx and ny must be >= 0, got " + std::to_string(gr.nx) + " x " + std::to_string(gr.ny));
  if (static_cast<long long>(gr.nx) * gr.ny > 400'000'000LL)
    fail("tmap.grid has " + std::to_string(static_cast<long long>(gr.nx) * gr.ny) + " cells, more than 4e8");
  if (L > 0 || gr.nx * gr.ny > 0) {
    if (!(gr.resolution > 0) || !std::isfinite(gr.resolution))
      fail("tmap.grid.resolution must be > 0 [m], got " + std::to_string(gr.resolution));
    if (!std::isfinite(gr.x0) || !std::isfinite(gr.y0)) fail("tmap.grid.x0/y0 must be finite");
    need("cell_start", gr.cell_start.size(), static_cast<Eigen::Index>(gr.nx) * gr.ny + 1);
    need("cell", gr.cell.size(), L);
    need("slope", gr.slope.size(), L);
    need("normal", gr.normal.rows(), L);
    need("label", gr.label.size(), L);
    if (gr.cell_start[0] != 0 || gr.cell_start[gr.cell_start.size() - 1] != L)
      fail("tmap.grid.cell_start must run from 0 to the number of levels (" + std::to_string(L) + ")");
    for (Eigen::Index c = 0; c + 1 < gr.cell_start.size(); ++c) {
      if (gr.cell_start[c + 1] < gr.cell_start[c]) fail("tmap.grid.cell_start must be non-decreasing");
      for (int l = gr.cell_start[c]; l < gr.cell_start[c + 1]; ++l)
        if (gr.cell[l] != c)
          fail("tmap.grid.cell[" + std::to_string(l) + "] is " + std::to_string(gr.cell[l]) + ", expected " +
               std::to_string(c) + " from cell_start");
    }
  }
  if (gr.clearance.size() != 0) need("clearance", gr.clearance.size(), L);
  if (map.labels.size() != map.points.rows())
    fail("tmap.labels has " + std::to_string(map.labels.size()) + " entries, expected one per point (" +
         std::to_string(map.points.rows()) + ")");
}

std::string format_point(const Eigen::Vector3d& p) {
  std::ostringstream o;
  o.precision(6);
  o << "(" << p.x() << ", " << p.y() << ", " << p.z() << ")";
  return o.str();
}

void validate_query(const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                    std::optional<double> start_heading, std::optional<double> goal_heading) {
  if (!start.allFinite()) validation::fail("start must be finite [m], got " + format_point(start));
  if (!goal.allFinite()) validation::fail("goal must be finite [m], got " + format_point(goal));
  if (start_heading && !std::isfinite(*start_heading))
    validation::fail("start_heading must be finite [rad], got " + std::to_string(*start_heading));
  if (goal_heading && !std::isfinite(*goal_heading))
    validation::fail("goal_heading must be finite [rad], got " + std::to_string(*goal_heading));
}

std::string snap_failure_message(const char* which, const Eigen::Vector3d& p, double d, int num_vertices,
                                 double snap_tolerance) {
  std::ostringstream o;
  o.precision(4);
  o << which << " " << format_point(p) << " is ";
  if (num_vertices == 0)
    o << "not on valid terrain: the graph is empty";
  else
    o << d << " m from the nearest valid vertex (snap_tolerance " << snap_tolerance << " m)";
  return o.str();
}

}  // namespace detail

long long TraversabilityGraph::num_edges() const {
  long long n = 0;
  for (auto e : neighbors) n += (e >= 0);
  return n;
}

Eigen::Matrix<int, Eigen::Dynamic, 2, Eigen::RowMajor> TraversabilityGraph::edges() const {
  Eigen::Matrix<int, Eigen::Dynamic, 2, Eigen::RowMajor> out(num_edges(), 2);
  Eigen::Index r = 0;
  const int V = num_vertices();
  for (int v = 0; v < V; ++v)
    for (int d = 0; d < num_dirs; ++d) {
      const int n = neighbors[static_cast<std::size_t>(v) * num_dirs + d];
      if (n < 0) continue;
      out(r, 0) = v;
      out(r, 1) = n;
      ++r;
    }
  return out;
}

Eigen::Vector3i TraversabilityGraph::direction(int d) const {
  if (d < 0 || d >= num_dirs) validation::fail("direction index must be in [0, " + std::to_string(num_dirs) + "), got " + std::to_string(d));
  if (kind == GraphKind::Ground) {
    const auto& l = detail::ground_lattice(num_dirs);
    return {l.dx[d], l.dy[d], 0};
  }
  const auto& t = detail::dirs26();
  return {t.dx[d], t.dy[d], t.dz[d]};
}

int TraversabilityGraph::direction_slot(int d) const {
  if (d < 0 || d >= num_dirs) validation::fail("direction index must be in [0, " + std::to_string(num_dirs) + "), got " + std::to_string(d));
  return kind == GraphKind::Ground ? d : detail::dirs26().slot[d];
}

int TraversabilityGraph::num_headings() const { return kind == GraphKind::Ground ? num_dirs : 8; }

double TraversabilityGraph::slot_heading(int k) const {
  const int H = num_headings();
  if (k < 0 || k >= H) validation::fail("heading slot must be in [0, " + std::to_string(H) + "), got " + std::to_string(k));
  return kind == GraphKind::Ground ? detail::ground_lattice(H).heading[k] : detail::slot_heading(k);
}

int TraversabilityGraph::nearest_vertex(const Eigen::Vector3d& p, double radius, double* distance) const {
  const int V = num_vertices();
  double best = kInf;
  int arg = -1;
  if (V > 0 && p.allFinite() && radius >= 0 && resolution > 0) {
    const double fx = (p.x() - x0) / resolution, fy = (p.y() - y0) / resolution, fz = (p.z() - z0) / resolution;
    const long cx = static_cast<long>(std::floor(std::clamp(fx, -1e9, 1e9)));
    const long cy = static_cast<long>(std::floor(std::clamp(fy, -1e9, 1e9)));
    const long cz = static_cast<long>(std::floor(std::clamp(fz, -1e9, 1e9)));
    const long r = static_cast<long>(std::ceil(std::min(radius, 1e6) / resolution)) + 1;
    const long zlo = nz == 1 ? 0 : std::max(0L, cz - r), zhi = nz == 1 ? 0 : std::min<long>(nz - 1, cz + r);
    const long ylo = std::max(0L, cy - r), yhi = std::min<long>(ny - 1, cy + r);
    const long xlo = std::max(0L, cx - r), xhi = std::min<long>(nx - 1, cx + r);
    for (long iz = zlo; iz <= zhi; ++iz)
      for (long iy = ylo; iy <= yhi; ++iy)
        for (long ix = xlo; ix <= xhi; ++ix) {
          const long c = (iz * ny + iy) * nx + ix;
          for (int v = cell_start[c]; v < cell_start[c + 1]; ++v) {
            const double d = (positions.row(v).transpose() - p).norm();
            if (d < best || (d == best && v < arg)) {
              best = d;
              arg = v;
            }
          }
        }
    if (best > radius) {
      arg = -1;
      best = kInf;
      for (int v = 0; v < V; ++v) best = std::min(best, (positions.row(v).transpose() - p).norm());
    }
  }
  if (distance) *distance = best;
  return arg;
}

std::vector<int> TraversabilityGraph::vertices_within(const Eigen::Vector3d& p, double radius) const {
  std::vector<std::pair<double, int>> found;
  if (num_vertices() > 0 && p.allFinite() && radius >= 0 && resolution > 0) {
    const long r = static_cast<long>(std::ceil(std::min(radius, 1e6) / resolution)) + 1;
    const long cx = static_cast<long>(std::floor(std::clamp((p.x() - x0) / resolution, -1e9, 1e9)));
    const long cy = static_cast<long>(std::floor(std::clamp((p.y() - y0) / resolution, -1e9, 1e9)));
    const long cz = static_cast<long>(std::floor(std::clamp((p.z() - z0) / resolution, -1e9, 1e9)));
    const long zlo = nz == 1 ? 0 : std::max(0L, cz - r), zhi = nz == 1 ? 0 : std::min<long>(nz - 1, cz + r);
    for (long iz = zlo; iz <= zhi; ++iz)
      for (long iy = std::max(0L, cy - r); iy <= std::min<long>(ny - 1, cy + r); ++iy)
        for (long ix = std::max(0L, cx - r); ix <= std::min<long>(nx - 1, cx + r); ++ix) {
          const long c = (iz * ny + iy) * nx + ix;
          for (int v = cell_start[c]; v < cell_start[c + 1]; ++v) {
            const double d = (positions.row(v).transpose() - p).norm();
            if (d <= radius) found.emplace_back(d, v);
          }
        }
  }
  std::sort(found.begin(), found.end());
  std::vector<int> out;
  out.reserve(found.size());
  for (const auto& f : found) out.push_back(f.second);
  return out;
}

namespace {

/// Are the heading slots strictly inside the rotation from `from` through the
/// signed `delta` [rad] all set in `mask`?
bool slots_inside_free(const TraversabilityGraph& g, std::uint32_t mask, double from, double delta) {
  for (int k = 0; k < g.num_headings(); ++k) {
    const double t = std::remainder(g.slot_heading(k) - from, 2.0 * detail::kPi);
    const double u = delta > 0 ? (t < 0 ? t + 2.0 * detail::kPi : t) : (t > 0 ? t - 2.0 * detail::kPi : t);
    const bool inside = delta > 0 ? (u > 1e-12 && u < delta - 1e-12) : (u < -1e-12 && u > delta + 1e-12);
    if (inside && !((mask >> k) & 1u)) return false;
  }
  return true;
}

}  // namespace

bool TraversabilityGraph::rotation_free(int v, double from, double to) const {
  if (v < 0 || v >= num_vertices())
    validation::fail("vertex index must be in [0, " + std::to_string(num_vertices()) + "), got " + std::to_string(v));
  if (!std::isfinite(from) || !std::isfinite(to))
    validation::fail("rotation headings must be finite [rad], got " + std::to_string(from) + " and " + std::to_string(to));
  const std::uint32_t mask = heading_mask[static_cast<std::size_t>(v)];
  const bool swept = kind == GraphKind::Ground && footprint && !(clearance[v] > robot.circumscribed_radius());
  const double z = positions(v, 2), lo = z + detail::band_lo(*this), hi = z + detail::band_hi(*this);
  auto arc_free = [&](double delta) {
    return slots_inside_free(*this, mask, from, delta) &&
           !(swept && footprint->sweep_collides(positions(v, 0), positions(v, 1), lo, hi, from, delta));
  };
  const double delta = std::remainder(to - from, 2.0 * detail::kPi);
  if (delta == 0.0) return true;
  if (std::abs(delta) >= detail::kPi - 1e-12) return arc_free(detail::kPi) || arc_free(-detail::kPi);
  return arc_free(delta);
}

bool TraversabilityGraph::footprint_free(int v, double heading) const {
  if (v < 0 || v >= num_vertices())
    validation::fail("vertex index must be in [0, " + std::to_string(num_vertices()) + "), got " + std::to_string(v));
  if (!std::isfinite(heading)) validation::fail("heading must be finite [rad], got " + std::to_string(heading));
  if (kind == GraphKind::Aerial) return true;  // free voxels are free for every yaw (disk model)
  const double c = clearance[v];
  if (c > robot.circumscribed_radius()) return true;
  if (c < robot.inscribed_radius()) return false;
  const double z = positions(v, 2);
  const double lo = z + detail::band_lo(*this), hi = z + detail::band_hi(*this);
  if (footprint) return !footprint->collides(positions(v, 0), positions(v, 1), lo, hi, heading);
  const FootprintChecker tmp(obstacles, robot.length, robot.width, config.obstacle_margin, resolution);
  return !tmp.collides(positions(v, 0), positions(v, 1), lo, hi, heading);
}

void TraversabilityGraph::check() const {
  using validation::fail;
  const int V = num_vertices();
  auto need = [&](const char* name, long long got, long long want) {
    if (got != want)
      fail(std::string("graph.") + name + " has " + std::to_string(got) + " entries, expected " + std::to_string(want));
  };
  if (kind == GraphKind::Ground ? (num_dirs != 8 && num_dirs != 16 && num_dirs != 32) : num_dirs != 26)
    fail("graph.num_dirs is " + std::to_string(num_dirs) + ", expected 8, 16 or 32 (ground) or 26 (aerial)");
  if (kind == GraphKind::Ground && num_dirs != config.headings)
    fail("graph.num_dirs is " + std::to_string(num_dirs) + ", expected config.headings (" +
         std::to_string(config.headings) + ")");
  if (V > 0 && !(resolution > 0 && std::isfinite(resolution))) fail("graph.resolution must be > 0 [m], got " + std::to_string(resolution));
  if (nx < 0 || ny < 0 || nz < 0) fail("graph lattice dimensions must be >= 0");
  if (static_cast<long long>(nx) * ny * nz > 2'000'000'000LL) fail("graph lattice has too many cells");
  const long long ncell = static_cast<long long>(nx) * ny * nz;
  need("cell_start", cell_start.size(), ncell + 1);
  need("vertex_cell", vertex_cell.size(), V);
  need("cost", cost.size(), V);
  need("slope", slope.size(), V);
  need("normals", normals.rows(), V);
  need("clearance", clearance.size(), V);
  need("heading_mask", static_cast<long long>(heading_mask.size()), V);
  need("neighbors", static_cast<long long>(neighbors.size()), static_cast<long long>(V) * num_dirs);
  if (cell_start[0] != 0 || cell_start[ncell] != V) fail("graph.cell_start must run from 0 to V");
  for (long long c = 0; c < ncell; ++c)
    if (cell_start[c + 1] < cell_start[c]) fail("graph.cell_start must be non-decreasing");
  for (int v = 0; v < V; ++v) {
    const int c = vertex_cell[v];
    if (c < 0 || c >= ncell || v < cell_start[c] || v >= cell_start[c + 1])
      fail("graph.vertex_cell[" + std::to_string(v) + "] disagrees with cell_start");
    if (!positions.row(v).allFinite()) fail("graph.positions[" + std::to_string(v) + "] is not finite");
    if (!(cost[v] >= 0) || !std::isfinite(cost[v])) fail("graph.cost[" + std::to_string(v) + "] must be finite and >= 0");
    if (!std::isfinite(slope[v]) || !normals.row(v).allFinite()) fail("graph.slope/normals[" + std::to_string(v) + "] must be finite");
    if (std::isnan(clearance[v])) fail("graph.clearance[" + std::to_string(v) + "] is NaN");
  }
  for (std::size_t i = 0; i < neighbors.size(); ++i)
    if (neighbors[i] < -1 || neighbors[i] >= V)
      fail("graph.neighbors[" + std::to_string(i) + "] = " + std::to_string(neighbors[i]) + " is not a vertex index or -1");
  if (!obstacles.allFinite()) fail("graph.obstacles must be finite");
}

std::size_t TraversabilityGraph::memory_bytes() const {
  const std::size_t V = static_cast<std::size_t>(num_vertices());
  return V * (3 * 8 + 8 + 8 + 3 * 8 + 8 + 4 + 4) + neighbors.size() * 4 + search_data.size() * 8 +
         search_records.size() * sizeof(SearchRecord) + search_in.size() * 8 + component.size() * 4 +
         arc_mask.size() * sizeof(std::uint32_t) +
         static_cast<std::size_t>(cell_start.size()) * 4 + static_cast<std::size_t>(obstacles.rows()) * 24;
}

TraversabilityGraph build_graph(const TraversabilityMap& map, const RobotProfile& robot, const GraphConfig& config,
                                const CancelCheck& cancel) {
  config.validate();
  robot.validate();
  detail::check_map(map);
  CancelToken cancel_token(cancel);
  TraversabilityGraph g = robot.aerial ? detail::build_aerial_graph(map, robot, config, cancel_token)
                                       : detail::build_ground_graph(map, robot, config, cancel_token);
  cancel_token.throw_if_cancelled();
  g.finalize(/*rebuild_footprint=*/false);  // the ground builder made it already
  return g;
}

namespace {

/// Connected components of the graph's edges taken as undirected: union-find,
/// each vertex labelled with the smallest index in its component.
std::vector<std::int32_t> connected_components(const TraversabilityGraph& g) {
  const int V = g.num_vertices();
  std::vector<std::int32_t> parent(static_cast<std::size_t>(V));
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](std::int32_t a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  for (int v = 0; v < V; ++v)
    for (int d = 0; d < g.num_dirs; ++d) {
      const std::int32_t n = g.neighbors[static_cast<std::size_t>(v) * g.num_dirs + d];
      if (n < 0) continue;
      const std::int32_t a = find(v), b = find(n);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  for (int v = 0; v < V; ++v) parent[v] = find(v);
  return parent;
}

/// A std::vector of n copies of `value` whose buffer was advised
/// (detail::advise_huge_pages) before it was filled.
template <class T>
std::vector<T> huge_page_vector(std::size_t n, const T& value = T()) {
  std::vector<T> v;
  v.reserve(n);
  detail::advise_huge_pages(v.data(), n * sizeof(T));
  v.resize(n, value);
  return v;
}

/// arc_mask (graph.hpp) of every vertex: the arcs between neighbouring
/// slots whose both ends are valid and whose sweep is clear.  Arcs k and
/// k + H/2 agree (the box is symmetric), so the first half is tested, in one
/// colliding_sweeps pass per distinct arc width.
/// With `old` and `old_of`, a vertex v with old_of[v] >= 0 takes
/// old->arc_mask[old_of[v]] instead.
std::vector<std::uint32_t> rotation_arcs(const TraversabilityGraph& g, const TraversabilityGraph* old = nullptr,
                                         const std::vector<int>* old_of = nullptr) {
  const int V = g.num_vertices(), H = g.num_headings();
  const std::uint32_t full = H >= 32 ? ~0u : (1u << H) - 1u;
  std::vector<std::uint32_t> arcs = huge_page_vector<std::uint32_t>(static_cast<std::size_t>(V), full);
  const bool copy = old && old_of && old->arc_mask.size() == static_cast<std::size_t>(old->num_vertices());
  if (g.kind != GraphKind::Ground || !g.footprint) return arcs;
  const double lo = detail::band_lo(g), hi = detail::band_hi(g);
  // Arcs of the first half grouped by their width [rad].
  std::vector<std::pair<double, std::vector<int>>> groups;
  for (int k = 0; k < H / 2; ++k) {
    const double w = std::remainder(g.slot_heading((k + 1) % H) - g.slot_heading(k), 2.0 * detail::kPi);
    auto it = std::find_if(groups.begin(), groups.end(), [&](const auto& e) { return std::abs(e.first - w) < 1e-12; });
    if (it == groups.end()) groups.push_back({w, {k}});
    else it->second.push_back(k);
  }
#pragma omp parallel for schedule(dynamic, 256)
  for (int v = 0; v < V; ++v) {
    if (copy && (*old_of)[static_cast<std::size_t>(v)] >= 0) {
      arcs[static_cast<std::size_t>(v)] = old->arc_mask[static_cast<std::size_t>((*old_of)[static_cast<std::size_t>(v)])];
      continue;
    }
    const std::uint32_t m = g.heading_mask[static_cast<std::size_t>(v)];
    if (g.clearance[v] > g.robot.circumscribed_radius()) continue;  // nothing within reach at any heading
    const double x = g.positions(v, 0), y = g.positions(v, 1), z = g.positions(v, 2);
    std::uint32_t a = 0;
    for (const auto& [width, ks] : groups) {
      int arc_slot[32], n = 0;
      double from[32];
      for (int k : ks)
        if (((m >> k) & 1u) && ((m >> ((k + 1) % H)) & 1u)) {  // both ends valid
          arc_slot[n] = k;
          from[n++] = g.slot_heading(k);
        }
      const std::uint32_t hit = n ? g.footprint->colliding_sweeps(x, y, z + lo, z + hi, from, n, width) : 0;
      for (int i = 0; i < n; ++i)
        if (!((hit >> i) & 1u)) a |= (1u << arc_slot[i]) | (1u << (arc_slot[i] + H / 2));
    }
    arcs[static_cast<std::size_t>(v)] = a;
  }
  return arcs;
}

/// Has every edge u -> v (direction d) its reverse v -> u?
bool edges_symmetric(const TraversabilityGraph& g) {
  const int V = g.num_vertices(), D = g.num_dirs;
  std::vector<int> opp(static_cast<std::size_t>(D), -1);
  for (int d = 0; d < D; ++d)
    for (int e = 0; e < D; ++e)
      if (g.direction(e) == -g.direction(d)) opp[d] = e;
  bool symmetric = true;
#pragma omp parallel for schedule(static) reduction(&& : symmetric)
  for (int v = 0; v < V; ++v)
    for (int d = 0; d < D; ++d) {
      const int n = g.neighbors[static_cast<std::size_t>(v) * D + d];
      if (n >= 0 && g.neighbors[static_cast<std::size_t>(n) * D + opp[d]] != v) symmetric = false;
    }
  return symmetric;
}

/// search_data (graph.hpp) of every vertex.
std::vector<double> vertex_search_data(const TraversabilityGraph& g) {
  const int V = g.num_vertices();
  std::vector<double> data = huge_page_vector<double>(static_cast<std::size_t>(V) * 8, 0.0);
#pragma omp parallel for schedule(static)
  for (int v = 0; v < V; ++v) {
    double* h = &data[static_cast<std::size_t>(v) * 8];
    h[0] = g.positions(v, 0);
    h[1] = g.positions(v, 1);
    h[2] = g.positions(v, 2);
    h[3] = g.cost[v];
    const double nx = g.normals(v, 0), ny = g.normals(v, 1), nxy = std::sqrt(nx * nx + ny * ny);
    const double s = std::sin(g.slope[v]);
    h[4] = s;
    // The normal leans downhill, so the uphill unit direction is -n_xy/|n_xy|.
    if (nxy > 1e-12 && s != 0.0) {
      h[5] = -s * nx / nxy;
      h[6] = -s * ny / nxy;
    }
  }
  return data;
}

/// Is g a ground graph on its 8-neighbour lattice with every vertex at its
/// cell centre (the planner then derives the heuristic from cell indices)?
bool on_cell_centres(const TraversabilityGraph& g) {
  const int V = g.num_vertices();
  if (!(g.kind == GraphKind::Ground && g.num_dirs == 8 && g.resolution > 0 && g.nx > 0 && g.ny > 0 &&
        g.vertex_cell.size() == V && g.neighbors.size() == static_cast<std::size_t>(V) * 8))
    return false;
  bool centred = true;
#pragma omp parallel for schedule(static) reduction(&& : centred)
  for (int v = 0; v < V; ++v) {
    const int c = g.vertex_cell[v];
    if (c < 0 || c >= g.nx * g.ny) {
      centred = false;
      continue;
    }
    const double cx = g.x0 + (c % g.nx + 0.5) * g.resolution, cy = g.y0 + (c / g.nx + 0.5) * g.resolution;
    if (!(std::abs(g.positions(v, 0) - cx) <= 1e-9 * g.resolution &&
          std::abs(g.positions(v, 1) - cy) <= 1e-9 * g.resolution))
      centred = false;
  }
  return centred;
}

/// search_records (graph.hpp) of a graph on cell centres; empty when an edge
/// leaves the 8-neighbourhood (no fast path then).
std::vector<TraversabilityGraph::SearchRecord> vertex_search_records(const TraversabilityGraph& g) {
  const int V = g.num_vertices(), nx = g.nx;
  auto records = huge_page_vector<TraversabilityGraph::SearchRecord>(static_cast<std::size_t>(V));
  bool lattice = true;
#pragma omp parallel for schedule(static) reduction(&& : lattice)
  for (int v = 0; v < V; ++v) {
    TraversabilityGraph::SearchRecord& r = records[static_cast<std::size_t>(v)];
    const double* h = &g.search_data[static_cast<std::size_t>(v) * 8];
    r.sin_slope = h[4];
    r.uphill_x = h[5];
    r.uphill_y = h[6];
    r.ix = g.vertex_cell[v] % nx;
    r.iy = g.vertex_cell[v] / nx;
    for (int d = 0; d < 8; ++d) {
      const int n = g.neighbors[static_cast<std::size_t>(v) * 8 + d];
      r.neighbors[d] = n;
      r.step[d] = std::numeric_limits<double>::infinity();
      if (n < 0 || n >= V) continue;
      if (g.vertex_cell[n] != g.vertex_cell[v] + detail::kDx8[d] + detail::kDy8[d] * nx) lattice = false;
      const double dx = g.positions(n, 0) - g.positions(v, 0), dy = g.positions(n, 1) - g.positions(v, 1),
                   dz = g.positions(n, 2) - g.positions(v, 2);
      r.step[d] = g.cost[n] + g.config.distance_weight * std::sqrt(dx * dx + dy * dy + dz * dz);
    }
  }
  if (!lattice) records.clear();
  return records;
}

/// search_in (graph.hpp): entries 3..6 of each vertex's search_data.
std::vector<double> vertex_search_in(const TraversabilityGraph& g) {
  const std::size_t V = static_cast<std::size_t>(g.num_vertices());
  std::vector<double> in = huge_page_vector<double>(V * 4);
#pragma omp parallel for schedule(static)
  for (std::size_t v = 0; v < V; ++v)
    for (int k = 0; k < 4; ++k) in[v * 4 + k] = g.search_data[v * 8 + 3 + k];
  return in;
}

}  // namespace

namespace detail {

constexpr std::size_t kHugePage = std::size_t{2} << 20;  // [bytes] x86-64 and arm64 transparent huge page

void advise_huge_pages(const void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  const auto lo = (reinterpret_cast<std::uintptr_t>(p) + kHugePage - 1) / kHugePage * kHugePage;
  const auto hi = (reinterpret_cast<std::uintptr_t>(p) + bytes) / kHugePage * kHugePage;
  if (p != nullptr && hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);  // advice only
#else
  (void)p;
  (void)bytes;
#endif
}

void* alloc_huge_pages(std::size_t bytes) {
  const std::size_t n = (std::max<std::size_t>(bytes, 1) + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(kHugePage, n);
  if (p == nullptr) throw std::bad_alloc();
  advise_huge_pages(p, n);
  return p;
}

}  // namespace detail

namespace {

/// finalize()'s arrays after the footprint checker, arc_mask as given.
void finalize_search_arrays(TraversabilityGraph& g) {
  g.component = connected_components(g);
  g.symmetric_edges = edges_symmetric(g);
  g.search_data = vertex_search_data(g);
  // The planner's ground fast path: one record per vertex (see graph.hpp).
  g.search_records.clear();
  g.search_in.clear();
  if (on_cell_centres(g)) g.search_records = vertex_search_records(g);
  if (!g.search_records.empty()) g.search_in = vertex_search_in(g);
}

}  // namespace

void TraversabilityGraph::finalize(bool rebuild_footprint) {
  if (rebuild_footprint || (kind == GraphKind::Ground && !footprint)) footprint.reset();
  if (kind == GraphKind::Ground && !footprint)
    footprint = std::make_shared<const FootprintChecker>(obstacles, robot.length, robot.width, config.obstacle_margin,
                                                         resolution > 0 ? resolution : 0.1);
  arc_mask = rotation_arcs(*this);
  finalize_search_arrays(*this);
}

namespace detail {

void finalize_patched(TraversabilityGraph& g, const TraversabilityGraph& old, const std::vector<int>& old_of) {
  if (old_of.size() != static_cast<std::size_t>(g.num_vertices()) || !g.footprint) {
    g.finalize(/*rebuild_footprint=*/false);
    return;
  }
  g.arc_mask = rotation_arcs(g, &old, &old_of);
  finalize_search_arrays(g);
}

}  // namespace detail

TraversabilityMap heightmap_to_map(const Eigen::MatrixXd& elevation,
                                   const Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>& obstacle,
                                   double resolution, double x0, double y0, const Points3& obstacle_points) {
  using validation::fail;
  validation::require_positive("heightmap.resolution", resolution, "m");
  validation::require_finite("heightmap.x0", x0, "m");
  validation::require_finite("heightmap.y0", y0, "m");
  const int ny = static_cast<int>(elevation.rows()), nx = static_cast<int>(elevation.cols());
  if (obstacle.size() != 0 && (obstacle.rows() != ny || obstacle.cols() != nx))
    fail("heightmap.obstacle has shape (" + std::to_string(obstacle.rows()) + ", " + std::to_string(obstacle.cols()) +
         "), expected the elevation's (" + std::to_string(ny) + ", " + std::to_string(nx) + ")");
  if (!obstacle_points.allFinite()) fail("heightmap.obstacle_points must be finite");
  TraversabilityMap m;
  TraversabilityGrid& g = m.grid;
  g.resolution = resolution;
  g.x0 = x0;
  g.y0 = y0;
  g.nx = nx;
  g.ny = ny;
  g.cell_start = Eigen::VectorXi::Zero(static_cast<Eigen::Index>(nx) * ny + 1);
  int L = 0;
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      if (std::isfinite(elevation(iy, ix))) ++L;
      g.cell_start[iy * nx + ix + 1] = L;
    }
  g.cell.resize(L);
  g.elevation.resize(L);
  g.slope.resize(L);
  g.normal.resize(L, 3);
  g.bottom.resize(L);
  g.step = Eigen::VectorXd::Zero(L);
  g.roughness = Eigen::VectorXd::Zero(L);
  g.clearance = Eigen::VectorXd::Constant(L, kInf);
  g.num_points = Eigen::VectorXi::Ones(L);
  g.label.resize(L);
  auto z_at = [&](int ix, int iy, double fallback) {
    if (ix < 0 || iy < 0 || ix >= nx || iy >= ny || !std::isfinite(elevation(iy, ix))) return fallback;
    return elevation(iy, ix);
  };
  int l = 0;
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      const double z = elevation(iy, ix);
      if (!std::isfinite(z)) continue;
      // Central differences where both neighbours exist, one-sided otherwise.
      const double zl = z_at(ix - 1, iy, z), zr = z_at(ix + 1, iy, z);
      const double zd = z_at(ix, iy - 1, z), zu = z_at(ix, iy + 1, z);
      const int sx = (std::isfinite(z_at(ix - 1, iy, kInf)) ? 1 : 0) + (std::isfinite(z_at(ix + 1, iy, kInf)) ? 1 : 0);
      const int sy = (std::isfinite(z_at(ix, iy - 1, kInf)) ? 1 : 0) + (std::isfinite(z_at(ix, iy + 1, kInf)) ? 1 : 0);
      const double a = sx ? (zr - zl) / (sx * resolution) : 0.0;  // dz/dx
      const double b = sy ? (zu - zd) / (sy * resolution) : 0.0;  // dz/dy
      Eigen::Vector3d n(-a, -b, 1.0);
      g.cell[l] = iy * nx + ix;
      g.elevation[l] = z;
      g.bottom[l] = z;
      for (int k = 0; k < 8; ++k) {
        static constexpr int ddx[8] = {1, 1, 0, -1, -1, -1, 0, 1}, ddy[8] = {0, 1, 1, 1, 0, -1, -1, -1};
        const double zn = z_at(ix + ddx[k], iy + ddy[k], z);
        g.step[l] = std::max(g.step[l], std::abs(zn - z));
      }
      g.slope[l] = std::acos(1.0 / std::sqrt(a * a + b * b + 1.0));  // Eq. 3
      g.normal.row(l) = n.normalized().transpose();
      const bool obs = obstacle.size() != 0 && obstacle(iy, ix) != 0;
      g.label[l] = static_cast<std::uint8_t>(obs ? Label::Obstacle : Label::Free);
      ++l;
    }
  // Obstacle cells also become 2 m pillars of points at their centre (one
  // every 0.1 m), so they block the robot's body, not only its feet.
  std::vector<Eigen::Vector3d> pillars;
  for (int l2 = 0; l2 < L; ++l2) {
    if (g.label[l2] != static_cast<std::uint8_t>(Label::Obstacle)) continue;
    const int c = g.cell[l2];
    for (int k = 0; k <= 20; ++k)
      pillars.emplace_back(x0 + (c % nx + 0.5) * resolution, y0 + (c / nx + 0.5) * resolution,
                           g.elevation[l2] + 0.1 * k);
  }
  m.points.resize(obstacle_points.rows() + static_cast<Eigen::Index>(pillars.size()), 3);
  m.points.topRows(obstacle_points.rows()) = obstacle_points;
  for (std::size_t i = 0; i < pillars.size(); ++i)
    m.points.row(obstacle_points.rows() + static_cast<Eigen::Index>(i)) = pillars[i].transpose();
  const Eigen::Index M = m.points.rows();
  m.labels = LabelVector::Constant(M, static_cast<std::uint8_t>(Label::Obstacle));
  m.normals = Points3::Zero(M, 3);
  m.slope = Eigen::VectorXd::Zero(M);
  m.point_level = Eigen::VectorXi::Constant(M, -1);
  return m;
}

}  // namespace mmnav

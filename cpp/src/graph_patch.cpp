// Incremental ground graph: the graph of a new map from the graph of an old
// one, rebuilding only the cells a change can reach (docs/online.md,
// "Graph patch").
//
// Stages: (1) align the two grids in one frame; (2) mark the cells whose
// levels or obstacle points differ; (3) dilate that mask by the graph's
// reach into the cells to recompute ("inner"), and once more into the cells
// whose map data the recomputation reads ("keep"); (4) build the ground
// graph of the new map restricted to the keep cells, on the new map's own
// grid, so its inner vertices are what a full build gives; (5) splice: inner
// vertices from that build, the others copied from the old graph, renumbered
// in level order as build_graph numbers them; (6) obstacles, footprint
// checker and derived arrays (finalize) for the whole graph.  A grid whose
// origin moved is rebuilt in full.
#include "graph_detail.hpp"
#include "mmnav/footprint.hpp"
#include "mmnav/validation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>

namespace mmnav::detail {

namespace {

double lap_seconds(std::chrono::steady_clock::time_point& t0) {
  const auto now = std::chrono::steady_clock::now();
  const double s = std::chrono::duration<double>(now - t0).count();
  t0 = now;
  return s;
}

/// Both grids in one frame U of cells: U cell (i, j) is new cell
/// (i - px, j - py) and old cell (i - px + ox, j - py + oy).
struct UnionFrame {
  int ox = 0, oy = 0;  ///< old index minus new index of the same cell
  int px = 0, py = 0;  ///< U index minus new index
  int nu = 0, nv = 0;  ///< U size
  double ux0 = 0, uy0 = 0, res = 0;  ///< [m] min corner of U cell (0, 0), cell edge

  long long new_cell(int i, int j, const TraversabilityGrid& g) const {
    const int ix = i - px, iy = j - py;
    return (ix < 0 || iy < 0 || ix >= g.nx || iy >= g.ny) ? -1 : static_cast<long long>(iy) * g.nx + ix;
  }
  long long old_cell(int i, int j, const TraversabilityGrid& g) const {
    const int ix = i - px + ox, iy = j - py + oy;
    return (ix < 0 || iy < 0 || ix >= g.nx || iy >= g.ny) ? -1 : static_cast<long long>(iy) * g.nx + ix;
  }
  std::size_t index(int i, int j) const { return static_cast<std::size_t>(j) * nu + i; }
  /// U cell of a point [m], clamped into U.
  std::size_t point_cell(double x, double y) const {
    const int i = static_cast<int>(std::clamp(std::floor((x - ux0) / res), 0.0, double(nu - 1)));
    const int j = static_cast<int>(std::clamp(std::floor((y - uy0) / res), 0.0, double(nv - 1)));
    return index(i, j);
  }
};

/// The frame of both grids, or false when they do not share cells (other
/// resolution, origins not a whole number of cells apart).
bool union_frame(const TraversabilityGrid& o, const TraversabilityGrid& n, UnionFrame& u) {
  if (!(o.resolution == n.resolution) || !(n.resolution > 0)) return false;
  const double res = n.resolution;
  const double fx = (n.x0 - o.x0) / res, fy = (n.y0 - o.y0) / res;
  if (std::abs(fx) > 1e7 || std::abs(fy) > 1e7) return false;
  u.ox = static_cast<int>(std::llround(fx));
  u.oy = static_cast<int>(std::llround(fy));
  if (std::abs(fx - u.ox) > 1e-6 || std::abs(fy - u.oy) > 1e-6) return false;
  u.px = std::max(0, u.ox);
  u.py = std::max(0, u.oy);
  u.nu = std::max(u.px + n.nx, u.px - u.ox + o.nx);
  u.nv = std::max(u.py + n.ny, u.py - u.oy + o.ny);
  u.res = res;
  u.ux0 = n.x0 - u.px * res;
  u.uy0 = n.y0 - u.py * res;
  return true;
}

bool same_value(double a, double b) { return a == b || (std::isnan(a) && std::isnan(b)); }

/// Do the levels of old cell `co` and new cell `cn` (-1: outside the grid,
/// no levels) agree in everything the ground graph reads?
bool same_cell_levels(const TraversabilityGrid& o, long long co, const TraversabilityGrid& n, long long cn) {
  const int o0 = co < 0 ? 0 : o.cell_start[co], o1 = co < 0 ? 0 : o.cell_start[co + 1];
  const int n0 = cn < 0 ? 0 : n.cell_start[cn], n1 = cn < 0 ? 0 : n.cell_start[cn + 1];
  if (o1 - o0 != n1 - n0) return false;
  const bool oc = o.clearance.size() != 0, nc = n.clearance.size() != 0;
  for (int k = 0; k < o1 - o0; ++k) {
    const int a = o0 + k, b = n0 + k;
    if (!same_value(o.elevation[a], n.elevation[b]) || !same_value(o.slope[a], n.slope[b]) ||
        o.label[a] != n.label[b])
      return false;
    for (int d = 0; d < 3; ++d)
      if (!same_value(o.normal(a, d), n.normal(b, d))) return false;
    const double ca = oc ? o.clearance[a] : kInf, cb = nc ? n.clearance[b] : kInf;
    if (!same_value(ca, cb)) return false;
  }
  return true;
}

/// Order-independent 64-bit digest of each U cell's obstacle points.
std::vector<std::uint64_t> obstacle_digest(const TraversabilityMap& m, const UnionFrame& u) {
  std::vector<std::uint64_t> h(static_cast<std::size_t>(u.nu) * u.nv, 0);
  auto mix = [](std::uint64_t x) {
    x ^= x >> 33;
    x *= 0xff51afd7ed558ccdULL;
    x ^= x >> 33;
    x *= 0xc4ceb9fe1a85ec53ULL;
    return x ^ (x >> 33);
  };
  for (Eigen::Index i = 0; i < m.points.rows(); ++i) {
    if (m.labels[i] != static_cast<std::uint8_t>(Label::Obstacle) || !m.points.row(i).allFinite()) continue;
    std::uint64_t a = 0x9e3779b97f4a7c15ULL;
    for (int d = 0; d < 3; ++d) {
      std::uint64_t bits;
      const double v = m.points(i, d);
      std::memcpy(&bits, &v, sizeof bits);
      a = mix(a ^ bits) + 0x9e3779b97f4a7c15ULL * (d + 1);
    }
    h[u.point_cell(m.points(i, 0), m.points(i, 1))] += a | 1ULL;
  }
  return h;
}

/// Cells of U whose levels or obstacle points differ between the maps.
std::vector<std::uint8_t> changed_cells(const TraversabilityMap& om, const TraversabilityMap& nm, const UnionFrame& u,
                                        CancelToken& cancel) {
  const auto ho = obstacle_digest(om, u), hn = obstacle_digest(nm, u);
  std::vector<std::uint8_t> changed(ho.size(), 0);
  for (int j = 0; j < u.nv; ++j) {
    cancel.throw_if_cancelled();
    for (int i = 0; i < u.nu; ++i) {
      const std::size_t k = u.index(i, j);
      changed[k] = ho[k] != hn[k] || !same_cell_levels(om.grid, u.old_cell(i, j, om.grid), nm.grid,
                                                       u.new_cell(i, j, nm.grid));
    }
  }
  return changed;
}

/// Square (Chebyshev) dilation of a U mask by r cells, separable, with
/// running counts.
std::vector<std::uint8_t> dilate(const std::vector<std::uint8_t>& m, int nu, int nv, int r) {
  std::vector<std::uint8_t> rows(m.size(), 0), out(m.size(), 0);
  std::vector<int> ps(static_cast<std::size_t>(std::max(nu, nv)) + 1);
  for (int j = 0; j < nv; ++j) {
    ps[0] = 0;
    for (int i = 0; i < nu; ++i) ps[i + 1] = ps[i] + m[static_cast<std::size_t>(j) * nu + i];
    for (int i = 0; i < nu; ++i)
      rows[static_cast<std::size_t>(j) * nu + i] = ps[std::min(nu, i + r + 1)] - ps[std::max(0, i - r)] > 0;
  }
  for (int i = 0; i < nu; ++i) {
    ps[0] = 0;
    for (int j = 0; j < nv; ++j) ps[j + 1] = ps[j] + rows[static_cast<std::size_t>(j) * nu + i];
    for (int j = 0; j < nv; ++j)
      out[static_cast<std::size_t>(j) * nu + i] = ps[std::min(nv, j + r + 1)] - ps[std::max(0, j - r)] > 0;
  }
  return out;
}

/// `map` restricted to the new-grid cells with keep[c] (same grid geometry,
/// so cell centres are bit-identical): their levels, and the obstacle points
/// that lie in them.  `full_level` receives each kept level's index in map.
TraversabilityMap region_map(const TraversabilityMap& map, const std::vector<std::uint8_t>& keep,
                             std::vector<int>& full_level) {
  const TraversabilityGrid& g = map.grid;
  TraversabilityMap r;
  TraversabilityGrid& rg = r.grid;
  rg.resolution = g.resolution;
  rg.x0 = g.x0;
  rg.y0 = g.y0;
  rg.nx = g.nx;
  rg.ny = g.ny;
  const long long cells = static_cast<long long>(g.nx) * g.ny;
  rg.cell_start.resize(cells + 1);
  full_level.clear();
  rg.cell_start[0] = 0;
  for (long long c = 0; c < cells; ++c) {
    if (keep[static_cast<std::size_t>(c)])
      for (int l = g.cell_start[c]; l < g.cell_start[c + 1]; ++l) full_level.push_back(l);
    rg.cell_start[c + 1] = static_cast<int>(full_level.size());
  }
  const Eigen::Index L = static_cast<Eigen::Index>(full_level.size());
  const bool has_clear = g.clearance.size() != 0;
  rg.cell.resize(L);
  rg.elevation.resize(L);
  rg.bottom.resize(L);
  rg.slope.resize(L);
  rg.normal.resize(L, 3);
  rg.step.resize(L);
  rg.roughness.resize(L);
  if (has_clear) rg.clearance.resize(L);
  rg.num_points.resize(L);
  rg.label.resize(L);
  for (Eigen::Index k = 0; k < L; ++k) {
    const int l = full_level[static_cast<std::size_t>(k)];
    rg.cell[k] = g.cell[l];
    rg.elevation[k] = g.elevation[l];
    rg.bottom[k] = g.bottom.size() ? g.bottom[l] : g.elevation[l];
    rg.slope[k] = g.slope[l];
    rg.normal.row(k) = g.normal.row(l);
    rg.step[k] = g.step.size() ? g.step[l] : 0.0;
    rg.roughness[k] = g.roughness.size() ? g.roughness[l] : 0.0;
    if (has_clear) rg.clearance[k] = g.clearance[l];
    rg.num_points[k] = g.num_points.size() ? g.num_points[l] : 1;
    rg.label[k] = g.label[l];
  }
  std::vector<Eigen::Index> pts;
  for (Eigen::Index i = 0; i < map.points.rows(); ++i) {
    if (map.labels[i] != static_cast<std::uint8_t>(Label::Obstacle) || !map.points.row(i).allFinite()) continue;
    const double fx = std::floor((map.points(i, 0) - g.x0) / g.resolution);
    const double fy = std::floor((map.points(i, 1) - g.y0) / g.resolution);
    const double cx = std::clamp(fx, 0.0, double(g.nx - 1)), cy = std::clamp(fy, 0.0, double(g.ny - 1));
    if (keep[static_cast<std::size_t>(cy * g.nx + cx)]) pts.push_back(i);
  }
  const Eigen::Index M = static_cast<Eigen::Index>(pts.size());
  r.points.resize(M, 3);
  for (Eigen::Index k = 0; k < M; ++k) r.points.row(k) = map.points.row(pts[static_cast<std::size_t>(k)]);
  r.labels = LabelVector::Constant(M, static_cast<std::uint8_t>(Label::Obstacle));
  r.normals = Points3::Zero(M, 3);
  r.slope = Eigen::VectorXd::Zero(M);
  r.point_level = Eigen::VectorXi::Constant(M, -1);
  return r;
}

TraversabilityGraph full_ground_graph(const TraversabilityMap& map, const RobotProfile& robot,
                                      const GraphConfig& config, std::vector<int>& level_vertex,
                                      GraphPatchStats& stats, CancelToken& cancel) {
  TraversabilityGraph g = build_ground_graph(map, robot, config, cancel);
  cancel.throw_if_cancelled();
  g.finalize(/*rebuild_footprint=*/false);
  level_vertex = ground_level_vertices(g, map);
  stats.full_rebuild = true;
  stats.num_levels_recomputed = map.grid.num_levels();
  stats.num_vertices_recomputed = g.num_vertices();
  return g;
}

/// Index maps between the two maps' levels and the old graph's vertices.
struct LevelMaps {
  std::vector<int> old_vertex_level;  ///< (V_old,) old vertex -> old level
  std::vector<int> old_to_new_level;  ///< (L_old,) old level -> new level of the same cell and rank (-1: none)
};

LevelMaps level_maps(const TraversabilityGraph& og, const std::vector<int>& old_lv, const TraversabilityGrid& o,
                     const TraversabilityGrid& n, const UnionFrame& u) {
  LevelMaps m;
  m.old_vertex_level.assign(static_cast<std::size_t>(og.num_vertices()), -1);
  for (std::size_t l = 0; l < old_lv.size(); ++l)
    if (old_lv[l] >= 0) m.old_vertex_level[static_cast<std::size_t>(old_lv[l])] = static_cast<int>(l);
  m.old_to_new_level.assign(static_cast<std::size_t>(o.num_levels()), -1);
  for (int l = 0; l < o.num_levels(); ++l) {
    const int co = o.cell[l];
    const int i = co % o.nx + u.px - u.ox, j = co / o.nx + u.py - u.oy;
    const long long cn = u.new_cell(i, j, n);
    if (cn < 0) continue;
    const int rank = l - o.cell_start[co];
    if (rank < n.cell_start[cn + 1] - n.cell_start[cn]) m.old_to_new_level[static_cast<std::size_t>(l)] = n.cell_start[cn] + rank;
  }
  return m;
}

}  // namespace

std::vector<int> ground_level_vertices(const TraversabilityGraph& g, const TraversabilityMap& map) {
  const TraversabilityGrid& gr = map.grid;
  std::vector<int> lv(static_cast<std::size_t>(gr.num_levels()), -1);
  if (g.kind != GraphKind::Ground || g.nx != gr.nx || g.ny != gr.ny) return lv;
  const long long cells = static_cast<long long>(gr.nx) * gr.ny;
  for (long long c = 0; c < cells; ++c) {
    int v = g.cell_start[c];
    for (int l = gr.cell_start[c]; l < gr.cell_start[c + 1] && v < g.cell_start[c + 1]; ++l)
      if (g.positions(v, 2) == gr.elevation[l]) lv[static_cast<std::size_t>(l)] = v++;
  }
  return lv;
}

int ground_graph_reach(const RobotProfile& robot, const GraphConfig& config, double resolution, int headings) {
  const double res = std::max(resolution, 1e-9);
  const double r_out = robot.circumscribed_radius();
  const int support = static_cast<int>(std::ceil(r_out / res));  // the support window (Wc)
  const int obstacle = static_cast<int>(std::ceil((std::max(config.clearance_search_radius, r_out) +
                                                   config.obstacle_margin) / res)) + 1;
  const int move = headings >= 32 ? 3 : headings >= 16 ? 2 : 1;  // longest lattice move, cells per axis
  return obstacle + support + move + 1;
}

TraversabilityGraph patch_ground_graph(const TraversabilityGraph& old_graph, const std::vector<int>& old_level_vertex,
                                       const TraversabilityMap& old_map, const TraversabilityMap& new_map,
                                       std::vector<int>& level_vertex, GraphPatchStats& stats, CancelToken& cancel) {
  stats = GraphPatchStats{};
  auto t0 = std::chrono::steady_clock::now();
  const RobotProfile& robot = old_graph.robot;
  const GraphConfig& config = old_graph.config;
  if (old_graph.kind != GraphKind::Ground || robot.aerial)
    validation::fail("patch_ground_graph needs a ground graph, got an aerial one");
  check_map(new_map);
  const TraversabilityGrid &o = old_map.grid, &n = new_map.grid;
  UnionFrame u;
  const bool patchable = old_level_vertex.size() == static_cast<std::size_t>(o.num_levels()) &&
                         old_graph.nx == o.nx && old_graph.ny == o.ny && union_frame(o, n, u);
  // A moved origin moves every cell centre's coordinates in the last bits,
  // and a copied clearance at the search radius would then differ from a
  // full build's (docs/online.md, "A moved grid origin").
  const bool same_origin = patchable && o.x0 == n.x0 && o.y0 == n.y0;
  if (!same_origin) return full_ground_graph(new_map, robot, config, level_vertex, stats, cancel);

  // 2-3. Changed cells, the cells to recompute, the cells their build reads.
  const std::vector<std::uint8_t> changed = changed_cells(old_map, new_map, u, cancel);
  for (int j = 0; j < u.nv; ++j)
    for (int i = 0; i < u.nu; ++i)
      if (changed[u.index(i, j)]) {
        ++stats.num_cells_changed;
        stats.changed_box = {std::min(stats.changed_box[0], u.ux0 + i * u.res),
                             std::min(stats.changed_box[1], u.uy0 + j * u.res),
                             std::max(stats.changed_box[2], u.ux0 + (i + 1) * u.res),
                             std::max(stats.changed_box[3], u.uy0 + (j + 1) * u.res)};
      }
  const int reach = ground_graph_reach(robot, config, n.resolution, config.headings);
  const std::vector<std::uint8_t> inner_u = dilate(changed, u.nu, u.nv, reach);
  const std::vector<std::uint8_t> keep_u = dilate(inner_u, u.nu, u.nv, reach);
  const long long cells = static_cast<long long>(n.nx) * n.ny;
  std::vector<std::uint8_t> inner(static_cast<std::size_t>(cells)), keep(static_cast<std::size_t>(cells));
  for (int iy = 0; iy < n.ny; ++iy)
    for (int ix = 0; ix < n.nx; ++ix) {
      const std::size_t k = u.index(ix + u.px, iy + u.py), c = static_cast<std::size_t>(iy) * n.nx + ix;
      inner[c] = inner_u[k];
      keep[c] = keep_u[k];
    }
  for (int l = 0; l < n.num_levels(); ++l) stats.num_levels_recomputed += inner[static_cast<std::size_t>(n.cell[l])];
  // Most of the map recomputed anyway: the plain build is faster.
  if (stats.num_levels_recomputed > 0.6 * n.num_levels()) {
    const GraphPatchStats keep_stats = stats;
    TraversabilityGraph g = full_ground_graph(new_map, robot, config, level_vertex, stats, cancel);
    stats.num_cells_changed = keep_stats.num_cells_changed;
    stats.changed_box = keep_stats.changed_box;
    return g;
  }

  stats.seconds_diff = lap_seconds(t0);

  // 4. The region build.
  std::vector<int> region_level;  // region level -> new level
  TraversabilityGraph rg;
  std::vector<int> region_lv;
  if (stats.num_levels_recomputed > 0) {
    const TraversabilityMap region = region_map(new_map, keep, region_level);
    rg = build_ground_graph(region, robot, config, cancel);
    region_lv = ground_level_vertices(rg, region);
  }
  std::vector<int> region_vertex_level(static_cast<std::size_t>(rg.num_vertices()), -1);  // region vertex -> new level
  std::vector<int> region_of_level(static_cast<std::size_t>(n.num_levels()), -1);       // new level -> region vertex
  for (std::size_t k = 0; k < region_lv.size(); ++k) {
    if (region_lv[k] < 0) continue;
    region_vertex_level[static_cast<std::size_t>(region_lv[k])] = region_level[k];
    region_of_level[static_cast<std::size_t>(region_level[k])] = region_lv[k];
  }
  cancel.throw_if_cancelled();
  stats.seconds_region = lap_seconds(t0);

  // 5. Splice, in new level order.
  const LevelMaps maps = level_maps(old_graph, old_level_vertex, o, n, u);
  std::vector<int> new_to_old_level(static_cast<std::size_t>(n.num_levels()), -1);
  for (std::size_t l = 0; l < maps.old_to_new_level.size(); ++l)
    if (maps.old_to_new_level[l] >= 0) new_to_old_level[static_cast<std::size_t>(maps.old_to_new_level[l])] = static_cast<int>(l);
  level_vertex.assign(static_cast<std::size_t>(n.num_levels()), -1);
  std::vector<int> src;  // per new vertex: region vertex (inner) or old vertex (outer)
  std::vector<std::uint8_t> from_region;
  for (int l = 0; l < n.num_levels(); ++l) {
    int s = -1;
    const bool in = inner[static_cast<std::size_t>(n.cell[l])];
    if (in) {
      s = region_of_level[static_cast<std::size_t>(l)];
    } else {
      const int lo = new_to_old_level[static_cast<std::size_t>(l)];
      s = lo >= 0 ? old_level_vertex[static_cast<std::size_t>(lo)] : -1;
    }
    if (s < 0) continue;
    level_vertex[static_cast<std::size_t>(l)] = static_cast<int>(src.size());
    src.push_back(s);
    from_region.push_back(in);
  }
  const int V = static_cast<int>(src.size()), H = old_graph.num_dirs;
  TraversabilityGraph g = empty_ground_graph(n, robot, config, H);
  g.positions.resize(V, 3);
  g.cost.resize(V);
  g.slope.resize(V);
  g.normals.resize(V, 3);
  g.clearance.resize(V);
  g.vertex_cell.resize(V);
  g.heading_mask.assign(static_cast<std::size_t>(V), 0);
  g.neighbors.assign(static_cast<std::size_t>(V) * H, -1);
  bool consistent = true;
  std::vector<int> vertex_level(static_cast<std::size_t>(V));
  for (std::size_t l = 0; l < level_vertex.size(); ++l)
    if (level_vertex[l] >= 0) vertex_level[static_cast<std::size_t>(level_vertex[l])] = static_cast<int>(l);
  for (int v = 0; v < V; ++v) {
    const int l = vertex_level[static_cast<std::size_t>(v)], s = src[static_cast<std::size_t>(v)];
    const TraversabilityGraph& sg = from_region[static_cast<std::size_t>(v)] ? rg : old_graph;
    const int c = n.cell[l];
    g.positions.row(v) << n.x0 + (c % n.nx + 0.5) * n.resolution, n.y0 + (c / n.nx + 0.5) * n.resolution,
        n.elevation[l];
    g.cost[v] = sg.cost[s];
    g.slope[v] = sg.slope[s];
    g.normals.row(v) = sg.normals.row(s);
    g.clearance[v] = sg.clearance[s];
    g.vertex_cell[v] = c;
    g.heading_mask[static_cast<std::size_t>(v)] = sg.heading_mask[static_cast<std::size_t>(s)];
    for (int d = 0; d < H; ++d) {
      const int t = sg.neighbors[static_cast<std::size_t>(s) * H + d];
      if (t < 0) continue;
      int tl;  // the target's new level
      if (from_region[static_cast<std::size_t>(v)]) {
        tl = region_vertex_level[static_cast<std::size_t>(t)];
      } else {
        const int ol = maps.old_vertex_level[static_cast<std::size_t>(t)];
        tl = ol >= 0 ? maps.old_to_new_level[static_cast<std::size_t>(ol)] : -1;
      }
      const int tv = tl >= 0 ? level_vertex[static_cast<std::size_t>(tl)] : -1;
      if (tv < 0) consistent = false;  // cannot happen when the reach is right; rebuild instead
      g.neighbors[static_cast<std::size_t>(v) * H + d] = tv;
    }
  }
  if (!consistent) return full_ground_graph(new_map, robot, config, level_vertex, stats, cancel);
  for (int v = 0; v < V; ++v) stats.num_vertices_recomputed += from_region[static_cast<std::size_t>(v)];
  build_cell_index(g);
  stats.seconds_splice = lap_seconds(t0);

  // 6. Obstacles, footprint checker, derived arrays.
  g.obstacles = ground_obstacles(new_map, robot);
  g.footprint = std::make_shared<const FootprintChecker>(g.obstacles, robot.length, robot.width,
                                                         config.obstacle_margin, n.resolution > 0 ? n.resolution : 0.1);
  cancel.throw_if_cancelled();
  g.finalize(/*rebuild_footprint=*/false);
  stats.seconds_finish = lap_seconds(t0);
  return g;
}

}  // namespace mmnav::detail

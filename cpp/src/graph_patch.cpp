// Incremental ground graph: the graph of a new map from the graph of an old
// one, recomputing only the vertices a change can reach (docs/online.md,
// "Graph patch").
//
// Stages: (1) align the two grids in one frame; (2) mark the cells whose
// obstacle geometry differs and those whose levels differ; (3) dilate them,
// by the graph's reach for obstacles and by the shorter reach of a level
// change, into the cells to recompute ("inner"); (4) obstacles and
// footprint checker of the new map, then clearance and masks of the inner
// levels on the new map itself (ground_levels with a cell mask), so every
// value is what a full build computes; (5) splice: vertices in level order
// as build_graph numbers them, inner ones fresh, the others copied from the
// old graph; edges of the inner vertices computed, the others copied and
// renumbered; (6) finalize_patched (rotation arcs copied for the copied
// vertices).  A grid whose origin moved is rebuilt in full.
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

/// Order-independent 64-bit digest of each U cell's obstacle geometry as
/// ground_obstacles() gives it: the obstacle points that lie in the cell,
/// and its obstacle or too steep levels (their elevation).  U cell of grid
/// cell (ix, iy) is (ix + dx, iy + dy).
std::vector<std::uint64_t> obstacle_digest(const TraversabilityMap& m, const UnionFrame& u, int dx, int dy,
                                           double max_slope) {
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
  const TraversabilityGrid& g = m.grid;
  for (int l = 0; l < g.num_levels(); ++l) {
    if (!std::isfinite(g.elevation[l])) continue;
    if (!(g.label[l] == static_cast<std::uint8_t>(Label::Obstacle) || !(g.slope[l] <= max_slope))) continue;
    std::uint64_t bits;
    const double z = g.elevation[l];
    std::memcpy(&bits, &z, sizeof bits);
    h[u.index(g.cell[l] % g.nx + dx, g.cell[l] / g.nx + dy)] += mix(0x7f4a7c159e3779b9ULL ^ bits) | 1ULL;
  }
  return h;
}

/// Per U cell: bit 0 its levels differ between the maps (in anything the
/// ground graph reads), bit 1 its obstacle geometry differs.
std::vector<std::uint8_t> changed_cells(const TraversabilityMap& om, const TraversabilityMap& nm, const UnionFrame& u,
                                        double max_slope, CancelToken& cancel) {
  const auto ho = obstacle_digest(om, u, u.px - u.ox, u.py - u.oy, max_slope);
  const auto hn = obstacle_digest(nm, u, u.px, u.py, max_slope);
  std::vector<std::uint8_t> changed(ho.size(), 0);
  for (int j = 0; j < u.nv; ++j) {
    cancel.throw_if_cancelled();
    for (int i = 0; i < u.nu; ++i) {
      const std::size_t k = u.index(i, j);
      const bool levels = !same_cell_levels(om.grid, u.old_cell(i, j, om.grid), nm.grid, u.new_cell(i, j, nm.grid));
      changed[k] = static_cast<std::uint8_t>((levels ? 1 : 0) | (ho[k] != hn[k] ? 2 : 0));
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
  // A point anywhere in a cell k cells away (Chebyshev) is at least k - 1/2
  // cells from the vertex: the clearance search radius (>= r_out, which
  // bounds the slot boxes and the rotation sweeps) plus the margin, and one.
  const int obstacle = static_cast<int>(std::ceil((std::max(config.clearance_search_radius, r_out) +
                                                   config.obstacle_margin) / res)) + 1;
  // An edge reads its target's mask (one move away), and its swept box
  // reaches run + r_out + margin with run <= sqrt(2) * move cells: one more.
  const int move = headings >= 32 ? 3 : headings >= 16 ? 2 : 1;  // longest lattice move, cells per axis
  return obstacle + move + 1;
}

int ground_graph_level_reach(const RobotProfile& robot, double resolution, int headings) {
  const double res = std::max(resolution, 1e-9);
  const int support = static_cast<int>(std::ceil(robot.circumscribed_radius() / res));  // the support window (Wc)
  const int move = headings >= 32 ? 3 : headings >= 16 ? 2 : 1;  // an edge reads its target's mask and crossed cells
  return support + move + 1;
}

namespace {

/// The new-grid cells to recompute: the cells within the obstacle reach of
/// an obstacle change, or within the level reach of a level change.
std::vector<std::uint8_t> inner_cells(const std::vector<std::uint8_t>& changed, const UnionFrame& u,
                                      const TraversabilityGrid& n, int reach_obstacle, int reach_level) {
  std::vector<std::uint8_t> obs(changed.size()), lev(changed.size());
  for (std::size_t k = 0; k < changed.size(); ++k) {
    obs[k] = (changed[k] & 2) != 0;
    lev[k] = changed[k] != 0;
  }
  const std::vector<std::uint8_t> a = dilate(obs, u.nu, u.nv, reach_obstacle);
  const std::vector<std::uint8_t> b = dilate(lev, u.nu, u.nv, reach_level);
  std::vector<std::uint8_t> inner(static_cast<std::size_t>(n.nx) * n.ny);
  for (int iy = 0; iy < n.ny; ++iy)
    for (int ix = 0; ix < n.nx; ++ix) {
      const std::size_t k = u.index(ix + u.px, iy + u.py);
      inner[static_cast<std::size_t>(iy) * n.nx + ix] = a[k] | b[k];
    }
  return inner;
}

/// Counts the changed cells and their world xy box into `stats`.
void changed_cell_stats(const std::vector<std::uint8_t>& changed, const UnionFrame& u, GraphPatchStats& stats) {
  for (int j = 0; j < u.nv; ++j)
    for (int i = 0; i < u.nu; ++i) {
      const std::uint8_t c = changed[u.index(i, j)];
      if (!c) continue;
      ++stats.num_cells_changed;
      stats.num_cells_obstacles_changed += (c & 2) != 0;
      stats.changed_box = {std::min(stats.changed_box[0], u.ux0 + i * u.res),
                           std::min(stats.changed_box[1], u.uy0 + j * u.res),
                           std::max(stats.changed_box[2], u.ux0 + (i + 1) * u.res),
                           std::max(stats.changed_box[3], u.uy0 + (j + 1) * u.res)};
    }
}

/// Copies old vertex s's row into vertex v of g, positions from the new
/// grid's level l (the cell centre and elevation, as a full build).
void copy_ground_vertex(TraversabilityGraph& g, int v, const TraversabilityGraph& old, int s,
                        const TraversabilityGrid& n, int l) {
  const int c = n.cell[l];
  g.positions.row(v) << n.x0 + (c % n.nx + 0.5) * n.resolution, n.y0 + (c / n.nx + 0.5) * n.resolution,
      n.elevation[l];
  g.cost[v] = old.cost[s];
  g.slope[v] = old.slope[s];
  g.normals.row(v) = old.normals.row(s);
  g.clearance[v] = old.clearance[s];
  g.vertex_cell[v] = c;
  g.heading_mask[static_cast<std::size_t>(v)] = old.heading_mask[static_cast<std::size_t>(s)];
}

}  // namespace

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

  // 2-3. Changed cells and the cells to recompute.
  const std::vector<std::uint8_t> changed = changed_cells(old_map, new_map, u, robot.max_slope, cancel);
  changed_cell_stats(changed, u, stats);
  const std::vector<std::uint8_t> inner =
      inner_cells(changed, u, n, ground_graph_reach(robot, config, n.resolution, config.headings),
                  ground_graph_level_reach(robot, n.resolution, config.headings));
  for (int l = 0; l < n.num_levels(); ++l) stats.num_levels_recomputed += inner[static_cast<std::size_t>(n.cell[l])];
  // Most of the map recomputed anyway: the plain build is faster.
  if (stats.num_levels_recomputed > 0.6 * n.num_levels()) {
    const GraphPatchStats keep_stats = stats;
    TraversabilityGraph g = full_ground_graph(new_map, robot, config, level_vertex, stats, cancel);
    stats.num_cells_changed = keep_stats.num_cells_changed;
    stats.num_cells_obstacles_changed = keep_stats.num_cells_obstacles_changed;
    stats.changed_box = keep_stats.changed_box;
    return g;
  }
  stats.seconds_diff = lap_seconds(t0);

  // 4. Obstacles and checker of the new map; the inner levels on it.
  TraversabilityGraph g = empty_ground_graph(n, robot, config, old_graph.num_dirs);
  g.obstacles = ground_obstacles(new_map, robot);
  g.footprint = std::make_shared<const FootprintChecker>(g.obstacles, robot.length, robot.width,
                                                         config.obstacle_margin, n.resolution > 0 ? n.resolution : 0.1);
  cancel.throw_if_cancelled();
  stats.seconds_obstacles = lap_seconds(t0);
  const GroundLevels fresh = ground_levels(new_map, robot, config, g.obstacles, *g.footprint, &inner, cancel);
  stats.seconds_region = lap_seconds(t0);

  // 5. Splice, in new level order: inner vertices fresh, the others copied.
  const LevelMaps maps = level_maps(old_graph, old_level_vertex, o, n, u);
  std::vector<int> new_to_old_level(static_cast<std::size_t>(n.num_levels()), -1);
  for (std::size_t l = 0; l < maps.old_to_new_level.size(); ++l)
    if (maps.old_to_new_level[l] >= 0) new_to_old_level[static_cast<std::size_t>(maps.old_to_new_level[l])] = static_cast<int>(l);
  level_vertex.assign(static_cast<std::size_t>(n.num_levels()), -1);
  std::vector<int> old_of;        // per new vertex: the old vertex it copies, or -1 (inner)
  std::vector<int> vertex_level;  // per new vertex: its new level
  std::vector<int> inner_vertices;
  for (int l = 0; l < n.num_levels(); ++l) {
    int s = -1;
    const bool in = inner[static_cast<std::size_t>(n.cell[l])];
    if (in) {
      if (!(fresh.cand[static_cast<std::size_t>(l)] && fresh.mask[static_cast<std::size_t>(l)] != 0)) continue;
    } else {
      const int lo = new_to_old_level[static_cast<std::size_t>(l)];
      s = lo >= 0 ? old_level_vertex[static_cast<std::size_t>(lo)] : -1;
      if (s < 0) continue;
    }
    level_vertex[static_cast<std::size_t>(l)] = static_cast<int>(old_of.size());
    if (in) inner_vertices.push_back(static_cast<int>(old_of.size()));
    old_of.push_back(s);
    vertex_level.push_back(l);
  }
  const int V = static_cast<int>(old_of.size()), H = old_graph.num_dirs;
  g.positions.resize(V, 3);
  g.cost.resize(V);
  g.slope.resize(V);
  g.normals.resize(V, 3);
  g.clearance.resize(V);
  g.vertex_cell.resize(V);
  g.heading_mask.assign(static_cast<std::size_t>(V), 0);
  g.neighbors.assign(static_cast<std::size_t>(V) * H, -1);
  bool consistent = true;
  for (int v = 0; v < V; ++v) {
    const int l = vertex_level[static_cast<std::size_t>(v)], s = old_of[static_cast<std::size_t>(v)];
    if (s < 0) {
      set_ground_vertex(g, v, n, l, fresh.clearance[static_cast<std::size_t>(l)], fresh.mask[static_cast<std::size_t>(l)]);
      continue;
    }
    copy_ground_vertex(g, v, old_graph, s, n, l);
    for (int d = 0; d < H; ++d) {
      const int t = old_graph.neighbors[static_cast<std::size_t>(s) * H + d];
      if (t < 0) continue;
      const int ol = maps.old_vertex_level[static_cast<std::size_t>(t)];
      const int tl = ol >= 0 ? maps.old_to_new_level[static_cast<std::size_t>(ol)] : -1;
      const int tv = tl >= 0 ? level_vertex[static_cast<std::size_t>(tl)] : -1;
      if (tv < 0) consistent = false;  // cannot happen when the reach is right; rebuild instead
      g.neighbors[static_cast<std::size_t>(v) * H + d] = tv;
    }
  }
  if (!consistent) return full_ground_graph(new_map, robot, config, level_vertex, stats, cancel);
  build_cell_index(g);
  ground_edges(g, n, level_vertex, vertex_level, fresh.lower_bound, &inner_vertices, cancel);
  stats.num_vertices_recomputed = static_cast<int>(inner_vertices.size());
  stats.seconds_splice = lap_seconds(t0);

  // 6. Derived arrays.
  finalize_patched(g, old_graph, old_of);
  stats.seconds_finish = lap_seconds(t0);
  return g;
}

}  // namespace mmnav::detail

// Ground graph: one vertex per free level of the multi-level 2.5D map,
// connected by the H lattice moves of GraphConfig::headings (8, 16, 32),
// with heading-dependent oriented-footprint masks and swept-edge checks.
//
// Collision classification of a vertex with clearance c (xy distance to the
// nearest obstacle point in the body's vertical band, minus the margin):
//   c <  inscribed radius   -> blocked for every heading (vertex dropped)
//   c >  circumscribed r    -> free for every heading (all H mask bits)
//   otherwise               -> oriented box checked at the H edge headings
// A coarse Euclidean distance transform of all obstacle points (any z) skips
// the exact search for vertices that are certainly far from every obstacle.
//
// Support (drop-offs): the oriented box at a slot heading must also not
// overhang a drop, a cell under the box whose ground falls away from the
// vertex's surface z by more than the robot can step or climb over that
// distance: the cell has a level below z - a(d) and none in
// [z - a(d), z + a(d)], with a(d) = max_step + tan(max_slope) * d and d the
// cell centre's xy distance [m] from the vertex.  So the body stays on a
// deck, a platform or a ramp instead of hanging over its edge, while stairs
// and inclines within the limits still carry it.  Cells without any level
// (no data) count as unknown, not as drops.  A window minimum of every
// cell's lowest level skips the test where no drop is possible.
#include "graph_detail.hpp"
#include "mmnav/footprint.hpp"
#include "mmnav/validation.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace mmnav::detail {

Points3 ground_obstacles(const TraversabilityMap& map, const RobotProfile& robot) {
  const TraversabilityGrid& gr = map.grid;
  std::vector<Eigen::Vector3d> obs;
  obs.reserve(static_cast<std::size_t>(map.points.rows()));
  for (Eigen::Index i = 0; i < map.points.rows(); ++i)
    if (map.labels[i] == static_cast<std::uint8_t>(Label::Obstacle) && map.points.row(i).allFinite())
      obs.emplace_back(map.points.row(i).transpose());
  for (int l = 0; l < gr.num_levels(); ++l) {
    if (!std::isfinite(gr.elevation[l])) continue;
    if (!(gr.label[l] == static_cast<std::uint8_t>(Label::Obstacle) || !(gr.slope[l] <= robot.max_slope))) continue;
    obs.emplace_back(gr.x0 + (gr.cell[l] % gr.nx + 0.5) * gr.resolution,
                     gr.y0 + (gr.cell[l] / gr.nx + 0.5) * gr.resolution, gr.elevation[l]);
  }
  Points3 out(static_cast<Eigen::Index>(obs.size()), 3);
  for (std::size_t i = 0; i < obs.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = obs[i].transpose();
  return out;
}

TraversabilityGraph empty_ground_graph(const TraversabilityGrid& grid, const RobotProfile& robot,
                                       const GraphConfig& config, int num_dirs) {
  TraversabilityGraph g;
  g.kind = GraphKind::Ground;
  g.robot = robot;
  g.config = config;
  g.num_dirs = num_dirs;
  g.resolution = grid.resolution;
  g.x0 = grid.x0;
  g.y0 = grid.y0;
  g.z0 = 0.0;
  g.nx = grid.nx;
  g.ny = grid.ny;
  g.nz = 1;
  return g;
}

namespace {

/// Smallest rectangle [x0, x1] x [y0, y1] of cells holding every flagged
/// cell (the whole grid without flags); empty (x1 < x0) when none is flagged.
struct CellRect {
  int x0 = 0, y0 = 0, x1 = -1, y1 = -1;
};

CellRect flagged_rect(const std::vector<std::uint8_t>* cells, int nx, int ny) {
  CellRect r;
  if (!cells) return {0, 0, nx - 1, ny - 1};
  r.x0 = nx;
  r.y0 = ny;
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix)
      if ((*cells)[static_cast<std::size_t>(iy) * nx + ix]) {
        r.x0 = std::min(r.x0, ix);
        r.x1 = std::max(r.x1, ix);
        r.y0 = std::min(r.y0, iy);
        r.y1 = std::max(r.y1, iy);
      }
  if (r.x1 < r.x0) return CellRect{};
  return r;
}

/// Squared distance [cells^2] from each cell of `rect` to the nearest
/// obstacle point (any z) among those within `pad` cells of it: an exact
/// EDT on the raster of rect padded by `pad`, row-major with row length
/// rect width + 2 pad.  Obstacles farther than pad cells are left out.
std::vector<float> obstacle_raster(const Points3& obstacles, const TraversabilityGrid& gr, const CellRect& rect, int pad,
                                   CancelToken& cancel) {
  const long long rx = static_cast<long long>(rect.x1 - rect.x0 + 1) + 2 * pad;
  const long long ry = static_cast<long long>(rect.y1 - rect.y0 + 1) + 2 * pad;
  std::vector<float> raster(static_cast<std::size_t>(rx * ry), std::numeric_limits<float>::infinity());
  for (Eigen::Index i = 0; i < obstacles.rows(); ++i) {
    const double fx = std::floor((obstacles(i, 0) - gr.x0) / gr.resolution) - rect.x0 + pad;
    const double fy = std::floor((obstacles(i, 1) - gr.y0) / gr.resolution) - rect.y0 + pad;
    if (fx < 0 || fy < 0 || fx >= rx || fy >= ry) continue;
    raster[static_cast<std::size_t>(static_cast<long long>(fy) * rx + static_cast<long long>(fx))] = 0.0f;
  }
  squared_edt(raster, {static_cast<int>(ry), static_cast<int>(rx)}, &cancel);
  return raster;
}

/// (nx*ny,) per cell the minimum, over the square window of half-width wc
/// cells, of the cell's lowest level [m] as float rounded down (+inf without
/// data): a lower bound, so the support filter never skips a vertex that
/// needs the test.  Exact on the cells of `rect`; +inf elsewhere.
std::vector<float> lowest_level_window(const TraversabilityGrid& gr, const CellRect& rect, int wc,
                                       CancelToken& cancel) {
  const int nx = gr.nx, ny = gr.ny;
  const std::size_t cells = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  constexpr float kInfF = std::numeric_limits<float>::infinity();
  std::vector<float> low(cells, kInfF), row_min(cells, kInfF), win(cells, kInfF);
  for (int l = 0; l < gr.num_levels(); ++l) {
    const double e = gr.elevation[l];
    if (!std::isfinite(e)) continue;
    float f = static_cast<float>(e);
    if (static_cast<double>(f) > e) f = std::nextafter(f, -kInfF);
    float& lo_c = low[static_cast<std::size_t>(gr.cell[l])];
    lo_c = std::min(lo_c, f);
  }
  // Separable min filter: along x on the rows the y pass reads, then along y.
  for (int iy = std::max(0, rect.y0 - wc); iy <= std::min(ny - 1, rect.y1 + wc); ++iy) {
    cancel.throw_if_cancelled();
    for (int ix = rect.x0; ix <= rect.x1; ++ix) {
      float m = kInfF;
      for (int j = std::max(0, ix - wc); j <= std::min(nx - 1, ix + wc); ++j)
        m = std::min(m, low[static_cast<std::size_t>(iy) * nx + j]);
      row_min[static_cast<std::size_t>(iy) * nx + ix] = m;
    }
  }
  for (int iy = rect.y0; iy <= rect.y1; ++iy) {
    cancel.throw_if_cancelled();
    for (int ix = rect.x0; ix <= rect.x1; ++ix) {
      float m = kInfF;
      for (int j = std::max(0, iy - wc); j <= std::min(ny - 1, iy + wc); ++j)
        m = std::min(m, row_min[static_cast<std::size_t>(j) * nx + ix]);
      win[static_cast<std::size_t>(iy) * nx + ix] = m;
    }
  }
  return win;
}

int thread_count(const GraphConfig& config) { return config.num_threads > 0 ? config.num_threads : omp_get_max_threads(); }

}  // namespace

GroundLevels ground_levels(const TraversabilityMap& map, const RobotProfile& robot, const GraphConfig& config,
                           const Points3& obstacles, const FootprintChecker& checker,
                           const std::vector<std::uint8_t>* cells, CancelToken& cancel) {
  const TraversabilityGrid& gr = map.grid;
  const detail::GroundLattice& lat = ground_lattice(config.headings);
  const int H = lat.H, H2 = H / 2;
  const std::uint32_t all_bits = H >= 32 ? ~0u : (1u << H) - 1u;
  const int L = gr.num_levels();
  const double res = gr.resolution;
  const int nx = gr.nx, ny = gr.ny;
  const double lo = config.obstacle_min_height < 0 ? robot.max_step : config.obstacle_min_height, hi = robot.height;
  const int nthreads = thread_count(config);
  constexpr float kInfF = std::numeric_limits<float>::infinity();
  GroundLevels out;
  out.cand.assign(static_cast<std::size_t>(L), 0);
  out.clearance.assign(static_cast<std::size_t>(L), kInf);
  out.mask.assign(static_cast<std::size_t>(L), 0);
  out.lower_bound.assign(static_cast<std::size_t>(L), kInfF);
  const CellRect rect = flagged_rect(cells, nx, ny);
  if (L == 0 || rect.x1 < rect.x0) return out;
  auto flagged = [&](int l) { return !cells || (*cells)[static_cast<std::size_t>(gr.cell[l])]; };
  auto cell_centre = [&](int c, double& x, double& y) {
    x = gr.x0 + (c % nx + 0.5) * res;
    y = gr.y0 + (c / nx + 0.5) * res;
  };

  // 2. Candidate levels.
  for (int l = 0; l < L; ++l) {
    if (!flagged(l)) continue;
    const bool overhead_ok = gr.clearance.size() == 0 || !(gr.clearance[l] < robot.height);
    out.cand[l] = gr.label[l] == static_cast<std::uint8_t>(Label::Free) && std::isfinite(gr.elevation[l]) &&
                  gr.slope[l] <= robot.max_slope && overhead_ok;
  }

  // 3. Coarse distance transform of all obstacle points around the cells.
  //    A restricted raster is padded further, by the longest lattice move
  //    (the edges' threshold below), so it misses no obstacle either test
  //    could meet.
  const double margin = config.obstacle_margin;
  const double r_in = robot.inscribed_radius(), r_out = robot.circumscribed_radius();
  const double R = std::max(config.clearance_search_radius, r_out);  // [m] exact search radius
  const int P = static_cast<int>(std::ceil((R + margin) / std::max(res, 1e-9))) + 2 + (cells ? 4 : 0);
  const long long rx = static_cast<long long>(rect.x1 - rect.x0 + 1) + 2 * P;
  const std::vector<float> raster = obstacle_raster(obstacles, gr, rect, P, cancel);

  // 3b. Support: the window minimum of every cell's lowest level.
  const int Wc = static_cast<int>(std::ceil(r_out / std::max(res, 1e-9)));
  const double tan_slope = std::tan(robot.max_slope);
  const std::vector<float> low_win = lowest_level_window(gr, rect, Wc, cancel);
  const double half_l = 0.5 * robot.length, half_w = 0.5 * robot.width;
  double axis_c[16], axis_s[16];
  for (int k = 0; k < H2; ++k) {
    axis_c[k] = std::cos(lat.heading[k]);
    axis_s[k] = std::sin(lat.heading[k]);
  }
  // Heading bits (k and k + H/2: the box is symmetric) whose box at (x, y)
  // overhangs no drop for a surface at z [m].
  auto support_mask = [&](int ix, int iy, double x, double y, double z) {
    std::uint32_t m = all_bits;
    for (int jy = std::max(0, iy - Wc); jy <= std::min(ny - 1, iy + Wc) && m; ++jy)
      for (int jx = std::max(0, ix - Wc); jx <= std::min(nx - 1, ix + Wc) && m; ++jx) {
        const int c = jy * nx + jx;
        double lowest = kInf;  // the cell's lowest level [m]
        for (int u = gr.cell_start[c]; u < gr.cell_start[c + 1]; ++u)
          if (std::isfinite(gr.elevation[u])) lowest = std::min(lowest, gr.elevation[u]);
        if (!(lowest < z - robot.max_step)) continue;  // nothing below: no drop
        double cx, cy;
        cell_centre(c, cx, cy);
        const double dx = cx - x, dy = cy - y, d = std::hypot(dx, dy);
        if (d > r_out) continue;
        const double a = robot.max_step + tan_slope * d;
        if (!(lowest < z - a)) continue;
        bool supported = false;
        for (int u = gr.cell_start[c]; u < gr.cell_start[c + 1] && !supported; ++u)
          supported = std::abs(gr.elevation[u] - z) <= a;
        if (supported) continue;
        for (int k = 0; k < H2; ++k)
          if (std::abs(dx * axis_c[k] + dy * axis_s[k]) <= half_l && std::abs(-dx * axis_s[k] + dy * axis_c[k]) <= half_w)
            m &= ~((1u << k) | (1u << (k + H2)));
      }
    return m;
  };

  // 4. Clearance and heading masks per candidate level.
  const double half_diag = res * std::sqrt(0.5);
  const double* slot_headings = lat.heading.data();  // the first H/2 are tested
#pragma omp parallel for schedule(dynamic, 256) num_threads(nthreads)
  for (int l = 0; l < L; ++l) {
    if (cancel.cancelled_at(l) || !out.cand[l]) continue;
    const int c = gr.cell[l];
    const int ix = c % nx, iy = c / nx;
    double x, y;
    cell_centre(c, x, y);
    const double z = gr.elevation[l];
    const float d2 = raster[static_cast<std::size_t>((iy - rect.y0 + P) * rx + ix - rect.x0 + P)];
    const double lower = std::isfinite(d2) ? std::sqrt(static_cast<double>(d2)) * res - half_diag : kInf;
    out.lower_bound[l] = static_cast<float>(lower);
    double cl = kInf;
    if (lower <= R + margin) {
      const double d = checker.nearest_xy(x, y, z + lo, z + hi, R + margin);
      cl = std::isfinite(d) ? std::max(d - margin, 0.0) : kInf;
      if (std::isfinite(d) && d - margin < 0) cl = 0.0;
    }
    out.clearance[l] = cl;
    std::uint32_t m = 0;
    if (cl < r_in) {
      m = 0;
    } else if (cl > r_out) {
      m = all_bits;
    } else {
      const std::uint32_t hit = checker.colliding_headings(x, y, z + lo, z + hi, slot_headings, H2);
      for (int k = 0; k < H2; ++k)
        if (!((hit >> k) & 1u)) m |= (1u << k) | (1u << (k + H2));
    }
    if (m != 0 && z - static_cast<double>(low_win[static_cast<std::size_t>(c)]) > robot.max_step)
      m &= support_mask(ix, iy, x, y, z);
    out.mask[l] = m;
  }
  cancel.throw_if_cancelled();
  return out;
}

void set_ground_vertex(TraversabilityGraph& g, int v, const TraversabilityGrid& gr, int l, double clearance,
                       std::uint32_t mask) {
  const int c = gr.cell[l];
  g.positions.row(v) << gr.x0 + (c % gr.nx + 0.5) * gr.resolution, gr.y0 + (c / gr.nx + 0.5) * gr.resolution,
      gr.elevation[l];
  Eigen::Vector3d n = gr.normal.row(l).transpose();
  if (!n.allFinite() || n.norm() < 1e-12) n = Eigen::Vector3d::UnitZ();
  n.normalize();
  if (n.z() < 0) n = -n;
  g.normals.row(v) = n.transpose();
  g.slope[v] = gr.slope[l];
  g.clearance[v] = clearance;
  g.vertex_cell[v] = c;
  g.heading_mask[static_cast<std::size_t>(v)] = mask;
  g.cost[v] = g.config.collision_weight * soft_penalty(g.config, clearance) +
              g.config.slope_weight * gr.slope[l] / g.robot.max_slope;
}

void ground_edges(TraversabilityGraph& g, const TraversabilityGrid& gr, const std::vector<int>& vertex_of,
                  const std::vector<int>& level_of, const std::vector<float>& lower_bound,
                  const std::vector<int>* vertices, CancelToken& cancel) {
  const detail::GroundLattice& lat = ground_lattice(g.config.headings);
  const int H = lat.H, nx = gr.nx, ny = gr.ny;
  const double res = gr.resolution;
  const RobotProfile& robot = g.robot;
  const double lo = band_lo(g), hi = band_hi(g);
  const double r_out = robot.circumscribed_radius(), margin = g.config.obstacle_margin;
  const FootprintChecker& checker = *g.footprint;
  const double tan_max = std::tan(robot.max_slope);
  // Does cell (jx, jy) carry a vertex within max_step of [z_a, z_b]?  (A
  // longer move's centre crosses it: the centre stays on the graph's surface.)
  auto crossed_cell_ok = [&](int jx, int jy, double z_a, double z_b) {
    if (jx < 0 || jy < 0 || jx >= nx || jy >= ny) return false;
    const int c = jy * nx + jx;
    for (int u = gr.cell_start[c]; u < gr.cell_start[c + 1]; ++u)
      if (vertex_of[static_cast<std::size_t>(u)] >= 0 && gr.elevation[u] >= std::min(z_a, z_b) - robot.max_step &&
          gr.elevation[u] <= std::max(z_a, z_b) + robot.max_step)
        return true;
    return false;
  };
  const int n = vertices ? static_cast<int>(vertices->size()) : g.num_vertices();
#pragma omp parallel for schedule(dynamic, 256) num_threads(thread_count(g.config))
  for (int i = 0; i < n; ++i) {
    if (cancel.cancelled_at(i)) continue;
    const int v = vertices ? (*vertices)[static_cast<std::size_t>(i)] : i;
    const int c = g.vertex_cell[v];
    const int ix = c % nx, iy = c / nx;
    const double x = g.positions(v, 0), y = g.positions(v, 1), z = g.positions(v, 2);
    int target[32];
    // Moves whose ends are valid but whose height changes: the band moves,
    // so the intermediate poses are tested (see below).
    int sloped[32], ns = 0;
    double sh[32], sl[32], sr[32];
    for (int k = 0; k < H; ++k) {
      target[k] = -1;
      const int jx = ix + lat.dx[k], jy = iy + lat.dy[k];
      if (jx < 0 || jy < 0 || jx >= nx || jy >= ny) continue;
      const int cn = jy * nx + jx;
      const double run = res * lat.length[k];
      int best = -1;
      double best_dz = kInf;
      for (int u = g.cell_start[cn]; u < g.cell_start[cn + 1]; ++u) {
        const double dz = std::abs(g.positions(u, 2) - z);
        // A climbable step, or an incline no steeper than max_slope.
        const bool ok = dz <= robot.max_step || dz <= tan_max * run;
        if (ok && dz < best_dz) {
          best_dz = dz;
          best = u;
        }
      }
      if (best < 0) continue;
      const unsigned bit = 1u << k;
      if (!((g.heading_mask[v] & bit) && (g.heading_mask[best] & bit))) continue;
      const double zb = g.positions(best, 2);
      bool crossed_ok = true;
      for (const auto& [ox, oy] : lat.crossed[k]) crossed_ok = crossed_ok && crossed_cell_ok(ix + ox, iy + oy, z, zb);
      if (!crossed_ok) continue;
      target[k] = best;
      // Flat moves along the heading sweep exactly the union of the two end
      // boxes (shorter than L), which the masks tested.  With a height change
      // the band of an intermediate pose lies between the ends' bands, so a
      // point can meet it while missing both ends; those moves get the exact
      // translation test, unless no obstacle at any height is within reach.
      if (zb != z && lower_bound[static_cast<std::size_t>(level_of[static_cast<std::size_t>(v)])] <= run + r_out + margin) {
        sloped[ns] = k;
        sh[ns] = lat.heading[k];
        sl[ns] = run;
        sr[ns++] = zb - z;
      }
    }
    const std::uint32_t hit = ns ? checker.colliding_translations(x, y, z + lo, z + hi, sh, sl, sr, ns) : 0;
    for (int j = 0; j < ns; ++j)
      if ((hit >> j) & 1u) target[sloped[j]] = -1;
    for (int k = 0; k < H; ++k) g.neighbors[static_cast<std::size_t>(v) * H + k] = target[k];
  }
  cancel.throw_if_cancelled();
}

TraversabilityGraph build_ground_graph(const TraversabilityMap& map, const RobotProfile& robot,
                                       const GraphConfig& config, CancelToken& cancel) {
  const TraversabilityGrid& gr = map.grid;
  const int H = ground_lattice(config.headings).H;
  TraversabilityGraph g = empty_ground_graph(gr, robot, config, H);
  const int L = gr.num_levels();
  const double lo = band_lo(g), hi = band_hi(g);
  if (!(hi > lo))
    validation::fail("graph.obstacle_min_height (" + std::to_string(lo) + " m) must be below robot.height (" +
                     std::to_string(hi) + " m)");

  // 1. Obstacle geometry and its checker.
  g.obstacles = ground_obstacles(map, robot);
  cancel.throw_if_cancelled();
  g.footprint = std::make_shared<const FootprintChecker>(g.obstacles, robot.length, robot.width,
                                                         config.obstacle_margin,
                                                         gr.resolution > 0 ? gr.resolution : 0.1);
  // 2-4. Candidates, clearance, heading masks.
  const GroundLevels lv = ground_levels(map, robot, config, g.obstacles, *g.footprint, nullptr, cancel);

  // 5. Vertices, in level order (levels are grouped by cell, so vertex_cell
  //    is sorted).
  std::vector<int> vertex_of(static_cast<std::size_t>(L), -1);
  int V = 0;
  for (int l = 0; l < L; ++l)
    if (lv.cand[l] && lv.mask[l] != 0) vertex_of[l] = V++;
  g.positions.resize(V, 3);
  g.cost.resize(V);
  g.slope.resize(V);
  g.normals.resize(V, 3);
  g.clearance.resize(V);
  g.vertex_cell.resize(V);
  g.heading_mask.assign(static_cast<std::size_t>(V), 0);
  std::vector<int> level_of(static_cast<std::size_t>(V));
#pragma omp parallel for schedule(static) num_threads(thread_count(config))
  for (int l = 0; l < L; ++l) {
    const int v = vertex_of[l];
    if (v < 0) continue;
    level_of[static_cast<std::size_t>(v)] = l;
    set_ground_vertex(g, v, gr, l, lv.clearance[l], lv.mask[l]);
  }
  build_cell_index(g);

  // 6. Edges: the H lattice moves, matched to the target cell's level with
  //    the smallest height difference among the feasible ones; then the
  //    swept footprint (edge_sweep_free).
  g.neighbors.assign(static_cast<std::size_t>(V) * H, -1);
  ground_edges(g, gr, vertex_of, level_of, lv.lower_bound, nullptr, cancel);
  return g;
}

}  // namespace mmnav::detail

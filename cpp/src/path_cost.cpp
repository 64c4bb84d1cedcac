// evaluate_path(): the A* step cost (Eq. 6) and a dense footprint check for
// any path on a traversability graph.  See path_cost.hpp.
#include "mmnav/path_cost.hpp"

#include "graph_detail.hpp"
#include "mmnav/footprint.hpp"
#include "mmnav/validation.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

namespace mmnav {

using detail::kInf;

double surface_z_tolerance(const TraversabilityGraph& G) {
  return G.robot.max_step + G.resolution * std::tan(G.robot.max_slope);
}

double surface_band(const TraversabilityGraph& G) { return 0.1 * G.resolution; }

int surface_vertex(const TraversabilityGraph& G, double x, double y, std::optional<double> z, double z_tol,
                   double band) {
  if (G.num_vertices() == 0 || !(G.resolution > 0) || !std::isfinite(x) || !std::isfinite(y)) return -1;
  if (z && !std::isfinite(*z)) return -1;
  const bool aerial = G.kind == GraphKind::Aerial;
  if (aerial && !z) return -1;
  const double r = G.resolution, b = std::max(0.0, band) / r;
  const double fx = (x - G.x0) / r, fy = (y - G.y0) / r, fz = aerial ? (*z - G.z0) / r : 0.0;
  const double lim = 1e9;
  if (!(std::abs(fx) < lim && std::abs(fy) < lim && std::abs(fz) < lim)) return -1;
  const long cx = static_cast<long>(std::floor(fx)), cy = static_cast<long>(std::floor(fy)),
             cz = static_cast<long>(std::floor(fz));
  const long x_lo = static_cast<long>(std::floor(fx - b)), x_hi = static_cast<long>(std::floor(fx + b));
  const long y_lo = static_cast<long>(std::floor(fy - b)), y_hi = static_cast<long>(std::floor(fy + b));
  const long z_lo = aerial ? static_cast<long>(std::floor(fz - b)) : 0, z_hi = aerial ? static_cast<long>(std::floor(fz + b)) : 0;
  int best = -1, best_rank = 2;
  double best_dz = kInf;
  for (long iz = z_lo; iz <= z_hi; ++iz)
    for (long iy = y_lo; iy <= y_hi; ++iy)
      for (long ix = x_lo; ix <= x_hi; ++ix) {
        if (ix < 0 || iy < 0 || iz < 0 || ix >= G.nx || iy >= G.ny || iz >= std::max(1, G.nz)) continue;
        const long c = (iz * G.ny + iy) * G.nx + ix;
        const int rank = (ix == cx && iy == cy && iz == cz) ? 0 : 1;  // the containing cell first
        for (int v = G.cell_start[c]; v < G.cell_start[c + 1]; ++v) {
          const double dz = (!aerial && z) ? std::abs(G.positions(v, 2) - *z) : 0.0;
          if (!aerial && z && dz > z_tol) continue;
          if (rank < best_rank || (rank == best_rank && dz < best_dz)) {
            best = v;
            best_rank = rank;
            best_dz = dz;
          }
        }
      }
  return best;
}

bool footprint_free_at(const TraversabilityGraph& G, int v, double x, double y, double heading) {
  if (v < 0 || v >= G.num_vertices())
    validation::fail("vertex index must be in [0, " + std::to_string(G.num_vertices()) + "), got " +
                     std::to_string(v));
  if (G.kind == GraphKind::Aerial) return true;
  // The clearance is measured at the vertex (cell centre); at an offset d it
  // is at least clearance - d and at most clearance + d.
  const double d = std::hypot(x - G.positions(v, 0), y - G.positions(v, 1));
  const double c = G.clearance[v];
  if (c - d > G.robot.circumscribed_radius()) return true;
  if (c + d < G.robot.inscribed_radius()) return false;
  const double z = G.positions(v, 2);
  const double lo = z + detail::band_lo(G), hi = z + detail::band_hi(G);
  if (G.footprint) return !G.footprint->collides(x, y, lo, hi, heading);
  const FootprintChecker tmp(G.obstacles, G.robot.length, G.robot.width, G.config.obstacle_margin, G.resolution);
  return !tmp.collides(x, y, lo, hi, heading);
}

/// Can the robot rotate in place at (x, y) (on vertex v's surface) from
/// `from` through the signed angle `delta` [rad] with its footprint clear at
/// every heading of the arc?
bool rotation_free_at(const TraversabilityGraph& G, int v, double x, double y, double from, double delta) {
  if (G.kind == GraphKind::Aerial) return true;
  const double d = std::hypot(x - G.positions(v, 0), y - G.positions(v, 1));
  if (G.clearance[v] - d > G.robot.circumscribed_radius()) return true;
  const double z = G.positions(v, 2);
  const double lo = z + detail::band_lo(G), hi = z + detail::band_hi(G);
  if (G.footprint) return !G.footprint->sweep_collides(x, y, lo, hi, from, delta);
  const FootprintChecker tmp(G.obstacles, G.robot.length, G.robot.width, G.config.obstacle_margin, G.resolution);
  return !tmp.sweep_collides(x, y, lo, hi, from, delta);
}

namespace {

/// Lattice steps a segment a -> b [m] stands for on a ground graph with more
/// than 8 headings: max(|dx|, |dy|) in cells, at least 1 (a knight move is 2,
/// as the search charges it); 1 on 8-heading and aerial graphs.
double lattice_steps(const TraversabilityGraph& G, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  if (G.kind != GraphKind::Ground || G.num_headings() <= 8 || !(G.resolution > 0.0)) return 1.0;
  const double cells = std::max(std::abs(b.x() - a.x()), std::abs(b.y() - a.y())) / G.resolution;
  return std::max(1.0, std::round(cells));
}

}  // namespace

PathCost evaluate_path(const TraversabilityGraph& G, const Points3& path, const Eigen::VectorXd& headings,
                       const PlannerConfig& cfg, std::optional<double> goal_heading) {
  cfg.validate();
  const Eigen::Index K = path.rows();
  if (K < 1) validation::fail("path must have at least 1 waypoint, got 0");
  if (headings.size() != K)
    validation::fail("headings must have one entry per path waypoint (" + std::to_string(K) + "), got " +
                     std::to_string(headings.size()));
  for (Eigen::Index i = 0; i < K; ++i) {
    if (!path.row(i).allFinite()) validation::fail("path[" + std::to_string(i) + "] must be finite [m]");
    if (!std::isfinite(headings[i])) validation::fail("headings[" + std::to_string(i) + "] must be finite [rad]");
  }
  if (goal_heading && !std::isfinite(*goal_heading))
    validation::fail("goal_heading must be finite [rad], got " + std::to_string(*goal_heading));
  if (G.num_vertices() == 0) validation::fail("graph is empty: a path cannot be evaluated on it");

  PathCost pc;
  pc.min_clearance = kInf;
  pc.vertices.setConstant(K, -1);
  const double ztol = surface_z_tolerance(G);
  const double w_dist = G.config.distance_weight, w_psi = cfg.heading_weight, w_t = cfg.terrain_weight,
               beta = cfg.uphill_bias;
  const bool aerial = G.kind == GraphKind::Aerial;
  auto fail_at = [&](int seg, const std::string& what) {
    if (pc.first_invalid_segment < 0 || seg < pc.first_invalid_segment) {
      pc.first_invalid_segment = seg;
      pc.message = what;
    }
  };
  auto fmt = [](double x, double y, double z) {
    std::ostringstream o;
    o.precision(5);
    o << "(" << x << ", " << y << ", " << z << ")";
    return o.str();
  };

  const double band = surface_band(G);
  for (Eigen::Index i = 0; i < K; ++i)
    pc.vertices[i] = surface_vertex(G, path(i, 0), path(i, 1), path(i, 2), ztol, band);

  // Costs (Eq. 6 per segment).
  for (Eigen::Index i = 1; i < K; ++i) {
    const Eigen::Vector3d a = path.row(i - 1).transpose(), b = path.row(i).transpose();
    const double l = (b - a).norm();
    pc.length += l;
    const double turn = std::abs(wrap_angle(headings[i] - headings[i - 1]));
    pc.total_turning += turn;
    const int vb = pc.vertices[i], va = pc.vertices[i - 1];
    if (vb >= 0) pc.node_cost += lattice_steps(G, a, b) * G.cost[vb];
    if (va >= 0 && w_t != 0.0 && G.slope[va] != 0.0) {
      const double dx = b.x() - a.x(), dy = b.y() - a.y(), n = std::hypot(dx, dy);
      const double nx = G.normals(va, 0), ny = G.normals(va, 1), nxy = std::hypot(nx, ny);
      double cosphi = 0.0;
      if (n > 1e-12 && nxy > 1e-12) cosphi = -(dx * nx + dy * ny) / (n * nxy);
      pc.slope_cost += w_t * std::sin(G.slope[va]) * (1.0 + beta * cosphi);
    }
  }
  pc.distance_cost = w_dist * pc.length;
  pc.heading_cost = w_psi * pc.total_turning;
  if (goal_heading && cfg.goal_heading_mode == "soft")
    pc.heading_cost += cfg.goal_heading_weight * std::abs(wrap_angle(headings[K - 1] - *goal_heading));
  pc.base_cost = pc.node_cost + pc.distance_cost;
  pc.total = pc.base_cost + pc.heading_cost + pc.slope_cost;

  // Dense surface + footprint check.  A segment p_{i-1} -> p_i is feasible
  // when the robot can execute it by one of two motions: (A) rotate
  // uniformly from psi_{i-1} to psi_i while translating (how OMPL's SE2 /
  // Dubins paths are interpolated), or (B) rotate in place at p_{i-1}
  // (the footprint clear at every heading of the shorter arc, the exact
  // sweep the lattice search allows) and then translate at psi_i.
  auto on_surface = [&](int seg, double x, double y, double z) {
    ++pc.samples;
    const int v = surface_vertex(G, x, y, z, ztol, band);
    if (v < 0) {
      pc.on_graph = false;
      pc.collision_free = false;
      fail_at(seg, "sample " + fmt(x, y, z) + (aerial ? " is not in a free voxel" : " is not on the graph's surface") +
                       (seg > 0 ? " (segment " + std::to_string(seg) + ")" : " (waypoint 0)"));
      return -1;
    }
    pc.min_clearance = std::min(pc.min_clearance, G.clearance[v]);
    return v;
  };
  auto collide_msg = [&](int seg, double x, double y, double z, double h) {
    std::ostringstream o;
    o << "footprint at " << fmt(x, y, z) << ", heading " << h << " rad collides (segment " << seg << ")";
    return o.str();
  };
  {
    const int v0 = on_surface(0, path(0, 0), path(0, 1), path(0, 2));
    if (v0 >= 0 && !aerial && !footprint_free_at(G, v0, path(0, 0), path(0, 1), headings[0])) {
      pc.collision_free = false;
      fail_at(0, collide_msg(0, path(0, 0), path(0, 1), path(0, 2), headings[0]));
    }
  }
  const double step = 0.5 * G.resolution;
  struct Sample {
    double x, y, z, t;
    int v;
  };
  std::vector<Sample> samples;
  for (Eigen::Index i = 1; i < K; ++i) {
    const int seg = static_cast<int>(i);
    const Eigen::Vector3d a = path.row(i - 1).transpose(), b = path.row(i).transpose();
    const double dpsi = wrap_angle(headings[i] - headings[i - 1]);
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step - 1e-9)));
    samples.clear();
    bool surface_ok = true;
    for (int j = 1; j <= n; ++j) {
      const double t = static_cast<double>(j) / n;
      const Eigen::Vector3d p = a + t * (b - a);
      const int v = on_surface(seg, p.x(), p.y(), p.z());
      surface_ok &= v >= 0;
      samples.push_back({p.x(), p.y(), p.z(), t, v});
    }
    if (aerial || !surface_ok) continue;
    // (A) rotate while translating.
    std::string fail_a;
    for (const auto& q : samples) {
      const double h = wrap_angle(headings[i - 1] + q.t * dpsi);
      if (!footprint_free_at(G, q.v, q.x, q.y, h)) {
        fail_a = collide_msg(seg, q.x, q.y, q.z, h);
        break;
      }
    }
    if (fail_a.empty()) continue;
    // (B) rotate in place at p_{i-1}, then translate at psi_i.
    bool ok_b = true;
    const int va = pc.vertices[i - 1];
    if (va < 0) ok_b = false;
    if (ok_b && dpsi != 0.0) {
      const double from = headings[i - 1];
      ok_b = std::abs(dpsi) >= detail::kPi - 1e-9
                 ? rotation_free_at(G, va, a.x(), a.y(), from, detail::kPi) ||
                       rotation_free_at(G, va, a.x(), a.y(), from, -detail::kPi)
                 : rotation_free_at(G, va, a.x(), a.y(), from, dpsi);
    }
    for (std::size_t j = 0; ok_b && j < samples.size(); ++j)
      ok_b = footprint_free_at(G, samples[j].v, samples[j].x, samples[j].y, headings[i]);
    if (!ok_b) {
      pc.collision_free = false;
      fail_at(seg, fail_a);
    }
  }
  return pc;
}

}  // namespace mmnav

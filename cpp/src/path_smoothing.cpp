// smooth_path(): line-of-sight shortcuts and curvature-bounded corners of a
// graph search's path, every stage checked by evaluate_path().  See
// path_smoothing.hpp.
#include "mmnav/path_smoothing.hpp"

#include "graph_detail.hpp"
#include "mmnav/validation.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace mmnav {

namespace {

using detail::kPi;

/// [m] z of vertex v's tangent plane at (x, y).
double plane_height(const TraversabilityGraph& G, int v, double x, double y) {
  const double nz = std::max(G.normals(v, 2), 1e-3);
  return G.positions(v, 2) - (G.normals(v, 0) * (x - G.positions(v, 0)) + G.normals(v, 1) * (y - G.positions(v, 1))) / nz;
}

/// [m] z of the vertex of ground cell (ix, iy) nearest `z_level` within `z_tol`, or `fallback`.
double cell_level(const TraversabilityGraph& G, long ix, long iy, double z_level, double z_tol, double fallback) {
  if (ix < 0 || iy < 0 || ix >= G.nx || iy >= G.ny) return fallback;
  const long c = iy * G.nx + ix;
  double best = fallback, best_dz = z_tol;
  for (int v = G.cell_start[c]; v < G.cell_start[c + 1]; ++v) {
    const double dz = std::abs(G.positions(v, 2) - z_level);
    if (dz <= best_dz) {
      best = G.positions(v, 2);
      best_dz = dz;
    }
  }
  return best;
}

/// A path under construction: waypoints and their headings.
struct Polyline {
  std::vector<Eigen::Vector3d> p;
  std::vector<double> h;

  void push(const Eigen::Vector3d& q, double heading) {
    p.push_back(q);
    h.push_back(wrap_angle(heading));
  }
  Points3 points() const {
    Points3 out(static_cast<Eigen::Index>(p.size()), 3);
    for (std::size_t i = 0; i < p.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = p[i].transpose();
    return out;
  }
  Eigen::VectorXd headings() const { return Eigen::Map<const Eigen::VectorXd>(h.data(), static_cast<Eigen::Index>(h.size())); }
};

/// Heading [rad] of the xy direction a -> b, `fallback` for a (near) vertical move.
double travel_heading(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double fallback) {
  const double dx = b.x() - a.x(), dy = b.y() - a.y();
  return std::hypot(dx, dy) < 1e-9 ? fallback : std::atan2(dy, dx);
}

/// [m] z on the surface at (x, y) near `z_hint` (ground), or `z_hint` (aerial).
double waypoint_z(const TraversabilityGraph& G, double x, double y, double z_hint) {
  return G.kind == GraphKind::Ground ? surface_height(G, x, y, z_hint) : z_hint;
}

/// Appends the straight segment a -> b (a excluded, b exact) at `heading`,
/// resampled at most one resolution apart in max(|dx|, |dy|[, |dz|]) (the
/// lattice's waypoint density); z of the inner waypoints from the surface.
void append_segment(const TraversabilityGraph& G, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double heading,
                    Polyline& out) {
  const Eigen::Vector3d d = b - a;
  double cheb = std::max(std::abs(d.x()), std::abs(d.y()));
  if (G.kind == GraphKind::Aerial) cheb = std::max(cheb, std::abs(d.z()));
  const int n = static_cast<int>(std::ceil(cheb / G.resolution - 1e-9));
  for (int j = 1; j < n; ++j) {
    const Eigen::Vector3d q = a + (static_cast<double>(j) / n) * d;
    out.push({q.x(), q.y(), waypoint_z(G, q.x(), q.y(), q.z())}, heading);
  }
  if (n >= 1) out.push(b, heading);
}

/// evaluate_path() of a polyline without a goal heading.
PathCost score(const TraversabilityGraph& G, const Polyline& pl, const PlannerConfig& cfg) {
  return evaluate_path(G, pl.points(), pl.headings(), cfg);
}

}  // namespace

double surface_height(const TraversabilityGraph& G, double x, double y, double z_hint) {
  if (G.kind != GraphKind::Ground || G.num_vertices() == 0 || !(G.resolution > 0)) return z_hint;
  const double ztol = surface_z_tolerance(G);
  const int v = surface_vertex(G, x, y, z_hint, ztol, surface_band(G));
  if (v < 0) return z_hint;
  const double r = G.resolution;
  const double fx = (x - G.x0) / r - 0.5, fy = (y - G.y0) / r - 0.5;
  const long ix = static_cast<long>(std::floor(fx)), iy = static_cast<long>(std::floor(fy));
  const double tx = fx - static_cast<double>(ix), ty = fy - static_cast<double>(iy);
  double z = 0.0;
  for (int dj = 0; dj < 2; ++dj)
    for (int di = 0; di < 2; ++di) {
      const double w = (di ? tx : 1.0 - tx) * (dj ? ty : 1.0 - ty);
      if (w == 0.0) continue;
      const double cx = G.x0 + (static_cast<double>(ix + di) + 0.5) * r;
      const double cy = G.y0 + (static_cast<double>(iy + dj) + 0.5) * r;
      const double zp = plane_height(G, v, cx, cy);
      z += w * cell_level(G, ix + di, iy + dj, zp, ztol, zp);
    }
  return z;
}

namespace {

/// Stage 1's state: the lattice path and the shortcut polyline's anchors.
class Shortcutter {
 public:
  Shortcutter(const TraversabilityGraph& G, const Points3& P, const Eigen::VectorXd& H, const PlannerConfig& cfg)
      : G_(G), P_(P), H_(H), cfg_(cfg), K_(static_cast<int>(P.rows())), prefix_(K_, 0.0) {
    for (int k = 2; k < K_; ++k) prefix_[k] = prefix_[k - 1] + segment_cost(k - 1, H_[k - 1]);
  }

  /// Anchor indices into the lattice path (first 0, last K-1) and the
  /// arrival heading at each (the first: the lattice path's start heading).
  /// With `keep_last_move` the lattice's last move stays as it is (a "hard"
  /// goal heading is met on arrival).
  void run(bool keep_last_move, std::vector<int>& anchors, std::vector<double>& arrival) {
    const int end = keep_last_move ? K_ - 2 : K_ - 1;
    anchors.assign(1, 0);
    arrival.assign(1, H_[0]);
    for (int i = 0; i < end;) {
      const int j = farthest_valid(i, end, arrival.back());
      arrival.push_back(travel_heading(row(i), row(j), arrival.back()));
      anchors.push_back(j);
      i = j;
    }
    if (end < K_ - 1) {
      arrival.push_back(travel_heading(row(end), row(K_ - 1), arrival.back()));
      anchors.push_back(K_ - 1);
    }
  }

 private:
  Eigen::Vector3d row(int i) const { return P_.row(i).transpose(); }

  /// evaluate_path()'s cost of the lattice move k -> k+1 entered at heading h.
  double segment_cost(int k, double h) const {
    Polyline seg;
    seg.push(row(k), h);
    seg.push(row(k + 1), H_[k + 1]);
    return score(G_, seg, cfg_).total;
  }

  /// evaluate_path()'s cost of the lattice stretch i..j entered at heading h
  /// (its costs are sums over the segments; prefix_[k] sums moves 1..k-1 -> k).
  double lattice_cost(int i, int j, double h) const { return segment_cost(i, h) + prefix_[j] - prefix_[i + 1]; }

  /// Is the shortcut p_i -> p_j from arrival heading h valid: collision-free,
  /// the lattice's next move j -> j+1 still possible from its heading, and no
  /// costlier than the lattice stretch i..j from the same heading?
  bool valid(int i, int j, double h) const {
    if (j == i + 1) return true;  // the lattice move itself (the invariant of run())
    Polyline cut;
    cut.push(row(i), h);
    const double d = travel_heading(row(i), row(j), h);
    append_segment(G_, row(i), row(j), d, cut);
    const PathCost c = score(G_, cut, cfg_);
    if (!c.collision_free) return false;
    if (j < K_ - 1) {
      Polyline next;
      next.push(row(j), d);
      next.push(row(j + 1), H_[j + 1]);
      if (!score(G_, next, cfg_).collision_free) return false;
    }
    return c.total <= lattice_cost(i, j, h) + 1e-9;
  }

  /// The shortcut end (<= end) from anchor i: doubling the span while valid,
  /// then bisection between the last valid and the first invalid span.
  int farthest_valid(int i, int end, double h) const {
    int good = i + 1, span = 2;
    int bad = -1;
    while (good < end) {
      const int j = std::min(i + span, end);
      if (!valid(i, j, h)) {
        bad = j;
        break;
      }
      good = j;
      span *= 2;
    }
    while (bad >= 0 && bad - good > 1) {
      const int mid = good + (bad - good) / 2;
      (valid(i, mid, h) ? good : bad) = mid;
    }
    return good;
  }

  const TraversabilityGraph& G_;
  const Points3& P_;
  const Eigen::VectorXd& H_;
  const PlannerConfig& cfg_;
  const int K_;
  std::vector<double> prefix_;
};

/// One rounded corner of stage 2: the tangent points and the arc between.
struct Corner {
  bool rounded = false;
  Eigen::Vector3d t1, t2;  ///< [m] tangent points on the incoming / outgoing leg
  Polyline arc;            ///< arc waypoints after t1, up to and including t2
};

/// [m] length of an arc of radius r [m] from heading `d_in` through `alpha`
/// [rad] measured in max(|dx|, |dy|), the metric of the lattice's waypoint
/// density (append_segment()); midpoint rule over 64 steps.
double arc_chebyshev_length(double d_in, double alpha, double r) {
  constexpr int kSteps = 64;
  double sum = 0.0;
  for (int q = 0; q < kSteps; ++q) {
    const double phi = d_in + alpha * (q + 0.5) / kSteps;
    sum += std::max(std::abs(std::cos(phi)), std::abs(std::sin(phi)));
  }
  return r * std::abs(alpha) * sum / kSteps;
}

/// Waypoints of the arc of radius r [m] from tangent point t1 at heading
/// `d_in` turning by `alpha` [rad] (signed, left > 0), t1 excluded; z from
/// the surface near the hint interpolated t1 -> corner -> t2.
Polyline arc_waypoints(const TraversabilityGraph& G, const Eigen::Vector3d& t1, const Eigen::Vector3d& corner,
                       const Eigen::Vector3d& t2, double d_in, double alpha, double r) {
  const double s = alpha > 0 ? 1.0 : -1.0;
  const double cx = t1.x() - s * r * std::sin(d_in), cy = t1.y() + s * r * std::cos(d_in);
  const int n = std::max(1, static_cast<int>(std::ceil(arc_chebyshev_length(d_in, alpha, r) / G.resolution - 1e-9)));
  Polyline out;
  for (int j = 1; j < n; ++j) {
    const double u = static_cast<double>(j) / n, phi = d_in + alpha * u;
    const double x = cx + s * r * std::sin(phi), y = cy - s * r * std::cos(phi);
    const double hint = u < 0.5 ? t1.z() + 2 * u * (corner.z() - t1.z()) : corner.z() + (2 * u - 1) * (t2.z() - corner.z());
    out.push({x, y, waypoint_z(G, x, y, hint)}, phi);
  }
  out.push(t2, d_in + alpha);
  return out;
}

/// Stage 2 at corner A[k] (legs A[k-1] -> A[k] at `d_in`, A[k] -> A[k+1] at
/// `d_out`): the largest arc radius, from the robot's, shrunk to fit the
/// legs, then halved down to the floor, whose arc is collision-free, no
/// costlier than the corner it cuts, and beyond r_robot of every obstacle
/// (the footprint free at every heading, so a tracking error in heading
/// cannot touch anything); else none: the corner keeps its in-place turn.
Corner round_corner(const TraversabilityGraph& G, const std::vector<Eigen::Vector3d>& A, int k, double d_in, double d_out,
                    const PlannerConfig& cfg) {
  Corner c;
  const double alpha = wrap_angle(d_out - d_in);
  if (std::abs(alpha) < 1e-3 || std::abs(alpha) > 0.9 * kPi) return c;
  const int m = static_cast<int>(A.size()) - 1;
  const double in = (A[k] - A[k - 1]).head<2>().norm() * (k - 1 == 0 ? 1.0 : 0.5);
  const double out = (A[k + 1] - A[k]).head<2>().norm() * (k + 1 == m ? 1.0 : 0.5);
  const RobotProfile& rb = G.robot;
  const double tan_half = std::tan(0.5 * std::abs(alpha));
  const double floor_r = rb.min_turning_radius > 0 ? rb.min_turning_radius : G.resolution;
  double r = std::min(std::max(rb.min_turning_radius, rb.max_speed / rb.max_yaw_rate), std::min(in, out) / tan_half);
  for (; r >= floor_r - 1e-12; r *= 0.5) {
    const double t = r * tan_half;
    if (t < 0.5 * G.resolution) break;  // the arc would stay within half a cell of the corner
    const Eigen::Vector3d t1 = A[k] + (t / (A[k] - A[k - 1]).head<2>().norm()) * (A[k - 1] - A[k]);
    const Eigen::Vector3d t2 = A[k] + (t / (A[k + 1] - A[k]).head<2>().norm()) * (A[k + 1] - A[k]);
    const Eigen::Vector3d s1(t1.x(), t1.y(), waypoint_z(G, t1.x(), t1.y(), t1.z()));
    const Eigen::Vector3d s2(t2.x(), t2.y(), waypoint_z(G, t2.x(), t2.y(), t2.z()));
    Polyline with_arc, cut_corner;
    with_arc.push(s1, d_in);
    c.arc = arc_waypoints(G, s1, A[k], s2, d_in, alpha, r);
    for (std::size_t q = 0; q < c.arc.p.size(); ++q) with_arc.push(c.arc.p[q], c.arc.h[q]);
    cut_corner.push(s1, d_in);
    append_segment(G, s1, A[k], d_in, cut_corner);
    append_segment(G, A[k], s2, d_out, cut_corner);
    const PathCost a = score(G, with_arc, cfg);
    if (a.collision_free && a.min_clearance > G.robot.circumscribed_radius() &&
        a.total <= score(G, cut_corner, cfg).total + 1e-9) {
      c.rounded = true;
      c.t1 = s1;
      c.t2 = s2;
      return c;
    }
  }
  return c;
}

/// The path through anchors A (arrival headings `arrival`), with the
/// corners of `corners` rounded where they are; the last heading adds `goal_turn`.
Polyline assemble(const TraversabilityGraph& G, const std::vector<Eigen::Vector3d>& A, const std::vector<double>& arrival,
                  const std::vector<Corner>& corners, double goal_turn) {
  Polyline out;
  out.push(A[0], arrival[0]);
  const int m = static_cast<int>(A.size()) - 1;
  for (int k = 0; k < m; ++k) {
    const Eigen::Vector3d from = (k > 0 && corners[k].rounded) ? corners[k].t2 : A[k];
    const bool round_end = k + 1 < m && corners[k + 1].rounded;
    append_segment(G, from, round_end ? corners[k + 1].t1 : A[k + 1], arrival[k + 1], out);
    if (round_end)
      for (std::size_t q = 0; q < corners[k + 1].arc.p.size(); ++q)
        out.push(corners[k + 1].arc.p[q], corners[k + 1].arc.h[q]);
  }
  // An arc that ends at the goal leaves no segment after it: its end point
  // (surface z, rounded xy) gives way to the lattice path's exact goal.
  if ((out.p.back() - A[m]).head<2>().norm() < 1e-6)
    out.p.back() = A[m];
  else if (out.p.back() != A[m])
    out.push(A[m], out.h.back());
  out.h.back() = wrap_angle(out.h.back() + goal_turn);
  return out;
}

void check_inputs(const TraversabilityGraph& G, const Points3& P, const Eigen::VectorXd& H, const PlannerConfig& cfg) {
  cfg.validate();
  if (H.size() != P.rows())
    validation::fail("headings must have one entry per path waypoint (" + std::to_string(P.rows()) + "), got " +
                     std::to_string(H.size()));
  if (!P.allFinite() || !H.allFinite()) validation::fail("path and headings must be finite [m, rad]");
  if (P.rows() > 0 && G.num_vertices() == 0) validation::fail("graph is empty: a path cannot be smoothed on it");
}

}  // namespace

SmoothedPath smooth_path(const TraversabilityGraph& G, const Points3& P, const Eigen::VectorXd& H,
                         const PlannerConfig& cfg, std::optional<double> goal_heading, double goal_turn) {
  check_inputs(G, P, H, cfg);
  SmoothedPath res;
  res.path = P;
  res.headings = H;
  if (cfg.smoothing == "none" || P.rows() < 3) return res;
  const PathCost lattice = evaluate_path(G, P, H, cfg, goal_heading);
  res.cost = lattice;

  std::vector<int> idx;
  std::vector<double> arrival;
  Shortcutter(G, P, H, cfg).run(goal_heading && cfg.goal_heading_mode == "hard", idx, arrival);
  std::vector<Eigen::Vector3d> A;
  for (int i : idx) A.push_back(P.row(i).transpose());
  std::vector<Corner> corners(A.size());
  const bool arcs = cfg.smoothing == "arcs";
  for (std::size_t k = 1; arcs && k + 1 < A.size(); ++k)
    corners[k] = round_corner(G, A, static_cast<int>(k), arrival[k], arrival[k + 1], cfg);

  auto accept = [&](const Polyline& pl, const char* stage, int n_arcs) {
    const PathCost c = evaluate_path(G, pl.points(), pl.headings(), cfg, goal_heading);
    if (!c.collision_free || c.length > lattice.length + 1e-9) return false;
    res.path = pl.points();
    res.headings = pl.headings();
    res.stage = stage;
    res.shortcuts = static_cast<int>(A.size()) - 1;
    res.arcs = n_arcs;
    res.cost = c;
    return true;
  };
  const int n_arcs = static_cast<int>(std::count_if(corners.begin(), corners.end(), [](const Corner& c) { return c.rounded; }));
  if (n_arcs > 0 && accept(assemble(G, A, arrival, corners, goal_turn), "arcs", n_arcs)) return res;
  accept(assemble(G, A, arrival, std::vector<Corner>(A.size()), goal_turn), "shortcut", 0);
  return res;
}

}  // namespace mmnav

// Heading-aware A*: optimality against a brute-force Dijkstra written here
// over the explicit (vertex, incoming edge) state graph, the documented cost
// properties, goal-heading modes, the doorway scenario, statuses and threads.
// These tests call the graph searches themselves (plan_graph), whose path is
// the lattice path; plan()'s smoothing of it is tested in test_smoothing.cpp.
#include "mmnav/footprint.hpp"
#include "mmnav/graph.hpp"
#include "mmnav/heading_astar.hpp"
#include "mmnav/path_cost.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <queue>
#include <numeric>
#include <random>
#include <thread>
#include <vector>

using namespace mmnav;
using namespace mmnav_test;

namespace {

// ---------------------------------------------------------------- reference
// Brute-force Dijkstra over the explicit state graph: one state per directed
// edge (the robot has just arrived through it), plus the start.  Headings
// come from atan2 of the edge vectors; nothing is shared with the planner.
struct RefResult {
  bool found = false;
  double cost = INFINITY;
};

// The heading slots of a lattice of H moves, written out here: the cell
// offsets (dx, dy) with |dx|, |dy| <= 1 (H = 8), plus the knight moves
// (16), plus (1, 3) and (2, 3) (32), gcd 1, sorted by angle from +x.
std::vector<double> ref_slot_angles(int H) {
  std::vector<double> a;
  const int r = H == 8 ? 1 : (H == 16 ? 2 : 3);
  for (int dx = -r; dx <= r; ++dx)
    for (int dy = -r; dy <= r; ++dy) {
      if (std::gcd(std::abs(dx), std::abs(dy)) != 1) continue;
      if (H == 16 && std::abs(dx) + std::abs(dy) > 3) continue;  // (2, 2) has gcd 2; no (2, 2) anyway
      a.push_back(std::atan2(double(dy), double(dx)) < 0 ? std::atan2(double(dy), double(dx)) + 2 * M_PI
                                                          : std::atan2(double(dy), double(dx)));
    }
  std::sort(a.begin(), a.end());
  return a;
}

bool ref_slots_ok(const TraversabilityGraph& g, std::uint32_t mask, double from, double to) {
  const std::vector<double> slots = ref_slot_angles(g.num_headings());
  const double delta = wrap(to - from);
  auto arc = [&](double span) {
    for (int k = 0; k < static_cast<int>(slots.size()); ++k) {
      const double t = wrap(slots[k] - from);
      const bool inside = span > 0 ? (t > 1e-9 && t < span - 1e-9) : (t < -1e-9 && t > span + 1e-9);
      if (inside && !((mask >> k) & 1u)) return false;
    }
    return true;
  };
  if (std::abs(delta) > M_PI - 1e-9) return arc(M_PI) || arc(-M_PI);
  return arc(delta);
}

// The in-place rotation rule: the slots inside the arc valid, and the box
// clear over the whole arc (graph.footprint's exact sweep test).
bool ref_turn_ok(const TraversabilityGraph& g, int v, double from, double to) {
  const std::uint32_t mask = g.heading_mask[v];
  if (!ref_slots_ok(g, mask, from, to)) return false;
  if (g.clearance[v] > g.robot.circumscribed_radius()) return true;
  const double z = g.positions(v, 2), delta = wrap(to - from);
  auto clear = [&](double d) {
    return !g.footprint->sweep_collides(g.positions(v, 0), g.positions(v, 1), z + g.robot.max_step, z + g.robot.height,
                                        from, d);
  };
  if (std::abs(delta) > M_PI - 1e-9) return clear(M_PI) || clear(-M_PI);
  return clear(delta);
}

RefResult brute_force(const TraversabilityGraph& g, int s, int t, std::optional<double> psi_s,
                      std::optional<double> psi_g, const PlannerConfig& c) {
  const auto E = g.edges();
  const int ne = static_cast<int>(E.rows());
  std::vector<std::vector<int>> out(g.num_vertices());
  for (int e = 0; e < ne; ++e) out[E(e, 0)].push_back(e);
  auto heading_of = [&](int e) {
    const double dx = g.positions(E(e, 1), 0) - g.positions(E(e, 0), 0);
    const double dy = g.positions(E(e, 1), 1) - g.positions(E(e, 0), 1);
    return std::atan2(dy, dx);
  };
  auto step = [&](int e) {
    const int u = E(e, 0), v = E(e, 1);
    const Eigen::Vector3d d = (g.positions.row(v) - g.positions.row(u)).transpose();
    double slope = 0;
    const double nx = g.normals(u, 0), ny = g.normals(u, 1), nxy = std::hypot(nx, ny);
    const double dxy = std::hypot(d.x(), d.y());
    if (nxy > 1e-12 && dxy > 0) {
      const double cosphi = -(d.x() * nx + d.y() * ny) / (dxy * nxy);
      slope = c.terrain_weight * std::sin(g.slope[u]) * (1 + c.uphill_bias * cosphi);
    }
    // A move of n lattice steps (max(|dx|, |dy|) cells) pays c(v) n times.
    const double steps = std::round(std::max(std::abs(d.x()), std::abs(d.y())) / g.resolution);
    return steps * g.cost[v] + g.config.distance_weight * d.norm() + slope;
  };
  const bool soft = psi_g && c.goal_heading_mode == "soft";
  const bool hard = psi_g && c.goal_heading_mode == "hard";
  auto terminal = [&](std::optional<double> arrival) -> double {
    if (!soft && !hard) return 0.0;
    if (!arrival) return 0.0;
    const double dpsi = std::abs(wrap(*arrival - *psi_g));
    if (soft) return c.goal_heading_weight * dpsi;
    if (dpsi <= c.goal_heading_tolerance) return 0.0;
    if (c.goal_turn_in_place && g.robot.omnidirectional && g.footprint_free(t, *psi_g) &&
        ref_turn_ok(g, t, *arrival, *psi_g))
      return c.heading_weight * dpsi;
    return INFINITY;
  };
  // State ne = start.
  std::vector<double> dist(ne + 1, INFINITY);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> pq;
  dist[ne] = 0;
  pq.push({0.0, ne});
  double best = INFINITY;
  while (!pq.empty()) {
    auto [d, st] = pq.top();
    pq.pop();
    if (d > dist[st]) continue;
    const int v = st == ne ? s : E(st, 1);
    std::optional<double> psi = st == ne ? psi_s : std::optional<double>(heading_of(st));
    if (v == t) best = std::min(best, d + terminal(psi));
    for (int e : out[v]) {
      const double h = heading_of(e);
      double turn = 0;
      if (psi) {
        if (!ref_turn_ok(g, v, *psi, h)) continue;
        turn = std::abs(wrap(h - *psi));
      }
      const double nd = d + step(e) + c.heading_weight * turn;
      if (nd < dist[e]) {
        dist[e] = nd;
        pq.push({nd, e});
      }
    }
  }
  return {std::isfinite(best), best};
}

// Plain Dijkstra over vertices with edge cost c(v) + w_dist * l.
double vertex_dijkstra(const TraversabilityGraph& g, int s, int t) {
  const auto E = g.edges();
  std::vector<std::vector<int>> out(g.num_vertices());
  for (int e = 0; e < E.rows(); ++e) out[E(e, 0)].push_back(e);
  std::vector<double> dist(g.num_vertices(), INFINITY);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> pq;
  dist[s] = 0;
  pq.push({0, s});
  while (!pq.empty()) {
    auto [d, v] = pq.top();
    pq.pop();
    if (d > dist[v]) continue;
    for (int e : out[v]) {
      const int n = E(e, 1);
      const double nd = d + g.cost[n] + g.config.distance_weight * (g.positions.row(n) - g.positions.row(v)).norm();
      if (nd < dist[n]) {
        dist[n] = nd;
        pq.push({nd, n});
      }
    }
  }
  return dist[t];
}

RobotProfile small_robot() {
  RobotProfile r;
  r.length = 0.3;
  r.width = 0.15;
  r.height = 0.5;
  r.max_step = 0.12;
  return r;
}

// A random small terrain: bumpy heights with some cliffs, holes and clutter.
TraversabilityGraph random_graph(std::mt19937& rng, bool omni, int headings = 8) {
  std::uniform_int_distribution<int> un(5, 11);
  const int nx = un(rng), ny = un(rng);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Eigen::MatrixXd z(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      z(iy, ix) = 0.03 * ix + 0.05 * std::sin(1.3 * iy) + (u01(rng) < 0.08 ? 0.3 : 0.0);
      if (u01(rng) < 0.07) z(iy, ix) = NAN;
    }
  std::vector<Eigen::Vector3d> pts;
  const int n_obs = std::uniform_int_distribution<int>(0, 6)(rng);
  for (int i = 0; i < n_obs; ++i)
    pts.emplace_back(u01(rng) * nx * 0.1, u01(rng) * ny * 0.1, 0.2 + 0.2 * u01(rng));
  const auto map = heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts));
  RobotProfile r = small_robot();
  r.omnidirectional = omni;
  r.unicycle = true;
  r.max_slope = 1.2;  // keep most bumpy cells; slope still enters the costs
  GraphConfig gc;
  gc.collision_penalty = 2.0 * u01(rng);
  gc.collision_decay = 0.05 + 0.3 * u01(rng);
  gc.slope_weight = u01(rng);
  gc.distance_weight = 0.5 + u01(rng);
  gc.clearance_search_radius = 0.4;
  gc.headings = headings;
  return build_graph(map, r, gc);
}

// heading_astar and dijkstra against the brute force on `trials` random
// graphs of `headings` slots.
void compare_with_brute_force(int headings, int trials, unsigned seed, int min_compared, int min_found) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0), uh(-M_PI, M_PI);
  int found = 0, compared = 0;
  const char* modes[] = {"soft", "hard", "ignore"};
  for (int trial = 0; trial < trials; ++trial) {
    const bool omni = trial % 2 == 0;
    const auto g = random_graph(rng, omni, headings);
    ASSERT_EQ(g.num_headings(), headings);
    if (g.num_vertices() < 2) continue;
    std::uniform_int_distribution<int> uv(0, g.num_vertices() - 1);
    const int s = uv(rng), t = uv(rng);
    PlannerConfig c;
    c.heading_weight = 2.0 * u01(rng);
    c.terrain_weight = 2.0 * u01(rng);
    c.uphill_bias = u01(rng);
    c.goal_heading_weight = 2.0 * u01(rng);
    c.goal_heading_mode = modes[trial % 3];
    c.goal_heading_tolerance = 0.8 * u01(rng);
    c.distance_heuristic = trial % 4 < 2 ? "grid" : "euclidean";
    c.snap_tolerance = 1e-6;
    std::optional<double> hs, hg;
    if (u01(rng) < 0.6) hs = uh(rng);
    if (u01(rng) < 0.7) hg = uh(rng);
    const Eigen::Vector3d ps = g.positions.row(s).transpose(), pt = g.positions.row(t).transpose();
    const auto a = plan_graph(g, ps, pt, hs, hg, "heading_astar", c);
    const auto d = plan_graph(g, ps, pt, hs, hg, "dijkstra", c);
    if (hs && !g.footprint_free(s, *hs)) {
      EXPECT_EQ(a.status, PlanStatus::StartInvalid);
      continue;
    }
    const auto ref = brute_force(g, s, t, hs, hg, c);
    ++compared;
    ASSERT_EQ(a.found(), ref.found) << "trial " << trial << " " << a.message;
    ASSERT_EQ(d.found(), ref.found) << "trial " << trial;
    if (!ref.found) {
      EXPECT_EQ(a.status, PlanStatus::NoPath);
      continue;
    }
    ++found;
    EXPECT_NEAR(a.cost, ref.cost, 1e-9 * (1 + ref.cost)) << "trial " << trial;
    EXPECT_NEAR(d.cost, ref.cost, 1e-9 * (1 + ref.cost)) << "trial " << trial;
    EXPECT_NEAR(a.cost, a.cost_base + a.cost_heading + a.cost_slope, 1e-12 * (1 + a.cost));
    EXPECT_EQ(a.vertices[0], s);
    EXPECT_EQ(a.vertices[a.vertices.size() - 1], t);
    // Consecutive path vertices are graph edges.
    for (Eigen::Index i = 1; i < a.vertices.size(); ++i) {
      bool edge = false;
      for (int k = 0; k < g.num_dirs; ++k)
        edge |= g.neighbors[static_cast<std::size_t>(a.vertices[i - 1]) * g.num_dirs + k] == a.vertices[i];
      EXPECT_TRUE(edge);
    }
  }
  EXPECT_GT(compared, min_compared);
  EXPECT_GT(found, min_found);
}

}  // namespace

TEST(HeadingAstar, EqualsDijkstraAndTheExplicitStateBruteForceOnRandomGraphs) {
  compare_with_brute_force(8, 300, 2024, 200, 100);
}

TEST(HeadingAstar, EqualsTheBruteForceWith16And32Headings) {
  compare_with_brute_force(16, 150, 2025, 100, 50);
  compare_with_brute_force(32, 150, 2026, 100, 50);
}

// Open ground, where the dominance pruning between the headings of one
// vertex (docs/planner.md, "Dominance between headings") applies almost
// everywhere: a few obstacle points, soft penalties, long queries, every
// goal heading mode.  heading_astar must still equal the brute force.
TEST(HeadingAstar, DominancePruningOnOpenGroundKeepsTheOptimum) {
  std::mt19937 rng(77);
  std::uniform_real_distribution<double> u01(0.0, 1.0), uh(-M_PI, M_PI);
  const char* modes[] = {"soft", "hard", "ignore"};
  int found = 0;
  for (int trial = 0; trial < 36; ++trial) {
    const int headings = trial % 3 == 0 ? 8 : trial % 3 == 1 ? 16 : 32;
    const int n = 14 + trial % 5;
    Eigen::MatrixXd z(n, n);
    for (int iy = 0; iy < n; ++iy)
      for (int ix = 0; ix < n; ++ix) z(iy, ix) = 0.01 * std::sin(0.7 * ix + 0.4 * iy);
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < 3; ++i) pts.emplace_back(u01(rng) * n * 0.1, u01(rng) * n * 0.1, 0.25);
    RobotProfile r = small_robot();
    r.omnidirectional = trial % 2 == 0;
    GraphConfig gc;
    gc.headings = headings;
    gc.collision_penalty = 1.0 + u01(rng);
    gc.collision_decay = 0.1 + 0.3 * u01(rng);
    gc.clearance_search_radius = 0.5;
    const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), r, gc);
    ASSERT_GT(g.num_vertices(), n * n / 2);
    int full = 0;
    for (int v = 0; v < g.num_vertices(); ++v) full += g.arc_mask[static_cast<std::size_t>(v)] == (headings >= 32 ? ~0u : (1u << headings) - 1u);
    EXPECT_GT(full, g.num_vertices() / 2) << "most vertices turn freely, so the pruning applies";
    PlannerConfig c;
    c.heading_weight = trial % 4 == 0 ? 0.0 : 2.0 * u01(rng);
    c.goal_heading_weight = 2.0 * u01(rng);
    c.goal_heading_mode = modes[trial % 3];
    c.snap_tolerance = 1e-6;
    std::optional<double> hs, hg;
    if (trial % 2) hs = uh(rng);
    if (trial % 5) hg = uh(rng);
    std::uniform_int_distribution<int> uv(0, g.num_vertices() - 1);
    const int s = uv(rng), t = uv(rng);
    if (hs && !g.footprint_free(s, *hs)) continue;
    const Eigen::Vector3d ps = g.positions.row(s).transpose(), pt = g.positions.row(t).transpose();
    const auto a = plan_graph(g, ps, pt, hs, hg, "heading_astar", c);
    const auto ref = brute_force(g, s, t, hs, hg, c);
    ASSERT_EQ(a.found(), ref.found) << "trial " << trial << " " << a.message;
    if (!ref.found) continue;
    ++found;
    EXPECT_NEAR(a.cost, ref.cost, 1e-9 * (1 + ref.cost)) << "trial " << trial << " headings " << headings;
    EXPECT_EQ(a.vertices[0], s);
    EXPECT_EQ(a.vertices[a.vertices.size() - 1], t);
  }
  EXPECT_GT(found, 24);
}

TEST(HeadingAstar, WithoutHeadingAndSlopeTermsEqualsPlainVertexDijkstra) {
  std::mt19937 rng(99);
  int exact_cases = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const auto g = random_graph(rng, true);
    if (g.num_vertices() < 2) continue;
    std::uniform_int_distribution<int> uv(0, g.num_vertices() - 1);
    const int s = uv(rng), t = uv(rng);
    PlannerConfig c;
    c.heading_weight = 0.0;
    c.terrain_weight = 0.0;
    c.goal_heading_weight = 0.0;
    const double ref = vertex_dijkstra(g, s, t);
    // Heading-dependent vertices forbid turning through blocked headings,
    // which only the heading state can see: there the vertex Dijkstra is a
    // lower bound; with every heading free the costs are equal.
    bool all_free = true;
    for (auto m : g.heading_mask) all_free &= m == 0xFF;
    for (const char* alg : {"heading_astar", "astar", "dijkstra"}) {
      const auto r = plan_graph(g, g.positions.row(s).transpose(), g.positions.row(t).transpose(), std::nullopt,
                          std::nullopt, alg, c);
      const bool exact = all_free || std::string(alg) == "astar";
      if (std::isinf(ref)) {
        EXPECT_EQ(r.status, PlanStatus::NoPath) << alg;
      } else if (exact) {
        ASSERT_TRUE(r.found()) << alg << " " << r.message;
        EXPECT_NEAR(r.cost, ref, 1e-9 * (1 + ref)) << alg << " trial " << trial;
        ++exact_cases;
      } else if (r.found()) {
        EXPECT_GE(r.cost, ref - 1e-9 * (1 + ref)) << alg << " trial " << trial;
      }
    }
  }
  EXPECT_GT(exact_cases, 150);
}

namespace {
// 10 x 10 m room, a 0.2 m thick wall at x = 5 with a 0.70 m door at y = 5.
TraversabilityGraph doorway_graph(const RobotProfile& robot) {
  std::vector<Eigen::Vector3d> pts;
  for (double x = 4.9; x < 5.11; x += 0.05) {
    add_wall(pts, x, 0.0, x, 4.65);
    add_wall(pts, x, 5.35, x, 10.0);
  }
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(100, 100);
  return build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), robot);
}

double total_turning(const PlanResult& r) {
  double s = 0;
  for (Eigen::Index i = 1; i < r.headings.size(); ++i) s += std::abs(wrap(r.headings[i] - r.headings[i - 1]));
  return s;
}
}  // namespace

TEST(HeadingAstar, DoorwayPassableOnlyAlignedAndWithLessTurningThanAstar) {
  const RobotProfile artaban = RobotProfile::builtin("artaban");
  const auto g = doorway_graph(artaban);
  PlannerConfig c;
  c.heading_weight = 0.3;
  const Eigen::Vector3d s(2.0, 2.0, 0.0), t(8.0, 8.5, 0.0);
  const auto a = plan_graph(g, s, t, 0.0, std::nullopt, "heading_astar", c);
  ASSERT_TRUE(a.found()) << a.message;
  bool crossed = false;
  for (Eigen::Index i = 0; i < a.path.rows(); ++i) {
    const int v = a.vertices[i];
    // Every path vertex is free for its heading (exact FCL check).
    EXPECT_TRUE(g.footprint_free(v, a.headings[i])) << "vertex " << v;
    if (std::abs(a.path(i, 0) - 5.0) < 0.15) {
      crossed = true;
      EXPECT_NEAR(std::abs(wrap(a.headings[i])), 0.0, 1e-9);  // aligned with the door axis (+x)
      EXPECT_LT(std::abs(a.path(i, 1) - 5.0), 0.35);
    }
  }
  EXPECT_TRUE(crossed);
  const auto b = plan_graph(g, s, t, 0.0, std::nullopt, "astar", c);
  ASSERT_TRUE(b.found()) << b.message;
  EXPECT_LT(total_turning(a), total_turning(b));
  EXPECT_LE(a.cost, b.cost + 1e-9);  // heading_astar is optimal under the full Eq. 6 cost

  RobotProfile wide = artaban;
  wide.width = 0.8;
  const auto gw = doorway_graph(wide);
  const auto w = plan_graph(gw, s, t, std::nullopt, std::nullopt, "heading_astar", c);
  EXPECT_EQ(w.status, PlanStatus::NoPath) << w.message;
}

TEST(HeadingAstar, UphillCostsMoreThanTheSameRouteDownhill) {
  // A 15 deg ramp along +x.
  const int nx = 40, ny = 8;
  Eigen::MatrixXd z(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) z(iy, ix) = std::tan(15 * M_PI / 180) * (ix + 0.5) * 0.1;
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3)), small_robot());
  const Eigen::Vector3d lo(0.55, 0.45, z(4, 5)), hi(3.45, 0.45, z(4, 34));
  const PlannerConfig c;
  const auto up = plan_graph(g, lo, hi, std::nullopt, std::nullopt, "heading_astar", c);
  const auto down = plan_graph(g, hi, lo, std::nullopt, std::nullopt, "heading_astar", c);
  ASSERT_TRUE(up.found() && down.found());
  EXPECT_GT(up.cost_slope, down.cost_slope);
  EXPECT_GT(up.cost, down.cost);
  EXPECT_GE(down.cost_slope, 0.0);
  // The exact form: (1 +- beta) sin(theta) per step along the fall line.
  const double steps = 29;
  EXPECT_NEAR(up.cost_slope, steps * c.terrain_weight * std::sin(15 * M_PI / 180) * (1 + c.uphill_bias), 1e-6);
  EXPECT_NEAR(down.cost_slope, steps * c.terrain_weight * std::sin(15 * M_PI / 180) * (1 - c.uphill_bias), 1e-6);
}

TEST(HeadingAstar, HardGoalHeadingIsHonoured) {
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(30, 30);
  PlannerConfig c;
  c.goal_heading_mode = "hard";
  c.goal_heading_tolerance = 0.05;
  const Eigen::Vector3d s(0.55, 1.55, 0.0), t(2.55, 1.55, 0.0);
  for (bool omni : {false, true}) {
    RobotProfile r = small_robot();
    r.omnidirectional = omni;
    const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3)), r);
    for (double goal_heading : {M_PI / 2, M_PI, -3 * M_PI / 4}) {
      const auto a = plan_graph(g, s, t, 0.0, goal_heading, "heading_astar", c);
      ASSERT_TRUE(a.found()) << a.message;
      EXPECT_NEAR(wrap(a.headings[a.headings.size() - 1] - goal_heading), 0.0, c.goal_heading_tolerance + 1e-12);
      if (omni) {
        // It drives straight and turns in place at the goal, paying for the turn.
        EXPECT_NEAR(a.goal_turn, wrap(goal_heading - 0.0), 1e-12);
        EXPECT_NEAR(a.cost_heading, c.heading_weight * std::abs(goal_heading), 1e-9);
      } else {
        EXPECT_EQ(a.goal_turn, 0.0);  // a unicycle must arrive aligned
      }
    }
  }
}

TEST(HeadingAstar, UsesTheRampToReachTheBridgeDeck) {
  // Ground z = 0 over x in [0, 6) m, y in [0, 1.2) m; a deck at z = 0.8 over
  // x in [3, 4) reached only by a 21.8 deg ramp along x in [1, 3) on y >= 0.6.
  const double res = 0.1;
  const int nx = 60, ny = 12;
  TraversabilityMap m;
  auto& gr = m.grid;
  gr.resolution = res;
  gr.nx = nx;
  gr.ny = ny;
  gr.cell_start = Eigen::VectorXi::Zero(nx * ny + 1);
  std::vector<int> cell;
  std::vector<double> elev, slope;
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      const double x = (ix + 0.5) * res;
      auto add = [&](double zz, double s) {
        cell.push_back(iy * nx + ix);
        elev.push_back(zz);
        slope.push_back(s);
      };
      if (x >= 1.0 && x < 3.0 && iy >= 6)
        add(0.4 * (x - 1.0), std::atan(0.4));
      else if (x >= 3.0 && x < 4.0) {
        add(0.0, 0.0);
        if (iy >= 6) add(0.8, 0.0);
      } else
        add(0.0, 0.0);
      gr.cell_start[iy * nx + ix + 1] = static_cast<int>(cell.size());
    }
  const int L = static_cast<int>(cell.size());
  gr.cell = Eigen::Map<Eigen::VectorXi>(cell.data(), L);
  gr.elevation = Eigen::Map<Eigen::VectorXd>(elev.data(), L);
  gr.slope = Eigen::Map<Eigen::VectorXd>(slope.data(), L);
  gr.normal.resize(L, 3);
  for (int l = 0; l < L; ++l) gr.normal.row(l) << -std::sin(slope[l]), 0.0, std::cos(slope[l]);
  gr.label = LabelVector::Zero(L);
  RobotProfile r = small_robot();
  r.max_step = 0.1;
  const auto g = build_graph(m, r);
  const auto a = plan_graph(g, {0.35, 0.35, 0.0}, {3.55, 0.95, 0.8}, std::nullopt, std::nullopt, "heading_astar", {});
  ASSERT_TRUE(a.found()) << a.message;
  EXPECT_NEAR(a.path(a.path.rows() - 1, 2), 0.8, 1e-12);
  bool on_ramp = false;
  for (Eigen::Index i = 0; i < a.path.rows(); ++i) on_ramp |= a.path(i, 2) > 0.2 && a.path(i, 2) < 0.6;
  EXPECT_TRUE(on_ramp);
  // Under the deck is a different vertex, reached without the ramp.
  const auto b = plan_graph(g, {0.35, 0.35, 0.0}, {3.55, 0.95, 0.0}, std::nullopt, std::nullopt, "heading_astar", {});
  ASSERT_TRUE(b.found());
  EXPECT_LT(b.path.col(2).maxCoeff(), 0.2);
}

TEST(Planner, BadQueriesGetStatusesAndBadInputThrows) {
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(20, 20);
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3)), small_robot());
  const auto out = plan_graph(g, {10.0, 1.0, 0.0}, {1.0, 1.0, 0.0});
  EXPECT_EQ(out.status, PlanStatus::StartInvalid);
  EXPECT_NE(out.message.find("start"), std::string::npos);
  EXPECT_NE(out.message.find("m from the nearest valid vertex"), std::string::npos) << out.message;
  EXPECT_NEAR(out.start_distance, std::hypot(10.0 - 1.95, 1.0 - 1.05), 1e-9);
  const auto gi = plan_graph(g, {1.0, 1.0, 0.0}, {1.0, 1.0, 3.0});
  EXPECT_EQ(gi.status, PlanStatus::GoalInvalid);
  EXPECT_NE(gi.message.find("goal"), std::string::npos);
  EXPECT_THROW(plan_graph(g, {NAN, 1.0, 0.0}, {1.0, 1.0, 0.0}), std::invalid_argument);
  EXPECT_THROW(plan_graph(g, {1.0, 1.0, 0.0}, {1.0, 1.0, 0.0}, NAN), std::invalid_argument);
  EXPECT_THROW(plan_graph(g, {1.0, 1.0, 0.0}, {1.0, 1.0, 0.0}, std::nullopt, std::nullopt, "rrt"), std::invalid_argument);
  PlannerConfig neg;
  neg.heading_weight = -1;
  try {
    plan_graph(g, {1.0, 1.0, 0.0}, {1.5, 1.0, 0.0}, std::nullopt, std::nullopt, "heading_astar", neg);
    ADD_FAILURE();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("planner.heading_weight must be >= 0"), std::string::npos) << e.what();
  }
  PlannerConfig lim;
  lim.max_expansions = 5;
  const auto l = plan_graph(g, {0.05, 0.05, 0.0}, {1.95, 1.95, 0.0}, std::nullopt, std::nullopt, "dijkstra", lim);
  EXPECT_EQ(l.status, PlanStatus::Limit);
  EXPECT_EQ(l.expansions, 5);
  const TraversabilityGraph empty = build_graph(TraversabilityMap{}, small_robot());
  const auto e = plan_graph(empty, {0.0, 0.0, 0.0}, {1.0, 0.0, 0.0});
  EXPECT_EQ(e.status, PlanStatus::StartInvalid);
  EXPECT_NE(e.message.find("empty"), std::string::npos);
  // Start == goal.
  const auto same = plan_graph(g, {1.04, 1.04, 0.0}, {1.02, 1.01, 0.0});
  ASSERT_TRUE(same.found());
  EXPECT_EQ(same.path.rows(), 1);
  EXPECT_EQ(same.cost, 0.0);
}

// A limit that stops the search after it reached the goal but before it
// proved the path optimal returns that best-so-far path with status Limit:
// a real path along graph edges, from the start vertex to the goal vertex,
// collision-free, costed exactly (evaluate_path agrees), never cheaper than
// the optimum, and improving as the limit grows.  The search is
// deterministic, so a larger limit runs the same prefix of expansions: once
// a limit yields a path, every larger one does.
TEST(Planner, ALimitAfterTheGoalWasReachedReturnsTheBestPathSoFar) {
  RobotProfile robot = small_robot();
  robot.omnidirectional = false;
  const auto g = doorway_graph(robot);
  const Eigen::Vector3d s(1.0, 2.0, 0.0), t(9.0, 8.0, 0.0);
  for (const std::string algo : {"heading_astar", "astar", "dijkstra"}) {
    const auto full = plan_graph(g, s, t, 0.0, std::nullopt, algo);
    ASSERT_TRUE(full.found()) << algo << ": " << full.message;
    const long long E = full.expansions;
    ASSERT_GT(E, 100) << algo;
    std::vector<long long> limits;
    for (long long L = 1; L < E; L = L * 3 / 2 + 1) limits.push_back(L);
    for (long long k = E / 2; k >= 1; k /= 2) limits.push_back(E - k);
    std::sort(limits.begin(), limits.end());
    bool had_path = false;
    int with_path = 0;  // limits that returned a path
    double prev_cost = std::numeric_limits<double>::infinity();
    for (const long long L : limits) {
      PlannerConfig cfg;
      cfg.max_expansions = L;
      const auto r = plan_graph(g, s, t, 0.0, std::nullopt, algo, cfg);
      ASSERT_EQ(r.status, PlanStatus::Limit) << algo << " limit " << L << ": " << r.message;
      EXPECT_FALSE(r.found());
      EXPECT_EQ(r.expansions, L) << algo;
      if (r.path.rows() == 0) {
        EXPECT_FALSE(had_path) << algo << " limit " << L << " lost the path a smaller limit had";
        EXPECT_EQ(r.message.find("best found so far"), std::string::npos) << r.message;
        continue;
      }
      had_path = true;
      ++with_path;
      EXPECT_NE(r.message.find("not proven optimal"), std::string::npos) << r.message;
      ASSERT_EQ(r.vertices.size(), r.path.rows());
      EXPECT_EQ(r.vertices[0], full.start_vertex);
      EXPECT_EQ(r.vertices[r.vertices.size() - 1], full.goal_vertex);
      for (Eigen::Index i = 1; i < r.vertices.size(); ++i) {
        bool edge = false;
        for (int d = 0; d < g.num_dirs; ++d)
          edge = edge || g.neighbors[static_cast<std::size_t>(r.vertices[i - 1]) * g.num_dirs + d] == r.vertices[i];
        ASSERT_TRUE(edge) << algo << " limit " << L << ": no edge into waypoint " << i;
      }
      const PathCost pc = evaluate_path(g, r.path, r.headings);
      EXPECT_TRUE(pc.collision_free) << algo << " limit " << L << ": " << pc.message;
      EXPECT_NEAR(pc.total, r.cost, 1e-9 * (1 + r.cost)) << algo << " limit " << L;
      EXPECT_GE(r.cost, full.cost - 1e-9 * (1 + full.cost)) << algo << " limit " << L;
      EXPECT_LE(r.cost, prev_cost + 1e-12) << algo << " limit " << L << ": a longer search found a worse path";
      prev_cost = r.cost;
    }
    // heading_astar and dijkstra reach the goal before they have proven the
    // path optimal (here 15 and 1100 expansions before, of 15.7k and 70.6k);
    // vertex A* with its tight octile bound reaches the goal with its last
    // expansion here, so no limit catches it in between.
    if (algo != "astar") {
      EXPECT_GE(with_path, 3) << algo;
    }
  }
}

TEST(Planner, ConcurrentQueriesOnOneGraphAgreeWithSerialOnes) {
  const auto g = doorway_graph(RobotProfile::builtin("artaban"));
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> qs;
  for (int i = 0; i < 8; ++i) qs.push_back({{1.0 + 0.3 * i, 1.5, 0.0}, {8.5, 2.0 + 0.7 * i, 0.0}});
  std::vector<double> serial;
  for (auto& q : qs) serial.push_back(plan_graph(g, q.first, q.second).cost);
  std::vector<double> par(qs.size());
  std::vector<std::thread> th;
  for (std::size_t i = 0; i < qs.size(); ++i)
    th.emplace_back([&, i] {
      for (int rep = 0; rep < 3; ++rep) par[i] = plan_graph(g, qs[i].first, qs[i].second).cost;
    });
  for (auto& t : th) t.join();
  for (std::size_t i = 0; i < qs.size(); ++i) EXPECT_EQ(par[i], serial[i]);
}

TEST(Planner, AerialPathClimbsThroughTheWindow) {
  std::vector<Eigen::Vector3d> pts;
  for (double x = 0; x <= 4.0; x += 0.1)
    for (double y = 0; y <= 2.0; y += 0.1) pts.emplace_back(x, y, 0.0);
  for (double y = 0; y <= 2.0; y += 0.05)
    for (double zz = 0; zz <= 3.0; zz += 0.05)
      if (!(zz > 1.5 && zz < 2.5 && y > 0.5 && y < 1.5)) pts.emplace_back(2.0, y, zz);
  TraversabilityMap m;
  m.points = to_points(pts);
  m.labels = LabelVector::Zero(m.points.rows());
  GraphConfig cfg;
  cfg.aerial_max_altitude = 2.8;
  const auto g = build_graph(m, RobotProfile::builtin("x3"), cfg);
  const auto a = plan_graph(g, {0.6, 1.0, 0.8}, {3.4, 1.0, 0.8}, std::nullopt, std::nullopt, "heading_astar", {});
  ASSERT_TRUE(a.found()) << a.message;
  EXPECT_GT(a.path.col(2).maxCoeff(), 1.5);
  const auto d = plan_graph(g, {0.6, 1.0, 0.8}, {3.4, 1.0, 0.8}, std::nullopt, std::nullopt, "dijkstra", {});
  EXPECT_NEAR(a.cost, d.cost, 1e-9 * (1 + d.cost));
}

TEST(HeadingAstar, ForwardPhaseOnAsymmetricMultiLevelGraphsIsStillOptimal) {
  // Cells with a second level a few cm above the first make the "closest
  // level" neighbour choice asymmetric, so heading_astar must use its forward
  // phase 1; it must still match Dijkstra and the brute force.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u01(0.0, 1.0), uh(-M_PI, M_PI);
  int asymmetric = 0, found = 0;
  for (int trial = 0; trial < 120; ++trial) {
    const int nx = 6 + trial % 4, ny = 5 + trial % 3;
    TraversabilityMap m;
    auto& gr = m.grid;
    gr.resolution = 0.1;
    gr.nx = nx;
    gr.ny = ny;
    gr.cell_start = Eigen::VectorXi::Zero(nx * ny + 1);
    std::vector<int> cell;
    std::vector<double> elev;
    for (int c = 0; c < nx * ny; ++c) {
      const double z = 0.04 * u01(rng);
      cell.push_back(c);
      elev.push_back(z);
      if (u01(rng) < 0.3) {
        cell.push_back(c);
        elev.push_back(z + 0.05 + 0.05 * u01(rng));
      }
      gr.cell_start[c + 1] = static_cast<int>(cell.size());
    }
    const int L = static_cast<int>(cell.size());
    gr.cell = Eigen::Map<Eigen::VectorXi>(cell.data(), L);
    gr.elevation = Eigen::Map<Eigen::VectorXd>(elev.data(), L);
    gr.slope = Eigen::VectorXd::Zero(L);
    gr.normal = Points3::Zero(L, 3);
    gr.normal.col(2).setOnes();
    gr.label = LabelVector::Zero(L);
    RobotProfile r = small_robot();
    r.max_step = 0.07;
    const auto g = build_graph(m, r);
    asymmetric += !g.symmetric_edges;
    std::uniform_int_distribution<int> uv(0, g.num_vertices() - 1);
    const int s = uv(rng), t = uv(rng);
    PlannerConfig c;
    c.heading_weight = u01(rng);
    c.goal_heading_mode = trial % 2 ? "soft" : "hard";
    c.snap_tolerance = 1e-6;
    const std::optional<double> hs = uh(rng), hg = uh(rng);
    const Eigen::Vector3d ps = g.positions.row(s).transpose(), pt = g.positions.row(t).transpose();
    const auto a = plan_graph(g, ps, pt, hs, hg, "heading_astar", c);
    const auto d = plan_graph(g, ps, pt, hs, hg, "dijkstra", c);
    const auto ref = brute_force(g, s, t, hs, hg, c);
    ASSERT_EQ(a.found(), ref.found) << trial;
    ASSERT_EQ(d.found(), ref.found) << trial;
    if (!ref.found) continue;
    ++found;
    EXPECT_NEAR(a.cost, ref.cost, 1e-9 * (1 + ref.cost)) << trial;
    EXPECT_NEAR(d.cost, ref.cost, 1e-9 * (1 + ref.cost)) << trial;
  }
  EXPECT_GT(asymmetric, 60);
  EXPECT_GT(found, 60);
}

TEST(HeightmapMap, ObstacleCellsBlockTheBodyNotOnlyTheFeet) {
  // A wall of obstacle cells at x in [1.5, 1.6) with a 0.3 m gap: the 0.45 m
  // wide quadruped cannot pass; a 0.6 m gap lets it through, aligned.
  for (int gap : {3, 6}) {
    Eigen::MatrixXd z = Eigen::MatrixXd::Zero(40, 30);
    Mask obs = Mask::Zero(40, 30);
    for (int iy = 0; iy < 40; ++iy)
      if (iy < 20 || iy >= 20 + gap) obs(iy, 15) = 1;
    const auto g = build_graph(heightmap_to_map(z, obs, 0.1, 0.0, 0.0, Points3(0, 3)), RobotProfile::builtin("artaban"));
    const auto r = plan_graph(g, {0.55, 2.05, 0.0}, {2.55, 2.05, 0.0});
    if (gap == 3) {
      EXPECT_EQ(r.status, PlanStatus::NoPath) << r.message;
    } else {
      ASSERT_TRUE(r.found()) << r.message;
      for (Eigen::Index i = 0; i < r.path.rows(); ++i)
        if (std::abs(r.path(i, 0) - 1.55) < 0.06) {
          EXPECT_NEAR(std::abs(wrap(r.headings[i])), 0.0, 1e-9);
        }
    }
  }
}

// An endpoint whose nearest vertex is cut off from the other endpoint snaps
// to the closest vertex that is connected, but only within half a lattice
// cell diagonal of the nearest one's distance; farther, the answer stays
// no_path.  Cell (7, 5) is an island: its 8 neighbours have no surface.
TEST(Planner, EndpointsSnapToAConnectedVertexWithinHalfACellDiagonal) {
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(12, 16);
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx)
      if (dx != 0 || dy != 0) z(5 + dy, 7 + dx) = NAN;
  RobotProfile r = small_robot();
  r.length = 0.1;
  r.width = 0.06;
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3)), r);
  const int island = g.nearest_vertex({0.75, 0.55, 0.0}, 0.01, nullptr);
  ASSERT_GE(island, 0);
  const Eigen::Vector3d start(0.25, 0.55, 0.0);
  // Goal 0.09 m from the island's centre, 0.11 m from cell (9, 5): snapped there.
  const auto near = plan_graph(g, start, {0.84, 0.55, 0.0});
  ASSERT_EQ(near.status, PlanStatus::Found) << near.message;
  EXPECT_NE(near.goal_vertex, island);
  EXPECT_NEAR(near.goal_distance, 0.11, 1e-9);
  EXPECT_EQ(g.component[near.goal_vertex], g.component[near.start_vertex]);
  // Goal on the island's centre: the nearest connected vertex is 0.2 m away,
  // more than half a cell diagonal (0.071 m) beyond the island: no_path.
  const auto on = plan_graph(g, start, {0.75, 0.55, 0.0});
  EXPECT_EQ(on.status, PlanStatus::NoPath);
  EXPECT_EQ(on.goal_vertex, island);
  // The start snaps the same way.
  const auto from = plan_graph(g, {0.84, 0.55, 0.0}, start);
  ASSERT_EQ(from.status, PlanStatus::Found) << from.message;
  EXPECT_NEAR(from.start_distance, 0.11, 1e-9);
}

TEST(Graph, ComponentsSeparateWhatNoEdgeJoins) {
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(10, 20);
  z.col(10).setConstant(NAN);  // a gap across the whole map
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3)), small_robot());
  ASSERT_EQ(g.component.size(), static_cast<std::size_t>(g.num_vertices()));
  for (int v = 0; v < g.num_vertices(); ++v) {
    const bool left = g.positions(v, 0) < 1.0;
    const int other = g.nearest_vertex({left ? 0.55 : 1.55, 0.55, 0.0}, 0.01, nullptr);
    EXPECT_EQ(g.component[v], g.component[other]);
  }
  const int a = g.nearest_vertex({0.55, 0.55, 0.0}, 0.01, nullptr), b = g.nearest_vertex({1.55, 0.55, 0.0}, 0.01, nullptr);
  EXPECT_NE(g.component[a], g.component[b]);
  EXPECT_EQ(plan_graph(g, {0.55, 0.55, 0.0}, {1.55, 0.55, 0.0}).status, PlanStatus::NoPath);
}

// The exact rotation sweep against FCL at 721 headings: where any sampled
// heading of the arc collides the sweep does, and where the sweep is free
// every sample is.
TEST(Footprint, RotationSweepAgreesWithDenseFclSamples) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.6, 0.6), ang(-M_PI, M_PI), span(-M_PI, M_PI);
  Points3 pts(6, 3);
  int free_arcs = 0, hit_arcs = 0;
  for (int trial = 0; trial < 400; ++trial) {
    for (int i = 0; i < pts.rows(); ++i) pts.row(i) << u(rng), u(rng), 0.3;
    const FootprintChecker fc(pts, 0.6, 0.2, trial % 2 ? 0.0 : 0.01, 0.1);
    const double from = ang(rng), delta = span(rng);
    bool sampled_hit = false;
    for (int j = 0; j <= 720 && !sampled_hit; ++j) sampled_hit = fc.collides(0.0, 0.0, 0.1, 0.5, from + delta * j / 720.0);
    const bool swept_hit = fc.sweep_collides(0.0, 0.0, 0.1, 0.5, from, delta);
    if (sampled_hit) {
      EXPECT_TRUE(swept_hit) << "trial " << trial;
    }
    (swept_hit ? hit_arcs : free_arcs) += 1;
  }
  EXPECT_GT(free_arcs, 40);
  EXPECT_GT(hit_arcs, 40);
}

// A point 0.28 m out at 22.5 deg misses the 0.6 m x 0.2 m box at 0 and at
// 45 deg but not in between: the slots are free, the arc is not, and the
// search does not turn through it there.
TEST(HeadingAstar, NoInPlaceTurnThroughAnObstacleBetweenTheSlots) {
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(30, 30);
  RobotProfile r = small_robot();
  r.length = 0.6;
  r.width = 0.2;
  const Eigen::Vector2d at(1.55, 1.55);  // a cell centre
  Points3 pole(20, 3);
  for (int i = 0; i < 20; ++i)
    pole.row(i) << at.x() + 0.28 * std::cos(M_PI / 8), at.y() + 0.28 * std::sin(M_PI / 8), 0.2 + 0.01 * i;
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, pole), r);
  const int v = g.nearest_vertex({at.x(), at.y(), 0.0}, 0.01, nullptr);
  ASSERT_GE(v, 0);
  ASSERT_TRUE(g.heading_mask[v] & 0x01u);
  ASSERT_TRUE(g.heading_mask[v] & 0x02u);
  EXPECT_FALSE(g.arc_mask[v] & 0x01u) << "the rotation from 0 to 45 deg sweeps the pole";
  const int diag = g.neighbors[static_cast<std::size_t>(v) * 8 + 1];
  ASSERT_GE(diag, 0);
  const auto res = plan_graph(g, {at.x(), at.y(), 0.0}, g.positions.row(diag).transpose(), 0.0);
  ASSERT_TRUE(res.found()) << res.message;
  ASSERT_GE(res.vertices.size(), 2);
  EXPECT_NE(res.vertices[1], diag) << "turned 45 deg in place through the pole";
  const PathCost pc = evaluate_path(g, res.path, res.headings);
  EXPECT_TRUE(pc.collision_free) << pc.message;
}

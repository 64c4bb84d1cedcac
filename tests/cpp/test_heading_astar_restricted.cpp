// plan_graph_restricted: the search confined to a vertex mask.  With every
// vertex allowed it must be plan_graph itself; with a mask it must be
// plan_graph on the graph whose disallowed vertices lost all their edges
// (built here by editing a copy and calling finalize), whose own optimality
// the brute-force tests of test_planner.cpp establish; here heading_astar is
// also checked against dijkstra on that graph.
#include "mmnav/graph.hpp"
#include "mmnav/heading_astar.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

using namespace mmnav;
using namespace mmnav_test;

namespace {

RobotProfile small_robot(bool omni) {
  RobotProfile r;
  r.length = 0.3;
  r.width = 0.15;
  r.height = 0.5;
  r.max_step = 0.12;
  r.max_slope = 1.2;
  r.omnidirectional = omni;
  r.unicycle = true;
  return r;
}

// Bumpy ground with holes and a few obstacle points, `headings` slots.
TraversabilityGraph random_graph(std::mt19937& rng, int headings, bool omni) {
  std::uniform_int_distribution<int> un(8, 14);
  const int nx = un(rng), ny = un(rng);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Eigen::MatrixXd z(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      z(iy, ix) = 0.03 * ix + 0.04 * std::sin(1.1 * iy) + (u01(rng) < 0.05 ? 0.3 : 0.0);
      if (u01(rng) < 0.05) z(iy, ix) = NAN;
    }
  std::vector<Eigen::Vector3d> pts;
  const int n_obs = std::uniform_int_distribution<int>(0, 4)(rng);
  for (int i = 0; i < n_obs; ++i) pts.emplace_back(u01(rng) * nx * 0.1, u01(rng) * ny * 0.1, 0.2 + 0.2 * u01(rng));
  GraphConfig gc;
  gc.headings = headings;
  gc.collision_penalty = 2.0 * u01(rng);
  gc.collision_decay = 0.05 + 0.3 * u01(rng);
  gc.slope_weight = u01(rng);
  gc.clearance_search_radius = 0.4;
  return build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), small_robot(omni), gc);
}

// A copy of g in which every edge into or out of a disallowed vertex is gone.
TraversabilityGraph without_disallowed(const TraversabilityGraph& g, const std::vector<std::uint8_t>& allowed) {
  TraversabilityGraph h = g;
  for (int v = 0; v < h.num_vertices(); ++v)
    for (int d = 0; d < h.num_dirs; ++d) {
      auto& n = h.neighbors[static_cast<std::size_t>(v) * h.num_dirs + d];
      if (n >= 0 && (!allowed[v] || !allowed[n])) n = -1;
    }
  h.finalize(false);
  return h;
}

PlannerConfig random_config(std::mt19937& rng, int trial) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const char* modes[] = {"soft", "hard", "ignore"};
  PlannerConfig c;
  c.heading_weight = 2.0 * u01(rng);
  c.terrain_weight = 2.0 * u01(rng);
  c.uphill_bias = u01(rng);
  c.goal_heading_weight = 2.0 * u01(rng);
  c.goal_heading_mode = modes[trial % 3];
  c.goal_heading_tolerance = 0.8 * u01(rng);
  c.distance_heuristic = trial % 4 < 2 ? "grid" : "euclidean";
  c.snap_tolerance = 1e-6;
  return c;
}

void expect_same_result(const PlanResult& a, const PlanResult& b, const std::string& what) {
  ASSERT_EQ(a.status, b.status) << what << ": " << a.message << " | " << b.message;
  if (!a.found()) return;
  EXPECT_NEAR(a.cost, b.cost, 1e-12 * (1 + b.cost)) << what;
  ASSERT_EQ(a.vertices.size(), b.vertices.size()) << what;
  for (Eigen::Index i = 0; i < a.vertices.size(); ++i) ASSERT_EQ(a.vertices[i], b.vertices[i]) << what << " at " << i;
}

const char* kAlgorithms[] = {"heading_astar", "astar", "dijkstra"};

}  // namespace

TEST(PlanGraphRestricted, EveryVertexAllowedEqualsPlanGraph) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u01(0.0, 1.0), uh(-M_PI, M_PI);
  int found = 0;
  for (int trial = 0; trial < 90; ++trial) {
    const int headings = trial % 3 == 0 ? 8 : trial % 3 == 1 ? 16 : 32;
    const auto g = random_graph(rng, headings, trial % 2 == 0);
    if (g.num_vertices() < 2) continue;
    const std::vector<std::uint8_t> all(static_cast<std::size_t>(g.num_vertices()), 1);
    std::uniform_int_distribution<int> uv(0, g.num_vertices() - 1);
    const int s = uv(rng), t = uv(rng);
    PlannerConfig c = random_config(rng, trial);
    if (trial % 5 == 0) c.snap_tolerance = 0.5;  // off-vertex endpoints, with the reconnection
    std::optional<double> hs, hg;
    if (u01(rng) < 0.6) hs = uh(rng);
    if (u01(rng) < 0.7) hg = uh(rng);
    const Eigen::Vector3d off = trial % 5 == 0 ? Eigen::Vector3d(0.03, -0.04, 0.02) : Eigen::Vector3d::Zero();
    const Eigen::Vector3d ps = g.positions.row(s).transpose() + off, pt = g.positions.row(t).transpose() - off;
    for (const char* alg : kAlgorithms) {
      const auto ref = plan_graph(g, ps, pt, hs, hg, alg, c);
      const auto r = plan_graph_restricted(g, all, ps, pt, hs, hg, alg, c);
      expect_same_result(r, ref, std::string(alg) + " trial " + std::to_string(trial));
      found += r.found();
    }
  }
  EXPECT_GT(found, 120);
}

TEST(PlanGraphRestricted, MaskEqualsPlanGraphWithTheDisallowedVerticesRemoved) {
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> u01(0.0, 1.0), uh(-M_PI, M_PI);
  int found = 0, no_path = 0, detours = 0;
  for (int trial = 0; trial < 150; ++trial) {
    const int headings = trial % 3 == 0 ? 8 : trial % 3 == 1 ? 16 : 32;
    const auto g = random_graph(rng, headings, trial % 2 == 1);
    const int V = g.num_vertices();
    if (V < 10) continue;
    std::uniform_int_distribution<int> uv(0, V - 1);
    const int s = uv(rng), t = uv(rng);
    const double p_block = 0.05 + 0.3 * u01(rng);
    std::vector<std::uint8_t> allowed(static_cast<std::size_t>(V));
    for (auto& a : allowed) a = u01(rng) >= p_block;
    allowed[static_cast<std::size_t>(s)] = allowed[static_cast<std::size_t>(t)] = 1;
    const auto h = without_disallowed(g, allowed);
    const PlannerConfig c = random_config(rng, trial);
    std::optional<double> hs, hg;
    if (u01(rng) < 0.6) hs = uh(rng);
    if (u01(rng) < 0.7) hg = uh(rng);
    const Eigen::Vector3d ps = g.positions.row(s).transpose(), pt = g.positions.row(t).transpose();
    const std::string what = "trial " + std::to_string(trial);
    for (const char* alg : kAlgorithms) {
      const auto r = plan_graph_restricted(g, allowed, ps, pt, hs, hg, alg, c);
      expect_same_result(r, plan_graph(h, ps, pt, hs, hg, alg, c), std::string(alg) + " " + what);
      for (Eigen::Index i = 0; i < r.vertices.size(); ++i)
        EXPECT_TRUE(allowed[static_cast<std::size_t>(r.vertices[i])]) << alg << " " << what;
    }
    const auto a = plan_graph_restricted(g, allowed, ps, pt, hs, hg, "heading_astar", c);
    const auto d = plan_graph(h, ps, pt, hs, hg, "dijkstra", c);
    ASSERT_EQ(a.status, d.status) << what;
    if (a.status == PlanStatus::NoPath) ++no_path;
    if (!a.found()) continue;
    ++found;
    EXPECT_NEAR(a.cost, d.cost, 1e-9 * (1 + d.cost)) << what;
    const auto free = plan_graph(g, ps, pt, hs, hg, "heading_astar", c);
    ASSERT_TRUE(free.found()) << what;
    EXPECT_GE(a.cost, free.cost - 1e-9 * (1 + free.cost)) << what << ": a restriction cannot make a path cheaper";
    detours += a.cost > free.cost + 1e-9;
  }
  EXPECT_GT(found, 60);
  EXPECT_GT(no_path, 5);
  EXPECT_GT(detours, 20);
}

TEST(PlanGraphRestricted, EndpointsSnapToTheNearestAllowedVertex) {
  std::mt19937 rng(13);
  int compared = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const auto g = random_graph(rng, 8, true);
    const int V = g.num_vertices();
    if (V < 10) continue;
    std::uniform_int_distribution<int> uv(0, V - 1);
    const int s = uv(rng), t = uv(rng);
    std::vector<std::uint8_t> allowed(static_cast<std::size_t>(V), 1);
    allowed[static_cast<std::size_t>(s)] = allowed[static_cast<std::size_t>(t)] = 0;
    PlannerConfig c;
    c.snap_tolerance = 0.5;
    const Eigen::Vector3d ps = g.positions.row(s).transpose(), pt = g.positions.row(t).transpose();
    const auto r = plan_graph_restricted(g, allowed, ps, pt, std::nullopt, std::nullopt, "heading_astar", c);
    // The nearest allowed vertex of each endpoint, by brute force (ties by index).
    auto nearest_allowed = [&](const Eigen::Vector3d& p) {
      int best = -1;
      double bd = INFINITY;
      for (int v = 0; v < V; ++v) {
        const double dv = (g.positions.row(v).transpose() - p).norm();
        if (allowed[static_cast<std::size_t>(v)] && dv < bd) {
          bd = dv;
          best = v;
        }
      }
      return std::make_pair(best, bd);
    };
    const auto [sv, sd] = nearest_allowed(ps);
    const auto [tv, td] = nearest_allowed(pt);
    if (r.status == PlanStatus::StartInvalid || r.status == PlanStatus::GoalInvalid) {
      EXPECT_GT(r.status == PlanStatus::StartInvalid ? sd : td, c.snap_tolerance) << trial;
      continue;
    }
    EXPECT_TRUE(allowed[static_cast<std::size_t>(r.start_vertex)]);
    EXPECT_TRUE(allowed[static_cast<std::size_t>(r.goal_vertex)]);
    // The nearest allowed vertex, or (reconnection) one within half a cell
    // diagonal farther.
    const double slack = 0.5 * std::sqrt(2.0) * g.resolution + 1e-9;
    EXPECT_LE(r.start_distance, sd + slack) << trial;
    EXPECT_LE(r.goal_distance, td + slack) << trial;
    if (r.start_distance > sd) {
      EXPECT_NE(r.start_vertex, sv);
    }
    if (r.start_vertex == sv && r.goal_vertex == tv) {
      EXPECT_DOUBLE_EQ(r.start_distance, sd);
      EXPECT_DOUBLE_EQ(r.goal_distance, td);
    }
    ++compared;
  }
  EXPECT_GT(compared, 30);

  // No allowed vertex within snap_tolerance: a status naming the endpoint.
  const auto g = random_graph(rng, 8, true);
  std::vector<std::uint8_t> none(static_cast<std::size_t>(g.num_vertices()), 0);
  const Eigen::Vector3d p = g.positions.row(0).transpose(), q = g.positions.row(g.num_vertices() - 1).transpose();
  const auto r = plan_graph_restricted(g, none, p, q, std::nullopt, std::nullopt, "heading_astar", {});
  EXPECT_EQ(r.status, PlanStatus::StartInvalid);
  EXPECT_NE(r.message.find("start"), std::string::npos) << r.message;
  none[static_cast<std::size_t>(g.num_vertices() - 1)] = 0;
  none[0] = 1;
  const auto r2 = plan_graph_restricted(g, none, p, q, std::nullopt, std::nullopt, "heading_astar", {});
  EXPECT_EQ(r2.status, PlanStatus::GoalInvalid) << r2.message;
}

TEST(PlanGraphRestricted, AMaskOfTheWrongSizeThrowsNamingAllowed) {
  std::mt19937 rng(14);
  const auto g = random_graph(rng, 8, true);
  const Eigen::Vector3d p = g.positions.row(0).transpose();
  for (std::size_t n : {std::size_t{0}, static_cast<std::size_t>(g.num_vertices()) - 1,
                        static_cast<std::size_t>(g.num_vertices()) + 1}) {
    const std::vector<std::uint8_t> bad(n, 1);
    try {
      plan_graph_restricted(g, bad, p, p, std::nullopt, std::nullopt, "heading_astar", {});
      ADD_FAILURE() << "no exception for size " << n;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("allowed"), std::string::npos) << e.what();
    }
  }
  const std::vector<std::uint8_t> ok(static_cast<std::size_t>(g.num_vertices()), 1);
  EXPECT_THROW(plan_graph_restricted(g, ok, p, p, std::nullopt, std::nullopt, "rrt", {}), std::invalid_argument);
  EXPECT_THROW(plan_graph_restricted(g, ok, {NAN, 0.0, 0.0}, p, std::nullopt, std::nullopt, "astar", {}),
               std::invalid_argument);
}

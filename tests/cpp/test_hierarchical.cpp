// Hierarchical planning (hierarchical.hpp): the coarse graph against its
// definition, the hierarchical query against the flat search on the same
// graph (cost within 2 %, never below the optimum, valid under
// evaluate_path), the fallback, determinism and bad input.
#include "mmnav/hierarchical.hpp"

#include "mmnav/graph.hpp"
#include "mmnav/path_cost.hpp"
#include "mmnav/plan.hpp"

#include "support.hpp"

#include <gtest/gtest.h>

#include <random>
#include <set>
#include <stdexcept>

using namespace mmnav;
using mmnav_test::add_wall;
using mmnav_test::Mask;
using mmnav_test::to_points;

namespace {

RobotProfile small_robot() {
  RobotProfile r;
  r.length = 0.3;
  r.width = 0.15;
  r.height = 0.5;
  r.max_step = 0.12;
  return r;
}

/// A w x w m field at 0.1 m of gentle hills with `boxes` random square
/// obstacles (0.3-1.5 m) as obstacle cells.
TraversabilityGraph obstacle_field(int seed, double w, int boxes) {
  std::mt19937 rng(seed);
  const int n = static_cast<int>(w / 0.1);
  Eigen::MatrixXd z(n, n);
  for (int iy = 0; iy < n; ++iy)
    for (int ix = 0; ix < n; ++ix) z(iy, ix) = 0.3 * std::sin(ix * 0.1 / 4.0) * std::cos(iy * 0.1 / 5.0);
  Mask obs = Mask::Zero(n, n);
  std::uniform_real_distribution<double> pos(1.0, w - 1.0), size(0.3, 1.5);
  for (int b = 0; b < boxes; ++b) {
    const double cx = pos(rng), cy = pos(rng), s = size(rng);
    for (int iy = std::max(0, int((cy - s / 2) / 0.1)); iy < std::min(n, int((cy + s / 2) / 0.1)); ++iy)
      for (int ix = std::max(0, int((cx - s / 2) / 0.1)); ix < std::min(n, int((cx + s / 2) / 0.1)); ++ix)
        obs(iy, ix) = 1;
  }
  return build_graph(heightmap_to_map(z, obs, 0.1, 0.0, 0.0, Points3(0, 3)), small_robot());
}

/// A 24 x 24 m maze: walls across x at y = 4, 8, ..., 20, each with one 1 m
/// gap at alternating ends, so a query from the bottom to the top snakes.
TraversabilityGraph maze() {
  std::vector<Eigen::Vector3d> pts;
  for (int i = 1; i <= 5; ++i) {
    const double y = 4.0 * i;
    if (i % 2 == 1)
      add_wall(pts, 0.0, y, 22.5, y);
    else
      add_wall(pts, 1.5, y, 24.0, y);
  }
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(240, 240);
  return build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), small_robot());
}

PlannerConfig mode(const std::string& hierarchical, int block = 8, int corridor = 2) {
  PlannerConfig c;
  c.hierarchical = hierarchical;
  c.hierarchical_block = block;
  c.hierarchical_corridor = corridor;
  c.smoothing = "none";
  return c;
}

Eigen::Vector3d random_vertex(const TraversabilityGraph& g, std::mt19937& rng) {
  std::uniform_int_distribution<int> u(0, g.num_vertices() - 1);
  return g.positions.row(u(rng)).transpose();
}

/// Plans `queries` random queries both ways and checks the hierarchical
/// result against the flat one; returns how many fell back.
int compare_with_flat(const TraversabilityGraph& g, int queries, int seed, int block, int corridor) {
  const CoarseGraph cg = build_coarse_graph(g, block);
  std::mt19937 rng(seed);
  int fallbacks = 0, found = 0;
  for (int q = 0; q < queries; ++q) {
    const Eigen::Vector3d s = random_vertex(g, rng), t = random_vertex(g, rng);
    std::uniform_real_distribution<double> ang(-M_PI, M_PI);
    const double hs = ang(rng), ht = ang(rng);
    const PlanResult flat = plan(g, s, t, hs, ht, "heading_astar", mode("off"));
    const PlanResult hier = plan(g, s, t, hs, ht, "heading_astar", mode("on", block, corridor), {}, &cg);
    EXPECT_FALSE(flat.hierarchical);
    EXPECT_TRUE(hier.hierarchical);
    EXPECT_EQ(to_string(hier.status), to_string(flat.status)) << "query " << q;
    fallbacks += hier.hierarchical_fallback;
    if (!flat.found() || !hier.found()) continue;
    ++found;
    EXPECT_LE(hier.cost, 1.02 * flat.cost + 1e-9) << "query " << q;
    EXPECT_GE(hier.cost, flat.cost - 1e-9 * (1 + flat.cost)) << "query " << q;  // flat is the optimum
    const PathCost pc = evaluate_path(g, hier.path, hier.headings, mode("on"), ht);
    EXPECT_TRUE(pc.collision_free) << "query " << q << ": " << pc.message;
    EXPECT_NEAR(pc.total, hier.cost, 1e-6 * (1 + hier.cost)) << "query " << q;
    EXPECT_GT(hier.corridor_vertices, 0);
    EXPECT_LE(hier.corridor_vertices, g.num_vertices());
  }
  EXPECT_GT(found, queries / 2);
  return fallbacks;
}

}  // namespace

TEST(CoarseGraph, MatchesItsDefinitionOnAnObstacleField) {
  const TraversabilityGraph g = obstacle_field(3, 12.0, 25);
  const int k = 8;
  const CoarseGraph cg = build_coarse_graph(g, k);
  ASSERT_TRUE(cg.matches(g));
  const int V = g.num_vertices(), D = g.num_dirs;
  auto block = [&](int v) {
    const int c = g.vertex_cell[v];
    return ((c / g.nx) / k) * cg.nbx + (c % g.nx) / k;
  };
  // Every fine vertex has a coarse vertex of its own block.
  std::vector<int> count(cg.num_vertices(), 0);
  for (int v = 0; v < V; ++v) {
    const int a = cg.fine_to_coarse[v];
    ASSERT_GE(a, 0);
    ASSERT_LT(a, cg.num_vertices());
    EXPECT_EQ(cg.vertex_block[a], block(v));
    ++count[a];
  }
  for (int a = 0; a < cg.num_vertices(); ++a) EXPECT_GT(count[a], 0);
  // Fine edges inside a block join vertices of one coarse vertex, and a
  // flood fill over them reaches every vertex of it (components).
  for (int v = 0; v < V; ++v)
    for (int d = 0; d < D; ++d) {
      const int n = g.neighbors[v * D + d];
      if (n >= 0 && block(n) == block(v)) EXPECT_EQ(cg.fine_to_coarse[n], cg.fine_to_coarse[v]);
    }
  std::vector<char> seen(V, 0);
  for (int a = 0; a < cg.num_vertices(); ++a) {
    int root = -1;
    for (int v = 0; v < V && root < 0; ++v)
      if (cg.fine_to_coarse[v] == a) root = v;
    std::vector<int> stack = {root};
    seen[root] = 1;
    int reached = 0;
    while (!stack.empty()) {
      const int v = stack.back();
      stack.pop_back();
      ++reached;
      for (int u = 0; u < V; ++u)  // undirected: edges either way
        if (!seen[u] && block(u) == block(v)) {
          bool joined = false;
          for (int d = 0; d < D && !joined; ++d) joined = g.neighbors[v * D + d] == u || g.neighbors[u * D + d] == v;
          if (joined) {
            seen[u] = 1;
            stack.push_back(u);
          }
        }
    }
    EXPECT_EQ(reached, count[a]) << "coarse vertex " << a;
  }
  // Coarse edges are exactly the projections of the fine edges between blocks.
  std::set<std::pair<int, int>> expected, got;
  for (int v = 0; v < V; ++v)
    for (int d = 0; d < D; ++d) {
      const int n = g.neighbors[v * D + d];
      if (n >= 0 && cg.fine_to_coarse[n] != cg.fine_to_coarse[v])
        expected.emplace(cg.fine_to_coarse[v], cg.fine_to_coarse[n]);
    }
  for (int a = 0; a < cg.num_vertices(); ++a)
    for (int e = cg.edge_start[a]; e < cg.edge_start[a + 1]; ++e) got.emplace(a, cg.edge_target[e]);
  EXPECT_EQ(got, expected);
}

TEST(CoarseGraph, AWallThroughABlockSplitsIt) {
  // A 4 x 4 m room in one block of 40 cells, a wall across it at x = 2 m:
  // the two sides are different coarse vertices, with no coarse edge from
  // one side to the other.
  std::vector<Eigen::Vector3d> pts;
  add_wall(pts, 2.0, 0.0, 2.0, 4.0);
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(40, 40);
  const TraversabilityGraph g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), small_robot());
  const CoarseGraph cg = build_coarse_graph(g, 40);
  ASSERT_GE(cg.num_vertices(), 2);
  const int left = cg.fine_to_coarse[g.nearest_vertex({1, 2, 0}, 0.2, nullptr)];
  const int right = cg.fine_to_coarse[g.nearest_vertex({3, 2, 0}, 0.2, nullptr)];
  EXPECT_NE(left, right);
  for (int a = 0; a < cg.num_vertices(); ++a)
    for (int e = cg.edge_start[a]; e < cg.edge_start[a + 1]; ++e)
      EXPECT_EQ(cg.centroid(a, 0) < 2.0, cg.centroid(cg.edge_target[e], 0) < 2.0);
  const PlanResult r = plan(g, {1, 2, 0}, {3, 2, 0}, std::nullopt, std::nullopt, "heading_astar", mode("on", 40));
  EXPECT_EQ(r.status, PlanStatus::NoPath);  // proven on the whole graph
  EXPECT_TRUE(r.hierarchical_fallback);
}

TEST(CoarseGraph, IsIndependentOfTheThreadCountAndDeterministic) {
  TraversabilityGraph g = obstacle_field(5, 15.0, 30);
  const CoarseGraph a = build_coarse_graph(g, 6);
  g.config.num_threads = 1;
  const CoarseGraph b = build_coarse_graph(g, 6);
  EXPECT_EQ(a.fine_to_coarse, b.fine_to_coarse);
  EXPECT_EQ(a.edge_start, b.edge_start);
  EXPECT_EQ(a.edge_target, b.edge_target);
  EXPECT_TRUE(a.centroid == b.centroid);
  EXPECT_TRUE(a.low_cost == b.low_cost);
}

TEST(Hierarchical, WithinTwoPercentOfFlatOnObstacleFields) {
  for (int seed : {1, 2}) compare_with_flat(obstacle_field(seed, 24.0, 60), 12, seed, 8, 3);
}

TEST(Hierarchical, WithinTwoPercentOfFlatInAMaze) {
  const TraversabilityGraph g = maze();
  compare_with_flat(g, 10, 7, 8, 3);
  // Bottom to top: the route snakes through all five gaps, and the corridor
  // around the coarse route holds it.
  const CoarseGraph cg = build_coarse_graph(g, 8);
  const PlanResult hier =
      plan(g, {12, 1, 0}, {12, 23, 0}, std::nullopt, std::nullopt, "heading_astar", mode("on", 8, 1), {}, &cg);
  const PlanResult flat = plan(g, {12, 1, 0}, {12, 23, 0}, std::nullopt, std::nullopt, "heading_astar", mode("off"));
  ASSERT_TRUE(flat.found());
  ASSERT_TRUE(hier.found());
  EXPECT_FALSE(hier.hierarchical_fallback);
  EXPECT_LE(hier.cost, 1.02 * flat.cost);
  EXPECT_LT(hier.corridor_vertices, g.num_vertices());
  EXPECT_LT(hier.expansions, flat.expansions);
}

TEST(Hierarchical, DeterministicForTheSameQuery) {
  const TraversabilityGraph g = obstacle_field(4, 20.0, 60);
  const CoarseGraph cg = build_coarse_graph(g, 8);
  const PlannerConfig c = mode("on", 8, 2);
  const PlanResult a = plan(g, {1, 1, 0}, {19, 18, 0}, 0.3, std::nullopt, "heading_astar", c, {}, &cg);
  const PlanResult b = plan(g, {1, 1, 0}, {19, 18, 0}, 0.3, std::nullopt, "heading_astar", c, {}, &cg);
  const PlanResult own = plan(g, {1, 1, 0}, {19, 18, 0}, 0.3, std::nullopt, "heading_astar", c);  // builds its own
  ASSERT_TRUE(a.found());
  EXPECT_TRUE(a.path == b.path);
  EXPECT_TRUE(a.path == own.path);
  EXPECT_EQ(a.cost, b.cost);
  EXPECT_EQ(a.expansions, own.expansions);
  EXPECT_EQ(a.corridor_vertices, own.corridor_vertices);
}

TEST(Hierarchical, AutoPlansLargeGraphsAndLongQueriesOnly) {
  const TraversabilityGraph g = obstacle_field(6, 20.0, 20);
  PlannerConfig c = mode("auto");
  const Eigen::Vector3d s(1, 1, 0), t(19, 19, 0);
  EXPECT_FALSE(uses_hierarchical(g, s, t, "heading_astar", c));  // default threshold: 1M vertices
  EXPECT_FALSE(plan(g, s, t, std::nullopt, std::nullopt, "heading_astar", c).hierarchical);
  c.hierarchical_min_vertices = g.num_vertices();
  c.hierarchical_min_distance = 20.0;
  EXPECT_TRUE(uses_hierarchical(g, s, t, "heading_astar", c));
  EXPECT_FALSE(uses_hierarchical(g, s, {5, 5, 0}, "heading_astar", c));  // too short
  EXPECT_FALSE(uses_hierarchical(g, s, t, "ompl:rrtconnect", c));
  EXPECT_TRUE(plan(g, s, t, std::nullopt, std::nullopt, "heading_astar", c).hierarchical);
  EXPECT_FALSE(uses_hierarchical(g, s, t, "heading_astar", mode("off")));
}

TEST(Hierarchical, BadInputThrows) {
  const TraversabilityGraph g = obstacle_field(8, 6.0, 3);
  EXPECT_THROW(build_coarse_graph(g, 0), std::invalid_argument);
  PlannerConfig c = mode("sometimes");
  try {
    plan(g, {1, 1, 0}, {5, 5, 0}, std::nullopt, std::nullopt, "heading_astar", c);
    ADD_FAILURE() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("planner.hierarchical"), std::string::npos) << e.what();
  }
  c = mode("on");
  c.hierarchical_block = 0;
  EXPECT_THROW(plan(g, {1, 1, 0}, {5, 5, 0}, std::nullopt, std::nullopt, "heading_astar", c), std::invalid_argument);
  c = mode("on");
  c.hierarchical_corridor = -1;
  EXPECT_THROW(plan(g, {1, 1, 0}, {5, 5, 0}, std::nullopt, std::nullopt, "heading_astar", c), std::invalid_argument);
  EXPECT_THROW(plan(g, {1, 1, 0}, {5, 5, 0}, std::nullopt, std::nullopt, "ompl:rrtconnect", mode("on")),
               std::invalid_argument);
  const CoarseGraph other = build_coarse_graph(obstacle_field(9, 7.0, 3), 8);
  EXPECT_THROW(plan(g, {1, 1, 0}, {5, 5, 0}, std::nullopt, std::nullopt, "heading_astar", mode("on"), {}, &other),
               std::invalid_argument);
  EXPECT_THROW(plan(g, {NAN, 1, 0}, {5, 5, 0}, std::nullopt, std::nullopt, "heading_astar", mode("on")),
               std::invalid_argument);
  // Expected outcomes stay statuses: an endpoint off the graph.
  const PlanResult off = plan(g, {50, 50, 0}, {5, 5, 0}, std::nullopt, std::nullopt, "heading_astar", mode("on"));
  EXPECT_EQ(off.status, PlanStatus::StartInvalid);
}

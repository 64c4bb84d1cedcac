// plan()'s smoothing of the graph searches' path (path_smoothing.hpp): the
// smoothed and the lattice path are both collision-free under
// evaluate_path, the smoothed one is never longer, keeps the endpoints and
// the search's optimum in lattice_cost, refuses a shortcut through an
// obstacle corner, respects a unicycle's turning radius, and is
// deterministic; surface_height() is exact on a plane.
#include "mmnav/graph.hpp"
#include "mmnav/heading_astar.hpp"
#include "mmnav/path_cost.hpp"
#include "mmnav/path_smoothing.hpp"
#include "mmnav/plan.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

using namespace mmnav;
using namespace mmnav_test;

namespace {

/// A flat 0.1 m heightmap of nx x ny cells with obstacle points `pts`.
TraversabilityGraph flat_graph(int nx, int ny, const std::vector<Eigen::Vector3d>& pts, const RobotProfile& robot) {
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(ny, nx);
  return build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), robot);
}

/// Outline points of the axis-aligned box [x0, x1] x [y0, y1] [m], 1 m high.
void add_box(std::vector<Eigen::Vector3d>& pts, double x0, double y0, double x1, double y1) {
  add_wall(pts, x0, y0, x1, y0);
  add_wall(pts, x1, y0, x1, y1);
  add_wall(pts, x1, y1, x0, y1);
  add_wall(pts, x0, y1, x0, y0);
}

double length(const Points3& p) {
  double s = 0;
  for (Eigen::Index i = 1; i < p.rows(); ++i) s += (p.row(i) - p.row(i - 1)).norm();
  return s;
}

/// The properties every smoothed result must have, against its own lattice path.
void expect_smoothing_properties(const TraversabilityGraph& g, const PlanResult& r, const PlannerConfig& c,
                                 std::optional<double> goal_heading, const std::string& what) {
  ASSERT_GT(r.path.rows(), 0) << what;
  const PathCost s = evaluate_path(g, r.path, r.headings, c, goal_heading);
  const PathCost l = evaluate_path(g, r.lattice_path, r.lattice_headings, c, goal_heading);
  EXPECT_TRUE(s.collision_free) << what << ": " << s.message;
  EXPECT_TRUE(l.collision_free) << what << ": " << l.message;
  EXPECT_LE(s.length, l.length + 1e-9) << what;
  EXPECT_EQ(r.path.row(0), r.lattice_path.row(0)) << what;
  EXPECT_EQ(r.path.row(r.path.rows() - 1), r.lattice_path.row(r.lattice_path.rows() - 1)) << what;
  EXPECT_NEAR(r.cost, s.total, 1e-9 * (1 + s.total)) << what;
  EXPECT_NEAR(r.cost, r.cost_base + r.cost_heading + r.cost_slope, 1e-9 * (1 + r.cost)) << what;
  EXPECT_LE(s.total_turning, l.total_turning + 1e-9) << what;
  for (Eigen::Index i = 0; i < r.headings.size(); ++i) {
    EXPECT_TRUE(r.headings[i] > -M_PI && r.headings[i] <= M_PI) << what << " heading " << i;
    EXPECT_EQ(r.vertices[i], s.vertices[i]) << what;
  }
  EXPECT_EQ(r.headings[0], r.lattice_headings[0]) << what;
}

}  // namespace

TEST(Smoothing, RandomBoxWorldsKeepEveryPropertyAndTheSearchOptimum) {
  const RobotProfile robot = RobotProfile::builtin("artaban");
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int smoothed = 0, shorter = 0;
  for (int trial = 0; trial < 12; ++trial) {
    std::vector<Eigen::Vector3d> pts;
    for (int b = 0; b < 6; ++b) {
      const double x = 1.5 + 5.0 * U(rng), y = 1.5 + 5.0 * U(rng), w = 0.3 + 0.8 * U(rng), h = 0.3 + 0.8 * U(rng);
      add_box(pts, x, y, x + w, y + h);
    }
    const auto g = flat_graph(90, 90, pts, robot);
    const Eigen::Vector3d s(0.65, 0.65 + 7.5 * U(rng), 0.0), t(8.35, 0.65 + 7.5 * U(rng), 0.0);
    const std::optional<double> gh = trial % 2 ? std::optional<double>(0.0) : std::nullopt;
    for (const char* alg : {"heading_astar", "astar"}) {
      PlannerConfig c;
      const auto r = plan(g, s, t, 0.0, gh, alg, c);
      const auto lattice = plan_graph(g, s, t, 0.0, gh, alg, c);
      ASSERT_EQ(r.status, lattice.status) << trial;
      if (!r.found()) continue;
      const std::string what = std::string(alg) + " trial " + std::to_string(trial);
      expect_smoothing_properties(g, r, c, gh, what);
      EXPECT_EQ(r.lattice_path, lattice.path) << what;
      EXPECT_EQ(r.lattice_headings, lattice.headings) << what;
      EXPECT_EQ(r.lattice_vertices, lattice.vertices) << what;
      EXPECT_EQ(r.lattice_cost, lattice.cost) << what;
      smoothed += r.smoothing != "none";
      shorter += length(r.path) < length(r.lattice_path) - 1e-6;
      const auto again = plan(g, s, t, 0.0, gh, alg, c);
      EXPECT_EQ(again.path, r.path) << what;  // deterministic
      EXPECT_EQ(again.headings, r.headings) << what;
    }
  }
  EXPECT_GT(smoothed, 12);
  EXPECT_GT(shorter, 12);
}

TEST(Smoothing, AShortcutThroughAnObstacleCornerIsRefused) {
  // A box whose corner (4, 4) lies on the straight line from start to goal:
  // the lattice path goes around it, the line of sight cuts through it.
  const RobotProfile robot = RobotProfile::builtin("artaban");
  std::vector<Eigen::Vector3d> pts;
  add_box(pts, 2.5, 4.0, 4.0, 7.0);
  const auto g = flat_graph(80, 80, pts, robot);
  const Eigen::Vector3d s(2.05, 2.05, 0.0), t(6.05, 6.05, 0.0);
  PlannerConfig c;
  Points3 direct(2, 3);
  direct << s.transpose(), t.transpose();
  const double d = std::atan2(t.y() - s.y(), t.x() - s.x());
  EXPECT_FALSE(evaluate_path(g, direct, Eigen::Vector2d(d, d), c).collision_free);
  for (const char* mode : {"shortcut", "arcs"}) {
    c.smoothing = mode;
    const auto r = plan(g, s, t, d, std::nullopt, "heading_astar", c);
    ASSERT_TRUE(r.found()) << r.message;
    EXPECT_NE(r.smoothing, "none") << mode;
    expect_smoothing_properties(g, r, c, std::nullopt, mode);
    // No waypoint's footprint centre comes near the corner the line of sight cuts.
    for (Eigen::Index i = 0; i < r.path.rows(); ++i)
      EXPECT_GT(std::hypot(r.path(i, 0) - 4.0, r.path(i, 1) - 4.0), robot.inscribed_radius()) << mode << " " << i;
  }
}

TEST(Smoothing, NoneKeepsTheLatticePathAndBadValuesAreRefused) {
  const RobotProfile robot = RobotProfile::builtin("artaban");
  std::vector<Eigen::Vector3d> pts;
  add_box(pts, 3.0, 0.0, 3.5, 4.0);
  const auto g = flat_graph(70, 70, pts, robot);
  PlannerConfig c;
  c.smoothing = "none";
  const auto r = plan(g, {1.05, 1.05, 0.0}, {6.05, 1.05, 0.0}, 0.0, std::nullopt, "heading_astar", c);
  ASSERT_TRUE(r.found()) << r.message;
  EXPECT_EQ(r.smoothing, "none");
  EXPECT_EQ(r.path, r.lattice_path);
  EXPECT_EQ(r.headings, r.lattice_headings);
  EXPECT_EQ(r.vertices, r.lattice_vertices);
  EXPECT_EQ(r.cost, r.lattice_cost);
  EXPECT_EQ(r.smoothing_time_s, 0.0);
  c.smoothing = "spline";
  try {
    plan(g, {1.05, 1.05, 0.0}, {6.05, 1.05, 0.0}, 0.0, std::nullopt, "heading_astar", c);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("planner.smoothing must be one of 'arcs', 'shortcut', 'none', got 'spline'"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(smooth_path(g, Points3::Zero(3, 3), Eigen::VectorXd::Zero(2)), std::invalid_argument);
}

TEST(Smoothing, AUnicycleKeepsItsTurningRadiusOnTheArcs) {
  RobotProfile robot = RobotProfile::builtin("artaban");
  robot.min_turning_radius = 0.6;
  std::vector<Eigen::Vector3d> pts;
  add_box(pts, 2.0, 2.0, 4.0, 4.0);
  const auto g = flat_graph(80, 80, pts, robot);
  PlannerConfig c;
  const auto r = plan(g, {1.05, 1.05, 0.0}, {6.05, 5.05, 0.0}, 0.0, std::nullopt, "heading_astar", c);
  ASSERT_TRUE(r.found()) << r.message;
  ASSERT_EQ(r.smoothing, "arcs");
  expect_smoothing_properties(g, r, c, std::nullopt, "unicycle");
  // A heading change between waypoints is either an arc step of radius >=
  // 0.6 m (chord 2 R sin(dpsi / 2)) or an in-place turn at a lattice vertex.
  auto on_lattice = [&](Eigen::Index i) {
    for (Eigen::Index k = 0; k < r.lattice_path.rows(); ++k)
      if ((r.lattice_path.row(k) - r.path.row(i)).norm() < 1e-12) return true;
    return false;
  };
  int arc_steps = 0;
  for (Eigen::Index i = 1; i < r.path.rows(); ++i) {
    const double dpsi = std::abs(wrap(r.headings[i] - r.headings[i - 1]));
    if (dpsi < 1e-9 || on_lattice(i - 1)) continue;
    const double chord = (r.path.row(i) - r.path.row(i - 1)).head<2>().norm();
    EXPECT_GE(chord / (2.0 * std::sin(0.5 * dpsi)), robot.min_turning_radius * (1 - 1e-6)) << i;
    ++arc_steps;
  }
  EXPECT_GT(arc_steps, 3);
}

TEST(Smoothing, SurfaceHeightIsExactOnAPlaneAndEqualsTheVertexAtItsCentre) {
  const int nx = 30, ny = 20;
  Eigen::MatrixXd z(ny, nx);
  auto plane = [](double x, double y) { return 0.2 + 0.12 * x - 0.05 * y; };
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) z(iy, ix) = plane((ix + 0.5) * 0.1, (iy + 0.5) * 0.1);
  RobotProfile robot = RobotProfile::builtin("artaban");
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3()), robot);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> X(0.2, 2.8), Y(0.2, 1.8);
  for (int k = 0; k < 200; ++k) {
    const double x = X(rng), y = Y(rng);
    EXPECT_NEAR(surface_height(g, x, y, plane(x, y) + 0.05), plane(x, y), 1e-9) << x << " " << y;
  }
  for (int v = 0; v < g.num_vertices(); v += 37)
    EXPECT_NEAR(surface_height(g, g.positions(v, 0), g.positions(v, 1), g.positions(v, 2)), g.positions(v, 2), 1e-12);
  EXPECT_EQ(surface_height(g, -5.0, -5.0, 1.25), 1.25);  // off the surface: the hint
}

TEST(Smoothing, AHardGoalHeadingIsStillMetOnArrival) {
  const RobotProfile robot = RobotProfile::builtin("artaban");
  RobotProfile unicycle = robot;
  unicycle.omnidirectional = false;
  std::vector<Eigen::Vector3d> pts;
  add_box(pts, 3.0, 1.5, 3.6, 3.5);
  for (const RobotProfile& rb : {robot, unicycle}) {
    const auto g = flat_graph(70, 60, pts, rb);
    PlannerConfig c;
    c.goal_heading_mode = "hard";
    c.goal_heading_tolerance = 0.05;
    for (double psi_g : {M_PI / 2, 0.0, -M_PI / 4}) {
      const auto r = plan(g, {1.05, 2.55, 0.0}, {5.55, 4.05, 0.0}, 0.0, psi_g, "heading_astar", c);
      ASSERT_TRUE(r.found()) << r.message;
      EXPECT_NE(r.smoothing, "none");
      EXPECT_LE(std::abs(wrap(r.headings[r.headings.size() - 1] - psi_g)), 0.05 + 1e-12) << psi_g;
      EXPECT_EQ(r.headings[r.headings.size() - 1], r.lattice_headings[r.lattice_headings.size() - 1]);
      expect_smoothing_properties(g, r, c, psi_g, "hard goal");
    }
  }
}

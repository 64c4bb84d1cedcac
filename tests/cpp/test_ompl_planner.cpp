// OMPL comparison planners and evaluate_path(): every returned path passes an
// independent dense footprint check (a point-in-oriented-box test written
// here, not FCL), Dubins paths respect the turning radius, budgets hold,
// evaluate_path() reproduces heading_astar's cost, and bad input throws.
#include "mmnav/graph.hpp"
#include "mmnav/plan.hpp"
#include "mmnav/ompl_planner.hpp"
#include "mmnav/path_cost.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <algorithm>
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
  r.length = 0.4;
  r.width = 0.2;
  r.height = 0.5;
  r.max_step = 0.12;
  r.unicycle = true;
  r.omnidirectional = omni;
  return r;
}

// 6 x 4 m room; a wall at x = 3 with a door of 2 * half_door [m] centred at y = 2.
TraversabilityGraph door_graph(const RobotProfile& robot, double half_door = 0.25) {
  std::vector<Eigen::Vector3d> pts;
  add_wall(pts, 3.0, 0.0, 3.0, 2.0 - half_door);
  add_wall(pts, 3.0, 2.0 + half_door, 3.0, 4.0);
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(40, 60);
  return build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), robot);
}

// Independent reference: does the L x W box at (x, y, yaw), z band
// [z + lo, z + hi], contain an obstacle point (obstacle margin 0)?
bool box_hits(const TraversabilityGraph& g, double x, double y, double z, double yaw) {
  const double lo = z + (g.config.obstacle_min_height < 0 ? g.robot.max_step : g.config.obstacle_min_height);
  const double hi = z + g.robot.height;
  const double c = std::cos(yaw), s = std::sin(yaw);
  for (Eigen::Index i = 0; i < g.obstacles.rows(); ++i) {
    const double pz = g.obstacles(i, 2);
    if (pz < lo || pz > hi) continue;
    const double dx = g.obstacles(i, 0) - x, dy = g.obstacles(i, 1) - y;
    const double bx = c * dx + s * dy, by = -s * dx + c * dy;
    if (std::abs(bx) <= 0.5 * g.robot.length && std::abs(by) <= 0.5 * g.robot.width) return true;
  }
  return false;
}

// Densely (resolution / 8) resamples the path, heading rotating uniformly
// along each segment, and checks every pose with box_hits.
void expect_path_clear(const TraversabilityGraph& g, const PlanResult& r) {
  ASSERT_EQ(r.path.rows(), r.headings.size());
  ASSERT_GE(r.path.rows(), 2);
  int bad = 0;
  for (Eigen::Index i = 1; i < r.path.rows(); ++i) {
    const Eigen::Vector3d a = r.path.row(i - 1).transpose(), b = r.path.row(i).transpose();
    const double dpsi = wrap(r.headings[i] - r.headings[i - 1]);
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / (g.resolution / 8))));
    for (int j = 0; j <= n; ++j) {
      const double t = static_cast<double>(j) / n;
      const Eigen::Vector3d p = a + t * (b - a);
      if (box_hits(g, p.x(), p.y(), p.z(), r.headings[i - 1] + t * dpsi)) ++bad;
    }
  }
  EXPECT_EQ(bad, 0) << r.algorithm << ": " << bad << " colliding poses";
}

// [s] the longest this process was kept off the CPU while spinning for
// 0.5 s: the scheduling delay any deadline check can suffer right now (the
// test machine is shared; on an idle one this is well under 1 ms).
double scheduler_gap() {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  auto prev = t0;
  double worst = 0.0;
  while (true) {
    const auto now = clock::now();
    worst = std::max(worst, std::chrono::duration<double>(now - prev).count());
    prev = now;
    if (now - t0 > std::chrono::milliseconds(500)) break;
  }
  return worst;
}

OmplConfig budget(double s, std::uint32_t seed = 1) {
  OmplConfig c;
  c.budget = s;
  c.seed = seed;
  return c;
}

}  // namespace

TEST(OmplPlanner, EveryPlannerThroughTheDoorIsCollisionFreeAndTimed) {
  const auto g = door_graph(small_robot(true));
  const Eigen::Vector3d s(1.0, 2.0, 0.0), t(5.0, 1.0, 0.0);
  int found = 0;
  for (const auto& name : ompl_algorithms()) {
    const auto r = plan_ompl(g, s, t, std::nullopt, std::nullopt, name, budget(0.4));
    if (!r.found()) {
      EXPECT_EQ(r.status, PlanStatus::Limit) << name << ": " << r.message;
      continue;
    }
    ++found;
    expect_path_clear(g, r);
    const PathCost pc = evaluate_path(g, r.path, r.headings);
    EXPECT_TRUE(pc.collision_free) << pc.message;
    EXPECT_NEAR(pc.total, r.cost, 1e-9 * (1 + pc.total));
    // The path runs from the start vertex to within the goal tolerance.
    EXPECT_LT((r.path.row(0).transpose() - g.positions.row(r.start_vertex).transpose()).norm(), 1e-9);
    EXPECT_LE(std::hypot(r.path(r.path.rows() - 1, 0) - g.positions(r.goal_vertex, 0),
                         r.path(r.path.rows() - 1, 1) - g.positions(r.goal_vertex, 1)),
              0.5 * g.resolution + 1e-9);
    // Waypoints at most ~one resolution apart (the density evaluate_path assumes).
    for (Eigen::Index i = 1; i < r.path.rows(); ++i)
      EXPECT_LE((r.path.row(i) - r.path.row(i - 1)).norm(), 1.6 * g.resolution) << name << " waypoint " << i;
    EXPECT_GT(r.time_to_first_solution, 0.0) << name;
    EXPECT_LE(r.time_to_first_solution, r.time_s) << name;
    // The path crosses the wall only through the door.
    for (Eigen::Index i = 1; i < r.path.rows(); ++i)
      if ((r.path(i - 1, 0) - 3.0) * (r.path(i, 0) - 3.0) <= 0) {
        EXPECT_NEAR(r.path(i, 1), 2.0, 0.25) << name;
      }
  }
  EXPECT_GE(found, 3) << "at least three of the four planners find the door in 0.4 s";
}

// BIT*'s informed sampler rejects every state whose heuristic solution cost
// is below the heuristic cost between the start and goal samples.  With a
// 1.5 m goal tolerance the door lies inside the ellipse around the
// start-goal segment where a cost-to-go reduced by the tolerance falls below
// that cost, so such a heuristic keeps BIT* from ever sampling near the door.
TEST(OmplPlanner, BitstarSamplesTheDoorInsideTheGoalToleranceEllipse) {
  const auto g = door_graph(small_robot(true));
  OmplConfig cfg = budget(1.0);
  cfg.goal_tolerance = 1.5;
  cfg.stop_at_first_solution = true;
  const auto r = plan_ompl(g, Eigen::Vector3d(1.0, 0.5, 0.0), Eigen::Vector3d(5.0, 0.5, 0.0), std::nullopt,
                           std::nullopt, "ompl:bitstar", cfg);
  ASSERT_TRUE(r.found()) << r.message;
  expect_path_clear(g, r);
}

TEST(OmplPlanner, BudgetsHonouredWithinTenPercent) {
  const auto g = door_graph(small_robot(true));
  // Warm-up: the first OMPL query of the process initialises OMPL.
  (void)plan_ompl(g, {1.0, 2.0, 0.0}, {5.0, 1.0, 0.0}, std::nullopt, std::nullopt, "ompl:rrtconnect", budget(0.1));
  // Anytime planners use the whole budget: the median of 3 queries within
  // 10% plus 20 ms (resampling and scoring the result) plus twice the
  // scheduling gap measured now (the median keeps one preempted query on a
  // shared machine from failing the test; a systematic overrun still does).
  for (const std::string name : {"ompl:rrtstar", "ompl:bitstar", "ompl:prmstar"})
    for (double b : {0.1, 0.3}) {
      const double slack = 0.02 + 2.0 * scheduler_gap();
      std::vector<double> t;
      for (std::uint32_t seed = 1; seed <= 3; ++seed)
        t.push_back(plan_ompl(g, {1.0, 2.0, 0.0}, {5.0, 1.0, 0.0}, std::nullopt, std::nullopt, name,
                              budget(b, seed)).time_s);
      std::sort(t.begin(), t.end());
      EXPECT_LE(t[1], 1.1 * b + slack) << name << " budget " << b << ", slack " << slack;
      EXPECT_GE(t[0], 0.9 * b) << name << " is anytime: it uses its budget";
    }
  // An unreachable goal (walled in): every planner stops at its budget with "limit".
  std::vector<Eigen::Vector3d> pts;
  add_wall(pts, 4.0, 0.5, 5.5, 0.5);
  add_wall(pts, 5.5, 0.5, 5.5, 2.0);
  add_wall(pts, 5.5, 2.0, 4.0, 2.0);
  add_wall(pts, 4.0, 2.0, 4.0, 0.5);
  const auto boxed = build_graph(heightmap_to_map(Eigen::MatrixXd::Zero(40, 60), Mask(), 0.1, 0.0, 0.0,
                                                  to_points(pts)), small_robot(true));
  for (const auto& name : ompl_algorithms()) {
    const double slack = 0.02 + 2.0 * scheduler_gap();
    std::vector<double> t;
    for (std::uint32_t seed = 1; seed <= 3; ++seed) {
      const auto r = plan_ompl(boxed, {1.0, 2.0, 0.0}, {4.75, 1.25, 0.0}, std::nullopt, std::nullopt, name,
                               budget(0.2, seed));
      EXPECT_EQ(r.status, PlanStatus::Limit) << name << ": " << r.message;
      t.push_back(r.time_s);
    }
    std::sort(t.begin(), t.end());
    EXPECT_LE(t[1], 1.1 * 0.2 + slack) << name << ", slack " << slack;
  }
}

TEST(OmplPlanner, DubinsPathsRespectTheTurningRadius) {
  RobotProfile r = small_robot(false);
  r.min_turning_radius = 0.6;
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(50, 50);
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3)), r);
  EXPECT_EQ(ompl_state_space(g, {}), "dubins");
  EXPECT_DOUBLE_EQ(ompl_turning_radius(g.robot, {}), 0.6);
  // RRT-Connect (RRT* with the asymmetric Dubins space rarely reaches the
  // goal within a short budget; docs/ompl.md).  Reeds-Shepp: same radius bound.
  for (const std::string space : {"dubins", "reeds_shepp"}) {
    const std::string name = "ompl:rrtconnect";
    OmplConfig oc = budget(0.3, 7);
    oc.state_space = space;
    // Start facing +x, goal behind-left: the path must turn through ~pi.
    const auto res = plan_ompl(g, {2.5, 1.5, 0.0}, {1.0, 3.5, 0.0}, 0.0, M_PI, name, oc);
    ASSERT_TRUE(res.found()) << space << ": " << res.message;
    double turned = 0.0;
    for (Eigen::Index i = 1; i < res.path.rows(); ++i) {
      const double ds = std::hypot(res.path(i, 0) - res.path(i - 1, 0), res.path(i, 1) - res.path(i - 1, 1));
      const double dpsi = std::abs(wrap(res.headings[i] - res.headings[i - 1]));
      turned += dpsi;
      // Along an arc of radius rho, a chord ds subtends dpsi = 2 asin(ds / 2 rho)
      // <= (ds / rho)(1 + 5%) for ds <= rho / 2; allow 1e-6 rad of rounding.
      // (Reeds-Shepp paths reverse at cusps, where the chord is shorter than
      // the arc, so the chord bound applies to Dubins only.)
      if (space == "dubins") {
        EXPECT_LE(dpsi, 1.05 * ds / 0.6 + 1e-6) << space << " waypoint " << i;
      }
      // Dubins is forward only: the motion points along the heading.
      if (space == "dubins" && ds > 1e-6) {
        const double dir = std::atan2(res.path(i, 1) - res.path(i - 1, 1), res.path(i, 0) - res.path(i - 1, 0));
        EXPECT_LT(std::abs(wrap(dir - 0.5 * (res.headings[i] + res.headings[i - 1] +
                                             (std::abs(res.headings[i] - res.headings[i - 1]) > M_PI ? 2 * M_PI : 0)))),
                  0.5 * M_PI)
            << name << " waypoint " << i;
      }
    }
    EXPECT_GT(turned, 0.8 * M_PI) << space;
    EXPECT_TRUE(evaluate_path(g, res.path, res.headings).collision_free) << space;
  }
  // Derived radius: max_speed / max_yaw_rate when min_turning_radius = 0.
  RobotProfile q = small_robot(false);
  q.max_speed = 0.8;
  q.max_yaw_rate = 2.0;
  EXPECT_DOUBLE_EQ(ompl_turning_radius(q, {}), 0.4);
  OmplConfig c;
  c.turning_radius = 1.25;
  EXPECT_DOUBLE_EQ(ompl_turning_radius(q, c), 1.25);
}

TEST(OmplPlanner, SameSeedSameRrtConnectPath) {
  const auto g = door_graph(small_robot(true));
  const auto a = plan_ompl(g, {1.0, 2.0, 0.0}, {5.0, 1.0, 0.0}, std::nullopt, std::nullopt, "ompl:rrtconnect",
                           budget(0.5, 42));
  const auto b = plan_ompl(g, {1.0, 2.0, 0.0}, {5.0, 1.0, 0.0}, std::nullopt, std::nullopt, "ompl:rrtconnect",
                           budget(0.5, 42));
  ASSERT_TRUE(a.found() && b.found()) << a.message << " / " << b.message;
  ASSERT_EQ(a.path.rows(), b.path.rows());
  EXPECT_EQ((a.path - b.path).cwiseAbs().maxCoeff(), 0.0);
  const auto c = plan_ompl(g, {1.0, 2.0, 0.0}, {5.0, 1.0, 0.0}, std::nullopt, std::nullopt, "ompl:rrtconnect",
                           budget(0.5, 43));
  ASSERT_TRUE(c.found());
  EXPECT_TRUE(c.path.rows() != a.path.rows() || (c.path - a.path).cwiseAbs().maxCoeff() > 0.0)
      << "another seed gives another tree";
}

TEST(OmplPlanner, AerialXyzThroughAWindow) {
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
  EXPECT_EQ(ompl_state_space(g, {}), "xyz");
  const auto r = plan_ompl(g, {0.6, 1.0, 0.8}, {3.4, 1.0, 0.8}, std::nullopt, std::nullopt, "ompl:rrtconnect",
                           budget(0.5));
  ASSERT_TRUE(r.found()) << r.message;
  EXPECT_GT(r.path.col(2).maxCoeff(), 1.5) << "through the window, above z = 1.5";
  const PathCost pc = evaluate_path(g, r.path, r.headings);
  EXPECT_TRUE(pc.on_graph && pc.collision_free) << pc.message;
  // Where the path crosses the wall plane it is inside the window.
  for (Eigen::Index i = 1; i < r.path.rows(); ++i)
    if ((r.path(i - 1, 0) - 2.0) * (r.path(i, 0) - 2.0) <= 0) {
      EXPECT_GT(r.path(i, 2), 1.5);
      EXPECT_LT(r.path(i, 2), 2.5);
    }
}

TEST(EvaluatePath, EqualsHeadingAstarCost) {
  const auto g = door_graph(small_robot(true));
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ux(0.3, 5.7), uy(0.3, 3.7), uh(-M_PI, M_PI);
  PlannerConfig pc;
  pc.terrain_weight = 0.7;
  int checked = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const Eigen::Vector3d s(ux(rng), uy(rng), 0.0), t(ux(rng), uy(rng), 0.0);
    std::optional<double> sh, gh;
    if (trial % 2) sh = uh(rng);
    if (trial % 3 == 0) gh = uh(rng);
    pc.goal_heading_mode = trial % 3 == 0 ? "soft" : "ignore";
    const auto r = plan(g, s, t, sh, gh, "heading_astar", pc);
    if (!r.found()) continue;
    const PathCost e = evaluate_path(g, r.path, r.headings, pc, gh);
    EXPECT_NEAR(e.total, r.cost, 1e-9 * (1 + r.cost)) << "trial " << trial;
    EXPECT_NEAR(e.base_cost, r.cost_base, 1e-9 * (1 + r.cost));
    EXPECT_NEAR(e.heading_cost, r.cost_heading, 1e-9 * (1 + r.cost));
    EXPECT_NEAR(e.slope_cost, r.cost_slope, 1e-9 * (1 + r.cost));
    for (Eigen::Index i = 0; i < r.vertices.size(); ++i) EXPECT_EQ(e.vertices[i], r.vertices[i]);
    ++checked;
  }
  EXPECT_GT(checked, 25);
}

TEST(EvaluatePath, SlopeTermOnARampMatchesTheAnalyticSlope) {
  // Planar ramp z = 0.2 x: theta = atan(0.2) everywhere.
  Eigen::MatrixXd z(20, 40);
  for (int iy = 0; iy < 20; ++iy)
    for (int ix = 0; ix < 40; ++ix) z(iy, ix) = 0.2 * (0.05 + 0.1 * ix);
  RobotProfile r = small_robot(true);
  r.max_step = 0.1;
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3)), r);
  PlannerConfig pc;
  pc.terrain_weight = 1.0;
  pc.uphill_bias = 0.5;
  // Straight uphill along y = 1.05, 10 steps of 0.1 m from x = 1.05.
  Points3 up(11, 3);
  Eigen::VectorXd h = Eigen::VectorXd::Zero(11);
  for (int i = 0; i <= 10; ++i) up.row(i) << 1.05 + 0.1 * i, 1.05, 0.2 * (1.05 + 0.1 * i);
  const PathCost e = evaluate_path(g, up, h, pc);
  const double theta = std::atan(0.2);
  EXPECT_NEAR(e.slope_cost, 10 * std::sin(theta) * 1.5, 1e-6);
  EXPECT_NEAR(e.length, 10 * 0.1 * std::hypot(1.0, 0.2), 1e-9);
  EXPECT_TRUE(e.collision_free) << e.message;
  Points3 down = up.colwise().reverse();
  const PathCost d = evaluate_path(g, down, Eigen::VectorXd::Constant(11, M_PI), pc);
  EXPECT_NEAR(d.slope_cost, 10 * std::sin(theta) * 0.5, 1e-6);
}

TEST(EvaluatePath, FlagsCollisionsAndLeavingTheGraph) {
  const auto g = door_graph(small_robot(true));
  // Straight through the wall at y = 1.
  Points3 p(2, 3);
  p << 2.0, 1.0, 0.0, 4.0, 1.0, 0.0;
  const PathCost a = evaluate_path(g, p, Eigen::VectorXd::Zero(2));
  EXPECT_FALSE(a.collision_free);
  EXPECT_EQ(a.first_invalid_segment, 1);
  EXPECT_FALSE(a.message.empty());
  // Through a 0.35 m door: the 0.2 m wide body fits facing +x, the 0.4 m
  // long body across it (heading pi/2) does not; the independent box test agrees.
  const auto narrow = door_graph(small_robot(true), 0.175);
  Points3 door(2, 3);
  door << 2.5, 2.0, 0.0, 3.5, 2.0, 0.0;
  for (double yaw : {0.0, M_PI / 2}) {
    const PathCost e = evaluate_path(narrow, door, Eigen::VectorXd::Constant(2, yaw));
    bool ref_hit = false;
    for (int j = 0; j <= 80; ++j) ref_hit |= box_hits(narrow, 2.5 + j / 80.0, 2.0, 0.0, yaw);
    EXPECT_EQ(e.collision_free, !ref_hit) << "yaw " << yaw;
    EXPECT_EQ(e.collision_free, yaw == 0.0) << "yaw " << yaw;
  }
  // Off the map.
  Points3 off(2, 3);
  off << 1.0, 1.0, 0.0, 1.0, -2.0, 0.0;
  const PathCost o = evaluate_path(g, off, Eigen::VectorXd::Zero(2));
  EXPECT_FALSE(o.on_graph);
  EXPECT_FALSE(o.collision_free);
  // Bad input.
  EXPECT_THROW(evaluate_path(g, p, Eigen::VectorXd::Zero(3)), std::invalid_argument);
  EXPECT_THROW(evaluate_path(g, Points3(0, 3), Eigen::VectorXd(0)), std::invalid_argument);
  Points3 nan = p;
  nan(1, 0) = NAN;
  EXPECT_THROW(evaluate_path(g, nan, Eigen::VectorXd::Zero(2)), std::invalid_argument);
}

TEST(OmplPlanner, BadInputThrowsAndExpectedOutcomesAreStatuses) {
  const auto g = door_graph(small_robot(true));
  auto message = [&](auto&& f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  const Eigen::Vector3d s(1.0, 2.0, 0.0), t(5.0, 1.0, 0.0);
  const auto unknown = message([&] { plan_ompl(g, s, t, std::nullopt, std::nullopt, "ompl:rrt", budget(0.1)); });
  EXPECT_NE(unknown.find("ompl:rrtstar"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("heading_astar"), std::string::npos) << unknown;
  const auto via_plan = message([&] { plan(g, s, t, std::nullopt, std::nullopt, "ompl:nope", {}); });
  EXPECT_NE(via_plan.find("ompl:bitstar"), std::string::npos) << via_plan;
  for (double b : {0.0, -1.0, std::nan("")}) {
    const auto m = message([&] { plan_ompl(g, s, t, std::nullopt, std::nullopt, "ompl:rrtstar", budget(b)); });
    EXPECT_NE(m.find("ompl.budget"), std::string::npos) << m;
  }
  PlannerConfig zero_limit;
  zero_limit.time_limit = 0.0;
  EXPECT_THROW(plan(g, s, t, std::nullopt, std::nullopt, "ompl:rrtstar", zero_limit), std::invalid_argument);
  OmplConfig bad_space;
  bad_space.state_space = "hilbert";
  const auto sp = message([&] { plan_ompl(g, s, t, std::nullopt, std::nullopt, "ompl:rrtstar", bad_space); });
  EXPECT_NE(sp.find("'se2'"), std::string::npos) << sp;
  OmplConfig xyz;
  xyz.state_space = "xyz";
  EXPECT_THROW(ompl_state_space(g, xyz), std::invalid_argument);
  // A unicycle-only robot whose radius cannot be derived.
  TraversabilityGraph broken = door_graph(small_robot(false));
  broken.robot.min_turning_radius = 0.0;
  broken.robot.max_yaw_rate = 0.0;
  const auto rad = message([&] { plan_ompl(broken, s, t, std::nullopt, std::nullopt, "ompl:rrtstar", budget(0.1)); });
  EXPECT_NE(rad.find("turning radius"), std::string::npos) << rad;
  EXPECT_NE(rad.find("robot.min_turning_radius"), std::string::npos) << rad;
  EXPECT_THROW(plan_ompl(g, {NAN, 0, 0}, t, std::nullopt, std::nullopt, "ompl:rrtstar", budget(0.1)),
               std::invalid_argument);
  // Statuses.
  const auto off = plan_ompl(g, {30.0, 2.0, 0.0}, t, std::nullopt, std::nullopt, "ompl:rrtstar", budget(0.1));
  EXPECT_EQ(off.status, PlanStatus::StartInvalid);
  const auto goal_off = plan_ompl(g, s, {5.0, 9.0, 0.0}, std::nullopt, std::nullopt, "ompl:rrtstar", budget(0.1));
  EXPECT_EQ(goal_off.status, PlanStatus::GoalInvalid);
  // Start heading into the wall: the 0.4 m body at (2.85, 1) facing +x hits x = 3.
  const auto into = plan_ompl(g, {2.85, 1.0, 0.0}, t, 0.0, std::nullopt, "ompl:rrtstar", budget(0.1));
  EXPECT_EQ(into.status, PlanStatus::StartInvalid) << into.message;
}

TEST(OmplPlanner, DispatchedThroughPlan) {
  const auto g = door_graph(small_robot(true));
  const auto names = planner_algorithms();
  for (const auto& n : ompl_algorithms()) EXPECT_NE(std::find(names.begin(), names.end(), n), names.end());
  PlannerConfig c;
  c.time_limit = 0.2;  // the OMPL budget when called through plan()
  // The budget is judged on the median of 3 runs, as in BudgetsHonouredWithinTenPercent:
  // one run alone overshot the bound by 2 ms under a parallel ctest.
  std::vector<double> t;
  for (int run = 0; run < 3; ++run) {
    const auto r = plan(g, {1.0, 2.0, 0.0}, {5.0, 1.0, 0.0}, std::nullopt, std::nullopt, "ompl:rrtstar", c);
    EXPECT_EQ(r.algorithm, "ompl:rrtstar");
    if (r.found()) expect_path_clear(g, r);
    t.push_back(r.time_s);
  }
  std::sort(t.begin(), t.end());
  EXPECT_LE(t[1], 1.1 * 0.2 + 0.02 + 2.0 * scheduler_gap());
}

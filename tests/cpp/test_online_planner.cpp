// OnlinePlanner from C++ alone: scans and poses in, plans out.  Properties:
// the patched graph equals build_graph on the same snapshot and replan()
// equals plan() on it, over random insert sequences; a patch recomputes
// only vertices near the changed cells; a box dropped on the path makes it
// "blocked" and the replan goes around; a removed obstacle is used; a goal
// off the map is goal_invalid; bad input is refused.
#include "mmnav/online_planner.hpp"
#include "mmnav/path_cost.hpp"
#include "mmnav/plan.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

using mmnav::GraphUpdateStats;
using mmnav::OnlinePlanner;
using mmnav::OnlinePlannerConfig;
using mmnav::PlanResult;
using mmnav::PlanStatus;
using mmnav::Points3;
using mmnav::ReplanReason;
using mmnav::RobotProfile;
using mmnav::TraversabilityGraph;

namespace {

struct Box {
  double x0, x1, y0, y1, h;
  bool contains(double x, double y) const { return x >= x0 && x <= x1 && y >= y0 && y <= y1; }
};

/// A floor [-6, 6] x [-4, 4] m at z = 0 with boxes standing on it; scans
/// are its surface points within a range of the sensor.
struct World {
  std::vector<Box> boxes;
  std::mt19937_64 rng;
  explicit World(unsigned seed) : rng(seed) {}
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }

  Points3 points(double sx, double sy, double range, double density) {
    std::vector<Eigen::Vector3d> p;
    auto near = [&](double x, double y) { return std::hypot(x - sx, y - sy) <= range; };
    const int n = static_cast<int>(12.0 * 8.0 * density);
    for (int i = 0; i < n; ++i) {
      const double x = uni(-6, 6), y = uni(-4, 4);
      if (!near(x, y) || std::any_of(boxes.begin(), boxes.end(), [&](const Box& b) { return b.contains(x, y); }))
        continue;
      p.emplace_back(x, y, 0.0);
    }
    for (const Box& b : boxes) {
      const int top = static_cast<int>((b.x1 - b.x0) * (b.y1 - b.y0) * density);
      for (int i = 0; i < top; ++i) {
        const double x = uni(b.x0, b.x1), y = uni(b.y0, b.y1);
        if (near(x, y)) p.emplace_back(x, y, b.h);
      }
      const double corners[5][2] = {{b.x0, b.y0}, {b.x1, b.y0}, {b.x1, b.y1}, {b.x0, b.y1}, {b.x0, b.y0}};
      for (int s = 0; s < 4; ++s) {
        const double ax = corners[s][0], ay = corners[s][1], bx = corners[s + 1][0], by = corners[s + 1][1];
        const int m = static_cast<int>(std::hypot(bx - ax, by - ay) * b.h * density);
        for (int i = 0; i < m; ++i) {
          const double t = uni(0, 1), x = ax + t * (bx - ax), y = ay + t * (by - ay);
          if (near(x, y)) p.emplace_back(x, y, uni(0, b.h));
        }
      }
    }
    Points3 out(static_cast<Eigen::Index>(p.size()), 3);
    for (std::size_t i = 0; i < p.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = p[i].transpose();
    return out;
  }
};

RobotProfile artaban() { return RobotProfile::builtin("artaban"); }

Eigen::Matrix4d pose_at(double x, double y, double z) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topRightCorner<3, 1>() << x, y, z;
  return T;
}

/// Every array of a is b's, up to rounding of the values computed from
/// cell centres (1e-12 relative).
void expect_same_graph(const TraversabilityGraph& a, const TraversabilityGraph& b) {
  ASSERT_EQ(a.num_vertices(), b.num_vertices());
  ASSERT_EQ(a.neighbors.size(), b.neighbors.size());
  EXPECT_EQ(a.nx, b.nx);
  EXPECT_EQ(a.ny, b.ny);
  EXPECT_TRUE(a.positions == b.positions);
  EXPECT_TRUE(a.vertex_cell == b.vertex_cell);
  EXPECT_TRUE(a.cell_start == b.cell_start);
  EXPECT_TRUE(a.neighbors == b.neighbors);
  EXPECT_TRUE(a.heading_mask == b.heading_mask);
  EXPECT_TRUE(a.arc_mask == b.arc_mask);
  EXPECT_TRUE(a.component == b.component);
  EXPECT_EQ(a.symmetric_edges, b.symmetric_edges);
  EXPECT_TRUE(a.obstacles == b.obstacles);
  EXPECT_TRUE(a.slope == b.slope);
  EXPECT_TRUE(a.normals == b.normals);
  int cost_diff = 0, clear_diff = 0;
  for (int v = 0; v < a.num_vertices(); ++v) {
    cost_diff += std::abs(a.cost[v] - b.cost[v]) > 1e-12 * (1.0 + std::abs(b.cost[v]));
    const bool both_inf = std::isinf(a.clearance[v]) && std::isinf(b.clearance[v]);
    clear_diff += !both_inf && !(std::abs(a.clearance[v] - b.clearance[v]) <= 1e-12 * (1.0 + std::abs(b.clearance[v])));
  }
  EXPECT_EQ(cost_diff, 0);
  EXPECT_EQ(clear_diff, 0);
  EXPECT_EQ(a.search_records.size(), b.search_records.size());
}

/// replan()'s result is plan() on a fresh build of the same snapshot: same
/// status, cost to 1e-9 relative, a collision-free path.
void expect_fresh_plan(OnlinePlanner& op, const PlanResult& r, const Eigen::Vector3d& start,
                       std::optional<double> start_heading) {
  const TraversabilityGraph fresh = mmnav::build_graph(op.snapshot(), op.robot(), op.graph_config());
  const PlanResult f =
      mmnav::plan(fresh, start, op.goal(), start_heading, op.goal_heading(), op.algorithm(), op.planner_config());
  ASSERT_EQ(r.status, f.status) << r.message << " / " << f.message;
  if (!f.found()) return;
  EXPECT_NEAR(r.cost, f.cost, 1e-9 * std::max(1.0, std::abs(f.cost)));
  const mmnav::PathCost pc = mmnav::evaluate_path(fresh, r.path, r.headings, op.planner_config(), op.goal_heading());
  EXPECT_TRUE(pc.collision_free) << pc.message;
}

bool path_enters(const PlanResult& r, const Box& b, double margin) {
  for (Eigen::Index i = 0; i < r.path.rows(); ++i)
    if (r.path(i, 0) >= b.x0 - margin && r.path(i, 0) <= b.x1 + margin && r.path(i, 1) >= b.y0 - margin &&
        r.path(i, 1) <= b.y1 + margin)
      return true;
  return false;
}

}  // namespace

TEST(OnlinePlanner, ReplanEqualsAFreshBuildAndPlanOnRandomInsertSequences) {
  int patched = 0;
  for (unsigned seed : {1u, 2u, 3u}) {
    World w(seed);
    for (int k = 0; k < 3; ++k) {
      const double x = w.uni(-3.5, 3.5), y = w.uni(-2.5, 2.5);
      w.boxes.push_back({x, x + w.uni(0.3, 1.0), y, y + w.uni(0.3, 1.0), w.uni(0.1, 0.8)});
    }
    OnlinePlanner op(artaban());
    op.insert_prior(w.points(0, 0, 100, 800));
    const Eigen::Vector3d start(-5.2, w.uni(-3, 3), 0.0);
    op.set_goal(Eigen::Vector3d(5.2, w.uni(-3, 3), 0.0), seed == 2 ? std::optional<double>(0.5) : std::nullopt);
    for (int step = 0; step < 5; ++step) {
      if (step > 0) {
        // The world changes: a box appears, or one is taken away.
        if (w.uni(0, 1) < 0.6 || w.boxes.empty()) {
          const double x = w.uni(-4, 4), y = w.uni(-3, 3);
          w.boxes.push_back({x, x + w.uni(0.3, 1.2), y, y + w.uni(0.3, 1.2), w.uni(0.1, 0.8)});
        } else {
          w.boxes.erase(w.boxes.begin() + static_cast<long>(w.uni(0, 0.999) * w.boxes.size()));
        }
        const double sx = w.uni(-4, 4), sy = w.uni(-2.5, 2.5);
        op.insert(w.points(sx, sy, 3.5, 400), pose_at(sx, sy, 1.0), 0.1 * step);
      }
      const PlanResult r = op.replan(start, step % 2 ? std::optional<double>(0.3) : std::nullopt);
      const GraphUpdateStats& st = op.last_update();
      patched += st.updated && !st.full_rebuild;
      expect_same_graph(op.graph(), mmnav::build_graph(op.snapshot(), op.robot(), op.graph_config()));
      expect_fresh_plan(op, r, start, step % 2 ? std::optional<double>(0.3) : std::nullopt);
    }
  }
  EXPECT_GT(patched, 6);  // most updates were patches, not rebuilds
}

// The reach of a change depends on the longest lattice move and the margin:
// the patch stays build_graph's at 16 and 32 headings with an obstacle
// margin, over random boxes appearing and disappearing.
TEST(OnlinePlanner, PatchEqualsAFreshBuildAtEveryHeadingCountWithAMargin) {
  int patched = 0;
  for (int headings : {16, 32}) {
    World w(100 + static_cast<unsigned>(headings));
    mmnav::GraphConfig gc;
    gc.headings = headings;
    gc.obstacle_margin = 0.05;
    OnlinePlanner op(artaban(), {}, gc);
    for (int k = 0; k < 3; ++k) {
      const double x = w.uni(-3.5, 3.5), y = w.uni(-2.5, 2.5);
      w.boxes.push_back({x, x + w.uni(0.3, 1.0), y, y + w.uni(0.3, 1.0), w.uni(0.1, 0.8)});
    }
    op.insert_prior(w.points(0, 0, 100, 800));
    op.update_graph();
    for (int step = 0; step < 4; ++step) {
      if (w.uni(0, 1) < 0.6 || w.boxes.empty()) {
        const double x = w.uni(-4, 4), y = w.uni(-3, 3);
        w.boxes.push_back({x, x + w.uni(0.3, 1.2), y, y + w.uni(0.3, 1.2), w.uni(0.1, 0.8)});
      } else {
        w.boxes.erase(w.boxes.begin() + static_cast<long>(w.uni(0, 0.999) * w.boxes.size()));
      }
      const double sx = w.uni(-4, 4), sy = w.uni(-2.5, 2.5);
      op.insert(w.points(sx, sy, 3.5, 400), pose_at(sx, sy, 1.0), 0.1 * step);
      const GraphUpdateStats st = op.update_graph();
      patched += st.updated && !st.full_rebuild;
      expect_same_graph(op.graph(), mmnav::build_graph(op.snapshot(), op.robot(), op.graph_config()));
    }
  }
  EXPECT_GT(patched, 4);
}

// A change of the floor's levels alone (a re-observed patch of floor a few
// centimetres higher, no obstacle) reaches only the support window and one
// move: fewer vertices are recomputed than the obstacle reach would take,
// and the graph still equals a fresh build.
TEST(OnlinePlanner, ALevelChangeAloneRecomputesLessThanAnObstacleChange) {
  World w(71);
  OnlinePlanner op(artaban());
  op.insert_prior(w.points(0, 0, 100, 800));
  op.update_graph();
  Points3 bump = w.points(1.0, 0.5, 0.35, 3000);
  bump.col(2).array() += 0.03;
  op.insert(bump, pose_at(1.0, 0.5, 1.0));
  const GraphUpdateStats st = op.update_graph();
  ASSERT_TRUE(st.updated);
  ASSERT_FALSE(st.full_rebuild);
  ASSERT_GT(st.num_cells_changed, 0);
  EXPECT_EQ(st.num_cells_obstacles_changed, 0);
  const TraversabilityGraph& g = op.graph();
  // Vertices of the changed box grown by a margin [m]: the obstacle halo,
  // or the level reach (support window, one move, one cell).
  auto in_box = [&](double m) {
    int n = 0;
    for (int v = 0; v < g.num_vertices(); ++v)
      n += g.positions(v, 0) >= st.changed_box[0] - m && g.positions(v, 0) <= st.changed_box[2] + m &&
           g.positions(v, 1) >= st.changed_box[1] - m && g.positions(v, 1) <= st.changed_box[3] + m;
    return n;
  };
  const double res = g.resolution;
  const double level_reach = (std::ceil(op.robot().circumscribed_radius() / res) + 2) * res;
  EXPECT_GT(st.num_vertices_recomputed, 0);
  EXPECT_LE(st.num_vertices_recomputed, in_box(level_reach + 1e-9));
  EXPECT_LT(st.num_vertices_recomputed, in_box(st.halo));
  expect_same_graph(g, mmnav::build_graph(op.snapshot(), op.robot(), op.graph_config()));
}

TEST(OnlinePlanner, APatchRecomputesOnlyVerticesNearTheChangedCells) {
  World w(11);
  OnlinePlanner op(artaban());
  op.insert_prior(w.points(0, 0, 100, 800));
  op.update_graph();
  const TraversabilityGraph before = op.graph();
  w.boxes.push_back({3.5, 4.3, 1.5, 2.3, 0.5});
  op.insert(w.points(4.0, 2.0, 1.5, 800), pose_at(4.0, 2.0, 1.0));
  const GraphUpdateStats st = op.update_graph();
  ASSERT_TRUE(st.updated);
  EXPECT_FALSE(st.full_rebuild);
  ASSERT_GT(st.num_cells_changed, 0);
  // The changed cells surround the new box and stay within the scan's reach.
  EXPECT_LE(st.changed_box[0], 3.5);
  EXPECT_GE(st.changed_box[2], 4.3);
  EXPECT_GE(st.changed_box[0], 4.0 - 1.5 - 0.2);
  EXPECT_LE(st.changed_box[3], 2.0 + 1.5 + 0.2);
  const TraversabilityGraph& after = op.graph();
  const double h = st.halo + after.resolution;
  auto in_halo = [&](double x, double y) {
    return x >= st.changed_box[0] - h && x <= st.changed_box[2] + h && y >= st.changed_box[1] - h &&
           y <= st.changed_box[3] + h;
  };
  int near = 0, far_same = 0, far = 0;
  for (int v = 0; v < after.num_vertices(); ++v) {
    if (in_halo(after.positions(v, 0), after.positions(v, 1))) {
      ++near;
      continue;
    }
    ++far;
    double d;
    const int u = before.nearest_vertex(after.positions.row(v).transpose(), 1e-9, &d);
    far_same += u >= 0 && before.cost[u] == after.cost[v] && before.heading_mask[u] == after.heading_mask[v] &&
                before.arc_mask[u] == after.arc_mask[v] && before.clearance[u] == after.clearance[v];
  }
  EXPECT_LE(st.num_vertices_recomputed, near);
  EXPECT_GT(far, after.num_vertices() / 2);
  EXPECT_EQ(far_same, far);
  expect_same_graph(after, mmnav::build_graph(op.snapshot(), op.robot(), op.graph_config()));
}

// A scan that extends the map towards -x and -y moves the grid origin; the
// graph is then rebuilt in full (copied clearances would carry the old cell
// centres' rounding), and it still equals a fresh build array by array.
TEST(OnlinePlanner, AMovedGridOriginGivesAFreshBuild) {
  World w(13);
  w.boxes.push_back({-3.0, -2.4, -1.5, -0.9, 0.5});
  OnlinePlanner op(artaban());
  op.insert_prior(w.points(2.0, 1.0, 3.0, 800));
  op.update_graph();
  const double x0 = op.snapshot().grid.x0, y0 = op.snapshot().grid.y0;
  op.insert(w.points(-2.0, -1.0, 3.0, 800), pose_at(-2.0, -1.0, 1.0));
  const GraphUpdateStats st = op.update_graph();
  ASSERT_TRUE(st.updated);
  ASSERT_LT(op.snapshot().grid.x0, x0);
  ASSERT_LT(op.snapshot().grid.y0, y0);
  EXPECT_TRUE(st.full_rebuild);
  expect_same_graph(op.graph(), mmnav::build_graph(op.snapshot(), op.robot(), op.graph_config()));
}

TEST(OnlinePlanner, ABoxDroppedOnThePathBlocksItAndTheReplanGoesAround) {
  World w(21);
  OnlinePlanner op(artaban());
  op.insert_prior(w.points(0, 0, 100, 800));
  const Eigen::Vector3d start(-5.0, 0.0, 0.0);
  op.set_goal(Eigen::Vector3d(5.0, 0.0, 0.0));
  EXPECT_EQ(op.needs_replan(start), ReplanReason::NewGoal);
  const PlanResult first = op.replan(start, 0.0);
  ASSERT_TRUE(first.found()) << first.message;
  EXPECT_EQ(op.needs_replan(start, 0.0), ReplanReason::None);
  const Box box{0.0, 0.8, -1.0, 1.0, 0.6};
  ASSERT_TRUE(path_enters(first, box, 0.0));
  w.boxes.push_back(box);
  op.insert(w.points(-1.0, 0.0, 3.0, 800), pose_at(-1.0, 0.0, 1.0));
  EXPECT_FALSE(op.path_blocked(2.0, start));  // the box is more than 2 m of path ahead
  EXPECT_TRUE(op.path_blocked(20.0, start));
  EXPECT_EQ(op.needs_replan(start, 0.0), ReplanReason::None);  // beyond the 3 m horizon
  EXPECT_EQ(op.needs_replan(Eigen::Vector3d(-2.0, 0.0, 0.0), 0.0), ReplanReason::Blocked);
  const PlanResult second = op.replan(start, 0.0);
  ASSERT_TRUE(second.found()) << second.message;
  EXPECT_FALSE(path_enters(second, box, 0.1));
  EXPECT_GT(second.cost, first.cost);
  EXPECT_FALSE(op.path_blocked(100.0, start));
  EXPECT_EQ(op.needs_replan(start, 0.0), ReplanReason::None);
  expect_fresh_plan(op, second, start, 0.0);
}

TEST(OnlinePlanner, ARemovedObstacleIsUsed) {
  World w(31);
  const Box wall{-0.3, 0.3, -2.5, 2.5, 0.6};  // the straight line crosses it
  w.boxes.push_back(wall);
  OnlinePlanner op(artaban());
  op.insert_prior(w.points(0, 0, 100, 800));
  const Eigen::Vector3d start(-4.0, 0.0, 0.0);
  op.set_goal(Eigen::Vector3d(4.0, 0.0, 0.0));
  const PlanResult around = op.replan(start);
  ASSERT_TRUE(around.found()) << around.message;
  EXPECT_FALSE(path_enters(around, wall, 0.0));
  w.boxes.clear();  // the wall is taken away; rays from above see the floor through it
  op.insert(w.points(0.0, 0.0, 3.5, 800), pose_at(0.0, 0.0, 1.5));
  const PlanResult through = op.replan(start);
  ASSERT_TRUE(through.found()) << through.message;
  EXPECT_TRUE(path_enters(through, wall, 0.0));
  EXPECT_LT(through.cost, around.cost);
  expect_fresh_plan(op, through, start, std::nullopt);
}

TEST(OnlinePlanner, AGoalOutsideTheMappedAreaIsGoalInvalid) {
  World w(41);
  OnlinePlanner op(artaban());
  op.set_goal(Eigen::Vector3d(3.0, 0.0, 0.0));
  // Nothing mapped yet: a status, not an exception.
  const PlanResult empty = op.replan(Eigen::Vector3d(-3.0, 0.0, 0.0));
  EXPECT_EQ(empty.status, PlanStatus::StartInvalid);
  EXPECT_NE(empty.message.find("empty"), std::string::npos) << empty.message;
  op.insert(w.points(0, 0, 100, 800), pose_at(0.0, 0.0, 1.0));
  op.set_goal(Eigen::Vector3d(40.0, 0.0, 0.0));
  const PlanResult r = op.replan(Eigen::Vector3d(-3.0, 0.0, 0.0));
  EXPECT_EQ(r.status, PlanStatus::GoalInvalid);
  EXPECT_NE(r.message.find("goal"), std::string::npos) << r.message;
  EXPECT_EQ(r.path.rows(), 0);
  EXPECT_FALSE(op.path_blocked(10.0));  // no plan to be blocked
  // No path to follow: every query asks for a replan.
  EXPECT_EQ(op.needs_replan(Eigen::Vector3d(-3.0, 0.0, 0.0)), ReplanReason::NewGoal);
  expect_fresh_plan(op, r, Eigen::Vector3d(-3.0, 0.0, 0.0), std::nullopt);
}

TEST(OnlinePlanner, StrayingAndANewGoalAskForAReplan) {
  World w(51);
  OnlinePlannerConfig cfg;
  cfg.stray_tolerance = 0.4;
  OnlinePlanner op(artaban(), {}, {}, {}, "heading_astar", cfg);
  op.insert_prior(w.points(0, 0, 100, 800));
  const Eigen::Vector3d start(-4.0, 0.0, 0.0);
  op.set_goal(Eigen::Vector3d(4.0, 0.0, 0.0));
  ASSERT_TRUE(op.replan(start).found());
  const int n = op.num_replans();
  EXPECT_TRUE(op.replan(start).found());  // nothing changed: the same plan, no search
  EXPECT_EQ(op.num_replans(), n);
  EXPECT_EQ(op.needs_replan(Eigen::Vector3d(0.0, 0.3, 0.0)), ReplanReason::None);
  EXPECT_EQ(op.needs_replan(Eigen::Vector3d(0.0, 1.0, 0.0)), ReplanReason::Strayed);
  op.set_goal(Eigen::Vector3d(4.0, 2.0, 0.0));
  EXPECT_EQ(op.needs_replan(start), ReplanReason::NewGoal);
  EXPECT_STREQ(mmnav::to_string(ReplanReason::Blocked), "blocked");
}

TEST(OnlinePlanner, DeterministicForTheSameScans) {
  auto run = [] {
    World w(61);
    w.boxes.push_back({1.0, 1.6, -0.5, 0.5, 0.4});
    OnlinePlanner op(artaban());
    op.insert_prior(w.points(0, 0, 100, 600));
    op.set_goal(Eigen::Vector3d(4.5, 1.0, 0.0));
    w.boxes.push_back({-1.5, -1.0, -1.0, 0.3, 0.5});
    op.insert(w.points(-1.0, 0.0, 3.0, 600), pose_at(-1.0, 0.0, 1.0));
    return op.replan(Eigen::Vector3d(-4.5, -1.0, 0.0), 0.0);
  };
  const PlanResult a = run(), b = run();
  ASSERT_TRUE(a.found());
  EXPECT_EQ(a.cost, b.cost);
  EXPECT_TRUE(a.path == b.path);
  EXPECT_TRUE(a.headings == b.headings);
}

TEST(OnlinePlanner, BadInputIsRefused) {
  EXPECT_THROW(OnlinePlanner(artaban(), {}, {}, {}, "no_such_planner"), std::invalid_argument);
  OnlinePlannerConfig bad;
  bad.stray_tolerance = 0.0;
  EXPECT_THROW(OnlinePlanner(artaban(), {}, {}, {}, "heading_astar", bad), std::invalid_argument);
  bad = {};
  bad.horizon = -1.0;
  EXPECT_THROW(OnlinePlanner(artaban(), {}, {}, {}, "heading_astar", bad), std::invalid_argument);
  mmnav::GraphConfig gc;
  gc.headings = 12;
  EXPECT_THROW(OnlinePlanner(artaban(), {}, gc), std::invalid_argument);
  OnlinePlanner op(artaban());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(op.replan(Eigen::Vector3d::Zero()), std::invalid_argument);  // no goal yet
  EXPECT_THROW(op.goal(), std::invalid_argument);
  EXPECT_THROW(op.set_goal(Eigen::Vector3d(nan, 0, 0)), std::invalid_argument);
  EXPECT_THROW(op.set_goal(Eigen::Vector3d::Zero(), nan), std::invalid_argument);
  op.set_goal(Eigen::Vector3d(1, 0, 0));
  EXPECT_THROW(op.replan(Eigen::Vector3d(nan, 0, 0)), std::invalid_argument);
  EXPECT_THROW(op.replan(Eigen::Vector3d::Zero(), nan), std::invalid_argument);
  EXPECT_THROW(op.path_blocked(-1.0), std::invalid_argument);
  EXPECT_THROW(op.path_blocked(nan), std::invalid_argument);
  EXPECT_THROW(op.path_blocked(1.0, Eigen::Vector3d(nan, 0, 0)), std::invalid_argument);
  EXPECT_THROW(op.needs_replan(Eigen::Vector3d(nan, 0, 0)), std::invalid_argument);
  EXPECT_THROW(op.needs_replan(Eigen::Vector3d::Zero(), nan), std::invalid_argument);
  Eigen::Matrix4d pose = pose_at(0, 0, 1);
  pose(0, 0) = nan;
  EXPECT_THROW(op.insert(Points3::Zero(3, 3), pose), std::invalid_argument);
  op.insert(Points3::Zero(3, 3), pose_at(0, 0, 1), 1.0);
  EXPECT_THROW(op.insert(Points3::Zero(3, 3), pose_at(0, 0, 1), 0.5), std::invalid_argument);  // stamp backwards
  // An empty scan changes nothing.
  const mmnav::InsertStats st = op.insert(Points3(0, 3), pose_at(0, 0, 1));
  EXPECT_EQ(st.num_points, 0u);
}

// CancelToken (cpp/include/mmnav/cancel.hpp): rate limit, owner-thread-only
// checks, latching, and exception safety; plan(), build_map() and
// build_graph() honour it.
#include "mmnav/cancel.hpp"
#include "mmnav/plan.hpp"
#include "mmnav/ompl_planner.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <chrono>
#include <stdexcept>
#include <thread>

using mmnav::CancelToken;
using mmnav::Cancelled;
using std::chrono::milliseconds;
using std::chrono::steady_clock;

TEST(CancelToken, EmptyCheckNeverCancels) {
  CancelToken token;
  EXPECT_FALSE(token.active());
  for (int i = 0; i < 1000; ++i) EXPECT_FALSE(token.cancelled());
  EXPECT_NO_THROW(token.throw_if_cancelled());
}

TEST(CancelToken, CheckRunsAtMostOncePerPeriod) {
  int calls = 0;
  CancelToken token([&] { return ++calls, false; }, milliseconds(10));
  const auto start = steady_clock::now();
  long long polls = 0;
  while (steady_clock::now() - start < milliseconds(55)) {
    EXPECT_FALSE(token.cancelled());
    ++polls;
  }
  const double elapsed_ms =
      std::chrono::duration<double, std::milli>(steady_clock::now() - start).count();
  EXPECT_GT(polls, 1000);
  EXPECT_GE(calls, 1);                                        // the first poll runs it at once
  EXPECT_LE(calls, static_cast<int>(elapsed_ms / 10.0) + 1);  // then once per 10 ms at most
}

TEST(CancelToken, CancelLatchesAndThrows) {
  int calls = 0;
  CancelToken token([&] { return ++calls >= 3; }, std::chrono::microseconds(0));
  EXPECT_FALSE(token.cancelled());
  EXPECT_FALSE(token.cancelled());
  EXPECT_THROW(token.throw_if_cancelled(), Cancelled);
  EXPECT_TRUE(token.cancelled());
  EXPECT_EQ(calls, 3);  // latched: the check is not asked again
}

TEST(CancelToken, OnlyTheOwnerThreadRunsTheCheckOthersSeeTheLatch) {
  std::atomic<int> calls{0};
  std::atomic<bool> stop{false};
  CancelToken token([&] { return ++calls, stop.load(); }, std::chrono::microseconds(0));
  bool worker_saw = true;
  std::thread worker([&] {
    for (int i = 0; i < 1000; ++i) worker_saw = worker_saw && !token.cancelled();
  });
  worker.join();
  EXPECT_TRUE(worker_saw);
  EXPECT_EQ(calls.load(), 0);  // the worker never ran the check
  stop = true;
  EXPECT_TRUE(token.cancelled());  // the owner runs it and latches
  bool latched = false;
  std::thread after([&] { latched = token.cancelled(); });
  after.join();
  EXPECT_TRUE(latched);
  EXPECT_EQ(calls.load(), 1);
}

TEST(CancelToken, CancelledAtRunsTheCheckOnlyEvery256thIterationAndReadsTheLatchOtherwise) {
  int calls = 0;
  bool stop = false;
  CancelToken token([&] { return ++calls, stop; }, std::chrono::microseconds(0));
  for (long long i = 1; i < 256; ++i) EXPECT_FALSE(token.cancelled_at(i));
  EXPECT_EQ(calls, 0);
  EXPECT_FALSE(token.cancelled_at(256));
  EXPECT_EQ(calls, 1);
  stop = true;
  EXPECT_FALSE(token.cancelled_at(257));  // not polled: the latch still says go on
  EXPECT_TRUE(token.cancelled_at(512));
  EXPECT_TRUE(token.cancelled_at(513));  // latched
  EXPECT_EQ(calls, 2);
}

TEST(CancelToken, ACheckThatThrowsCancelsInsteadOfEscaping) {
  CancelToken token([]() -> bool { throw std::runtime_error("check failed"); });
  bool result = false;
  EXPECT_NO_THROW(result = token.cancelled());
  EXPECT_TRUE(result);
  EXPECT_THROW(token.throw_if_cancelled(), Cancelled);
}

// ---------------------------------------------------------------- plan() honours it

namespace {

mmnav::TraversabilityGraph flat_graph(int n) {
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(n, n);
  const Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic> mask;
  mmnav::RobotProfile r;
  r.length = 0.3;
  r.width = 0.15;
  return mmnav::build_graph(mmnav::heightmap_to_map(z, mask, 0.1, 0.0, 0.0, mmnav::Points3(0, 3)), r);
}

}  // namespace

TEST(CancelPlan, ACancellingCheckStopsEverySearchAndTheNextQueryIsUnaffected) {
  const auto g = flat_graph(120);
  const Eigen::Vector3d s(0.05, 0.05, 0.0), t(11.85, 11.75, 0.0);
  for (const char* algorithm : {"heading_astar", "astar", "dijkstra"}) {
    const auto reference = mmnav::plan(g, s, t, std::nullopt, 1.0, algorithm);
    ASSERT_TRUE(reference.found()) << algorithm;
    int calls = 0;
    EXPECT_THROW(mmnav::plan(g, s, t, std::nullopt, 1.0, algorithm, {}, [&] { return ++calls >= 1; }),
                 mmnav::Cancelled)
        << algorithm;
    EXPECT_EQ(calls, 1);
    // The thread's search buffers were reset while unwinding: same answer as before.
    const auto again = mmnav::plan(g, s, t, std::nullopt, 1.0, algorithm);
    EXPECT_EQ(again.cost, reference.cost) << algorithm;
    EXPECT_EQ(again.vertices, reference.vertices) << algorithm;
    // A check that never cancels changes nothing.
    const auto polled = mmnav::plan(g, s, t, std::nullopt, 1.0, algorithm, {}, [] { return false; });
    EXPECT_EQ(polled.cost, reference.cost) << algorithm;
    EXPECT_EQ(polled.vertices, reference.vertices) << algorithm;
  }
}

TEST(CancelPlan, OmplPlannersStopWellWithinTheirBudgetWhenCancelled) {
  // Each OMPL planner with a 5 s budget, asked to stop after 50 ms: it must
  // throw Cancelled long before its budget (the check is polled through
  // OMPL's termination condition on this thread).  The goal is walled in, so
  // no planner can finish early by solving the query.
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(120, 120);
  Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic> wall =
      Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>::Zero(120, 120);
  wall.block(100, 100, 20, 20).setOnes();
  wall.block(105, 105, 10, 10).setZero();
  mmnav::RobotProfile r;
  r.length = 0.3;
  r.width = 0.15;
  const auto g = mmnav::build_graph(mmnav::heightmap_to_map(z, wall, 0.1, 0.0, 0.0, mmnav::Points3(0, 3)), r);
  const Eigen::Vector3d s(0.05, 0.05, 0.0), t(11.0, 11.0, 0.0);
  mmnav::PlannerConfig cfg;
  cfg.time_limit = 5.0;  // plan() hands it to OMPL as the budget
  for (const auto& algorithm : mmnav::ompl_algorithms()) {
    const auto t0 = std::chrono::steady_clock::now();
    auto after_50ms = [&] { return std::chrono::steady_clock::now() - t0 > std::chrono::milliseconds(50); };
    EXPECT_THROW(mmnav::plan(g, s, t, std::nullopt, std::nullopt, algorithm, cfg, after_50ms), mmnav::Cancelled)
        << algorithm;
    const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_LT(took, 2.0) << algorithm << " took " << took << " s";
  }
}

// ---------------------------------------------------------------- build_map() honours it

TEST(CancelBuildMap, ACancellingCheckStopsTheBuildAndAPassiveOneChangesNothing) {
  // 90,000 points (two chunks of normals) on a 10-degree ramp.
  const int side = 300;
  mmnav::Points3 pts(side * side, 3);
  for (int i = 0; i < side; ++i)
    for (int j = 0; j < side; ++j) pts.row(i * side + j) << 0.05 * i, 0.05 * j, 0.176 * 0.05 * i;
  const auto robot = mmnav::RobotProfile::builtin("artaban");
  mmnav::TraversabilityConfig cfg;
  cfg.voxel_size = 0.0;
  const auto reference = mmnav::build_map(pts, robot, cfg);
  // The check runs at the first poll and then at most every 2 ms: at least
  // twice in a build that takes well over 2 ms.
  for (int stop_after : {1, 2}) {
    int calls = 0;
    const mmnav::CancelCheck check = [&] { return ++calls >= stop_after; };
    EXPECT_THROW(mmnav::build_map(pts, robot, cfg, check), mmnav::Cancelled) << stop_after;
    EXPECT_EQ(calls, stop_after);
  }
  int calls = 0;
  const auto polled = mmnav::build_map(pts, robot, cfg, [&] { return ++calls, false; });
  EXPECT_GE(calls, 2);
  EXPECT_EQ(polled.points, reference.points);
  EXPECT_EQ(polled.labels, reference.labels);
  EXPECT_EQ(polled.normals, reference.normals);
  EXPECT_EQ(polled.grid.label, reference.grid.label);
}

// ---------------------------------------------------------------- build_graph() honours it

namespace {

// An 800 x 800 cell map at 0.1 m with 3000 random posts: the footprint loop
// (FCL boxes between the two radii) is most of the build, ~0.45 s here.
// Without its poll, a cancel a third of the way in took 0.26-0.34 s to be
// seen, against 0.15 s with it.
mmnav::TraversabilityMap posts_map() {
  const int n = 800;
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(n, n);
  Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic> posts =
      Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>::Zero(n, n);
  std::uint32_t s = 12345;
  for (int i = 0; i < 3000; ++i) {
    s = s * 1664525u + 1013904223u;
    const int x = static_cast<int>(s % n);
    s = s * 1664525u + 1013904223u;
    posts(static_cast<int>(s % n), x) = 1;
  }
  return mmnav::heightmap_to_map(z, posts, 0.1, 0.0, 0.0, mmnav::Points3(0, 3));
}

}  // namespace

TEST(CancelBuildGraph, ACancellingCheckStopsTheBuildAndAPassiveOneChangesNothing) {
  const auto map = posts_map();
  const auto robot = mmnav::RobotProfile::builtin("artaban");
  for (int threads : {1, 2}) {
    mmnav::GraphConfig cfg;
    cfg.num_threads = threads;
    const auto t0 = steady_clock::now();
    const auto reference = mmnav::build_graph(map, robot, cfg);
    const double full = std::chrono::duration<double>(steady_clock::now() - t0).count();
    ASSERT_GT(reference.num_vertices(), 400000);
    // Cancelled at the first poll: throws, having asked once.
    int calls = 0;
    EXPECT_THROW(mmnav::build_graph(map, robot, cfg, [&] { return ++calls >= 1; }), mmnav::Cancelled);
    EXPECT_EQ(calls, 1);
    // Cancelled a third of the way in, inside the parallel footprint loop:
    // it stops within 60 ms of that.
    const auto t1 = steady_clock::now();
    const auto third = std::chrono::duration<double>(full / 3);
    EXPECT_THROW(mmnav::build_graph(map, robot, cfg, [&] { return steady_clock::now() - t1 > third; }),
                 mmnav::Cancelled)
        << threads << " threads";
    const double took = std::chrono::duration<double>(steady_clock::now() - t1).count();
    EXPECT_LT(took, full / 3 + 0.06) << threads << " threads: full build " << full << " s";
    // A check that never cancels: polled, and the graph is the same.
    calls = 0;
    const auto polled = mmnav::build_graph(map, robot, cfg, [&] { return ++calls, false; });
    EXPECT_GE(calls, 2);
    EXPECT_EQ(polled.positions, reference.positions);
    EXPECT_EQ(polled.neighbors, reference.neighbors);
    EXPECT_EQ(polled.heading_mask, reference.heading_mask);
    EXPECT_EQ(polled.cost, reference.cost);
  }
  // The aerial builder too.
  auto drone = mmnav::RobotProfile::builtin("x3");
  mmnav::GraphConfig acfg;
  acfg.aerial_resolution = 0.2;
  int calls = 0;
  EXPECT_THROW(mmnav::build_graph(map, drone, acfg, [&] { return ++calls >= 1; }), mmnav::Cancelled);
  EXPECT_EQ(calls, 1);
}

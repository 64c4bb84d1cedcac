// Google Benchmark of build_map() on ~1,000,000 points of synthetic terrain:
// 50 m x 50 m of noisy floor with a 15 deg ramp, a plateau, 40 boxes and a
// wall.  Each stage's wall time is reported as a counter (seconds, from the
// map's own timings), next to the total.  benchmarks/bench_traversability_map.py
// runs it and writes benchmarks/results/traversability_map.{csv,md}.
#include "mmnav/traversability_map.hpp"

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

namespace {

mmnav::Points3 terrain(std::size_t target) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.005);
  std::vector<Eigen::Vector3d> p;
  p.reserve(target + target / 8);
  const double t15 = std::tan(15.0 * M_PI / 180.0);
  struct Box {
    double x, y, w, d, h;
  };
  std::vector<Box> boxes;
  for (int i = 0; i < 40; ++i)
    boxes.push_back({-22.0 + 44.0 * u(rng), -22.0 + 20.0 * u(rng), 0.3 + 1.2 * u(rng), 0.3 + 1.2 * u(rng), 0.2 + 1.5 * u(rng)});
  auto ground = [&](double x, double y) {
    if (y > 5.0 && x > -10.0 && x < 10.0) return std::min(x + 10.0, 10.0) * t15;  // ramp up to a plateau
    return 0.0;
  };
  const std::size_t n_floor = target * 9 / 10;
  for (std::size_t i = 0; i < n_floor; ++i) {
    const double x = -25.0 + 50.0 * u(rng), y = -25.0 + 50.0 * u(rng);
    bool under = false;
    for (const auto& b : boxes) under |= std::fabs(x - b.x) < b.w / 2 && std::fabs(y - b.y) < b.d / 2;
    if (!under) p.emplace_back(x, y, ground(x, y) + noise(rng));
  }
  // Box tops and sides, and one wall, share the remaining points.
  double area = 0.0;
  for (const auto& b : boxes) area += b.w * b.d + 2.0 * (b.w + b.d) * b.h;
  area += 20.0 * 2.0;
  const double density = static_cast<double>(target - p.size()) / area;
  for (const auto& b : boxes) {
    const int top = static_cast<int>(b.w * b.d * density);
    for (int i = 0; i < top; ++i)
      p.emplace_back(b.x + b.w * (u(rng) - 0.5), b.y + b.d * (u(rng) - 0.5), b.h + noise(rng));
    const int sx = static_cast<int>(b.w * b.h * density), sy = static_cast<int>(b.d * b.h * density);
    for (int s : {-1, 1}) {
      for (int i = 0; i < sx; ++i) p.emplace_back(b.x + b.w * (u(rng) - 0.5), b.y + s * b.d / 2, b.h * u(rng));
      for (int i = 0; i < sy; ++i) p.emplace_back(b.x + s * b.w / 2, b.y + b.d * (u(rng) - 0.5), b.h * u(rng));
    }
  }
  while (p.size() < target) p.emplace_back(-10.0 + 20.0 * u(rng), -2.0, 2.0 * u(rng));
  mmnav::Points3 m(static_cast<Eigen::Index>(p.size()), 3);
  for (std::size_t i = 0; i < p.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = p[i].transpose();
  return m;
}

const mmnav::Points3& cloud(std::size_t n) {
  static const mmnav::Points3 pts = terrain(n);
  return pts;
}

/// build_map with the default config; `kdtree` selects PCL's FLANN kd-tree
/// for the neighbour searches (the peer of mmnav's column index).
void run(benchmark::State& state, bool kdtree) {
  const mmnav::Points3& pts = cloud(static_cast<std::size_t>(state.range(0)));
  const mmnav::RobotProfile robot = mmnav::RobotProfile::builtin("artaban");
  mmnav::TraversabilityConfig cfg;
  cfg.kdtree_search = kdtree;
  std::vector<std::pair<std::string, double>> sum;
  std::size_t kept = 0;
  for (auto _ : state) {
    mmnav::TraversabilityMap m = mmnav::build_map(pts, robot, cfg);
    if (sum.empty()) sum = m.timings;
    else
      for (std::size_t i = 0; i < sum.size(); ++i) sum[i].second += m.timings[i].second;
    kept = static_cast<std::size_t>(m.points.rows());
    benchmark::DoNotOptimize(m.labels.data());
  }
  for (const auto& [name, t] : sum) state.counters[name] = t / static_cast<double>(state.iterations());
  state.counters["points_in"] = static_cast<double>(pts.rows());
  state.counters["points_kept"] = static_cast<double>(kept);
}
void BM_BuildMap(benchmark::State& state) { run(state, false); }
void BM_BuildMap_PclKdTree(benchmark::State& state) { run(state, true); }
BENCHMARK(BM_BuildMap)->Arg(1000000)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(2);
BENCHMARK(BM_BuildMap_PclKdTree)->Arg(1000000)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(2);

}  // namespace

BENCHMARK_MAIN();

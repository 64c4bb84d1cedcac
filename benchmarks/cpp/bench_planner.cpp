// Graph build and planner queries on a 1000 x 1000 grid at 0.1 m (1M cells)
// with box obstacles, ~100 m queries (issue 3 speed targets).  The Python
// script benchmarks/bench_planner.py times the same work against pyastar2d
// in one run and writes benchmarks/results/planner.{csv,md}.
#include "mmnav/graph.hpp"
#include "mmnav/plan.hpp"

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

namespace {

using Mask = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>;
constexpr int kN = 1000;
constexpr double kRes = 0.1;

const mmnav::TraversabilityMap& world() {
  static const mmnav::TraversabilityMap map = [] {
    Eigen::MatrixXd z(kN, kN);
    for (int iy = 0; iy < kN; ++iy)
      for (int ix = 0; ix < kN; ++ix) {
        const double x = (ix + 0.5) * kRes, y = (iy + 0.5) * kRes;
        z(iy, ix) = 0.4 * std::sin(x / 7.0) * std::cos(y / 9.0);
      }
    std::mt19937 rng(0);
    std::uniform_real_distribution<double> uc(3.0, 97.0), us(0.4, 2.5);
    std::vector<Eigen::Vector3d> pts;
    for (int b = 0; b < 300; ++b) {
      const double cx = uc(rng), cy = uc(rng), sx = us(rng), sy = us(rng);
      std::vector<Eigen::Vector2d> ring;
      for (double e = -sx / 2; e <= sx / 2 + 1e-9; e += 0.05) {
        ring.emplace_back(cx + e, cy - sy / 2);
        ring.emplace_back(cx + e, cy + sy / 2);
      }
      for (double e = -sy / 2; e <= sy / 2 + 1e-9; e += 0.05) {
        ring.emplace_back(cx - sx / 2, cy + e);
        ring.emplace_back(cx + sx / 2, cy + e);
      }
      for (const auto& p : ring) {
        const int ix = std::clamp(static_cast<int>(p.x() / kRes), 0, kN - 1);
        const int iy = std::clamp(static_cast<int>(p.y() / kRes), 0, kN - 1);
        for (double h = 0.0; h <= 1.0 + 1e-9; h += 0.1) pts.emplace_back(p.x(), p.y(), z(iy, ix) + h);
      }
    }
    mmnav::Points3 P(static_cast<Eigen::Index>(pts.size()), 3);
    for (std::size_t i = 0; i < pts.size(); ++i) P.row(static_cast<Eigen::Index>(i)) = pts[i].transpose();
    return mmnav::heightmap_to_map(z, Mask(), kRes, 0.0, 0.0, P);
  }();
  return map;
}

const mmnav::TraversabilityGraph& graph() {
  static const mmnav::TraversabilityGraph g = mmnav::build_graph(world(), mmnav::RobotProfile::builtin("artaban"));
  return g;
}

void BM_BuildGraph(benchmark::State& state) {
  const auto& map = world();
  const auto robot = mmnav::RobotProfile::builtin("artaban");
  for (auto _ : state) {
    auto g = mmnav::build_graph(map, robot);
    benchmark::DoNotOptimize(g.positions.data());
    state.counters["vertices"] = g.num_vertices();
    state.counters["bytes_per_vertex"] = static_cast<double>(g.memory_bytes()) / g.num_vertices();
  }
}
BENCHMARK(BM_BuildGraph)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();

void plan_bench(benchmark::State& state, const char* algorithm) {
  const auto& g = graph();
  double d;
  const int s = g.nearest_vertex({5.0, 5.0, 0.0}, 5.0, &d), t = g.nearest_vertex({75.0, 78.0, 0.0}, 5.0, &d);
  const Eigen::Vector3d ps = g.positions.row(s).transpose(), pt = g.positions.row(t).transpose();
  long long exp = 0;
  for (auto _ : state) {
    const auto r = mmnav::plan(g, ps, pt, std::nullopt, std::nullopt, algorithm, {});
    if (!r.found()) state.SkipWithError("no path");
    exp = r.expansions;
    state.counters["bytes_per_state"] = static_cast<double>(r.scratch_bytes) / (9.0 * g.num_vertices());
    state.counters["cost"] = r.cost;
  }
  state.counters["expansions"] = static_cast<double>(exp);
  state.counters["expansions_per_s"] =
      benchmark::Counter(static_cast<double>(exp) * state.iterations(), benchmark::Counter::kIsRate);
}
void BM_HeadingAstar(benchmark::State& s) { plan_bench(s, "heading_astar"); }
void BM_Astar(benchmark::State& s) { plan_bench(s, "astar"); }
void BM_Dijkstra(benchmark::State& s) { plan_bench(s, "dijkstra"); }
BENCHMARK(BM_HeadingAstar)->Unit(benchmark::kMillisecond)->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK(BM_Astar)->Unit(benchmark::kMillisecond)->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK(BM_Dijkstra)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace

BENCHMARK_MAIN();

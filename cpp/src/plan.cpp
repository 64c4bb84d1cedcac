// The dispatcher of plan.hpp: the one file that knows both planners, and the
// one place a graph search's path is smoothed (path_smoothing.hpp).
#include "mmnav/plan.hpp"

#include "mmnav/heading_astar.hpp"
#include "mmnav/ompl_planner.hpp"
#include "mmnav/path_smoothing.hpp"

#include <chrono>

namespace mmnav {

namespace {

/// Records the planner's own path as the lattice path (before any smoothing).
void keep_lattice_path(PlanResult& r) {
  r.lattice_path = r.path;
  r.lattice_headings = r.headings;
  r.lattice_vertices = r.vertices;
  r.lattice_cost = r.cost;
  r.smoothing = "none";
}

/// Replaces r's path, headings, vertices and costs by the smoothed path's
/// when config.smoothing asks for it and a smoothed path passed its checks.
void apply_smoothing(const TraversabilityGraph& graph, PlanResult& r, std::optional<double> goal_heading,
                     const PlannerConfig& config) {
  if (config.smoothing == "none" || r.path.rows() < 3) return;
  const auto t0 = std::chrono::steady_clock::now();
  const SmoothedPath s = smooth_path(graph, r.path, r.headings, config, goal_heading, r.goal_turn);
  if (s.stage != "none") {
    r.path = s.path;
    r.headings = s.headings;
    r.vertices = s.cost.vertices;
    r.cost = s.cost.total;
    r.cost_base = s.cost.base_cost;
    r.cost_heading = s.cost.heading_cost;
    r.cost_slope = s.cost.slope_cost;
    r.smoothing = s.stage;
  }
  r.smoothing_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// plan_graph(), or plan_hierarchical() when uses_hierarchical() says so
/// (with `coarse`, or a coarse graph built for this query).
PlanResult graph_search(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                        std::optional<double> start_heading, std::optional<double> goal_heading,
                        const std::string& algorithm, const PlannerConfig& config, const CancelCheck& cancel,
                        const CoarseGraph* coarse) {
  if (!uses_hierarchical(graph, start, goal, algorithm, config))
    return plan_graph(graph, start, goal, start_heading, goal_heading, algorithm, config, cancel);
  if (coarse != nullptr)
    return plan_hierarchical(graph, *coarse, start, goal, start_heading, goal_heading, algorithm, config, cancel);
  const CoarseGraph own = build_coarse_graph(graph, config.hierarchical_block, cancel);
  return plan_hierarchical(graph, own, start, goal, start_heading, goal_heading, algorithm, config, cancel);
}

}  // namespace

PlanResult plan(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                std::optional<double> start_heading, std::optional<double> goal_heading,
                const std::string& algorithm, const PlannerConfig& config, const CancelCheck& cancel,
                const CoarseGraph* coarse) {
  config.validate();
  if (!is_ompl_algorithm(algorithm)) {
    PlanResult r = graph_search(graph, start, goal, start_heading, goal_heading, algorithm, config, cancel, coarse);
    keep_lattice_path(r);
    apply_smoothing(graph, r, goal_heading, config);
    return r;
  }
  uses_hierarchical(graph, start, goal, algorithm, config);  // refuses "on" for OMPL
  OmplConfig ompl;
  ompl.budget = config.time_limit;
  PlanResult r = plan_ompl(graph, start, goal, start_heading, goal_heading, algorithm, ompl, config, cancel);
  keep_lattice_path(r);
  return r;
}

}  // namespace mmnav

// The shared planner types of plan_types.hpp.
#include "mmnav/plan_types.hpp"

#include "graph_detail.hpp"
#include "mmnav/validation.hpp"

#include <cmath>

namespace mmnav {

using detail::kPi;

double wrap_angle(double a) {
  if (!std::isfinite(a)) return a;
  double r = std::fmod(a + kPi, 2.0 * kPi);  // (-2pi, 2pi)
  if (r < 0) r += 2.0 * kPi;                 // [0, 2pi)
  r -= kPi;                                  // [-pi, pi)
  return r == -kPi ? kPi : r;
}

const char* to_string(PlanStatus s) {
  switch (s) {
    case PlanStatus::Found: return "found";
    case PlanStatus::NoPath: return "no_path";
    case PlanStatus::StartInvalid: return "start_invalid";
    case PlanStatus::GoalInvalid: return "goal_invalid";
    case PlanStatus::Limit: return "limit";
  }
  return "unknown";
}

std::vector<std::string> ompl_algorithms() {
  return {"ompl:rrtstar", "ompl:bitstar", "ompl:prmstar", "ompl:rrtconnect"};
}

bool is_ompl_algorithm(const std::string& a) { return a.rfind("ompl:", 0) == 0; }

std::vector<std::string> planner_algorithms() {
  std::vector<std::string> names = {"heading_astar", "astar", "dijkstra"};
  for (const auto& n : ompl_algorithms()) names.push_back(n);
  return names;
}

void PlannerConfig::validate() const {
  using namespace validation;
  require_non_negative("planner.heading_weight", heading_weight, "cost/rad");
  require_non_negative("planner.terrain_weight", terrain_weight, "-");
  require_in_range("planner.uphill_bias", uphill_bias, 0.0, 1.0, "-");
  require_non_negative("planner.goal_heading_weight", goal_heading_weight, "cost/rad");
  if (goal_heading_mode != "soft" && goal_heading_mode != "hard" && goal_heading_mode != "ignore")
    fail("planner.goal_heading_mode must be one of 'soft', 'hard', 'ignore', got '" + goal_heading_mode + "'");
  require_in_range("planner.goal_heading_tolerance", goal_heading_tolerance, 0.0, kPi, "rad");
  if (distance_heuristic != "grid" && distance_heuristic != "euclidean")
    fail("planner.distance_heuristic must be 'grid' or 'euclidean', got '" + distance_heuristic + "'");
  require_finite("planner.heuristic_inflation", heuristic_inflation, "-");
  if (!(heuristic_inflation >= 1.0))
    fail("planner.heuristic_inflation must be >= 1 [-], got " + std::to_string(heuristic_inflation));
  require_non_negative("planner.snap_tolerance", snap_tolerance, "m");
  require_finite("planner.snap_tolerance", snap_tolerance, "m");
  require_at_least("planner.max_expansions", max_expansions, 1);
  require_positive("planner.time_limit", time_limit, "s");
  if (smoothing != "arcs" && smoothing != "shortcut" && smoothing != "none")
    fail("planner.smoothing must be one of 'arcs', 'shortcut', 'none', got '" + smoothing + "'");
  if (hierarchical != "auto" && hierarchical != "on" && hierarchical != "off")
    fail("planner.hierarchical must be one of 'auto', 'on', 'off', got '" + hierarchical + "'");
  require_at_least("planner.hierarchical_block", hierarchical_block, 1);
  require_at_least("planner.hierarchical_corridor", hierarchical_corridor, 0);
  require_at_least("planner.hierarchical_min_vertices", hierarchical_min_vertices, 0);
  require_non_negative("planner.hierarchical_min_distance", hierarchical_min_distance, "m");
  require_finite("planner.hierarchical_min_distance", hierarchical_min_distance, "m");
}

}  // namespace mmnav

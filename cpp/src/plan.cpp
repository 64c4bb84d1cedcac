// The dispatcher of plan.hpp: the one file that knows both planners.
#include "mmnav/plan.hpp"

#include "mmnav/heading_astar.hpp"
#include "mmnav/ompl_planner.hpp"

namespace mmnav {

PlanResult plan(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                std::optional<double> start_heading, std::optional<double> goal_heading,
                const std::string& algorithm, const PlannerConfig& config, const CancelCheck& cancel) {
  config.validate();
  if (!is_ompl_algorithm(algorithm))
    return plan_graph(graph, start, goal, start_heading, goal_heading, algorithm, config, cancel);
  OmplConfig ompl;
  ompl.budget = config.time_limit;
  return plan_ompl(graph, start, goal, start_heading, goal_heading, algorithm, ompl, config, cancel);
}

}  // namespace mmnav

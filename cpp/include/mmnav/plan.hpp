// The planner entry point: plan() picks the graph search (heading_astar.hpp)
// or an OMPL planner (ompl_planner.hpp) by the algorithm's name.  This is the
// only code that depends on both planners.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/graph.hpp"
#include "mmnav/plan_types.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>

namespace mmnav {

/// Plans from `start` to `goal` ((3,) [m], world frame).  `start_heading` /
/// `goal_heading` [rad] are optional.  `algorithm` is one of
/// planner_algorithms(): "heading_astar", "astar" and "dijkstra" run
/// plan_graph(); an "ompl:*" name runs plan_ompl() with the default
/// OmplConfig and budget = config.time_limit.  Expected outcomes (no path, an
/// endpoint off the graph, limits) are statuses; misuse (NaN/Inf coordinates
/// or headings, an unknown algorithm, an invalid config) throws
/// std::invalid_argument.  `cancel` (optional, cancel.hpp) is polled on the
/// calling thread (every ~1000 expansions, at most every 2 ms, by the graph
/// searches; through OMPL's termination condition by the OMPL planners); when
/// it says stop, plan() throws mmnav::Cancelled.
PlanResult plan(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                std::optional<double> start_heading = std::nullopt,
                std::optional<double> goal_heading = std::nullopt,
                const std::string& algorithm = "heading_astar", const PlannerConfig& config = {},
                const CancelCheck& cancel = {});

}  // namespace mmnav

// The planner entry point: plan() picks the graph search (heading_astar.hpp)
// or an OMPL planner (ompl_planner.hpp) by the algorithm's name.  This is the
// only code that depends on both planners.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/graph.hpp"
#include "mmnav/hierarchical.hpp"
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
///
/// A graph search is planned hierarchically (plan_hierarchical(),
/// hierarchical.hpp) when uses_hierarchical() says so (config.hierarchical
/// "on", or "auto" on a large graph and a long query).  `coarse` is the
/// graph's coarse graph (build_coarse_graph(graph, block)) to reuse across
/// queries; when it is null and the query is hierarchical, plan() builds one
/// with config.hierarchical_block for this query alone.  A given `coarse`
/// is used with its own block size; one built from another graph throws
/// std::invalid_argument.
PlanResult plan(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                std::optional<double> start_heading = std::nullopt,
                std::optional<double> goal_heading = std::nullopt,
                const std::string& algorithm = "heading_astar", const PlannerConfig& config = {},
                const CancelCheck& cancel = {}, const CoarseGraph* coarse = nullptr);

}  // namespace mmnav

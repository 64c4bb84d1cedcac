// Types every planner shares: the query parameters (PlannerConfig), the
// result (PlanResult, PlanStatus) and the algorithm names.  The graph
// searches (heading_astar.hpp), the OMPL planners (ompl_planner.hpp) and the
// dispatcher (plan.hpp) include this header; none of them includes another
// planner's header.
#pragma once

#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

namespace mmnav {

/// Search parameters.  validate() names the field, the bound and the value.
struct PlannerConfig {
  double heading_weight = 0.1;       ///< w_psi of Eq. 4 [cost/rad]
  double terrain_weight = 0.5;       ///< w_slope of Eq. 5 [cost per step at sin(theta) = 1]
  double uphill_bias = 0.5;          ///< beta in [0, 1]: uphill costs (1+beta)/(1-beta) times downhill
  double goal_heading_weight = 0.1;  ///< w_psi^goal of Eq. 7 [cost/rad]
  std::string goal_heading_mode = "soft";  ///< "soft", "hard" or "ignore"
  double goal_heading_tolerance = 0.2;     ///< [rad] "hard" mode tolerance
  /// "hard" mode: an omnidirectional robot may turn in place at the goal.
  bool goal_turn_in_place = true;
  std::string distance_heuristic = "grid";  ///< "grid" (octile) or "euclidean" (Eq. 7 as printed)
  double heuristic_inflation = 1.0;  ///< eps >= 1; 1 = admissible (optimal)
  double snap_tolerance = 0.5;       ///< [m] start/goal snap to a vertex within this 3D distance
  long long max_expansions = 200000000;  ///< stop with status Limit after this many expansions
  double time_limit = 10.0;          ///< [s] stop with status Limit after this wall time
  /// Post-process of the graph searches' path (path_smoothing.hpp): "arcs"
  /// (line-of-sight shortcuts, then corners rounded within the robot's
  /// turning limits), "shortcut" (shortcuts only) or "none" (path = lattice
  /// path).  The OMPL planners' paths are not smoothed.
  std::string smoothing = "arcs";
  /// Hierarchical planning (hierarchical.hpp; docs/planner.md, "Hierarchical
  /// planning") of the graph searches: "on" (coarse route, then the search
  /// inside a corridor around it, the whole graph if that fails), "off"
  /// (always the whole graph), or "auto": on when the graph has at least
  /// hierarchical_min_vertices vertices and start and goal lie at least
  /// hierarchical_min_distance apart in xy.
  std::string hierarchical = "auto";
  int hierarchical_block = 8;        ///< k >= 1: fine cells per side of a coarse block
  int hierarchical_corridor = 3;     ///< r >= 0: corridor half-width around the coarse route [blocks]
  long long hierarchical_min_vertices = 1000000;  ///< "auto": smallest graph planned hierarchically [vertices]
  double hierarchical_min_distance = 75.0;        ///< "auto": shortest start-goal xy distance [m]

  /// Throws std::invalid_argument naming the first bad field, its bound and value.
  void validate() const;
};

enum class PlanStatus {
  Found = 0,
  NoPath = 1,        ///< the search space was exhausted
  StartInvalid = 2,  ///< no valid vertex within snap_tolerance of the start (or start heading collides)
  GoalInvalid = 3,   ///< no valid vertex within snap_tolerance of the goal (or goal heading collides)
  /// max_expansions or time_limit reached before the answer was proven.  If
  /// the search had reached the goal by then, `path` (and the cost fields)
  /// hold the best path found so far: collision-free and exactly costed, but
  /// not proven optimal.  Otherwise `path` is empty.  found() is false either way.
  Limit = 4,
};

/// "found", "no_path", "start_invalid", "goal_invalid", "limit".
const char* to_string(PlanStatus status);

struct PlanResult {
  PlanStatus status = PlanStatus::NoPath;
  std::string algorithm;
  std::string message;          ///< human-readable outcome; names the invalid endpoint and its distance
  /// (K,3) [m] the path to follow, start to goal: the smoothed path
  /// (PlannerConfig::smoothing, path_smoothing.hpp) of a graph search, else
  /// the planner's own path (= lattice_path).
  Points3 path;
  /// (K,) [rad] heading at each waypoint (the direction of travel; start:
  /// start heading or first edge's; last: after any in-place goal turn)
  Eigen::VectorXd headings;
  /// (K,) the graph vertex under each waypoint (lattice path: its vertices;
  /// smoothed: evaluate_path()'s surface vertex, -1 where none)
  Eigen::VectorXi vertices;
  /// Eq. 6 cost of `path` (+ goal terminal cost) = base + heading + slope:
  /// evaluate_path()'s total for a smoothed path, the search's own cost
  /// (= lattice_cost) otherwise.
  double cost = 0.0;
  double cost_base = 0.0;       ///< sum of C_base along `path`
  double cost_heading = 0.0;    ///< sum of C_head along `path`, incl. the goal turn / soft goal term
  double cost_slope = 0.0;      ///< sum of C_slope along `path`
  /// (L,3) [m] the search's own path: lattice vertex positions (for the OMPL
  /// planners, their path); equal to `path` when nothing was smoothed.
  Points3 lattice_path;
  Eigen::VectorXd lattice_headings;  ///< (L,) [rad] heading at each lattice_path vertex
  Eigen::VectorXi lattice_vertices;  ///< (L,) vertex indices of lattice_path
  /// The search's cost of lattice_path (Eq. 6 + goal terms): the optimum for
  /// heading_astar / dijkstra at eps = 1, the quantity brute force checks.
  double lattice_cost = 0.0;
  /// Which smoothing stage `path` comes from: "arcs", "shortcut", or "none"
  /// (path = lattice_path: smoothing off, an OMPL planner, fewer than 3
  /// waypoints, or no smoothed path passed its checks).
  std::string smoothing = "none";
  double smoothing_time_s = 0.0;  ///< [s] wall time of the smoothing (not in time_s)
  double goal_turn = 0.0;       ///< [rad] signed in-place turn at the goal ("hard" mode), 0 otherwise
  long long expansions = 0;     ///< states popped and expanded
  double time_s = 0.0;          ///< [s] wall time of the query (snapping included; the smoothing is smoothing_time_s)
  /// [s] time from the query's start to the first solution (OMPL planners,
  /// see ompl_planner.hpp); NaN for the graph searches, whose first solution is
  /// their answer (time_s).
  double time_to_first_solution = std::numeric_limits<double>::quiet_NaN();
  int start_vertex = -1, goal_vertex = -1;
  double start_distance = 0.0;  ///< [m] start point to its snapped vertex (or to the nearest vertex when invalid)
  double goal_distance = 0.0;   ///< [m] same for the goal
  std::size_t scratch_bytes = 0;  ///< bytes of per-state search buffers used by this query
  /// The query was planned hierarchically (PlannerConfig::hierarchical).
  bool hierarchical = false;
  /// Hierarchical query whose corridor search did not find a path (or that
  /// found no coarse route), so the answer is the whole graph's search.
  bool hierarchical_fallback = false;
  double coarse_time_s = 0.0;         ///< [s] coarse search and corridor mask (in time_s)
  long long coarse_expansions = 0;    ///< coarse vertices expanded
  long long corridor_vertices = 0;    ///< fine vertices inside the corridor

  bool found() const { return status == PlanStatus::Found; }
  explicit operator bool() const { return found(); }
};

/// Algorithm names plan() (plan.hpp) accepts: the graph searches
/// "heading_astar", "astar", "dijkstra", then ompl_algorithms().
std::vector<std::string> planner_algorithms();

/// Names accepted by plan_ompl() (ompl_planner.hpp): "ompl:rrtstar",
/// "ompl:bitstar", "ompl:prmstar", "ompl:rrtconnect".
std::vector<std::string> ompl_algorithms();

/// True for a name that starts with "ompl:" (known or not).
bool is_ompl_algorithm(const std::string& algorithm);

/// Normalises an angle [rad] to (-pi, pi].
double wrap_angle(double a);

}  // namespace mmnav

// OMPL comparison planners on the traversability graph (issue 6).
//
// "ompl:rrtstar", "ompl:bitstar", "ompl:prmstar" and "ompl:rrtconnect" plan
// on the same map, with the same footprint check and are judged by the same
// cost (evaluate_path(), path_cost.hpp) as the heading-aware A*.  OMPL
// (Debian libompl-dev 1.5) is used only inside cpp/src/ompl_planner.cpp.
//
// State space (OmplConfig::state_space = "auto"):
//   aerial graph                      -> "xyz": RealVectorStateSpace(3) over the voxel lattice box
//   omnidirectional ground robot      -> "se2": SE2StateSpace (x, y, yaw) over the lattice xy box
//   unicycle-only ground robot        -> "dubins": DubinsStateSpace(r), forward only
// "reeds_shepp" (forward and reverse arcs) may be chosen explicitly.  The
// turning radius r [m] is OmplConfig::turning_radius if > 0, else
// robot.min_turning_radius if > 0, else robot.max_speed / robot.max_yaw_rate
// (the radius of the tightest arc at full speed and full yaw rate).
//
// Validity of a ground state (x, y, yaw): the lattice cell under (x, y) has
// a vertex (any level) on whose surface the oriented footprint box at (x, y,
// yaw) is clear (footprint_free_at(), FCL via the graph's FootprintChecker).
// Aerial (x, y, z): the voxel containing it is a free voxel vertex.  Motions
// are checked at states resolution/4 apart.  Dubins is OMPL's asymmetric
// DubinsStateSpace: the symmetric variant drives some curves in reverse.
// The returned path is resampled to waypoints about one resolution apart,
// its z taken from the surface (level continuity from the start vertex), and
// re-checked with evaluate_path(); a path that fails that dense check is
// reported as status NoPath, never returned as found.
//
// Timing: time_s is the whole query (setup, solve, resampling, scoring);
// the solve's deadline is budget minus the setup time.  time_to_first_solution
// is taken from ProblemDefinition's intermediate-solution callback (RRT*,
// BIT*); RRT-Connect stops at its first solution, so it is the solve time;
// OMPL 1.5's PRM* never calls the callback, so a 1 ms poller checks whether a
// start and a goal milestone share a connected component of the roadmap
// (under PRM's graph lock): the first time the roadmap holds a solution.
//
// Determinism: see docs/ompl.md.  Samplers, goal sampling and the planners'
// own generators are seeded from OmplConfig::seed per query (RRT-Connect is
// then repeatable); budget-bound anytime planners depend on how many
// iterations fit in the budget, PRM* runs two threads, and BIT*'s internal
// generator can only follow OMPL's process-wide seed (ompl::RNG::setSeed,
// honoured once per process, before OMPL's first generator is created).
//
// Thread safety: plan_ompl() only reads the graph; concurrent queries on one
// graph are safe.
#pragma once

#include "mmnav/graph.hpp"
#include "mmnav/cancel.hpp"
#include "mmnav/plan_types.hpp"

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace mmnav {

/// Parameters of the OMPL planners.  validate() names the field, the bound
/// and the value (and the choices, for names).
struct OmplConfig {
  double budget = 1.0;                ///< [s] wall-time budget of the whole query (> 0)
  std::uint32_t seed = 0;             ///< seed of the query's samplers and planner generators
  std::string state_space = "auto";   ///< "auto", "se2", "dubins", "reeds_shepp" or "xyz"
  double turning_radius = 0.0;        ///< [m] Dubins/Reeds-Shepp radius; 0 = derive from the robot
  /// "mmnav": the Eq. 6 cost density (see docs/ompl.md); "length": OMPL's path length.
  std::string objective = "mmnav";
  double range = 0.0;                 ///< [m] RRT*/RRT-Connect extension length; 0 = OMPL's default
  double goal_bias = 0.05;            ///< [-] RRT* goal bias in [0, 1]
  /// [m] xy (aerial: 3D) distance at which a state reaches the goal; < 0 = resolution / 2.
  double goal_tolerance = -1.0;
  /// Stop at the first solution (anytime planners), e.g. to time it alone.
  bool stop_at_first_solution = false;

  void validate() const;
};

/// The state space "auto" resolves to for `graph` (see above), or the
/// explicit choice checked against the graph kind.  Throws
/// std::invalid_argument naming the choices.
std::string ompl_state_space(const TraversabilityGraph& graph, const OmplConfig& config);

/// [m] the Dubins / Reeds-Shepp turning radius for `robot` (see above).
/// Throws std::invalid_argument, naming the fields that can give it, when
/// none gives a finite positive radius.
double ompl_turning_radius(const RobotProfile& robot, const OmplConfig& config);

/// Plans with an OMPL planner (one of ompl_algorithms(), plan_types.hpp).
/// Same contract as plan() (plan.hpp): expected outcomes are statuses
/// (StartInvalid, GoalInvalid, NoPath, Limit = no solution in the budget);
/// misuse (unknown algorithm, bad budget, non-finite input, a radius that
/// cannot be derived) throws std::invalid_argument.  `planner` supplies the
/// cost weights, the snap tolerance and the goal-heading mode; the result's
/// cost fields are evaluate_path()'s.  `cancel` (cancel.hpp) is polled on
/// the calling thread through OMPL's termination condition, every few
/// milliseconds while the planner runs; when it says stop, the planner is
/// ended and plan_ompl() throws mmnav::Cancelled.
PlanResult plan_ompl(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                     std::optional<double> start_heading, std::optional<double> goal_heading,
                     const std::string& algorithm, const OmplConfig& config = {},
                     const PlannerConfig& planner = {}, const CancelCheck& cancel = {});

}  // namespace mmnav

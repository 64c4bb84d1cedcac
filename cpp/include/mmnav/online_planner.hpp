// Online planner: an OnlineMap, the ground graph kept up to date with it by
// local patches, and replanning to a goal as scans arrive (issue 12, item 2).
// Usable from C++ alone: a robot stack feeds scans and poses and reads plans.
// Frames: world (ENU, metres); headings [rad] in (-pi, pi], from +x towards
// +y.  Design, triggers and speed: docs/online.md.
//
// Thread safety: one OnlinePlanner must not be used from two threads at
// once; different OnlinePlanners are independent.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/graph.hpp"
#include "mmnav/online_map.hpp"
#include "mmnav/plan_types.hpp"
#include "mmnav/robot_profile.hpp"
#include "mmnav/traversability_map.hpp"
#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <limits>
#include <memory>
#include <optional>
#include <string>

namespace mmnav {

/// Settings of the replanning triggers.  validate() is the one place they are
/// checked.
struct OnlinePlannerConfig {
  /// [m] path length ahead of the robot that needs_replan() checks for
  /// blocking (path_blocked's horizon).
  double horizon = 3.0;
  /// [m] needs_replan() says "strayed" when the robot's xy distance to the
  /// current path exceeds this.
  double stray_tolerance = 0.5;

  /// Throws std::invalid_argument naming the field, bound and value.
  void validate() const;
};

/// Why needs_replan() asks for a new plan.
enum class ReplanReason {
  None = 0,     ///< the current plan is still good
  NewGoal = 1,  ///< set_goal() since the last replan (or no replan yet)
  Blocked = 2,  ///< the path ahead, within the horizon, is no longer collision-free on the current graph
  Strayed = 3,  ///< the robot is farther than stray_tolerance from the path
};

/// "none", "new_goal", "blocked", "strayed".
const char* to_string(ReplanReason reason);

/// What the last graph update did.
struct GraphUpdateStats {
  bool updated = false;       ///< the map had changed, so the graph was brought up to date
  bool full_rebuild = false;  ///< build_graph on the whole snapshot (first graph, aerial robot, or most of the map changed)
  int num_cells_changed = 0;        ///< grid cells whose levels or obstacle points changed
  int num_cells_obstacles_changed = 0;  ///< of which cells whose obstacle geometry changed (the rest: levels only)
  int num_levels_recomputed = 0;    ///< levels inside the recomputed halo
  int num_vertices_recomputed = 0;  ///< vertices recomputed (the others copied from the previous graph)
  int num_vertices = 0;             ///< vertices of the updated graph
  /// [m] how far around a changed cell the graph was recomputed at most
  /// (the graph's reach of an obstacle change: clearance search, longest
  /// move; a change of levels alone reaches the support window and a move);
  /// vertices farther from every changed cell were copied.
  double halo = 0.0;
  /// [m] (x_min, y_min, x_max, y_max) of the changed cells; min > max when none.
  Eigen::Vector4d changed_box{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                              -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  double seconds_snapshot = 0.0;  ///< [s] OnlineMap::snapshot()
  double seconds_graph = 0.0;     ///< [s] patch (or build) of the graph
  /// [s] phases of a patch (zero after a full build): the diff of the two
  /// snapshots, the obstacle points and footprint checker of the new map,
  /// clearance and masks of the recomputed vertices, the splice with their
  /// edges, and the derived arrays (docs/online.md).
  double seconds_diff = 0.0, seconds_obstacles = 0.0, seconds_region = 0.0, seconds_splice = 0.0,
         seconds_finish = 0.0;
};

/// An OnlineMap with a graph and a goal: insert scans, ask needs_replan(),
/// replan().  replan() returns exactly what plan() returns on
/// build_graph(map().snapshot()) for the same query (the graph patch is
/// equal to that build; see docs/online.md).
class OnlinePlanner {
 public:
  /// Throws std::invalid_argument for an invalid robot, config or algorithm
  /// name (one of planner_algorithms()).
  explicit OnlinePlanner(const RobotProfile& robot, const OnlineMapConfig& map_config = {},
                         const GraphConfig& graph_config = {}, const PlannerConfig& planner_config = {},
                         std::string algorithm = "heading_astar", const OnlinePlannerConfig& config = {});
  ~OnlinePlanner();
  OnlinePlanner(OnlinePlanner&&) noexcept;
  OnlinePlanner& operator=(OnlinePlanner&&) noexcept;
  OnlinePlanner(const OnlinePlanner&) = delete;
  OnlinePlanner& operator=(const OnlinePlanner&) = delete;

  /// OnlineMap::insert (same arguments, checks and stats); the graph is
  /// brought up to date lazily, by the next update_graph(), path_blocked(),
  /// needs_replan() or replan().
  InsertStats insert(const Eigen::Ref<const Points3>& points, const Eigen::Matrix4d& sensor_to_world,
                     double stamp = std::numeric_limits<double>::quiet_NaN(), const CancelCheck& cancel = {});
  InsertStats insert(const Eigen::Ref<const Points3>& points, const Eigen::Matrix<double, 7, 1>& pose_xyz_wxyz,
                     double stamp = std::numeric_limits<double>::quiet_NaN(), const CancelCheck& cancel = {});
  /// OnlineMap::insert_prior.
  InsertStats insert_prior(const Eigen::Ref<const Points3>& points, const CancelCheck& cancel = {});
  InsertStats insert_prior(const TraversabilityMap& prior, const CancelCheck& cancel = {});

  /// Sets the goal ((3,) [m], world) and optional goal heading [rad]; the next
  /// needs_replan() says NewGoal.  Throws std::invalid_argument for a
  /// non-finite value.
  void set_goal(const Eigen::Vector3d& goal, std::optional<double> goal_heading = std::nullopt);
  bool has_goal() const;
  Eigen::Vector3d goal() const;  ///< [m]; throws std::invalid_argument before set_goal()
  std::optional<double> goal_heading() const;

  /// Brings the graph up to the map's current state (snapshot, then a patch
  /// of the changed region); a no-op when no scan changed the map since.
  const GraphUpdateStats& update_graph(const CancelCheck& cancel = {});

  /// Updates the graph, then plans from `start` ((3,) [m]) with the optional
  /// start heading [rad] to the goal with plan() (same statuses: a goal
  /// outside the mapped area is GoalInvalid with a message).  When neither
  /// the graph nor the query changed since the last replan, returns that
  /// plan again (same result, no search).  Throws std::invalid_argument
  /// before set_goal() or for a non-finite start or heading; Cancelled when
  /// `cancel` says stop.
  PlanResult replan(const Eigen::Vector3d& start, std::optional<double> start_heading = std::nullopt,
                    const CancelCheck& cancel = {});

  /// Updates the graph, then: is the current plan's path (current_plan()),
  /// from the projection of `from_point` ((3,) [m], xy; the path's start
  /// when none) over `horizon_m` [m] of arc length, no longer collision-free
  /// on the current graph (evaluate_path() of that stretch, with its
  /// waypoints' headings)?  False without a current plan.  Throws
  /// std::invalid_argument for a negative or non-finite horizon or a
  /// non-finite point.
  bool path_blocked(double horizon_m, std::optional<Eigen::Vector3d> from_point = std::nullopt,
                    const CancelCheck& cancel = {});

  /// The replanning trigger for the robot at `position` ((3,) [m]), in this
  /// order: NewGoal (set_goal since the last replan, or no current plan yet),
  /// Blocked (path_blocked(config.horizon, position)), Strayed (`position`
  /// farther than config.stray_tolerance in xy from the current path), None
  /// (also without a goal).  `heading` [rad] is checked for finiteness and
  /// otherwise not used.
  ReplanReason needs_replan(const Eigen::Vector3d& position, std::optional<double> heading = std::nullopt,
                            const CancelCheck& cancel = {});

  const OnlineMap& map() const;
  /// The map the current graph was built from (empty before the first update).
  const TraversabilityMap& snapshot() const;
  /// The current graph (as of the last update; empty before the first).
  /// An update replaces it with a new object and never edits it, so a
  /// reference or graph_ptr() taken earlier stays valid and unchanged (the
  /// reference until the next update, the pointer for as long as it is held).
  const TraversabilityGraph& graph() const;
  std::shared_ptr<const TraversabilityGraph> graph_ptr() const;
  /// The last replan's result (status NoPath and an empty path before the first).
  const PlanResult& last_plan() const;
  /// The last replan's result that found a path (the path to follow, which a
  /// failed replan leaves in place); valid when has_current_plan().
  const PlanResult& current_plan() const;
  bool has_current_plan() const;
  const GraphUpdateStats& last_update() const;
  int num_replans() const;  ///< replan() calls that ran a search

  const RobotProfile& robot() const;
  const GraphConfig& graph_config() const;
  const PlannerConfig& planner_config() const;
  const OnlinePlannerConfig& config() const;
  const std::string& algorithm() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mmnav

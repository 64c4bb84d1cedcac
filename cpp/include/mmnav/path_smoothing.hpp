// Any-angle smoothing of a graph search's path (issue 11, item 5).
//
// The lattice path of heading_astar / astar / dijkstra is a polyline of
// lattice moves (0 / 45 deg segments with 8 headings).  smooth_path() turns
// it into a path the pure pursuit can follow without cutting corners, in
// two stages, each checked with evaluate_path() (path_cost.hpp), the same
// surface and oriented-footprint check every planner's path is judged by:
//
//  1. Line-of-sight shortcuts.  From an anchor waypoint i (arrival heading
//     h_i [rad]) the farthest lattice waypoint j is sought (by doubling, then
//     bisection) whose straight segment p_i -> p_j, at the heading of the
//     segment, is collision-free, whose end still allows the lattice's next
//     move, and whose cost (evaluate_path's Eq. 6 total, from heading h_i) is
//     no higher than that of the lattice stretch i..j it replaces: shortcuts
//     do not trade clearance (Eq. 1's penalty) for length.
//  2. Curvature-bounded corners ("arcs" only).  Each corner of the shortcut
//     polyline is replaced by a circular arc tangent to both legs, of radius
//     r = max(robot.min_turning_radius, robot.max_speed / robot.max_yaw_rate)
//     (the radius the robot turns at full speed), shrunk to fit the legs and
//     halved while the arc collides, costs more than the corner, or comes
//     within r_robot of an obstacle (graph clearance; where it is larger
//     the footprint is free at every heading, so a controller that lags in
//     heading on the arc cannot touch anything; nearer, as in a door, the
//     search's aligned approach and in-place turn are kept) (and
//     while its tangent points lie at least half a cell from the corner:
//     a smaller arc would not leave the lattice corner's cell); a robot
//     with min_turning_radius > 0 never gets a radius below it, and a corner
//     without a valid arc keeps its in-place turn (the lattice's motion).
//
// Waypoints are resampled at most one resolution apart in max(|dx|, |dy|),
// the density of a lattice path, so evaluate_path's per-waypoint costs of
// the smoothed and the lattice path compare.  Headings follow the direction
// of travel (the arc's tangent); the first heading is the lattice path's, and
// the last adds the search's in-place goal turn.  With a "hard" goal heading
// the lattice's last move is kept, so the arrival heading stays within the
// tolerance.  On a ground graph the z of
// every resampled waypoint is surface_height() (bilinear over the cell
// centres), so z is continuous along the path; aerial paths interpolate z
// linearly between the lattice voxels.
//
// The result is the first of (arcs, shortcuts, lattice path) that passes
// evaluate_path as collision-free and is no longer (3D) than the lattice
// path, so it is never longer and never in collision.  Deterministic: no
// randomness, a fixed visiting order.
//
// Thread safety: only reads the graph.
#pragma once

#include "mmnav/graph.hpp"
#include "mmnav/path_cost.hpp"
#include "mmnav/plan_types.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>

namespace mmnav {

/// A smoothed path and what was kept.
struct SmoothedPath {
  Points3 path;               ///< (K,3) [m] waypoints, world frame, start to goal
  Eigen::VectorXd headings;   ///< (K,) [rad] heading at each waypoint, (-pi, pi]
  /// "arcs", "shortcut" or "none": the stage whose path was kept ("none":
  /// the lattice path itself, when nothing better passed the checks).
  std::string stage = "none";
  int shortcuts = 0;          ///< segments of the shortcut polyline
  int arcs = 0;               ///< corners replaced by an arc
  PathCost cost;              ///< evaluate_path() of `path` (with the goal heading)
};

/// Smooths `path` ((K,3) [m]) with `headings` ((K,) [rad]), a path on `graph`
/// from a graph search, by `config.smoothing` ("arcs", "shortcut" or
/// "none"; see the file comment); costs and checks use `config`'s weights and
/// `goal_heading` [rad] as evaluate_path() does.  `goal_turn` [rad] is the
/// search's in-place turn at the goal (PlanResult::goal_turn).  Paths of
/// fewer than 3 waypoints are returned as they are.  Throws
/// std::invalid_argument for mismatched shapes or an invalid config.
SmoothedPath smooth_path(const TraversabilityGraph& graph, const Points3& path, const Eigen::VectorXd& headings,
                         const PlannerConfig& config = {}, std::optional<double> goal_heading = std::nullopt,
                         double goal_turn = 0.0);

/// [m] surface elevation at (x, y) [m] on a ground graph: bilinear over the
/// elevations of the four cell centres around (x, y), each taken from the
/// vertex of its cell nearest in z to the level of the surface vertex under
/// (x, y) (surface_vertex() with `z_hint` [m], within surface_z_tolerance());
/// a cell without such a vertex contributes that vertex's tangent plane.
/// Continuous in (x, y), equal to a vertex's z at its cell centre, exact on a
/// plane.  Returns `z_hint` where no surface vertex lies under (x, y), and on
/// aerial graphs.
double surface_height(const TraversabilityGraph& graph, double x, double y, double z_hint);

}  // namespace mmnav

// One cost to judge every path (issue 6): evaluate_path() scores any path on
// a traversability graph, whichever planner made it, with the step cost of
// the heading-aware A* (paper Eqs. 1, 4, 5, 6; see heading_astar.hpp).
//
// A path is a polyline of K waypoints p_0..p_{K-1} ((K,3) [m], world frame)
// with a heading psi_i [rad] at each.  Waypoint i >= 1 is located on the
// graph's surface (surface_vertex(): the vertex of the cell under (x, y)
// whose z is nearest, or the aerial voxel containing p), v_i.  Segment i
// (p_{i-1} -> p_i, 3D length l_i, xy direction u_i) costs, exactly like one
// A* step (Eq. 6):
//   C_base  = c(v_i) + w_dist * l_i                         (Eq. 1 + Eq. 2)
//   C_head  = w_psi * |wrap(psi_i - psi_{i-1})|              (Eq. 4)
//   C_slope = w_terrain * sin(theta(v_{i-1})) * (1 + beta * cos(phi_i))  (Eq. 5, >= 0)
// plus, with a goal heading psi_g in "soft" mode, the terminal term
// w_goal * |wrap(psi_{K-1} - psi_g)|.  For a path returned by plan() with
// "heading_astar" (no goal heading, or "soft"), total == PlanResult::cost.
//
// Like A*'s, this cost is per waypoint, so it depends on the waypoint
// density: node and slope terms are charged once per waypoint.  mmnav's
// OMPL planners return paths resampled to about one graph resolution per
// waypoint, the density of a straight lattice path (docs/ompl.md).
//
// Collision check: every segment is sampled at spacing <= resolution / 2.
// Each sample (and each waypoint) must lie on the graph's surface (a vertex in
// the cell under it, or in a cell within surface_band(), within
// surface_z_tolerance() in z; aerial: a free voxel, same band).  On a ground
// graph a segment is collision-free when the robot can execute it by one of
// two motions with its oriented footprint box clear of obstacles everywhere
// (FootprintChecker, FCL, in the height band of graph.footprint_free()):
//   (A) rotating uniformly from psi_{i-1} to psi_i while translating (how
//       OMPL's SE2 / Dubins motions interpolate), or
//   (B) rotating in place at p_{i-1} (the box clear at every heading of the
//       shorter arc, FootprintChecker::sweep_collides; either arc for a half
//       turn) and then translating at psi_i (the lattice search's model).
// The check covers every segment (min_clearance too); first_invalid_segment
// and message name the first failure.
//
// Thread safety: evaluate_path() only reads the graph.
#pragma once

#include "mmnav/graph.hpp"
#include "mmnav/plan_types.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>

namespace mmnav {

/// The score of one path under the A* cost (all costs dimensionless).
struct PathCost {
  double length = 0.0;         ///< [m] 3D polyline length
  double total_turning = 0.0;  ///< [rad] sum of |wrap(psi_i - psi_{i-1})|
  double node_cost = 0.0;      ///< sum over waypoints i >= 1 of n_i c(v_i) (vertex part of Eq. 1); n_i = the lattice steps of segment i, max(|dx|, |dy|) in cells, on a ground graph of 16 or 32 headings, else 1
  double distance_cost = 0.0;  ///< w_dist * length (Eq. 2)
  double heading_cost = 0.0;   ///< w_psi * total_turning + soft goal-heading term (Eq. 4)
  double slope_cost = 0.0;     ///< sum of C_slope (non-negative Eq. 5)
  double base_cost = 0.0;      ///< node_cost + distance_cost (= PlanResult::cost_base)
  double total = 0.0;          ///< base_cost + heading_cost + slope_cost (= PlanResult::cost)
  /// [m] smallest graph clearance of the vertices under the samples (+inf
  /// when every one is beyond the clearance search radius).
  double min_clearance = 0.0;
  bool on_graph = true;        ///< every sample lies on the graph's surface / a free voxel
  bool collision_free = true;  ///< on_graph and every sampled footprint is clear
  int first_invalid_segment = -1;  ///< index i of the first segment p_{i-1} -> p_i that failed, or -1
  int samples = 0;             ///< number of collision samples checked
  Eigen::VectorXi vertices;    ///< (K,) surface vertex of each waypoint, -1 where off the graph
  std::string message;         ///< what failed, where (empty when valid)
};

/// Scores `path` ((K,3) [m]) with `headings` ((K,) [rad]) on `graph`, with
/// the weights of `config` (heading_weight, terrain_weight, uphill_bias,
/// goal_heading_weight, goal_heading_mode) and the graph's distance weight.
/// `goal_heading` [rad]: adds the "soft" terminal term when the mode is
/// "soft" (ignored otherwise).  Throws std::invalid_argument for mismatched
/// shapes, non-finite values, an empty path or an invalid config.
PathCost evaluate_path(const TraversabilityGraph& graph, const Points3& path, const Eigen::VectorXd& headings,
                       const PlannerConfig& config = {}, std::optional<double> goal_heading = std::nullopt);

/// The graph vertex under the point (x, y[, z]) [m]: a vertex of the lattice
/// cell containing the point (ground: the xy cell; aerial: the voxel), or of a
/// cell whose square / cube grown by `band` [m] contains it; the containing
/// cell is preferred.  Ground: with `z`, only vertices within `z_tolerance`
/// [m] of it count and the closest in z wins; without, the first vertex of
/// the cell.  Aerial: `z` is required.  -1 when none qualifies.
int surface_vertex(const TraversabilityGraph& graph, double x, double y, std::optional<double> z,
                   double z_tolerance, double band = 0.0);

/// [m] the z tolerance evaluate_path() uses between a path sample and the
/// surface: robot.max_step + resolution * tan(robot.max_slope).
double surface_z_tolerance(const TraversabilityGraph& graph);

/// [m] the band evaluate_path() grants around free cells (0.1 resolution):
/// a lattice path's diagonal edge passes exactly through cell corners, and a
/// path checked at states resolution/4 apart can cut a corner by less.
double surface_band(const TraversabilityGraph& graph);

/// Is the robot's footprint clear at the continuous pose (x, y, heading) on
/// ground vertex v's surface (z band of v, as in footprint_free())?  Aerial
/// graphs: true (free voxels are free for every yaw).  Thread-safe.
bool footprint_free_at(const TraversabilityGraph& graph, int v, double x, double y, double heading);

}  // namespace mmnav

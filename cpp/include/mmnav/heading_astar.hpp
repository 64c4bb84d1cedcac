// Heading-aware A* on the traversability graph (paper Sec. 2.2, Algorithm 1,
// Eqs. 4-7), and the two baselines that share its core.
//
// State space.  A state is (vertex v, arrival heading slot k).  On the
// lattice graph every edge has one of 8 xy headings k*pi/4, so the heading of
// the incoming edge is one of 8 values and the state (v, k) is exact, not a
// heading bin.  Slot 8 means "the start heading": the start state (and, in
// the aerial graph, states reached from it by vertical moves only, which keep
// their heading).  Vertical aerial moves keep the current slot.
//
// Step cost (Eq. 6) of the move (v_c, k_c) -> (v_n, k_n) along an edge of
// length l [m]:
//   C_base  = c(v_n) + w_dist * l                     (Eq. 1 with Eq. 2)
//   C_head  = w_psi * |wrap(psi(k_n) - psi(k_c))|      (Eq. 4, wrap to (-pi, pi])
//   C_slope = w_terrain * sin(theta_c) * (1 + beta * cos(phi_c))   (Eq. 5, made >= 0)
// where theta_c is the slope at v_c (Eq. 3) and phi_c the angle between the
// edge's xy direction and the uphill direction at v_c.  With 0 <= beta <= 1
// the term is never negative (A* needs that), is largest uphill
// ((1 + beta) sin theta), smallest downhill ((1 - beta) sin theta), and zero
// on flat ground.  Eq. 5 as printed, sin(theta) cos(phi) with phi measured to
// the normal, is negative for half of the directions and ~0 for any motion
// tangent to the surface; docs/planner.md explains the change.
//
// Goal heading psi_g (optional) has three modes:
//   "soft":   a terminal cost w_goal * |wrap(psi_arrival - psi_g)| is added
//             at the goal (this makes Eq. 7's heading term admissible);
//   "hard":   the goal counts only with |wrap(psi_arrival - psi_g)| <= tol;
//             an omnidirectional robot may instead turn in place at the goal,
//             at cost w_psi * |wrap(psi_g - psi_arrival)|, if its footprint
//             stays free through the turn;
//   "ignore": no heading condition at the goal.
//
// Heuristic (Eq. 7):
//   h(v, k) = eps * ( w_dist * D(p_v, p_goal) + w_h * dpsi_goal(k) )
// D is the Euclidean distance (Eq. 7 as printed) or the lattice ("grid")
// distance: octile in xy for the ground graph, its 3D analogue for the aerial
// graph.  Both are lower bounds of the path length, the grid one tighter.
// dpsi_goal is |wrap(psi(k) - psi_g)| ("soft"), max(0, that - tol) ("hard")
// or 0 ("ignore").  w_h = min(w_goal, w_psi).
// Admissibility condition: the distance term's weight may not exceed the
// cheapest possible cost per metre.  Every step costs at least w_dist * l
// because all other terms are >= 0, so w_dist is that bound, and with
// w_h <= w_psi the heading term never exceeds the remaining turning plus
// terminal cost (triangle inequality on the circle).  h is then also
// consistent, so eps = 1 gives optimal paths; eps > 1 is weighted A*, at
// most eps times the optimal cost.
//
// Algorithms:
//   "heading_astar": A* over (vertex, heading slot) states.
//   "dijkstra":      the same state space and costs with h = 0; the
//                    optimality reference.
// All three run the same label-correcting loop over a bucketed queue
// (heading_astar.cpp BucketQueue; docs/planner.md "The search loop"):
// exactly optimal at eps = 1.
//   "astar":         A* over vertices only (no heading state, so it cannot
//                    weigh turns); C_base + C_slope per step.  Its result's
//                    cost is still the full Eq. 6 cost of the path it found,
//                    so the costs of the algorithms are comparable.
//
// plan() (plan.hpp) dispatches these names to plan_graph().
//
// Thread safety: plan_graph() only reads the graph; any number of plans may run
// concurrently on one graph.  Each thread keeps its own scratch buffers
// (thread_local), allocated on its first query and reused afterwards.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/graph.hpp"
#include "mmnav/plan_types.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace mmnav {

/// Plans on the graph with "heading_astar", "astar" or "dijkstra" from
/// `start` to `goal` ((3,) [m], world frame).  `start_heading` /
/// `goal_heading` [rad] are optional.  Expected outcomes (no path, an
/// endpoint off the graph, limits) are statuses; misuse (NaN/Inf coordinates
/// or headings, an algorithm other than these three, an invalid config)
/// throws std::invalid_argument.  `cancel` (optional, cancel.hpp) is polled
/// every ~1000 expansions (at most every 2 ms) on the calling thread; when it
/// says stop, plan_graph() throws mmnav::Cancelled.
PlanResult plan_graph(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                      std::optional<double> start_heading = std::nullopt,
                      std::optional<double> goal_heading = std::nullopt,
                      const std::string& algorithm = "heading_astar", const PlannerConfig& config = {},
                      const CancelCheck& cancel = {});

/// As plan_graph(), but the search only enters vertices v with allowed[v] != 0;
/// start and goal snap to allowed vertices only. allowed.size() must equal the
/// graph's vertex count (else std::invalid_argument naming `allowed`).
/// The result is plan_graph()'s on the graph whose disallowed vertices and
/// their edges are removed: the same statuses (a goal unreachable inside the
/// allowed set is NoPath; no allowed vertex within snap_tolerance is
/// StartInvalid / GoalInvalid), and the endpoint reconnection of plan_graph()
/// uses the connectivity of the allowed vertices.  Vertex indices in the
/// result are the graph's own.
PlanResult plan_graph_restricted(const TraversabilityGraph& graph, const std::vector<std::uint8_t>& allowed,
                                 const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                                 std::optional<double> start_heading, std::optional<double> goal_heading,
                                 const std::string& algorithm, const PlannerConfig& config,
                                 const CancelCheck& cancel = {});

}  // namespace mmnav

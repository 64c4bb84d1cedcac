// Hierarchical planning (issue 14, item 2; the paper's "coarser grid"): a
// coarse graph over the traversability graph answers a long query first, and
// the fine graph search then runs only inside a corridor of blocks around the
// coarse route (heading_astar.hpp, plan_graph_restricted).  When the corridor
// holds no path, the query is planned again on the whole graph, so the status
// is never worse than the flat search's.  Rules and equations:
// docs/planner.md, "Hierarchical planning".
//
// Coarse graph.  The lattice cells are grouped into blocks of k x k cells
// (ground; k x k x k voxels aerial), block (bx, by, bz) = (ix / k, iy / k,
// iz / k).  A coarse vertex is one connected component of the fine vertices
// of a block, joined by the fine edges that stay inside the block (taken as
// undirected), so a bridge deck and the passage under it, or the two sides of
// a wall, are separate coarse vertices.  A coarse edge a -> b exists when a
// fine edge leads from a vertex of a to a vertex of b.
//
// Frames: as the fine graph (world frame, ENU, metres).
//
// Thread safety: a built CoarseGraph is immutable; any number of queries may
// read it at once.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/graph.hpp"
#include "mmnav/plan_types.hpp"
#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace mmnav {

/// The coarse graph of one TraversabilityGraph (build_coarse_graph()).  A
/// plain value; every member is public.  Arrays over coarse vertices have C
/// entries.
struct CoarseGraph {
  int block = 0;            ///< k: fine lattice cells per block side
  int nbx = 0, nby = 0, nbz = 0;  ///< blocks along x, y, z (nbz = 1 on a ground graph)
  /// (V,) coarse vertex of each fine vertex.
  std::vector<std::int32_t> fine_to_coarse;
  /// (C,3) [m] mean position of the coarse vertex's fine vertices.
  Points3 centroid;
  /// (C,) lower quartile of the vertex costs c(v) (Eq. 1 without the
  /// distance term) of its fine vertices: the cost of the cheaper ways through.
  Eigen::VectorXd low_cost;
  /// (C,) mean sin(theta) (Eq. 3 slope) of its fine vertices, the Eq. 5 factor.
  Eigen::VectorXd mean_sin_slope;
  /// (C,) linear block index (bz * nby + by) * nbx + bx of each coarse vertex.
  std::vector<std::int32_t> vertex_block;
  /// (C+1,) CSR: the coarse edges out of vertex a are edge_target[edge_start[a] .. edge_start[a+1]).
  std::vector<std::int32_t> edge_start;
  std::vector<std::int32_t> edge_target;  ///< (E_c,) target coarse vertex of each edge, sorted per source

  // The fine graph it was built from (checked by plan_hierarchical()).
  int fine_vertices = 0;
  /// Hash of an evenly strided sample of the fine graph's neighbour table
  /// and cell index (fine_fingerprint()), cheap to recompute per query.
  std::uint64_t fine_fingerprint = 0;
  int nx = 0, ny = 0, nz = 0;
  double resolution = 0.0;
  double x0 = 0.0, y0 = 0.0, z0 = 0.0;

  double build_time_s = 0.0;  ///< [s] wall time of build_coarse_graph()

  int num_vertices() const { return static_cast<int>(centroid.rows()); }
  long long num_edges() const { return static_cast<long long>(edge_target.size()); }
  /// Bytes held by the arrays.
  std::size_t memory_bytes() const;
  /// True when this coarse graph was built from `graph` (same vertex count,
  /// lattice, origin and fingerprint).
  bool matches(const TraversabilityGraph& graph) const;
};

/// Hash of up to 4096 evenly strided entries of graph.neighbors and
/// graph.cell_start, with the vertex and direction counts (O(1) in the
/// graph's size).
std::uint64_t fine_fingerprint(const TraversabilityGraph& graph);

/// Builds the coarse graph of `graph` with blocks of `block` cells per side
/// (>= 1; std::invalid_argument naming "block" otherwise).  Linear in the
/// graph's vertices and edges; runs over the blocks in parallel (OpenMP, the
/// graph's config.num_threads), with a result independent of the thread
/// count.  `cancel` is polled between block batches (mmnav::Cancelled).
CoarseGraph build_coarse_graph(const TraversabilityGraph& graph, int block, const CancelCheck& cancel = {});

/// True when plan() plans this query hierarchically: config.hierarchical is
/// "on", or "auto" and the graph has at least config.hierarchical_min_vertices
/// vertices and start and goal lie at least config.hierarchical_min_distance
/// apart in xy; and `algorithm` is a graph search (heading_astar, astar,
/// dijkstra).  "on" with an OMPL algorithm, or an invalid config, throws
/// std::invalid_argument.
bool uses_hierarchical(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                       const std::string& algorithm, const PlannerConfig& config);

/// The coarse route of a query and the corridor around it.
struct CoarseRoute {
  bool found = false;                 ///< a coarse path joins a start and a goal coarse vertex
  std::vector<std::int32_t> route;    ///< coarse vertices, start to goal
  double cost = 0.0;                  ///< coarse cost of the route (Eq. C1 of docs/planner.md)
  long long expansions = 0;           ///< coarse vertices expanded
  /// (V,) 1 for the fine vertices of the corridor: those whose block lies
  /// within config.hierarchical_corridor blocks (Chebyshev) of a block of
  /// the route or of a start / goal candidate; empty when !found.
  std::vector<std::uint8_t> allowed;
  long long corridor_vertices = 0;    ///< fine vertices with allowed = 1
};

/// Coarse A* from the coarse vertices of every fine vertex within
/// snap_tolerance (+ half a cell diagonal) of `start` to those of `goal`,
/// then the corridor mask.  `coarse` must match `graph`
/// (std::invalid_argument otherwise).
CoarseRoute coarse_route(const TraversabilityGraph& graph, const CoarseGraph& coarse, const Eigen::Vector3d& start,
                         const Eigen::Vector3d& goal, const PlannerConfig& config, const CancelCheck& cancel = {});

/// The hierarchical query: coarse_route(), then the fine search `algorithm`
/// restricted to the corridor; if the corridor search does not end with
/// Found (or the coarse route does not exist), plan_graph() on the whole
/// graph with what is left of the time and expansion limits.  The result
/// says hierarchical = true and hierarchical_fallback when it fell back;
/// time_s covers the whole query, expansions the fine searches.  Inputs and
/// errors as plan_graph(); a `coarse` built from another graph throws
/// std::invalid_argument.
PlanResult plan_hierarchical(const TraversabilityGraph& graph, const CoarseGraph& coarse,
                             const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                             std::optional<double> start_heading, std::optional<double> goal_heading,
                             const std::string& algorithm, const PlannerConfig& config,
                             const CancelCheck& cancel = {});

}  // namespace mmnav

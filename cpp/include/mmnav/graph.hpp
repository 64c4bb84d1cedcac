// Traversability graph T_G = (V, E) (paper Sec. 2.1, Eqs. 1-3).
//
// Two kinds share one layout:
//  * Ground graph: one vertex per free level of the multi-level 2.5D map, at
//    the map's grid resolution, so a bridge deck and the passage under it are
//    separate vertices.  Each vertex has up to H = GraphConfig::headings
//    neighbours (8: the 8-neighbourhood; 16: plus knight moves; 32: plus the
//    (3, 1) and (3, 2) moves), matched to the neighbouring cell's level.
//  * Aerial graph (robot.aerial): one vertex per free voxel of a 3D lattice in
//    an altitude band, obstacles inflated by the drone's radius, up to 26
//    neighbours.
//
// The adjacency is implicit in a fixed-degree table: neighbors[v*D + d] is the
// vertex reached from v in lattice direction d (D = H ground, 26 aerial), or
// -1.  Every direction d has a fixed xy heading slot (ground: slot d, the
// heading atan2 of its cell offset; aerial: one of the 8 slots k*45 deg, or
// none for vertical moves), which is what makes the heading-aware search
// state (vertex, arrival heading) exact (see heading_astar.hpp and
// docs/planner.md).
//
// Frames: world (map input) frame, ENU, metres; headings in radians, measured
// from +x towards +y, in (-pi, pi].
//
// Thread safety: a built graph is immutable; every const member function may
// be called from any number of threads at once.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/robot_profile.hpp"
#include "mmnav/traversability_map.hpp"
#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace mmnav {

class FootprintChecker;

/// Parameters of build_graph().  The vertex cost is Eq. 1:
///   c(v) = w_coll * c_coll(v) + w_slope * c_slope(v)   (stored in graph.cost)
/// and the distance term w_dist * c_dist (Eq. 2, the edge length) is added per
/// edge by the search, because Eq. 2 depends on the edge, not the vertex.
///   c_coll(v)  = A * exp(-(clearance/sigma)^2)   (0 beyond clearance_search_radius)
///   c_slope(v) = theta(v) / robot.max_slope      (theta from Eq. 3, in [0, 1])
struct GraphConfig {
  double collision_weight = 1.0;   ///< w_coll of Eq. 1 [-]
  double distance_weight = 1.0;    ///< w_dist of Eq. 1 [cost/m]; also the heuristic's cost per metre
  double slope_weight = 0.2;       ///< w_slope of Eq. 1 [-]
  double collision_penalty = 1.0;  ///< A, the largest soft collision penalty [-]
  /// sigma [m], decay length of the soft penalty (0.3 until 2026-12-12; 0.5
  /// keeps paths off door frames: docs/simulation.md, "Why sigma = 0.5 m")
  double collision_decay = 0.5;
  /// [m] obstacles are searched up to this xy distance (at least r_robot);
  /// farther ones give no penalty and the clearance is reported as +inf.
  double clearance_search_radius = 1.0;
  /// [m] safety margin: each obstacle point is a sphere of this radius.
  double obstacle_margin = 0.0;
  /// [m] ground graph: obstacle points lower than this above a vertex's
  /// surface are ignored (the body passes over them).  Negative means
  /// robot.max_step.  Points higher than robot.height above it are ignored too.
  double obstacle_min_height = -1.0;
  // Aerial graph (robot.aerial).
  double aerial_resolution = 0.2;    ///< [m] voxel edge of the 3D lattice
  double aerial_min_altitude = 0.5;  ///< [m] lowest voxel centre above the ground reference
  double aerial_max_altitude = 3.0;  ///< [m] highest voxel centre above the ground reference
  /// OpenMP threads for the build; 0 = library default.  The result does not
  /// depend on it.
  int num_threads = 0;
  /// Ground graph: heading slots H, one of 8, 16, 32.  The lattice moves are
  /// the 8-neighbourhood (8), plus the knight moves (+-1, +-2), (+-2, +-1)
  /// (16), plus (+-1, +-3), (+-3, +-1), (+-2, +-3), (+-3, +-2) (32); every
  /// move keeps the robot's heading along it, so the state (vertex, arrival
  /// heading) stays exact.  The aerial graph ignores it (8 xy slots).
  int headings = 8;

  /// Throws std::invalid_argument naming the field, the bound and the value,
  /// e.g. "graph.collision_decay must be > 0 [m], got -0.1".
  void validate() const;
};

enum class GraphKind : std::uint8_t {
  Ground = 0,  ///< H-connected multi-level surface graph (GraphConfig::headings)
  Aerial = 1,  ///< 26-connected free-voxel graph
};

/// The traversability graph.  A plain value: all data members are public and
/// documented with their shapes; build_graph() and load_graph() establish the
/// invariants (see check()).
struct TraversabilityGraph {
  GraphKind kind = GraphKind::Ground;
  RobotProfile robot;  ///< profile the graph was built for
  GraphConfig config;  ///< config the graph was built with
  int num_dirs = 8;    ///< D: config.headings (ground) or 26 (aerial)

  // Lattice.  Ground: cells of the map grid (nz = 1, several vertices per
  // cell possible).  Aerial: voxels (at most one vertex each).
  double resolution = 0.0;  ///< [m] lattice spacing
  double x0 = 0.0, y0 = 0.0, z0 = 0.0;  ///< [m] min corner of cell (0,0,0)
  int nx = 0, ny = 0, nz = 0;
  Eigen::VectorXi cell_start;  ///< (nx*ny*nz + 1,) CSR: vertices of cell c are [cell_start[c], cell_start[c+1])
  Eigen::VectorXi vertex_cell; ///< (V,) linear cell index c = (iz*ny + iy)*nx + ix of each vertex

  // Per vertex.
  Points3 positions;          ///< (V,3) [m] cell centre in xy, surface (ground) or voxel centre (aerial) z
  Eigen::VectorXd cost;       ///< (V,) vertex part of Eq. 1, >= 0
  Eigen::VectorXd slope;      ///< (V,) [rad] theta of Eq. 3 (0 for aerial)
  Points3 normals;            ///< (V,3) unit upward surface normal ((0,0,1) for aerial)
  Eigen::VectorXd clearance;  ///< (V,) [m] distance to the nearest relevant obstacle minus the margin; +inf beyond the search radius
  /// (V,) bit k set <=> the oriented footprint at heading slot k
  /// (slot_heading(k)) is free and supported (bits k and k + H/2 agree: the
  /// box is symmetric).  All H bits set for aerial graphs.
  std::vector<std::uint32_t> heading_mask;
  /// (V*D,) neighbour in lattice direction d, or -1.  An entry is set only if
  /// the edge is feasible: step/slope limits; ground: the cells the segment
  /// crosses carry a free level at the segment's height (within max_step),
  /// and the footprint swept along the edge at the edge heading is free
  /// (both end boxes, and with a height change every intermediate pose with
  /// its body band interpolated; docs/planner.md); aerial: inflated segment
  /// clear.
  std::vector<std::int32_t> neighbors;

  /// Obstacle points the footprint is checked against ((M,3) [m]); kept so
  /// footprint_free() can answer on demand for headings between the slots.
  Points3 obstacles;
  /// Broad/narrow-phase checker over `obstacles`, built by build_graph() and
  /// load_graph() (derived data: rebuild it if you edit `obstacles`).
  std::shared_ptr<const FootprintChecker> footprint;
  /// (V*8,) derived per-vertex search data, one 64-byte record per vertex:
  /// x, y, z, cost, sin(theta), w_x, w_y, 0 with w = sin(theta) times the
  /// unit uphill direction.  Built by finalize().
  std::vector<double> search_data;
  /// Derived, ground graphs on the 0.1 m-style lattice only (empty otherwise):
  /// everything the searches read to expand vertex v, in one 128-byte
  /// record, so an expansion loads its own two to three cache lines and no
  /// graph data of its neighbours.  Built by finalize() when
  /// kind is Ground, num_dirs is 8 and every vertex sits at its cell centre
  /// (then the heuristic is computed from the cell indices).
  struct SearchRecord {
    double sin_slope = 0.0;          ///< sin(theta) of Eq. 3
    double uphill_x = 0.0, uphill_y = 0.0;  ///< sin(theta) times the unit uphill xy direction
    std::int32_t ix = 0, iy = 0;     ///< lattice cell column and row
    std::int32_t neighbors[8];       ///< = neighbors[v*8 + d]
    /// cost[n] + config.distance_weight * |p_n - p_v| per direction d: the
    /// query-independent part of C_base (Eqs. 1-2); +inf where there is no edge.
    double step[8];
  };
  std::vector<SearchRecord> search_records;
  /// Derived, with search_records: (V*4,) c(v), sin(theta), w_x, w_y per
  /// vertex (as in search_data), 32 bytes a vertex, so the backward phase of
  /// heading_astar, which reads them for all eight neighbours of each vertex
  /// it expands, loads two vertices per cache line instead of one.
  std::vector<double> search_in;
  /// Derived: every edge u -> v (direction d) has its reverse v -> u
  /// (direction opposite to d).  Enables the backward phase of heading_astar.
  bool symmetric_edges = false;
  /// Derived: (V,) label of each vertex's connected component over the edges
  /// (taken as undirected; the smallest vertex index in the component).
  /// With symmetric_edges, two vertices with different labels are not
  /// connected by any path; the same label is necessary for a path but not
  /// sufficient for the heading search, whose turns the masks restrict.
  std::vector<std::int32_t> component;
  /// Derived: (V,) bit k set <=> the robot can rotate in place at the vertex
  /// from heading slot k to slot k+1 (mod H): both end headings are valid
  /// (heading_mask) and the footprint stays clear at every heading between
  /// (FootprintChecker::sweep_collides).  Bits k and k+H/2 agree.  All H bits
  /// set for aerial graphs and wherever the clearance exceeds r_robot.  The
  /// searches allow a turn only through free arcs.
  std::vector<std::uint32_t> arc_mask;

  /// Recomputes the derived data (footprint, search_data, search_records,
  /// component) from the arrays;
  /// build_graph() and load_graph() call it.  Call it after editing a graph.
  void finalize(bool rebuild_footprint = true);

  int num_vertices() const { return static_cast<int>(positions.rows()); }
  /// Number of directed edges (set neighbour entries).
  long long num_edges() const;
  /// (E,2) directed edges (u, v), ordered by u then direction.
  Eigen::Matrix<int, Eigen::Dynamic, 2, Eigen::RowMajor> edges() const;

  /// Lattice direction table: unit lattice offsets (dx, dy, dz) of direction d.
  Eigen::Vector3i direction(int d) const;
  /// xy heading slot k of direction d (ground: d), or -1 for a vertical
  /// (aerial) direction.
  int direction_slot(int d) const;
  /// H: heading slots of the graph (config.headings ground, 8 aerial).
  int num_headings() const;
  /// Heading [rad] in (-pi, pi] of slot k in [0, H): ground, atan2 of
  /// direction k's cell offset; aerial, k*pi/4.  Throws
  /// std::invalid_argument for a k out of range.
  double slot_heading(int k) const;

  /// Nearest vertex to `p` ((3,) [m]) by 3D Euclidean distance, searching the
  /// lattice cells within `radius` [m]; returns -1 when none lies within it.
  /// `distance` receives the distance [m] (or the distance to the nearest
  /// vertex overall when none is within radius; +inf for an empty graph).
  int nearest_vertex(const Eigen::Vector3d& p, double radius, double* distance) const;
  /// Every vertex within `radius` [m] (3D) of `p`, nearest first (ties by index).
  std::vector<int> vertices_within(const Eigen::Vector3d& p, double radius) const;

  /// Exact footprint test at an arbitrary heading [rad]: the robot's
  /// oriented length x width box (ground; FCL) or disk (aerial) at vertex v is
  /// clear of obstacles.  Thread-safe.  Throws std::invalid_argument for a bad v.
  bool footprint_free(int v, double heading) const;
  /// Can the robot rotate in place at vertex v from heading `from` to `to`
  /// [rad], the shorter way round (either way for a half turn)?  The heading
  /// slots strictly inside the arc must be valid (heading_mask: clear and
  /// supported) and the footprint clear at every heading of the arc (exact
  /// sweep, FootprintChecker::sweep_collides).  The searches' turning rule.
  /// Thread-safe.  Throws std::invalid_argument for a bad v or a non-finite angle.
  bool rotation_free(int v, double from, double to) const;

  /// Verifies every invariant (sizes, index ranges, finite values); throws
  /// std::invalid_argument naming the broken one.
  void check() const;

  /// Bytes held by the graph's arrays.
  std::size_t memory_bytes() const;
};

/// Builds the graph of `map` for `robot` (Sec. 2.1).  Ground graph unless
/// robot.aerial.  Throws std::invalid_argument for an invalid config or
/// profile, or a map whose arrays are inconsistent.  An empty map (no free
/// level) gives an empty graph, not an error.  `cancel` (optional,
/// cancel.hpp) is polled every few milliseconds on the calling thread, also
/// inside the parallel footprint and edge loops; when it says stop,
/// build_graph() throws mmnav::Cancelled.
TraversabilityGraph build_graph(const TraversabilityMap& map, const RobotProfile& robot,
                                const GraphConfig& config = {}, const CancelCheck& cancel = {});

/// Writes `graph` to a binary file (format in docs/planner.md).  Throws
/// std::invalid_argument when the file cannot be written.
void save_graph(const TraversabilityGraph& graph, const std::string& path);
/// Reads a graph written by save_graph().  Throws std::invalid_argument naming
/// the file and what is wrong (missing, truncated, bad magic/version,
/// checksum mismatch, broken invariant).
TraversabilityGraph load_graph(const std::string& path);

/// A single-level TraversabilityMap from a height grid, for callers that
/// already have a 2.5D grid (and for tests and benchmarks).
///   elevation: (ny, nx) [m], row iy, column ix; NaN = no surface in the cell
///   obstacle:  (ny, nx) nonzero = the cell is an obstacle level; it also
///              gets a 2 m pillar of obstacle points at its centre, so it
///              blocks the robot's body, not only its feet
///   obstacle_points: (M,3) [m] obstacle points (e.g. walls), may be empty
/// Slope and normal come from central differences of the elevation (the
/// exact Eq. 3 plane for planar terrain).  Throws std::invalid_argument for
/// mismatched shapes or a bad resolution.
TraversabilityMap heightmap_to_map(const Eigen::MatrixXd& elevation,
                                   const Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>& obstacle,
                                   double resolution, double x0, double y0,
                                   const Points3& obstacle_points);

}  // namespace mmnav

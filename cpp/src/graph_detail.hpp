// Internal helpers shared by the graph builders and the planner (not
// installed, not public API).
#pragma once

#include "mmnav/graph.hpp"
#include "mmnav/plan_types.hpp"

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace mmnav::detail {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

/// Ground lattice directions: slot k has heading k*pi/4.
constexpr std::array<int, 8> kDx8 = {1, 1, 0, -1, -1, -1, 0, 1};
constexpr std::array<int, 8> kDy8 = {0, 1, 1, 1, 0, -1, -1, -1};

/// Heading [rad] of slot k in (-pi, pi].
inline double slot_heading(int k) {
  static const std::array<double, 8> h = {0.0,         kPi / 4,      kPi / 2,  3 * kPi / 4,
                                          kPi,         -3 * kPi / 4, -kPi / 2, -kPi / 4};
  return h[static_cast<std::size_t>(k)];
}

/// Ground lattice of H = 8, 16 or 32 headings: direction d is the cell
/// offset (dx[d], dy[d]) and its heading slot is d; slots are sorted by
/// angle counter-clockwise from +x, so slot k + H/2 is the reverse of slot
/// k.  8: the 8-neighbourhood (kDx8); 16: plus the knight moves (2, 1);
/// 32: plus (3, 1) and (3, 2).  heading[d] = atan2(dy, dx) [rad] in (-pi, pi].
struct GroundLattice {
  int H = 8;
  std::array<int, 32> dx{}, dy{};
  std::array<double, 32> heading{}, length{};  ///< length in cells
  /// Cell offsets, other than the two ends, whose interior the segment
  /// between the cell centres crosses (empty for the 8-neighbourhood).
  std::array<std::vector<std::pair<int, int>>, 32> crossed;
  explicit GroundLattice(int headings);
};
/// The lattice of `headings` (8, 16 or 32; anything else throws
/// std::invalid_argument naming the allowed values).
const GroundLattice& ground_lattice(int headings);

/// Aerial lattice directions (26), enumerated dz, dy, dx in {-1, 0, 1}
/// without (0, 0, 0).
struct Dirs26 {
  std::array<int, 26> dx{}, dy{}, dz{}, slot{};
  Dirs26() {
    int d = 0;
    for (int z = -1; z <= 1; ++z)
      for (int y = -1; y <= 1; ++y)
        for (int x = -1; x <= 1; ++x) {
          if (x == 0 && y == 0 && z == 0) continue;
          dx[d] = x;
          dy[d] = y;
          dz[d] = z;
          slot[d] = -1;
          for (int k = 0; k < 8; ++k)
            if (kDx8[k] == x && kDy8[k] == y) slot[d] = k;
          ++d;
        }
  }
};
const Dirs26& dirs26();

/// Vertical band [z + lo, z + hi] above a ground vertex in which obstacle
/// points touch the body.
inline double band_lo(const TraversabilityGraph& g) {
  return g.config.obstacle_min_height < 0 ? g.robot.max_step : g.config.obstacle_min_height;
}
inline double band_hi(const TraversabilityGraph& g) { return g.robot.height; }

/// Soft collision penalty A*exp(-(d/sigma)^2) (0 for d = +inf).
inline double soft_penalty(const GraphConfig& c, double clearance) {
  if (!std::isfinite(clearance)) return 0.0;
  const double r = std::max(clearance, 0.0) / c.collision_decay;
  return c.collision_penalty * std::exp(-r * r);
}

/// In-place exact squared Euclidean distance transform (Felzenszwalb and
/// Huttenlocher) of an n-dimensional row-major grid of dims `dims` (fastest
/// last); input cells are 0 (occupied) or +inf (empty); output squared
/// distances in cell units.  `cancel`, if given, is polled between lines.
void squared_edt(std::vector<float>& grid, const std::vector<int>& dims, CancelToken* cancel = nullptr);

/// Throws std::invalid_argument if the map's arrays are inconsistent.
void check_map(const TraversabilityMap& map);

/// A ground graph with no vertices on `grid`'s frame (origin, cell size,
/// extent), with `num_dirs` lattice directions.
TraversabilityGraph empty_ground_graph(const TraversabilityGrid& grid, const RobotProfile& robot,
                                       const GraphConfig& config, int num_dirs);

/// The obstacle geometry the ground graph checks footprints against, in this
/// order: obstacle-labelled points, then obstacle (or too steep) levels as
/// points at their cell centre and elevation [m, world frame].
Points3 ground_obstacles(const TraversabilityMap& map, const RobotProfile& robot);

/// The builders poll `cancel` between stages and inside their long loops
/// (parallel loops skip their remaining iterations once it has fired, then
/// throw Cancelled outside the parallel region).
TraversabilityGraph build_ground_graph(const TraversabilityMap& map, const RobotProfile& robot,
                                       const GraphConfig& config, CancelToken& cancel);
/// Per level of a map (level order), what the ground graph's vertex stage
/// finds: build_ground_graph steps 2-4.
struct GroundLevels {
  std::vector<std::uint8_t> cand;   ///< (L,) free, finite, no steeper than max_slope, enough overhead
  std::vector<double> clearance;    ///< (L,) [m] vertex clearance (+inf beyond the search radius)
  std::vector<std::uint32_t> mask;  ///< (L,) heading_mask bits (0: no vertex)
  /// (L,) [m] lower bound of the xy distance to any obstacle point (any z),
  /// +inf where none lies within the raster's reach; the edges' filter
  std::vector<float> lower_bound;
};

/// Steps 2-4 of the ground build (candidates, clearance, heading masks with
/// the support test) on `map`, against `checker` built over `obstacles`
/// (ground_obstacles(map)).  With `cells` ((nx*ny,) flags) only the levels
/// of flagged cells are computed, each exactly as without flags; the other
/// levels are left at cand 0, mask 0, clearance +inf.
GroundLevels ground_levels(const TraversabilityMap& map, const RobotProfile& robot, const GraphConfig& config,
                           const Points3& obstacles, const FootprintChecker& checker,
                           const std::vector<std::uint8_t>* cells, CancelToken& cancel);

/// Step 5 for one vertex: row v of g's per-vertex arrays from level l of
/// `grid` (position at the cell centre and the level's elevation, normal,
/// slope, the given clearance [m] and heading mask, Eq. 1 vertex cost).
void set_ground_vertex(TraversabilityGraph& g, int v, const TraversabilityGrid& grid, int l, double clearance,
                       std::uint32_t mask);

/// Step 6: the edge rows (neighbors) of the vertices `vertices` of g (all
/// when null).  g's per-vertex arrays, cell index, footprint checker and
/// neighbors (sized V*H) must be set for every vertex; `vertex_of` (L,)
/// level -> vertex of g, `level_of` (V,) vertex -> level of `grid`,
/// `lower_bound` (L,) as GroundLevels (needed at the levels of `vertices`).
void ground_edges(TraversabilityGraph& g, const TraversabilityGrid& grid, const std::vector<int>& vertex_of,
                  const std::vector<int>& level_of, const std::vector<float>& lower_bound,
                  const std::vector<int>* vertices, CancelToken& cancel);

/// finalize() of a graph whose vertices `old_of[v] >= 0` carry over from
/// `old` (same position, heading mask and clearance, and no obstacle change
/// within reach): their rotation arcs are copied, the others' computed;
/// every other derived array is computed as finalize() does.
void finalize_patched(TraversabilityGraph& g, const TraversabilityGraph& old, const std::vector<int>& old_of);

TraversabilityGraph build_aerial_graph(const TraversabilityMap& map, const RobotProfile& robot,
                                       const GraphConfig& config, CancelToken& cancel);

/// Builds the cell -> vertex CSR from vertex_cell (sorted by cell).
void build_cell_index(TraversabilityGraph& g);

/// Snaps start and goal [m] to their nearest vertices within
/// `snap_tolerance` [m] into res.start_vertex / goal_vertex and the
/// distances; on failure returns the status (StartInvalid / GoalInvalid)
/// and sets `message`.  Shared by every planner.
std::optional<PlanStatus> snap_endpoints(const TraversabilityGraph& g, const Eigen::Vector3d& start,
                                         const Eigen::Vector3d& goal, double snap_tolerance, PlanResult& res,
                                         std::string& message);

/// "(x, y, z)" with 6 significant digits, for messages.
std::string format_point(const Eigen::Vector3d& p);

/// The misuse checks every planner shares: throws std::invalid_argument when
/// start/goal [m] or a given heading [rad] is not finite.
void validate_query(const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                    std::optional<double> start_heading, std::optional<double> goal_heading);

/// Status message for an endpoint ("start"/"goal") that snapped to no vertex:
/// names the point and its distance `d` [m] to the nearest valid vertex.
std::string snap_failure_message(const char* which, const Eigen::Vector3d& p, double d, int num_vertices,
                                 double snap_tolerance);

/// What patch_ground_graph() did.
struct GraphPatchStats {
  bool full_rebuild = false;        ///< the patch fell back to build_graph on the whole map
  int num_cells_changed = 0;        ///< grid cells whose levels or obstacle points differ between the maps
  int num_cells_obstacles_changed = 0;  ///< of which cells whose obstacle geometry differs
  int num_levels_recomputed = 0;    ///< levels of the new map inside the recomputed halo
  int num_vertices_recomputed = 0;  ///< vertices of the new graph taken from the region build
  /// [m] xy box (x_min, y_min, x_max, y_max) of the changed cells, world
  /// frame; empty (min > max) when none changed.
  Eigen::Vector4d changed_box{kInf, kInf, -kInf, -kInf};
  double seconds_diff = 0.0;    ///< [s] stages 1-3: align, diff of the two maps, dilations
  double seconds_obstacles = 0.0;  ///< [s] stage 4a: obstacle points and footprint checker of the new map
  double seconds_region = 0.0;  ///< [s] stage 4b: clearance, masks and edges of the recomputed vertices
  double seconds_splice = 0.0;  ///< [s] stage 5: the splice of recomputed and old vertices and edges
  double seconds_finish = 0.0;  ///< [s] stage 6: finalize_patched()
};

/// (L,) level -> vertex of a ground graph `g` built from `map` (-1 where a
/// level has no vertex).  Matches each cell's vertices to its levels by
/// elevation, in order.
std::vector<int> ground_level_vertices(const TraversabilityGraph& g, const TraversabilityMap& map);

/// [cells] how far (Chebyshev, in grid cells) a change of one cell's
/// obstacle geometry can reach into the ground graph: clearance search
/// (which bounds the footprint and its rotations), the longest lattice move
/// and its swept box.
int ground_graph_reach(const RobotProfile& robot, const GraphConfig& config, double resolution, int headings);
/// [cells] the same for a change of a cell's levels that leaves its
/// obstacle geometry (ground_obstacles: obstacle points, obstacle and too
/// steep levels) as it is: the support window, the longest lattice move,
/// one more.
int ground_graph_level_reach(const RobotProfile& robot, double resolution, int headings);

/// The ground graph of `new_map`, equal to build_graph(new_map, robot,
/// old_graph.config) (vertex order, every per-vertex array and every edge;
/// positions are recomputed from new_map's grid), computed by rebuilding
/// only the cells within ground_graph_reach() of a cell that differs between
/// `old_map` (which `old_graph` was built from, with `old_level_vertex` =
/// ground_level_vertices(old_graph, old_map)) and `new_map`, and copying
/// the rest from `old_graph`.  `level_vertex` receives
/// ground_level_vertices() of the result.  Falls back to a full build where a
/// patch cannot apply (different resolution or misaligned grids, or a change
/// that covers most of the map).  Throws std::invalid_argument for an aerial
/// graph.
TraversabilityGraph patch_ground_graph(const TraversabilityGraph& old_graph, const std::vector<int>& old_level_vertex,
                                       const TraversabilityMap& old_map, const TraversabilityMap& new_map,
                                       std::vector<int>& level_vertex, GraphPatchStats& stats, CancelToken& cancel);

/// Asks the kernel to back [p, p + bytes) with transparent huge pages
/// (Linux madvise MADV_HUGEPAGE on the 2 MB pages wholly inside the range;
/// a no-op elsewhere or for ranges under 2 MB).  Call it before the memory
/// is first written: the searches touch their 100+ MB arrays at random, and
/// with 4 KB pages most of those accesses miss the TLB.
void advise_huge_pages(const void* p, std::size_t bytes);

/// `bytes` rounded up to whole 2 MB pages, 2 MB aligned, advised as above;
/// free with std::free.  Throws std::bad_alloc.
void* alloc_huge_pages(std::size_t bytes);

}  // namespace mmnav::detail

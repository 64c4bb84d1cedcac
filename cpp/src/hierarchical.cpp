// Hierarchical planning of hierarchical.hpp: the coarse graph, the coarse
// route and its corridor, and the query with its fallback.
#include "mmnav/hierarchical.hpp"

#include "mmnav/heading_astar.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>
#include <queue>
#include <stdexcept>
#include <utility>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace mmnav {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
/// q of Eq. C1's rho: the quantile of the fine vertex costs that stands for a
/// coarse vertex (measured against 0, 0.5 and the mean: docs/planner.md).
constexpr double kLowCostQuantile = 0.25;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Block coordinates of the blocks of k cells per side on the fine lattice.
struct BlockGrid {
  int k = 1, nx = 0, ny = 0, nbx = 0, nby = 0, nbz = 0;

  BlockGrid(const TraversabilityGraph& g, int block)
      : k(block), nx(g.nx), ny(g.ny), nbx((g.nx + block - 1) / block), nby((g.ny + block - 1) / block),
        nbz((std::max(g.nz, 1) + block - 1) / block) {}

  int num_blocks() const { return nbx * nby * nbz; }

  /// Block of the linear cell index c = (iz * ny + iy) * nx + ix.
  int block_of_cell(int c) const {
    const int ix = c % nx, iy = (c / nx) % ny, iz = c / (nx * ny);
    return ((iz / k) * nby + iy / k) * nbx + ix / k;
  }

  /// Calls f(cell) for every lattice cell of block b, in increasing cell index.
  template <class F>
  void for_each_cell(const TraversabilityGraph& g, int b, F&& f) const {
    const int bx = b % nbx, by = (b / nbx) % nby, bz = b / (nbx * nby);
    const int nz = std::max(g.nz, 1);
    for (int iz = bz * k; iz < std::min(nz, (bz + 1) * k); ++iz)
      for (int iy = by * k; iy < std::min(ny, (by + 1) * k); ++iy)
        for (int ix = bx * k; ix < std::min(nx, (bx + 1) * k); ++ix) f((iz * ny + iy) * nx + ix);
  }
};

/// The fine vertices of block b, in increasing index (cells in order, their
/// vertices in CSR order).
void block_vertices(const TraversabilityGraph& g, const BlockGrid& grid, int b, std::vector<int>& out) {
  out.clear();
  grid.for_each_cell(g, b, [&](int c) {
    for (int v = g.cell_start[c]; v < g.cell_start[c + 1]; ++v) out.push_back(v);
  });
}

int find_root(std::vector<int>& parent, int a) {
  while (parent[a] != a) {
    parent[a] = parent[parent[a]];
    a = parent[a];
  }
  return a;
}

/// Per block: its coarse vertices (components) and their sums.
struct BlockPart {
  int components = 0;
  std::vector<double> sums;  // 6 per component: x, y, z, cost (replaced by the quantile), sin(theta), count
};

/// The kLowCostQuantile quantile of c(v) over each component's vertices,
/// times its count, into the cost slot of part.sums (the mean's place).
void low_cost_quantile(const TraversabilityGraph& g, const std::vector<int>& verts, const std::vector<int>& label,
                       BlockPart& part) {
  std::vector<std::vector<double>> costs(static_cast<std::size_t>(part.components));
  for (std::size_t i = 0; i < verts.size(); ++i) costs[label[i]].push_back(g.cost[verts[i]]);
  for (int c = 0; c < part.components; ++c) {
    auto& v = costs[c];
    const std::size_t j = std::min(v.size() - 1, static_cast<std::size_t>(kLowCostQuantile * v.size()));
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(j), v.end());
    part.sums[static_cast<std::size_t>(c) * 6 + 3] = v[j] * part.sums[static_cast<std::size_t>(c) * 6 + 5];
  }
}

/// Labels the components of block b (stage 1 of build_coarse_graph): writes
/// each vertex's component number inside the block to f2c and returns the
/// block's component sums.  Components are numbered by their first vertex.
BlockPart label_block(const TraversabilityGraph& g, const std::vector<int>& vblock, const BlockGrid& grid, int b,
                      std::vector<int>& verts, std::vector<int>& parent, std::vector<std::int32_t>& f2c) {
  block_vertices(g, grid, b, verts);
  BlockPart part;
  if (verts.empty()) return part;
  const int m = static_cast<int>(verts.size());
  for (int i = 0; i < m; ++i) f2c[verts[i]] = i;  // local index, replaced below
  parent.resize(m);
  std::iota(parent.begin(), parent.end(), 0);
  const int D = g.num_dirs;
  for (int i = 0; i < m; ++i) {
    const int v = verts[i];
    for (int d = 0; d < D; ++d) {
      const int n = g.neighbors[static_cast<std::size_t>(v) * D + d];
      if (n < 0 || vblock[n] != b) continue;
      const int ra = find_root(parent, i), rb = find_root(parent, f2c[n]);
      if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
    }
  }
  std::vector<int> label(m, -1);
  for (int i = 0; i < m; ++i) {
    const int r = find_root(parent, i);
    if (label[r] < 0) label[r] = part.components++;
    label[i] = label[r];
  }
  part.sums.assign(static_cast<std::size_t>(part.components) * 6, 0.0);
  for (int i = 0; i < m; ++i) {
    const int v = verts[i];
    double* s = &part.sums[static_cast<std::size_t>(label[i]) * 6];
    s[0] += g.positions(v, 0);
    s[1] += g.positions(v, 1);
    s[2] += g.positions(v, 2);
    s[3] += g.cost[v];
    s[4] += std::sin(g.slope[v]);
    s[5] += 1.0;
  }
  for (int i = 0; i < m; ++i) f2c[verts[i]] = label[i];
  low_cost_quantile(g, verts, label, part);
  return part;
}

/// The sorted, distinct coarse edges out of the coarse vertices of block b
/// (stage 3 of build_coarse_graph), grouped per source in `out`.
void block_edges(const TraversabilityGraph& g, const CoarseGraph& cg, const std::vector<int>& verts, int first,
                 int count, std::vector<std::vector<std::int32_t>>& out) {
  out.assign(static_cast<std::size_t>(count), {});
  const int D = g.num_dirs;
  for (int v : verts) {
    const int a = cg.fine_to_coarse[v];
    for (int d = 0; d < D; ++d) {
      const int n = g.neighbors[static_cast<std::size_t>(v) * D + d];
      if (n < 0 || cg.fine_to_coarse[n] == a) continue;
      out[static_cast<std::size_t>(a - first)].push_back(cg.fine_to_coarse[n]);
    }
  }
  for (auto& e : out) {
    std::sort(e.begin(), e.end());
    e.erase(std::unique(e.begin(), e.end()), e.end());
  }
}

int thread_count(const TraversabilityGraph& g) {
#ifdef _OPENMP
  return g.config.num_threads > 0 ? g.config.num_threads : omp_get_max_threads();
#else
  (void)g;
  return 1;
#endif
}

void check_coarse(const TraversabilityGraph& graph, const CoarseGraph& coarse) {
  if (!coarse.matches(graph))
    throw std::invalid_argument("coarse graph was built from another graph (" + std::to_string(coarse.fine_vertices) +
                                " vertices, " + std::to_string(coarse.nx) + " x " + std::to_string(coarse.ny) +
                                " cells), not from this one (" + std::to_string(graph.num_vertices()) +
                                " vertices, " + std::to_string(graph.nx) + " x " + std::to_string(graph.ny) +
                                " cells)");
}

/// D of Eq. C1: the lattice distance [m] between two points, octile in xy on
/// a ground graph, its 3D analogue on an aerial one (both norms).
double lattice_distance(const TraversabilityGraph& g, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  double m[3] = {std::abs(a.x() - b.x()), std::abs(a.y() - b.y()),
                 g.kind == GraphKind::Aerial ? std::abs(a.z() - b.z()) : 0.0};
  std::sort(m, m + 3);
  return m[2] + (std::sqrt(2.0) - 1.0) * m[1] + (std::sqrt(3.0) - std::sqrt(2.0)) * m[0];
}

/// N of Eq. C1: the lattice steps between two points, max(|dx|, |dy|[, |dz|]) / res.
double lattice_steps(const TraversabilityGraph& g, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  double s = std::max(std::abs(a.x() - b.x()), std::abs(a.y() - b.y()));
  if (g.kind == GraphKind::Aerial) s = std::max(s, std::abs(a.z() - b.z()));
  return s / g.resolution;
}

/// The coarse vertices of the fine vertices within snap_tolerance plus half
/// a cell diagonal of p (plan_graph() snaps, and may reconnect, within that).
std::vector<std::int32_t> endpoint_candidates(const TraversabilityGraph& g, const CoarseGraph& cg,
                                              const Eigen::Vector3d& p, const PlannerConfig& config) {
  const double slack = 0.5 * std::sqrt(2.0) * g.resolution;
  std::vector<std::int32_t> out;
  for (int v : g.vertices_within(p, config.snap_tolerance + slack)) out.push_back(cg.fine_to_coarse[v]);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

/// Coarse A* (Eq. C1 edge costs, Eq. C2 heuristic) from every start
/// candidate to the nearest goal candidate; fills route, cost, expansions.
void coarse_astar(const TraversabilityGraph& g, const CoarseGraph& cg, const std::vector<std::int32_t>& starts,
                  const std::vector<std::int32_t>& goals, const PlannerConfig& config, const CancelCheck& cancel,
                  CoarseRoute& out) {
  const int C = cg.num_vertices();
  const double w_dist = g.config.distance_weight;
  std::vector<double> gval(static_cast<std::size_t>(C), kInf);
  std::vector<std::int32_t> parent(static_cast<std::size_t>(C), -1);
  std::vector<char> is_goal(static_cast<std::size_t>(C), 0), closed(static_cast<std::size_t>(C), 0);
  for (int t : goals) is_goal[t] = 1;
  auto rho = [&](int a) { return cg.low_cost[a] + config.terrain_weight * cg.mean_sin_slope[a]; };
  auto pos = [&](int a) -> Eigen::Vector3d { return cg.centroid.row(a).transpose(); };
  auto h = [&](int a) {
    double best = kInf;
    for (int t : goals) best = std::min(best, lattice_distance(g, pos(a), pos(t)));
    return w_dist * best;
  };
  using Entry = std::pair<double, std::int32_t>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> open;
  for (int s : starts) {
    gval[s] = 0.0;
    open.emplace(h(s), s);
  }
  CancelToken token(cancel);
  int goal = -1;
  while (!open.empty()) {
    const auto [f, a] = open.top();
    open.pop();
    if (closed[a]) continue;
    closed[a] = 1;
    ++out.expansions;
    if ((out.expansions & 1023) == 0) token.throw_if_cancelled();
    if (is_goal[a]) {
      goal = a;
      break;
    }
    const Eigen::Vector3d pa = pos(a);
    for (int e = cg.edge_start[a]; e < cg.edge_start[a + 1]; ++e) {
      const int b = cg.edge_target[e];
      if (closed[b]) continue;
      const Eigen::Vector3d pb = pos(b);
      const double step = w_dist * lattice_distance(g, pa, pb) + lattice_steps(g, pa, pb) * 0.5 * (rho(a) + rho(b));
      if (gval[a] + step < gval[b]) {
        gval[b] = gval[a] + step;
        parent[b] = a;
        open.emplace(gval[b] + h(b), b);
      }
    }
  }
  if (goal < 0) return;
  out.found = true;
  out.cost = gval[goal];
  for (int a = goal; a >= 0; a = parent[a]) out.route.push_back(a);
  std::reverse(out.route.begin(), out.route.end());
}

/// The corridor mask: every fine vertex of the blocks within r blocks
/// (Chebyshev, in x, y and, aerial, z) of a block in `seeds`.
void corridor_mask(const TraversabilityGraph& g, const CoarseGraph& cg, const std::vector<std::int32_t>& seeds, int r,
                   CoarseRoute& out) {
  const BlockGrid grid(g, cg.block);
  std::vector<char> marked(static_cast<std::size_t>(grid.num_blocks()), 0);
  std::vector<int> blocks;
  const int rz = g.kind == GraphKind::Aerial ? r : 0;
  for (int a : seeds) {
    const int b = cg.vertex_block[a];
    const int bx = b % grid.nbx, by = (b / grid.nbx) % grid.nby, bz = b / (grid.nbx * grid.nby);
    for (int z = std::max(0, bz - rz); z <= std::min(grid.nbz - 1, bz + rz); ++z)
      for (int y = std::max(0, by - r); y <= std::min(grid.nby - 1, by + r); ++y)
        for (int x = std::max(0, bx - r); x <= std::min(grid.nbx - 1, bx + r); ++x) {
          const int nb = (z * grid.nby + y) * grid.nbx + x;
          if (!marked[nb]) {
            marked[nb] = 1;
            blocks.push_back(nb);
          }
        }
  }
  out.allowed.assign(static_cast<std::size_t>(g.num_vertices()), 0);
  for (int b : blocks)
    grid.for_each_cell(g, b, [&](int c) {
      for (int v = g.cell_start[c]; v < g.cell_start[c + 1]; ++v) out.allowed[v] = 1;
      out.corridor_vertices += g.cell_start[c + 1] - g.cell_start[c];
    });
}

/// The limits left for the fallback search after the corridor search spent
/// `elapsed` seconds and `expansions` expansions.
PlannerConfig remaining_limits(const PlannerConfig& config, double elapsed, long long expansions) {
  PlannerConfig rest = config;
  rest.time_limit = std::max(config.time_limit - elapsed, 1e-6);
  rest.max_expansions = std::max(config.max_expansions - expansions, 1LL);
  return rest;
}

}  // namespace

std::size_t CoarseGraph::memory_bytes() const {
  return fine_to_coarse.size() * 4 + static_cast<std::size_t>(centroid.size()) * 8 +
         static_cast<std::size_t>(low_cost.size() + mean_sin_slope.size()) * 8 +
         (vertex_block.size() + edge_start.size() + edge_target.size()) * 4;
}

std::uint64_t fine_fingerprint(const TraversabilityGraph& g) {
  std::uint64_t h = 1469598103934665603ULL;  // FNV-1a over the sampled values
  auto mix = [&](std::uint64_t x) {
    for (int i = 0; i < 8; ++i) {
      h ^= (x >> (8 * i)) & 0xFFu;
      h *= 1099511628211ULL;
    }
  };
  mix(static_cast<std::uint64_t>(g.num_vertices()));
  mix(static_cast<std::uint64_t>(g.num_dirs));
  const std::size_t n = g.neighbors.size(), step = std::max<std::size_t>(1, n / 4096);
  for (std::size_t i = 0; i < n; i += step) mix(static_cast<std::uint32_t>(g.neighbors[i]));
  const auto c = static_cast<std::size_t>(g.cell_start.size()), cstep = std::max<std::size_t>(1, c / 4096);
  for (std::size_t i = 0; i < c; i += cstep) mix(static_cast<std::uint32_t>(g.cell_start[static_cast<Eigen::Index>(i)]));
  return h;
}

bool CoarseGraph::matches(const TraversabilityGraph& g) const {
  return fine_vertices == g.num_vertices() && fine_fingerprint == mmnav::fine_fingerprint(g) && nx == g.nx && ny == g.ny &&
         nz == g.nz && resolution == g.resolution && x0 == g.x0 && y0 == g.y0 && z0 == g.z0 &&
         fine_to_coarse.size() == static_cast<std::size_t>(g.num_vertices());
}

CoarseGraph build_coarse_graph(const TraversabilityGraph& g, int block, const CancelCheck& cancel) {
  if (block < 1) throw std::invalid_argument("block must be >= 1 [cells], got " + std::to_string(block));
  const auto t0 = std::chrono::steady_clock::now();
  const BlockGrid grid(g, block);
  const int V = g.num_vertices(), B = grid.num_blocks();
  CoarseGraph cg;
  cg.block = block;
  cg.nbx = grid.nbx;
  cg.nby = grid.nby;
  cg.nbz = grid.nbz;
  cg.fine_vertices = V;
  cg.fine_fingerprint = fine_fingerprint(g);
  cg.nx = g.nx;
  cg.ny = g.ny;
  cg.nz = g.nz;
  cg.resolution = g.resolution;
  cg.x0 = g.x0;
  cg.y0 = g.y0;
  cg.z0 = g.z0;
  cg.fine_to_coarse.assign(static_cast<std::size_t>(V), -1);
  std::vector<int> vblock(static_cast<std::size_t>(V));
  const int threads = thread_count(g);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int v = 0; v < V; ++v) vblock[v] = grid.block_of_cell(g.vertex_cell[v]);

  // Stage 1: components per block, in parallel (blocks own disjoint vertices).
  CancelToken token(cancel);
  std::vector<BlockPart> parts(static_cast<std::size_t>(B));
#pragma omp parallel num_threads(threads)
  {
    std::vector<int> verts, parent;
#pragma omp for schedule(dynamic, 64)
    for (int b = 0; b < B; ++b) {
      if (token.cancelled()) continue;
      parts[b] = label_block(g, vblock, grid, b, verts, parent, cg.fine_to_coarse);
    }
  }
  token.throw_if_cancelled();

  // Stage 2: number the coarse vertices block by block; centroids and means.
  std::vector<int> first(static_cast<std::size_t>(B) + 1, 0);
  for (int b = 0; b < B; ++b) first[b + 1] = first[b] + parts[b].components;
  const int C = first[B];
  cg.centroid.resize(C, 3);
  cg.low_cost.resize(C);
  cg.mean_sin_slope.resize(C);
  cg.vertex_block.resize(static_cast<std::size_t>(C));
  for (int b = 0; b < B; ++b)
    for (int i = 0; i < parts[b].components; ++i) {
      const double* s = &parts[b].sums[static_cast<std::size_t>(i) * 6];
      const int a = first[b] + i;
      cg.centroid.row(a) << s[0] / s[5], s[1] / s[5], s[2] / s[5];
      cg.low_cost[a] = s[3] / s[5];
      cg.mean_sin_slope[a] = s[4] / s[5];
      cg.vertex_block[a] = b;
    }
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int v = 0; v < V; ++v) cg.fine_to_coarse[v] += first[vblock[v]];
  parts.clear();
  token.throw_if_cancelled();

  // Stage 3: coarse edges, per block in parallel, then concatenated in order.
  std::vector<std::vector<std::vector<std::int32_t>>> edges(static_cast<std::size_t>(B));
#pragma omp parallel num_threads(threads)
  {
    std::vector<int> verts;
#pragma omp for schedule(dynamic, 64)
    for (int b = 0; b < B; ++b) {
      if (token.cancelled() || first[b + 1] == first[b]) continue;
      block_vertices(g, grid, b, verts);
      block_edges(g, cg, verts, first[b], first[b + 1] - first[b], edges[b]);
    }
  }
  token.throw_if_cancelled();
  cg.edge_start.assign(static_cast<std::size_t>(C) + 1, 0);
  for (int b = 0; b < B; ++b)
    for (std::size_t i = 0; i < edges[b].size(); ++i) {
      const int a = first[b] + static_cast<int>(i);
      cg.edge_start[a + 1] = cg.edge_start[a] + static_cast<int>(edges[b][i].size());
      cg.edge_target.insert(cg.edge_target.end(), edges[b][i].begin(), edges[b][i].end());
    }
  cg.build_time_s = seconds_since(t0);
  return cg;
}

bool uses_hierarchical(const TraversabilityGraph& graph, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                       const std::string& algorithm, const PlannerConfig& config) {
  config.validate();
  if (config.hierarchical == "off") return false;
  const bool graph_search = !is_ompl_algorithm(algorithm);
  if (config.hierarchical == "on") {
    if (!graph_search)
      throw std::invalid_argument("planner.hierarchical is 'on', but algorithm '" + algorithm +
                                  "' is not a graph search (heading_astar, astar, dijkstra)");
    return true;
  }
  const double dxy = std::hypot(goal.x() - start.x(), goal.y() - start.y());
  return graph_search && graph.num_vertices() >= config.hierarchical_min_vertices &&
         dxy >= config.hierarchical_min_distance;
}

CoarseRoute coarse_route(const TraversabilityGraph& graph, const CoarseGraph& coarse, const Eigen::Vector3d& start,
                         const Eigen::Vector3d& goal, const PlannerConfig& config, const CancelCheck& cancel) {
  check_coarse(graph, coarse);
  CoarseRoute out;
  const std::vector<std::int32_t> starts = endpoint_candidates(graph, coarse, start, config);
  const std::vector<std::int32_t> goals = endpoint_candidates(graph, coarse, goal, config);
  if (starts.empty() || goals.empty()) return out;
  coarse_astar(graph, coarse, starts, goals, config, cancel, out);
  if (!out.found) return out;
  std::vector<std::int32_t> seeds = out.route;
  seeds.insert(seeds.end(), starts.begin(), starts.end());
  seeds.insert(seeds.end(), goals.begin(), goals.end());
  corridor_mask(graph, coarse, seeds, config.hierarchical_corridor, out);
  return out;
}

PlanResult plan_hierarchical(const TraversabilityGraph& graph, const CoarseGraph& coarse,
                             const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                             std::optional<double> start_heading, std::optional<double> goal_heading,
                             const std::string& algorithm, const PlannerConfig& config, const CancelCheck& cancel) {
  config.validate();
  if (!start.allFinite() || !goal.allFinite())  // plan_graph() names the bad input
    return plan_graph(graph, start, goal, start_heading, goal_heading, algorithm, config, cancel);
  const auto t0 = std::chrono::steady_clock::now();
  const CoarseRoute route = coarse_route(graph, coarse, start, goal, config, cancel);
  const double coarse_time = seconds_since(t0);
  PlanResult r;
  long long fine_expansions = 0;
  bool fell_back = true;
  if (route.found) {
    r = plan_graph_restricted(graph, route.allowed, start, goal, start_heading, goal_heading, algorithm, config,
                              cancel);
    fine_expansions = r.expansions;
    fell_back = r.status != PlanStatus::Found;
  }
  if (fell_back) {
    r = plan_graph(graph, start, goal, start_heading, goal_heading, algorithm,
                   remaining_limits(config, seconds_since(t0), fine_expansions), cancel);
    r.expansions += fine_expansions;
  }
  r.hierarchical = true;
  r.hierarchical_fallback = fell_back;
  r.coarse_time_s = coarse_time;
  r.coarse_expansions = route.expansions;
  r.corridor_vertices = route.corridor_vertices;
  r.time_s = seconds_since(t0);
  return r;
}

}  // namespace mmnav

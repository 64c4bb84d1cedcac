// Heading-aware A*, its Dijkstra reference and the vertex-only A* baseline
// (paper Algorithm 1, Eqs. 4-7): plan_graph().  See heading_astar.hpp for the
// cost model.
#include "mmnav/heading_astar.hpp"

#include "graph_detail.hpp"
#include "mmnav/footprint.hpp"
#include "mmnav/validation.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <sstream>
#include <type_traits>

namespace mmnav {

using detail::kInf;
using detail::kPi;

namespace {

constexpr std::uint32_t kNone = 0xFFFFFFFFu;
// Two cache lines' worth; not forced onto line boundaries (alignas(64) measured
// ~3 % slower for astar in bench_planner, within run-to-run noise).
static_assert(sizeof(TraversabilityGraph::SearchRecord) == 128, "a search record is 128 bytes");
constexpr int kSlots = 9;  // 8 edge headings + "start heading"
constexpr int kGoalClasses = 17;  // 8 lattice directions, 8 sectors between them, "at the goal"

/// Direction class of the cell offset (dx, dy) from a vertex to the goal:
/// 2d when it lies along lattice direction d (slot heading d*pi/4), 2d+1
/// when it lies strictly between directions d and d+1, 16 for (0, 0).
int goal_class(int dx, int dy) {
  if (dx == 0 && dy == 0) return 16;
  const int ax = std::abs(dx), ay = std::abs(dy);
  if (dy == 0) return dx > 0 ? 0 : 8;
  if (dx == 0) return dy > 0 ? 4 : 12;
  if (ax == ay) return dx > 0 ? (dy > 0 ? 2 : 14) : (dy > 0 ? 6 : 10);
  if (dx > 0 && dy > 0) return ax > ay ? 1 : 3;
  if (dx < 0 && dy > 0) return ay > ax ? 5 : 7;
  if (dx < 0) return ax > ay ? 9 : 11;
  return ay > ax ? 13 : 15;
}


/// Is the in-place rotation from slot a to slot b free, given `arcs` (bit j:
/// the rotation from slot j to slot j+1 is free, graph.hpp arc_mask)?  It
/// takes the shorter way round, either way for a half turn.
bool arcs_free(std::uint8_t arcs, int a, int b) {
  const int up = (b - a + 8) % 8;  // slots passed turning counter-clockwise
  auto ccw = [&] {
    for (int j = 0; j < up; ++j)
      if (!((arcs >> ((a + j) % 8)) & 1u)) return false;
    return true;
  };
  auto cw = [&] {
    for (int j = 1; j <= 8 - up; ++j)
      if (!((arcs >> ((a - j + 8) % 8)) & 1u)) return false;
    return true;
  };
  if (up == 0) return true;
  if (up < 4) return ccw();
  if (up > 4) return cw();
  return ccw() || cw();
}

struct TurnTable {
  std::array<std::array<std::uint8_t, 64>, 256> ok{};
  TurnTable() {
    for (int m = 0; m < 256; ++m)
      for (int a = 0; a < 8; ++a)
        for (int b = 0; b < 8; ++b) ok[m][a * 8 + b] = arcs_free(static_cast<std::uint8_t>(m), a, b);
  }
};
const TurnTable& turn_table() {
  static const TurnTable t;
  return t;
}


struct HeapEntry {
  double f;       // priority: g + h
  float g;        // g when pushed, to recognise a stale entry (the state's g has improved since)
  std::uint32_t s;
};

/// The searches' priority queue: a radix heap (Ahuja, Mehlhorn, Orlin and
/// Tarjan 1990) over coarse keys, last-in first-out within a coarse key.
///
/// A key f >= 0 orders like its IEEE-754 bit pattern; the pattern's top
/// 64 - kFineBits bits are its coarse key, which groups keys that agree to
/// about 2^-(52 - kFineBits) relative (2.4e-4 with kFineBits = 40: 0.03 on a
/// cost of 130).  Entries of the current (smallest) coarse key sit on a
/// stack, `now_`; an entry of a larger coarse key c sits in radix bucket
/// b = index of the highest bit in which c differs from the current one.  A
/// pop takes the top of the stack; when the stack is empty, the smallest
/// non-empty bucket is scanned once and redistributed, the entries of its
/// smallest coarse key becoming the new stack.  Each entry moves a few times
/// at most, every operation is a vector push or pop, and there is no
/// sifting.  kFineBits trades moves against out-of-order expansions: on the
/// issue-3 benchmark 40 re-expands 0.7 % (astar) to 4 % (heading_astar) of
/// the states and was the fastest of 30 to 42.
///
/// Pops come in the order of the coarse keys, not of the keys themselves:
/// within one coarse key the order is arbitrary.  The searches below are
/// therefore label-correcting (a state whose g improves after its expansion
/// is expanded again) and stop only when no entry left can lead to a better
/// solution, `all_above(best)`; so the result is exactly optimal, whatever
/// the order inside a coarse key.  A key pushed below the current coarse key
/// (heading_astar's bound may be inconsistent) joins the stack and is popped
/// before any larger coarse key: nothing is ever lost.
class BucketQueue {
 public:
  void push(const HeapEntry& e) {
    const std::uint64_t k = key_bits(e.f);
    const std::uint64_t c = k >> kFineBits;
    if (c <= cur_) now_.push_back({k, e.g, e.s});
    else bucket_[bucket_of(c)].push_back({k, e.g, e.s});
    ++size_;
  }
  HeapEntry pop() {  // requires !empty()
    if (now_.empty()) refill();
    const Item it = now_.back();
    now_.pop_back();
    --size_;
    double f;
    std::memcpy(&f, &it.key, sizeof f);
    return {f, it.g, it.s};
  }
  bool empty() const { return size_ == 0; }
  /// Every entry left has a key > f: none can reach a goal at a cost below f
  /// (with an admissible heuristic).
  bool all_above(double f) const { return now_.empty() && cur_ >= (key_bits(f) >> kFineBits); }
  void clear() {
    for (auto& b : bucket_) b.clear();
    now_.clear();
    size_ = 0;
    cur_ = 0;
  }
  std::size_t bytes() const {
    std::size_t n = now_.capacity() * sizeof(Item);
    for (const auto& b : bucket_) n += b.capacity() * sizeof(Item);
    return n;
  }

 private:
  static constexpr int kFineBits = 40;
  struct Item {
    std::uint64_t key;  // bit pattern of f
    float g;
    std::uint32_t s;
  };
  static std::uint64_t key_bits(double f) {
    // Keys are >= 0 up to rounding: a step whose terms cancel (w_dist = 0,
    // uphill_bias = 1, straight downhill) can leave -1e-17, whose sign bit
    // would sort it after every positive key.  -0.0 also becomes +0.0.
    if (!(f > 0.0)) f = 0.0;
    std::uint64_t k;
    std::memcpy(&k, &f, sizeof k);
    return k;
  }
  int bucket_of(std::uint64_t c) const { return 64 - __builtin_clzll(c ^ cur_); }  // c > cur_
  void refill() {
    int i = 1;
    while (bucket_[i].empty()) ++i;
    std::vector<Item>& src = bucket_[i];
    std::uint64_t m = src[0].key >> kFineBits;
    for (const Item& it : src) m = std::min(m, it.key >> kFineBits);
    cur_ = m;
    for (const Item& it : src) {
      const std::uint64_t c = it.key >> kFineBits;
      if (c == m) now_.push_back(it);
      else bucket_[bucket_of(c)].push_back(it);
    }
    src.clear();
  }
  std::array<std::vector<Item>, 64 - kFineBits + 1> bucket_;
  std::vector<Item> now_;  // entries of coarse key <= cur_ (a stack)
  std::uint64_t cur_ = 0;  // the current coarse key: every bucketed entry's is larger
  std::size_t size_ = 0;
};
static_assert(sizeof(HeapEntry) == 16, "compact queue entries");

/// Per-thread search buffers, reused across queries.  Invariant between
/// queries: every g entry is +inf (reset via the touched list).
#pragma pack(push, 4)
struct SNode {  // one (vertex, heading) state: g and parent in 12 bytes, one cache line per relaxation
  double g = kInf;               // best cost so far (+inf = unseen)
  std::uint32_t parent = kNone;  // predecessor state
};
#pragma pack(pop)
static_assert(sizeof(SNode) == 12, "12-byte state nodes");
struct Workspace {
  std::vector<SNode> node;
  std::vector<std::uint32_t> touched;  // states whose g was set, to reset them
  BucketQueue heap;                    // queue with lazy deletion
  void ensure(std::size_t n) {
    if (node.size() < n) node.resize(n);
  }
  void reset() {
    for (auto s : touched) node[s].g = kInf;
    touched.clear();
    heap.clear();
  }
  std::size_t bytes() const { return node.capacity() * sizeof(SNode) + touched.capacity() * 4 + heap.bytes(); }
};
/// Vertex-search buffers: one 16-byte node per vertex, so a relaxation
/// touches one cache line for g and parent.  A node belongs to the current
/// query only if its stamp is the query's epoch (else its g is +inf), so
/// nothing is reset between queries and no touched list is kept.
struct VNode {
  double g = kInf;
  std::uint32_t parent = kNone;
  std::uint32_t stamp = 0;
};
struct VertexWorkspace {
  std::vector<VNode> node;
  std::uint32_t epoch = 1;
  BucketQueue heap;
  void ensure(std::size_t n) {
    if (node.size() < n) node.resize(n);
  }
  double g(std::size_t v) const { return node[v].stamp == epoch ? node[v].g : kInf; }
  /// Sets v's g and parent (and makes v part of this query).
  void set(std::size_t v, double gv, std::uint32_t parent) { node[v] = {gv, parent, epoch}; }
  void reset() {
    if (++epoch == 0) {  // wrapped after 2^32 queries: clear every stamp once
      for (auto& nd : node) nd.stamp = 0;
      epoch = 1;
    }
    heap.clear();
  }
  std::size_t bytes() const { return node.capacity() * sizeof(VNode) + heap.bytes(); }
};

// Two buffer sets per thread: (vertex, heading) states and plain vertices.
thread_local Workspace tls_states;
thread_local VertexWorkspace tls_vertices;

template <class W>
struct WorkspaceGuard {
  W& w;
  ~WorkspaceGuard() { w.reset(); }
};

/// Everything a query needs, precomputed once.
struct Query {
  const TraversabilityGraph& G;
  const PlannerConfig& cfg;
  int D;
  int s = -1, t = -1;           // start and goal vertex
  bool has_start_heading = false;
  double start_heading = 0.0;
  bool has_goal_heading = false;
  double goal_heading = 0.0;
  bool hard = false, soft = false;
  double w_dist, w_psi, w_terrain, beta, eps, w_h;
  bool grid_h;
  std::array<int, 26> slot{};
  std::array<double, 26> ux{}, uy{};  // unit xy direction of each lattice direction (0 for vertical)
  std::array<std::array<double, kSlots>, kSlots> turn{};  // [rad] |turn| from slot a to slot b
  std::array<std::uint8_t, 8> start_turn_ok{};
  std::array<double, kSlots> h_head{};    // heuristic heading term per slot
  std::array<double, kSlots> terminal{};  // goal terminal cost per arrival slot (inf = not a goal)
  std::array<double, kSlots> final_turn{};  // [rad] signed in-place goal turn per arrival slot
  /// [rad] least turning of any lattice path from a state of slot k to the
  /// goal, by the goal's direction class (goal_class); see fill_turn_bounds.
  std::array<std::array<double, kSlots>, kGoalClasses> turn_lb{};
  Eigen::Vector3d pg;
  const double* hot = nullptr;   // graph.search_data: 8 doubles per vertex
  const std::uint8_t* arcs = nullptr;  // graph.arc_mask: free in-place rotation arcs per vertex
  /// graph.search_records (ground lattice fast path) or nullptr.
  const TraversabilityGraph::SearchRecord* rec = nullptr;
  int gx = 0, gy = 0;  // goal cell (fast path)
  double res = 0.0;    // [m] lattice spacing (fast path)

  /// Octile lattice distance [m] between cells (ix, iy) and (jx, jy): the
  /// "grid" D of a ground vertex, computed from the cell indices.
  double octile_cells(int ix, int iy, int jx, int jy) const {
    const double dx = std::abs(ix - jx), dy = std::abs(iy - jy);
    return res * (std::max(dx, dy) + (std::sqrt(2.0) - 1.0) * std::min(dx, dy));
  }
  std::array<int, 26> opp{};  // lattice direction opposite to d

  Query(const TraversabilityGraph& g, const PlannerConfig& c) : G(g), cfg(c), D(g.num_dirs) {}

  double slot_angle(int k) const { return k < 8 ? detail::slot_heading(k) : start_heading; }

  double dist_h(int v) const { return dist_to(v, pg); }

  /// Lower bound D of the path length from vertex v to point p [m].
  double dist_to(int v, const Eigen::Vector3d& target) const {
    const double* p = hot + static_cast<std::size_t>(v) * 8;
    const double dx = std::abs(p[0] - target.x()), dy = std::abs(p[1] - target.y()),
                 dz = std::abs(p[2] - target.z());
    if (!grid_h) return std::sqrt(dx * dx + dy * dy + dz * dz);
    if (G.kind == GraphKind::Ground) {
      // Octile xy distance: the shortest 8-connected lattice path; 3D edge
      // lengths are never shorter than their xy run.
      const double a = std::max(dx, dy), b = std::min(dx, dy);
      return a + (std::sqrt(2.0) - 1.0) * b;
    }
    double m[3] = {dx, dy, dz};
    std::sort(m, m + 3);
    return m[2] + (std::sqrt(2.0) - 1.0) * m[1] + (std::sqrt(3.0) - std::sqrt(2.0)) * m[0];
  }

  double h(int v, int k) const { return eps * (w_dist * dist_h(v) + w_h * h_head[k]); }

  /// C_slope of leaving v along lattice direction d (Eq. 5, made >= 0):
  /// w_terrain * sin(theta) * (1 + beta * cos(phi)), phi the angle between
  /// the move's xy direction and the uphill direction at v.
  double terrain(int v, int d) const {
    const double* p = hot + static_cast<std::size_t>(v) * 8;
    return w_terrain * (p[4] + beta * (ux[d] * p[5] + uy[d] * p[6]));
  }

  double edge_len(int v, int n) const {
    const double dz = hot[static_cast<std::size_t>(n) * 8 + 2] - hot[static_cast<std::size_t>(v) * 8 + 2];
    const double dx = hot[static_cast<std::size_t>(n) * 8] - hot[static_cast<std::size_t>(v) * 8];
    const double dy = hot[static_cast<std::size_t>(n) * 8 + 1] - hot[static_cast<std::size_t>(v) * 8 + 1];
    return std::sqrt(dx * dx + dy * dy + dz * dz);
  }

  bool turn_allowed(int v, int a, int b) const {
    const std::uint8_t m = arcs[v];
    if (m == 0xFF || a == b) return true;
    if (a < 8) return turn_table().ok[m][a * 8 + b] != 0;
    if (!has_start_heading) return true;
    return b < 8 ? start_turn_ok[b] != 0 : true;
  }
};

/// Query::turn_lb, a lower bound on the turning [rad] of every ground
/// lattice path from a state (v, k) to the goal t, by the class of t's
/// offset from v.  The path's edge headings h_1..h_m must have t - v in
/// their cone, and it turns (shorter way round) from k through them, so
/// its turning is at least the length of a connected arc holding k and
/// every h_i.  Along lattice direction d the arc must reach d (or span more
/// than d's neighbours): angdist(k, d).  Strictly inside the 45 deg sector
/// [a, b] the cone needs an arc of headings covering [a, b], or one of at
/// least pi: min(dist(k, [a, b]) + pi/4, pi).  Slot 8 without a start
/// heading turns for free onto its first edge.  With w_psi times it, the
/// heuristic stays admissible (docs/planner.md).
void fill_turn_bounds(Query& q) {
  const double quarter = detail::kPi / 4;
  for (int c = 0; c < kGoalClasses; ++c)
    for (int k = 0; k < kSlots; ++k) {
      const bool defined = k < 8 || q.has_start_heading;
      double lb = 0.0;
      if (c < 16) {
        const double a = (c / 2) * quarter;
        const double from_a = wrap_angle(q.slot_angle(k) - a);
        if (c % 2 == 0) {
          lb = defined ? std::abs(from_a) : 0.0;
        } else {
          const double off = (from_a >= 0.0 && from_a <= quarter)
                                 ? 0.0
                                 : std::min(std::abs(from_a), std::abs(wrap_angle(q.slot_angle(k) - a - quarter)));
          lb = std::min((defined ? off : 0.0) + quarter, detail::kPi);
        }
      }
      q.turn_lb[static_cast<std::size_t>(c)][static_cast<std::size_t>(k)] = lb;
    }
}

/// When the nearest vertices of start and goal lie in different connected
/// components, snaps instead to the closest pair (least summed distance) that
/// shares a component, among the vertices at most half a lattice cell
/// diagonal farther than the nearest one: a narrow corridor's centre column
/// can be a dead end for a robot that cannot strafe, while the column beside
/// it, 0.1 m away, is the corridor's through route.  Leaves `res` unchanged
/// when no such pair exists (the search then reports no_path).
void reconnect_endpoints(const TraversabilityGraph& G, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                         PlanResult& res) {
  const auto& comp = G.component;
  if (comp.size() != static_cast<std::size_t>(G.num_vertices())) return;
  if (comp[res.start_vertex] == comp[res.goal_vertex]) return;
  const double slack = 0.5 * std::sqrt(2.0) * G.resolution + 1e-9;  // [m]
  const std::vector<int> starts = G.vertices_within(start, res.start_distance + slack);
  const std::vector<int> goals = G.vertices_within(goal, res.goal_distance + slack);
  double best = kInf;
  for (int s : starts)
    for (int t : goals) {
      if (comp[s] != comp[t]) continue;
      const double d = (G.positions.row(s).transpose() - start).norm() + (G.positions.row(t).transpose() - goal).norm();
      if (d < best) {
        best = d;
        res.start_vertex = s;
        res.goal_vertex = t;
      }
    }
  if (best == kInf) return;
  res.start_distance = (G.positions.row(res.start_vertex).transpose() - start).norm();
  res.goal_distance = (G.positions.row(res.goal_vertex).transpose() - goal).norm();
}

}  // namespace

PlanResult plan_graph(const TraversabilityGraph& G, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                      std::optional<double> start_heading, std::optional<double> goal_heading,
                      const std::string& algorithm, const PlannerConfig& cfg, const CancelCheck& cancel) {
  const auto t0 = std::chrono::steady_clock::now();
  CancelToken cancel_token(cancel);  // polled in over_limit(); throws Cancelled
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  cfg.validate();
  const bool heading_search = algorithm == "heading_astar" || algorithm == "dijkstra";
  if (!heading_search && algorithm != "astar")
    validation::fail("algorithm must be one of 'heading_astar', 'astar', 'dijkstra', got '" + algorithm + "'");
  detail::validate_query(start, goal, start_heading, goal_heading);

  PlanResult res;
  res.algorithm = algorithm;
  const int V = G.num_vertices();
  if (static_cast<double>(V) * kSlots + 1 >= 4.0e9) validation::fail("graph too large for 32-bit search states");

  // Snap the endpoints.
  auto snap_message = [&](const char* which, const Eigen::Vector3d& p, double d) {
    return detail::snap_failure_message(which, p, d, V, cfg.snap_tolerance);
  };
  double ds = kInf, dg = kInf;
  res.start_vertex = G.nearest_vertex(start, cfg.snap_tolerance, &ds);
  res.start_distance = ds;
  if (res.start_vertex < 0) {
    res.status = PlanStatus::StartInvalid;
    res.message = snap_message("start", start, ds);
    res.time_s = elapsed();
    return res;
  }
  res.goal_vertex = G.nearest_vertex(goal, cfg.snap_tolerance, &dg);
  res.goal_distance = dg;
  if (res.goal_vertex < 0) {
    res.status = PlanStatus::GoalInvalid;
    res.message = snap_message("goal", goal, dg);
    res.time_s = elapsed();
    return res;
  }

  reconnect_endpoints(G, start, goal, res);

  Query q(G, cfg);
  q.s = res.start_vertex;
  q.t = res.goal_vertex;
  q.pg = G.positions.row(q.t).transpose();
  q.has_start_heading = start_heading.has_value();
  q.start_heading = start_heading ? wrap_angle(*start_heading) : 0.0;
  q.has_goal_heading = goal_heading.has_value() && cfg.goal_heading_mode != "ignore";
  q.goal_heading = goal_heading ? wrap_angle(*goal_heading) : 0.0;
  q.hard = q.has_goal_heading && cfg.goal_heading_mode == "hard";
  q.soft = q.has_goal_heading && cfg.goal_heading_mode == "soft";
  q.w_dist = G.config.distance_weight;
  q.w_psi = cfg.heading_weight;
  q.w_terrain = cfg.terrain_weight;
  q.beta = cfg.uphill_bias;
  q.eps = algorithm == "dijkstra" ? 0.0 : cfg.heuristic_inflation;
  q.w_h = algorithm == "astar" ? 0.0 : std::min(cfg.goal_heading_weight, cfg.heading_weight);
  q.grid_h = cfg.distance_heuristic == "grid";
  std::vector<double> local_hot;  // graphs edited without finalize()
  std::vector<std::uint8_t> local_arcs;
  if (G.search_data.size() == static_cast<std::size_t>(V) * 8 && G.arc_mask.size() == static_cast<std::size_t>(V)) {
    q.hot = G.search_data.data();
    q.arcs = G.arc_mask.data();
  } else {
    TraversabilityGraph copy = G;
    copy.finalize();
    local_hot = std::move(copy.search_data);
    local_arcs = std::move(copy.arc_mask);
    q.hot = local_hot.data();
    q.arcs = local_arcs.data();
  }
  // Ground lattice fast path (graph.hpp SearchRecord): the "grid" heuristic
  // from cell indices, the step's c(n) + w_dist * l from the expanded
  // vertex's own record.
  if (q.grid_h && G.search_records.size() == static_cast<std::size_t>(V) &&
      G.search_in.size() == static_cast<std::size_t>(V) * 4 && V > 0) {
    q.rec = G.search_records.data();
    q.res = G.resolution;
    q.gx = q.rec[q.t].ix;
    q.gy = q.rec[q.t].iy;
  }
  for (int d = 0; d < q.D; ++d)
    for (int e = 0; e < q.D; ++e)
      if (G.direction(e) == -G.direction(d)) q.opp[d] = e;
  for (int d = 0; d < q.D; ++d) {
    q.slot[d] = G.direction_slot(d);
    const Eigen::Vector3i o = G.direction(d);
    const double n = std::hypot(double(o.x()), double(o.y()));
    q.ux[d] = n > 0 ? o.x() / n : 0.0;
    q.uy[d] = n > 0 ? o.y() / n : 0.0;
  }

  if (q.has_start_heading && !G.footprint_free(q.s, q.start_heading)) {
    res.status = PlanStatus::StartInvalid;
    std::ostringstream o;
    o << "start heading " << q.start_heading << " rad puts the robot's footprint into an obstacle at vertex " << q.s
      << " (clearance " << G.clearance[q.s] << " m)";
    res.message = o.str();
    res.time_s = elapsed();
    return res;
  }

  // Per-slot tables.
  for (int a = 0; a < kSlots; ++a)
    for (int b = 0; b < kSlots; ++b) {
      const bool a_def = a < 8 || q.has_start_heading;
      q.turn[a][b] = (a == b || !a_def || b == 8) ? 0.0 : std::abs(wrap_angle(q.slot_angle(b) - q.slot_angle(a)));
    }
  for (int b = 0; b < 8; ++b)
    q.start_turn_ok[b] = G.rotation_free(q.s, q.start_heading, detail::slot_heading(b));
  const bool can_turn_at_goal = q.hard && cfg.goal_turn_in_place && G.robot.omnidirectional &&
                                G.footprint_free(q.t, q.goal_heading);
  for (int k = 0; k < kSlots; ++k) {
    const bool defined = k < 8 || q.has_start_heading;
    const double dpsi = defined ? std::abs(wrap_angle(q.slot_angle(k) - q.goal_heading)) : 0.0;
    q.final_turn[k] = 0.0;
    if (!q.has_goal_heading) {
      q.h_head[k] = 0.0;
      q.terminal[k] = 0.0;
    } else if (q.soft) {
      q.h_head[k] = dpsi;
      q.terminal[k] = cfg.goal_heading_weight * dpsi;
    } else {  // hard
      q.h_head[k] = std::max(0.0, dpsi - cfg.goal_heading_tolerance);
      if (dpsi <= cfg.goal_heading_tolerance) {
        q.terminal[k] = 0.0;
      } else if (can_turn_at_goal && G.rotation_free(q.t, q.slot_angle(k), q.goal_heading)) {
        q.terminal[k] = cfg.heading_weight * dpsi;
        q.final_turn[k] = wrap_angle(q.goal_heading - q.slot_angle(k));
      } else {
        q.terminal[k] = kInf;
      }
      if (!defined) q.final_turn[k] = 0.0;
    }
  }

  fill_turn_bounds(q);

  Workspace& ws = tls_states;
  VertexWorkspace& wv = tls_vertices;
  WorkspaceGuard<Workspace> guard_states{ws};
  WorkspaceGuard<VertexWorkspace> guard_vertices{wv};
  const int D = q.D;
  long long expansions = 0;
  bool limit_hit = false;
  std::string limit_msg;
  auto over_limit = [&]() {
    if ((expansions & 1023) == 0) cancel_token.throw_if_cancelled();  // no OpenMP here; the guards reset ws/wv
    if (expansions >= cfg.max_expansions) {
      limit_msg = "stopped after max_expansions = " + std::to_string(cfg.max_expansions) + " expansions";
      return true;
    }
    if ((expansions & 4095) == 0 && elapsed() > cfg.time_limit) {
      std::ostringstream o;
      o << "stopped at time_limit = " << cfg.time_limit << " s after " << expansions << " expansions";
      limit_msg = o.str();
      return true;
    }
    return false;
  };
  const double* hot = q.hot;
  const double* in = q.rec ? G.search_in.data() : nullptr;
  const double w_dist = q.w_dist, w_psi = q.w_psi, w_t = q.w_terrain, beta = q.beta;

  // All three searches are label-correcting A* over the BucketQueue: a state
  // is expanded whenever it is popped with its current g (so again if its g
  // improved after an expansion), an entry whose f cannot beat the best
  // solution so far, `best`, is dropped, and the search stops once every
  // entry left has f > best (BucketQueue::all_above).  With an admissible
  // heuristic `best` is then the optimal cost whatever the order inside a
  // coarse key (with eps > 1: at most eps times it, as weighted A*).  With a
  // consistent heuristic (the vertex searches' distance bounds), also every
  // state s with g*(s) + h(s) < best ends with g(s) = g*(s): along its
  // optimal path every state has g* + h below best, so each one's entry at
  // its exact g was expanded.  A search that hits max_expansions or
  // time_limit before that proof reports Limit; when it has reached the goal
  // by then, it also returns the best path found so far (its cost evaluated
  // exactly, but not proven optimal).

  // The vertex searches' relaxation (g and parent set, entry pushed); `best`
  // tracks the g of `target`.
  const auto vertex_relax = [&](int target, double& best) {
    return [&wv, target, &best](std::uint32_t v, double gnew, std::uint32_t par, double f) {
      wv.set(v, gnew, par);
      if (static_cast<int>(v) == target) best = gnew;
      wv.heap.push({f, static_cast<float>(gnew), v});
    };
  };

  // A* over vertices only, step cost C_base + C_slope, distance heuristic
  // times eps.  Returns whether the goal vertex was reached; wv holds g and
  // parents.
  auto vertex_astar = [&](double eps, auto fast_tag) {
    constexpr bool fast = decltype(fast_tag)::value;
    wv.ensure(static_cast<std::size_t>(V));
    const double ew = eps * w_dist;
    double best = kInf;  // g of the goal vertex
    const auto relax = vertex_relax(q.t, best);
    relax(static_cast<std::uint32_t>(q.s), 0.0, kNone, ew * q.dist_h(q.s));
    while (!wv.heap.empty()) {
      if (best < kInf && wv.heap.all_above(best)) break;
      const HeapEntry top = wv.heap.pop();
      if (!(top.f < best)) continue;  // cannot lead to a better goal
      const std::uint32_t cur = top.s;
      const double gc = wv.g(cur);
      if (static_cast<float>(gc) != top.g) continue;  // stale: g improved since the push
      if (over_limit()) {
        limit_hit = true;
        return false;
      }
      ++expansions;
      const int v = static_cast<int>(cur);
      if constexpr (fast) {
        // Everything comes from v's own 128-byte record; a neighbour costs
        // only its 16-byte search node.
        const TraversabilityGraph::SearchRecord& r = q.rec[v];
        const double base = gc + w_t * r.sin_slope;
        const double bx = w_t * beta * r.uphill_x, by = w_t * beta * r.uphill_y;
        for (int d = 0; d < 8; ++d) {
          const int n = r.neighbors[d];
          if (n < 0) continue;
          const double gnew = base + r.step[d] + (q.ux[d] * bx + q.uy[d] * by);
          if (!(gnew < wv.g(n))) continue;
          const double hn = ew * q.octile_cells(r.ix + detail::kDx8[d], r.iy + detail::kDy8[d], q.gx, q.gy);
          relax(static_cast<std::uint32_t>(n), gnew, cur, gnew + hn);
          // A pushed vertex is often expanded soon: start loading its record.
          __builtin_prefetch(&q.rec[n]);
          __builtin_prefetch(reinterpret_cast<const char*>(&q.rec[n]) + 64);
        }
      } else {
        const double* pv = hot + static_cast<std::size_t>(v) * 8;
        const double tv = pv[4], wx = pv[5], wy = pv[6];
        const std::int32_t* nb = &G.neighbors[static_cast<std::size_t>(v) * D];
        for (int d = 0; d < D; ++d) {
          const int n = nb[d];
          if (n < 0) continue;
          const double* pn = hot + static_cast<std::size_t>(n) * 8;
          const double dx = pn[0] - pv[0], dy = pn[1] - pv[1], dz = pn[2] - pv[2];
          const double gnew = gc + pn[3] + w_dist * std::sqrt(dx * dx + dy * dy + dz * dz) +
                              w_t * (tv + beta * (q.ux[d] * wx + q.uy[d] * wy));
          if (!(gnew < wv.g(n))) continue;
          relax(static_cast<std::uint32_t>(n), gnew, cur, gnew + ew * q.dist_h(n));
        }
      }
    }
    return best < kInf;
  };
  auto run_vertex_astar = [&](double eps) {
    return q.rec ? vertex_astar(eps, std::true_type{}) : vertex_astar(eps, std::false_type{});
  };

  // Backward A* over vertices from the goal towards the start (needs
  // symmetric edges to enumerate in-edges), heuristic h_b(v) = w_dist *
  // D(v, start).  At the end wv.g(v) = d(v), the exact vertex-graph
  // cost-to-go, for every v with d(v) + h_b(v) < C0 = wv.g(start) (see
  // above), and every other v has d(v) + h_b(v) >= C0.  Returns whether the
  // start was reached.
  const Eigen::Vector3d p_start = G.positions.row(q.s).transpose();
  const int sx = q.rec ? q.rec[q.s].ix : 0, sy = q.rec ? q.rec[q.s].iy : 0;
  auto h_start = [&](int v) { return w_dist * q.dist_to(v, p_start); };
  auto backward_vertex_astar = [&]() {
    wv.ensure(static_cast<std::size_t>(V));
    double best = kInf;  // g of the start vertex
    const auto relax = vertex_relax(q.s, best);
    relax(static_cast<std::uint32_t>(q.t), 0.0, kNone, h_start(q.t));
    while (!wv.heap.empty()) {
      if (best < kInf && wv.heap.all_above(best)) break;
      const HeapEntry top = wv.heap.pop();
      if (!(top.f < best)) continue;
      const std::uint32_t cur = top.s;
      const double gc = wv.g(cur);
      if (static_cast<float>(gc) != top.g) continue;
      if (over_limit()) {
        limit_hit = true;
        return false;
      }
      ++expansions;
      const int v = static_cast<int>(cur);
      if (q.rec) {
        const double cv = in[static_cast<std::size_t>(v) * 4];
        // Ground lattice: the edge u -> v is as long as v -> u, whose
        // c(u) + w_dist * l is v's own record's step[e]; u's 32 bytes of
        // search_in give c(u) and the slope at u.  h from the cell indices.
        const TraversabilityGraph::SearchRecord& r = q.rec[v];
        for (int e = 0; e < 8; ++e) {
          const int u = r.neighbors[e];
          if (u < 0) continue;
          const int d = q.opp[e];
          const double* pu = in + static_cast<std::size_t>(u) * 4;  // c, sin, w_x, w_y
          const double gnew =
              gc + (r.step[e] - pu[0] + cv) + w_t * (pu[1] + beta * (q.ux[d] * pu[2] + q.uy[d] * pu[3]));
          if (!(gnew < wv.g(u))) continue;
          const double hu = w_dist * q.octile_cells(r.ix + detail::kDx8[e], r.iy + detail::kDy8[e], sx, sy);
          relax(static_cast<std::uint32_t>(u), gnew, cur, gnew + hu);
          __builtin_prefetch(&q.rec[u]);
          __builtin_prefetch(reinterpret_cast<const char*>(&q.rec[u]) + 64);
        }
        continue;
      }
      const double* pv = hot + static_cast<std::size_t>(v) * 8;
      const double cv = pv[3];
      const std::int32_t* nb = &G.neighbors[static_cast<std::size_t>(v) * D];
      for (int e = 0; e < D; ++e) {
        const int u = nb[e];  // edge u -> v runs in direction d = opp[e]
        if (u < 0) continue;
        const int d = q.opp[e];
        // C_slope is evaluated at the edge's source u, so u's record is read
        // anyway; it also gives the edge length (one cache line per u).
        const double* pu = hot + static_cast<std::size_t>(u) * 8;
        const double dx = pv[0] - pu[0], dy = pv[1] - pu[1], dz = pv[2] - pu[2];
        const double gnew = gc + cv + w_dist * std::sqrt(dx * dx + dy * dy + dz * dz) +
                            w_t * (pu[4] + beta * (q.ux[d] * pu[5] + q.uy[d] * pu[6]));
        if (!(gnew < wv.g(u))) continue;
        relax(static_cast<std::uint32_t>(u), gnew, cur, gnew + h_start(u));
        // A pushed vertex is often expanded soon: start loading its adjacency.
        __builtin_prefetch(&G.neighbors[static_cast<std::size_t>(u) * D]);
      }
    }
    return best < kInf;
  };

  // Reconstructed path as (vertex, slot) pairs, start first.
  std::vector<std::pair<int, int>> states;
  int goal_slot = -1;

  if (heading_search) {
    // heading_astar, phase 1: a vertex-only search gives C0, the optimal
    // cost without heading terms.  Every heading-state path costs at least
    // its vertex path (turn costs are >= 0 and blocked turns only remove
    // moves), so vertex-graph costs bound the heading search's cost-to-go
    // from below, much more tightly than the distance alone where obstacle
    // penalties make the path cost exceed it (the bound used by real-time
    // adaptive A*).  If the vertex graph has no path, neither has the
    // heading graph.
    bool vertex_path = true;
    double C0 = 0.0;
    const bool two_phase = algorithm == "heading_astar";
    const bool backward = two_phase && G.symmetric_edges;
    if (backward) {
      vertex_path = backward_vertex_astar();
      if (vertex_path) C0 = wv.g(q.s);
    } else if (two_phase) {
      vertex_path = run_vertex_astar(1.0);
      if (vertex_path) C0 = wv.g(q.t);
    }
    const std::size_t S = static_cast<std::size_t>(V) * kSlots;
    const std::uint32_t GOAL = static_cast<std::uint32_t>(S);
    double best = kInf;  // cost of the best goal arrival (GOAL's g)
    if (vertex_path && !limit_hit) {
      ws.ensure(S + 1);
      const double eps = q.eps;
      // Distance part of h, from the vertex phase (dg, ds: lower bounds D
      // of the path length [m] from v to the goal and to the start):
      //  backward: d(v) where d(v) + w_dist*ds < C0 (exact there), else
      //    C0 - w_dist*ds (then d(v) + w_dist*ds >= C0);
      //  forward: C0 - g0(v) for a reached v (g0(v) >= its true cost from
      //    the start, and C0 <= that + d(v));
      // each at least w_dist*dg.  Admissible, not always consistent: the
      // search is label-correcting anyway.
      auto h = [&](int v, int k, double dg, double ds, int cls) {
        double hd = w_dist * dg;
        const double gv = wv.g(v);
        if (backward) {
          const double hb = w_dist * ds;
          hd = std::max(hd, gv + hb < C0 ? gv : C0 - hb);
        } else if (two_phase && gv < kInf) {
          hd = std::max(hd, C0 - gv);
        }
        const double turning = std::max(w_psi * q.turn_lb[static_cast<std::size_t>(cls)][static_cast<std::size_t>(k)],
                                        q.w_h * q.h_head[k]);
        return eps * (hd + turning);
      };
      auto relax = [&](std::uint32_t st, double gnew, std::uint32_t par, double f) {
        SNode& nd = ws.node[st];
        if (gnew < nd.g) {
          if (nd.g == kInf) ws.touched.push_back(st);
          nd.g = gnew;
          nd.parent = par;
          if (st == GOAL) best = gnew;
          ws.heap.push({f, static_cast<float>(gnew), st});
        }
      };
      const std::uint32_t s0 = static_cast<std::uint32_t>(q.s) * kSlots + 8;
      const int start_class = q.rec ? goal_class(q.gx - sx, q.gy - sy) : 16;
      relax(s0, 0.0, kNone, q.eps > 0 ? h(q.s, 8, q.dist_h(q.s), 0.0, start_class) : 0.0);
      if (q.s == q.t && q.terminal[8] < kInf) relax(GOAL, q.terminal[8], s0, q.terminal[8]);
      const std::uint8_t* masks = q.arcs;  // 0xFF: every in-place turn is free
      auto search = [&](auto fast_tag) {
        constexpr bool fast = decltype(fast_tag)::value;
        while (!ws.heap.empty()) {
          if (best < kInf && ws.heap.all_above(best)) break;
          const HeapEntry top = ws.heap.pop();
          if (!(top.f < best)) continue;  // also GOAL itself
          const std::uint32_t cur = top.s;
          const double gc = ws.node[cur].g;
          if (static_cast<float>(gc) != top.g) continue;  // stale: g improved since the push
          if (over_limit()) {
            limit_hit = true;
            break;
          }
          ++expansions;
          const int v = static_cast<int>(cur / kSlots), k = static_cast<int>(cur % kSlots);
          const std::uint8_t mv = masks[v];
          const double* turn_k = q.turn[k].data();
          if constexpr (fast) {
            // v's own record only (graph.hpp SearchRecord); h from cells.
            const TraversabilityGraph::SearchRecord& r = q.rec[v];
            const double base = gc + w_t * r.sin_slope;
            const double bx = w_t * beta * r.uphill_x, by = w_t * beta * r.uphill_y;
            for (int d = 0; d < 8; ++d) {
              const int n = r.neighbors[d];
              if (n < 0) continue;
              const int kn = q.slot[d];
              if (mv != 0xFF && !q.turn_allowed(v, k, kn)) continue;
              const std::uint32_t sn = static_cast<std::uint32_t>(n) * kSlots + kn;
              const double gnew = base + r.step[d] + w_psi * turn_k[kn] + (q.ux[d] * bx + q.uy[d] * by);
              if (!(gnew < ws.node[sn].g)) continue;
              double f = gnew;
              if (eps > 0) {
                const int cx = r.ix + detail::kDx8[d], cy = r.iy + detail::kDy8[d];
                f += h(n, kn, q.octile_cells(cx, cy, q.gx, q.gy), q.octile_cells(cx, cy, sx, sy),
                       goal_class(q.gx - cx, q.gy - cy));
              }
              relax(sn, gnew, cur, f);
              __builtin_prefetch(&q.rec[n]);
              __builtin_prefetch(reinterpret_cast<const char*>(&q.rec[n]) + 64);
              if (n == q.t && q.terminal[kn] < kInf) relax(GOAL, gnew + q.terminal[kn], sn, gnew + q.terminal[kn]);
            }
          } else {
            const double* pv = hot + static_cast<std::size_t>(v) * 8;
            const double tv = pv[4], wx = pv[5], wy = pv[6];
            const std::int32_t* nb = &G.neighbors[static_cast<std::size_t>(v) * D];
            for (int d = 0; d < D; ++d) {
              const int n = nb[d];
              if (n < 0) continue;
              const int kn = q.slot[d] >= 0 ? q.slot[d] : k;
              if (mv != 0xFF && !q.turn_allowed(v, k, kn)) continue;
              const std::uint32_t sn = static_cast<std::uint32_t>(n) * kSlots + kn;
              const double* pn = hot + static_cast<std::size_t>(n) * 8;
              const double dx = pn[0] - pv[0], dy = pn[1] - pv[1], dz = pn[2] - pv[2];
              const double len = std::sqrt(dx * dx + dy * dy + dz * dz);
              const double step =
                  pn[3] + w_dist * len + w_psi * turn_k[kn] + w_t * (tv + beta * (q.ux[d] * wx + q.uy[d] * wy));
              const double gnew = gc + step;
              if (!(gnew < ws.node[sn].g)) continue;
              relax(sn, gnew, cur, eps > 0 ? gnew + h(n, kn, q.dist_h(n), q.dist_to(n, p_start), 16) : gnew);
              if (n == q.t && q.terminal[kn] < kInf) relax(GOAL, gnew + q.terminal[kn], sn, gnew + q.terminal[kn]);
            }
          }
        }
      };
      if (q.rec) search(std::true_type{});
      else search(std::false_type{});
    }
    const bool done = best < kInf;  // with limit_hit: the best goal arrival so far
    res.expansions = expansions;
    res.scratch_bytes = ws.bytes() + wv.bytes();
    if (done) {
      std::uint32_t st = ws.node[GOAL].parent;
      goal_slot = static_cast<int>(st % kSlots);
      while (st != kNone) {
        states.emplace_back(static_cast<int>(st / kSlots), static_cast<int>(st % kSlots));
        st = ws.node[st].parent;
      }
      std::reverse(states.begin(), states.end());
    }
  } else {  // vertex-only A*
    // On a limit, wv still holds the best path to the goal found so far.
    const bool done = run_vertex_astar(cfg.heuristic_inflation) || (limit_hit && wv.g(q.t) < kInf);
    res.expansions = expansions;
    res.scratch_bytes = wv.bytes();
    if (done) {
      std::vector<int> vs;
      for (std::uint32_t st = static_cast<std::uint32_t>(q.t); st != kNone; st = wv.node[st].parent)
        vs.push_back(static_cast<int>(st));
      std::reverse(vs.begin(), vs.end());
      // Heading slots along the path: the slot of each incoming edge.
      states.emplace_back(vs[0], 8);
      for (std::size_t i = 1; i < vs.size(); ++i) {
        int kn = states.back().second;
        for (int d = 0; d < D; ++d)
          if (G.neighbors[static_cast<std::size_t>(vs[i - 1]) * D + d] == vs[i]) {
            if (q.slot[d] >= 0) kn = q.slot[d];
            break;
          }
        states.emplace_back(vs[i], kn);
      }
      goal_slot = states.back().second;
      if (q.terminal[goal_slot] == kInf && limit_hit) {  // the incumbent is no answer
        res.status = PlanStatus::Limit;
        res.message = limit_msg;
        res.time_s = elapsed();
        return res;
      }
      if (q.terminal[goal_slot] == kInf) {
        res.status = PlanStatus::NoPath;
        std::ostringstream o;
        o << "astar reached the goal with heading " << q.slot_angle(goal_slot)
          << " rad, outside the hard goal heading tolerance, and cannot turn in place there; "
             "astar has no heading state, use heading_astar";
        res.message = o.str();
        res.time_s = elapsed();
        return res;
      }
    }
  }

  if (states.empty()) {
    res.status = limit_hit ? PlanStatus::Limit : PlanStatus::NoPath;
    res.message = limit_hit ? limit_msg
                            : "no path: the search exhausted every state reachable from the start vertex " +
                                  std::to_string(q.s) + " without reaching the goal vertex " + std::to_string(q.t);
    res.time_s = elapsed();
    return res;
  }

  // Path, headings and the Eq. 6 cost breakdown, evaluated the same way for
  // every algorithm.
  const std::size_t K = states.size();
  res.path.resize(static_cast<Eigen::Index>(K), 3);
  res.headings.resize(static_cast<Eigen::Index>(K));
  res.vertices.resize(static_cast<Eigen::Index>(K));
  double fallback = q.has_start_heading ? q.start_heading : (q.has_goal_heading ? q.goal_heading : 0.0);
  if (!q.has_start_heading)
    for (const auto& st : states)
      if (st.second < 8) {
        fallback = detail::slot_heading(st.second);
        break;
      }
  for (std::size_t i = 0; i < K; ++i) {
    const int v = states[i].first, k = states[i].second;
    res.path.row(static_cast<Eigen::Index>(i)) = G.positions.row(v);
    res.vertices[static_cast<Eigen::Index>(i)] = v;
    res.headings[static_cast<Eigen::Index>(i)] = k < 8 ? detail::slot_heading(k) : fallback;
    if (i == 0) continue;
    const int u = states[i - 1].first, ku = states[i - 1].second;
    int dir = -1;
    for (int d = 0; d < D; ++d)
      if (G.neighbors[static_cast<std::size_t>(u) * D + d] == v) {
        dir = d;
        break;
      }
    res.cost_base += G.cost[v] + q.w_dist * q.edge_len(u, v);
    res.cost_heading += q.w_psi * q.turn[ku][k];
    res.cost_slope += q.terrain(u, dir);
  }
  res.cost_heading += q.terminal[goal_slot];
  res.goal_turn = q.final_turn[goal_slot];
  if (res.goal_turn != 0.0) res.headings[static_cast<Eigen::Index>(K - 1)] = q.goal_heading;
  else if (q.hard && goal_slot == 8 && !q.has_start_heading) res.headings[static_cast<Eigen::Index>(K - 1)] = q.goal_heading;
  res.cost = res.cost_base + res.cost_heading + res.cost_slope;
  std::ostringstream o;
  if (limit_hit) {
    res.status = PlanStatus::Limit;
    o << limit_msg << "; the path returned (" << K << " vertices, cost " << res.cost
      << ") is the best found so far, not proven optimal";
  } else {
    res.status = PlanStatus::Found;
    o << "found a path of " << K << " vertices, cost " << res.cost << ", after " << expansions << " expansions";
  }
  res.message = o.str();
  res.time_s = elapsed();
  return res;
}

}  // namespace mmnav

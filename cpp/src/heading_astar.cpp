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
#include <memory>
#include <functional>
#include <new>
#include <numeric>
#include <queue>
#include <unordered_map>
#include <cstdio>
#include <cstdlib>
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
// State (v, k) is v * (H + 1) + k: H edge headings (GraphConfig::headings)
// and slot H, "the start heading".
constexpr int kSlots8 = 9;      // H + 1 on the 8-heading lattice (the record fast path)
constexpr int kMaxSlots = 33;   // H + 1 for H = 32
constexpr int kMaxDirs = 32;    // lattice directions: at most 32 ground, 26 aerial
constexpr int kGoalClasses = 17;
/// Lower bounds of a step are shrunk by this factor before they prune, so
/// that rounding in the step's own sum cannot make them exceed it.
constexpr double kStepBoundSlack = 1.0 - 1e-12;  // 8 lattice directions, 8 sectors between them, "at the goal"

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


/// min over j < N of a[j] + b[j] (N fixed, so the loop unrolls).
template <int N>
double min_plus(const double* a, const double* b) {
  double m0 = a[0] + b[0], m1 = a[1] + b[1];
  for (int j = 2; j < N; j += 2) {
    m0 = std::min(m0, a[j] + b[j]);
    m1 = std::min(m1, a[j + 1] + b[j + 1]);
  }
  return std::min(m0, m1);
}

/// Is the in-place rotation from slot a to slot b free, given `arcs` (bit j:
/// the rotation from slot j to slot j+1 is free, graph.hpp arc_mask)?  It
/// takes the shorter way round, either way for a half turn.  8 slots.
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

/// n values of a trivially copyable T on memory from detail::alloc_huge_pages
/// (transparent huge pages where the kernel gives them), filled with `fill`.
template <class T>
class PageArray {
 public:
  void assign(std::size_t n, const T& fill) {
    p_.reset(static_cast<T*>(detail::alloc_huge_pages(n * sizeof(T))));
    n_ = n;
    std::fill(p_.get(), p_.get() + n, fill);
  }
  T& operator[](std::size_t i) { return p_[i]; }
  const T& operator[](std::size_t i) const { return p_[i]; }
  T* get() const { return p_.get(); }
  std::size_t size() const { return n_; }
  std::size_t bytes() const { return n_ * sizeof(T); }

 private:
  struct FreeDeleter {
    void operator()(T* p) const { std::free(p); }
  };
  static_assert(std::is_trivially_copyable<T>::value, "PageArray holds plain values");
  std::unique_ptr<T[], FreeDeleter> p_;
  std::size_t n_ = 0;
};

/// Per-thread search buffers, reused across queries.  Invariant between
/// queries: every g entry is +inf (reset via the touched list).  State
/// (v, k) of an edge slot k < H has index v * H + k, so a vertex's H labels
/// share one 64-byte line (H = 8; two or four for 16, 32) that the
/// dominance test reads whole; the start-heading slot H of vertex v is
/// V * H + v, and V * (H + 1) the virtual goal state (Search::state_of).
/// g and parent are separate arrays: a relaxation that does not improve
/// reads g only.
struct Workspace {
  PageArray<double> g;                 // best cost so far per state (+inf = unseen), 2 MB aligned
  PageArray<std::uint32_t> parent;     // predecessor state
  std::vector<std::uint32_t> touched;  // states whose g was set, to reset them
  BucketQueue heap;                    // queue with lazy deletion
  void ensure(std::size_t n) {
    if (g.size() >= n) return;
    g.assign(n, kInf);
    parent.assign(n, kNone);
  }
  void reset() {
    for (auto s : touched) g[s] = kInf;
    touched.clear();
    heap.clear();
  }
  std::size_t bytes() const { return g.bytes() + parent.bytes() + touched.capacity() * 4 + heap.bytes(); }
};
/// Vertex-search buffers: one 16-byte node per vertex, so a relaxation
/// touches one cache line for g and parent.  A node belongs to the current
/// query only if its stamp is the query's epoch (else its g is +inf), so
/// nothing is reset between queries and no touched list is kept.
struct VNode {
  double g;
  std::uint32_t parent;
  std::uint32_t stamp;
};
struct VertexWorkspace {
  PageArray<VNode> node;
  std::uint32_t epoch = 1;
  BucketQueue heap;
  void ensure(std::size_t n) {
    if (node.size() < n) node.assign(n, VNode{kInf, kNone, 0});
  }
  double g(std::size_t v) const { return node[v].stamp == epoch ? node[v].g : kInf; }
  /// Sets v's g and parent (and makes v part of this query).
  void set(std::size_t v, double gv, std::uint32_t parent) { node[v] = {gv, parent, epoch}; }
  void reset() {
    if (++epoch == 0) {  // wrapped after 2^32 queries: clear every stamp once
      for (std::size_t v = 0; v < node.size(); ++v) node[v].stamp = 0;
      epoch = 1;
    }
    heap.clear();
  }
  std::size_t bytes() const { return node.bytes() + heap.bytes(); }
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
  int H = 8;         // heading slots (graph.num_headings())
  int NS = kSlots8;  // states per vertex, H + 1; slot H is the start heading
  int hshift = 3;    // log2(H)
  std::uint32_t VH = 0;  // V * H: the first start-heading state (Search::state_of)
  std::uint32_t full = 0xFFu;  // every arc free
  std::array<double, kMaxSlots> angle{};  // [rad] heading of each slot (slot H: the start heading)
  std::array<int, kMaxDirs> slot{};
  std::array<double, kMaxDirs> ux{}, uy{};  // unit xy direction of each lattice direction (0 for vertical)
  std::array<std::array<double, kMaxSlots>, kMaxSlots> turn{};  // [rad] |turn| from slot a to slot b
  /// w_psi * turn[j][k] at [k * H + j] for edge slots j != k, +inf at j = k
  /// (Search::dominated).
  std::array<double, 32 * 32> turn_into{};
  std::array<std::uint8_t, kMaxDirs> start_turn_ok{};
  std::array<double, kMaxSlots> h_head{};    // heuristic heading term per slot
  std::array<double, kMaxSlots> terminal{};  // goal terminal cost per arrival slot (inf = not a goal)
  std::array<double, kMaxSlots> final_turn{};  // [rad] signed in-place goal turn per arrival slot
  /// The arcs a turn from slot a to slot b passes, counter-clockwise and
  /// clockwise (bit j: the arc from slot j to j + 1), at [a * H + b]; H > 8.
  std::vector<std::uint32_t> need_ccw, need_cw;
  /// [rad] least turning of any lattice path from a state of slot k to the
  /// goal, by the goal's direction class (goal_class); see fill_turn_bounds.
  std::array<std::array<double, kMaxSlots>, kGoalClasses> turn_lb{};
  /// First-octant lattice moves (dx >= dy >= 0) in increasing angle, their
  /// lengths in cells: the "grid" distance of the ground lattice (H > 8).
  std::vector<std::array<double, 3>> octant;
  Eigen::Vector3d pg;
  const double* hot = nullptr;   // graph.search_data: 8 doubles per vertex
  const std::uint32_t* arcs = nullptr;  // graph.arc_mask: free in-place rotation arcs per vertex
  /// graph.search_records (ground lattice fast path) or nullptr.
  const TraversabilityGraph::SearchRecord* rec = nullptr;
  int gx = 0, gy = 0;  // goal cell (fast path)
  double res = 0.0;    // [m] lattice spacing (fast path)
  /// w_dist times the xy run [m] of record direction e (res, or res * sqrt(2)
  /// diagonally): a lower bound of its step's w_dist * l (fast path).
  std::array<double, 8> w_run8{};

  /// Octile lattice distance [m] between cells (ix, iy) and (jx, jy): the
  /// "grid" D of a ground vertex, computed from the cell indices.
  double octile_cells(int ix, int iy, int jx, int jy) const {
    const double dx = std::abs(ix - jx), dy = std::abs(iy - jy);
    return res * (std::max(dx, dy) + (std::sqrt(2.0) - 1.0) * std::min(dx, dy));
  }
  std::array<int, kMaxDirs> opp{};  // lattice direction opposite to d
  /// Lattice steps of direction d: max(|dx|, |dy|) of its cell offset (1
  /// for the 8-neighbourhood and the aerial moves).  A move pays its target's
  /// vertex cost that many times, as many as the 8-neighbour path to the
  /// same cell visits vertices (Eq. 1's vertex term per lattice step).
  std::array<double, kMaxDirs> steps{};

  Query(const TraversabilityGraph& g, const PlannerConfig& c) : G(g), cfg(c), D(g.num_dirs) {}

  double slot_angle(int k) const { return angle[static_cast<std::size_t>(k)]; }

  double dist_h(int v) const { return dist_to(v, pg); }

  /// Lower bound D of the path length from vertex v to point p [m].
  double dist_to(int v, const Eigen::Vector3d& target) const {
    const double* p = hot + static_cast<std::size_t>(v) * 8;
    const double dx = std::abs(p[0] - target.x()), dy = std::abs(p[1] - target.y()),
                 dz = std::abs(p[2] - target.z());
    if (!grid_h) return std::sqrt(dx * dx + dy * dy + dz * dz);
    if (G.kind == GraphKind::Ground) {
      // The shortest lattice path in the plane: octile for 8 headings; 3D
      // edge lengths are never shorter than their xy run.
      const double a = std::max(dx, dy), b = std::min(dx, dy);
      if (H == 8) return a + (std::sqrt(2.0) - 1.0) * b;
      return lattice_length(a, b);
    }
    double m[3] = {dx, dy, dz};
    std::sort(m, m + 3);
    return m[2] + (std::sqrt(2.0) - 1.0) * m[1] + (std::sqrt(3.0) - std::sqrt(2.0)) * m[0];
  }

  double h(int v, int k) const { return eps * (w_dist * dist_h(v) + w_h * h_head[k]); }

  /// Length [m] of the shortest path over the first-octant lattice moves
  /// from the origin to (a, b) [m], a >= b >= 0: the offset written as a
  /// non-negative combination of the two moves that bound its angle (the
  /// gauge of the moves' convex hull, so a norm: admissible and consistent).
  double lattice_length(double a, double b) const {
    for (std::size_t i = 0; i + 1 < octant.size(); ++i) {
      const double ux1 = octant[i][0], uy1 = octant[i][1], ux2 = octant[i + 1][0], uy2 = octant[i + 1][1];
      if (b * ux2 > a * uy2 && i + 2 < octant.size()) continue;  // beyond the sector's upper move
      const double det = ux1 * uy2 - uy1 * ux2;
      const double c1 = (a * uy2 - b * ux2) / det, c2 = (ux1 * b - uy1 * a) / det;
      return std::max(c1, 0.0) * octant[i][2] + std::max(c2, 0.0) * octant[i + 1][2];
    }
    return std::hypot(a, b);
  }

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
    const std::uint32_t m = arcs[v];
    if (m == full || a == b) return true;
    if (a < H) {
      if (H == 8) return turn_table().ok[m & 0xFFu][a * 8 + b] != 0;
      const int up = (b - a + H) % H;
      const std::uint32_t ccw = need_ccw[static_cast<std::size_t>(a * H + b)];
      const std::uint32_t cw = need_cw[static_cast<std::size_t>(a * H + b)];
      if (2 * up < H) return (m & ccw) == ccw;
      if (2 * up > H) return (m & cw) == cw;
      return (m & ccw) == ccw || (m & cw) == cw;
    }
    if (!has_start_heading) return true;
    return b < H ? start_turn_ok[b] != 0 : true;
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
    for (int k = 0; k < q.NS; ++k) {
      const bool defined = k < q.H || q.has_start_heading;
      double lb = 0.0;
      if (c < 16 && q.H == 8) {  // the sector argument needs the 45 deg lattice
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

/// Connected components of the subgraph of the allowed vertices (edges taken
/// as undirected), labelled on demand: with symmetric edges by a flood from
/// the vertex asked about, else once for the whole graph by union-find.
class AllowedComponents {
 public:
  AllowedComponents(const TraversabilityGraph& g, const std::uint8_t* allowed) : G(g), allowed_(allowed) {}

  /// Is allowed vertex b in allowed vertex a's component?  A greedy flood
  /// towards b that stops on reaching it; a flood that does not reach b has
  /// labelled a's whole component.
  bool connected(int a, int b) {
    if (a == b) return true;
    if (!G.symmetric_edges) return union_find_label(a) == union_find_label(b);
    const auto la = label_.find(a), lb = label_.find(b);
    if (la != label_.end() || lb != label_.end())  // labelled components are complete
      return la != label_.end() && lb != label_.end() && la->second == lb->second;
    const Eigen::Vector3d pb = G.positions.row(b).transpose();
    using Item = std::pair<double, int>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
    std::unordered_map<int, int> seen{{a, a}};
    open.push({0.0, a});
    while (!open.empty()) {
      const int v = open.top().second;
      open.pop();
      for (int d = 0; d < G.num_dirs; ++d) {
        const int n = G.neighbors[static_cast<std::size_t>(v) * G.num_dirs + d];
        if (n < 0 || !allowed_[n] || !seen.emplace(n, a).second) continue;
        if (n == b) return true;
        open.push({(G.positions.row(n).transpose() - pb).squaredNorm(), n});
      }
    }
    label_.insert(seen.begin(), seen.end());
    return false;
  }

 private:
  int union_find_label(int a) {
    if (parent_.empty()) {
      const int V = G.num_vertices();
      parent_.resize(static_cast<std::size_t>(V));
      std::iota(parent_.begin(), parent_.end(), 0);
      for (int v = 0; v < V; ++v) {
        if (!allowed_[v]) continue;
        for (int d = 0; d < G.num_dirs; ++d) {
          const int n = G.neighbors[static_cast<std::size_t>(v) * G.num_dirs + d];
          if (n < 0 || !allowed_[n]) continue;
          const int x = find(v), y = find(n);
          if (x != y) parent_[static_cast<std::size_t>(std::max(x, y))] = std::min(x, y);
        }
      }
    }
    return find(a);
  }
  int find(int a) {
    while (parent_[static_cast<std::size_t>(a)] != a)
      a = parent_[static_cast<std::size_t>(a)] = parent_[static_cast<std::size_t>(parent_[static_cast<std::size_t>(a)])];
    return a;
  }
  const TraversabilityGraph& G;
  const std::uint8_t* allowed_;
  std::unordered_map<int, int> label_;  // vertex -> component (symmetric edges)
  std::vector<int> parent_;             // union-find forest (asymmetric edges)
};

/// Every allowed vertex within `radius` [m] of p, nearest first (ties by index).
std::vector<int> allowed_within(const TraversabilityGraph& G, const std::uint8_t* allowed, const Eigen::Vector3d& p,
                                double radius) {
  std::vector<int> out = G.vertices_within(p, radius);
  out.erase(std::remove_if(out.begin(), out.end(), [&](int v) { return !allowed[v]; }), out.end());
  return out;
}

/// reconnect_endpoints() over the allowed vertices and the components of the
/// allowed subgraph.
void reconnect_restricted(const TraversabilityGraph& G, const std::uint8_t* allowed, const Eigen::Vector3d& start,
                          const Eigen::Vector3d& goal, PlanResult& res) {
  const double slack = 0.5 * std::sqrt(2.0) * G.resolution + 1e-9;  // [m]
  const std::vector<int> starts = allowed_within(G, allowed, start, res.start_distance + slack);
  const std::vector<int> goals = allowed_within(G, allowed, goal, res.goal_distance + slack);
  if (starts.size() <= 1 && goals.size() <= 1) return;  // no other pair to choose
  AllowedComponents comp(G, allowed);
  if (comp.connected(res.start_vertex, res.goal_vertex)) return;
  double best = kInf;
  for (int s : starts)
    for (int t : goals) {
      const double d = (G.positions.row(s).transpose() - start).norm() + (G.positions.row(t).transpose() - goal).norm();
      if (!(d < best) || !comp.connected(s, t)) continue;
      best = d;
      res.start_vertex = s;
      res.goal_vertex = t;
    }
  if (best == kInf) return;
  res.start_distance = (G.positions.row(res.start_vertex).transpose() - start).norm();
  res.goal_distance = (G.positions.row(res.goal_vertex).transpose() - goal).norm();
}

/// detail::snap_endpoints() over the allowed vertices: each endpoint snaps
/// to its nearest allowed vertex within snap_tolerance (ties by index).
std::optional<PlanStatus> snap_restricted(const TraversabilityGraph& G, const std::uint8_t* allowed,
                                          const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                                          double snap_tolerance, PlanResult& res, std::string& message) {
  auto snap = [&](const Eigen::Vector3d& p, int& vertex, double& distance) {
    const std::vector<int> near = allowed_within(G, allowed, p, snap_tolerance);
    vertex = near.empty() ? -1 : near.front();
    distance = kInf;
    if (vertex >= 0) {
      distance = (G.positions.row(vertex).transpose() - p).norm();
      return true;
    }
    for (int v = 0; v < G.num_vertices(); ++v)
      if (allowed[v]) distance = std::min(distance, (G.positions.row(v).transpose() - p).norm());
    return false;
  };
  const int V = G.num_vertices();
  if (!snap(start, res.start_vertex, res.start_distance)) {
    message = detail::snap_failure_message("start", start, res.start_distance, V, snap_tolerance) +
              " (restricted to the allowed vertices)";
    return PlanStatus::StartInvalid;
  }
  if (!snap(goal, res.goal_vertex, res.goal_distance)) {
    message = detail::snap_failure_message("goal", goal, res.goal_distance, V, snap_tolerance) +
              " (restricted to the allowed vertices)";
    return PlanStatus::GoalInvalid;
  }
  return std::nullopt;
}

/// One plan_graph() query: the per-query tables (Query), the open lists and
/// the searches over them, and the result.  run() goes through the stages in
/// order: snap the endpoints, build the tables, search, reconstruct the path
/// and evaluate its Eq. 6 cost.  All three algorithms are label-correcting
/// A* over the BucketQueue: a state is expanded whenever it is popped with
/// its current g (so again if its g improved after an expansion), an entry
/// whose f cannot beat the best solution so far is dropped, and the search
/// stops once every entry left has f above that cost
/// (BucketQueue::all_above).  With an admissible heuristic the result is then
/// optimal whatever the order inside a coarse key (eps > 1: at most eps times
/// it); with a consistent heuristic (the vertex searches' distance bounds)
/// every state s with g*(s) + h(s) < best also ends with g(s) = g*(s).  A
/// search that hits max_expansions or time_limit before that proof reports
/// Limit, with the best path found so far when it has one.
class Search {
 public:
  Search(const TraversabilityGraph& graph, const PlannerConfig& config, const std::string& algorithm,
         const CancelCheck& cancel, const std::uint8_t* allowed = nullptr)
      : G(graph), cfg(config), algorithm_(algorithm), cancel_token_(cancel), q(graph, config), allowed_(allowed) {}

  PlanResult run(const Eigen::Vector3d& start, const Eigen::Vector3d& goal, std::optional<double> start_heading,
                 std::optional<double> goal_heading);

 private:
  using Record = TraversabilityGraph::SearchRecord;

  // Stages of run().
  bool snap_endpoints(const Eigen::Vector3d& start, const Eigen::Vector3d& goal);
  void set_query(std::optional<double> start_heading, std::optional<double> goal_heading);
  void bind_search_data();
  void fill_direction_tables();
  bool start_heading_collides();
  void fill_turn_costs();
  void fill_goal_terms();
  void conclude(PlanStatus status, std::string message);  // sets the outcome and time_s
  PlanResult finish(PlanStatus status, std::string message);  // conclude(), then the result
  PlanResult no_path_result();
  PlanResult path_result();

  bool over_limit();

  /// May the search enter vertex n?  kMask: the restricted search
  /// (plan_graph_restricted); without it the test compiles away.
  template <bool kMask>
  bool enters(int n) const {
    if constexpr (kMask) return allowed_[n] != 0;
    return true;
  }

  // Vertex-only A* (astar; heading_astar's phase 1).
  void relax_vertex(std::uint32_t v, double gnew, std::uint32_t parent, double f, int target, double& best);
  template <bool kFast, bool kMask> bool vertex_astar(double eps);
  bool run_vertex_astar(double eps) {
    if (allowed_) return q.rec ? vertex_astar<true, true>(eps) : vertex_astar<false, true>(eps);
    return q.rec ? vertex_astar<true, false>(eps) : vertex_astar<false, false>(eps);
  }
  template <bool kMask> void expand_vertex_record(std::uint32_t cur, double gc, double ew, double& best);
  template <bool kMask> void expand_vertex_generic(std::uint32_t cur, double gc, double ew, double& best);
  template <bool kMask> bool backward_vertex_astar();
  template <bool kMask> void expand_backward_record(std::uint32_t cur, double gc, double& best);
  template <bool kMask> void expand_backward_generic(std::uint32_t cur, double gc, double& best);
  double h_start(int v) const { return q.w_dist * q.dist_to(v, p_start_); }

  // Heading-state A* (heading_astar phase 2, dijkstra).
  bool run_phase1();
  double eq7_heuristic(int v, int k, double dg, double ds, int cls) const;
  void relax_state(std::uint32_t st, double gnew, std::uint32_t parent, double f, double& best);
  bool dominated(int v, int k, double g, bool strict) const;
  void test_goal(int n, int kn, double gnew, std::uint32_t sn, double& best);
  template <bool kFast, bool kMask> void state_astar(double& best);
  void run_state_astar(double& best);
  template <bool kMask> void expand_state_record(std::uint32_t cur, double gc, double& best);
  template <bool kMask> void expand_state_generic(std::uint32_t cur, double gc, double& best);

  /// The parts of a step from a vertex with record r that do not depend on
  /// the direction: g plus Eq. 5's w_t sin(theta), and Eq. 5's uphill vector
  /// times w_t * beta.
  struct StepFrom {
    double base, bx, by;
  };
  StepFrom step_from(const Record& r, double gc) const {
    return {gc + q.w_terrain * r.sin_slope, q.w_terrain * q.beta * r.uphill_x, q.w_terrain * q.beta * r.uphill_y};
  }
  /// Eq. 5's part along lattice direction d: w_t beta cos(phi) sin(theta).
  double eq5_uphill(const StepFrom& s, int d) const { return q.ux[d] * s.bx + q.uy[d] * s.by; }
  /// Eq. 4: w_psi |wrap(psi(kn) - psi(k))|.
  double eq4_turn(int k, int kn) const { return q.w_psi * q.turn[k][kn]; }

  /// Index of state (v, k) in the workspace (Workspace: v * H + k, the
  /// start-heading slot k = H at V * H + v), and back.
  std::uint32_t state_of(int v, int k) const {
    return k < q.H ? (static_cast<std::uint32_t>(v) << q.hshift) + static_cast<std::uint32_t>(k)
                   : q.VH + static_cast<std::uint32_t>(v);
  }
  int vertex_of(std::uint32_t s) const { return static_cast<int>(s < q.VH ? s >> q.hshift : s - q.VH); }
  int slot_of(std::uint32_t s) const { return s < q.VH ? static_cast<int>(s & static_cast<std::uint32_t>(q.H - 1)) : q.H; }

  // Path reconstruction.
  void trace_states();
  bool trace_vertices();
  void eq6_breakdown();

  const TraversabilityGraph& G;
  const PlannerConfig& cfg;
  const std::string& algorithm_;
  const std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  CancelToken cancel_token_;  // polled in over_limit(); throws Cancelled
  Query q;
  const std::uint8_t* allowed_;  // plan_graph_restricted's mask (V,), or nullptr
  PlanResult res;
  Workspace& ws = tls_states;
  VertexWorkspace& wv = tls_vertices;
  std::vector<double> local_hot_;  // graphs edited without finalize()
  std::vector<std::uint32_t> local_arcs_;
  Eigen::Vector3d p_start_ = Eigen::Vector3d::Zero();
  int sx_ = 0, sy_ = 0;  // start cell (fast path)
  long long expansions_ = 0;
  bool limit_hit_ = false;
  std::string limit_msg_;
  bool two_phase_ = false, backward_ = false;
  bool prune_ = false;  // heading_astar on a ground graph: dominance pruning (dominated())
  double C0_ = 0.0;  // phase 1: the optimal cost without heading terms
  std::uint32_t goal_state_ = 0;  // the virtual goal state, V * (H + 1)
  std::vector<std::pair<int, int>> states_;  // the path as (vertex, slot), start first
  int goal_slot_ = -1;
};

double elapsed_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void Search::conclude(PlanStatus status, std::string message) {
  res.status = status;
  res.message = std::move(message);
  res.time_s = elapsed_since(t0_);
}

PlanResult Search::finish(PlanStatus status, std::string message) {
  conclude(status, std::move(message));
  return std::move(res);
}

PlanResult Search::run(const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                       std::optional<double> start_heading, std::optional<double> goal_heading) {
  res.algorithm = algorithm_;
  const int V = G.num_vertices();
  if (static_cast<double>(V) * (G.num_headings() + 1) + 1 >= 4.0e9)
    validation::fail("graph too large for 32-bit search states");
  if (!snap_endpoints(start, goal)) return std::move(res);
  if (allowed_) reconnect_restricted(G, allowed_, start, goal, res);
  else reconnect_endpoints(G, start, goal, res);
  set_query(start_heading, goal_heading);
  bind_search_data();
  fill_direction_tables();
  if (start_heading_collides()) return std::move(res);
  fill_turn_costs();
  fill_goal_terms();
  fill_turn_bounds(q);
  WorkspaceGuard<Workspace> guard_states{ws};
  WorkspaceGuard<VertexWorkspace> guard_vertices{wv};
  p_start_ = G.positions.row(q.s).transpose();
  sx_ = q.rec ? q.rec[q.s].ix : 0;
  sy_ = q.rec ? q.rec[q.s].iy : 0;
  if (algorithm_ == "astar") {
    if (!trace_vertices()) return std::move(res);
  } else {
    trace_states();
  }
  if (states_.empty()) return no_path_result();
  return path_result();
}

/// Snaps start and goal to their nearest vertices (detail::snap_endpoints);
/// false (res finished) when one has none within snap_tolerance.
bool Search::snap_endpoints(const Eigen::Vector3d& start, const Eigen::Vector3d& goal) {
  std::string message;
  const auto failed = allowed_ ? snap_restricted(G, allowed_, start, goal, cfg.snap_tolerance, res, message)
                               : detail::snap_endpoints(G, start, goal, cfg.snap_tolerance, res, message);
  if (failed) conclude(*failed, std::move(message));
  return !failed;
}

/// The endpoints, the headings and the weights of Eqs. 4-7.
void Search::set_query(std::optional<double> start_heading, std::optional<double> goal_heading) {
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
  q.eps = algorithm_ == "dijkstra" ? 0.0 : cfg.heuristic_inflation;
  q.w_h = algorithm_ == "astar" ? 0.0 : std::min(cfg.goal_heading_weight, cfg.heading_weight);
  q.grid_h = cfg.distance_heuristic == "grid";
  q.H = G.num_headings();
  q.NS = q.H + 1;
  if (q.H & (q.H - 1)) validation::fail("heading slot count must be a power of 2, got " + std::to_string(q.H));
  q.hshift = __builtin_ctz(static_cast<unsigned>(q.H));
  q.VH = static_cast<std::uint32_t>(G.num_vertices()) * static_cast<std::uint32_t>(q.H);
  q.full = q.H >= 32 ? ~0u : (1u << q.H) - 1u;
  for (int k = 0; k < q.H; ++k) q.angle[static_cast<std::size_t>(k)] = G.slot_heading(k);
  q.angle[static_cast<std::size_t>(q.H)] = q.start_heading;
  if (q.H > 8) {
    q.need_ccw.assign(static_cast<std::size_t>(q.H * q.H), 0u);
    q.need_cw.assign(static_cast<std::size_t>(q.H * q.H), 0u);
    for (int a = 0; a < q.H; ++a)
      for (int b = 0; b < q.H; ++b) {
        std::uint32_t ccw = 0, cw = 0;
        for (int j = a; j != b; j = (j + 1) % q.H) ccw |= 1u << j;
        for (int j = a; j != b; j = (j - 1 + q.H) % q.H) cw |= 1u << ((j - 1 + q.H) % q.H);
        q.need_ccw[static_cast<std::size_t>(a * q.H + b)] = ccw;
        q.need_cw[static_cast<std::size_t>(a * q.H + b)] = cw;
      }
    const detail::GroundLattice& lat = detail::ground_lattice(q.H);
    for (int d = 0; d < q.H; ++d)
      if (lat.dx[d] >= lat.dy[d] && lat.dy[d] >= 0)
        q.octant.push_back({lat.dx[d] * G.resolution, lat.dy[d] * G.resolution, lat.length[d] * G.resolution});
  }
}

/// Points the query at the graph's search data (derived here for a graph
/// edited without finalize()), and at the ground lattice's records (the
/// fast path: the "grid" heuristic from cell indices, the step's
/// c(n) + w_dist * l from the expanded vertex's own record).
void Search::bind_search_data() {
  const auto V = static_cast<std::size_t>(G.num_vertices());
  if (G.search_data.size() == V * 8 && G.arc_mask.size() == V) {
    q.hot = G.search_data.data();
    q.arcs = G.arc_mask.data();
  } else {
    TraversabilityGraph copy = G;
    copy.finalize();
    local_hot_ = std::move(copy.search_data);
    local_arcs_ = std::move(copy.arc_mask);
    q.hot = local_hot_.data();
    q.arcs = local_arcs_.data();
  }
  if (q.grid_h && G.search_records.size() == V && G.search_in.size() == V * 4 && V > 0) {
    q.rec = G.search_records.data();
    q.res = G.resolution;
    q.gx = q.rec[q.t].ix;
    q.gy = q.rec[q.t].iy;
    for (int e = 0; e < 8; ++e) q.w_run8[e] = q.w_dist * q.res * (e % 2 ? std::sqrt(2.0) : 1.0);
  }
}

/// Per lattice direction: its opposite, its heading slot and its unit xy
/// vector.
void Search::fill_direction_tables() {
  for (int d = 0; d < q.D; ++d)
    for (int e = 0; e < q.D; ++e)
      if (G.direction(e) == -G.direction(d)) q.opp[d] = e;
  for (int d = 0; d < q.D; ++d) {
    q.slot[d] = G.direction_slot(d);
    const Eigen::Vector3i o = G.direction(d);
    q.steps[d] = G.kind == GraphKind::Ground ? std::max(std::abs(o.x()), std::abs(o.y())) : 1.0;
    const double n = std::hypot(double(o.x()), double(o.y()));
    q.ux[d] = n > 0 ? o.x() / n : 0.0;
    q.uy[d] = n > 0 ? o.y() / n : 0.0;
  }
}

/// True (res finished as StartInvalid) when a given start heading puts the
/// footprint into an obstacle.
bool Search::start_heading_collides() {
  if (!q.has_start_heading || G.footprint_free(q.s, q.start_heading)) return false;
  std::ostringstream o;
  o << "start heading " << q.start_heading << " rad puts the robot's footprint into an obstacle at vertex " << q.s
    << " (clearance " << G.clearance[q.s] << " m)";
  conclude(PlanStatus::StartInvalid, o.str());
  return true;
}

/// Eq. 4's |turn| [rad] per slot pair, and which in-place turns from the
/// start heading to a slot keep the footprint free.
void Search::fill_turn_costs() {
  for (int a = 0; a < q.NS; ++a)
    for (int b = 0; b < q.NS; ++b) {
      const bool a_def = a < q.H || q.has_start_heading;
      q.turn[a][b] = (a == b || !a_def || b == q.H) ? 0.0 : std::abs(wrap_angle(q.slot_angle(b) - q.slot_angle(a)));
    }
  for (int b = 0; b < q.H; ++b) q.start_turn_ok[b] = G.rotation_free(q.s, q.start_heading, q.slot_angle(b));
  for (int k = 0; k < q.H; ++k)
    for (int j = 0; j < q.H; ++j)
      q.turn_into[static_cast<std::size_t>(k * q.H + j)] = j == k ? kInf : q.w_psi * q.turn[j][k];
}

/// The goal heading mode per arrival slot: the terminal cost ("soft": the
/// w_goal term; "hard": 0 within the tolerance, an in-place turn where the
/// robot may turn, else not a goal), the signed goal turn and Eq. 7's
/// heading term.
void Search::fill_goal_terms() {
  const bool can_turn_at_goal =
      q.hard && cfg.goal_turn_in_place && G.robot.omnidirectional && G.footprint_free(q.t, q.goal_heading);
  for (int k = 0; k < q.NS; ++k) {
    const bool defined = k < q.H || q.has_start_heading;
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
}

/// max_expansions, time_limit (every 4096 expansions) and cancellation
/// (every 1024; throws Cancelled, the workspace guards reset the buffers).
bool Search::over_limit() {
  if ((expansions_ & 1023) == 0) cancel_token_.throw_if_cancelled();
  if (expansions_ >= cfg.max_expansions) {
    limit_msg_ = "stopped after max_expansions = " + std::to_string(cfg.max_expansions) + " expansions";
    return true;
  }
  if ((expansions_ & 4095) == 0 && elapsed_since(t0_) > cfg.time_limit) {
    std::ostringstream o;
    o << "stopped at time_limit = " << cfg.time_limit << " s after " << expansions_ << " expansions";
    limit_msg_ = o.str();
    return true;
  }
  return false;
}

/// The vertex searches' relaxation: g and parent set, entry pushed; `best`
/// tracks the g of `target`.
void Search::relax_vertex(std::uint32_t v, double gnew, std::uint32_t parent, double f, int target, double& best) {
  wv.set(v, gnew, parent);
  if (static_cast<int>(v) == target) best = gnew;
  wv.heap.push({f, static_cast<float>(gnew), v});
}

/// A* over vertices only, step cost C_base + C_slope, distance heuristic
/// times eps.  Returns whether the goal vertex was reached; wv holds g and
/// parents.
template <bool kFast, bool kMask>
bool Search::vertex_astar(double eps) {
  wv.ensure(static_cast<std::size_t>(G.num_vertices()));
  const double ew = eps * q.w_dist;
  double best = kInf;  // g of the goal vertex
  relax_vertex(static_cast<std::uint32_t>(q.s), 0.0, kNone, ew * q.dist_h(q.s), q.t, best);
  while (!wv.heap.empty()) {
    if (best < kInf && wv.heap.all_above(best)) break;
    const HeapEntry top = wv.heap.pop();
    if (!(top.f < best)) continue;  // cannot lead to a better goal
    const double gc = wv.g(top.s);
    if (static_cast<float>(gc) != top.g) continue;  // stale: g improved since the push
    if (over_limit()) {
      limit_hit_ = true;
      return false;
    }
    ++expansions_;
    if constexpr (kFast) expand_vertex_record<kMask>(top.s, gc, ew, best);
    else expand_vertex_generic<kMask>(top.s, gc, ew, best);
  }
  return best < kInf;
}

/// Successors of a vertex from its own 128-byte record; a neighbour costs
/// only its 16-byte search node.
template <bool kMask>
void Search::expand_vertex_record(std::uint32_t cur, double gc, double ew, double& best) {
  const Record& r = q.rec[cur];
  const StepFrom from = step_from(r, gc);
  const int par = static_cast<int>(wv.node[cur].parent);  // no step back to it can improve it
  for (int d = 0; d < 8; ++d) {
    const int n = r.neighbors[d];
    if (n < 0 || n == par || !enters<kMask>(n)) continue;
    const double gnew = from.base + r.step[d] + eq5_uphill(from, d);
    if (!(gnew < wv.g(n))) continue;
    const double hn = ew * q.octile_cells(r.ix + detail::kDx8[d], r.iy + detail::kDy8[d], q.gx, q.gy);
    relax_vertex(static_cast<std::uint32_t>(n), gnew, cur, gnew + hn, q.t, best);
    // A pushed vertex is often expanded soon: start loading its record.
    __builtin_prefetch(&q.rec[n]);
    __builtin_prefetch(reinterpret_cast<const char*>(&q.rec[n]) + 64);
  }
}

/// Successors of a vertex from search_data (aerial, euclidean, edited graphs).
template <bool kMask>
void Search::expand_vertex_generic(std::uint32_t cur, double gc, double ew, double& best) {
  const double* pv = q.hot + static_cast<std::size_t>(cur) * 8;
  const double tv = pv[4], wx = pv[5], wy = pv[6];
  const std::int32_t* nb = &G.neighbors[static_cast<std::size_t>(cur) * q.D];
  for (int d = 0; d < q.D; ++d) {
    const int n = nb[d];
    if (n < 0 || !enters<kMask>(n)) continue;
    const double* pn = q.hot + static_cast<std::size_t>(n) * 8;
    const double dx = pn[0] - pv[0], dy = pn[1] - pv[1], dz = pn[2] - pv[2];
    const double gnew = gc + q.steps[d] * pn[3] + q.w_dist * std::sqrt(dx * dx + dy * dy + dz * dz) +
                        q.w_terrain * (tv + q.beta * (q.ux[d] * wx + q.uy[d] * wy));
    if (!(gnew < wv.g(n))) continue;
    relax_vertex(static_cast<std::uint32_t>(n), gnew, cur, gnew + ew * q.dist_h(n), q.t, best);
  }
}

/// Backward A* over vertices from the goal towards the start (needs
/// symmetric edges to enumerate in-edges), heuristic h_b(v) = w_dist *
/// D(v, start).  At the end wv.g(v) = d(v), the exact vertex-graph
/// cost-to-go, for every v with d(v) + h_b(v) < C0 = wv.g(start), and every
/// other v has d(v) + h_b(v) >= C0.  Returns whether the start was reached.
template <bool kMask>
bool Search::backward_vertex_astar() {
  wv.ensure(static_cast<std::size_t>(G.num_vertices()));
  double best = kInf;  // g of the start vertex
  relax_vertex(static_cast<std::uint32_t>(q.t), 0.0, kNone, h_start(q.t), q.s, best);
  while (!wv.heap.empty()) {
    if (best < kInf && wv.heap.all_above(best)) break;
    const HeapEntry top = wv.heap.pop();
    if (!(top.f < best)) continue;
    const double gc = wv.g(top.s);
    if (static_cast<float>(gc) != top.g) continue;
    if (over_limit()) {
      limit_hit_ = true;
      return false;
    }
    ++expansions_;
    if (q.rec) expand_backward_record<kMask>(top.s, gc, best);
    else expand_backward_generic<kMask>(top.s, gc, best);
  }
  return best < kInf;
}

/// In-neighbours u of v on the ground lattice: the edge u -> v is as long as
/// v -> u, whose c(u) + w_dist * l is v's own record's step[e]; u's 32 bytes
/// of search_in give c(u) and the slope at u.  They are read only when the
/// step's lower bound c(v) + w_dist * (xy run) (C_slope >= 0, l >= its xy
/// run), shrunk by kStepBoundSlack against rounding, can still improve
/// g(u).  h from the cell indices.
template <bool kMask>
void Search::expand_backward_record(std::uint32_t cur, double gc, double& best) {
  const double* in = G.search_in.data();
  const double cv = in[static_cast<std::size_t>(cur) * 4];
  const Record& r = q.rec[cur];
  const double base = gc + cv;
  const int par = static_cast<int>(wv.node[cur].parent);  // no step from it can improve it
  for (int e = 0; e < 8; ++e) {
    const int u = r.neighbors[e];
    if (u < 0 || u == par || !enters<kMask>(u)) continue;
    const double gu = wv.g(u);
    if (!(kStepBoundSlack * (base + q.w_run8[e]) < gu)) continue;  // no step u -> v can improve g(u)
    const int d = q.opp[e];
    const double* pu = in + static_cast<std::size_t>(u) * 4;  // c, sin, w_x, w_y
    const double gnew =
        gc + (r.step[e] - pu[0] + cv) + q.w_terrain * (pu[1] + q.beta * (q.ux[d] * pu[2] + q.uy[d] * pu[3]));
    if (!(gnew < gu)) continue;
    const double hu = q.w_dist * q.octile_cells(r.ix + detail::kDx8[e], r.iy + detail::kDy8[e], sx_, sy_);
    relax_vertex(static_cast<std::uint32_t>(u), gnew, cur, gnew + hu, q.s, best);
    __builtin_prefetch(&q.rec[u]);
    __builtin_prefetch(reinterpret_cast<const char*>(&q.rec[u]) + 64);
  }
}

/// In-neighbours u of v from search_data.  C_slope is evaluated at the
/// edge's source u, so u's record is read anyway; it also gives the edge
/// length (one cache line per u).
template <bool kMask>
void Search::expand_backward_generic(std::uint32_t cur, double gc, double& best) {
  const double* pv = q.hot + static_cast<std::size_t>(cur) * 8;
  const double cv = pv[3];
  const std::int32_t* nb = &G.neighbors[static_cast<std::size_t>(cur) * q.D];
  for (int e = 0; e < q.D; ++e) {
    const int u = nb[e];  // edge u -> v runs in direction d = opp[e]
    if (u < 0 || !enters<kMask>(u)) continue;
    const int d = q.opp[e];
    const double* pu = q.hot + static_cast<std::size_t>(u) * 8;
    const double dx = pv[0] - pu[0], dy = pv[1] - pu[1], dz = pv[2] - pu[2];
    const double gnew = gc + q.steps[d] * cv + q.w_dist * std::sqrt(dx * dx + dy * dy + dz * dz) +
                        q.w_terrain * (pu[4] + q.beta * (q.ux[d] * pu[5] + q.uy[d] * pu[6]));
    if (!(gnew < wv.g(u))) continue;
    relax_vertex(static_cast<std::uint32_t>(u), gnew, cur, gnew + h_start(u), q.s, best);
    // A pushed vertex is often expanded soon: start loading its adjacency.
    __builtin_prefetch(&G.neighbors[static_cast<std::size_t>(u) * q.D]);
  }
}

/// heading_astar, phase 1: a vertex-only search gives C0, the optimal cost
/// without heading terms.  Every heading-state path costs at least its
/// vertex path (turn costs are >= 0 and blocked turns only remove moves), so
/// vertex-graph costs bound the heading search's cost-to-go from below, much
/// more tightly than the distance alone where obstacle penalties make the
/// path cost exceed it (the bound of real-time adaptive A*).  Returns false
/// when the vertex graph has no path (then neither has the heading graph).
bool Search::run_phase1() {
  two_phase_ = algorithm_ == "heading_astar";
  backward_ = two_phase_ && G.symmetric_edges;
  if (backward_) {
    if (!(allowed_ ? backward_vertex_astar<true>() : backward_vertex_astar<false>())) return false;
    C0_ = wv.g(q.s);
  } else if (two_phase_) {
    if (!run_vertex_astar(1.0)) return false;
    C0_ = wv.g(q.t);
  }
  return true;
}

/// Eq. 7 with the phase-1 bound: the distance part (dg, ds: lower bounds D
/// of the path length [m] from v to the goal and to the start) is at least
/// w_dist*dg and
///  backward: d(v) where d(v) + w_dist*ds < C0 (exact there), else
///    C0 - w_dist*ds (then d(v) + w_dist*ds >= C0);
///  forward: C0 - g0(v) for a reached v (g0(v) >= its true cost from the
///    start, and C0 <= that + d(v));
/// the heading part is the larger of the least turning to the goal
/// (fill_turn_bounds) and the goal-heading term.  Admissible, not always
/// consistent: the search is label-correcting anyway.
double Search::eq7_heuristic(int v, int k, double dg, double ds, int cls) const {
  double hd = q.w_dist * dg;
  const double gv = wv.g(v);
  if (backward_) {
    const double hb = q.w_dist * ds;
    hd = std::max(hd, gv + hb < C0_ ? gv : C0_ - hb);
  } else if (two_phase_ && gv < kInf) {
    hd = std::max(hd, C0_ - gv);
  }
  const double turning = std::max(q.w_psi * q.turn_lb[static_cast<std::size_t>(cls)][static_cast<std::size_t>(k)],
                                  q.w_h * q.h_head[k]);
  return q.eps * (hd + turning);
}

/// Dominance between the states of one vertex v (heading_astar, ground
/// graphs): (v, k) with cost g is dominated by a sibling (v, j) already
/// labelled g_j when g_j + w_psi |turn(j, k)| <= g (< with `strict`).  Where
/// every in-place turn at v is free (arc_mask full), each move from (v, k)
/// is a move from (v, j) to the same state, and its Eq. 4 turn from j is at
/// most the turn j -> k plus the turn from k (triangle inequality on the
/// circle), so (v, k) leads to nothing (v, j) cannot reach at no greater
/// cost.  Not at the goal vertex (the terminal cost depends on the slot)
/// and not for slot H.  docs/planner.md, "Dominance between headings".
inline bool Search::dominated(int v, int k, double g, bool strict) const {
  if (v == q.t || k >= q.H || q.arcs[v] != q.full) return false;
  const double* gv = &ws.g[static_cast<std::size_t>(v) << q.hshift];
  const double* w = &q.turn_into[static_cast<std::size_t>(k * q.H)];
  const double m = q.H == 8 ? min_plus<8>(gv, w) : q.H == 16 ? min_plus<16>(gv, w) : min_plus<32>(gv, w);
  return strict ? m < g : m <= g;
}

/// The state search's relaxation; `best` tracks the virtual goal state's g.
void Search::relax_state(std::uint32_t st, double gnew, std::uint32_t parent, double f, double& best) {
  double& g = ws.g[st];
  if (gnew < g) {
    if (g == kInf) ws.touched.push_back(st);
    g = gnew;
    ws.parent[st] = parent;
    if (st == goal_state_) best = gnew;
    ws.heap.push({f, static_cast<float>(gnew), st});
  }
}

/// Goal test: arriving at the goal vertex in slot kn reaches the virtual goal
/// state at the slot's terminal cost, unless the goal heading mode refuses
/// the slot (terminal cost +inf).
void Search::test_goal(int n, int kn, double gnew, std::uint32_t sn, double& best) {
  if (n == q.t && q.terminal[kn] < kInf) relax_state(goal_state_, gnew + q.terminal[kn], sn, gnew + q.terminal[kn], best);
}

/// The label-correcting A* over (vertex, heading slot) states.
template <bool kFast, bool kMask>
void Search::state_astar(double& best) {
  while (!ws.heap.empty()) {
    if (best < kInf && ws.heap.all_above(best)) break;
    const HeapEntry top = ws.heap.pop();
    if (!(top.f < best)) continue;  // also the goal state itself
    const double gc = ws.g[top.s];
    if (static_cast<float>(gc) != top.g) continue;  // stale: g improved since the push
    if (prune_ && dominated(vertex_of(top.s), slot_of(top.s), gc, true)) continue;  // a sibling's label improved since the push
    if (over_limit()) {
      limit_hit_ = true;
      break;
    }
    ++expansions_;
    if constexpr (kFast) expand_state_record<kMask>(top.s, gc, best);
    else expand_state_generic<kMask>(top.s, gc, best);
  }
}

void Search::run_state_astar(double& best) {
  if (allowed_) {
    if (q.rec) state_astar<true, true>(best);
    else state_astar<false, true>(best);
  } else {
    if (q.rec) state_astar<true, false>(best);
    else state_astar<false, false>(best);
  }
}

/// Successors of state (v, k) from v's own record only (graph.hpp
/// SearchRecord): the Eq. 6 step along each edge whose in-place turn from k
/// is free; h from the cell indices.
template <bool kMask>
void Search::expand_state_record(std::uint32_t cur, double gc, double& best) {
  const int v = vertex_of(cur), k = slot_of(cur);
  const std::uint32_t mv = q.arcs[v];  // 0xFF: every in-place turn is free
  const Record& r = q.rec[v];
  const StepFrom from = step_from(r, gc);
  for (int d = 0; d < 8; ++d) {
    const int n = r.neighbors[d];
    if (n < 0 || !enters<kMask>(n)) continue;
    const int kn = q.slot[d];
    if (mv != 0xFFu && !q.turn_allowed(v, k, kn)) continue;
    const std::uint32_t sn = state_of(n, kn);
    const double gnew = from.base + r.step[d] + eq4_turn(k, kn) + eq5_uphill(from, d);  // Eq. 6
    if (!(gnew < ws.g[sn])) continue;
    if (prune_ && dominated(n, kn, gnew, false)) continue;
    double f = gnew;
    if (q.eps > 0) {
      const int cx = r.ix + detail::kDx8[d], cy = r.iy + detail::kDy8[d];
      f += eq7_heuristic(n, kn, q.octile_cells(cx, cy, q.gx, q.gy), q.octile_cells(cx, cy, sx_, sy_),
                         goal_class(q.gx - cx, q.gy - cy));
    }
    relax_state(sn, gnew, cur, f, best);
    __builtin_prefetch(&q.rec[n]);
    __builtin_prefetch(reinterpret_cast<const char*>(&q.rec[n]) + 64);
    test_goal(n, kn, gnew, sn, best);
  }
}

/// Successors of state (v, k) from search_data; vertical moves keep k.
template <bool kMask>
void Search::expand_state_generic(std::uint32_t cur, double gc, double& best) {
  const int v = vertex_of(cur), k = slot_of(cur);
  const std::uint32_t mv = q.arcs[v];
  const double* pv = q.hot + static_cast<std::size_t>(v) * 8;
  const double tv = pv[4], wx = pv[5], wy = pv[6];
  const std::int32_t* nb = &G.neighbors[static_cast<std::size_t>(v) * q.D];
  for (int d = 0; d < q.D; ++d) {
    const int n = nb[d];
    if (n < 0 || !enters<kMask>(n)) continue;
    const int kn = q.slot[d] >= 0 ? q.slot[d] : k;
    if (mv != q.full && !q.turn_allowed(v, k, kn)) continue;
    const std::uint32_t sn = state_of(n, kn);
    const double* pn = q.hot + static_cast<std::size_t>(n) * 8;
    const double dx = pn[0] - pv[0], dy = pn[1] - pv[1], dz = pn[2] - pv[2];
    const double len = std::sqrt(dx * dx + dy * dy + dz * dz);
    const double step = q.steps[d] * pn[3] + q.w_dist * len + eq4_turn(k, kn) +
                        q.w_terrain * (tv + q.beta * (q.ux[d] * wx + q.uy[d] * wy));  // Eq. 6
    const double gnew = gc + step;
    if (!(gnew < ws.g[sn])) continue;
    if (prune_ && dominated(n, kn, gnew, false)) continue;
    relax_state(sn, gnew, cur, q.eps > 0 ? gnew + eq7_heuristic(n, kn, q.dist_h(n), q.dist_to(n, p_start_), 16) : gnew,
                best);
    test_goal(n, kn, gnew, sn, best);
  }
}

/// heading_astar and dijkstra: phase 1, then the state search from the start
/// state (slot 8); on success states_ holds the path to the best goal
/// arrival (with a limit: the best one so far).
void Search::trace_states() {
  const bool vertex_path = run_phase1();
  prune_ = algorithm_ == "heading_astar" && G.kind == GraphKind::Ground;
  const std::size_t S = static_cast<std::size_t>(G.num_vertices()) * q.NS;
  goal_state_ = static_cast<std::uint32_t>(S);
  double best = kInf;  // cost of the best goal arrival (the goal state's g)
  if (vertex_path && !limit_hit_) {
    ws.ensure(S + 1);
    const std::uint32_t s0 = state_of(q.s, q.H);
    const int start_class = q.rec ? goal_class(q.gx - sx_, q.gy - sy_) : 16;
    relax_state(s0, 0.0, kNone, q.eps > 0 ? eq7_heuristic(q.s, q.H, q.dist_h(q.s), 0.0, start_class) : 0.0, best);
    if (q.s == q.t && q.terminal[q.H] < kInf) relax_state(goal_state_, q.terminal[q.H], s0, q.terminal[q.H], best);
    run_state_astar(best);
  }
  res.expansions = expansions_;
  res.scratch_bytes = ws.bytes() + wv.bytes();
  if (!(best < kInf)) return;
  std::uint32_t st = ws.parent[goal_state_];
  goal_slot_ = slot_of(st);
  for (; st != kNone; st = ws.parent[st]) states_.emplace_back(vertex_of(st), slot_of(st));
  std::reverse(states_.begin(), states_.end());
}

/// astar: the vertex search, then the heading slot of each incoming edge
/// along its path into states_.  False (res finished) when the path ends
/// outside a hard goal heading's tolerance and cannot turn in place there.
bool Search::trace_vertices() {
  // On a limit, wv still holds the best path to the goal found so far.
  const bool done = run_vertex_astar(cfg.heuristic_inflation) || (limit_hit_ && wv.g(q.t) < kInf);
  res.expansions = expansions_;
  res.scratch_bytes = wv.bytes();
  if (!done) return true;
  std::vector<int> vs;
  for (std::uint32_t st = static_cast<std::uint32_t>(q.t); st != kNone; st = wv.node[st].parent)
    vs.push_back(static_cast<int>(st));
  std::reverse(vs.begin(), vs.end());
  states_.emplace_back(vs[0], q.H);
  for (std::size_t i = 1; i < vs.size(); ++i) {
    int kn = states_.back().second;
    for (int d = 0; d < q.D; ++d)
      if (G.neighbors[static_cast<std::size_t>(vs[i - 1]) * q.D + d] == vs[i]) {
        if (q.slot[d] >= 0) kn = q.slot[d];
        break;
      }
    states_.emplace_back(vs[i], kn);
  }
  goal_slot_ = states_.back().second;
  if (q.terminal[goal_slot_] < kInf) return true;
  if (limit_hit_) {  // the incumbent is no answer
    conclude(PlanStatus::Limit, limit_msg_);
    return false;
  }
  std::ostringstream o;
  o << "astar reached the goal with heading " << q.slot_angle(goal_slot_)
    << " rad, outside the hard goal heading tolerance, and cannot turn in place there; "
       "astar has no heading state, use heading_astar";
  conclude(PlanStatus::NoPath, o.str());
  return false;
}

PlanResult Search::no_path_result() {
  if (limit_hit_) return finish(PlanStatus::Limit, limit_msg_);
  return finish(PlanStatus::NoPath, "no path: the search exhausted every state reachable from the start vertex " +
                                        std::to_string(q.s) + " without reaching the goal vertex " +
                                        std::to_string(q.t));
}

/// Path, headings and the Eq. 6 cost breakdown of states_, evaluated the
/// same way for every algorithm: C_base = c(v) + w_dist l, C_head (Eq. 4)
/// plus the goal's terminal cost, C_slope (Eq. 5).
void Search::eq6_breakdown() {
  const std::size_t K = states_.size();
  res.path.resize(static_cast<Eigen::Index>(K), 3);
  res.headings.resize(static_cast<Eigen::Index>(K));
  res.vertices.resize(static_cast<Eigen::Index>(K));
  double fallback = q.has_start_heading ? q.start_heading : (q.has_goal_heading ? q.goal_heading : 0.0);
  if (!q.has_start_heading)
    for (const auto& st : states_)
      if (st.second < q.H) {
        fallback = q.slot_angle(st.second);
        break;
      }
  for (std::size_t i = 0; i < K; ++i) {
    const int v = states_[i].first, k = states_[i].second;
    res.path.row(static_cast<Eigen::Index>(i)) = G.positions.row(v);
    res.vertices[static_cast<Eigen::Index>(i)] = v;
    res.headings[static_cast<Eigen::Index>(i)] = k < q.H ? q.slot_angle(k) : fallback;
    if (i == 0) continue;
    const int u = states_[i - 1].first, ku = states_[i - 1].second;
    int dir = -1;
    for (int d = 0; d < q.D; ++d)
      if (G.neighbors[static_cast<std::size_t>(u) * q.D + d] == v) {
        dir = d;
        break;
      }
    res.cost_base += q.steps[dir] * G.cost[v] + q.w_dist * q.edge_len(u, v);
    res.cost_heading += q.w_psi * q.turn[ku][k];
    res.cost_slope += q.terrain(u, dir);
  }
}

/// The result for the path in states_: its costs, the goal turn and the
/// last heading, Found (or Limit: the best path so far, not proven optimal).
PlanResult Search::path_result() {
  eq6_breakdown();
  const auto last = static_cast<Eigen::Index>(states_.size() - 1);
  res.cost_heading += q.terminal[goal_slot_];
  res.goal_turn = q.final_turn[goal_slot_];
  if (res.goal_turn != 0.0) res.headings[last] = q.goal_heading;
  else if (q.hard && goal_slot_ == q.H && !q.has_start_heading) res.headings[last] = q.goal_heading;
  res.cost = res.cost_base + res.cost_heading + res.cost_slope;
  std::ostringstream o;
  if (limit_hit_) {
    o << limit_msg_ << "; the path returned (" << states_.size() << " vertices, cost " << res.cost
      << ") is the best found so far, not proven optimal";
    return finish(PlanStatus::Limit, o.str());
  }
  o << "found a path of " << states_.size() << " vertices, cost " << res.cost << ", after " << expansions_
    << " expansions";
  return finish(PlanStatus::Found, o.str());
}

}  // namespace

PlanResult plan_graph(const TraversabilityGraph& G, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                      std::optional<double> start_heading, std::optional<double> goal_heading,
                      const std::string& algorithm, const PlannerConfig& cfg, const CancelCheck& cancel) {
  Search search(G, cfg, algorithm, cancel);
  cfg.validate();
  if (algorithm != "heading_astar" && algorithm != "dijkstra" && algorithm != "astar")
    validation::fail("algorithm must be one of 'heading_astar', 'astar', 'dijkstra', got '" + algorithm + "'");
  detail::validate_query(start, goal, start_heading, goal_heading);
  return search.run(start, goal, start_heading, goal_heading);
}

PlanResult plan_graph_restricted(const TraversabilityGraph& G, const std::vector<std::uint8_t>& allowed,
                                 const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                                 std::optional<double> start_heading, std::optional<double> goal_heading,
                                 const std::string& algorithm, const PlannerConfig& cfg, const CancelCheck& cancel) {
  if (allowed.size() != static_cast<std::size_t>(G.num_vertices()))
    validation::fail("allowed must have one entry per graph vertex (" + std::to_string(G.num_vertices()) +
                     "), got " + std::to_string(allowed.size()));
  Search search(G, cfg, algorithm, cancel, allowed.data());
  cfg.validate();
  if (algorithm != "heading_astar" && algorithm != "dijkstra" && algorithm != "astar")
    validation::fail("algorithm must be one of 'heading_astar', 'astar', 'dijkstra', got '" + algorithm + "'");
  detail::validate_query(start, goal, start_heading, goal_heading);
  return search.run(start, goal, start_heading, goal_heading);
}

}  // namespace mmnav

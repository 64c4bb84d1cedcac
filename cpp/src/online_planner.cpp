// OnlinePlanner: OnlineMap + graph patch (graph_patch.cpp) + plan(), and the
// replanning triggers.  Design: docs/online.md.
#include "mmnav/online_planner.hpp"

#include "graph_detail.hpp"
#include "mmnav/path_cost.hpp"
#include "mmnav/plan.hpp"
#include "mmnav/validation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

namespace mmnav {

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// [m] xy distance from p to the polyline `path` (K,3).
double distance_to_path_xy(const Points3& path, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < path.rows(); ++i) {
    const Eigen::Vector2d a = path.row(i).head<2>().transpose();
    const Eigen::Vector2d b = i + 1 < path.rows() ? path.row(i + 1).head<2>().transpose() : a;
    const Eigen::Vector2d ab = b - a, ap = p.head<2>() - a;
    const double den = ab.squaredNorm();
    const double t = den > 0 ? std::clamp(ap.dot(ab) / den, 0.0, 1.0) : 0.0;
    best = std::min(best, (ap - t * ab).norm());
  }
  return best;
}

/// Arc length [m] of the projection of p on the polyline `path` in xy, and
/// (cum) the cumulative arc length (K,) of its vertices.
double path_progress(const Points3& path, const Eigen::Vector3d& p, std::vector<double>& cum) {
  const Eigen::Index K = path.rows();
  cum.assign(static_cast<std::size_t>(K), 0.0);
  for (Eigen::Index i = 1; i < K; ++i)
    cum[static_cast<std::size_t>(i)] = cum[static_cast<std::size_t>(i - 1)] + (path.row(i) - path.row(i - 1)).norm();
  double best = std::numeric_limits<double>::infinity(), s = 0.0;
  for (Eigen::Index i = 0; i + 1 < K; ++i) {
    const Eigen::Vector2d a = path.row(i).head<2>().transpose(), b = path.row(i + 1).head<2>().transpose();
    const Eigen::Vector2d ab = b - a, ap = p.head<2>() - a;
    const double den = ab.squaredNorm();
    const double t = den > 0 ? std::clamp(ap.dot(ab) / den, 0.0, 1.0) : 0.0;
    const double d = (ap - t * ab).norm();
    if (d < best) {
      best = d;
      s = cum[static_cast<std::size_t>(i)] + t * (cum[static_cast<std::size_t>(i + 1)] - cum[static_cast<std::size_t>(i)]);
    }
  }
  return s;
}

}  // namespace

void OnlinePlannerConfig::validate() const {
  validation::require_non_negative("online.horizon", horizon, "m");
  validation::require_finite("online.horizon", horizon, "m");
  validation::require_positive("online.stray_tolerance", stray_tolerance, "m");
  validation::require_finite("online.stray_tolerance", stray_tolerance, "m");
}

const char* to_string(ReplanReason reason) {
  switch (reason) {
    case ReplanReason::None: return "none";
    case ReplanReason::NewGoal: return "new_goal";
    case ReplanReason::Blocked: return "blocked";
    case ReplanReason::Strayed: return "strayed";
  }
  return "none";
}

/// OnlineMap::snapshot() needs this many stored voxels.
constexpr std::size_t kMinVoxels = 3;

struct OnlinePlanner::Impl {
  OnlineMap map;
  RobotProfile robot;
  GraphConfig graph_config;
  PlannerConfig planner_config;
  std::string algorithm;
  OnlinePlannerConfig config;

  TraversabilityMap snap;
  std::shared_ptr<TraversabilityGraph> graph = std::make_shared<TraversabilityGraph>();  // replaced, never edited, by an update
  std::vector<int> level_vertex;  // snap level -> graph vertex (ground)
  bool have_graph = false;
  bool map_dirty = true;  // a scan was inserted since the last update
  GraphUpdateStats update;

  std::optional<Eigen::Vector3d> goal;
  std::optional<double> goal_heading;
  bool new_goal = false;

  PlanResult last;     // the last replan's result
  bool have_last = false;
  PlanResult current;  // the last found plan: the path the robot follows
  bool have_current = false;
  bool graph_changed_since_plan = true;
  Eigen::Vector3d last_start = Eigen::Vector3d::Zero();
  std::optional<double> last_start_heading;
  int replans = 0;

  Impl(const RobotProfile& r, const OnlineMapConfig& mc, const GraphConfig& gc, const PlannerConfig& pc,
       std::string alg, const OnlinePlannerConfig& c)
      : map(r, mc), robot(r), graph_config(gc), planner_config(pc), algorithm(std::move(alg)), config(c) {
    graph_config.validate();
    planner_config.validate();
    config.validate();
    const auto names = planner_algorithms();
    if (std::find(names.begin(), names.end(), algorithm) == names.end()) {
      std::string list;
      for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
      validation::fail("algorithm must be one of " + list + ", got '" + algorithm + "'");
    }
    last.algorithm = algorithm;
    last.message = "no replan yet";
  }

  void mark(const InsertStats& st) {
    if (st.num_points > st.num_nonfinite_dropped) map_dirty = true;
  }

  /// build_graph on the snapshot (first graph, aerial robots).
  void full_build(CancelToken& cancel, const CancelCheck& check) {
    graph = std::make_shared<TraversabilityGraph>(build_graph(snap, robot, graph_config, check));
    cancel.throw_if_cancelled();
    level_vertex = robot.aerial ? std::vector<int>{} : detail::ground_level_vertices(*graph, snap);
    update.full_rebuild = true;
    update.num_levels_recomputed = snap.grid.num_levels();
    update.num_vertices_recomputed = graph->num_vertices();
    update.num_cells_changed = snap.grid.num_cells();
  }

  const GraphUpdateStats& update_graph(const CancelCheck& check) {
    if (!map_dirty && have_graph) {
      update.updated = false;
      return update;
    }
    CancelToken cancel(check);
    update = GraphUpdateStats{};
    update.updated = true;
    const auto t0 = std::chrono::steady_clock::now();
    if (map.num_voxels() < kMinVoxels) {  // nothing to map yet: an empty graph
      snap = TraversabilityMap{};
      graph = std::make_shared<TraversabilityGraph>();
      graph->robot = robot;
      graph->config = graph_config;
      level_vertex.clear();
      have_graph = false;
      map_dirty = false;
      graph_changed_since_plan = true;
      return update;
    }
    TraversabilityMap next = map.snapshot(check);
    update.seconds_snapshot = seconds_since(t0);
    const auto t1 = std::chrono::steady_clock::now();
    if (!have_graph || robot.aerial) {
      snap = std::move(next);
      full_build(cancel, check);
    } else {
      detail::GraphPatchStats ps;
      std::vector<int> lv;
      graph = std::make_shared<TraversabilityGraph>(
          detail::patch_ground_graph(*graph, level_vertex, snap, next, lv, ps, cancel));
      level_vertex = std::move(lv);
      snap = std::move(next);
      update.full_rebuild = ps.full_rebuild;
      update.num_cells_changed = ps.num_cells_changed;
      update.num_cells_obstacles_changed = ps.num_cells_obstacles_changed;
      update.num_levels_recomputed = ps.num_levels_recomputed;
      update.num_vertices_recomputed = ps.num_vertices_recomputed;
      update.changed_box = ps.changed_box;
      update.seconds_diff = ps.seconds_diff;
      update.seconds_obstacles = ps.seconds_obstacles;
      update.seconds_region = ps.seconds_region;
      update.seconds_splice = ps.seconds_splice;
      update.seconds_finish = ps.seconds_finish;
    }
    update.seconds_graph = seconds_since(t1);
    update.num_vertices = graph->num_vertices();
    if (!robot.aerial)
      update.halo = detail::ground_graph_reach(robot, graph_config, snap.grid.resolution, graph_config.headings) *
                    snap.grid.resolution;
    have_graph = true;
    map_dirty = false;
    if (update.num_cells_changed > 0) graph_changed_since_plan = true;
    return update;
  }

  bool path_blocked(double horizon, const std::optional<Eigen::Vector3d>& from, const CancelCheck& check) {
    validation::require_non_negative("horizon_m", horizon, "m");
    validation::require_finite("horizon_m", horizon, "m");
    if (from && !from->allFinite()) validation::fail("from_point must be finite [m], got " + detail::format_point(*from));
    update_graph(check);
    if (!have_current) return false;
    const Points3& P = current.path;
    const Eigen::Index K = P.rows();
    if (K < 2) return false;
    std::vector<double> cum;
    const Eigen::Vector3d q = from ? *from : Eigen::Vector3d(P.row(0).transpose());
    const double s0 = path_progress(P, q, cum), s1 = std::min(s0 + horizon, cum.back());
    // The stretch [s0, s1] of arc length: its end points interpolated on
    // their segments (with the segment's heading), the waypoints between.
    auto point_at = [&](double s, Eigen::Vector3d& p, double& h) {
      const auto i = std::clamp<std::ptrdiff_t>(std::upper_bound(cum.begin(), cum.end(), s) - cum.begin(), 1, K - 1);
      const double len = cum[static_cast<std::size_t>(i)] - cum[static_cast<std::size_t>(i - 1)];
      const double t = len > 0 ? std::clamp((s - cum[static_cast<std::size_t>(i - 1)]) / len, 0.0, 1.0) : 1.0;
      p = ((1 - t) * P.row(i - 1) + t * P.row(i)).transpose();
      h = current.headings[i];
    };
    std::vector<Eigen::Vector3d> pts;
    std::vector<double> hs;
    Eigen::Vector3d p;
    double h;
    point_at(s0, p, h);
    pts.push_back(p);
    hs.push_back(h);
    for (Eigen::Index i = 0; i < K; ++i)
      if (cum[static_cast<std::size_t>(i)] > s0 && cum[static_cast<std::size_t>(i)] < s1) {
        pts.push_back(P.row(i).transpose());
        hs.push_back(current.headings[i]);
      }
    point_at(s1, p, h);
    pts.push_back(p);
    hs.push_back(h);
    Points3 stretch(static_cast<Eigen::Index>(pts.size()), 3);
    Eigen::VectorXd headings(static_cast<Eigen::Index>(pts.size()));
    for (std::size_t i = 0; i < pts.size(); ++i) {
      stretch.row(static_cast<Eigen::Index>(i)) = pts[i].transpose();
      headings[static_cast<Eigen::Index>(i)] = hs[i];
    }
    return !evaluate_path(*graph, stretch, headings, planner_config).collision_free;
  }

  PlanResult replan(const Eigen::Vector3d& start, std::optional<double> start_heading, const CancelCheck& check) {
    if (!goal) validation::fail("replan needs a goal: call set_goal first");
    detail::validate_query(start, *goal, start_heading, goal_heading);
    update_graph(check);
    const bool same_query = have_last && !new_goal && start == last_start && start_heading == last_start_heading;
    if (same_query && !graph_changed_since_plan) return last;
    last = plan(*graph, start, *goal, start_heading, goal_heading, algorithm, planner_config, check);
    have_last = true;
    if (last.found()) {
      current = last;
      have_current = true;
    }
    new_goal = false;
    graph_changed_since_plan = false;
    last_start = start;
    last_start_heading = start_heading;
    ++replans;
    return last;
  }

  ReplanReason needs_replan(const Eigen::Vector3d& position, std::optional<double> heading, const CancelCheck& check) {
    if (!position.allFinite()) validation::fail("position must be finite [m], got " + detail::format_point(position));
    if (heading && !std::isfinite(*heading))
      validation::fail("heading must be finite [rad], got " + std::to_string(*heading));
    if (!goal) return ReplanReason::None;
    if (new_goal || !have_current) return ReplanReason::NewGoal;
    if (path_blocked(config.horizon, position, check)) return ReplanReason::Blocked;
    if (distance_to_path_xy(current.path, position) > config.stray_tolerance) return ReplanReason::Strayed;
    return ReplanReason::None;
  }
};

OnlinePlanner::OnlinePlanner(const RobotProfile& robot, const OnlineMapConfig& map_config,
                             const GraphConfig& graph_config, const PlannerConfig& planner_config,
                             std::string algorithm, const OnlinePlannerConfig& config)
    : impl_(std::make_unique<Impl>(robot, map_config, graph_config, planner_config, std::move(algorithm), config)) {}
OnlinePlanner::~OnlinePlanner() = default;
OnlinePlanner::OnlinePlanner(OnlinePlanner&&) noexcept = default;
OnlinePlanner& OnlinePlanner::operator=(OnlinePlanner&&) noexcept = default;

InsertStats OnlinePlanner::insert(const Eigen::Ref<const Points3>& points, const Eigen::Matrix4d& sensor_to_world,
                                  double stamp, const CancelCheck& cancel) {
  const InsertStats st = impl_->map.insert(points, sensor_to_world, stamp, cancel);
  impl_->mark(st);
  return st;
}
InsertStats OnlinePlanner::insert(const Eigen::Ref<const Points3>& points,
                                  const Eigen::Matrix<double, 7, 1>& pose_xyz_wxyz, double stamp,
                                  const CancelCheck& cancel) {
  const InsertStats st = impl_->map.insert(points, pose_xyz_wxyz, stamp, cancel);
  impl_->mark(st);
  return st;
}
InsertStats OnlinePlanner::insert_prior(const Eigen::Ref<const Points3>& points, const CancelCheck& cancel) {
  const InsertStats st = impl_->map.insert_prior(points, cancel);
  impl_->mark(st);
  return st;
}
InsertStats OnlinePlanner::insert_prior(const TraversabilityMap& prior, const CancelCheck& cancel) {
  const InsertStats st = impl_->map.insert_prior(prior, cancel);
  impl_->mark(st);
  return st;
}

void OnlinePlanner::set_goal(const Eigen::Vector3d& goal, std::optional<double> goal_heading) {
  if (!goal.allFinite()) validation::fail("goal must be finite [m], got " + detail::format_point(goal));
  if (goal_heading && !std::isfinite(*goal_heading))
    validation::fail("goal_heading must be finite [rad], got " + std::to_string(*goal_heading));
  impl_->goal = goal;
  impl_->goal_heading = goal_heading;
  impl_->new_goal = true;
}
bool OnlinePlanner::has_goal() const { return impl_->goal.has_value(); }
Eigen::Vector3d OnlinePlanner::goal() const {
  if (!impl_->goal) validation::fail("goal: no goal set (call set_goal first)");
  return *impl_->goal;
}
std::optional<double> OnlinePlanner::goal_heading() const { return impl_->goal_heading; }

const GraphUpdateStats& OnlinePlanner::update_graph(const CancelCheck& cancel) { return impl_->update_graph(cancel); }
PlanResult OnlinePlanner::replan(const Eigen::Vector3d& start, std::optional<double> start_heading,
                                 const CancelCheck& cancel) {
  return impl_->replan(start, start_heading, cancel);
}
bool OnlinePlanner::path_blocked(double horizon_m, std::optional<Eigen::Vector3d> from_point,
                                 const CancelCheck& cancel) {
  return impl_->path_blocked(horizon_m, from_point, cancel);
}
ReplanReason OnlinePlanner::needs_replan(const Eigen::Vector3d& position, std::optional<double> heading,
                                         const CancelCheck& cancel) {
  return impl_->needs_replan(position, heading, cancel);
}

const OnlineMap& OnlinePlanner::map() const { return impl_->map; }
const TraversabilityMap& OnlinePlanner::snapshot() const { return impl_->snap; }
const TraversabilityGraph& OnlinePlanner::graph() const { return *impl_->graph; }
std::shared_ptr<const TraversabilityGraph> OnlinePlanner::graph_ptr() const { return impl_->graph; }
const PlanResult& OnlinePlanner::last_plan() const { return impl_->last; }
const PlanResult& OnlinePlanner::current_plan() const { return impl_->current; }
bool OnlinePlanner::has_current_plan() const { return impl_->have_current; }
const GraphUpdateStats& OnlinePlanner::last_update() const { return impl_->update; }
int OnlinePlanner::num_replans() const { return impl_->replans; }
const RobotProfile& OnlinePlanner::robot() const { return impl_->robot; }
const GraphConfig& OnlinePlanner::graph_config() const { return impl_->graph_config; }
const PlannerConfig& OnlinePlanner::planner_config() const { return impl_->planner_config; }
const OnlinePlannerConfig& OnlinePlanner::config() const { return impl_->config; }
const std::string& OnlinePlanner::algorithm() const { return impl_->algorithm; }

}  // namespace mmnav

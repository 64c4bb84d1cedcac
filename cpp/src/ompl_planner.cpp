// OMPL comparison planners (issue 6).  OMPL headers stay in this file.  See
// ompl_planner.hpp for the contract and docs/ompl.md for the design.
#include "mmnav/ompl_planner.hpp"

#include "graph_detail.hpp"
#include "mmnav/path_cost.hpp"
#include "mmnav/validation.hpp"

#include <ompl/base/OptimizationObjective.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/StateSampler.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/goals/GoalSampleableRegion.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/DubinsStateSpace.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/base/spaces/ReedsSheppStateSpace.h>
#include <ompl/base/spaces/SE2StateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/informedtrees/BITstar.h>
#include <ompl/geometric/planners/prm/PRMstar.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <sstream>

namespace mmnav {

namespace ob = ompl::base;
namespace og = ompl::geometric;
using detail::kInf;
using detail::kPi;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// A heading [rad] in OMPL's SO2 range [-pi, pi) (mmnav's is (-pi, pi]).
double so2(double a) {
  const double w = wrap_angle(a);
  return w >= kPi ? -kPi : w;
}

const std::vector<std::string>& state_space_names() {
  static const std::vector<std::string> n = {"auto", "se2", "dubins", "reeds_shepp", "xyz"};
  return n;
}

std::string quoted_list(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "'" : ", '") + n + "'";
  return s;
}

std::string num(double v) {
  std::ostringstream o;
  o.precision(6);
  o << v;
  return o.str();
}

/// Silences OMPL's console once per process and fixes OMPL's process-wide
/// seed from the first query (ompl::RNG::setSeed only takes effect before
/// OMPL creates its first generator).
void init_ompl_once(std::uint32_t seed) {
  static std::once_flag once;
  std::call_once(once, [seed] {
    ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
    ompl::RNG::setSeed(seed == 0 ? 1u : seed);  // OMPL treats 0 as "not set"
  });
}

/// Everything the validity checker, objective, sampler and goal share.
struct Ctx {
  const TraversabilityGraph& G;
  PlannerConfig pcfg;
  bool aerial = false;
  bool has_yaw = true;  // SE2-based space
  double res = 0.0;
  double ztol = 0.0;
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};  // state bounds [m]
  // [m] motions are checked at states this far apart (resolution / 4): a
  // segment between two checked states in free cells cuts a missing cell's
  // corner by less than evaluate_path()'s surface_band().
  double check_step = 0.0;
  mutable std::atomic<long long> checks{0};
  // End of the search: set just before solve().  Past it (or once the
  // termination condition has fired, `stopped`) every state is answered
  // invalid at once.  That is always safe (a refused state or motion never
  // enters a path) and it bounds how far a planner runs over its budget: OMPL
  // tests its termination condition only between iterations, and one PRM*
  // milestone (k* neighbours, each a motion check) or RRT* rewiring step
  // costs tens of ms on a loaded 2-core machine.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  mutable std::atomic<bool> stopped{false};

  Ctx(const TraversabilityGraph& g, const PlannerConfig& p) : G(g), pcfg(p) {}

  void pose(const ob::State* s, double& x, double& y, double& z, double& yaw) const {
    if (aerial) {
      const auto* r = s->as<ob::RealVectorStateSpace::StateType>();
      x = r->values[0];
      y = r->values[1];
      z = r->values[2];
      yaw = 0.0;
    } else {
      const auto* r = s->as<ob::SE2StateSpace::StateType>();
      x = r->getX();
      y = r->getY();
      z = kNaN;
      yaw = r->getYaw();
    }
  }

  /// Ground: is there a vertex in the cell under (x, y) (any level) on whose
  /// surface the footprint at `yaw` is clear?  Returns it, or -1.
  int free_vertex_under(double x, double y, double yaw) const {
    const double fx = (x - G.x0) / res, fy = (y - G.y0) / res;
    if (!(fx >= 0.0 && fy >= 0.0 && fx < G.nx && fy < G.ny)) return -1;
    const long c = static_cast<long>(std::floor(fy)) * G.nx + static_cast<long>(std::floor(fx));
    for (int v = G.cell_start[c]; v < G.cell_start[c + 1]; ++v)
      if (footprint_free_at(G, v, x, y, yaw)) return v;
    return -1;
  }

  bool expired() const {
    return stopped.load(std::memory_order_relaxed) || std::chrono::steady_clock::now() >= deadline;
  }

  bool valid(const ob::State* s) const {
    if (expired()) return false;
    checks.fetch_add(1, std::memory_order_relaxed);
    double x, y, z, yaw;
    pose(s, x, y, z, yaw);
    for (int k = 0; k < (aerial ? 3 : 2); ++k) {
      const double c = k == 0 ? x : (k == 1 ? y : z);
      if (!(c >= lo[k] && c <= hi[k])) return false;
    }
    if (aerial) return surface_vertex(G, x, y, z, 0.0) >= 0;  // the voxel containing it is free
    return free_vertex_under(x, y, yaw) >= 0;
  }

  /// Any vertex under the state (for costs; no footprint test).
  int vertex_under(double x, double y, double z) const {
    if (aerial) return surface_vertex(G, x, y, z, 0.0);
    return surface_vertex(G, x, y, std::nullopt, 0.0);
  }
};

class Validity : public ob::StateValidityChecker {
 public:
  Validity(const ob::SpaceInformationPtr& si, const Ctx& c) : ob::StateValidityChecker(si), c_(c) {}
  bool isValid(const ob::State* s) const override { return c_.valid(s); }

 private:
  const Ctx& c_;
};

/// "mmnav" objective: the evaluate_path() cost written as a density, so a
/// path resampled at ~one resolution per waypoint scores about the same.
/// A motion a -> b is cut into pieces of <= resolution; a piece of 3D length
/// l (xy length l_xy) ending on vertex v_n, starting on v_c, with yaw change
/// dpsi costs
///   w_dist * l + (c(v_n) + C_slope(v_c, dir)) * l_xy / resolution + w_psi * |dpsi|.
/// Every piece costs >= w_dist * l, so w_dist * (Euclidean distance) is an
/// admissible heuristic (motionCostHeuristic, cost-to-go).
///
/// The cost-to-go is the motion heuristic to the goal point (where every goal
/// sample lies), with no allowance for the goal tolerance: BIT* bounds the
/// solution cost from below by the motion heuristic between its start and goal
/// samples, and its informed sampler rejects every state whose heuristic
/// solution cost (motion heuristic from the start + cost-to-go) is below that
/// bound.  A cost-to-go smaller by the tolerance would put the ellipse
/// |s x| + |x g| < |s g| + tolerance below it, and BIT* would never sample there.
class EqSixObjective : public ob::OptimizationObjective {
 public:
  EqSixObjective(const ob::SpaceInformationPtr& si, const Ctx& c, double gx, double gy, double gz)
      : ob::OptimizationObjective(si), c_(c), gx_(gx), gy_(gy), gz_(gz) {
    description_ = "mmnav Eq. 6 cost density";
    setCostToGoHeuristic([this](const ob::State* s, const ob::Goal*) { return ob::Cost(to_goal(s)); });
  }
  ob::Cost stateCost(const ob::State*) const override { return identityCost(); }
  ob::Cost motionCost(const ob::State* a, const ob::State* b) const override {
    const double dist = si_->distance(a, b);
    const int n = std::max(1, static_cast<int>(std::ceil(dist / c_.res)));
    ob::State* tmp = si_->allocState();
    double px, py, pz, pyaw;
    c_.pose(a, px, py, pz, pyaw);
    int pv = c_.vertex_under(px, py, pz);
    if (!c_.aerial) pz = pv >= 0 ? c_.G.positions(pv, 2) : 0.0;
    double total = 0.0;
    const double w_dist = c_.G.config.distance_weight;
    for (int j = 1; j <= n; ++j) {
      double x, y, z, yaw;
      if (j == n) {
        c_.pose(b, x, y, z, yaw);
      } else {
        si_->getStateSpace()->interpolate(a, b, static_cast<double>(j) / n, tmp);
        c_.pose(tmp, x, y, z, yaw);
      }
      const int v = c_.vertex_under(x, y, z);
      if (!c_.aerial) z = v >= 0 ? c_.G.positions(v, 2) : pz;
      const double dx = x - px, dy = y - py, dz = z - pz;
      const double lxy = std::hypot(dx, dy), l = std::sqrt(lxy * lxy + dz * dz);
      double piece = w_dist * l;
      if (v >= 0) piece += c_.G.cost[v] * lxy / c_.res;
      if (pv >= 0 && lxy > 1e-12 && c_.pcfg.terrain_weight != 0.0 && c_.G.slope[pv] != 0.0) {
        const double nx = c_.G.normals(pv, 0), ny = c_.G.normals(pv, 1), nxy = std::hypot(nx, ny);
        const double cosphi = nxy > 1e-12 ? -(dx * nx + dy * ny) / (lxy * nxy) : 0.0;
        piece += c_.pcfg.terrain_weight * std::sin(c_.G.slope[pv]) * (1.0 + c_.pcfg.uphill_bias * cosphi) * lxy /
                 c_.res;
      }
      if (c_.has_yaw) piece += c_.pcfg.heading_weight * std::abs(wrap_angle(yaw - pyaw));
      total += piece;
      px = x;
      py = y;
      pz = z;
      pyaw = yaw;
      pv = v;
    }
    si_->freeState(tmp);
    return ob::Cost(total);
  }
  ob::Cost motionCostHeuristic(const ob::State* a, const ob::State* b) const override {
    double ax, ay, az, ayaw, bx, by, bz, byaw;
    c_.pose(a, ax, ay, az, ayaw);
    c_.pose(b, bx, by, bz, byaw);
    return ob::Cost(distance_cost(ax, ay, az, bx, by, bz));
  }

 private:
  /// w_dist * the xy (aerial: xyz) distance between two points.
  double distance_cost(double ax, double ay, double az, double bx, double by, double bz) const {
    double d = std::hypot(ax - bx, ay - by);
    if (c_.aerial) d = std::sqrt(d * d + (az - bz) * (az - bz));
    return c_.G.config.distance_weight * d;
  }
  double to_goal(const ob::State* s) const {
    double x, y, z, yaw;
    c_.pose(s, x, y, z, yaw);
    return distance_cost(x, y, z, gx_, gy_, gz_);
  }
  const Ctx& c_;
  double gx_, gy_, gz_;
};

/// Uniform / near / Gaussian sampling over the state bounds with a generator
/// seeded per query (OMPL's default samplers take their seeds from the
/// process-wide sequence).
class SeededSampler : public ob::StateSampler {
 public:
  SeededSampler(const ob::StateSpace* space, const Ctx& c, std::uint32_t seed) : ob::StateSampler(space), c_(c) {
    rng_.setLocalSeed(seed);
  }
  void sampleUniform(ob::State* s) override {
    if (c_.aerial) {
      auto* r = s->as<ob::RealVectorStateSpace::StateType>();
      for (int k = 0; k < 3; ++k) r->values[k] = rng_.uniformReal(c_.lo[k], c_.hi[k]);
    } else {
      auto* r = s->as<ob::SE2StateSpace::StateType>();
      r->setX(rng_.uniformReal(c_.lo[0], c_.hi[0]));
      r->setY(rng_.uniformReal(c_.lo[1], c_.hi[1]));
      r->setYaw(rng_.uniformReal(-kPi, kPi));
    }
  }
  void sampleUniformNear(ob::State* s, const ob::State* near, double d) override {
    space_->copyState(s, near);
    perturb(s, [&](double) { return rng_.uniformReal(-d, d); });
  }
  void sampleGaussian(ob::State* s, const ob::State* mean, double sd) override {
    space_->copyState(s, mean);
    perturb(s, [&](double) { return rng_.gaussian(0.0, sd); });
  }

 private:
  template <class F>
  void perturb(ob::State* s, F&& delta) {
    if (c_.aerial) {
      auto* r = s->as<ob::RealVectorStateSpace::StateType>();
      for (int k = 0; k < 3; ++k) r->values[k] = std::clamp(r->values[k] + delta(0.0), c_.lo[k], c_.hi[k]);
    } else {
      auto* r = s->as<ob::SE2StateSpace::StateType>();
      r->setX(std::clamp(r->getX() + delta(0.0), c_.lo[0], c_.hi[0]));
      r->setY(std::clamp(r->getY() + delta(0.0), c_.lo[1], c_.hi[1]));
      r->setYaw(so2(r->getYaw() + delta(0.0)));
    }
  }
  const Ctx& c_;
};

/// Goal: the goal vertex's xy (aerial: xyz) within `tol`; with a "hard" goal
/// heading also the yaw within the planner's tolerance.  Goal samples are the
/// goal point at the goal heading, or, without one, at each free 45 deg slot
/// in turn (a finite set: BIT* and PRM* add every goal sample to their graph).
class Goal : public ob::GoalSampleableRegion {
 public:
  Goal(const ob::SpaceInformationPtr& si, const Ctx& c, double x, double y, double z, std::optional<double> heading,
       bool hard, double tol)
      : ob::GoalSampleableRegion(si), c_(c), x_(x), y_(y), z_(z), heading_(heading), hard_(hard) {
    setThreshold(tol);
    if (c_.aerial || (hard_ && heading_)) {
      yaws_.push_back(heading_.value_or(0.0));
    } else {  // the wanted heading first (soft mode), then every free slot
      if (heading_ && c_.free_vertex_under(x_, y_, *heading_) >= 0) yaws_.push_back(*heading_);
      for (int k = 0; k < 8; ++k)
        if (c_.free_vertex_under(x_, y_, detail::slot_heading(k)) >= 0) yaws_.push_back(detail::slot_heading(k));
    }
  }
  bool has_free_yaw() const { return !yaws_.empty(); }
  double distanceGoal(const ob::State* s) const override {
    double x, y, z, yaw;
    c_.pose(s, x, y, z, yaw);
    double d = std::hypot(x - x_, y - y_);
    if (c_.aerial) d = std::sqrt(d * d + (z - z_) * (z - z_));
    if (hard_ && heading_ && c_.has_yaw) {
      const double off = std::abs(wrap_angle(yaw - *heading_)) - c_.pcfg.goal_heading_tolerance;
      if (off > 0) d += threshold_ + off;  // outside the heading tolerance: never satisfied
    }
    return d;
  }
  void sampleGoal(ob::State* s) const override {
    if (c_.aerial) {
      auto* r = s->as<ob::RealVectorStateSpace::StateType>();
      r->values[0] = x_;
      r->values[1] = y_;
      r->values[2] = z_;
      return;
    }
    auto* r = s->as<ob::SE2StateSpace::StateType>();
    r->setX(x_);
    r->setY(y_);
    const std::size_t k = next_.fetch_add(1, std::memory_order_relaxed);
    r->setYaw(so2(yaws_.empty() ? 0.0 : yaws_[k % yaws_.size()]));
  }
  unsigned int maxSampleCount() const override { return static_cast<unsigned int>(yaws_.size()); }

 private:
  const Ctx& c_;
  double x_, y_, z_;
  std::optional<double> heading_;
  bool hard_;
  std::vector<double> yaws_;
  mutable std::atomic<std::size_t> next_{0};
};

// Planners with their own generators reseeded per query.
class SeededRRTstar : public og::RRTstar {
 public:
  SeededRRTstar(const ob::SpaceInformationPtr& si, std::uint32_t seed) : og::RRTstar(si) { rng_.setLocalSeed(seed); }
};
class SeededRRTConnect : public og::RRTConnect {
 public:
  SeededRRTConnect(const ob::SpaceInformationPtr& si, std::uint32_t seed) : og::RRTConnect(si) {
    rng_.setLocalSeed(seed);
  }
};
/// PRM* that can tell, under its graph lock, whether the roadmap already
/// connects a start and a goal milestone (PRM* in OMPL 1.5 never calls the
/// intermediate-solution callback).
class PolledPRMstar : public og::PRMstar {
 public:
  PolledPRMstar(const ob::SpaceInformationPtr& si, std::uint32_t seed) : og::PRMstar(si) { rng_.setLocalSeed(seed); }
  /// Has PRM's solution thread found a path yet (its best cost is finite)?
  /// Reads one double and touches none of PRM's containers: the solution
  /// thread appends goal milestones to goalM_ without a lock, so walking
  /// startM_ x goalM_ from the polling thread read a vector while it grew.
  bool roadmap_connects() const { return std::isfinite(bestCost_.value()); }
};

std::uint32_t mix(std::uint32_t seed, std::uint32_t salt) {
  std::uint64_t z = (static_cast<std::uint64_t>(seed) << 32) ^ (0x9E3779B97F4A7C15ull * (salt + 1));
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  const auto r = static_cast<std::uint32_t>(z);
  return r == 0 ? 1u : r;
}

}  // namespace

void OmplConfig::validate() const {
  using namespace validation;
  require_positive("ompl.budget", budget, "s");
  require_finite("ompl.budget", budget, "s");
  if (std::find(state_space_names().begin(), state_space_names().end(), state_space) == state_space_names().end())
    fail("ompl.state_space must be one of " + quoted_list(state_space_names()) + ", got '" + state_space + "'");
  require_non_negative("ompl.turning_radius", turning_radius, "m");
  require_finite("ompl.turning_radius", turning_radius, "m");
  if (objective != "mmnav" && objective != "length")
    fail("ompl.objective must be one of 'mmnav', 'length', got '" + objective + "'");
  require_non_negative("ompl.range", range, "m");
  require_finite("ompl.range", range, "m");
  require_in_range("ompl.goal_bias", goal_bias, 0.0, 1.0, "-");
  require_finite("ompl.goal_tolerance", goal_tolerance, "m");
}

std::string ompl_state_space(const TraversabilityGraph& G, const OmplConfig& cfg) {
  cfg.validate();
  const bool aerial = G.kind == GraphKind::Aerial;
  if (cfg.state_space == "auto") {
    if (aerial) return "xyz";
    return G.robot.omnidirectional ? "se2" : "dubins";
  }
  if (aerial && cfg.state_space != "xyz")
    validation::fail("ompl.state_space '" + cfg.state_space +
                     "' does not fit an aerial graph; choose one of 'auto', 'xyz'");
  if (!aerial && cfg.state_space == "xyz")
    validation::fail("ompl.state_space 'xyz' is for aerial graphs; for a ground graph choose one of 'auto', 'se2', "
                     "'dubins', 'reeds_shepp'");
  return cfg.state_space;
}

double ompl_turning_radius(const RobotProfile& r, const OmplConfig& cfg) {
  if (cfg.turning_radius > 0 && std::isfinite(cfg.turning_radius)) return cfg.turning_radius;
  if (r.min_turning_radius > 0 && std::isfinite(r.min_turning_radius)) return r.min_turning_radius;
  const double derived = r.max_speed / r.max_yaw_rate;
  if (r.max_speed > 0 && r.max_yaw_rate > 0 && std::isfinite(derived) && derived > 0) return derived;
  validation::fail("cannot derive a turning radius for robot '" + r.name + "': ompl.turning_radius = " +
                   num(cfg.turning_radius) + ", robot.min_turning_radius = " + num(r.min_turning_radius) +
                   ", robot.max_speed / robot.max_yaw_rate = " + num(r.max_speed) + " / " + num(r.max_yaw_rate) +
                   "; set one of ompl.turning_radius > 0, robot.min_turning_radius > 0, or finite positive "
                   "robot.max_speed and robot.max_yaw_rate");
}

PlanResult plan_ompl(const TraversabilityGraph& G, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                     std::optional<double> start_heading, std::optional<double> goal_heading,
                     const std::string& algorithm, const OmplConfig& cfg, const PlannerConfig& pcfg,
                     const CancelCheck& cancel) {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(clock::now() - t0).count(); };
  const auto names = ompl_algorithms();
  if (std::find(names.begin(), names.end(), algorithm) == names.end())
    validation::fail("algorithm must be one of " + quoted_list(planner_algorithms()) + ", got '" + algorithm + "'");
  cfg.validate();
  pcfg.validate();
  const std::string space_name = ompl_state_space(G, cfg);
  const double radius = (space_name == "dubins" || space_name == "reeds_shepp") ? ompl_turning_radius(G.robot, cfg)
                                                                                 : 0.0;
  detail::validate_query(start, goal, start_heading, goal_heading);
  init_ompl_once(cfg.seed);

  PlanResult res;
  res.algorithm = algorithm;
  const int V = G.num_vertices();
  auto finish = [&](PlanStatus st, const std::string& msg) {
    res.status = st;
    res.message = msg;
    res.time_s = elapsed();
    return res;
  };
  auto snap_message = [&](const char* which, const Eigen::Vector3d& p, double d) {
    return detail::snap_failure_message(which, p, d, V, pcfg.snap_tolerance);
  };
  double ds = kInf, dg = kInf;
  res.start_vertex = G.nearest_vertex(start, pcfg.snap_tolerance, &ds);
  res.start_distance = ds;
  if (res.start_vertex < 0) return finish(PlanStatus::StartInvalid, snap_message("start", start, ds));
  res.goal_vertex = G.nearest_vertex(goal, pcfg.snap_tolerance, &dg);
  res.goal_distance = dg;
  if (res.goal_vertex < 0) return finish(PlanStatus::GoalInvalid, snap_message("goal", goal, dg));

  const bool aerial = G.kind == GraphKind::Aerial;
  Ctx ctx(G, pcfg);
  ctx.aerial = aerial;
  ctx.has_yaw = !aerial;
  ctx.res = G.resolution;
  ctx.ztol = surface_z_tolerance(G);
  ctx.check_step = 0.25 * G.resolution;
  ctx.lo[0] = G.x0;
  ctx.hi[0] = G.x0 + G.nx * G.resolution;
  ctx.lo[1] = G.y0;
  ctx.hi[1] = G.y0 + G.ny * G.resolution;
  ctx.lo[2] = G.z0;
  ctx.hi[2] = G.z0 + std::max(1, G.nz) * G.resolution;
  const Eigen::Vector3d ps = G.positions.row(res.start_vertex).transpose();
  const Eigen::Vector3d pg = G.positions.row(res.goal_vertex).transpose();
  const double tol = cfg.goal_tolerance >= 0 ? cfg.goal_tolerance : 0.5 * G.resolution;
  const bool hard = goal_heading && pcfg.goal_heading_mode == "hard";
  std::optional<double> goal_yaw;
  if (goal_heading && pcfg.goal_heading_mode != "ignore") goal_yaw = wrap_angle(*goal_heading);

  // Start yaw: the given one, else towards the goal, else the free 45 deg
  // slot closest to that.
  double start_yaw = 0.0;
  if (!aerial) {
    if (start_heading) {
      start_yaw = wrap_angle(*start_heading);
      if (!footprint_free_at(G, res.start_vertex, ps.x(), ps.y(), start_yaw)) {
        std::ostringstream o;
        o << "start heading " << start_yaw << " rad puts the robot's footprint into an obstacle at vertex "
          << res.start_vertex;
        return finish(PlanStatus::StartInvalid, o.str());
      }
    } else {
      const double want = std::atan2(pg.y() - ps.y(), pg.x() - ps.x());
      bool ok = footprint_free_at(G, res.start_vertex, ps.x(), ps.y(), want);
      start_yaw = want;
      if (!ok) {
        double best = kInf;
        for (int k = 0; k < 8; ++k) {
          const double h = detail::slot_heading(k);
          const double d = std::abs(wrap_angle(h - want));
          if (d < best && footprint_free_at(G, res.start_vertex, ps.x(), ps.y(), h)) {
            best = d;
            start_yaw = h;
            ok = true;
          }
        }
      }
      if (!ok)
        return finish(PlanStatus::StartInvalid, "the robot's footprint collides at the start vertex " +
                                                    std::to_string(res.start_vertex) + " at every heading tried");
    }
  }

  // State space.
  ob::StateSpacePtr space;
  if (aerial) {
    auto s = std::make_shared<ob::RealVectorStateSpace>(3);
    ob::RealVectorBounds b(3);
    for (int k = 0; k < 3; ++k) {
      b.setLow(k, ctx.lo[k]);
      b.setHigh(k, ctx.hi[k]);
    }
    s->setBounds(b);
    space = s;
  } else {
    std::shared_ptr<ob::SE2StateSpace> s;
    if (space_name == "dubins")
      // Asymmetric: OMPL's symmetric Dubins distance interpolates the shorter
      // of a->b and b->a, the latter driven in reverse; forward-only needs false.
      s = std::make_shared<ob::DubinsStateSpace>(radius, false);
    else if (space_name == "reeds_shepp")
      s = std::make_shared<ob::ReedsSheppStateSpace>(radius);
    else
      s = std::make_shared<ob::SE2StateSpace>();
    ob::RealVectorBounds b(2);
    b.setLow(0, ctx.lo[0]);
    b.setHigh(0, ctx.hi[0]);
    b.setLow(1, ctx.lo[1]);
    b.setHigh(1, ctx.hi[1]);
    s->setBounds(b);
    space = s;
  }
  auto sampler_count = std::make_shared<std::atomic<std::uint32_t>>(0);
  const std::uint32_t seed = cfg.seed;
  space->setStateSamplerAllocator([&ctx, seed, sampler_count](const ob::StateSpace* sp) -> ob::StateSamplerPtr {
    return std::make_shared<SeededSampler>(sp, ctx, mix(seed, 100 + sampler_count->fetch_add(1)));
  });
  auto si = std::make_shared<ob::SpaceInformation>(space);
  si->setStateValidityChecker(std::make_shared<Validity>(si, ctx));
  si->setStateValidityCheckingResolution(std::min(0.5, ctx.check_step / space->getMaximumExtent()));
  si->setup();

  auto pdef = std::make_shared<ob::ProblemDefinition>(si);
  ob::ScopedState<> s0(space), g0(space);
  if (aerial) {
    for (int k = 0; k < 3; ++k) {
      s0->as<ob::RealVectorStateSpace::StateType>()->values[k] = ps[k];
      g0->as<ob::RealVectorStateSpace::StateType>()->values[k] = pg[k];
    }
  } else {
    auto* a = s0->as<ob::SE2StateSpace::StateType>();
    a->setXY(ps.x(), ps.y());
    a->setYaw(so2(start_yaw));
  }
  pdef->addStartState(s0);
  if (!ctx.valid(s0.get()))
    return finish(PlanStatus::StartInvalid, "the start state is not valid for the OMPL state space (footprint or "
                                            "bounds) at vertex " + std::to_string(res.start_vertex));
  auto goal_region = std::make_shared<Goal>(si, ctx, pg.x(), pg.y(), pg.z(), goal_yaw, hard, tol);
  pdef->setGoal(goal_region);
  if (!aerial && (!goal_region->has_free_yaw() || (hard && ctx.free_vertex_under(pg.x(), pg.y(), *goal_yaw) < 0))) {
    std::ostringstream o;
    if (hard)
      o << "goal heading " << *goal_yaw << " rad puts the robot's footprint into an obstacle at vertex "
        << res.goal_vertex;
    else
      o << "the robot's footprint collides at the goal vertex " << res.goal_vertex << " at every 45 deg heading";
    return finish(PlanStatus::GoalInvalid, o.str());
  }
  if (cfg.objective == "mmnav")
    pdef->setOptimizationObjective(std::make_shared<EqSixObjective>(si, ctx, pg.x(), pg.y(), pg.z()));
  else
    pdef->setOptimizationObjective(std::make_shared<ob::PathLengthOptimizationObjective>(si));

  std::atomic<double> first_time{kNaN};
  std::atomic<bool> have_first{false};
  auto note_first = [&] {
    bool expected = false;
    if (have_first.compare_exchange_strong(expected, true)) first_time.store(elapsed());
  };
  pdef->setIntermediateSolutionCallback(
      [&](const ob::Planner*, const std::vector<const ob::State*>&, const ob::Cost) { note_first(); });

  ob::PlannerPtr planner;
  PolledPRMstar* prm = nullptr;
  if (algorithm == "ompl:rrtstar") {
    auto p = std::make_shared<SeededRRTstar>(si, mix(seed, 2));
    p->setGoalBias(cfg.goal_bias);
    if (cfg.range > 0) p->setRange(cfg.range);
    planner = p;
  } else if (algorithm == "ompl:rrtconnect") {
    auto p = std::make_shared<SeededRRTConnect>(si, mix(seed, 3));
    if (cfg.range > 0) p->setRange(cfg.range);
    planner = p;
  } else if (algorithm == "ompl:prmstar") {
    auto p = std::make_shared<PolledPRMstar>(si, mix(seed, 4));
    prm = p.get();
    planner = p;
  } else {
    planner = std::make_shared<og::BITstar>(si);
  }
  planner->setProblemDefinition(pdef);
  planner->setup();

  const auto deadline = t0 + std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(cfg.budget));
  const bool stop_first = cfg.stop_at_first_solution;
  // Cancellation: OMPL evaluates the termination condition in the planner's
  // loop, on the calling thread for every planner here (PRM*'s solve() polls
  // it while its roadmap thread grows the graph; that thread sees the latched
  // result), so the token runs the check on its owner, rate-limited.
  CancelToken cancel_token(cancel);
  // Every condition that ends the search also latches ctx.stopped, so the
  // validity checker refuses the rest of the iteration in flight.
  auto stop = [&](bool yes) {
    if (yes) ctx.stopped.store(true, std::memory_order_relaxed);
    return yes;
  };
  const ob::PlannerTerminationCondition cancel_ptc([&] { return stop(cancel_token.cancelled()); });
  ctx.deadline = deadline;
  ob::PlannerStatus st;
  if (prm) {
    // Polled every 1 ms in a thread of its own (PlannerTerminationCondition
    // with a period): records when the roadmap first connects start and goal.
    ob::PlannerTerminationCondition ptc(
        [&] {
          if (clock::now() >= deadline) return stop(true);
          if (!have_first.load() && prm->roadmap_connects()) note_first();
          return stop(stop_first && have_first.load());
        },
        0.001);
    st = planner->solve(cancel_token.active() ? ob::plannerOrTerminationCondition(ptc, cancel_ptc) : ptc);
  } else {
    ob::PlannerTerminationCondition ptc([&] {
      return stop(clock::now() >= deadline || (stop_first && have_first.load()) || cancel_token.cancelled());
    });
    st = planner->solve(ptc);
  }
  // Past the deadline the validity checker refuses every state, so OMPL may
  // report the start (checked valid above) or the goal samples as invalid:
  // that is the budget running out, not a bad endpoint.
  const bool out_of_time = ctx.expired();
  ctx.deadline = clock::time_point::max();
  ctx.stopped.store(false, std::memory_order_relaxed);
  if (cancel_token.cancelled()) throw Cancelled();
  const double solve_end = elapsed();
  res.expansions = ctx.checks.load();

  auto code = static_cast<ob::PlannerStatus::StatusType>(st);
  std::string ompl_said = st.asString();
  if (out_of_time && (code == ob::PlannerStatus::INVALID_START || code == ob::PlannerStatus::INVALID_GOAL)) {
    code = ob::PlannerStatus::TIMEOUT;
    ompl_said += " after the deadline, when every state is refused";
  }
  if (code != ob::PlannerStatus::EXACT_SOLUTION) {
    switch (code) {
      case ob::PlannerStatus::INVALID_START:
        return finish(PlanStatus::StartInvalid, std::string("OMPL: ") + st.asString());
      case ob::PlannerStatus::INVALID_GOAL:
      case ob::PlannerStatus::UNRECOGNIZED_GOAL_TYPE:
        return finish(PlanStatus::GoalInvalid, std::string("OMPL: ") + st.asString());
      case ob::PlannerStatus::TIMEOUT:
      case ob::PlannerStatus::APPROXIMATE_SOLUTION:
        return finish(PlanStatus::Limit, "no exact solution within the budget of " + num(cfg.budget) + " s (" +
                                             algorithm + ": " + ompl_said + "; solve ended after " +
                                             num(solve_end) + " s)");
      default:
        return finish(PlanStatus::NoPath, algorithm + ": " + st.asString());
    }
  }
  if (!have_first.load()) {
    // RRT-Connect (and any planner that skips the callback): its first
    // solution is the one it returns.
    first_time.store(solve_end);
  }
  res.time_to_first_solution = first_time.load();

  // Resample the solution to ~one waypoint per resolution and lift it onto
  // the surface.
  auto sol = pdef->getSolutionPath();
  og::PathGeometric path(*sol->as<og::PathGeometric>());
  const double L = path.length();
  const auto count = static_cast<unsigned>(std::max(2.0, std::ceil(L / G.resolution) + 1));
  path.interpolate(count);
  const std::size_t K = path.getStateCount();
  Points3 P(static_cast<Eigen::Index>(K), 3);
  Eigen::VectorXd H(static_cast<Eigen::Index>(K));
  double zprev = ps.z();
  for (std::size_t i = 0; i < K; ++i) {
    double x, y, z, yaw;
    ctx.pose(path.getState(i), x, y, z, yaw);
    if (!aerial) {
      int v = surface_vertex(G, x, y, zprev, ctx.ztol);
      if (v < 0) v = surface_vertex(G, x, y, std::nullopt, 0.0);
      z = v >= 0 ? G.positions(v, 2) : zprev;
      zprev = z;
    }
    const auto r = static_cast<Eigen::Index>(i);
    P(r, 0) = x;
    P(r, 1) = y;
    P(r, 2) = z;
    H[r] = wrap_angle(yaw);
  }
  if (aerial) {  // heading = xy direction of travel; vertical moves keep it
    double h = 0.0;
    bool have = false;
    for (Eigen::Index i = 1; i < P.rows(); ++i) {
      const double dx = P(i, 0) - P(i - 1, 0), dy = P(i, 1) - P(i - 1, 1);
      if (std::hypot(dx, dy) > 1e-9) {
        h = std::atan2(dy, dx);
        if (!have) {
          for (Eigen::Index j = 0; j < i; ++j) H[j] = h;
          have = true;
        }
      }
      H[i] = h;
    }
    if (!have) H.setConstant(goal_yaw.value_or(0.0));
  }
  if (!aerial && std::abs(P(P.rows() - 1, 2) - pg.z()) > ctx.ztol) {
    // A 2D (x, y, yaw) state space cannot tell levels apart: the path reached
    // the goal's xy on another level (e.g. under a bridge deck).
    std::ostringstream o;
    o << algorithm << " reached the goal's xy on another level (z " << P(P.rows() - 1, 2) << " m, goal vertex z "
      << pg.z() << " m): the 2D state space does not represent levels; not reported as found";
    return finish(PlanStatus::NoPath, o.str());
  }
  const PathCost pc = evaluate_path(G, P, H, pcfg, goal_heading);
  if (!pc.collision_free) {
    return finish(PlanStatus::NoPath, algorithm + " returned a path that fails mmnav's dense check (" + pc.message +
                                          "); it is not reported as found");
  }
  res.path = P;
  res.headings = H;
  res.vertices = pc.vertices;
  res.cost = pc.total;
  res.cost_base = pc.base_cost;
  res.cost_heading = pc.heading_cost;
  res.cost_slope = pc.slope_cost;
  std::ostringstream o;
  o << algorithm << " (" << space_name;
  if (radius > 0) o << ", turning radius " << radius << " m";
  o << ") found a path of " << K << " waypoints, cost " << pc.total << ", first solution after "
    << res.time_to_first_solution << " s, solve ended after " << solve_end << " s";
  return finish(PlanStatus::Found, o.str());
}

}  // namespace mmnav

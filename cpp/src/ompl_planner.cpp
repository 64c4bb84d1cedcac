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

namespace {

/// One plan_ompl() query, in three stages: setup (endpoints, start yaw,
/// state space, problem and planner), solve (under the budget, the first
/// solution timed) and resample (the solution lifted onto the surface at
/// about one waypoint per resolution, then scored by evaluate_path()).
/// ctx is declared before the OMPL objects that refer to it, so it outlives
/// them.
class OmplQuery {
 public:
  OmplQuery(const TraversabilityGraph& graph, const OmplConfig& config, const PlannerConfig& planner,
            const std::string& algorithm)
      : G(graph), cfg(config), pcfg(planner), algorithm_(algorithm), ctx(graph, planner) {}

  void check_request(const Eigen::Vector3d& start, const Eigen::Vector3d& goal, std::optional<double> start_heading,
                     std::optional<double> goal_heading);
  PlanResult run(const Eigen::Vector3d& start, const Eigen::Vector3d& goal, std::optional<double> start_heading,
                 std::optional<double> goal_heading, const CancelCheck& cancel);

 private:
  using clock = std::chrono::steady_clock;

  // Setup.
  bool snap_endpoints(const Eigen::Vector3d& start, const Eigen::Vector3d& goal);
  void setup_context();
  bool choose_start_yaw(std::optional<double> start_heading);
  void setup_space();
  bool setup_problem(std::optional<double> goal_heading);
  bool goal_footprint_free();
  void setup_planner();
  // Solve.
  ob::PlannerStatus solve(const CancelCheck& cancel);
  ob::PlannerStatus solve_prm(const ob::PlannerTerminationCondition& cancel_ptc, bool cancellable);
  bool stop(bool yes);
  void note_first();
  bool exact_solution(const ob::PlannerStatus& st);
  // Resample and score.
  void resample();
  void aerial_headings();
  PlanResult score(std::optional<double> goal_heading);

  double elapsed() const { return std::chrono::duration<double>(clock::now() - t0_).count(); }
  void conclude(PlanStatus status, const std::string& message);
  PlanResult finish(PlanStatus status, const std::string& message);

  const TraversabilityGraph& G;
  const OmplConfig& cfg;
  const PlannerConfig& pcfg;
  const std::string& algorithm_;
  const clock::time_point t0_ = clock::now();
  PlanResult res;
  std::string space_name_;
  double radius_ = 0.0;
  Ctx ctx;
  bool aerial_ = false;
  Eigen::Vector3d ps_ = Eigen::Vector3d::Zero(), pg_ = Eigen::Vector3d::Zero();
  double start_yaw_ = 0.0;
  std::optional<double> goal_yaw_;
  std::atomic<double> first_time_{kNaN};
  std::atomic<bool> have_first_{false};
  ob::StateSpacePtr space_;
  ob::SpaceInformationPtr si_;
  ob::ProblemDefinitionPtr pdef_;
  ob::PlannerPtr planner_;
  PolledPRMstar* prm_ = nullptr;
  std::shared_ptr<Goal> goal_region_;
  clock::time_point deadline_;
  bool out_of_time_ = false;
  double solve_end_ = 0.0;
  Points3 P_;
  Eigen::VectorXd H_;
};

void OmplQuery::conclude(PlanStatus status, const std::string& message) {
  res.status = status;
  res.message = message;
  res.time_s = elapsed();
}

PlanResult OmplQuery::finish(PlanStatus status, const std::string& message) {
  conclude(status, message);
  return std::move(res);
}

/// Throws std::invalid_argument for an unknown algorithm, a bad config, a
/// state space that does not fit the graph, an underivable turning radius or
/// non-finite input.
void OmplQuery::check_request(const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                              std::optional<double> start_heading, std::optional<double> goal_heading) {
  const auto names = ompl_algorithms();
  if (std::find(names.begin(), names.end(), algorithm_) == names.end())
    validation::fail("algorithm must be one of " + quoted_list(planner_algorithms()) + ", got '" + algorithm_ + "'");
  cfg.validate();
  pcfg.validate();
  space_name_ = ompl_state_space(G, cfg);
  radius_ = (space_name_ == "dubins" || space_name_ == "reeds_shepp") ? ompl_turning_radius(G.robot, cfg) : 0.0;
  detail::validate_query(start, goal, start_heading, goal_heading);
  init_ompl_once(cfg.seed);
}

PlanResult OmplQuery::run(const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                          std::optional<double> start_heading, std::optional<double> goal_heading,
                          const CancelCheck& cancel) {
  res.algorithm = algorithm_;
  if (!snap_endpoints(start, goal)) return std::move(res);
  setup_context();
  if (!choose_start_yaw(start_heading)) return std::move(res);
  setup_space();
  if (!setup_problem(goal_heading)) return std::move(res);
  setup_planner();
  const ob::PlannerStatus st = solve(cancel);
  if (!exact_solution(st)) return std::move(res);
  resample();
  return score(goal_heading);
}

/// Snaps start and goal to their nearest vertices (detail::snap_endpoints);
/// false (res finished) when one has none within snap_tolerance.
bool OmplQuery::snap_endpoints(const Eigen::Vector3d& start, const Eigen::Vector3d& goal) {
  std::string message;
  const auto failed = detail::snap_endpoints(G, start, goal, pcfg.snap_tolerance, res, message);
  if (failed) conclude(*failed, message);
  return !failed;
}

/// The validity context: the state bounds (the lattice box), the motion
/// check step and the surface tolerance.
void OmplQuery::setup_context() {
  aerial_ = G.kind == GraphKind::Aerial;
  ctx.aerial = aerial_;
  ctx.has_yaw = !aerial_;
  ctx.res = G.resolution;
  ctx.ztol = surface_z_tolerance(G);
  ctx.check_step = 0.25 * G.resolution;
  ctx.lo[0] = G.x0;
  ctx.hi[0] = G.x0 + G.nx * G.resolution;
  ctx.lo[1] = G.y0;
  ctx.hi[1] = G.y0 + G.ny * G.resolution;
  ctx.lo[2] = G.z0;
  ctx.hi[2] = G.z0 + std::max(1, G.nz) * G.resolution;
  ps_ = G.positions.row(res.start_vertex).transpose();
  pg_ = G.positions.row(res.goal_vertex).transpose();
}

/// Start yaw: the given one, else towards the goal, else the free 45 deg
/// slot closest to that.  False (res finished) when the footprint collides.
bool OmplQuery::choose_start_yaw(std::optional<double> start_heading) {
  if (aerial_) return true;
  if (start_heading) {
    start_yaw_ = wrap_angle(*start_heading);
    if (footprint_free_at(G, res.start_vertex, ps_.x(), ps_.y(), start_yaw_)) return true;
    std::ostringstream o;
    o << "start heading " << start_yaw_ << " rad puts the robot's footprint into an obstacle at vertex "
      << res.start_vertex;
    conclude(PlanStatus::StartInvalid, o.str());
    return false;
  }
  const double want = std::atan2(pg_.y() - ps_.y(), pg_.x() - ps_.x());
  bool ok = footprint_free_at(G, res.start_vertex, ps_.x(), ps_.y(), want);
  start_yaw_ = want;
  if (!ok) {
    double best = kInf;
    for (int k = 0; k < 8; ++k) {
      const double h = detail::slot_heading(k);
      const double d = std::abs(wrap_angle(h - want));
      if (d < best && footprint_free_at(G, res.start_vertex, ps_.x(), ps_.y(), h)) {
        best = d;
        start_yaw_ = h;
        ok = true;
      }
    }
  }
  if (!ok)
    conclude(PlanStatus::StartInvalid, "the robot's footprint collides at the start vertex " +
                                           std::to_string(res.start_vertex) + " at every heading tried");
  return ok;
}

/// The state space (xyz, SE2, Dubins or Reeds-Shepp) over the lattice box,
/// its seeded samplers and the space information with the validity checker.
void OmplQuery::setup_space() {
  if (aerial_) {
    auto s = std::make_shared<ob::RealVectorStateSpace>(3);
    ob::RealVectorBounds b(3);
    for (int k = 0; k < 3; ++k) {
      b.setLow(k, ctx.lo[k]);
      b.setHigh(k, ctx.hi[k]);
    }
    s->setBounds(b);
    space_ = s;
  } else {
    std::shared_ptr<ob::SE2StateSpace> s;
    if (space_name_ == "dubins")
      // Asymmetric: OMPL's symmetric Dubins distance interpolates the shorter
      // of a->b and b->a, the latter driven in reverse; forward-only needs false.
      s = std::make_shared<ob::DubinsStateSpace>(radius_, false);
    else if (space_name_ == "reeds_shepp")
      s = std::make_shared<ob::ReedsSheppStateSpace>(radius_);
    else
      s = std::make_shared<ob::SE2StateSpace>();
    ob::RealVectorBounds b(2);
    b.setLow(0, ctx.lo[0]);
    b.setHigh(0, ctx.hi[0]);
    b.setLow(1, ctx.lo[1]);
    b.setHigh(1, ctx.hi[1]);
    s->setBounds(b);
    space_ = s;
  }
  auto sampler_count = std::make_shared<std::atomic<std::uint32_t>>(0);
  const std::uint32_t seed = cfg.seed;
  const Ctx& c = ctx;
  space_->setStateSamplerAllocator([&c, seed, sampler_count](const ob::StateSpace* sp) -> ob::StateSamplerPtr {
    return std::make_shared<SeededSampler>(sp, c, mix(seed, 100 + sampler_count->fetch_add(1)));
  });
  si_ = std::make_shared<ob::SpaceInformation>(space_);
  si_->setStateValidityChecker(std::make_shared<Validity>(si_, ctx));
  si_->setStateValidityCheckingResolution(std::min(0.5, ctx.check_step / space_->getMaximumExtent()));
  si_->setup();
}

/// The problem: start state, goal region, objective and the first-solution
/// callback.  False (res finished) for an invalid start or goal.
bool OmplQuery::setup_problem(std::optional<double> goal_heading) {
  pdef_ = std::make_shared<ob::ProblemDefinition>(si_);
  ob::ScopedState<> s0(space_);
  if (aerial_) {
    for (int k = 0; k < 3; ++k) s0->as<ob::RealVectorStateSpace::StateType>()->values[k] = ps_[k];
  } else {
    auto* a = s0->as<ob::SE2StateSpace::StateType>();
    a->setXY(ps_.x(), ps_.y());
    a->setYaw(so2(start_yaw_));
  }
  pdef_->addStartState(s0);
  if (!ctx.valid(s0.get())) {
    conclude(PlanStatus::StartInvalid, "the start state is not valid for the OMPL state space (footprint or "
                                       "bounds) at vertex " + std::to_string(res.start_vertex));
    return false;
  }
  const bool hard = goal_heading && pcfg.goal_heading_mode == "hard";
  if (goal_heading && pcfg.goal_heading_mode != "ignore") goal_yaw_ = wrap_angle(*goal_heading);
  const double tol = cfg.goal_tolerance >= 0 ? cfg.goal_tolerance : 0.5 * G.resolution;
  goal_region_ = std::make_shared<Goal>(si_, ctx, pg_.x(), pg_.y(), pg_.z(), goal_yaw_, hard, tol);
  pdef_->setGoal(goal_region_);
  if (!goal_footprint_free()) return false;
  if (cfg.objective == "mmnav")
    pdef_->setOptimizationObjective(std::make_shared<EqSixObjective>(si_, ctx, pg_.x(), pg_.y(), pg_.z()));
  else
    pdef_->setOptimizationObjective(std::make_shared<ob::PathLengthOptimizationObjective>(si_));
  pdef_->setIntermediateSolutionCallback(
      [this](const ob::Planner*, const std::vector<const ob::State*>&, const ob::Cost) { note_first(); });
  return true;
}

/// False (res finished as GoalInvalid) when a ground goal has no free yaw,
/// or a hard goal heading collides.
bool OmplQuery::goal_footprint_free() {
  if (aerial_) return true;
  const bool hard = goal_yaw_ && pcfg.goal_heading_mode == "hard";
  if (goal_region_->has_free_yaw() && !(hard && ctx.free_vertex_under(pg_.x(), pg_.y(), *goal_yaw_) < 0)) return true;
  std::ostringstream o;
  if (hard)
    o << "goal heading " << *goal_yaw_ << " rad puts the robot's footprint into an obstacle at vertex "
      << res.goal_vertex;
  else
    o << "the robot's footprint collides at the goal vertex " << res.goal_vertex << " at every 45 deg heading";
  conclude(PlanStatus::GoalInvalid, o.str());
  return false;
}

/// The OMPL planner for algorithm_, its generator seeded from cfg.seed
/// (BIT*: OMPL's process-wide seed only).
void OmplQuery::setup_planner() {
  const std::uint32_t seed = cfg.seed;
  if (algorithm_ == "ompl:rrtstar") {
    auto p = std::make_shared<SeededRRTstar>(si_, mix(seed, 2));
    p->setGoalBias(cfg.goal_bias);
    if (cfg.range > 0) p->setRange(cfg.range);
    planner_ = p;
  } else if (algorithm_ == "ompl:rrtconnect") {
    auto p = std::make_shared<SeededRRTConnect>(si_, mix(seed, 3));
    if (cfg.range > 0) p->setRange(cfg.range);
    planner_ = p;
  } else if (algorithm_ == "ompl:prmstar") {
    auto p = std::make_shared<PolledPRMstar>(si_, mix(seed, 4));
    prm_ = p.get();
    planner_ = p;
  } else {
    planner_ = std::make_shared<og::BITstar>(si_);
  }
  planner_->setProblemDefinition(pdef_);
  planner_->setup();
}

void OmplQuery::note_first() {
  bool expected = false;
  if (have_first_.compare_exchange_strong(expected, true)) first_time_.store(elapsed());
}

/// Every condition that ends the search also latches ctx.stopped, so the
/// validity checker refuses the rest of the iteration in flight.
bool OmplQuery::stop(bool yes) {
  if (yes) ctx.stopped.store(true, std::memory_order_relaxed);
  return yes;
}

/// Runs the planner until the deadline (t0 + budget), the first solution
/// (stop_at_first_solution) or cancellation.  OMPL evaluates the
/// termination condition in the planner's loop, on the calling thread for
/// every planner here (PRM*'s solve() polls it while its roadmap thread
/// grows the graph; that thread sees the latched result), so the token runs
/// the check on its owner, rate-limited.  Throws Cancelled.
ob::PlannerStatus OmplQuery::solve(const CancelCheck& cancel) {
  deadline_ = t0_ + std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(cfg.budget));
  const bool stop_first = cfg.stop_at_first_solution;
  CancelToken cancel_token(cancel);
  const ob::PlannerTerminationCondition cancel_ptc([&] { return stop(cancel_token.cancelled()); });
  ctx.deadline = deadline_;
  ob::PlannerStatus st;
  if (prm_) {
    st = solve_prm(cancel_ptc, cancel_token.active());
  } else {
    ob::PlannerTerminationCondition ptc([&] {
      return stop(clock::now() >= deadline_ || (stop_first && have_first_.load()) || cancel_token.cancelled());
    });
    st = planner_->solve(ptc);
  }
  // Past the deadline the validity checker refuses every state, so OMPL may
  // report the start (checked valid above) or the goal samples as invalid:
  // that is the budget running out, not a bad endpoint.
  out_of_time_ = ctx.expired();
  ctx.deadline = clock::time_point::max();
  ctx.stopped.store(false, std::memory_order_relaxed);
  if (cancel_token.cancelled()) throw Cancelled();
  solve_end_ = elapsed();
  res.expansions = ctx.checks.load();
  return st;
}

/// PRM*: the termination condition is polled every 1 ms in a thread of its
/// own (PlannerTerminationCondition with a period) and records when the
/// roadmap first connects start and goal.
ob::PlannerStatus OmplQuery::solve_prm(const ob::PlannerTerminationCondition& cancel_ptc, bool cancellable) {
  const bool stop_first = cfg.stop_at_first_solution;
  ob::PlannerTerminationCondition ptc(
      [&] {
        if (clock::now() >= deadline_) return stop(true);
        if (!have_first_.load() && prm_->roadmap_connects()) note_first();
        return stop(stop_first && have_first_.load());
      },
      0.001);
  return planner_->solve(cancellable ? ob::plannerOrTerminationCondition(ptc, cancel_ptc) : ptc);
}

/// Maps OMPL's outcome to a status; false (res finished) for anything but an
/// exact solution.  Sets time_to_first_solution.
bool OmplQuery::exact_solution(const ob::PlannerStatus& st) {
  auto code = static_cast<ob::PlannerStatus::StatusType>(st);
  std::string ompl_said = st.asString();
  if (out_of_time_ && (code == ob::PlannerStatus::INVALID_START || code == ob::PlannerStatus::INVALID_GOAL)) {
    code = ob::PlannerStatus::TIMEOUT;
    ompl_said += " after the deadline, when every state is refused";
  }
  switch (code) {
    case ob::PlannerStatus::EXACT_SOLUTION: break;
    case ob::PlannerStatus::INVALID_START:
      conclude(PlanStatus::StartInvalid, std::string("OMPL: ") + st.asString());
      return false;
    case ob::PlannerStatus::INVALID_GOAL:
    case ob::PlannerStatus::UNRECOGNIZED_GOAL_TYPE:
      conclude(PlanStatus::GoalInvalid, std::string("OMPL: ") + st.asString());
      return false;
    case ob::PlannerStatus::TIMEOUT:
    case ob::PlannerStatus::APPROXIMATE_SOLUTION:
      conclude(PlanStatus::Limit, "no exact solution within the budget of " + num(cfg.budget) + " s (" + algorithm_ +
                                      ": " + ompl_said + "; solve ended after " + num(solve_end_) + " s)");
      return false;
    default:
      conclude(PlanStatus::NoPath, algorithm_ + ": " + st.asString());
      return false;
  }
  // RRT-Connect (and any planner that skips the callback): its first
  // solution is the one it returns.
  if (!have_first_.load()) first_time_.store(solve_end_);
  res.time_to_first_solution = first_time_.load();
  return true;
}

/// The solution interpolated to ~one waypoint per resolution; a ground
/// waypoint's z from the surface, keeping the level of the previous one.
void OmplQuery::resample() {
  og::PathGeometric path(*pdef_->getSolutionPath()->as<og::PathGeometric>());
  const double L = path.length();
  const auto count = static_cast<unsigned>(std::max(2.0, std::ceil(L / G.resolution) + 1));
  path.interpolate(count);
  const std::size_t K = path.getStateCount();
  P_.resize(static_cast<Eigen::Index>(K), 3);
  H_.resize(static_cast<Eigen::Index>(K));
  double zprev = ps_.z();
  for (std::size_t i = 0; i < K; ++i) {
    double x, y, z, yaw;
    ctx.pose(path.getState(i), x, y, z, yaw);
    if (!aerial_) {
      int v = surface_vertex(G, x, y, zprev, ctx.ztol);
      if (v < 0) v = surface_vertex(G, x, y, std::nullopt, 0.0);
      z = v >= 0 ? G.positions(v, 2) : zprev;
      zprev = z;
    }
    const auto r = static_cast<Eigen::Index>(i);
    P_(r, 0) = x;
    P_(r, 1) = y;
    P_(r, 2) = z;
    H_[r] = wrap_angle(yaw);
  }
  if (aerial_) aerial_headings();
}

/// Aerial paths: heading = xy direction of travel; vertical moves keep it.
void OmplQuery::aerial_headings() {
  double h = 0.0;
  bool have = false;
  for (Eigen::Index i = 1; i < P_.rows(); ++i) {
    const double dx = P_(i, 0) - P_(i - 1, 0), dy = P_(i, 1) - P_(i - 1, 1);
    if (std::hypot(dx, dy) > 1e-9) {
      h = std::atan2(dy, dx);
      if (!have) {
        for (Eigen::Index j = 0; j < i; ++j) H_[j] = h;
        have = true;
      }
    }
    H_[i] = h;
  }
  if (!have) H_.setConstant(goal_yaw_.value_or(0.0));
}

/// The resampled path's result: NoPath when it ends on another level than
/// the goal or fails evaluate_path()'s dense check, else Found with
/// evaluate_path()'s costs.
PlanResult OmplQuery::score(std::optional<double> goal_heading) {
  if (!aerial_ && std::abs(P_(P_.rows() - 1, 2) - pg_.z()) > ctx.ztol) {
    // A 2D (x, y, yaw) state space cannot tell levels apart: the path reached
    // the goal's xy on another level (e.g. under a bridge deck).
    std::ostringstream o;
    o << algorithm_ << " reached the goal's xy on another level (z " << P_(P_.rows() - 1, 2)
      << " m, goal vertex z " << pg_.z() << " m): the 2D state space does not represent levels; not reported as found";
    return finish(PlanStatus::NoPath, o.str());
  }
  const PathCost pc = evaluate_path(G, P_, H_, pcfg, goal_heading);
  if (!pc.collision_free)
    return finish(PlanStatus::NoPath, algorithm_ + " returned a path that fails mmnav's dense check (" + pc.message +
                                          "); it is not reported as found");
  res.path = P_;
  res.headings = H_;
  res.vertices = pc.vertices;
  res.cost = pc.total;
  res.cost_base = pc.base_cost;
  res.cost_heading = pc.heading_cost;
  res.cost_slope = pc.slope_cost;
  std::ostringstream o;
  o << algorithm_ << " (" << space_name_;
  if (radius_ > 0) o << ", turning radius " << radius_ << " m";
  o << ") found a path of " << P_.rows() << " waypoints, cost " << pc.total << ", first solution after "
    << res.time_to_first_solution << " s, solve ended after " << solve_end_ << " s";
  return finish(PlanStatus::Found, o.str());
}

}  // namespace

PlanResult plan_ompl(const TraversabilityGraph& G, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                     std::optional<double> start_heading, std::optional<double> goal_heading,
                     const std::string& algorithm, const OmplConfig& cfg, const PlannerConfig& pcfg,
                     const CancelCheck& cancel) {
  OmplQuery query(G, cfg, pcfg, algorithm);
  query.check_request(start, goal, start_heading, goal_heading);
  return query.run(start, goal, start_heading, goal_heading, cancel);
}

}  // namespace mmnav

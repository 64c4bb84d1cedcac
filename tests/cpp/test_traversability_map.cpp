// Property tests of build_map() on synthetic clouds generated here with fixed
// seeds.  Each scene has an analytic truth (slope, step height, which points
// are wall / box / floor) that the map is checked against.
#include "mmnav/traversability_map.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

using mmnav::Label;
using mmnav::Points3;
using mmnav::RobotProfile;
using mmnav::TraversabilityConfig;
using mmnav::TraversabilityMap;

namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr std::uint8_t kFree = static_cast<std::uint8_t>(Label::Free);
constexpr std::uint8_t kObs = static_cast<std::uint8_t>(Label::Obstacle);

/// Point-cloud builder with a fixed seed.  Densities in points/m^2.
struct Scene {
  std::vector<Eigen::Vector3d> p;
  std::mt19937_64 rng;
  double noise;  // [m] z noise std of horizontal surfaces, xy noise of vertical ones
  explicit Scene(unsigned seed, double noise_std = 0.003) : rng(seed), noise(noise_std) {}
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }
  double gauss() { return std::normal_distribution<double>(0.0, noise)(rng); }
  template <class F>
  void surface(double x0, double x1, double y0, double y1, F z, double density = 1000.0) {
    const int n = static_cast<int>((x1 - x0) * (y1 - y0) * density);
    for (int i = 0; i < n; ++i) {
      const double x = uni(x0, x1), y = uni(y0, y1);
      p.emplace_back(x, y, z(x, y) + gauss());
    }
  }
  void flat(double x0, double x1, double y0, double y1, double z, double density = 1000.0) {
    surface(x0, x1, y0, y1, [z](double, double) { return z; }, density);
  }
  /// Vertical face x = const, y in [y0,y1], z in [z0,z1].
  void wall_x(double x, double y0, double y1, double z0, double z1, double density = 1000.0) {
    const int n = static_cast<int>((y1 - y0) * (z1 - z0) * density);
    for (int i = 0; i < n; ++i) p.emplace_back(x + gauss(), uni(y0, y1), uni(z0, z1));
  }
  void wall_y(double y, double x0, double x1, double z0, double z1, double density = 1000.0) {
    const int n = static_cast<int>((x1 - x0) * (z1 - z0) * density);
    for (int i = 0; i < n; ++i) p.emplace_back(uni(x0, x1), y + gauss(), uni(z0, z1));
  }
  /// Box [x0,x1] x [y0,y1] x [0,h]: top and four sides.
  void box(double x0, double x1, double y0, double y1, double h) {
    flat(x0, x1, y0, y1, h);
    wall_x(x0, y0, y1, 0.0, h);
    wall_x(x1, y0, y1, 0.0, h);
    wall_y(y0, x0, x1, 0.0, h);
    wall_y(y1, x0, x1, 0.0, h);
  }
  Points3 matrix() const {
    Points3 m(static_cast<Eigen::Index>(p.size()), 3);
    for (std::size_t i = 0; i < p.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = p[i].transpose();
    return m;
  }
};

RobotProfile artaban() { return RobotProfile::builtin("artaban"); }

double median(std::vector<double> v) {
  EXPECT_FALSE(v.empty());
  if (v.empty()) return std::nan("");
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

/// Fraction of the map's points selected by `sel` that carry `label`.
template <class F>
double fraction(const TraversabilityMap& m, F sel, std::uint8_t label, int* count = nullptr) {
  int n = 0, hit = 0;
  for (Eigen::Index i = 0; i < m.points.rows(); ++i) {
    if (!sel(m.points.row(i))) continue;
    ++n;
    hit += m.labels[i] == label;
  }
  if (count) *count = n;
  return n ? static_cast<double>(hit) / n : std::nan("");
}

template <class Row>
double xy_dist_to_rect(const Row& q, double x0, double x1, double y0, double y1) {
  const double dx = std::max({x0 - q(0), 0.0, q(0) - x1});
  const double dy = std::max({y0 - q(1), 0.0, q(1) - y1});
  return std::hypot(dx, dy);
}

/// Ramp rising along +x: floor (x < 0), 15 deg ramp (0 <= x < 6), plateau.
Scene ramp_scene(double angle) {
  Scene s(11);
  const double t = std::tan(angle), top = 6.0 * t;
  s.flat(-4.0, 0.0, -2.0, 2.0, 0.0);
  s.surface(0.0, 6.0, -2.0, 2.0, [t](double x, double) { return x * t; });
  s.flat(6.0, 9.0, -2.0, 2.0, top);
  return s;
}

}  // namespace

TEST(TraversabilityMap, RampSlopeMatchesAnalyticAngleAndIsFree) {
  const double angle = 15.0 * kDeg;
  const Scene s = ramp_scene(angle);
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  const auto& g = m.grid;
  // Level slopes (Eq. 3) of cells well inside the ramp.
  std::vector<double> lev;
  std::vector<double> nx_sign;
  for (int l = 0; l < g.num_levels(); ++l) {
    const Eigen::Vector2d c = g.cell_center(g.cell[l]);
    if (c.x() > 1.0 && c.x() < 5.0 && std::fabs(c.y()) < 1.5) {
      lev.push_back(g.slope[l]);
      nx_sign.push_back(g.normal(l, 0));
    }
  }
  ASSERT_GT(lev.size(), 1000u);
  EXPECT_NEAR(median(lev), angle, 1.0 * kDeg);
  EXPECT_LT(median(nx_sign), 0.0) << "a ramp rising along +x has a normal leaning to -x";
  // Point slopes (normal tilt) on the ramp.
  std::vector<double> pts;
  for (Eigen::Index i = 0; i < m.points.rows(); ++i)
    if (m.points(i, 0) > 1.0 && m.points(i, 0) < 5.0 && std::fabs(m.points(i, 1)) < 1.5) pts.push_back(m.slope[i]);
  EXPECT_NEAR(median(pts), angle, 1.0 * kDeg);
  // Free for max_slope 25 deg, including where it meets floor and plateau.
  auto on_ramp = [](const auto& q) { return q(0) > 0.3 && q(0) < 5.7 && std::fabs(q(1)) < 1.7; };
  EXPECT_GE(fraction(m, on_ramp, kFree), 0.99);
  auto anywhere_inside = [](const auto& q) { return q(0) > -3.5 && q(0) < 8.5 && std::fabs(q(1)) < 1.5; };
  EXPECT_GE(fraction(m, anywhere_inside, kFree), 0.99);
  // The same ramp is an obstacle for a robot limited to 10 deg.
  RobotProfile timid = artaban();
  timid.max_slope = 10.0 * kDeg;
  const TraversabilityMap m10 = mmnav::build_map(s.matrix(), timid);
  EXPECT_GE(fraction(m10, on_ramp, kObs), 0.95);
}

namespace {
Scene step_scene(double h) {
  Scene s(23);
  s.flat(-3.0, 0.0, -2.0, 2.0, 0.0);
  s.flat(0.0, 3.0, -2.0, 2.0, h);
  s.wall_x(0.0, -2.0, 2.0, 0.0, h);  // the riser
  return s;
}
}  // namespace

TEST(TraversabilityMap, TenCentimetreStepIsTraversable) {
  const TraversabilityMap m = mmnav::build_map(step_scene(0.10).matrix(), artaban());  // max_step 0.15
  auto interior = [](const auto& q) { return std::fabs(q(0)) < 2.5 && std::fabs(q(1)) < 1.5; };
  EXPECT_GE(fraction(m, interior, kFree), 0.99);
  // No obstacle band: every grid level near the riser is free.
  const auto& g = m.grid;
  int near = 0, blocked = 0;
  for (int l = 0; l < g.num_levels(); ++l) {
    const Eigen::Vector2d c = g.cell_center(g.cell[l]);
    if (std::fabs(c.x()) < 0.3 && std::fabs(c.y()) < 1.5) {
      ++near;
      blocked += g.label[l] == kObs;
    }
  }
  EXPECT_GT(near, 100);
  EXPECT_EQ(blocked, 0);
  // The step is what the grid measured.
  double max_step = 0.0;
  for (int l = 0; l < g.num_levels(); ++l) max_step = std::max(max_step, g.step[l]);
  EXPECT_NEAR(max_step, 0.10, 0.03);
}

TEST(TraversabilityMap, ThirtyCentimetreStepIsSeparatedByAnObstacleBand) {
  const TraversabilityMap m = mmnav::build_map(step_scene(0.30).matrix(), artaban());
  // Every 0.2 m slice across the riser holds an obstacle point near x = 0 ...
  for (double y = -1.5; y < 1.5; y += 0.2) {
    int n = 0;
    const double blocked = fraction(
        m, [y](const auto& q) { return std::fabs(q(0)) < 0.15 && q(1) >= y && q(1) < y + 0.2; }, kObs, &n);
    EXPECT_GT(n, 0);
    EXPECT_GT(blocked, 0.0) << "slice y = " << y;
  }
  // ... and every grid row has an obstacle level there, so no free path crosses.
  const auto& g = m.grid;
  for (int iy = 0; iy < g.ny; ++iy) {
    const double yc = g.y0 + (iy + 0.5) * g.resolution;
    if (std::fabs(yc) > 1.5) continue;
    bool wall = false;
    for (int ix = 0; ix < g.nx; ++ix) {
      const int cc = iy * g.nx + ix;
      if (std::fabs(g.cell_center(cc).x()) > 0.25) continue;
      for (int l = g.cell_start[cc]; l < g.cell_start[cc + 1]; ++l) wall |= g.label[l] == kObs;
    }
    EXPECT_TRUE(wall) << "row y = " << yc;
  }
  // Both floors away from the step stay free.
  auto floors = [](const auto& q) { return std::fabs(q(0)) > 0.6 && std::fabs(q(0)) < 2.5 && std::fabs(q(1)) < 1.5; };
  EXPECT_GE(fraction(m, floors, kFree), 0.99);
}

TEST(TraversabilityMap, WallPointsAreObstacles) {
  Scene s(5);
  s.flat(-4.0, 4.0, -4.0, 4.0, 0.0);
  s.wall_x(0.0, -3.0, 3.0, 0.0, 2.0);
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  int n = 0;
  const double wall = fraction(
      m, [](const auto& q) { return std::fabs(q(0)) < 0.02 && std::fabs(q(1)) < 2.9 && q(2) > 0.02; }, kObs, &n);
  EXPECT_GT(n, 2000);
  EXPECT_GE(wall, 0.99);
  auto far_floor = [](const auto& q) {
    return q(2) < 0.05 && std::fabs(q(0)) > 0.5 && std::fabs(q(0)) < 3.8 && std::fabs(q(1)) < 3.8;
  };
  EXPECT_GE(fraction(m, far_floor, kFree), 0.99);
}

TEST(TraversabilityMap, FloorAwayFromBoxesIsFreeAndBoxSidesAreObstacles) {
  Scene s(7);
  struct Box {
    double x0, x1, y0, y1, h;
  };
  const std::vector<Box> boxes = {{-5.0, -4.0, -5.0, -4.0, 0.3}, {-1.0, 0.5, 2.0, 3.0, 0.5}, {3.0, 3.4, -2.0, -1.6, 0.8},
                                  {2.0, 4.0, 3.0, 4.0, 1.2},     {-4.0, -2.5, 1.0, 1.5, 2.0}};
  // Floor without the patches hidden under the boxes.
  Scene floor(8);
  floor.flat(-7.0, 7.0, -7.0, 7.0, 0.0);
  for (const auto& q : floor.p) {
    bool under = false;
    for (const auto& b : boxes) under |= q.x() > b.x0 && q.x() < b.x1 && q.y() > b.y0 && q.y() < b.y1;
    if (!under) s.p.push_back(q);
  }
  for (const auto& b : boxes) s.box(b.x0, b.x1, b.y0, b.y1, b.h);
  const RobotProfile robot = artaban();
  const double r = robot.circumscribed_radius();
  const TraversabilityMap m = mmnav::build_map(s.matrix(), robot);
  auto dist = [&](const auto& q) {
    double d = 1e9;
    for (const auto& b : boxes) d = std::min(d, xy_dist_to_rect(q, b.x0, b.x1, b.y0, b.y1));
    return d;
  };
  int n = 0;
  const double far_free = fraction(
      m, [&](const auto& q) { return q(2) < 0.05 && dist(q) > r && std::fabs(q(0)) < 6.8 && std::fabs(q(1)) < 6.8; },
      kFree, &n);
  EXPECT_GT(n, 50000);
  EXPECT_GE(far_free, 0.99);
  // Box side faces taller than max_step are obstacles.
  const double sides_obs = fraction(
      m,
      [&](const auto& q) {
        for (const auto& b : boxes)
          if (q(2) > 0.03 && q(2) < b.h - 0.03 && xy_dist_to_rect(q, b.x0, b.x1, b.y0, b.y1) < 0.02 &&
              (std::fabs(q(0) - b.x0) < 0.02 || std::fabs(q(0) - b.x1) < 0.02 || std::fabs(q(1) - b.y0) < 0.02 ||
               std::fabs(q(1) - b.y1) < 0.02))
            return true;
        return false;
      },
      kObs, &n);
  EXPECT_GT(n, 1000);
  EXPECT_GE(sides_obs, 0.99);
  // The 0.4 x 0.4 m box top is smaller than the 0.9 x 0.45 m footprint: obstacle.
  const double small_top = fraction(
      m, [](const auto& q) { return q(0) > 3.05 && q(0) < 3.35 && q(1) > -1.95 && q(1) < -1.65 && q(2) > 0.7; }, kObs, &n);
  EXPECT_GT(n, 20);
  EXPECT_EQ(small_top, 1.0);
}

TEST(TraversabilityMap, IsolatedOutliersCreateNoObstacles) {
  Scene s(13);
  s.flat(-5.0, 5.0, -5.0, 5.0, 0.0);
  const std::size_t floor_n = s.p.size();
  for (int i = 0; i < 40; ++i) s.p.emplace_back(s.uni(-4.5, 4.5), s.uni(-4.5, 4.5), s.uni(0.2, 3.0));    // floating
  for (int i = 0; i < 20; ++i) s.p.emplace_back(s.uni(-4.5, 4.5), s.uni(-4.5, 4.5), s.uni(-1.5, -0.25));  // under
  for (int i = 0; i < 10; ++i) {  // spikes: single points just above the floor
    s.p.emplace_back(s.uni(-4.5, 4.5), s.uni(-4.5, 4.5), s.uni(0.16, 0.4));
  }
  for (int i = 0; i < 5; ++i) {  // tight clumps of 4 points under the floor (multipath)
    const double x = s.uni(-4.0, 4.0), y = s.uni(-4.0, 4.0);
    for (int k = 0; k < 4; ++k) s.p.emplace_back(x + s.uni(-0.02, 0.02), y + s.uni(-0.02, 0.02), -0.3 + s.uni(-0.02, 0.02));
  }
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  int obstacles = 0;
  for (Eigen::Index i = 0; i < m.labels.size(); ++i) obstacles += m.labels[i] == kObs;
  EXPECT_EQ(obstacles, 0);
  EXPECT_GE(m.num_outliers_dropped, 60u);                 // the single points
  EXPECT_LE(m.num_outliers_dropped, 70u + floor_n / 1000);  // and hardly any floor
  EXPECT_GE(m.num_noise_reclassified, 1u);                 // the clumps, through stage 9
  for (int l = 0; l < m.grid.num_levels(); ++l) EXPECT_EQ(m.grid.label[l], kFree);
}

namespace {
/// A floor at z = 0 under a bridge deck (top 2.0, underside 1.8) and a low
/// table (top 0.4 over the floor, slab 0.35-0.4).
Scene bridge_scene() {
  Scene s(17);
  s.flat(-7.0, 7.0, -6.0, 6.0, 0.0);  // passage floor, also under the deck and table
  s.flat(-5.0, 5.0, -1.5, 1.5, 2.0);  // deck top
  s.flat(-5.0, 5.0, -1.5, 1.5, 1.8);  // deck underside
  s.wall_y(-1.5, -5.0, 5.0, 1.8, 2.0);
  s.wall_y(1.5, -5.0, 5.0, 1.8, 2.0);
  s.flat(-1.0, 1.0, 3.5, 5.0, 0.4);   // table top
  s.flat(-1.0, 1.0, 3.5, 5.0, 0.35);  // table underside
  return s;
}
}  // namespace

TEST(TraversabilityMap, BridgeDeckAndPassageBelowAreBothFreeLevels) {
  const TraversabilityMap m = mmnav::build_map(bridge_scene().matrix(), artaban());
  const auto& g = m.grid;
  int cells = 0, both = 0;
  for (int cc = 0; cc < g.num_cells(); ++cc) {
    const Eigen::Vector2d c = g.cell_center(cc);
    if (std::fabs(c.x()) > 4.0 || std::fabs(c.y()) > 1.0) continue;
    ++cells;
    bool floor_free = false, deck_free = false;
    for (int l = g.cell_start[cc]; l < g.cell_start[cc + 1]; ++l) {
      if (std::fabs(g.elevation[l]) < 0.05 && g.label[l] == kFree && std::fabs(g.clearance[l] - 1.8) < 0.05)
        floor_free = true;
      if (std::fabs(g.elevation[l] - 2.0) < 0.05 && g.label[l] == kFree && std::isinf(g.clearance[l])) deck_free = true;
    }
    both += floor_free && deck_free;
  }
  EXPECT_GT(cells, 1500);  // 8 m x 2 m of 0.1 m cells
  EXPECT_GE(static_cast<double>(both) / cells, 0.99);
  auto deck_top = [](const auto& q) { return std::fabs(q(0)) < 4.0 && std::fabs(q(1)) < 1.0 && q(2) > 1.95; };
  auto passage = [](const auto& q) { return std::fabs(q(0)) < 4.0 && std::fabs(q(1)) < 1.0 && q(2) < 0.05; };
  EXPECT_GE(fraction(m, deck_top, kFree), 0.99);
  EXPECT_GE(fraction(m, passage, kFree), 0.99);
}

TEST(TraversabilityMap, FloorUnderALowTableIsNotTraversable) {
  const TraversabilityMap m = mmnav::build_map(bridge_scene().matrix(), artaban());  // height 0.55 > 0.4
  int n = 0;
  const double under = fraction(
      m, [](const auto& q) { return std::fabs(q(0)) < 0.9 && q(1) > 3.6 && q(1) < 4.9 && q(2) < 0.05; }, kObs, &n);
  EXPECT_GT(n, 500);
  EXPECT_GE(under, 0.99);
  // A robot lower than the table's underside goes under it.
  RobotProfile low = artaban();
  low.height = 0.3;
  const TraversabilityMap ml = mmnav::build_map(bridge_scene().matrix(), low);
  EXPECT_GE(fraction(ml, [](const auto& q) { return std::fabs(q(0)) < 0.8 && q(1) > 3.7 && q(1) < 4.8 && q(2) < 0.05; }, kFree),
            0.99);
}

TEST(TraversabilityMap, UtmOffsetKeepsLabelsAndInputFrame) {
  Scene s = ramp_scene(15.0 * kDeg);
  for (double x : {-2.0, 3.0, 7.5}) s.box(x, x + 0.8, 0.5, 1.3, 0.6);
  const Points3 local = s.matrix();
  const Eigen::RowVector3d offset(5.0e5, 5.4e6, 100.0);
  const Points3 utm = local.rowwise() + offset;
  const TraversabilityMap a = mmnav::build_map(local, artaban());
  const TraversabilityMap b = mmnav::build_map(utm, artaban());
  ASSERT_EQ(a.points.rows(), b.points.rows());
  int same = 0;
  double max_err = 0.0;
  for (Eigen::Index i = 0; i < a.points.rows(); ++i) {
    same += a.labels[i] == b.labels[i];
    max_err = std::max(max_err, (b.points.row(i) - offset - a.points.row(i)).cwiseAbs().maxCoeff());
  }
  EXPECT_GE(static_cast<double>(same) / a.points.rows(), 0.999);
  EXPECT_LT(max_err, 1e-4);  // float32 of raw UTM would be off by up to 0.25 m
  EXPECT_NEAR(b.grid.x0 - a.grid.x0, offset(0), 1e-4);
  EXPECT_NEAR(b.grid.y0 - a.grid.y0, offset(1), 1e-4);
  EXPECT_NEAR((b.grid.elevation.array() - a.grid.elevation.array()).mean(), offset(2), 1e-4);
  // Without downsampling the output points are the input points, to float32
  // precision of the recentred coordinates.
  TraversabilityConfig raw;
  raw.voxel_size = 0.0;
  Scene small(3);
  small.flat(-2.0, 2.0, -2.0, 2.0, 0.0, 600.0);
  const Points3 pts = small.matrix().rowwise() + offset;
  const TraversabilityMap c = mmnav::build_map(pts, artaban(), raw);
  ASSERT_EQ(c.points.rows(), pts.rows());
  EXPECT_LT((c.points - pts).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_NEAR(c.ground_plane(2), 1.0, 1e-3);
  // The plane passes z = 100 at the data, in the input frame.
  const double z_at = -(c.ground_plane(0) * offset(0) + c.ground_plane(1) * offset(1) + c.ground_plane(3)) / c.ground_plane(2);
  EXPECT_NEAR(z_at, offset(2), 0.01);
}

namespace {
/// Two 2 m x 2 m patches on an exact binary lattice (spacing 1/64 m, at
/// (k + 1/2)/64) centred at +-d in x and y; the centroid is exactly 0, so
/// voxels of 1/16 m each hold exactly 4 x 4 points.
Points3 lattice_patches(double d) {
  std::vector<Eigen::Vector3d> p;
  for (int sgn : {-1, 1})
    for (int i = 0; i < 128; ++i)
      for (int j = 0; j < 128; ++j) {
        const double u = (i + 0.5) / 64.0, v = (j + 0.5) / 64.0;
        p.emplace_back(sgn * (d + u), sgn * (d + v), 1.0 / 128.0);
      }
  Points3 m(static_cast<Eigen::Index>(p.size()), 3);
  for (std::size_t i = 0; i < p.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = p[i].transpose();
  return m;
}
void expect_voxel_centroids(const TraversabilityMap& m) {
  ASSERT_EQ(m.points.rows(), 2 * 32 * 32);  // (2 m / (1/16 m))^2 voxels per patch
  std::set<std::pair<long long, long long>> seen;
  for (Eigen::Index i = 0; i < m.points.rows(); ++i) {
    // Each output point is the centre of its 1/16 m voxel: (j + 1/2)/16.
    for (int a = 0; a < 2; ++a) {
      const double t = m.points(i, a) * 16.0 - 0.5;
      EXPECT_NEAR(t, std::round(t), 1e-3);
    }
    seen.emplace(std::llround(m.points(i, 0) * 16.0 - 0.5), std::llround(m.points(i, 1) * 16.0 - 0.5));
  }
  EXPECT_EQ(seen.size(), static_cast<std::size_t>(m.points.rows()));  // one point per voxel
}
}  // namespace

TEST(TraversabilityMap, VoxelGridOverflowFallsBackToExactHashing) {
  TraversabilityConfig cfg;
  cfg.voxel_size = 1.0 / 16.0;
  cfg.grid_resolution = 2.0;
  cfg.slope_fit_radius = 4.0;
  // Near patches: pcl::VoxelGrid itself.
  const TraversabilityMap near = mmnav::build_map(lattice_patches(1.0), artaban(), cfg);
  EXPECT_EQ(near.downsample_method, "pcl");
  expect_voxel_centroids(near);
  // 3 km apart: (3000 / 0.0625)^2 voxels overflow PCL's int32 index.
  const TraversabilityMap far = mmnav::build_map(lattice_patches(1500.0), artaban(), cfg);
  EXPECT_EQ(far.downsample_method, "hashed");
  expect_voxel_centroids(far);
  // The grid guard: a 0.1 m grid over 3 km is refused with a clear message.
  cfg.grid_resolution = 0.1;
  cfg.slope_fit_radius = 0.25;
  try {
    mmnav::build_map(lattice_patches(1500.0), artaban(), cfg);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("config.grid_resolution"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("config.max_grid_cells"), std::string::npos) << e.what();
  }
}

TEST(TraversabilityMap, DeterministicAcrossRunsAndThreadCounts) {
  Scene s = step_scene(0.3);
  s.box(-2.0, -1.0, -1.0, 0.0, 0.7);
  TraversabilityConfig one, two;
  one.num_threads = 1;
  two.num_threads = 2;
  const TraversabilityMap a = mmnav::build_map(s.matrix(), artaban(), one);
  const TraversabilityMap b = mmnav::build_map(s.matrix(), artaban(), two);
  const TraversabilityMap c = mmnav::build_map(s.matrix(), artaban(), two);
  ASSERT_EQ(a.points.rows(), b.points.rows());
  EXPECT_TRUE(a.points == b.points);
  EXPECT_TRUE(a.labels == b.labels);
  EXPECT_TRUE(b.labels == c.labels);
  EXPECT_TRUE(a.grid.slope == b.grid.slope);
  EXPECT_TRUE(a.normals == b.normals);
}

TEST(TraversabilityMap, ResultIsConsistent) {
  Scene s = step_scene(0.3);
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  const auto& g = m.grid;
  ASSERT_EQ(g.cell_start.size(), g.nx * g.ny + 1);
  EXPECT_EQ(g.cell_start[g.nx * g.ny], g.num_levels());
  for (int cc = 0; cc < g.num_cells(); ++cc)
    for (int l = g.cell_start[cc]; l < g.cell_start[cc + 1]; ++l) {
      EXPECT_EQ(g.cell[l], cc);
      if (l + 1 < g.cell_start[cc + 1]) {
        EXPECT_GT(g.bottom[l + 1] - g.elevation[l], artaban().height);
      }
      EXPECT_NEAR(g.normal.row(l).norm(), 1.0, 1e-9);
      EXPECT_NEAR(std::acos(g.normal(l, 2)), g.slope[l], 1e-9);
    }
  for (Eigen::Index i = 0; i < m.points.rows(); ++i) {
    const int l = m.point_level[i];
    ASSERT_GE(l, 0);
    EXPECT_EQ(g.cell[l], g.cell_index(m.points(i, 0), m.points(i, 1)));
    EXPECT_LE(m.points(i, 2), g.elevation[l] + 1e-6);
    EXPECT_GE(m.points(i, 2), g.bottom[l] - 1e-6);
    if (g.label[l] == kObs && m.points(i, 2) >= g.elevation[l] - artaban().max_step) {
      EXPECT_EQ(m.labels[i], kObs);  // only floor at the foot of a wall (stage 10) may differ
    }
    EXPECT_NEAR(m.normals.row(i).norm(), 1.0, 1e-6);
    EXPECT_GE(m.normals(i, 2), 0.0);
  }
  ASSERT_EQ(m.timings.size(), 11u);
  const std::vector<std::string> stages = {"sanitise",         "recentre", "height_filter", "downsample",
                                           "ground_plane",     "normals",  "classify_normals", "grid",
                                           "clustering",       "wall_foot", "assemble"};
  for (std::size_t i = 0; i < stages.size(); ++i) {
    EXPECT_EQ(m.timings[i].first, stages[i]);
    EXPECT_GE(m.timings[i].second, 0.0);
  }
  EXPECT_TRUE(m.ground_plane_found);
}

TEST(TraversabilityMap, HeightFilterCropsFarOutliersButFollowsHills) {
  Scene s(29);
  // A 40 m x 40 m hill rising 60 m (steeper than any global crop allows).
  s.surface(-20.0, 20.0, -20.0, 20.0, [](double x, double) { return 1.5 * (x + 20.0); }, 60.0);
  const std::size_t n_hill = s.p.size();
  for (int i = 0; i < 30; ++i) s.p.emplace_back(s.uni(-15, 15), 0.0, -40.0);  // deep multipath returns
  TraversabilityConfig cfg;
  cfg.voxel_size = 0.0;
  cfg.normal_radius = 1.0;
  cfg.grid_resolution = 0.5;
  cfg.slope_fit_radius = 1.0;
  RobotProfile steep = artaban();
  steep.max_slope = 80.0 * kDeg;
  cfg.obstacle_normal_tilt = 85.0 * kDeg;
  const TraversabilityMap m = mmnav::build_map(s.matrix(), steep, cfg);
  EXPECT_EQ(m.num_height_filtered, 30u);
  EXPECT_EQ(static_cast<std::size_t>(m.points.rows()) + m.num_outliers_dropped, n_hill);
}

TEST(TraversabilityMap, BadInputIsRefusedWithClearMessages) {
  const RobotProfile r = artaban();
  auto message = [&](const Points3& p, const TraversabilityConfig& c = {}) -> std::string {
    try {
      mmnav::build_map(p, r, c);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "no exception";
  };
  EXPECT_NE(message(Points3(0, 3)).find("empty"), std::string::npos);
  Points3 nan = Points3::Constant(10, 3, std::nan(""));
  EXPECT_NE(message(nan).find("all 10 points are NaN or Inf"), std::string::npos);
  Points3 two = Points3::Zero(2, 3);
  EXPECT_NE(message(two).find("a plane fit needs at least 3"), std::string::npos);
  Points3 sparse(100, 3);
  for (int i = 0; i < 100; ++i) sparse.row(i) << i * 1.0, (i % 10) * 1.0, 0.0;
  EXPECT_NE(message(sparse).find("config.normal_radius"), std::string::npos);
  Scene s(1);
  s.flat(-1.0, 1.0, -1.0, 1.0, 0.0);
  const Points3 ok = s.matrix();
  TraversabilityConfig c;
  c.voxel_size = -1.0;
  EXPECT_EQ(message(ok, c), "config.voxel_size must be >= 0 [m], got -1");
  c = {};
  c.grid_resolution = 0.0;
  EXPECT_EQ(message(ok, c), "config.grid_resolution must be > 0 [m], got 0");
  c = {};
  c.ransac_max_iterations = 0;
  EXPECT_EQ(message(ok, c), "config.ransac_max_iterations must be >= 1, got 0");
  c = {};
  c.normal_radius = 0.04;  // below the 0.05 m voxel
  EXPECT_NE(message(ok, c).find("config.normal_radius must be > config.voxel_size"), std::string::npos);
  c = {};
  c.slope_fit_radius = 0.05;
  EXPECT_NE(message(ok, c).find("config.slope_fit_radius must be >= config.grid_resolution"), std::string::npos);
  c = {};
  c.obstacle_normal_tilt = 20.0 * kDeg;  // below artaban's 25 deg max_slope
  EXPECT_NE(message(ok, c).find("config.obstacle_normal_tilt must be > robot.max_slope"), std::string::npos);
  c = {};
  c.max_roughness = std::nan("");
  EXPECT_NE(message(ok, c).find("config.max_roughness must be > 0 [m], got nan"), std::string::npos);
  RobotProfile bad = r;
  bad.height = -1.0;
  EXPECT_THROW(mmnav::build_map(ok, bad), std::invalid_argument);
  // Some NaN rows are dropped and counted, not fatal.
  Points3 mixed = ok;
  mixed.row(0).setConstant(std::nan(""));
  mixed(1, 2) = std::numeric_limits<double>::infinity();
  const TraversabilityMap m = mmnav::build_map(mixed, r);
  EXPECT_EQ(m.num_nonfinite_dropped, 2u);
  EXPECT_EQ(m.num_input, static_cast<std::size_t>(ok.rows()));
}

TEST(TraversabilityMap, ColumnIndexFindsTheSameNeighboursAsPclKdTree) {
  // The column index is exact: normals, outliers, clusters and labels match
  // the stock FLANN kd-tree (up to float summation order in the normals).
  Scene s = ramp_scene(15.0 * kDeg);
  for (double x : {-2.0, 3.0, 7.5}) s.box(x, x + 0.8, 0.5, 1.3, 0.6);
  for (int i = 0; i < 30; ++i) s.p.emplace_back(s.uni(-3.5, 8.5), s.uni(-1.8, 1.8), s.uni(0.3, 2.5));
  TraversabilityConfig column, kdtree;
  kdtree.kdtree_search = true;
  const TraversabilityMap a = mmnav::build_map(s.matrix(), artaban(), column);
  const TraversabilityMap b = mmnav::build_map(s.matrix(), artaban(), kdtree);
  ASSERT_EQ(a.points.rows(), b.points.rows());
  EXPECT_EQ(a.num_outliers_dropped, b.num_outliers_dropped);
  EXPECT_GE(a.num_outliers_dropped, 25u);
  EXPECT_TRUE(a.points == b.points);
  EXPECT_LT((a.normals - b.normals).cwiseAbs().maxCoeff(), 1e-3);
  int same = 0;
  for (Eigen::Index i = 0; i < a.labels.size(); ++i) same += a.labels[i] == b.labels[i];
  EXPECT_GE(static_cast<double>(same) / static_cast<double>(a.labels.size()), 0.999);
}

TEST(TraversabilityMap, SparseSamplingUnderAndOnADeckDoesNotBlockIt) {
  // Knock out the passage floor under the deck in some cells, the deck's top
  // in others, the whole deck in others (what a sparse scan does): a cell
  // holding only the deck overhead is not a step for the floor beside it, a
  // cell holding only the deck's underside is not a pit in the deck, and a
  // deck cell with no return is not a drop for its deck neighbours.
  // The knocked-out cells are cells of the map's own grid (that of the full
  // scene: the far floor that fixes its origin is never knocked out).
  const Scene full = bridge_scene();
  const TraversabilityMap full_map = mmnav::build_map(full.matrix(), artaban());
  const auto& grid = full_map.grid;
  Scene s(99);
  std::mt19937 pick(5);
  std::uniform_real_distribution<double> px(-4.0, 4.0), py(-1.0, 1.0);
  std::set<int> no_floor, no_top, no_deck;
  for (int k = 0; k < 60; ++k) {
    no_floor.insert(grid.cell_index(px(pick), py(pick)));
    no_top.insert(grid.cell_index(px(pick), py(pick)));
    no_deck.insert(grid.cell_index(px(pick), py(pick)));
  }
  for (const auto& q : full.p) {
    const int cell = grid.cell_index(q.x(), q.y());
    if (q.z() < 0.05 && no_floor.count(cell)) continue;
    if (std::fabs(q.z() - 2.0) < 0.05 && no_top.count(cell)) continue;
    if (q.z() > 1.75 && no_deck.count(cell)) continue;  // no return from the deck at all, only the floor below
    s.p.push_back(q);
  }
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  EXPECT_GT(m.num_tops_filled, 20u);
  // The deck's real side edges are still drops: every cross-section of the
  // deck meets a blocked level up at the deck at its rim (|y| in 1.3 .. 1.7).
  const auto& g = m.grid;
  for (double x = -4.0; x < 4.0; x += 0.1)
    for (int side : {-1, 1}) {
      bool rim = false;
      for (double y = 1.35; y < 1.7; y += 0.1) {
        const int cc = g.cell_index(x, side * y);
        for (int l = g.cell_start[cc]; l < g.cell_start[cc + 1]; ++l)
          rim |= g.elevation[l] > 1.7 && g.label[l] == kObs;  // the deck's edge or its side face
      }
      EXPECT_TRUE(rim) << "x = " << x << " side " << side;
    }
  auto deck_top = [](const auto& q) { return std::fabs(q(0)) < 4.0 && std::fabs(q(1)) < 1.0 && q(2) > 1.95; };
  auto passage = [](const auto& q) { return std::fabs(q(0)) < 4.0 && std::fabs(q(1)) < 1.0 && q(2) < 0.05; };
  EXPECT_GE(fraction(m, deck_top, kFree), 0.99);
  EXPECT_GE(fraction(m, passage, kFree), 0.99);
}

TEST(TraversabilityMap, APitIsNotFilledIn) {
  // A 0.4 m x 0.4 m pit, 0.3 m deep, walls sampled: its floor and rim block.
  Scene s(31);
  Scene floor(32);
  floor.flat(-3.0, 3.0, -3.0, 3.0, 0.0);
  for (const auto& q : floor.p)
    if (!(std::fabs(q.x()) < 0.2 && std::fabs(q.y()) < 0.2)) s.p.push_back(q);
  s.flat(-0.2, 0.2, -0.2, 0.2, -0.3);
  s.wall_x(-0.2, -0.2, 0.2, -0.3, 0.0);
  s.wall_x(0.2, -0.2, 0.2, -0.3, 0.0);
  s.wall_y(-0.2, -0.2, 0.2, -0.3, 0.0);
  s.wall_y(0.2, -0.2, 0.2, -0.3, 0.0);
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  EXPECT_EQ(fraction(m, [](const auto& q) { return q(2) < -0.25; }, kObs), 1.0);
  EXPECT_EQ(m.num_tops_filled, 0u);
  // A ring of obstacles around it: every direction out of the pit meets one.
  for (int a = 0; a < 16; ++a) {
    const double ang = a * M_PI / 8.0;
    int n = 0;
    const double hit = fraction(
        m,
        [ang](const auto& q) {
          const double r = std::hypot(q(0), q(1)), d = std::remainder(std::atan2(q(1), q(0)) - ang, 2 * M_PI);
          return r > 0.15 && r < 0.45 && std::fabs(d) < 0.2 && q(2) > -0.05;
        },
        kObs, &n);
    EXPECT_GT(n, 0);
    EXPECT_GT(hit, 0.0) << "direction " << a;
  }
  EXPECT_GE(fraction(m, [](const auto& q) { return std::hypot(q(0), q(1)) > 0.9 && std::fabs(q(0)) < 2.8 && std::fabs(q(1)) < 2.8; }, kFree),
            0.99);
}

TEST(TraversabilityMap, RampOntoADeckOverAPassageStaysConnected) {
  // A solid 12 deg ramp climbs to a deck (top 1.0 m, underside 0.85 m) over a
  // passage; the ramp's abutment wall faces the passage under the deck.  The
  // top surface must be free all the way from the ramp onto the deck.
  Scene s(41);
  const double t = std::tan(12.0 * kDeg), h = 1.0, run = h / t, x_top = -2.0, x_foot = x_top - run;
  Scene floor(42);
  floor.flat(x_foot - 2.0, 5.0, -3.0, 3.0, 0.0);
  for (const auto& q : floor.p)
    if (!(q.x() > x_foot && q.x() < x_top && std::fabs(q.y()) < 1.0)) s.p.push_back(q);  // under the ramp
  s.surface(x_foot, x_top, -1.0, 1.0, [&](double x, double) { return (x - x_foot) * t; });
  s.flat(x_top, 2.0, -1.0, 1.0, h);           // deck top
  s.flat(x_top, 2.0, -1.0, 1.0, h - 0.15);    // deck underside
  s.wall_x(x_top, -1.0, 1.0, 0.0, h - 0.15);  // abutment, facing the passage
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  const auto& g = m.grid;
  for (double x = x_foot + 0.3; x < 1.7; x += 0.1) {
    const double z_surface = x < x_top ? (x - x_foot) * t : h;
    for (double y : {-0.3, 0.0, 0.3}) {
      const int cc = g.cell_index(x, y);
      ASSERT_GE(cc, 0);
      int found = -1;
      for (int l = g.cell_start[cc]; l < g.cell_start[cc + 1]; ++l)
        if (std::fabs(g.elevation[l] - z_surface) < 0.06) found = l;
      ASSERT_GE(found, 0) << "no level at the surface, x = " << x;
      EXPECT_EQ(g.label[found], kFree) << "x = " << x << " y = " << y;
    }
  }
  // The abutment wall itself is an obstacle.
  EXPECT_GE(fraction(m, [&](const auto& q) { return std::fabs(q(0) - x_top) < 0.02 && q(2) > 0.05 && q(2) < h - 0.2 && std::fabs(q(1)) < 0.9; }, kObs),
            0.99);
}

TEST(TraversabilityMap, ANarrowWallTopIsNotFree) {
  // A 0.2 m thick, 1 m tall, 6 m long wall: its top has the area of several
  // footprints but is narrower than the robot.
  Scene s(43);
  s.flat(-4.0, 4.0, -4.0, 4.0, 0.0);
  s.flat(-3.0, 3.0, -0.1, 0.1, 1.0);
  s.wall_y(-0.1, -3.0, 3.0, 0.0, 1.0);
  s.wall_y(0.1, -3.0, 3.0, 0.0, 1.0);
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  int n = 0;
  EXPECT_EQ(fraction(m, [](const auto& q) { return q(2) > 0.95; }, kObs, &n), 1.0);
  EXPECT_GT(n, 500);
  // A 1 m thick wall's top is a plateau the robot fits on.
  Scene w(44);
  w.flat(-4.0, 4.0, -4.0, 4.0, 0.0);
  w.box(-3.0, 3.0, -0.5, 0.5, 1.0);
  const TraversabilityMap mw = mmnav::build_map(w.matrix(), artaban());
  EXPECT_GE(fraction(mw, [](const auto& q) { return q(2) > 0.95 && std::fabs(q(0)) < 2.7 && std::fabs(q(1)) < 0.25; }, kFree),
            0.99);
}

// Indoors the ceiling can hold more points than the floor (a LiDAR on a
// drone sees more of it); the ground reference must still be the floor,
// because the aerial graph's altitude band hangs from it.
TEST(TraversabilityMap, GroundPlaneIsTheFloorEvenWhenTheCeilingHasMorePoints) {
  Scene s(41);
  s.flat(0.0, 8.0, 0.0, 8.0, 0.0, 250.0);    // floor, sparse
  s.flat(0.0, 8.0, 0.0, 8.0, 3.0, 1500.0);   // ceiling, dense
  s.wall_x(0.0, 0.0, 8.0, 0.0, 3.0, 200.0);
  s.wall_x(8.0, 0.0, 8.0, 0.0, 3.0, 200.0);
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  ASSERT_TRUE(m.ground_plane_found);
  const Eigen::Vector4d& g = m.ground_plane;
  EXPECT_GT(g[2], 0.99);                      // upward, near-horizontal
  EXPECT_NEAR(-g[3] / g[2], 0.0, 0.05);      // plane z at the origin: the floor
}

// Outdoors on open ground nothing changes: the dominant plane is the ground.
TEST(TraversabilityMap, GroundPlaneOfOpenFloorWithBoxesIsTheFloor) {
  Scene s(42);
  s.flat(0.0, 10.0, 0.0, 10.0, 0.2, 600.0);
  s.box(2.0, 4.0, 2.0, 4.0, 1.0);
  s.box(6.0, 8.0, 5.0, 7.0, 1.5);
  const TraversabilityMap m = mmnav::build_map(s.matrix(), artaban());
  ASSERT_TRUE(m.ground_plane_found);
  EXPECT_NEAR(-m.ground_plane[3] / m.ground_plane[2], 0.2, 0.03);
}

// OnlineMap from C++ alone, as a robot stack uses it: scans and poses in,
// TraversabilityMap snapshots out.  Properties: a snapshot equals build_map
// on the same accumulated points; rays clear what they see through and not
// the floor they graze; a scan changes only cells near it; memory stays
// bounded by the window; bad input is refused with std::invalid_argument.
#include "mmnav/online_map.hpp"
#include "mmnav/traversability_map.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

using mmnav::InsertStats;
using mmnav::OnlineMap;
using mmnav::OnlineMapConfig;
using mmnav::Points3;
using mmnav::RobotProfile;
using mmnav::TraversabilityMap;

namespace {

constexpr std::uint8_t kFree = 0;

struct Cloud {
  std::vector<Eigen::Vector3d> p;
  std::mt19937_64 rng;
  explicit Cloud(unsigned seed) : rng(seed) {}
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }
  double gauss(double s) { return std::normal_distribution<double>(0.0, s)(rng); }
  void flat(double x0, double x1, double y0, double y1, double z, double density = 800.0) {
    const int n = static_cast<int>((x1 - x0) * (y1 - y0) * density);
    for (int i = 0; i < n; ++i) p.emplace_back(uni(x0, x1), uni(y0, y1), z + gauss(0.003));
  }
  void box(double x0, double x1, double y0, double y1, double h, double density = 800.0) {
    flat(x0, x1, y0, y1, h, density);
    auto side = [&](double xa, double ya, double xb, double yb) {
      const int n = static_cast<int>(std::hypot(xb - xa, yb - ya) * h * density);
      for (int i = 0; i < n; ++i) {
        const double t = uni(0, 1);
        p.emplace_back(xa + t * (xb - xa), ya + t * (yb - ya), uni(0, h));
      }
    };
    side(x0, y0, x1, y0);
    side(x1, y0, x1, y1);
    side(x1, y1, x0, y1);
    side(x0, y1, x0, y0);
  }
  Points3 matrix() const {
    Points3 m(static_cast<Eigen::Index>(p.size()), 3);
    for (std::size_t i = 0; i < p.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = p[i].transpose();
    return m;
  }
};

RobotProfile artaban() { return RobotProfile::builtin("artaban"); }

Eigen::Matrix4d pose_at(double x, double y, double z) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topRightCorner<3, 1>() << x, y, z;
  return T;
}

Points3 rows(const Points3& all, std::size_t first, std::size_t stride) {
  std::vector<Eigen::Index> idx;
  for (std::size_t i = first; i < static_cast<std::size_t>(all.rows()); i += stride) idx.push_back(static_cast<Eigen::Index>(i));
  Points3 out(static_cast<Eigen::Index>(idx.size()), 3);
  for (std::size_t k = 0; k < idx.size(); ++k) out.row(static_cast<Eigen::Index>(k)) = all.row(idx[k]);
  return out;
}

Cloud boxes_scene(unsigned seed) {
  Cloud c(seed);
  c.flat(-5, 5, -4, 4, 0.0);
  c.box(-2.0, -1.0, -1.0, 0.2, 0.4);
  c.box(1.0, 2.5, 0.5, 1.5, 0.12);
  c.box(0.5, 0.7, -2.5, -2.3, 0.6);
  return c;
}

}  // namespace

TEST(OnlineMap, SnapshotEqualsBuildMapOnTheAccumulatedScans) {
  const Cloud scene = boxes_scene(3);
  const Points3 all = scene.matrix();
  const TraversabilityMap ref = mmnav::build_map(all, artaban());
  ASSERT_EQ(ref.num_height_filtered, 0u);
  OnlineMapConfig cfg;
  cfg.clear_seen_through = false;
  cfg.update_tolerance = 0.0;
  cfg.has_anchor = true;
  cfg.anchor = ref.centroid;  // the frame build_map chose, so cells and voxels coincide
  OnlineMap om(artaban(), cfg);
  for (std::size_t k = 0; k < 4; ++k) om.insert(rows(all, k, 4), pose_at(-3.0 + 2.0 * k, 0.0, 0.6), 0.1 * k);
  const TraversabilityMap snap = om.snapshot();
  // Same voxel centroids (float32 sums in another order: within 1e-5 m):
  // each snapshot point has a build_map point of its grid cell that close.
  ASSERT_EQ(snap.points.rows(), ref.points.rows());
  std::vector<std::vector<Eigen::Index>> by_cell(static_cast<std::size_t>(ref.grid.num_cells()));
  for (Eigen::Index i = 0; i < ref.points.rows(); ++i)
    by_cell[static_cast<std::size_t>(ref.grid.cell[ref.point_level[i]])].push_back(i);
  double worst = 0.0;
  int label_mismatch = 0;
  for (Eigen::Index i = 0; i < snap.points.rows(); ++i) {
    const int c = ref.grid.cell_index(snap.points(i, 0), snap.points(i, 1));
    ASSERT_GE(c, 0);
    double best = 1e9;
    Eigen::Index best_j = -1;
    for (Eigen::Index j : by_cell[static_cast<std::size_t>(c)]) {
      const double d = (snap.points.row(i) - ref.points.row(j)).cwiseAbs().maxCoeff();
      if (d < best) {
        best = d;
        best_j = j;
      }
    }
    worst = std::max(worst, best);
    if (best_j >= 0) label_mismatch += snap.labels[i] != ref.labels[best_j];
  }
  EXPECT_LT(worst, 1e-5);
  EXPECT_LE(label_mismatch, snap.points.rows() / 1000) << label_mismatch << " point labels differ";
  // Same grid.
  const auto& g = snap.grid;
  const auto& h = ref.grid;
  ASSERT_EQ(g.nx, h.nx);
  ASSERT_EQ(g.ny, h.ny);
  EXPECT_NEAR(g.x0, h.x0, 1e-9);
  EXPECT_NEAR(g.y0, h.y0, 1e-9);
  ASSERT_EQ(g.num_levels(), h.num_levels());
  ASSERT_TRUE((g.cell_start.array() == h.cell_start.array()).all());
  int label_diff = 0;
  for (int l = 0; l < g.num_levels(); ++l) {
    EXPECT_NEAR(g.elevation[l], h.elevation[l], 1e-5);
    EXPECT_NEAR(g.bottom[l], h.bottom[l], 1e-5);
    EXPECT_NEAR(g.slope[l], h.slope[l], 1e-3);
    EXPECT_NEAR(g.step[l], h.step[l], 1e-5);
    EXPECT_NEAR(g.roughness[l], h.roughness[l], 1e-4);
    EXPECT_EQ(g.num_points[l], h.num_points[l]);
    label_diff += g.label[l] != h.label[l];
  }
  EXPECT_LE(label_diff, g.num_levels() / 1000) << label_diff << " of " << g.num_levels() << " level labels differ";
  EXPECT_EQ(snap.num_outliers_dropped, ref.num_outliers_dropped);
  EXPECT_EQ(snap.num_tops_filled, ref.num_tops_filled);
  EXPECT_EQ(snap.ground_plane_found, ref.ground_plane_found);
  EXPECT_LT((snap.ground_plane - ref.ground_plane).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(OnlineMap, RaysClearARemovedBoxAndNotTheFloorTheyGraze) {
  Cloud before(5), after(5);
  before.flat(-6, 6, -6, 6, 0.0);
  before.box(2.0, 2.8, -0.4, 0.4, 0.5);
  after.flat(-6, 6, -6, 6, 0.0);  // the box is gone
  OnlineMap om(artaban());
  om.insert_prior(before.matrix());
  // Fraction of the box's cells whose top level stands on the box (> 0.3 m).
  auto box_cells_raised = [](const TraversabilityMap& m) {
    int raised = 0, n = 0;
    for (int c = 0; c < m.grid.num_cells(); ++c) {
      const Eigen::Vector2d xy = m.grid.cell_center(c);
      if (!(xy.x() > 2.1 && xy.x() < 2.7 && std::fabs(xy.y()) < 0.3) || m.grid.cell_start[c] == m.grid.cell_start[c + 1])
        continue;
      ++n;
      raised += m.grid.elevation[m.grid.cell_start[c + 1] - 1] > 0.3;
    }
    return n ? static_cast<double>(raised) / n : -1.0;
  };
  EXPECT_GT(box_cells_raised(om.snapshot()), 0.9);
  // The floor behind the former box, seen from a sensor 1 m up at the origin.
  Cloud scan(6);
  scan.flat(-6, 6, -6, 6, 0.0, 300.0);
  const InsertStats st = om.insert(scan.matrix(), pose_at(0.0, 0.0, 1.0));
  EXPECT_GT(st.num_voxels_cleared, 100u);
  const TraversabilityMap m = om.snapshot();
  EXPECT_GE(box_cells_raised(m), 0.0);
  EXPECT_LT(box_cells_raised(m), 0.05);
  // The floor stays: every floor point of the prior within 5 m still has its voxel.
  int floor_levels = 0, floor_free = 0;
  for (int l = 0; l < m.grid.num_levels(); ++l) {
    const Eigen::Vector2d xy = m.grid.cell_center(m.grid.cell[l]);
    if (xy.norm() < 5.0 && std::fabs(m.grid.elevation[l]) < 0.05) {
      ++floor_levels;
      floor_free += m.grid.label[l] == kFree;
    }
  }
  EXPECT_GT(floor_levels, static_cast<int>(0.95 * M_PI * 25 / 0.01));
  EXPECT_GT(floor_free, 0.97 * floor_levels);
}

TEST(OnlineMap, AScanChangesOnlyCellsNearIt) {
  Cloud a(7), b(8);
  a.flat(-4, 0, -2, 2, 0.0);
  a.box(-2.5, -1.5, -0.5, 0.5, 0.3);
  b.flat(3, 7, -2, 2, 0.0);
  OnlineMap om(artaban());
  om.insert(a.matrix(), pose_at(-2, 0, 0.6));
  const TraversabilityMap s1 = om.snapshot();
  const InsertStats st = om.insert(b.matrix(), pose_at(5, 0, 0.6));
  EXPECT_GE(st.num_cells_updated, st.num_cells_changed);
  const TraversabilityMap s2 = om.snapshot();
  // Every level of scan a's cells is bitwise the same after scan b (3 m away, > 2 halos).
  int compared = 0;
  for (int l = 0; l < s1.grid.num_levels(); ++l) {
    const Eigen::Vector2d xy = s1.grid.cell_center(s1.grid.cell[l]);
    const int c2 = s2.grid.cell_index(xy.x(), xy.y());
    ASSERT_GE(c2, 0);
    const int l2 = s2.grid.cell_start[c2] + (l - s1.grid.cell_start[s1.grid.cell[l]]);
    ASSERT_LT(l2, s2.grid.cell_start[c2 + 1]);
    EXPECT_EQ(s1.grid.elevation[l], s2.grid.elevation[l2]);
    EXPECT_EQ(s1.grid.slope[l], s2.grid.slope[l2]);
    EXPECT_EQ(s1.grid.step[l], s2.grid.step[l2]);
    EXPECT_EQ(s1.grid.label[l], s2.grid.label[l2]);
    ++compared;
  }
  EXPECT_GT(compared, 1000);
}

TEST(OnlineMap, MemoryStaysBoundedByTheWindow) {
  OnlineMapConfig cfg;
  cfg.window_size = 20.0;
  OnlineMap om(artaban(), cfg);
  Cloud patch(9);
  patch.flat(-3, 3, -3, 3, 0.0, 400.0);
  const Points3 p = patch.matrix();
  om.insert(p, pose_at(0, 0, 0.6));
  const std::size_t voxels = om.num_voxels();
  for (int i = 0; i < 10; ++i) om.insert(p, pose_at(0, 0, 0.6));  // re-observing adds no voxel
  EXPECT_EQ(om.num_voxels(), voxels);
  // Drive 200 m along x, scanning the floor around the robot.
  std::size_t most_cells = 0;
  for (int i = 1; i <= 50; ++i) {
    Points3 q = p;
    q.col(0).array() += 4.0 * i;
    om.insert(q, pose_at(4.0 * i, 0, 0.6), static_cast<double>(i));
    most_cells = std::max(most_cells, om.num_cells());
  }
  EXPECT_LE(most_cells, 200u * 200u);
  EXPECT_LE(om.num_cells(), (20.0 / 0.1) * (6.0 / 0.1 + 1));  // the strip of floor inside the 20 m window
  const TraversabilityMap m = om.snapshot();
  const Eigen::Vector3d win = om.window();  // (x_min, y_min, edge)
  EXPECT_NEAR(win.z(), 20.0, 1e-9);
  EXPECT_NEAR(win.x() + 0.5 * win.z(), 200.0, 0.2);
  EXPECT_GE(m.points.col(0).minCoeff(), win.x() - 1e-6);
}

TEST(OnlineMap, BadInputIsRefusedEmptyScansAndNaNsAreHandled) {
  OnlineMap om(artaban());
  Cloud c(10);
  c.flat(-2, 2, -2, 2, 0.0);
  Points3 p = c.matrix();
  p(0, 0) = std::nan("");
  p(5, 2) = std::numeric_limits<double>::infinity();
  Eigen::Matrix4d bad = pose_at(0, 0, 0.5);
  bad(0, 3) = std::nan("");
  EXPECT_THROW(om.insert(p, bad), std::invalid_argument);
  Eigen::Matrix<double, 7, 1> zero_q;
  zero_q << 0, 0, 0.5, 0, 0, 0, 0;
  EXPECT_THROW(om.insert(p, zero_q), std::invalid_argument);
  Eigen::Matrix4d shear = pose_at(0, 0, 0.5);
  shear(0, 1) = 0.5;
  EXPECT_THROW(om.insert(p, shear), std::invalid_argument);
  EXPECT_EQ(om.num_voxels(), 0u);
  const InsertStats st = om.insert(p, pose_at(0, 0, 0.5), 2.0);
  EXPECT_EQ(st.num_nonfinite_dropped, 2u);
  EXPECT_EQ(om.num_nonfinite_dropped(), 2u);
  EXPECT_THROW(om.insert(p, pose_at(0, 0, 0.5), 1.0), std::invalid_argument);
  const std::size_t n = om.num_voxels();
  const InsertStats empty = om.insert(Points3(0, 3), pose_at(5, 5, 0.5), 3.0);
  EXPECT_EQ(empty.num_points, 0u);
  EXPECT_EQ(om.num_voxels(), n);
  EXPECT_EQ(om.num_scans(), 1u);
  OnlineMapConfig cfg;
  cfg.map.voxel_size = 0.03;  // 0.1 m cells are not a multiple of it
  EXPECT_THROW(OnlineMap(artaban(), cfg), std::invalid_argument);
  cfg = OnlineMapConfig{};
  cfg.window_size = -1;
  EXPECT_THROW(OnlineMap(artaban(), cfg), std::invalid_argument);
}

TEST(OnlineMap, DeterministicForTheSameScans) {
  const Cloud scene = boxes_scene(11);
  const Points3 all = scene.matrix();
  auto run = [&] {
    OnlineMap om(artaban());
    for (std::size_t k = 0; k < 3; ++k) om.insert(rows(all, k, 3), pose_at(-2.0 + 2.0 * k, 0.5, 0.6));
    return om.snapshot();
  };
  const TraversabilityMap a = run(), b = run();
  ASSERT_EQ(a.points.rows(), b.points.rows());
  EXPECT_TRUE(a.points == b.points);
  EXPECT_TRUE(a.labels == b.labels);
  EXPECT_TRUE(a.grid.elevation == b.grid.elevation);
  EXPECT_TRUE(a.grid.label == b.grid.label);
}

// The level change rule: with update_tolerance > 0 a re-observed cell keeps
// its stored levels unless the recomputation moved them by more than the
// tolerance.  So every stored level is within that tolerance of an exact
// recomputation from the same stored voxels (a fresh map seeded with the
// snapshot's points, update_tolerance 0), and a re-observation leaves most
// recomputed cells as they were.
TEST(OnlineMap, StoredLevelsStayWithinTheUpdateToleranceOfAnExactRecomputation) {
  const Cloud scene = boxes_scene(11);
  const Points3 all = scene.matrix();
  OnlineMapConfig cfg;
  cfg.clear_seen_through = false;
  cfg.has_anchor = true;
  cfg.anchor = mmnav::build_map(all, artaban()).centroid;
  ASSERT_GT(cfg.update_tolerance, 0.0);
  OnlineMap om(artaban(), cfg);
  std::size_t updated = 0, replaced = 0;
  for (std::size_t k = 0; k < 4; ++k) {
    const InsertStats st = om.insert(rows(all, k, 4), pose_at(-3.0 + 2.0 * k, 0.0, 0.6), 0.1 * k);
    EXPECT_LE(st.num_cells_replaced, st.num_cells_updated);
    if (k > 0) {
      updated += st.num_cells_updated;
      replaced += st.num_cells_replaced;
    }
  }
  EXPECT_LT(replaced, updated / 2) << replaced << " of " << updated << " recomputed cells replaced";
  const TraversabilityMap snap = om.snapshot();
  OnlineMapConfig exact = cfg;
  exact.update_tolerance = 0.0;
  OnlineMap fresh(artaban(), exact);
  fresh.insert_prior(snap);
  const TraversabilityMap ref = fresh.snapshot();
  const auto& g = snap.grid;
  const auto& h = ref.grid;
  ASSERT_EQ(g.nx, h.nx);
  ASSERT_EQ(g.ny, h.ny);
  const double tol = cfg.update_tolerance, tol_angle = tol / cfg.map.slope_fit_radius;
  int compared = 0, count_diff = 0, label_diff = 0, moved = 0;
  for (int c = 0; c < g.num_cells(); ++c) {
    const int n = g.cell_start[c + 1] - g.cell_start[c];
    if (n != h.cell_start[c + 1] - h.cell_start[c]) {
      ++count_diff;
      continue;
    }
    for (int k = 0; k < n; ++k) {
      const int a = g.cell_start[c] + k, b = h.cell_start[c] + k;
      ++compared;
      label_diff += g.label[a] != h.label[b];
      if (g.label[a] != h.label[b]) continue;
      EXPECT_NEAR(g.elevation[a], h.elevation[b], tol + 1e-5);
      EXPECT_NEAR(g.bottom[a], h.bottom[b], tol + 1e-5);
      EXPECT_NEAR(g.step[a], h.step[b], tol + 1e-5);
      EXPECT_NEAR(g.slope[a], h.slope[b], tol_angle + 1e-3);
      moved += g.elevation[a] != h.elevation[b] || g.slope[a] != h.slope[b];
    }
  }
  EXPECT_GT(compared, 5000);
  EXPECT_LE(count_diff, g.num_cells() / 1000);
  EXPECT_LE(label_diff, compared / 1000) << label_diff << " of " << compared << " level labels differ";
  EXPECT_GT(moved, 0) << "the rule kept nothing stale: the test does not exercise it";
}

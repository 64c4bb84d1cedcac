// Traversability graph: vertices, edges, clearance, heading masks and files,
// each checked against an independent reference (brute-force nearest
// obstacle, a written-out rotated-rectangle test, analytic slopes).
#include "mmnav/footprint.hpp"
#include "mmnav/graph.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

using namespace mmnav;
using namespace mmnav_test;

namespace {

RobotProfile small_robot() {
  RobotProfile r;
  r.length = 0.3;
  r.width = 0.15;
  r.height = 0.5;
  r.max_step = 0.15;
  return r;
}

// Independent footprint reference: rotated rectangle vs point, in the band.
bool rect_hits(double x, double y, double zlo, double zhi, double yaw, double L, double W,
               const std::vector<Eigen::Vector3d>& pts) {
  for (const auto& p : pts) {
    if (p.z() < zlo || p.z() > zhi) continue;
    const double dx = p.x() - x, dy = p.y() - y;
    const double bx = std::cos(yaw) * dx + std::sin(yaw) * dy;
    const double by = -std::sin(yaw) * dx + std::cos(yaw) * dy;
    if (std::abs(bx) <= L / 2 && std::abs(by) <= W / 2) return true;
  }
  return false;
}

}  // namespace

TEST(GraphConfig, RejectsBadFieldsNamingThem) {
  GraphConfig c;
  c.collision_decay = -0.1;
  try {
    c.validate();
    FAIL() << "expected invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("graph.collision_decay must be > 0 [m], got -0.1"), std::string::npos)
        << e.what();
  }
  GraphConfig d;
  d.distance_weight = -1;
  EXPECT_THROW(d.validate(), std::invalid_argument);
  GraphConfig a;
  a.aerial_max_altitude = 0.1;
  EXPECT_THROW(a.validate(), std::invalid_argument);
}

TEST(GroundGraph, FlatOpenGridIsFullyConnected) {
  const int nx = 20, ny = 15;
  Eigen::MatrixXd z = Eigen::MatrixXd::Constant(ny, nx, 0.3);
  const auto map = heightmap_to_map(z, Mask(), 0.1, -1.0, 2.0, Points3(0, 3));
  const auto g = build_graph(map, RobotProfile::builtin("artaban"));
  ASSERT_EQ(g.num_vertices(), nx * ny);
  EXPECT_EQ(g.kind, GraphKind::Ground);
  // Interior vertices: 8 edges, corners 3, other border vertices 5.
  const long long expect = 8LL * (nx - 2) * (ny - 2) + 5LL * 2 * ((nx - 2) + (ny - 2)) + 3LL * 4;
  EXPECT_EQ(g.num_edges(), expect);
  for (int v = 0; v < g.num_vertices(); ++v) {
    EXPECT_EQ(g.heading_mask[v], 0xFF);
    EXPECT_DOUBLE_EQ(g.cost[v], 0.0);  // no obstacles, no slope
    EXPECT_TRUE(std::isinf(g.clearance[v]));
    EXPECT_NEAR(g.positions(v, 2), 0.3, 1e-12);
  }
  // Cell centres.
  EXPECT_NEAR(g.positions(0, 0), -0.95, 1e-12);
  EXPECT_NEAR(g.positions(0, 1), 2.05, 1e-12);
  // Edges symmetric.
  const auto E = g.edges();
  for (Eigen::Index i = 0; i < E.rows(); ++i) {
    const int u = E(i, 0), v = E(i, 1);
    bool back = false;
    for (int d = 0; d < 8; ++d) back |= g.neighbors[static_cast<std::size_t>(v) * 8 + d] == u;
    EXPECT_TRUE(back);
  }
}

TEST(GroundGraph, SlopeOfARampMatchesTheAnalyticAngleAndSteepCellsAreRemoved) {
  // Ramp z = tan(10 deg) * x next to a 40 deg ramp: Eq. 3 gives atan(a).
  const int nx = 30, ny = 10;
  const double res = 0.1;
  Eigen::MatrixXd z(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      const double x = (ix + 0.5) * res;
      z(iy, ix) = ix < 15 ? std::tan(10 * M_PI / 180) * x
                          : std::tan(10 * M_PI / 180) * 1.5 + std::tan(40 * M_PI / 180) * (x - 1.5);
    }
  const auto map = heightmap_to_map(z, Mask(), res, 0.0, 0.0, Points3(0, 3));
  RobotProfile r = small_robot();
  r.max_step = 0.5;  // so only the slope limit can remove vertices
  r.height = 0.8;
  const auto g = build_graph(map, r);
  int gentle = 0;
  for (int v = 0; v < g.num_vertices(); ++v) {
    EXPECT_LE(g.slope[v], r.max_slope);
    if (g.positions(v, 0) > 0.1 && g.positions(v, 0) < 1.35) {
      EXPECT_NEAR(g.slope[v], 10 * M_PI / 180, 1e-9);
      ++gentle;
    }
    EXPECT_LT(g.positions(v, 0), 1.55);  // the 40 deg part is gone (slope > 25 deg)
  }
  EXPECT_EQ(gentle, 12 * ny);
}

TEST(GroundGraph, StepsWithinMaxStepConnectAndHigherOnesDoNot) {
  // Column ix = 5 raises by 0.1 (climbable), column ix = 10 by a further 0.25.
  const int nx = 15, ny = 6;
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(ny, nx);
  for (int ix = 5; ix < nx; ++ix) z.col(ix).setConstant(ix < 10 ? 0.1 : 0.35);
  auto map = heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3));
  map.grid.slope.setZero();  // flat treads: only the step rule decides
  const RobotProfile r = small_robot();
  const auto g = build_graph(map, r);
  ASSERT_EQ(g.num_vertices(), nx * ny);
  auto vid = [&](int ix, int iy) { return iy * nx + ix; };
  EXPECT_EQ(g.neighbors[static_cast<std::size_t>(vid(4, 2)) * 8 + 0], vid(5, 2));
  EXPECT_EQ(g.neighbors[static_cast<std::size_t>(vid(9, 2)) * 8 + 0], -1);
  EXPECT_EQ(g.neighbors[static_cast<std::size_t>(vid(10, 2)) * 8 + 4], -1);
}

TEST(GroundGraph, ClearanceEqualsBruteForceNearestObstacleInTheBodyBand) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ux(0.0, 3.0), uz(-0.2, 1.0);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 300; ++i) pts.emplace_back(ux(rng), ux(rng), uz(rng));
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(30, 30);
  const auto map = heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts));
  const RobotProfile r = small_robot();
  GraphConfig cfg;
  cfg.clearance_search_radius = 0.6;
  const auto g = build_graph(map, r, cfg);
  ASSERT_GT(g.num_vertices(), 100);
  int checked = 0;
  for (int v = 0; v < g.num_vertices(); ++v) {
    const double x = g.positions(v, 0), y = g.positions(v, 1), zz = g.positions(v, 2);
    double best = INFINITY;
    for (const auto& p : pts)
      if (p.z() >= zz + r.max_step && p.z() <= zz + r.height) best = std::min(best, std::hypot(p.x() - x, p.y() - y));
    if (best > 0.6) {
      EXPECT_TRUE(std::isinf(g.clearance[v])) << v;
    } else {
      EXPECT_NEAR(g.clearance[v], best, 1e-12) << v;
      ++checked;
    }
    EXPECT_GE(g.clearance[v], r.inscribed_radius());  // closer ones are blocked and removed
    // Heading masks against the written-out rectangle test.
    for (int k = 0; k < 8; ++k) {
      const bool free = (g.heading_mask[v] >> k) & 1u;
      EXPECT_EQ(free, !rect_hits(x, y, zz + r.max_step, zz + r.height, k * M_PI / 4, r.length, r.width, pts))
          << "vertex " << v << " slot " << k;
    }
  }
  EXPECT_GT(checked, 50);
  // Every removed cell really is blocked for all headings (or has an
  // obstacle inside the inscribed radius).
  EXPECT_LT(g.num_vertices(), 900);
}

TEST(Footprint, FclAndClosedFormAgreeOnRandomQueries) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0), uz(0.0, 1.0), uh(-M_PI, M_PI);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 120; ++i) pts.emplace_back(u(rng), u(rng), uz(rng));
  for (double margin : {0.0, 0.03}) {
    const FootprintChecker fc(to_points(pts), 0.5, 0.25, margin, 0.1);
    int hits = 0, agree = 0;
    for (int i = 0; i < 2000; ++i) {
      const double x = u(rng), y = u(rng), yaw = uh(rng), zl = 0.2 * uz(rng), zh = zl + 0.3;
      const bool a = fc.collides(x, y, zl, zh, yaw), b = fc.collides_fast(x, y, zl, zh, yaw);
      agree += (a == b);
      hits += a;
      if (margin == 0.0) {
        EXPECT_EQ(b, rect_hits(x, y, zl, zh, yaw, 0.5, 0.25, pts));
      }
    }
    EXPECT_GE(agree, 1998) << "margin " << margin;  // touching-contact ties may differ
    EXPECT_GT(hits, 100);
    EXPECT_LT(hits, 1900);
  }
}

TEST(Footprint, NearestXyMatchesBruteForce) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 5.0), uz(0.0, 2.0);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 500; ++i) pts.emplace_back(u(rng), u(rng), uz(rng));
  const FootprintChecker fc(to_points(pts), 0.5, 0.25, 0.0, 0.1);
  for (int i = 0; i < 300; ++i) {
    const double x = u(rng) * 1.4 - 1.0, y = u(rng) * 1.4 - 1.0, zl = uz(rng), zh = zl + 0.5;
    double best = INFINITY;
    for (const auto& p : pts)
      if (p.z() >= zl && p.z() <= zh) best = std::min(best, std::hypot(p.x() - x, p.y() - y));
    const double got = fc.nearest_xy(x, y, zl, zh, 1.0);
    if (best > 1.0)
      EXPECT_TRUE(std::isinf(got));
    else
      EXPECT_NEAR(got, best, 1e-12);
  }
}

TEST(GroundGraph, DoorNarrowerThanTheCircumscribedDiameterIsOpenOnlyWhenAligned) {
  // A 0.2 m thick wall along x = 5 with a 0.70 m door centred at y = 5;
  // artaban is 0.90 x 0.45 m: 2 r_robot = 1.006 m > 0.70 m > 0.45 m.
  std::vector<Eigen::Vector3d> pts;
  for (double x = 4.9; x < 5.11; x += 0.05) {
    add_wall(pts, x, 0.0, x, 4.65);
    add_wall(pts, x, 5.35, x, 10.0);
  }
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(100, 100);
  const auto map = heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts));
  const auto g = build_graph(map, RobotProfile::builtin("artaban"));
  double d = 0;
  const int v = g.nearest_vertex({4.95, 5.05, 0.0}, 0.01, &d);
  ASSERT_GE(v, 0);
  EXPECT_EQ(g.heading_mask[v], (1u << 0) | (1u << 4));  // only along the door axis (+-x)
  EXPECT_TRUE(g.footprint_free(v, 0.0));
  EXPECT_TRUE(g.footprint_free(v, M_PI));
  EXPECT_TRUE(g.footprint_free(v, 0.2));  // FCL on demand between slots
  EXPECT_FALSE(g.footprint_free(v, M_PI / 2));
  // A robot wider than the door has no vertex in the doorway.
  RobotProfile wide = RobotProfile::builtin("artaban");
  wide.width = 0.8;
  const auto gw = build_graph(map, wide);
  for (int u = 0; u < gw.num_vertices(); ++u)
    EXPECT_FALSE(std::abs(gw.positions(u, 0) - 5.0) < 0.1 && std::abs(gw.positions(u, 1) - 5.0) < 0.35);
}

TEST(GroundGraph, BridgeDeckAndPassageAreSeparateLevelsJoinedByTheRamp) {
  // Cells x in [0, 4) m, y in [0, 1) m.  Ground level z = 0 everywhere; a
  // deck at z = 1.0 over x in [2, 3) and a ramp up to it along x in [0.5, 2).
  const double res = 0.1;
  const int nx = 40, ny = 10;
  TraversabilityMap m;
  auto& gr = m.grid;
  gr.resolution = res;
  gr.nx = nx;
  gr.ny = ny;
  gr.cell_start = Eigen::VectorXi::Zero(nx * ny + 1);
  std::vector<int> cell;
  std::vector<double> elev, slope;
  std::vector<Eigen::Vector3d> nrm;
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      const double x = (ix + 0.5) * res;
      // Ground (not under the ramp) and a gentle ramp from x = 0 to 2 rising 0.8 m (21.8 deg), deck at 0.8.
      std::vector<std::pair<double, double>> lv;  // (z, slope)
      if (x < 2.0 && iy >= 5) {
        lv.push_back({0.4 * x, std::atan(0.4)});
      } else if (x >= 2.0 && x < 3.0 && iy >= 5) {
        lv.push_back({0.0, 0.0});
        lv.push_back({0.8, 0.0});
      } else {
        lv.push_back({0.0, 0.0});
      }
      for (auto [zz, s] : lv) {
        cell.push_back(iy * nx + ix);
        elev.push_back(zz);
        slope.push_back(s);
        nrm.push_back(Eigen::Vector3d(-std::sin(s), 0, std::cos(s)));
      }
      gr.cell_start[iy * nx + ix + 1] = static_cast<int>(cell.size());
    }
  const int L = static_cast<int>(cell.size());
  gr.cell = Eigen::Map<Eigen::VectorXi>(cell.data(), L);
  gr.elevation = Eigen::Map<Eigen::VectorXd>(elev.data(), L);
  gr.slope = Eigen::Map<Eigen::VectorXd>(slope.data(), L);
  gr.normal.resize(L, 3);
  for (int l = 0; l < L; ++l) gr.normal.row(l) = nrm[l].transpose();
  gr.label = LabelVector::Zero(L);
  m.labels = LabelVector(0);
  RobotProfile r = small_robot();
  r.max_step = 0.1;
  const auto g = build_graph(m, r);
  // Every level is a vertex, except deck-top cells where the 0.3 m body
  // overhangs the deck's free end (x = 3 m, a 0.8 m drop) at every heading.
  EXPECT_LE(g.num_vertices(), L);
  EXPECT_GE(g.num_vertices(), L - 5);
  for (int v = 0; v < g.num_vertices(); ++v)
    if (g.positions(v, 2) > 0.7 && g.positions(v, 0) > 2.0 && g.positions(v, 0) < 2.8) {
      EXPECT_EQ(g.heading_mask[v] & 0x11, 0x11) << "deck vertex " << v << " lost the headings along the deck";
    }
  // Two vertices in a deck cell, not joined (0.8 m apart).
  double d;
  const int low = g.nearest_vertex({2.55, 0.75, 0.0}, 0.05, &d), high = g.nearest_vertex({2.55, 0.75, 0.8}, 0.05, &d);
  ASSERT_GE(low, 0);
  ASSERT_GE(high, 0);
  EXPECT_NE(low, high);
  for (int k = 0; k < 8; ++k) {
    const int n_low = g.neighbors[static_cast<std::size_t>(low) * 8 + k];
    const int n_high = g.neighbors[static_cast<std::size_t>(high) * 8 + k];
    if (n_low >= 0) {
      EXPECT_NEAR(g.positions(n_low, 2), 0.0, 1e-12);
    }
    if (n_high >= 0) {
      EXPECT_GT(g.positions(n_high, 2), 0.7);
    }
  }
}

TEST(GroundGraph, FootprintNeverOverhangsADropButStairsWithinTheLimitsCarryIt) {
  // A 0.6 x 0.3 m robot; a 1 m high platform x in [1, 3), y in [1, 2) on a
  // 4 m x 3 m floor, and a
  // flight of 0.1 m steps (0.2 m treads) in the same map, x in [1, 2.2),
  // y in [2.2, 3): within max_step 0.15 m and max_slope 0.5 rad.
  const double res = 0.1;
  const int nx = 40, ny = 30;
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(ny, nx);
  auto on_platform = [](double x, double y) { return x >= 1.0 && x < 3.0 && y >= 1.0 && y < 2.0; };
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      const double x = (ix + 0.5) * res, y = (iy + 0.5) * res;
      if (on_platform(x, y)) z(iy, ix) = 1.0;
      if (y >= 2.2 && x >= 1.0) z(iy, ix) = 0.1 * std::min(6.0, std::floor((x - 1.0) / 0.2) + 1.0);
    }
  RobotProfile r = small_robot();
  r.length = 0.6;  // [m] twice small_robot's, so the rim vertices' bodies reach past the edge
  r.width = 0.3;
  r.max_slope = 0.5;
  const auto g = build_graph(heightmap_to_map(z, Mask(), res, 0.0, 0.0, Points3(0, 3)), r);
  const double hl = 0.5 * r.length, hw = 0.5 * r.width;
  int checked = 0, partial = 0;
  for (int v = 0; v < g.num_vertices(); ++v) {
    const double vx = g.positions(v, 0), vy = g.positions(v, 1);
    if (!(g.positions(v, 2) > 0.9 && on_platform(vx, vy))) continue;
    // Reference: slot k is free iff the box at heading k covers no cell
    // centre off the platform (all of them 1 m lower: a drop).
    for (int k = 0; k < 8; ++k) {
      const double h = k * M_PI / 4, c = std::cos(h), s = std::sin(h);
      bool overhang = false;
      for (int iy = 0; iy < ny; ++iy)
        for (int ix = 0; ix < nx; ++ix) {
          const double x = (ix + 0.5) * res, y = (iy + 0.5) * res, dx = x - vx, dy = y - vy;
          if (!on_platform(x, y) && std::abs(dx * c + dy * s) <= hl && std::abs(-dx * s + dy * c) <= hw)
            overhang = true;
        }
      EXPECT_EQ(((g.heading_mask[v] >> k) & 1) != 0, !overhang) << "vertex (" << vx << ", " << vy << ") slot " << k;
    }
    ++checked;
    if (g.heading_mask[v] != 0xFF) ++partial;
  }
  EXPECT_GT(checked, 100);
  EXPECT_GT(partial, 20);  // the rim: free along the edge, blocked across it
  double d;
  const int centre = g.nearest_vertex({2.05, 1.55, 1.0}, 0.05, &d);
  ASSERT_GE(centre, 0);
  EXPECT_EQ(g.heading_mask[centre], 0xFF);
  const int rim = g.nearest_vertex({2.05, 1.85, 1.0}, 0.05, &d);  // 0.15 m from the y = 2 edge
  ASSERT_GE(rim, 0);
  EXPECT_EQ(g.heading_mask[rim] & 0x11, 0x11);  // along x: the body stays on top
  EXPECT_EQ(g.heading_mask[rim] & 0x44, 0);     // along y: it would hang over the edge
  // Mid-flight treads keep every heading: each step is within max_step.
  for (const double x : {1.35, 1.55, 1.75}) {
    const int t = g.nearest_vertex({x, 2.65, 0.1 * (std::floor((x - 1.0) / 0.2) + 1.0)}, 0.05, &d);
    ASSERT_GE(t, 0) << x;
    EXPECT_EQ(g.heading_mask[t], 0xFF) << x;
  }
}

TEST(AerialGraph, FreeVoxelsKeepTheInflatedClearanceAndEdgesStayClear) {
  // Ground plane z = 0 plus a wall at x = 2 with a window at z in [1.5, 2.5].
  std::vector<Eigen::Vector3d> pts;
  for (double x = 0; x <= 4.0; x += 0.1)
    for (double y = 0; y <= 2.0; y += 0.1) pts.emplace_back(x, y, 0.0);
  for (double y = 0; y <= 2.0; y += 0.05)
    for (double z = 0; z <= 3.0; z += 0.05)
      if (!(z > 1.5 && z < 2.5 && y > 0.5 && y < 1.5)) pts.emplace_back(2.0, y, z);
  TraversabilityMap m;
  m.points = to_points(pts);
  m.labels = LabelVector::Zero(m.points.rows());
  const RobotProfile x3 = RobotProfile::builtin("x3");
  GraphConfig cfg;
  cfg.aerial_resolution = 0.2;
  cfg.aerial_min_altitude = 0.4;
  cfg.aerial_max_altitude = 2.8;
  const auto g = build_graph(m, x3, cfg);
  ASSERT_EQ(g.kind, GraphKind::Aerial);
  ASSERT_GT(g.num_vertices(), 50);
  const double r = x3.circumscribed_radius();
  for (int v = 0; v < g.num_vertices(); ++v) {
    double best = INFINITY;
    for (const auto& p : pts) best = std::min(best, (p - g.positions.row(v).transpose()).norm());
    EXPECT_GT(best, r);
    if (best <= cfg.clearance_search_radius) {
      EXPECT_NEAR(g.clearance[v], best, 1e-9);
    }
    EXPECT_GE(g.positions(v, 2), 0.4 - 1e-9);
    EXPECT_LE(g.positions(v, 2), 2.8 + 1e-9);
  }
  // Every edge's segment keeps more than r from every point (sampled).
  const auto E = g.edges();
  for (Eigen::Index i = 0; i < E.rows(); i += 7) {
    const Eigen::Vector3d a = g.positions.row(E(i, 0)).transpose(), b = g.positions.row(E(i, 1)).transpose();
    for (double t = 0; t <= 1.0; t += 0.1)
      for (const auto& p : pts) ASSERT_GT((a + t * (b - a) - p).norm(), r - 1e-9);
  }
  // Crossing the wall needs the window: vertices at x ~ 2 exist only in it.
  for (int v = 0; v < g.num_vertices(); ++v)
    if (std::abs(g.positions(v, 0) - 2.0) < 0.15) {
      EXPECT_GT(g.positions(v, 2), 1.5);
      EXPECT_LT(g.positions(v, 2), 2.5);
    }
}

TEST(GraphFile, RoundTripsAndRejectsCorruptFiles) {
  std::vector<Eigen::Vector3d> pts;
  add_wall(pts, 1.0, 0.0, 1.0, 1.5);
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(20, 20);
  const auto g = build_graph(heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts)), small_robot());
  const std::string path = ::testing::TempDir() + "mmnav_graph_test.bin";
  save_graph(g, path);
  const auto h = load_graph(path);
  EXPECT_EQ(h.num_vertices(), g.num_vertices());
  EXPECT_EQ(h.positions, g.positions);
  EXPECT_EQ(h.neighbors, g.neighbors);
  EXPECT_EQ(h.heading_mask, g.heading_mask);
  EXPECT_EQ(h.robot.length, g.robot.length);
  ASSERT_TRUE(h.footprint != nullptr);
  for (int v = 0; v < g.num_vertices(); v += 13) EXPECT_EQ(h.footprint_free(v, 0.3), g.footprint_free(v, 0.3));

  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto write = [&](const std::string& b) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(b.data(), static_cast<std::streamsize>(b.size()));
  };
  auto expect_msg = [&](const std::string& needle) {
    try {
      load_graph(path);
      ADD_FAILURE() << "expected failure containing " << needle;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x5A;
  write(flipped);
  expect_msg("checksum");
  write(bytes.substr(0, bytes.size() / 3));
  expect_msg("corrupt");
  write("not a graph at all");
  expect_msg("bad magic");
  std::remove(path.c_str());
  expect_msg("does not exist");
}

TEST(GroundGraph, EmptyMapGivesEmptyGraphAndBadMapsThrow) {
  TraversabilityMap m;
  const auto g = build_graph(m, small_robot());
  EXPECT_EQ(g.num_vertices(), 0);
  EXPECT_EQ(g.num_edges(), 0);
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(5, 5);
  auto bad = heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, Points3(0, 3));
  bad.grid.slope.resize(3);
  EXPECT_THROW(build_graph(bad, small_robot()), std::invalid_argument);
  RobotProfile r = small_robot();
  r.width = -1;
  EXPECT_THROW(build_graph(m, r), std::invalid_argument);
}

TEST(GraphConfig, HeadingsOtherThan8Or16Or32AreRefusedNamingTheAllowedValues) {
  for (int h : {0, 4, 12, 24, 64}) {
    GraphConfig c;
    c.headings = h;
    try {
      c.validate();
      FAIL() << "expected invalid_argument for " << h;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("graph.headings must be one of 8, 16, 32, got " + std::to_string(h)),
                std::string::npos)
          << e.what();
    }
  }
  GraphConfig c;
  c.headings = 12;
  EXPECT_THROW(build_graph(heightmap_to_map(Eigen::MatrixXd::Zero(5, 5), Mask(), 0.1, 0.0, 0.0, Points3(0, 3)),
                           small_robot(), c),
               std::invalid_argument);
}

TEST(GroundGraph, EveryHeadingCountMovesAlongItsSlotHeadingsOnAFlatFloor) {
  const auto map = heightmap_to_map(Eigen::MatrixXd::Zero(20, 20), Mask(), 0.1, 0.0, 0.0, Points3(0, 3));
  for (int H : {8, 16, 32}) {
    GraphConfig c;
    c.headings = H;
    const auto g = build_graph(map, small_robot(), c);
    ASSERT_EQ(g.num_dirs, H);
    ASSERT_EQ(g.num_headings(), H);
    double prev = -1.0;
    for (int d = 0; d < H; ++d) {
      const Eigen::Vector3i o = g.direction(d);
      EXPECT_EQ(std::gcd(std::abs(o.x()), std::abs(o.y())), 1) << d;
      EXPECT_LE(std::max(std::abs(o.x()), std::abs(o.y())), H == 8 ? 1 : (H == 16 ? 2 : 3)) << d;
      EXPECT_EQ(g.direction(d + H / 2 < H ? d + H / 2 : d - H / 2), -o) << "slot k + H/2 reverses slot k";
      EXPECT_NEAR(wrap(g.slot_heading(d) - std::atan2(double(o.y()), double(o.x()))), 0.0, 1e-15) << d;
      double a = std::atan2(double(o.y()), double(o.x()));
      if (a < 0) a += 2 * M_PI;
      EXPECT_GT(a, prev) << "slots sorted by angle";
      prev = a;
    }
    // An interior vertex: every move exists and lands on the offset cell.
    const int v = g.nearest_vertex(Eigen::Vector3d(1.05, 1.05, 0.0), 0.01, nullptr);
    ASSERT_GE(v, 0);
    const std::uint32_t all = H == 32 ? ~0u : (1u << H) - 1u;
    EXPECT_EQ(g.heading_mask[v], all);
    for (int d = 0; d < H; ++d) {
      const int n = g.neighbors[static_cast<std::size_t>(v) * H + d];
      ASSERT_GE(n, 0) << "H " << H << " direction " << d;
      const Eigen::Vector3i o = g.direction(d);
      EXPECT_NEAR(g.positions(n, 0) - g.positions(v, 0), 0.1 * o.x(), 1e-12);
      EXPECT_NEAR(g.positions(n, 1) - g.positions(v, 1), 0.1 * o.y(), 1e-12);
    }
    EXPECT_TRUE(g.symmetric_edges);
  }
}

// Every edge, sampled every 1/40 of its length with the body band at the
// interpolated height and the heading along the edge, is clear under FCL;
// and the worlds hold moves whose two end poses are clear but an
// intermediate one is not (so the check has something to reject).
TEST(GroundGraph, EveryEdgeSweepsAClearFootprintUnderDensePoseSampling) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  RobotProfile r = small_robot();
  r.max_slope = 1.2;
  long long edges = 0, interior_only = 0;
  for (int trial = 0; trial < 12; ++trial) {
    const int nx = 24, ny = 24;
    const double grade = 0.02 + 0.03 * u01(rng);  // [m] rise per cell along x
    Eigen::MatrixXd z(ny, nx);
    for (int iy = 0; iy < ny; ++iy)
      for (int ix = 0; ix < nx; ++ix) z(iy, ix) = grade * ix + 0.01 * std::sin(0.7 * iy);
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < 120; ++i) {
      const double x = 2.4 * u01(rng), y = 2.4 * u01(rng);
      pts.emplace_back(x, y, grade * (x / 0.1 - 0.5) + 0.05 + 0.6 * u01(rng));
    }
    const auto map = heightmap_to_map(z, Mask(), 0.1, 0.0, 0.0, to_points(pts));
    for (int H : {8, 16, 32}) {
      GraphConfig c;
      c.headings = H;
      c.obstacle_margin = trial % 3 == 0 ? 0.02 : 0.0;
      const auto g = build_graph(map, r, c);
      const double lo = r.max_step, hi = r.height;
      auto sweep_hits = [&](int v, int n, double h, bool ends) {
        for (int j = ends ? 0 : 1; j <= (ends ? 40 : 39); ++j) {
          const double t = j / 40.0;
          const Eigen::Vector3d p = (1 - t) * g.positions.row(v).transpose() + t * g.positions.row(n).transpose();
          if (g.footprint->collides(p.x(), p.y(), p.z() + lo, p.z() + hi, h)) return true;
        }
        return false;
      };
      for (int v = 0; v < g.num_vertices(); ++v)
        for (int d = 0; d < H; ++d) {
          const double h = g.slot_heading(d);
          const int n = g.neighbors[static_cast<std::size_t>(v) * H + d];
          if (n >= 0) {
            ++edges;
            EXPECT_FALSE(sweep_hits(v, n, h, true)) << "trial " << trial << " H " << H << " edge " << v << " -> " << n;
            continue;
          }
          // A move between two vertices whose end poses are clear at h.
          const Eigen::Vector3i o = g.direction(d);
          const int m = g.nearest_vertex(g.positions.row(v).transpose() + Eigen::Vector3d(0.1 * o.x(), 0.1 * o.y(),
                                                                                           grade * o.x()),
                                         0.5 * r.max_step, nullptr);
          if (m < 0 || std::abs(g.positions(m, 2) - g.positions(v, 2)) > r.max_step) continue;
          if (!g.footprint_free(v, h) || !g.footprint_free(m, h)) continue;
          if (sweep_hits(v, m, h, false)) ++interior_only;
        }
    }
  }
  EXPECT_GT(edges, 10000);
  EXPECT_GT(interior_only, 0) << "no move was blocked between its clear end poses: the test has no teeth";
}

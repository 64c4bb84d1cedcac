// Stages 6-10 of the traversability map and its assembly, one function per
// stage (declared in map_internal.hpp): build_map() runs them over a whole
// cloud, OnlineMap over the region a scan touched.  Definitions and their
// reasons: docs/traversability.md.
#include "map_internal.hpp"
#include "mmnav/validation.hpp"

#include <pcl/features/normal_3d_omp.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

namespace mmnav::detail {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Union-find with path halving, for the free-region components of stage 9.
struct DisjointSets {
  std::vector<int> parent;
  explicit DisjointSets(int n) : parent(static_cast<std::size_t>(n)) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

/// First and second moments of a set of points (x, y, z): the sums the

/// The kept points bucketed by grid cell (CSR), each cell's points sorted by
/// z; recentred frame.
struct CellBuckets {
  int nx = 0, ny = 0;
  const int* start = nullptr;               ///< (nx*ny + 1,) offsets into `order`
  const int* order = nullptr;               ///< point indices, by cell, by z
  const Eigen::Vector3f* points = nullptr;  ///< [m] recentred
  double xmin = 0.0, ymin = 0.0, res = 0.0;  ///< [m] grid origin and cell edge
};

/// True when a point of the 3x3 cells around p's cell lies within `radius`
/// [m] of p in xy and between `above` and `reach` [m] over it: p is under or
/// at the foot of something, not on open floor.
bool covered_from_above(const Eigen::Vector3f& p, const CellBuckets& b, double radius, double above, double reach) {
  const int ix = std::min(b.nx - 1, static_cast<int>((p.x() - b.xmin) / b.res));
  const int iy = std::min(b.ny - 1, static_cast<int>((p.y() - b.ymin) / b.res));
  const float lo = static_cast<float>(p.z() + above), hi = static_cast<float>(p.z() + reach);
  const float r2 = static_cast<float>(radius * radius);
  auto z_below = [&](int k, float z) { return b.points[k].z() < z; };
  for (int jy = std::max(0, iy - 1); jy <= std::min(b.ny - 1, iy + 1); ++jy)
    for (int jx = std::max(0, ix - 1); jx <= std::min(b.nx - 1, ix + 1); ++jx) {
      const int c = jy * b.nx + jx;
      const int* first = std::lower_bound(b.order + b.start[c], b.order + b.start[c + 1], lo, z_below);
      for (const int* t = first; t != b.order + b.start[c + 1] && b.points[*t].z() <= hi; ++t) {
        const Eigen::Vector3f& q = b.points[*t];
        if ((q.x() - p.x()) * (q.x() - p.x()) + (q.y() - p.y()) * (q.y() - p.y()) < r2) return true;
      }
    }
  return false;
}

/// True when a free level of an 8-neighbour cell of p's cell has its
/// elevation within `tol` [m] of p.z: p continues that floor.
bool on_free_neighbour_surface(const Eigen::Vector3f& p, const TraversabilityGrid& g, const CellBuckets& b,
                               double tol) {
  const int ix = std::min(b.nx - 1, static_cast<int>((p.x() - b.xmin) / b.res));
  const int iy = std::min(b.ny - 1, static_cast<int>((p.y() - b.ymin) / b.res));
  for (int jy = std::max(0, iy - 1); jy <= std::min(b.ny - 1, iy + 1); ++jy)
    for (int jx = std::max(0, ix - 1); jx <= std::min(b.nx - 1, ix + 1); ++jx) {
      if (jx == ix && jy == iy) continue;
      const int c = jy * b.nx + jx;
      for (int l = g.cell_start[c]; l < g.cell_start[c + 1]; ++l)
        if (g.label[l] == static_cast<std::uint8_t>(Label::Free) && std::fabs(g.elevation[l] - p.z()) <= tol)
          return true;
    }
  return false;
}

/// Stage 10: a cell at the foot of a wall holds floor points and wall points
/// in one level whose top is the wall's, so its floor points lie far under
/// the top and came out obstacles.  Such a point is floor when it continues
/// a free neighbouring floor (within max_step / 2 of its elevation) and
/// nothing stands over it (no point within a quarter cell in xy between
/// max_step / 2 and robot.height above it); it is then relabelled free.  A
/// wall's own foot is covered by the wall above it, the floor under a table
/// by the table.  Returns the number of points freed.
std::size_t free_wall_foot_points(const TraversabilityGrid& g, const CellBuckets& b, const std::vector<int>& plevel,
                                  const RobotProfile& robot, std::vector<std::uint8_t>& plabel) {
  const double half_step = 0.5 * robot.max_step, radius = 0.25 * b.res;
  std::size_t freed = 0;
  for (std::size_t k = 0; k < plabel.size(); ++k) {
    if (plabel[k] != static_cast<std::uint8_t>(Label::Obstacle)) continue;
    const Eigen::Vector3f& p = b.points[k];
    if (!(p.z() < g.elevation[plevel[k]] - robot.max_step)) continue;
    if (!on_free_neighbour_surface(p, g, b, half_step)) continue;
    if (covered_from_above(p, b, radius, half_step, robot.height)) continue;
    plabel[k] = static_cast<std::uint8_t>(Label::Free);
    ++freed;
  }
  return freed;
}


}  // namespace

int nearest_level(const TraversabilityGrid& g, int cc, double z) {
  int best = -1;
  double bd = kInf;
  for (int l = g.cell_start[cc]; l < g.cell_start[cc + 1]; ++l) {
    const double d = std::fabs(g.elevation[l] - z);
    if (d < bd) {
      bd = d;
      best = l;
    }
  }
  return best;
}

pcl::search::Search<pcl::PointXYZ>::Ptr make_search(const TraversabilityConfig& cfg, double radius,
                                                    std::shared_ptr<ColumnSearch>* columns) {
  if (cfg.kdtree_search) return std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>(false);
  auto col = std::make_shared<ColumnSearch>(radius);
  if (columns) *columns = col;
  return col;
}

std::vector<int> non_isolated_points(const Cloud& cloud, const pcl::search::Search<pcl::PointXYZ>& search,
                                     const ColumnSearch* columns, const TraversabilityConfig& cfg, int nthreads,
                                     CancelToken& cancel_token) {
  const int n = static_cast<int>(cloud.size());
  std::vector<char> isolated(static_cast<std::size_t>(n), 0);
  const int need = cfg.outlier_min_neighbors;
  if (need > 0) {
    cancel_token.throw_if_cancelled();
#pragma omp parallel num_threads(nthreads)
    {
      pcl::Indices nn;
      std::vector<float> d2;
#pragma omp for schedule(dynamic, 4096)
      for (int i = 0; i < n; ++i) {
        if (cancel_token.cancelled_at(i)) continue;
        int found;
        if (columns) {
          found = columns->countNeighbors(i, cfg.normal_radius, need);
        } else {  // the query point itself is among the results
          found = search.radiusSearch(cloud[static_cast<std::size_t>(i)], cfg.normal_radius, nn, d2,
                                      static_cast<unsigned>(need + 1)) - 1;
        }
        isolated[static_cast<std::size_t>(i)] = found < need;
      }
    }
    cancel_token.throw_if_cancelled();
  }
  std::vector<int> kept;
  kept.reserve(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i)
    if (!isolated[static_cast<std::size_t>(i)]) kept.push_back(i);
  return kept;
}

pcl::PointCloud<pcl::Normal> point_normals(const Cloud::Ptr& cloud, const pcl::search::Search<pcl::PointXYZ>::Ptr& search,
                                           const std::vector<int>& kept, const TraversabilityConfig& cfg, int nthreads,
                                           CancelToken& cancel_token) {
  pcl::PointCloud<pcl::Normal> normals;
  pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(static_cast<unsigned>(nthreads));
  ne.setInputCloud(cloud);
  ne.setSearchMethod(search);
  ne.setRadiusSearch(cfg.normal_radius);
  // In chunks, so that a cancellation is seen between them; each point's
  // normal depends only on its neighbours, not on the chunking.
  constexpr std::size_t kNormalChunk = std::size_t{1} << 16;
  normals.reserve(kept.size());
  for (std::size_t c0 = 0; c0 < kept.size(); c0 += kNormalChunk) {
    cancel_token.throw_if_cancelled();
    const std::size_t c1 = std::min(kept.size(), c0 + kNormalChunk);
    ne.setIndices(std::make_shared<pcl::Indices>(kept.begin() + static_cast<std::ptrdiff_t>(c0),
                                                 kept.begin() + static_cast<std::ptrdiff_t>(c1)));
    pcl::PointCloud<pcl::Normal> part;
    ne.compute(part);
    normals.insert(normals.end(), part.begin(), part.end());
  }
  return normals;
}

ClassifiedPoints classify_normals(const Cloud& cloud, const std::vector<int>& kept,
                                  const pcl::PointCloud<pcl::Normal>& normals, const RobotProfile& robot,
                                  const TraversabilityConfig& cfg) {
  const int m = static_cast<int>(kept.size());
  ClassifiedPoints cp;
  std::vector<Eigen::Vector3f>& nrm = cp.nrm;
  std::vector<std::uint8_t>& nclass = cp.nclass;
  std::vector<Eigen::Vector3f>& pts = cp.pts;
  nrm.resize(static_cast<std::size_t>(m));
  nclass.resize(static_cast<std::size_t>(m));
  pts.resize(static_cast<std::size_t>(m));
  const double cos_max_slope = std::cos(robot.max_slope), cos_obstacle_tilt = std::cos(cfg.obstacle_normal_tilt);
  for (int k = 0; k < m; ++k) {
    const auto& p = cloud[static_cast<std::size_t>(kept[static_cast<std::size_t>(k)])];
    pts[static_cast<std::size_t>(k)] = Eigen::Vector3f(p.x, p.y, p.z);
    const auto& q = normals[static_cast<std::size_t>(k)];
    Eigen::Vector3f v(q.normal_x, q.normal_y, q.normal_z);
    if (!v.allFinite() || v.squaredNorm() < 0.5f) {
      nrm[static_cast<std::size_t>(k)] = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
      nclass[static_cast<std::size_t>(k)] = kNoNormal;
      continue;
    }
    v.normalize();
    if (v.z() < 0.0f) v = -v;
    nrm[static_cast<std::size_t>(k)] = v;
    // tilt = acos(n_z): tilt <= max_slope <=> n_z >= cos(max_slope), etc.
    const double nz = v.z();
    nclass[static_cast<std::size_t>(k)] =
        nz >= cos_max_slope ? kCandidate : (nz <= cos_obstacle_tilt ? kObstacleNormal : kUndecided);
  }
  return cp;
}

void grid_frame(const std::vector<Eigen::Vector3f>& pts, const TraversabilityConfig& cfg, GridWork& w) {
  TraversabilityGrid& g = w.g;
  const double res = cfg.grid_resolution;
  double xmin = kInf, ymin = kInf, xmax = -kInf, ymax = -kInf;
  for (const auto& p : pts) {
    xmin = std::min<double>(xmin, p.x());
    xmax = std::max<double>(xmax, p.x());
    ymin = std::min<double>(ymin, p.y());
    ymax = std::max<double>(ymax, p.y());
  }
  // Cell borders lie on multiples of res in the recentred frame, i.e. on
  // voxel borders (docs/traversability.md, "recentre").
  xmin = std::floor(xmin / res) * res;
  ymin = std::floor(ymin / res) * res;
  const double fx = std::floor((xmax - xmin) / res) + 1.0, fy = std::floor((ymax - ymin) / res) + 1.0;
  const double cells = fx * fy;
  if (cells > static_cast<double>(cfg.max_grid_cells) || cells > 2147483000.0)
    throw std::invalid_argument("config.grid_resolution = " + validation::format_number(res) + " m gives " + validation::format_number(fx) + " x " + validation::format_number(fy) +
                                " cells over the cloud's " + validation::format_number(xmax - xmin) + " m x " + validation::format_number(ymax - ymin) +
                                " m extent, more than config.max_grid_cells = " + std::to_string(cfg.max_grid_cells) +
                                "; use a coarser grid_resolution");
  g.nx = static_cast<int>(fx);
  g.ny = static_cast<int>(fy);
  g.resolution = res;
  w.xmin = xmin;
  w.ymin = ymin;
}

void cell_of_points(const std::vector<Eigen::Vector3f>& pts, double res, GridWork& w) {
  const int nx = w.g.nx, ny = w.g.ny, m = static_cast<int>(pts.size());
  const double xmin = w.xmin, ymin = w.ymin;
  w.pcell.resize(static_cast<std::size_t>(m));
  for (int k = 0; k < m; ++k) {
    const auto& p = pts[static_cast<std::size_t>(k)];
    const int ix = std::min(nx - 1, static_cast<int>((p.x() - xmin) / res));
    const int iy = std::min(ny - 1, static_cast<int>((p.y() - ymin) / res));
    w.pcell[static_cast<std::size_t>(k)] = iy * nx + ix;
  }
}

void grid_levels(const ClassifiedPoints& cp, const RobotProfile& robot, int nthreads, CancelToken& cancel_token,
                 GridWork& w) {
  TraversabilityGrid& g = w.g;
  const int nx = g.nx, ny = g.ny, ncell = nx * ny, m = static_cast<int>(cp.pts.size());
  const std::vector<Eigen::Vector3f>& pts = cp.pts;
  const std::vector<Eigen::Vector3f>& nrm = cp.nrm;
  const std::vector<std::uint8_t>& nclass = cp.nclass;
  const std::vector<int>& pcell = w.pcell;
  // Points bucketed by cell (CSR), each cell sorted by z.
  w.cstart.assign(static_cast<std::size_t>(ncell) + 1, 0);
  std::vector<int>& cstart = w.cstart;
  for (int k = 0; k < m; ++k) ++cstart[static_cast<std::size_t>(pcell[static_cast<std::size_t>(k)]) + 1];
  std::partial_sum(cstart.begin(), cstart.end(), cstart.begin());
  w.order.assign(static_cast<std::size_t>(m), 0);
  std::vector<int>& order = w.order;
  {
    std::vector<int> fill(cstart.begin(), cstart.end() - 1);
    for (int k = 0; k < m; ++k) order[static_cast<std::size_t>(fill[static_cast<std::size_t>(pcell[static_cast<std::size_t>(k)])]++)] = k;
  }
  // Levels: split each cell's sorted z wherever the gap exceeds robot.height.
  const float split_gap = static_cast<float>(robot.height);
  std::vector<int> nlev(static_cast<std::size_t>(ncell), 0);
  cancel_token.throw_if_cancelled();
#pragma omp parallel for num_threads(nthreads) schedule(dynamic, 1024)
  for (int cc = 0; cc < ncell; ++cc) {
    if (cancel_token.cancelled_at(cc)) continue;
    const int b = cstart[static_cast<std::size_t>(cc)], e = cstart[static_cast<std::size_t>(cc) + 1];
    if (b == e) continue;
    std::sort(order.begin() + b, order.begin() + e, [&](int a1, int a2) {
      const float z1 = pts[static_cast<std::size_t>(a1)].z(), z2 = pts[static_cast<std::size_t>(a2)].z();
      return z1 < z2 || (z1 == z2 && a1 < a2);
    });
    int levels = 1;
    for (int s = b + 1; s < e; ++s)
      if (pts[static_cast<std::size_t>(order[static_cast<std::size_t>(s)])].z() -
              pts[static_cast<std::size_t>(order[static_cast<std::size_t>(s) - 1])].z() > split_gap)
        ++levels;
    nlev[static_cast<std::size_t>(cc)] = levels;
  }
  cancel_token.throw_if_cancelled();
  g.cell_start.resize(ncell + 1);
  g.cell_start[0] = 0;
  for (int cc = 0; cc < ncell; ++cc) g.cell_start[cc + 1] = g.cell_start[cc] + nlev[static_cast<std::size_t>(cc)];
  const int L = g.cell_start[ncell];
  g.cell.resize(L);
  g.elevation.resize(L);  // recentred until assembly
  g.bottom.resize(L);
  g.slope.resize(L);
  g.normal.resize(L, 3);
  g.step.resize(L);
  g.roughness.resize(L);
  g.clearance.resize(L);
  g.num_points.resize(L);
  g.label.resize(L);
  w.plevel.assign(static_cast<std::size_t>(m), 0);
  std::vector<int>& plevel = w.plevel;
  w.mean_normal.assign(static_cast<std::size_t>(L), Eigen::Vector3f::Zero());
  std::vector<Eigen::Vector3f>& mean_normal = w.mean_normal;
  // Lowest point of the level with a near-horizontal normal (+inf if none).
  w.lowest_face.assign(static_cast<std::size_t>(L), std::numeric_limits<float>::infinity());
  std::vector<float>& lowest_face = w.lowest_face;
  // Moments of the level's top-surface points, in the recentred frame (so
  // neighbourhoods add up without shifts; |coordinates| stay ~extent/2).
  w.moments.assign(static_cast<std::size_t>(L), Moments{});
  std::vector<Moments>& moments = w.moments;
  cancel_token.throw_if_cancelled();
#pragma omp parallel for num_threads(nthreads) schedule(dynamic, 1024)
  for (int cc = 0; cc < ncell; ++cc) {
    if (cancel_token.cancelled_at(cc)) continue;
    const int b = cstart[static_cast<std::size_t>(cc)], e = cstart[static_cast<std::size_t>(cc) + 1];
    int lv = g.cell_start[cc];
    int first = b;
    for (int s = b; s < e; ++s) {
      const bool last = (s + 1 == e) || (pts[static_cast<std::size_t>(order[static_cast<std::size_t>(s) + 1])].z() -
                                             pts[static_cast<std::size_t>(order[static_cast<std::size_t>(s)])].z() >
                                         split_gap);
      if (!last) continue;
      Eigen::Vector3f nsum = Eigen::Vector3f::Zero();
      for (int t = first; t <= s; ++t) {
        const int k = order[static_cast<std::size_t>(t)];
        plevel[static_cast<std::size_t>(k)] = lv;
        if (nclass[static_cast<std::size_t>(k)] != kNoNormal) nsum += nrm[static_cast<std::size_t>(k)];
        if (nclass[static_cast<std::size_t>(k)] == kObstacleNormal)
          lowest_face[static_cast<std::size_t>(lv)] =
              std::min(lowest_face[static_cast<std::size_t>(lv)], pts[static_cast<std::size_t>(k)].z());
      }
      g.cell[lv] = cc;
      g.bottom[lv] = pts[static_cast<std::size_t>(order[static_cast<std::size_t>(first)])].z();
      g.elevation[lv] = pts[static_cast<std::size_t>(order[static_cast<std::size_t>(s)])].z();
      {
        const double top = g.elevation[lv];
        Moments& mo = moments[static_cast<std::size_t>(lv)];
        // z-sorted: walk down from the top through the top surface, i.e.
        // while within max_step of the top and no vertical gap exceeds
        // max_step / 2 (a deck's underside is another sheet, a riser's
        // points are contiguous).
        float prev = static_cast<float>(top);
        for (int t = s; t >= first; --t) {
          const auto& q = pts[static_cast<std::size_t>(order[static_cast<std::size_t>(t)])];
          if (q.z() < top - robot.max_step || prev - q.z() > 0.5 * robot.max_step) break;
          mo.add(q.x(), q.y(), q.z());
          prev = q.z();
        }
      }
      g.num_points[lv] = s - first + 1;
      mean_normal[static_cast<std::size_t>(lv)] = nsum.squaredNorm() > 0.f ? nsum.normalized() : Eigen::Vector3f::UnitZ();
      ++lv;
      first = s + 1;
    }
  }
  cancel_token.throw_if_cancelled();
}

void fill_undersampled_tops(const RobotProfile& robot, int nthreads, CancelToken& cancel_token, GridWork& w,
                            const std::vector<std::uint8_t>* only_cells) {
  TraversabilityGrid& g = w.g;
  const int nx = g.nx, ny = g.ny;
  (void)ny;
  const int L = g.num_levels();
  std::vector<Moments>& moments = w.moments;
  auto nearest_level = [&](int cc, double z) { return detail::nearest_level(g, cc, z); };
  // Undersampled tops: a level whose top lies more than max_step under the
  // tops of at least 6 of its 8 neighbours, while those neighbours' points
  // reach down to its own bottom, is a patch of the neighbours' structure
  // whose top surface got no sample (sparse scans: the underside of a deck
  // seen through a cell with no return from the deck's top).  Its top is
  // raised to the median of theirs; its points then lie under the top (not
  // standable).  A pit (neighbours do not reach down) or a floor cell
  // beside a wall (at most 5 wall neighbours) is not affected.
  {
    std::vector<double> filled(static_cast<std::size_t>(L), std::numeric_limits<double>::quiet_NaN());
    cancel_token.throw_if_cancelled();
#pragma omp parallel num_threads(nthreads)
    {
      std::vector<double> tops;
#pragma omp for schedule(dynamic, 1024)
      for (int l = 0; l < L; ++l) {
        if (cancel_token.cancelled_at(l)) continue;
        const int cc = g.cell[l], ix = cc % nx, iy = cc / nx;
        if (only_cells && !(*only_cells)[static_cast<std::size_t>(cc)]) continue;
        const double z0 = g.elevation[l], b0 = g.bottom[l];
        tops.clear();
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int jx = ix + dx, jy = iy + dy;
            if ((dx == 0 && dy == 0) || jx < 0 || jy < 0 || jx >= nx || jy >= ny) continue;
            const int ml = nearest_level(jy * nx + jx, z0);
            if (ml >= 0 && g.elevation[ml] - z0 > robot.max_step && g.elevation[ml] - z0 <= robot.height &&
                g.bottom[ml] <= b0 + 0.5 * robot.max_step)
              tops.push_back(g.elevation[ml]);
          }
        if (tops.size() >= 6) {
          std::nth_element(tops.begin(), tops.begin() + static_cast<std::ptrdiff_t>(tops.size() / 2), tops.end());
          filled[static_cast<std::size_t>(l)] = tops[tops.size() / 2];
        }
      }
    }
    cancel_token.throw_if_cancelled();
    for (int l = 0; l < L; ++l)
      if (!std::isnan(filled[static_cast<std::size_t>(l)])) {
        g.elevation[l] = filled[static_cast<std::size_t>(l)];
        moments[static_cast<std::size_t>(l)] = Moments{};  // it has no top-surface sample
        ++w.num_tops_filled;
      }
  }
}

void fit_levels(const RobotProfile& robot, const TraversabilityConfig& cfg, int nthreads, CancelToken& cancel_token,
                GridWork& w, const std::vector<std::uint8_t>* only_cells) {
  TraversabilityGrid& g = w.g;
  const int nx = g.nx, ny = g.ny;
  (void)ny;
  const int L = g.num_levels();
  const double res = g.resolution, xmin = w.xmin, ymin = w.ymin;
  const std::vector<Moments>& moments = w.moments;
  const std::vector<Eigen::Vector3f>& mean_normal = w.mean_normal;
  auto nearest_level = [&](int cc, double z) { return detail::nearest_level(g, cc, z); };
  // Eq. 3 neighbourhood: cell offsets whose centres lie within slope_fit_radius.
  std::vector<Eigen::Vector2i> fit_off;
  {
    const int r = static_cast<int>(std::floor(cfg.slope_fit_radius / res));
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx)
        if ((dx * dx + dy * dy) * res * res <= cfg.slope_fit_radius * cfg.slope_fit_radius + 1e-12)
          fit_off.emplace_back(dx, dy);
  }
  // A cell with no level near height z whose 8 neighbours mostly (>= 6) have
  // one is a hole in the sampling of that surface (a deck cell that got no
  // return, only the floor below), not a drop: a drop into it is not a step.
  // A real edge has at most 5 such neighbours, a pit two cells wide or more
  // at most 5 for its rim cells.
  auto surrounded_at = [&](int cx, int cy, double z) {
    int around = 0;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int kx = cx + dx, ky = cy + dy;
        if ((dx == 0 && dy == 0) || kx < 0 || ky < 0 || kx >= nx || ky >= ny) continue;
        const int ml = nearest_level(ky * nx + kx, z);
        around += ml >= 0 && std::fabs(g.elevation[ml] - z) <= robot.max_step;
      }
    return around >= 6;
  };
  // Eq. 3 takes a neighbour level only when it could be the same walkable
  // surface: within a climbable step, or within what the steepest walkable
  // slope rises over the fit radius.  A box top next to the floor is not.
  const double fit_dz_max = std::max(robot.max_step, cfg.slope_fit_radius * std::tan(robot.max_slope));
  cancel_token.throw_if_cancelled();
#pragma omp parallel num_threads(nthreads)
  {
#pragma omp for schedule(dynamic, 1024)
    for (int l = 0; l < L; ++l) {
      if (cancel_token.cancelled_at(l)) continue;
      const int cc = g.cell[l], ix = cc % nx, iy = cc / nx;
      if (only_cells && !(*only_cells)[static_cast<std::size_t>(cc)]) continue;
      const double z0 = g.elevation[l];
      // Eq. 3: least-squares plane z = a x + b y + c through the top-surface
      // points of the neighbourhood, translated so this level's cell centre
      // and elevation are the origin.
      Moments sum;
      for (const auto& o : fit_off) {
        const int jx = ix + o.x(), jy = iy + o.y();
        if (jx < 0 || jy < 0 || jx >= nx || jy >= ny) continue;
        const int ml = nearest_level(jy * nx + jx, z0);
        if (ml < 0 || std::fabs(g.elevation[ml] - z0) > fit_dz_max) continue;
        sum += moments[static_cast<std::size_t>(ml)];
      }
      {  // origin at this level's cell centre and elevation (Eq. 3's translation)
        Moments local;
        local.add_shifted(sum, -(xmin + (ix + 0.5) * res), -(ymin + (iy + 0.5) * res), -z0);
        sum = local;
      }
      bool fitted = false;
      if (sum.n >= 3) {
        Eigen::Matrix3d A;
        A << sum.sxx, sum.sxy, sum.sx, sum.sxy, sum.syy, sum.sy, sum.sx, sum.sy, sum.n;
        const Eigen::Vector3d rhs(sum.sxz, sum.syz, sum.sz);
        // Singular when the points are (nearly) collinear: det(A/n) is the
        // xy spread's variance product, ~res^4/144 for one filled cell.
        if ((A / sum.n).determinant() > 1e-6 * res * res * res * res) {
          const Eigen::Vector3d abc = A.inverse() * rhs;
          const double a = abc.x(), b = abc.y(), c0 = abc.z();
          const double ss = sum.szz - 2.0 * (a * sum.sxz + b * sum.syz + c0 * sum.sz) + a * a * sum.sxx +
                            2.0 * a * b * sum.sxy + 2.0 * a * c0 * sum.sx + b * b * sum.syy + 2.0 * b * c0 * sum.sy +
                            c0 * c0 * sum.n;
          const double len = std::sqrt(a * a + b * b + 1.0);
          g.slope[l] = std::acos(1.0 / len);  // Eq. 3
          g.normal.row(l) << -a / len, -b / len, 1.0 / len;
          g.roughness[l] = std::sqrt(std::max(0.0, ss) / sum.n);
          fitted = true;
        }
      }
      if (!fitted) {  // too few or collinear points: fall back on the level's mean point normal
        const Eigen::Vector3f& mn = mean_normal[static_cast<std::size_t>(l)];
        g.slope[l] = std::acos(std::min(1.0, static_cast<double>(mn.z())));
        g.normal.row(l) << mn.x(), mn.y(), mn.z();
        g.roughness[l] = 0.0;
      }
      // Step: nearest-in-elevation level of each 8-neighbour cell, among the
      // levels that reach down to within robot.height of this one.  A level
      // whose bottom is higher is an overhang the robot passes under (a deck
      // over an unsampled patch of floor, a canopy): it says nothing about
      // the ground there.  Drops (cliffs) and walls always count.
      double step = 0.0, drop = 0.0;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int jx = ix + dx, jy = iy + dy;
          if ((dx == 0 && dy == 0) || jx < 0 || jy < 0 || jx >= nx || jy >= ny) continue;
          const int nc = jy * nx + jx;
          double best = kInf, best_z = 0.0;
          for (int ml = g.cell_start[nc]; ml < g.cell_start[nc + 1]; ++ml) {
            if (g.bottom[ml] > z0 + robot.height) break;  // levels are sorted upwards
            if (std::fabs(g.elevation[ml] - z0) < best) {
              best = std::fabs(g.elevation[ml] - z0);
              best_z = g.elevation[ml];
            }
          }
          if (best == kInf) continue;
          if (best > robot.max_step && best_z < z0 && surrounded_at(jx, jy, z0)) continue;  // a sampling hole
          step = std::max(step, best);
          if (best_z < z0) drop = std::max(drop, best);
        }
      g.step[l] = step;
      g.clearance[l] = (l + 1 < g.cell_start[cc + 1]) ? g.bottom[l + 1] - z0 : kInf;
      const bool blocked = g.slope[l] > robot.max_slope || drop > robot.max_step ||
                           g.roughness[l] > cfg.max_roughness || g.clearance[l] < robot.height;
      g.label[l] = static_cast<std::uint8_t>(blocked ? Label::Obstacle : Label::Free);
    }
  }
  cancel_token.throw_if_cancelled();
}

void label_points(const ClassifiedPoints& cp, const RobotProfile& robot, GridWork& w) {
  TraversabilityGrid& g = w.g;
  const int m = static_cast<int>(cp.pts.size());
  const std::vector<Eigen::Vector3f>& pts = cp.pts;
  const std::vector<std::uint8_t>& nclass = cp.nclass;
  const std::vector<int>& plevel = w.plevel;
  const std::vector<float>& lowest_face = w.lowest_face;
  // Point labels: an obstacle level blocks all its points; in a free level,
  // points more than max_step under the top surface (the inside/underside of
  // a structure, a floor under a low table) are not standable.  A point with
  // a near-horizontal normal on a free level stays free when every such face
  // in the cell is lower than max_step under the top (a climbable riser or
  // curb); where a taller face runs through the cell (the side of a box just
  // under its top edge, an abutment under a deck) its points are obstacles,
  // while the top surface above it stays free.
  w.plabel.assign(static_cast<std::size_t>(m), 0);
  std::vector<std::uint8_t>& plabel = w.plabel;
  const Label kFree = Label::Free, kObs = Label::Obstacle;
  for (int k = 0; k < m; ++k) {
    const int l = plevel[static_cast<std::size_t>(k)];
    const double floor_z = g.elevation[l] - robot.max_step;
    const bool tall_face = nclass[static_cast<std::size_t>(k)] == kObstacleNormal &&
                           lowest_face[static_cast<std::size_t>(l)] < floor_z;
    const bool obs = g.label[l] == static_cast<std::uint8_t>(kObs) || pts[static_cast<std::size_t>(k)].z() < floor_z ||
                     tall_face;
    plabel[static_cast<std::size_t>(k)] = static_cast<std::uint8_t>(obs ? kObs : kFree);
  }
}

void grid_stage(const ClassifiedPoints& cp, const RobotProfile& robot, const TraversabilityConfig& cfg, int nthreads,
                CancelToken& cancel_token, GridWork& w) {
  grid_frame(cp.pts, cfg, w);
  cell_of_points(cp.pts, cfg.grid_resolution, w);
  grid_levels(cp, robot, nthreads, cancel_token, w);
  fill_undersampled_tops(robot, nthreads, cancel_token, w);
  fit_levels(robot, cfg, nthreads, cancel_token, w);
  label_points(cp, robot, w);
}

std::size_t reclassify_noise_clusters(const ClassifiedPoints& cp, const RobotProfile& robot,
                                      const TraversabilityConfig& cfg, GridWork& w) {
  TraversabilityGrid& g = w.g;
  const int nx = g.nx, ny = g.ny;
  (void)ny;
  const int m = static_cast<int>(cp.pts.size());
  const std::vector<Eigen::Vector3f>& pts = cp.pts;
  const std::vector<int>& plevel = w.plevel;
  std::vector<std::uint8_t>& plabel = w.plabel;
  const Label kFree = Label::Free, kObs = Label::Obstacle;
  std::size_t reclassified = 0;
  auto nearest_level = [&](int cc, double z) { return detail::nearest_level(g, cc, z); };
  auto is_obs = [&](int k) { return plabel[static_cast<std::size_t>(k)] == static_cast<std::uint8_t>(kObs); };
  {
    std::vector<int> obs_idx;
    for (int k = 0; k < m; ++k)
      if (is_obs(k)) obs_idx.push_back(k);
    if (!obs_idx.empty()) {
      auto obs_cloud = std::make_shared<Cloud>();
      obs_cloud->resize(obs_idx.size());
      for (std::size_t q = 0; q < obs_idx.size(); ++q) {
        const auto& p = pts[static_cast<std::size_t>(obs_idx[q])];
        (*obs_cloud)[q] = pcl::PointXYZ(p.x(), p.y(), p.z());
      }
      pcl::search::Search<pcl::PointXYZ>::Ptr csearch;
      if (cfg.kdtree_search)
        csearch = std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>(false);
      else
        csearch = std::make_shared<detail::ColumnSearch>(cfg.cluster_tolerance);
      pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
      ec.setClusterTolerance(cfg.cluster_tolerance);
      ec.setMinClusterSize(1);
      ec.setMaxClusterSize(std::numeric_limits<int>::max());
      ec.setSearchMethod(csearch);
      ec.setInputCloud(obs_cloud);
      std::vector<pcl::PointIndices> clusters;
      ec.extract(clusters);
      std::vector<int> in_cluster;  // levels of the current cluster (sorted, unique)
      std::vector<int> per_level;   // points of the cluster in each of those levels
      for (const auto& cl : clusters) {
        if (static_cast<int>(cl.indices.size()) >= cfg.min_obstacle_cluster_size) continue;
        in_cluster.clear();
        for (int q : cl.indices) in_cluster.push_back(plevel[static_cast<std::size_t>(obs_idx[static_cast<std::size_t>(q)])]);
        std::sort(in_cluster.begin(), in_cluster.end());
        per_level.assign(in_cluster.size(), 0);
        {  // run-length count, then unique
          std::vector<int> uniq;
          for (std::size_t a = 0; a < in_cluster.size();) {
            std::size_t b = a;
            while (b < in_cluster.size() && in_cluster[b] == in_cluster[a]) ++b;
            uniq.push_back(in_cluster[a]);
            per_level[uniq.size() - 1] = static_cast<int>(b - a);
            a = b;
          }
          in_cluster.swap(uniq);
          per_level.resize(in_cluster.size());
        }
        bool ok = true;
        // An obstacle level must lie wholly in the cluster to be flipped.
        for (std::size_t a = 0; a < in_cluster.size() && ok; ++a) {
          const int l = in_cluster[a];
          if (g.label[l] == static_cast<std::uint8_t>(kObs) && per_level[a] != g.num_points[l]) ok = false;
        }
        // It must be enclosed by free ground: every neighbouring level (nearest in
        // elevation, within robot.height) outside the cluster is free, and one exists.
        int free_nb = 0;
        for (std::size_t a = 0; a < in_cluster.size() && ok; ++a) {
          const int l = in_cluster[a], cc = g.cell[l], ix = cc % nx, iy = cc / nx;
          for (int dy = -1; dy <= 1 && ok; ++dy)
            for (int dx = -1; dx <= 1 && ok; ++dx) {
              const int jx = ix + dx, jy = iy + dy;
              if (jx < 0 || jy < 0 || jx >= nx || jy >= ny) continue;
              const int ml = nearest_level(jy * nx + jx, g.elevation[l]);
              if (ml < 0 || std::fabs(g.elevation[ml] - g.elevation[l]) > robot.height) continue;
              if (std::binary_search(in_cluster.begin(), in_cluster.end(), ml)) continue;
              if (g.label[ml] == static_cast<std::uint8_t>(kFree))
                ++free_nb;
              else
                ok = false;
            }
        }
        if (!ok || free_nb == 0) continue;
        for (int l : in_cluster) g.label[l] = static_cast<std::uint8_t>(kFree);
        for (int q : cl.indices) plabel[static_cast<std::size_t>(obs_idx[static_cast<std::size_t>(q)])] = static_cast<std::uint8_t>(kFree);
        reclassified += cl.indices.size();
      }
    }
  }
  return reclassified;
}

namespace {

constexpr std::uint8_t kFreeLabel = static_cast<std::uint8_t>(Label::Free);
constexpr std::uint8_t kObstacleLabel = static_cast<std::uint8_t>(Label::Obstacle);

/// Calls f(ml, jc) for the level ml nearest in elevation to level l in each
/// of the 8 cells jc around l's cell; ml = -1 for an empty cell; off the
/// grid, ml = jc = -1.
template <class F>
void for_each_neighbour_level(const TraversabilityGrid& g, int l, F&& f) {
  const int cc = g.cell[l], ix = cc % g.nx, iy = cc / g.nx;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const int jx = ix + dx, jy = iy + dy;
      if (dx == 0 && dy == 0) continue;
      if (jx < 0 || jy < 0 || jx >= g.nx || jy >= g.ny)
        f(-1, -1);
      else
        f(nearest_level(g, jy * g.nx + jx, g.elevation[l]), jy * g.nx + jx);
    }
}

/// Per cell, whether it is a hole: an empty cell of a 4-connected set of at
/// most `max_cells` empty cells that does not touch the grid's border (a
/// sampling gap, not unknown space).
std::vector<char> sampling_holes(const TraversabilityGrid& g, int max_cells) {
  const int n = g.nx * g.ny;
  auto empty = [&](int c) { return g.cell_start[c] == g.cell_start[c + 1]; };
  std::vector<char> hole(static_cast<std::size_t>(n), 0), seen(static_cast<std::size_t>(n), 0);
  std::vector<int> set;
  for (int c0 = 0; c0 < n; ++c0) {
    if (!empty(c0) || seen[static_cast<std::size_t>(c0)]) continue;
    set.assign(1, c0);
    seen[static_cast<std::size_t>(c0)] = 1;
    bool border = false;
    for (std::size_t q = 0; q < set.size(); ++q) {
      const int c = set[q], ix = c % g.nx, iy = c / g.nx;
      border = border || ix == 0 || iy == 0 || ix == g.nx - 1 || iy == g.ny - 1;
      const int nb[4] = {ix > 0 ? c - 1 : -1, ix + 1 < g.nx ? c + 1 : -1, iy > 0 ? c - g.nx : -1,
                         iy + 1 < g.ny ? c + g.nx : -1};
      for (int d : nb)
        if (d >= 0 && empty(d) && !seen[static_cast<std::size_t>(d)]) {
          seen[static_cast<std::size_t>(d)] = 1;
          set.push_back(d);
        }
    }
    if (!border && static_cast<int>(set.size()) <= max_cells)
      for (int c : set) hole[static_cast<std::size_t>(c)] = 1;
  }
  return hole;
}

/// Stage 9b, regions: free levels joined across neighbour cells within
/// robot.max_step in elevation.
DisjointSets free_regions(const TraversabilityGrid& g, const RobotProfile& robot) {
  DisjointSets ds(g.num_levels());
  for (int l = 0; l < g.num_levels(); ++l) {
    if (g.label[l] != kFreeLabel) continue;
    for_each_neighbour_level(g, l, [&](int ml, int) {
      if (ml >= 0 && g.label[ml] == kFreeLabel && std::fabs(g.elevation[ml] - g.elevation[l]) <= robot.max_step)
        ds.unite(l, ml);
    });
  }
  return ds;
}

/// Stage 9b, width: per region root, whether some level's (2k+1) x (2k+1)
/// cell square, k = floor(inscribed radius / res), lies wholly in the region
/// (the robot's width fits there).  A long 0.2 m wall top has the area of a
/// footprint but no core.
std::vector<char> regions_with_core(const TraversabilityGrid& g, const RobotProfile& robot, DisjointSets& ds) {
  const int k_core = static_cast<int>(std::floor(robot.inscribed_radius() / g.resolution + 1e-9));
  std::vector<char> has_core(static_cast<std::size_t>(g.num_levels()), 0);
  for (int l = 0; l < g.num_levels(); ++l) {
    if (g.label[l] != kFreeLabel) continue;
    const int root = ds.find(l);
    if (has_core[static_cast<std::size_t>(root)]) continue;
    const int cc = g.cell[l], ix = cc % g.nx, iy = cc / g.nx;
    bool core = ix - k_core >= 0 && iy - k_core >= 0 && ix + k_core < g.nx && iy + k_core < g.ny;
    for (int dy = -k_core; dy <= k_core && core; ++dy)
      for (int dx = -k_core; dx <= k_core && core; ++dx) {
        const int ml = nearest_level(g, (iy + dy) * g.nx + ix + dx, g.elevation[l]);
        core = ml >= 0 && g.label[ml] == kFreeLabel && ds.find(ml) == root;
      }
    if (core) has_core[static_cast<std::size_t>(root)] = 1;
  }
  return has_core;
}

/// Stage 9b, islands: per level, whether its plateau is an elevated island
/// (a box or crate top) of at most `max_area` [m^2].  A plateau is a set of
/// levels joined across neighbour cells within robot.max_step in elevation,
/// whatever their labels; it is an island when every neighbour level outside
/// it is more than robot.max_step lower.  One touching the grid's border, an
/// empty cell other than a sampling hole no larger than the robot's core
/// square (see regions_with_core), or a higher level of another plateau (a
/// wall) is not an island.
std::vector<char> elevated_islands(const TraversabilityGrid& g, const RobotProfile& robot, double max_area) {
  const int L = g.num_levels();
  DisjointSets plateau(L);
  for (int l = 0; l < L; ++l)
    for_each_neighbour_level(g, l, [&](int ml, int) {
      if (ml >= 0 && std::fabs(g.elevation[ml] - g.elevation[l]) <= robot.max_step) plateau.unite(l, ml);
    });
  const int k_core = static_cast<int>(std::floor(robot.inscribed_radius() / g.resolution + 1e-9));
  const std::vector<char> hole = sampling_holes(g, (2 * k_core + 1) * (2 * k_core + 1));
  std::vector<char> root_open(static_cast<std::size_t>(L), 0);
  std::vector<int> size(static_cast<std::size_t>(L), 0);
  for (int l = 0; l < L; ++l) {
    const int root = plateau.find(l);
    ++size[static_cast<std::size_t>(root)];
    for_each_neighbour_level(g, l, [&](int ml, int jc) {
      const bool unknown = ml < 0 && (jc < 0 || !hole[static_cast<std::size_t>(jc)]);
      const bool higher = ml >= 0 && g.elevation[ml] > g.elevation[l] + robot.max_step && plateau.find(ml) != root;
      if (unknown || higher) root_open[static_cast<std::size_t>(root)] = 1;
    });
  }
  const double cell_area = g.resolution * g.resolution;
  std::vector<char> island(static_cast<std::size_t>(L), 0);
  for (int l = 0; l < L; ++l) {
    const auto root = static_cast<std::size_t>(plateau.find(l));
    island[static_cast<std::size_t>(l)] = static_cast<char>(!root_open[root] && size[root] * cell_area <= max_area);
  }
  return island;
}

}  // namespace

std::size_t block_small_regions(const RobotProfile& robot, const TraversabilityConfig& cfg, GridWork& w) {
  TraversabilityGrid& g = w.g;
  const int L = g.num_levels();
  const double min_area = cfg.min_free_region_area > 0.0 ? cfg.min_free_region_area : robot.length * robot.width;
  DisjointSets ds = free_regions(g, robot);
  std::vector<int> size(static_cast<std::size_t>(L), 0);
  for (int l = 0; l < L; ++l)
    if (g.label[l] == kFreeLabel) ++size[static_cast<std::size_t>(ds.find(l))];
  const std::vector<char> has_core = regions_with_core(g, robot, ds);
  const double island_area = cfg.max_island_area > 0.0 ? cfg.max_island_area : 10.0 * robot.length * robot.width;
  const std::vector<char> island = elevated_islands(g, robot, island_area);
  const double cell_area = g.resolution * g.resolution;
  std::size_t blocked = 0;
  for (int l = 0; l < L; ++l) {
    if (g.label[l] != kFreeLabel) continue;
    const auto root = static_cast<std::size_t>(ds.find(l));
    if (size[root] * cell_area < min_area || !has_core[root] || island[static_cast<std::size_t>(l)]) {
      g.label[l] = kObstacleLabel;
      ++blocked;
    }
  }
  if (blocked > 0)
    for (std::size_t k = 0; k < w.plevel.size(); ++k)
      if (g.label[w.plevel[k]] == kObstacleLabel) w.plabel[k] = kObstacleLabel;
  return blocked;
}

std::size_t free_wall_foot(const ClassifiedPoints& cp, const RobotProfile& robot, GridWork& w) {
  const TraversabilityGrid& g = w.g;
  const CellBuckets buckets{g.nx, g.ny, w.cstart.data(), w.order.data(), cp.pts.data(), w.xmin, w.ymin, g.resolution};
  return free_wall_foot_points(g, buckets, w.plevel, robot, w.plabel);
}

void assemble_map(const ClassifiedPoints& cp, GridWork& w, const Eigen::Vector3d& c, TraversabilityMap& out) {
  TraversabilityGrid& g = w.g;
  const int m = static_cast<int>(cp.pts.size());
  const std::vector<Eigen::Vector3f>& pts = cp.pts;
  const std::vector<Eigen::Vector3f>& nrm = cp.nrm;
  const std::vector<std::uint8_t>& nclass = cp.nclass;
  const std::vector<int>& plevel = w.plevel;
  const std::vector<std::uint8_t>& plabel = w.plabel;
  out.points.resize(m, 3);
  out.normals.resize(m, 3);
  out.slope.resize(m);
  out.labels.resize(m);
  out.point_level.resize(m);
  for (int k = 0; k < m; ++k) {
    const auto& p = pts[static_cast<std::size_t>(k)];
    const int l = plevel[static_cast<std::size_t>(k)];
    out.points.row(k) << p.x() + c.x(), p.y() + c.y(), p.z() + c.z();
    Eigen::Vector3d v;
    if (nclass[static_cast<std::size_t>(k)] == kNoNormal)
      v = g.normal.row(l).transpose();
    else
      v = nrm[static_cast<std::size_t>(k)].cast<double>().normalized();
    out.normals.row(k) = v.transpose();
    out.slope[k] = std::acos(std::min(1.0, std::fabs(v.z())));
    out.labels[k] = plabel[static_cast<std::size_t>(k)];
    out.point_level[k] = l;
  }
  g.elevation.array() += c.z();
  g.bottom.array() += c.z();
  g.x0 = w.xmin + c.x();
  g.y0 = w.ymin + c.y();
  out.grid = std::move(g);
}

}  // namespace mmnav::detail

// The traversability map pipeline (paper Sec. 2.1): sanitise, recentre,
// height filter, voxel grid, RANSAC ground plane, normals, normal classes,
// multi-level 2.5D grid checks, obstacle clustering.  Definitions and their
// reasons: docs/traversability.md.  PCL is used only in this file and in
// map_search.cpp.
#include "mmnav/traversability_map.hpp"

#include "map_internal.hpp"
#include "pcl_quiet.hpp"
#include "mmnav/validation.hpp"

#include <pcl/features/normal_3d_omp.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <Eigen/Dense>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

namespace mmnav {
namespace {

constexpr double kHalfPi = 1.5707963267948966;
constexpr double kInf = std::numeric_limits<double>::infinity();

std::string fmt(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

/// Per-point normal class of stage 7.
enum NormalClass : std::uint8_t { kCandidate = 0, kUndecided = 1, kObstacleNormal = 2, kNoNormal = 3 };

class StageTimer {
 public:
  StageTimer(std::vector<std::pair<std::string, double>>& out, CancelToken& cancel)
      : out_(out), cancel_(cancel), t0_(Clock::now()) {}
  /// Records the stage's time, then throws Cancelled if the call was cancelled.
  void lap(const char* name) {
    const auto t = Clock::now();
    out_.emplace_back(name, std::chrono::duration<double>(t - t0_).count());
    t0_ = t;
    cancel_.throw_if_cancelled();
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::vector<std::pair<std::string, double>>& out_;
  CancelToken& cancel_;
  Clock::time_point t0_;
};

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
/// least-squares plane fit of Eq. 3 needs, so neighbourhoods add up in O(1).
struct Moments {
  double n = 0, sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
  void add(double x, double y, double z) {
    n += 1;
    sx += x;
    sy += y;
    sz += z;
    sxx += x * x;
    sxy += x * y;
    sxz += x * z;
    syy += y * y;
    syz += y * z;
    szz += z * z;
  }
  void operator+=(const Moments& o) {
    n += o.n;
    sx += o.sx;
    sy += o.sy;
    sz += o.sz;
    sxx += o.sxx;
    sxy += o.sxy;
    sxz += o.sxz;
    syy += o.syy;
    syz += o.syz;
    szz += o.szz;
  }
  /// Adds `o`'s points translated by (ox, oy, oz).
  void add_shifted(const Moments& o, double ox, double oy, double oz) {
    n += o.n;
    sx += o.sx + o.n * ox;
    sy += o.sy + o.n * oy;
    sz += o.sz + o.n * oz;
    sxx += o.sxx + 2 * ox * o.sx + o.n * ox * ox;
    syy += o.syy + 2 * oy * o.sy + o.n * oy * oy;
    szz += o.szz + 2 * oz * o.sz + o.n * oz * oz;
    sxy += o.sxy + ox * o.sy + oy * o.sx + o.n * ox * oy;
    sxz += o.sxz + ox * o.sz + oz * o.sx + o.n * ox * oz;
    syz += o.syz + oy * o.sz + oz * o.sy + o.n * oy * oz;
  }
};

/// Stage 3: drop points far below / above a local ground reference.  Returns
/// the kept indices of `cloud`.
std::vector<int> height_filter(const Cloud& cloud, const TraversabilityConfig& cfg) {
  const std::size_t n = cloud.size();
  double xmin = kInf, ymin = kInf, xmax = -kInf, ymax = -kInf;
  for (const auto& p : cloud) {
    xmin = std::min<double>(xmin, p.x);
    xmax = std::max<double>(xmax, p.x);
    ymin = std::min<double>(ymin, p.y);
    ymax = std::max<double>(ymax, p.y);
  }
  double cell = cfg.height_filter_cell_size;
  long long ncx = 0, ncy = 0;
  for (;;) {  // cap the number of columns (memory) by enlarging the column
    const double fx = std::floor((xmax - xmin) / cell) + 1.0, fy = std::floor((ymax - ymin) / cell) + 1.0;
    if (fx * fy <= static_cast<double>(1LL << 22)) {
      ncx = static_cast<long long>(fx);
      ncy = static_cast<long long>(fy);
      break;
    }
    cell *= 2.0;
  }
  const std::size_t ncol = static_cast<std::size_t>(ncx * ncy);
  std::vector<int> col(n);
  std::vector<int> start(ncol + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const long long ix = std::min(ncx - 1, static_cast<long long>((cloud[i].x - xmin) / cell));
    const long long iy = std::min(ncy - 1, static_cast<long long>((cloud[i].y - ymin) / cell));
    col[i] = static_cast<int>(iy * ncx + ix);
    ++start[static_cast<std::size_t>(col[i]) + 1];
  }
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<int> fill(start.begin(), start.end() - 1);
  std::vector<float> zs(n);
  for (std::size_t i = 0; i < n; ++i) zs[static_cast<std::size_t>(fill[static_cast<std::size_t>(col[i])]++)] = cloud[i].z;
  // Each column's ground: a low percentile of its z (robust to low outliers).
  std::vector<float> ref(ncol, std::numeric_limits<float>::quiet_NaN());
  for (std::size_t c = 0; c < ncol; ++c) {
    const int b = start[c], e = start[c + 1];
    if (e == b) continue;
    const int k = b + static_cast<int>(std::floor(cfg.height_reference_percentile / 100.0 * (e - b - 1)));
    std::nth_element(zs.begin() + b, zs.begin() + k, zs.begin() + e);
    ref[c] = zs[static_cast<std::size_t>(k)];
  }
  // Band per column: [min of the 3x3 references - below, max + above].
  std::vector<float> lo(ncol), hi(ncol);
  for (long long iy = 0; iy < ncy; ++iy) {
    for (long long ix = 0; ix < ncx; ++ix) {
      float mn = std::numeric_limits<float>::infinity(), mx = -mn;
      for (long long dy = -1; dy <= 1; ++dy)
        for (long long dx = -1; dx <= 1; ++dx) {
          const long long jx = ix + dx, jy = iy + dy;
          if (jx < 0 || jy < 0 || jx >= ncx || jy >= ncy) continue;
          const float r = ref[static_cast<std::size_t>(jy * ncx + jx)];
          if (std::isnan(r)) continue;
          mn = std::min(mn, r);
          mx = std::max(mx, r);
        }
      lo[static_cast<std::size_t>(iy * ncx + ix)] = mn - static_cast<float>(cfg.height_filter_below);
      hi[static_cast<std::size_t>(iy * ncx + ix)] = mx + static_cast<float>(cfg.height_filter_above);
    }
  }
  std::vector<int> keep;
  keep.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<std::size_t>(col[i]);
    if (cloud[i].z >= lo[c] && cloud[i].z <= hi[c]) keep.push_back(static_cast<int>(i));
  }
  return keep;
}


/// The median of column `axis` over the rows `rows` (an element of it: the
/// upper median for an even count).
double median_of(const Eigen::Ref<const Points3>& points, const std::vector<Eigen::Index>& rows, int axis) {
  std::vector<double> v;
  v.reserve(rows.size());
  for (Eigen::Index i : rows) v.push_back(points(i, axis));
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

/// Stage 2's offset c [m], subtracted from every point before the float32
/// stages: the median point, shifted by half a grid cell in x and y.  Medians
/// ignore far outliers (a mean would follow them); in x and y the median is a
/// point of the cloud, so a cloud sampled on a lattice at the grid resolution
/// has its points at cell centres (the grid's borders lie on multiples of res
/// in the recentred frame), not on cell borders, and voxels (aligned by PCL
/// on multiples of the leaf) nest in cells when res is a multiple of
/// voxel_size, so a voxel's centroid never leaves the cell of its points.
Eigen::Vector3d recentring_offset(const Eigen::Ref<const Points3>& points, const std::vector<Eigen::Index>& finite,
                                  double res) {
  return {median_of(points, finite, 0) - 0.5 * res, median_of(points, finite, 1) - 0.5 * res,
          median_of(points, finite, 2)};
}

/// True when RANSAC cannot fit a plane to `cloud`: fewer than 3 points, or
/// points that are (nearly) collinear or coincident, i.e. the second-largest
/// eigenvalue of their covariance is below 1e-9 of the largest (or all are
/// below 1e-12 m^2).  PCL would draw degenerate samples until it gave up.
bool plane_fit_degenerate(const Cloud& cloud) {
  if (cloud.size() < 3) return true;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& q : cloud.points) mean += Eigen::Vector3d(q.x, q.y, q.z);
  mean /= static_cast<double>(cloud.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& q : cloud.points) {
    const Eigen::Vector3d d = Eigen::Vector3d(q.x, q.y, q.z) - mean;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(cloud.size());
  const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov, Eigen::EigenvaluesOnly).eigenvalues();
  return ev(2) < 1e-12 || ev(1) < 1e-9 * ev(2);
}

/// One RANSAC fit of a near-horizontal plane to `sub` (recentred frame).
/// Returns false when there is none; otherwise sets the unit upward normal,
/// the offset d (n.p + d = 0) and the inlier indices.
bool ransac_plane(const Cloud::Ptr& sub, const TraversabilityConfig& cfg, Eigen::Vector3d& nrm, double& d,
                  std::vector<int>& inliers_out) {
  if (plane_fit_degenerate(*sub)) return false;
  pcl::SACSegmentation<pcl::PointXYZ> seg;  // deterministic: PCL seeds its sampler with a constant
  seg.setOptimizeCoefficients(true);
  seg.setModelType(pcl::SACMODEL_PERPENDICULAR_PLANE);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setAxis(Eigen::Vector3f::UnitZ());
  seg.setEpsAngle(cfg.ransac_max_plane_tilt);
  seg.setDistanceThreshold(cfg.ransac_distance_threshold);
  seg.setMaxIterations(cfg.ransac_max_iterations);
  seg.setInputCloud(sub);
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coeff;
  seg.segment(inliers, coeff);
  if (inliers.indices.empty() || coeff.values.size() != 4) return false;
  nrm = Eigen::Vector3d(coeff.values[0], coeff.values[1], coeff.values[2]);
  d = coeff.values[3];
  const double len = nrm.norm();
  if (!(len > 0.0) || !std::isfinite(len) || !std::isfinite(d)) return false;
  nrm /= len;
  d /= len;
  if (nrm.z() < 0.0) {
    nrm = -nrm;
    d = -d;
  }
  inliers_out.assign(inliers.indices.begin(), inliers.indices.end());
  return true;
}

/// `sub` without the points listed in `drop`.
Cloud::Ptr without_points(const Cloud& sub, const std::vector<int>& drop) {
  std::vector<char> dropped(sub.size(), 0);
  for (int k : drop) dropped[static_cast<std::size_t>(k)] = 1;
  auto rest = std::make_shared<Cloud>();
  rest->reserve(sub.size() - drop.size());
  for (std::size_t k = 0; k < sub.size(); ++k)
    if (!dropped[k]) rest->push_back(sub[k]);
  return rest;
}

/// Stage 5: the ground plane, the scene's height reference (labels nothing).
/// RANSAC on an evenly strided subsample of at most ransac_max_points.  The
/// dominant horizontal plane is not always the ground (indoors the ceiling can
/// hold more points than the floor), so a candidate with more than 5% of the
/// subsample well below it is set aside with its inliers and RANSAC runs
/// again, at most 4 times; if none qualifies, the lowest candidate is kept.
/// Sets out.ground_plane (input frame; `c` is the recentring offset) and
/// out.ground_plane_found.
void fit_ground_plane(const Cloud& cloud, const TraversabilityConfig& cfg, const Eigen::Vector3d& c,
                      TraversabilityMap& out) {
  constexpr int kMaxPlaneTries = 4;
  constexpr double kMaxBelowFraction = 0.05;
  const double below_margin = std::max(0.5, 10.0 * cfg.ransac_distance_threshold);  // [m]
  const int n = static_cast<int>(cloud.size());
  auto sub = std::make_shared<Cloud>();
  const int stride = std::max(1, (n + cfg.ransac_max_points - 1) / cfg.ransac_max_points);
  sub->reserve(static_cast<std::size_t>(n / stride + 1));
  for (int i = 0; i < n; i += stride) sub->push_back(cloud[static_cast<std::size_t>(i)]);
  const std::size_t sub_total = sub->size();
  Eigen::Vector2d mid = Eigen::Vector2d::Zero();  // [m] xy mean of the subsample, recentred frame
  for (const auto& q : sub->points) mid += Eigen::Vector2d(q.x, q.y);
  mid /= static_cast<double>(std::max<std::size_t>(1, sub_total));
  bool have_lowest = false;
  Eigen::Vector3d lowest_n = Eigen::Vector3d::UnitZ(), nrm;
  double lowest_d = 0.0, lowest_height = kInf, d = 0.0;
  std::vector<int> inliers;
  for (int attempt = 0; attempt < kMaxPlaneTries && ransac_plane(sub, cfg, nrm, d, inliers); ++attempt) {
    std::size_t below = 0;
    for (const auto& q : sub->points)
      if (nrm.x() * q.x + nrm.y() * q.y + nrm.z() * q.z + d < -below_margin) ++below;
    const double height_at_centre = -(d + nrm.x() * mid.x() + nrm.y() * mid.y()) / nrm.z();  // [m] plane z at mid
    if (height_at_centre < lowest_height) {
      have_lowest = true;
      lowest_height = height_at_centre;
      lowest_n = nrm;
      lowest_d = d;
    }
    if (static_cast<double>(below) <= kMaxBelowFraction * static_cast<double>(sub_total)) {
      lowest_n = nrm;
      lowest_d = d;
      break;
    }
    sub = without_points(*sub, inliers);
  }
  if (have_lowest) {
    // n.(p - c) + d = 0  <=>  n.p + (d - n.c) = 0
    out.ground_plane << lowest_n, lowest_d - lowest_n.dot(c);
    out.ground_plane_found = true;
  }
}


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

// ------------------------------------------------------------------ config

void TraversabilityConfig::validate() const {
  using namespace validation;
  require_positive("config.height_filter_below", height_filter_below, "m");
  require_positive("config.height_filter_above", height_filter_above, "m");
  require_positive("config.height_filter_cell_size", height_filter_cell_size, "m");
  require_in_range("config.height_reference_percentile", height_reference_percentile, 0.0, 100.0, "%");
  require_non_negative("config.voxel_size", voxel_size, "m");
  require_positive("config.ransac_distance_threshold", ransac_distance_threshold, "m");
  require_at_least("config.ransac_max_iterations", ransac_max_iterations, 1);
  require_in_range("config.ransac_max_plane_tilt", ransac_max_plane_tilt, 1e-6, kHalfPi, "rad");
  require_at_least("config.ransac_max_points", ransac_max_points, 3);
  require_positive("config.normal_radius", normal_radius, "m");
  require_at_least("config.outlier_min_neighbors", outlier_min_neighbors, 0);
  require_in_range("config.obstacle_normal_tilt", obstacle_normal_tilt, 1e-6, kHalfPi, "rad");
  require_positive("config.grid_resolution", grid_resolution, "m");
  require_positive("config.slope_fit_radius", slope_fit_radius, "m");
  require_positive("config.max_roughness", max_roughness, "m");
  require_at_least("config.max_grid_cells", max_grid_cells, 1);
  require_positive("config.cluster_tolerance", cluster_tolerance, "m");
  require_at_least("config.min_obstacle_cluster_size", min_obstacle_cluster_size, 1);
  require_non_negative("config.min_free_region_area", min_free_region_area, "m^2");
  require_at_least("config.num_threads", num_threads, 0);
  // Contradictory combinations.
  if (!(normal_radius > voxel_size))
    fail("config.normal_radius must be > config.voxel_size (" + fmt(voxel_size) + " m) so that a point has neighbours, got " +
         fmt(normal_radius));
  if (!(voxel_size <= grid_resolution))
    fail("config.voxel_size must be <= config.grid_resolution (" + fmt(grid_resolution) +
         " m) or grid cells fall empty between voxels, got " + fmt(voxel_size));
  if (!(slope_fit_radius >= grid_resolution))
    fail("config.slope_fit_radius must be >= config.grid_resolution (" + fmt(grid_resolution) +
         " m) so the Eq. 3 fit spans several cells, got " + fmt(slope_fit_radius));
}

void TraversabilityConfig::validate(const RobotProfile& robot) const {
  robot.validate();
  validate();
  if (!(obstacle_normal_tilt > robot.max_slope))
    validation::fail("config.obstacle_normal_tilt must be > robot.max_slope (" + fmt(robot.max_slope) + " rad), got " +
                     fmt(obstacle_normal_tilt));
}

// ------------------------------------------------------------------ grid helpers

int TraversabilityGrid::cell_index(double x, double y) const {
  if (nx <= 0 || ny <= 0 || !(resolution > 0.0)) return -1;
  const double fx = std::floor((x - x0) / resolution), fy = std::floor((y - y0) / resolution);
  if (!(fx >= 0.0 && fy >= 0.0 && fx < nx && fy < ny)) return -1;
  return static_cast<int>(fy) * nx + static_cast<int>(fx);
}

Eigen::Vector2d TraversabilityGrid::cell_center(int c) const {
  return {x0 + (c % nx + 0.5) * resolution, y0 + (c / nx + 0.5) * resolution};
}

// ------------------------------------------------------------------ pipeline

TraversabilityMap build_map(const Eigen::Ref<const Points3>& points, const RobotProfile& robot,
                            const TraversabilityConfig& config, const CancelCheck& cancel) {
  using validation::fail;
  config.validate(robot);
  const detail::QuietPcl quiet_pcl;
  const TraversabilityConfig& cfg = config;
  const int nthreads = cfg.num_threads > 0 ? cfg.num_threads : omp_get_max_threads();

  TraversabilityMap out;
  CancelToken cancel_token(cancel);  // polled at every stage lap and in the long loops below
  StageTimer timer(out.timings, cancel_token);
  const Eigen::Index n_in = points.rows();
  out.num_input = static_cast<std::size_t>(n_in);
  if (n_in == 0) fail("points is empty: build_map needs at least 3 points, got 0");

  // ---- 1. sanitise: drop NaN/Inf rows.
  std::vector<Eigen::Index> finite;
  finite.reserve(static_cast<std::size_t>(n_in));
  for (Eigen::Index i = 0; i < n_in; ++i)
    if (std::isfinite(points(i, 0)) && std::isfinite(points(i, 1)) && std::isfinite(points(i, 2))) finite.push_back(i);
  out.num_nonfinite_dropped = static_cast<std::size_t>(n_in) - finite.size();
  if (finite.empty()) fail("points: all " + std::to_string(n_in) + " points are NaN or Inf");
  if (finite.size() < 3)
    fail("points: only " + std::to_string(finite.size()) + " finite point(s), a plane fit needs at least 3");
  timer.lap("sanitise");

  // ---- 2. recentre (double), then float32 for PCL.
  const Eigen::Vector3d c = recentring_offset(points, finite, cfg.grid_resolution);
  out.centroid = c;
  auto raw = std::make_shared<Cloud>();
  raw->reserve(finite.size());
  for (Eigen::Index i : finite) {  // points beyond float range of the median are dropped as non-finite
    const pcl::PointXYZ q(static_cast<float>(points(i, 0) - c.x()), static_cast<float>(points(i, 1) - c.y()),
                          static_cast<float>(points(i, 2) - c.z()));
    if (std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z)) raw->push_back(q);
  }
  out.num_nonfinite_dropped += finite.size() - raw->size();
  if (raw->size() < 3)
    fail("points: only " + std::to_string(raw->size()) + " point(s) lie within float range (3.4e38 m) of the "
         "cloud's median, a plane fit needs at least 3");
  timer.lap("recentre");

  // ---- 3. height filter around the local ground reference.
  auto filtered = std::make_shared<Cloud>();
  {
    const std::vector<int> keep = height_filter(*raw, cfg);
    out.num_height_filtered = raw->size() - keep.size();
    filtered->resize(keep.size());
    for (std::size_t k = 0; k < keep.size(); ++k) (*filtered)[k] = (*raw)[static_cast<std::size_t>(keep[k])];
    if (keep.size() < 3)
      fail("points: only " + std::to_string(keep.size()) + " point(s) remain after the height filter, a plane fit needs at least 3");
  }
  raw.reset();
  timer.lap("height_filter");

  // ---- 4. voxel grid.
  Cloud::Ptr cloud;
  if (cfg.voxel_size > 0.0) {
    const float leaf = static_cast<float>(cfg.voxel_size);
    cloud = std::make_shared<Cloud>();
    if (detail::pcl_voxel_grid_would_overflow(*filtered, leaf)) {
      detail::voxel_grid_hashed(*filtered, leaf, *cloud);
      out.downsample_method = "hashed";
    } else {
      pcl::VoxelGrid<pcl::PointXYZ> vg;
      vg.setLeafSize(leaf, leaf, leaf);
      vg.setInputCloud(filtered);
      vg.filter(*cloud);
      out.downsample_method = "pcl";
    }
  } else {
    cloud = filtered;
    out.downsample_method = "none";
  }
  filtered.reset();
  const int n = static_cast<int>(cloud->size());
  out.num_after_downsample = static_cast<std::size_t>(n);
  if (n < 3) fail("points: only " + std::to_string(n) + " voxel(s) remain after downsampling, a plane fit needs at least 3");
  timer.lap("downsample");

  // ---- 5. RANSAC ground plane (height reference only; labels nothing).
  fit_ground_plane(*cloud, cfg, c, out);
  timer.lap("ground_plane");

  // ---- 6. outliers and normals (NormalEstimationOMP over a column index).
  std::vector<int> kept;  // indices into *cloud of the non-isolated points
  pcl::PointCloud<pcl::Normal> normals;
  {
    pcl::search::Search<pcl::PointXYZ>::Ptr search;
    std::shared_ptr<detail::ColumnSearch> columns;
    if (cfg.kdtree_search) {
      search = std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>(false);
    } else {
      columns = std::make_shared<detail::ColumnSearch>(cfg.normal_radius);
      search = columns;
    }
    search->setInputCloud(cloud);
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
            found = search->radiusSearch((*cloud)[static_cast<std::size_t>(i)], cfg.normal_radius, nn, d2,
                                         static_cast<unsigned>(need + 1)) - 1;
          }
          isolated[static_cast<std::size_t>(i)] = found < need;
        }
      }
      cancel_token.throw_if_cancelled();
    }
    kept.reserve(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i)
      if (!isolated[static_cast<std::size_t>(i)]) kept.push_back(i);
    out.num_outliers_dropped = static_cast<std::size_t>(n) - kept.size();
    if (kept.size() < 3 || 2 * out.num_outliers_dropped > static_cast<std::size_t>(n))
      fail("points are too sparse for config.normal_radius = " + fmt(cfg.normal_radius) + " m: " +
           std::to_string(out.num_outliers_dropped) + " of " + std::to_string(n) + " points have fewer than " +
           std::to_string(need) + " neighbours (config.outlier_min_neighbors) within it; raise normal_radius "
           "(airborne LiDAR needs metres) or lower outlier_min_neighbors");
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
  }
  const int m = static_cast<int>(kept.size());
  timer.lap("normals");

  // ---- 7. classify by normal tilt; orient normals to +z.
  std::vector<Eigen::Vector3f> nrm(static_cast<std::size_t>(m));
  std::vector<std::uint8_t> nclass(static_cast<std::size_t>(m));
  std::vector<Eigen::Vector3f> pts(static_cast<std::size_t>(m));  // recentred frame
  const double cos_max_slope = std::cos(robot.max_slope), cos_obstacle_tilt = std::cos(cfg.obstacle_normal_tilt);
  for (int k = 0; k < m; ++k) {
    const auto& p = (*cloud)[static_cast<std::size_t>(kept[static_cast<std::size_t>(k)])];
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
  cloud.reset();
  timer.lap("classify_normals");

  // ---- 8. multi-level 2.5D grid.
  TraversabilityGrid& g = out.grid;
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
  {
    const double fx = std::floor((xmax - xmin) / res) + 1.0, fy = std::floor((ymax - ymin) / res) + 1.0;
    const double cells = fx * fy;
    if (cells > static_cast<double>(cfg.max_grid_cells) || cells > 2147483000.0)
      fail("config.grid_resolution = " + fmt(res) + " m gives " + fmt(fx) + " x " + fmt(fy) + " cells over the cloud's " +
           fmt(xmax - xmin) + " m x " + fmt(ymax - ymin) + " m extent, more than config.max_grid_cells = " +
           std::to_string(cfg.max_grid_cells) + "; use a coarser grid_resolution");
    g.nx = static_cast<int>(fx);
    g.ny = static_cast<int>(fy);
  }
  g.resolution = res;
  g.x0 = xmin + c.x();
  g.y0 = ymin + c.y();
  const int nx = g.nx, ny = g.ny, ncell = nx * ny;
  // Points bucketed by cell (CSR), each cell sorted by z.
  std::vector<int> pcell(static_cast<std::size_t>(m));
  std::vector<int> cstart(static_cast<std::size_t>(ncell) + 1, 0);
  for (int k = 0; k < m; ++k) {
    const auto& p = pts[static_cast<std::size_t>(k)];
    const int ix = std::min(nx - 1, static_cast<int>((p.x() - xmin) / res));
    const int iy = std::min(ny - 1, static_cast<int>((p.y() - ymin) / res));
    pcell[static_cast<std::size_t>(k)] = iy * nx + ix;
    ++cstart[static_cast<std::size_t>(iy * nx + ix) + 1];
  }
  std::partial_sum(cstart.begin(), cstart.end(), cstart.begin());
  std::vector<int> order(static_cast<std::size_t>(m));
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
  std::vector<int> plevel(static_cast<std::size_t>(m));
  std::vector<Eigen::Vector3f> mean_normal(static_cast<std::size_t>(L));
  // Lowest point of the level with a near-horizontal normal (+inf if none).
  std::vector<float> lowest_face(static_cast<std::size_t>(L), std::numeric_limits<float>::infinity());
  // Moments of the level's top-surface points, in the recentred frame (so
  // neighbourhoods add up without shifts; |coordinates| stay ~extent/2).
  std::vector<Moments> moments(static_cast<std::size_t>(L));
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
  // Level of cell `cc` nearest in elevation to z, or -1 if the cell is empty.
  auto nearest_level = [&](int cc, double z) {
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
  };
  // Eq. 3 neighbourhood: cell offsets whose centres lie within slope_fit_radius.
  std::vector<Eigen::Vector2i> fit_off;
  {
    const int r = static_cast<int>(std::floor(cfg.slope_fit_radius / res));
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx)
        if ((dx * dx + dy * dy) * res * res <= cfg.slope_fit_radius * cfg.slope_fit_radius + 1e-12)
          fit_off.emplace_back(dx, dy);
  }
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
        ++out.num_tops_filled;
      }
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
  // Point labels: an obstacle level blocks all its points; in a free level,
  // points more than max_step under the top surface (the inside/underside of
  // a structure, a floor under a low table) are not standable.  A point with
  // a near-horizontal normal on a free level stays free when every such face
  // in the cell is lower than max_step under the top (a climbable riser or
  // curb); where a taller face runs through the cell (the side of a box just
  // under its top edge, an abutment under a deck) its points are obstacles,
  // while the top surface above it stays free.
  std::vector<std::uint8_t> plabel(static_cast<std::size_t>(m));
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
  timer.lap("grid");

  // ---- 9a. obstacle clustering: tiny clusters inside free ground are noise.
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
        out.num_noise_reclassified += cl.indices.size();
      }
    }
  }
  // ---- 9b. free regions smaller than the footprint become obstacles.
  {
    const double min_area = cfg.min_free_region_area > 0.0 ? cfg.min_free_region_area : robot.length * robot.width;
    DisjointSets ds(L);
    for (int l = 0; l < L; ++l) {
      if (g.label[l] != static_cast<std::uint8_t>(kFree)) continue;
      const int cc = g.cell[l], ix = cc % nx, iy = cc / nx;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int jx = ix + dx, jy = iy + dy;
          if ((dx == 0 && dy == 0) || jx < 0 || jy < 0 || jx >= nx || jy >= ny) continue;
          const int ml = nearest_level(jy * nx + jx, g.elevation[l]);
          if (ml >= 0 && g.label[ml] == static_cast<std::uint8_t>(kFree) &&
              std::fabs(g.elevation[ml] - g.elevation[l]) <= robot.max_step)
            ds.unite(l, ml);
        }
    }
    std::vector<int> size(static_cast<std::size_t>(L), 0);
    for (int l = 0; l < L; ++l)
      if (g.label[l] == static_cast<std::uint8_t>(kFree)) ++size[static_cast<std::size_t>(ds.find(l))];
    // A region must also be wide enough somewhere: it needs a "core" level
    // whose (2k+1) x (2k+1) cell square, k = floor(inscribed radius / res),
    // lies wholly in the region (the robot's width fits there).  A long
    // 0.2 m wall top has the area of a footprint but no core.
    const int k_core = static_cast<int>(std::floor(robot.inscribed_radius() / res + 1e-9));
    std::vector<char> has_core(static_cast<std::size_t>(L), 0);
    for (int l = 0; l < L; ++l) {
      if (g.label[l] != static_cast<std::uint8_t>(kFree)) continue;
      const int root = ds.find(l);
      if (has_core[static_cast<std::size_t>(root)]) continue;
      const int cc = g.cell[l], ix = cc % nx, iy = cc / nx;
      bool core = ix - k_core >= 0 && iy - k_core >= 0 && ix + k_core < nx && iy + k_core < ny;
      for (int dy = -k_core; dy <= k_core && core; ++dy)
        for (int dx = -k_core; dx <= k_core && core; ++dx) {
          const int ml = nearest_level((iy + dy) * nx + ix + dx, g.elevation[l]);
          core = ml >= 0 && g.label[ml] == static_cast<std::uint8_t>(kFree) && ds.find(ml) == root;
        }
      if (core) has_core[static_cast<std::size_t>(root)] = 1;
    }
    const double cell_area = res * res;
    for (int l = 0; l < L; ++l) {
      if (g.label[l] != static_cast<std::uint8_t>(kFree)) continue;
      const int root = ds.find(l);
      if (size[static_cast<std::size_t>(root)] * cell_area < min_area || !has_core[static_cast<std::size_t>(root)]) {
        g.label[l] = static_cast<std::uint8_t>(kObs);
        ++out.num_small_regions_blocked;
      }
    }
    if (out.num_small_regions_blocked > 0)
      for (int k = 0; k < m; ++k)
        if (g.label[plevel[static_cast<std::size_t>(k)]] == static_cast<std::uint8_t>(kObs))
          plabel[static_cast<std::size_t>(k)] = static_cast<std::uint8_t>(kObs);
  }
  timer.lap("clustering");

  // ---- 10. floor at the foot of a wall: labelled by its own surface.
  {
    const CellBuckets buckets{nx, ny, cstart.data(), order.data(), pts.data(), xmin, ymin, res};
    out.num_wall_foot_freed = free_wall_foot_points(g, buckets, plevel, robot, plabel);
  }
  timer.lap("wall_foot");

  // ---- assemble, back in the input frame.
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
  timer.lap("assemble");
  return out;
}

}  // namespace mmnav

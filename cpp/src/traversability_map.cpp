// The traversability map pipeline (paper Sec. 2.1): sanitise, recentre,
// height filter, voxel grid, RANSAC ground plane, normals, normal classes,
// multi-level 2.5D grid checks, obstacle clustering.  Stages 1-5 and the
// configuration checks are here, stages 6-10 in map_stages.cpp (one function
// each, shared with OnlineMap).  Definitions and their reasons:
// docs/traversability.md.
#include "mmnav/traversability_map.hpp"

#include "map_internal.hpp"
#include "pcl_quiet.hpp"
#include "mmnav/validation.hpp"

#include <pcl/filters/voxel_grid.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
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

using detail::Cloud;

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

}  // namespace

namespace detail {
namespace {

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

}  // namespace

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

}  // namespace detail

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
  require_non_negative("config.max_island_area", max_island_area, "m^2");
  require_at_least("config.num_threads", num_threads, 0);
  // Contradictory combinations.
  if (!(normal_radius > voxel_size))
    fail("config.normal_radius must be > config.voxel_size (" + validation::format_number(voxel_size) + " m) so that a point has neighbours, got " +
         validation::format_number(normal_radius));
  if (!(voxel_size <= grid_resolution))
    fail("config.voxel_size must be <= config.grid_resolution (" + validation::format_number(grid_resolution) +
         " m) or grid cells fall empty between voxels, got " + validation::format_number(voxel_size));
  if (!(slope_fit_radius >= grid_resolution))
    fail("config.slope_fit_radius must be >= config.grid_resolution (" + validation::format_number(grid_resolution) +
         " m) so the Eq. 3 fit spans several cells, got " + validation::format_number(slope_fit_radius));
}

void TraversabilityConfig::validate(const RobotProfile& robot) const {
  robot.validate();
  validate();
  if (!(obstacle_normal_tilt > robot.max_slope))
    validation::fail("config.obstacle_normal_tilt must be > robot.max_slope (" + validation::format_number(robot.max_slope) + " rad), got " +
                     validation::format_number(obstacle_normal_tilt));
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
  CancelToken cancel_token(cancel);  // polled at every stage lap and in the long loops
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
  const Eigen::Vector3d c = detail::recentring_offset(points, finite, cfg.grid_resolution);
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
  detail::fit_ground_plane(*cloud, cfg, c, out);
  timer.lap("ground_plane");

  // ---- 6. outliers and normals (NormalEstimationOMP over a column index).
  std::vector<int> kept;  // indices into *cloud of the non-isolated points
  pcl::PointCloud<pcl::Normal> normals;
  {
    std::shared_ptr<detail::ColumnSearch> columns;
    const auto search = detail::make_search(cfg, cfg.normal_radius, &columns);
    search->setInputCloud(cloud);
    kept = detail::non_isolated_points(*cloud, *search, columns.get(), cfg, nthreads, cancel_token);
    out.num_outliers_dropped = static_cast<std::size_t>(n) - kept.size();
    if (kept.size() < 3 || 2 * out.num_outliers_dropped > static_cast<std::size_t>(n))
      fail("points are too sparse for config.normal_radius = " + validation::format_number(cfg.normal_radius) + " m: " +
           std::to_string(out.num_outliers_dropped) + " of " + std::to_string(n) + " points have fewer than " +
           std::to_string(cfg.outlier_min_neighbors) + " neighbours (config.outlier_min_neighbors) within it; raise "
           "normal_radius (airborne LiDAR needs metres) or lower outlier_min_neighbors");
    normals = detail::point_normals(cloud, search, kept, cfg, nthreads, cancel_token);
  }
  timer.lap("normals");

  // ---- 7. classify by normal tilt; orient normals to +z.
  const detail::ClassifiedPoints cp = detail::classify_normals(*cloud, kept, normals, robot, cfg);
  cloud.reset();
  timer.lap("classify_normals");

  // ---- 8. multi-level 2.5D grid.
  detail::GridWork w;
  detail::grid_stage(cp, robot, cfg, nthreads, cancel_token, w);
  out.num_tops_filled = w.num_tops_filled;
  timer.lap("grid");

  // ---- 9. tiny obstacle clusters inside free ground are noise; free
  // regions the robot does not fit on are obstacles.
  out.num_noise_reclassified = detail::reclassify_noise_clusters(cp, robot, cfg, w);
  out.num_small_regions_blocked = detail::block_small_regions(robot, cfg, w);
  timer.lap("clustering");

  // ---- 10. floor at the foot of a wall: labelled by its own surface.
  out.num_wall_foot_freed = detail::free_wall_foot(cp, robot, w);
  timer.lap("wall_foot");

  // ---- assemble, back in the input frame.
  detail::assemble_map(cp, w, c, out);
  timer.lap("assemble");
  return out;
}

}  // namespace mmnav

// build_map() of a window of a cloud in the frame of the whole cloud
// (cpp/include/mmnav/tiled_map.hpp).  Stages 6-10 are the detail:: stages of
// map_stages.cpp; stages 2-4 use the frame.  Why each stage is local or
// global: docs/tiled_maps.md.
#include "mmnav/tiled_map.hpp"

#include "map_internal.hpp"
#include "pcl_quiet.hpp"
#include "mmnav/validation.hpp"

#include <pcl/filters/voxel_grid.h>

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace mmnav {
namespace {

using detail::Cloud;

/// Stage 2 in the frame: p - c in float32; rows beyond float range dropped.
Cloud::Ptr recentre_in_frame(const Eigen::Ref<const Points3>& points, const Eigen::Vector3d& c) {
  auto raw = std::make_shared<Cloud>();
  raw->reserve(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const pcl::PointXYZ q(static_cast<float>(points(i, 0) - c.x()), static_cast<float>(points(i, 1) - c.y()),
                          static_cast<float>(points(i, 2) - c.z()));
    if (std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z)) raw->push_back(q);
  }
  return raw;
}

/// Stage 3 in the frame: the points of `raw` inside their column's band.
Cloud::Ptr height_filter_in_frame(const Cloud& raw, const MapFrame& f) {
  auto kept = std::make_shared<Cloud>();
  kept->reserve(raw.size());
  const long long ncx = f.ncx, ncy = f.ncy;
  for (const auto& p : raw.points) {
    const long long ix = std::min(ncx - 1, static_cast<long long>((p.x - f.column_x0) / f.column_cell));
    const long long iy = std::min(ncy - 1, static_cast<long long>((p.y - f.column_y0) / f.column_cell));
    if (ix < 0 || iy < 0) continue;  // outside the whole cloud's extent: not a point of it
    const auto col = static_cast<Eigen::Index>(iy * ncx + ix);
    if (p.z >= f.column_lo[col] && p.z <= f.column_hi[col]) kept->push_back(p);
  }
  return kept;
}

/// Stage 4 with the whole cloud's method.
Cloud::Ptr downsample_in_frame(const Cloud::Ptr& filtered, const TraversabilityConfig& cfg, const MapFrame& f) {
  if (f.downsample_method == "none" || !(cfg.voxel_size > 0.0)) return filtered;
  const float leaf = static_cast<float>(cfg.voxel_size);
  auto cloud = std::make_shared<Cloud>();
  if (f.downsample_method == "hashed") {
    detail::voxel_grid_hashed(*filtered, leaf, *cloud);
  } else {
    pcl::VoxelGrid<pcl::PointXYZ> vg;
    vg.setLeafSize(leaf, leaf, leaf);
    vg.setInputCloud(filtered);
    vg.filter(*cloud);
  }
  return cloud;
}

}  // namespace

void MapFrame::validate(const TraversabilityConfig& config) const {
  using validation::fail;
  if (!centroid.allFinite()) fail("frame.centroid must be finite");
  if (!std::isfinite(column_x0) || !std::isfinite(column_y0)) fail("frame.column_x0/column_y0 must be finite");
  if (!(column_cell > 0.0) || !std::isfinite(column_cell))
    fail("frame.column_cell must be > 0 [m], got " + validation::format_number(column_cell));
  if (ncx < 1 || ncy < 1)
    fail("frame.ncx and frame.ncy must be >= 1, got " + std::to_string(ncx) + " x " + std::to_string(ncy));
  const Eigen::Index ncol = static_cast<Eigen::Index>(ncx) * ncy;
  if (column_lo.size() != ncol || column_hi.size() != ncol)
    fail("frame.column_lo and frame.column_hi must have ncx*ncy = " + std::to_string(ncol) + " entries, got " +
         std::to_string(column_lo.size()) + " and " + std::to_string(column_hi.size()));
  if (downsample_method != "pcl" && downsample_method != "hashed" && downsample_method != "none")
    fail("frame.downsample_method must be 'pcl', 'hashed' or 'none', got '" + downsample_method + "'");
  if (downsample_method == "none" && config.voxel_size > 0.0)
    fail("frame.downsample_method is 'none' but config.voxel_size = " + validation::format_number(config.voxel_size));
}

TraversabilityMap build_map_window(const Eigen::Ref<const Points3>& points, const RobotProfile& robot,
                                   const TraversabilityConfig& config, const MapFrame& frame,
                                   const CancelCheck& cancel) {
  config.validate(robot);
  frame.validate(config);
  const detail::QuietPcl quiet_pcl;
  const TraversabilityConfig& cfg = config;
  const int nthreads = cfg.num_threads > 0 ? cfg.num_threads : omp_get_max_threads();
  CancelToken cancel_token(cancel);
  TraversabilityMap out;
  out.num_input = static_cast<std::size_t>(points.rows());
  out.centroid = frame.centroid;
  out.downsample_method = cfg.voxel_size > 0.0 ? frame.downsample_method : "none";
  out.grid.resolution = cfg.grid_resolution;

  Cloud::Ptr raw = recentre_in_frame(points, frame.centroid);
  out.num_nonfinite_dropped = static_cast<std::size_t>(points.rows()) - raw->size();
  Cloud::Ptr filtered = height_filter_in_frame(*raw, frame);
  out.num_height_filtered = raw->size() - filtered->size();
  raw.reset();
  cancel_token.throw_if_cancelled();
  Cloud::Ptr cloud = downsample_in_frame(filtered, cfg, frame);
  filtered.reset();
  const int n = static_cast<int>(cloud->size());
  out.num_after_downsample = static_cast<std::size_t>(n);
  if (n < 3) return out;
  cancel_token.throw_if_cancelled();

  std::vector<int> kept;
  pcl::PointCloud<pcl::Normal> normals;
  {
    std::shared_ptr<detail::ColumnSearch> columns;
    const auto search = detail::make_search(cfg, cfg.normal_radius, &columns);
    search->setInputCloud(cloud);
    kept = detail::non_isolated_points(*cloud, *search, columns.get(), cfg, nthreads, cancel_token);
    out.num_outliers_dropped = static_cast<std::size_t>(n) - kept.size();
    if (kept.empty()) return out;
    normals = detail::point_normals(cloud, search, kept, cfg, nthreads, cancel_token);
  }
  const detail::ClassifiedPoints cp = detail::classify_normals(*cloud, kept, normals, robot, cfg);
  cloud.reset();

  detail::GridWork w;
  detail::grid_stage(cp, robot, cfg, nthreads, cancel_token, w);
  out.num_tops_filled = w.num_tops_filled;
  out.num_noise_reclassified = detail::reclassify_noise_clusters(cp, robot, cfg, w);
  out.num_small_regions_blocked = detail::block_small_regions(robot, cfg, w);
  out.num_wall_foot_freed = detail::free_wall_foot(cp, robot, w);
  detail::assemble_map(cp, w, frame.centroid, out);
  return out;
}

void fit_ground_plane_in_frame(const Eigen::Ref<const Points3>& points, const TraversabilityConfig& config,
                               const Eigen::Vector3d& centroid, TraversabilityMap& out) {
  config.validate();
  const detail::QuietPcl quiet_pcl;
  const Cloud::Ptr cloud = recentre_in_frame(points, centroid);
  out.ground_plane.setZero();
  out.ground_plane_found = false;
  if (cloud->size() >= 3) detail::fit_ground_plane(*cloud, config, centroid, out);
}

}  // namespace mmnav

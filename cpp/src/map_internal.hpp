// Internal helpers of the traversability map (not installed, not public).
// PCL types are fine here: this header is included only by cpp/src/map_*.cpp
// and cpp/src/traversability_map.cpp.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/search.h>

#include <cstdint>
#include <string>
#include <vector>

namespace mmnav::detail {

/// Exact spatial index for 2.5D-ish clouds, used by NormalEstimationOMP and
/// EuclideanClusterExtraction in place of a kd-tree.
///
/// Points are bucketed into square xy columns of edge `cell` and, inside each
/// column, sorted by z.  A radius query visits the columns overlapping the
/// query disc and binary-searches each column's z range, so a query costs
/// O(columns + candidates) with no tree descent.  Results are exact (every
/// point within the radius, and no other), unsorted unless setSortedResults.
///
/// Thread safety: after setInputCloud(), the const queries may run
/// concurrently (NormalEstimationOMP does); they allocate only into the
/// caller's output vectors.
class ColumnSearch : public pcl::search::Search<pcl::PointXYZ> {
 public:
  /// `cell` [m] column edge; a good value is the typical query radius.  The
  /// column count is capped (max_columns) by enlarging the cell for huge
  /// extents, which keeps queries exact, only slower.
  explicit ColumnSearch(double cell, std::int64_t max_columns = 1 << 24);

  void setInputCloud(const PointCloudConstPtr& cloud,
                     const IndicesConstPtr& indices = IndicesConstPtr()) override;

  int radiusSearch(const pcl::PointXYZ& point, double radius, pcl::Indices& k_indices,
                   std::vector<float>& k_sqr_distances, unsigned int max_nn = 0) const override;
  int nearestKSearch(const pcl::PointXYZ& point, int k, pcl::Indices& k_indices,
                     std::vector<float>& k_sqr_distances) const override;

  /// Number of points within `radius` of point `index` of the input cloud,
  /// itself excluded, stopping early once `cap` are found.
  int countNeighbors(int index, double radius, int cap) const;

  double cellSize() const { return cell_; }

 private:
  double cell_;
  std::int64_t max_columns_;
  double xmin_ = 0.0, ymin_ = 0.0;
  int ncx_ = 0, ncy_ = 0;
  struct Entry {
    float x, y, z;
    int index;  // in the input cloud
  };
  std::vector<int> col_start_;  // (ncx*ncy + 1,) CSR offsets into sorted_
  std::vector<Entry> sorted_;   // points sorted by (column, z), 16 bytes each
};

/// Voxel-grid downsampling with PCL's semantics (voxel ijk = floor(p / leaf)
/// - floor(min / leaf); one output point per occupied voxel, the centroid of
/// its points; output ordered by PCL's linear voxel index) but 64-bit voxel
/// keys, so it works where pcl::VoxelGrid's int32 index would overflow.
void voxel_grid_hashed(const pcl::PointCloud<pcl::PointXYZ>& in, float leaf,
                       pcl::PointCloud<pcl::PointXYZ>& out);

/// True when pcl::VoxelGrid with this leaf would overflow its int32 voxel
/// index on `cloud` (it would then return the input unfiltered).
bool pcl_voxel_grid_would_overflow(const pcl::PointCloud<pcl::PointXYZ>& cloud, float leaf);

}  // namespace mmnav::detail

// Internal helpers of the traversability map (not installed, not public).
// PCL types are fine here: this header is included only by cpp/src/map_*.cpp,
// cpp/src/online_map.cpp and cpp/src/traversability_map.cpp.
#pragma once

#include "mmnav/cancel.hpp"
#include "mmnav/robot_profile.hpp"
#include "mmnav/traversability_map.hpp"

#include <Eigen/Core>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/search.h>

#include <cstddef>
#include <cstdint>
#include <memory>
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

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

/// Per-point normal class of stage 7.
enum NormalClass : std::uint8_t { kCandidate = 0, kUndecided = 1, kObstacleNormal = 2, kNoNormal = 3 };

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

/// The points after stages 6 and 7, recentred frame [m].
struct ClassifiedPoints {
  std::vector<Eigen::Vector3f> pts;     ///< [m] recentred
  std::vector<Eigen::Vector3f> nrm;     ///< unit normals with n_z >= 0; NaN where there is none
  std::vector<std::uint8_t> nclass;     ///< NormalClass
};

/// Stage 8's working state, recentred frame: the grid (elevation and bottom
/// still recentred; x0, y0 are set by the caller) and what stages 9 and 10
/// need.  Arrays per point are indexed like ClassifiedPoints, per level like
/// the grid.
struct GridWork {
  TraversabilityGrid g;
  double xmin = 0.0, ymin = 0.0;  ///< [m] recentred min corner of cell (0, 0)
  std::vector<int> pcell;         ///< (m,) linear cell of each point
  std::vector<int> cstart;        ///< (nx*ny + 1,) CSR offsets into `order`
  std::vector<int> order;         ///< point indices by cell, each cell by z
  std::vector<int> plevel;        ///< (m,) level of each point
  std::vector<Eigen::Vector3f> mean_normal;  ///< (L,) mean point normal of each level
  std::vector<float> lowest_face;  ///< (L,) [m] lowest obstacle-normal point of each level (+inf if none)
  std::vector<Moments> moments;    ///< (L,) moments of each level's top-surface points
  std::vector<std::uint8_t> plabel;  ///< (m,) point labels
  std::size_t num_tops_filled = 0;
};

/// The neighbour search of stages 6 and 9: a ColumnSearch of edge `radius`,
/// or PCL's kd-tree when cfg.kdtree_search.  `columns` is set to the column
/// index when that is the one made.
pcl::search::Search<pcl::PointXYZ>::Ptr make_search(const TraversabilityConfig& cfg, double radius,
                                                    std::shared_ptr<ColumnSearch>* columns = nullptr);
/// Stage 6a: the points of `cloud` (already given to `search`) with at least
/// cfg.outlier_min_neighbors others within cfg.normal_radius, ascending.
std::vector<int> non_isolated_points(const Cloud& cloud, const pcl::search::Search<pcl::PointXYZ>& search,
                                     const ColumnSearch* columns, const TraversabilityConfig& cfg, int nthreads,
                                     CancelToken& cancel);
/// Stage 6b: PCL normals of the points `kept` of `cloud`, neighbours from
/// the whole of `cloud` within cfg.normal_radius, in chunks polled for
/// cancellation.
pcl::PointCloud<pcl::Normal> point_normals(const Cloud::Ptr& cloud, const pcl::search::Search<pcl::PointXYZ>::Ptr& search,
                                           const std::vector<int>& kept, const TraversabilityConfig& cfg, int nthreads,
                                           CancelToken& cancel);
/// Stage 7: the kept points with their normals oriented to +z and classed by tilt.
ClassifiedPoints classify_normals(const Cloud& cloud, const std::vector<int>& kept,
                                  const pcl::PointCloud<pcl::Normal>& normals, const RobotProfile& robot,
                                  const TraversabilityConfig& cfg);
/// Stage 8, frame: the grid over the points' extent, borders on multiples of
/// res; throws std::invalid_argument past cfg.max_grid_cells.
void grid_frame(const std::vector<Eigen::Vector3f>& pts, const TraversabilityConfig& cfg, GridWork& w);
/// Stage 8, cell of each point from its coordinates (sets w.pcell).
void cell_of_points(const std::vector<Eigen::Vector3f>& pts, double res, GridWork& w);
/// Stage 8, levels: buckets the points by w.pcell, splits each cell at
/// vertical gaps over robot.height, and sets each level's cell, bottom,
/// elevation, num_points, mean normal, lowest face and top-surface moments.
void grid_levels(const ClassifiedPoints& cp, const RobotProfile& robot, int nthreads, CancelToken& cancel, GridWork& w);
/// Stage 8, undersampled tops raised to their neighbours' (docs/traversability.md).
/// With `only_cells` ((nx*ny,) flags), only the levels of flagged cells.
void fill_undersampled_tops(const RobotProfile& robot, int nthreads, CancelToken& cancel, GridWork& w,
                            const std::vector<std::uint8_t>* only_cells = nullptr);
/// Stage 8, per level: Eq. 3 slope and normal, roughness, step, clearance,
/// label.  With `only_cells`, only the levels of flagged cells (the others
/// are left as they are).
void fit_levels(const RobotProfile& robot, const TraversabilityConfig& cfg, int nthreads, CancelToken& cancel,
                GridWork& w, const std::vector<std::uint8_t>* only_cells = nullptr);
/// Stage 8, point labels from their level, their depth under its top and tall faces.
void label_points(const ClassifiedPoints& cp, const RobotProfile& robot, GridWork& w);
/// Stage 8 whole, as build_map runs it: the grid frame, each point's cell, the levels, the filled
/// tops, the level fits (Eq. 3 slope, step, roughness, clearance) and the point labels.
void grid_stage(const ClassifiedPoints& cp, const RobotProfile& robot, const TraversabilityConfig& cfg, int nthreads,
                CancelToken& cancel, GridWork& w);
/// Stage 9a: tiny obstacle clusters enclosed by free ground become free.
/// Returns the number of points made free.
std::size_t reclassify_noise_clusters(const ClassifiedPoints& cp, const RobotProfile& robot,
                                      const TraversabilityConfig& cfg, GridWork& w);
/// Stage 9b: free regions the robot does not fit on become obstacles.
/// Returns the number of levels blocked.
std::size_t block_small_regions(const RobotProfile& robot, const TraversabilityConfig& cfg, GridWork& w);
/// Stage 10: floor points at the foot of a wall labelled by their own surface.
/// Returns the number of points freed.
std::size_t free_wall_foot(const ClassifiedPoints& cp, const RobotProfile& robot, GridWork& w);
/// Assembly: points, normals, slopes, labels and the grid, shifted back to
/// the input frame by the recentring offset `c` [m].
void assemble_map(const ClassifiedPoints& cp, GridWork& w, const Eigen::Vector3d& c, TraversabilityMap& out);
/// Stage 5: the RANSAC ground plane of `cloud` (recentred by `c`), into
/// out.ground_plane / out.ground_plane_found.
void fit_ground_plane(const Cloud& cloud, const TraversabilityConfig& cfg, const Eigen::Vector3d& c,
                      TraversabilityMap& out);
/// Stage 2's offset c [m] of the rows `finite` of `points`: the median point,
/// shifted by half a grid cell `res` [m] in x and y (reasons at the definition).
Eigen::Vector3d recentring_offset(const Eigen::Ref<const Points3>& points, const std::vector<Eigen::Index>& finite,
                                  double res);
/// Level of cell `cc` nearest in elevation to z, or -1 if the cell is empty.
int nearest_level(const TraversabilityGrid& g, int cc, double z);

}  // namespace mmnav::detail

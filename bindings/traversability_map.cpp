// Bindings of cpp/include/mmnav/traversability_map.hpp.  Array fields are
// returned as read-only numpy views into the C++ result (reference_internal:
// they keep the result alive); copy them with numpy.array(x) to modify.
#include "mmnav/traversability_map.hpp"

#include "interrupt.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;
using mmnav::TraversabilityConfig;
using mmnav::TraversabilityGrid;
using mmnav::TraversabilityMap;

void bind_traversability_map(py::module_& m) {
  py::class_<TraversabilityConfig>(m, "TraversabilityConfig",
                                   "Parameters of each build_map stage (C++ mmnav::TraversabilityConfig). "
                                   "The Python dataclass mmnav.TraversabilityConfig mirrors it.")
      .def(py::init<>())
      .def_readwrite("height_filter_below", &TraversabilityConfig::height_filter_below, "[m] crop below local ground - this")
      .def_readwrite("height_filter_above", &TraversabilityConfig::height_filter_above, "[m] crop above local ground + this")
      .def_readwrite("height_filter_cell_size", &TraversabilityConfig::height_filter_cell_size,
                     "[m] column edge of the local ground reference")
      .def_readwrite("height_reference_percentile", &TraversabilityConfig::height_reference_percentile,
                     "[%] percentile of a column's z taken as its ground")
      .def_readwrite("voxel_size", &TraversabilityConfig::voxel_size, "[m] voxel edge, 0 disables downsampling")
      .def_readwrite("ransac_distance_threshold", &TraversabilityConfig::ransac_distance_threshold, "[m] RANSAC inlier distance")
      .def_readwrite("ransac_max_iterations", &TraversabilityConfig::ransac_max_iterations)
      .def_readwrite("ransac_max_plane_tilt", &TraversabilityConfig::ransac_max_plane_tilt,
                     "[rad] ground plane normal within this of +z")
      .def_readwrite("ransac_max_points", &TraversabilityConfig::ransac_max_points, "[points] RANSAC subsample size")
      .def_readwrite("normal_radius", &TraversabilityConfig::normal_radius, "[m] normal / outlier neighbourhood radius")
      .def_readwrite("outlier_min_neighbors", &TraversabilityConfig::outlier_min_neighbors,
                     "[points] fewer neighbours within normal_radius = isolated outlier")
      .def_readwrite("obstacle_normal_tilt", &TraversabilityConfig::obstacle_normal_tilt,
                     "[rad] normal tilt from +z at or beyond which a point is an obstacle candidate")
      .def_readwrite("grid_resolution", &TraversabilityConfig::grid_resolution, "[m] grid cell edge")
      .def_readwrite("slope_fit_radius", &TraversabilityConfig::slope_fit_radius, "[m] neighbourhood of the Eq. 3 plane fit")
      .def_readwrite("max_roughness", &TraversabilityConfig::max_roughness, "[m] RMS residual limit of the plane fit")
      .def_readwrite("max_grid_cells", &TraversabilityConfig::max_grid_cells, "[cells] grid size guard")
      .def_readwrite("cluster_tolerance", &TraversabilityConfig::cluster_tolerance, "[m] Euclidean cluster tolerance")
      .def_readwrite("min_obstacle_cluster_size", &TraversabilityConfig::min_obstacle_cluster_size,
                     "[points] smaller obstacle clusters inside free ground become free")
      .def_readwrite("min_free_region_area", &TraversabilityConfig::min_free_region_area,
                     "[m^2] smaller free regions become obstacles; 0 = robot footprint L*W")
      .def_readwrite("max_island_area", &TraversabilityConfig::max_island_area,
                     "[m^2] free levels on smaller elevated islands (drops all round) become obstacles; 0 = 10 L*W")
      .def_readwrite("num_threads", &TraversabilityConfig::num_threads, "OpenMP threads, 0 = default")
      .def_readwrite("kdtree_search", &TraversabilityConfig::kdtree_search,
                     "use PCL's FLANN kd-tree instead of the column index (reference, slower)")
      .def("validate", py::overload_cast<>(&TraversabilityConfig::validate, py::const_),
           "Raises ValueError naming the bad field, its bound and value.")
      .def("validate_for", py::overload_cast<const mmnav::RobotProfile&>(&TraversabilityConfig::validate, py::const_),
           py::arg("robot"), "validate() plus the checks that involve the robot (e.g. obstacle_normal_tilt > max_slope).");

  py::class_<TraversabilityGrid>(m, "TraversabilityGrid",
                                 "Multi-level 2.5D grid. Cell (ix, iy) has linear index c = iy*nx + ix and covers "
                                 "[x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, ...) in the input frame. The levels "
                                 "of cell c are [cell_start[c], cell_start[c+1]), by increasing elevation. "
                                 "Arrays are read-only views.")
      .def_readonly("resolution", &TraversabilityGrid::resolution, "[m] cell edge")
      .def_readonly("x0", &TraversabilityGrid::x0, "[m] min-x corner, input frame")
      .def_readonly("y0", &TraversabilityGrid::y0, "[m] min-y corner, input frame")
      .def_readonly("nx", &TraversabilityGrid::nx)
      .def_readonly("ny", &TraversabilityGrid::ny)
      .def_readonly("cell_start", &TraversabilityGrid::cell_start, "int32 (nx*ny + 1,) CSR offsets into the level arrays")
      .def_readonly("cell", &TraversabilityGrid::cell, "int32 (L,) linear cell index of each level")
      .def_readonly("elevation", &TraversabilityGrid::elevation, "float64 (L,) [m] top surface z, input frame")
      .def_readonly("bottom", &TraversabilityGrid::bottom, "float64 (L,) [m] lowest point z of the level")
      .def_readonly("slope", &TraversabilityGrid::slope,
                    "float64 (L,) [rad] theta = arccos(1/sqrt(a^2+b^2+1)) of the plane fit z = ax+by+c (paper Eq. 3)")
      .def_readonly("normal", &TraversabilityGrid::normal, "float64 (L, 3) unit upward normal of the fitted plane")
      .def_readonly("step", &TraversabilityGrid::step, "float64 (L,) [m] largest height difference to the 8 neighbours")
      .def_readonly("roughness", &TraversabilityGrid::roughness, "float64 (L,) [m] RMS residual of the plane fit")
      .def_readonly("clearance", &TraversabilityGrid::clearance, "float64 (L,) [m] free height above the level, inf = open sky")
      .def_readonly("num_points", &TraversabilityGrid::num_points, "int32 (L,) points in the level")
      .def_readonly("label", &TraversabilityGrid::label, "uint8 (L,) 0 = FREE, 1 = OBSTACLE")
      .def_property_readonly("num_levels", &TraversabilityGrid::num_levels)
      .def("cell_index", &TraversabilityGrid::cell_index, py::arg("x"), py::arg("y"),
           "Linear cell index of world (x, y) [m], or -1 outside the grid.")
      .def("cell_center", &TraversabilityGrid::cell_center, py::arg("c"), "[m] world (x, y) of cell c's centre.");

  py::class_<TraversabilityMap>(m, "TraversabilityMap",
                                "Result of build_map (C++ mmnav::TraversabilityMap). Arrays are read-only views.")
      .def_readonly("points", &TraversabilityMap::points, "float64 (N', 3) [m] filtered, downsampled points, input frame")
      .def_readonly("labels", &TraversabilityMap::labels, "uint8 (N',) 0 = FREE, 1 = OBSTACLE")
      .def_readonly("normals", &TraversabilityMap::normals, "float64 (N', 3) unit normals oriented to +z")
      .def_readonly("slope", &TraversabilityMap::slope, "float64 (N',) [rad] tilt of each point normal from +z")
      .def_readonly("point_level", &TraversabilityMap::point_level, "int32 (N',) grid level of each point")
      .def_readonly("centroid", &TraversabilityMap::centroid, "float64 (3,) [m] internal recentring offset")
      .def_readonly("ground_plane", &TraversabilityMap::ground_plane,
                    "float64 (4,) RANSAC ground plane (a, b, c, d), a x + b y + c z + d = 0, input frame; zeros if none")
      .def_readonly("ground_plane_found", &TraversabilityMap::ground_plane_found)
      .def_readonly("grid", &TraversabilityMap::grid, "the multi-level 2.5D grid")
      .def_readonly("num_input", &TraversabilityMap::num_input)
      .def_readonly("num_nonfinite_dropped", &TraversabilityMap::num_nonfinite_dropped)
      .def_readonly("num_height_filtered", &TraversabilityMap::num_height_filtered)
      .def_readonly("num_after_downsample", &TraversabilityMap::num_after_downsample)
      .def_readonly("num_outliers_dropped", &TraversabilityMap::num_outliers_dropped)
      .def_readonly("num_tops_filled", &TraversabilityMap::num_tops_filled)
      .def_readonly("num_noise_reclassified", &TraversabilityMap::num_noise_reclassified)
      .def_readonly("num_small_regions_blocked", &TraversabilityMap::num_small_regions_blocked)
      .def_readonly("num_wall_foot_freed", &TraversabilityMap::num_wall_foot_freed)
      .def_readonly("downsample_method", &TraversabilityMap::downsample_method, "'pcl', 'hashed' or 'none'")
      .def_readonly("timings", &TraversabilityMap::timings, "[(stage, seconds)] in pipeline order");

  m.def(
      "build_map",
      [](const Eigen::Ref<const mmnav::Points3>& points, const mmnav::RobotProfile& robot,
         const TraversabilityConfig& config) {
        return mmnav_bindings::call_interruptible([&](const mmnav::CancelCheck& cancel) {
          return mmnav::build_map(points, robot, config, cancel);
        });
      },
      py::arg("points"), py::arg("robot"),
      py::arg_v("config", TraversabilityConfig(), "TraversabilityConfig()"),
      "Traversability map of a point cloud (paper Sec. 2.1).\n\n"
      "points: float64 array (N, 3) [m], input (world, ENU) frame. robot: RobotProfile. "
      "Stages: sanitise, recentre, height filter, voxel grid, RANSAC ground plane, normals, "
      "normal classes, multi-level grid checks (slope by Eq. 3), obstacle clustering. "
      "Raises ValueError for an empty, all-NaN, too small or too sparse cloud and for bad config values. "
      "Releases the GIL; Ctrl-C raises KeyboardInterrupt within milliseconds.");
}

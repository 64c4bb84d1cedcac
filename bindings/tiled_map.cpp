// Bindings of the windowed map (cpp/include/mmnav/tiled_map.hpp) and of a
// TraversabilityMap assembled from arrays, used by python/mmnav/tiled.py to
// stitch tiles and to load them from disk.
#include "interrupt.hpp"
#include "mmnav/tiled_map.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <stdexcept>
#include <string>

namespace py = pybind11;

namespace {

using mmnav::TraversabilityMap;

void require_rows(const char* name, Eigen::Index got, Eigen::Index want) {
  if (got != want)
    throw std::invalid_argument(std::string(name) + " must have " + std::to_string(want) + " rows, got " +
                                std::to_string(got));
}

/// A TraversabilityMap from its arrays (the fields of the C++ struct); the
/// CSR and index arrays are checked for consistency.
TraversabilityMap map_from_arrays(const mmnav::Points3& points, const mmnav::LabelVector& labels,
                                  const mmnav::Points3& normals, const Eigen::VectorXd& slope,
                                  const Eigen::VectorXi& point_level, const Eigen::Vector3d& centroid,
                                  const Eigen::Vector4d& ground_plane, bool ground_plane_found, double resolution,
                                  double x0, double y0, int nx, int ny, const Eigen::VectorXi& cell_start,
                                  const Eigen::VectorXi& cell, const Eigen::VectorXd& elevation,
                                  const Eigen::VectorXd& bottom, const Eigen::VectorXd& level_slope,
                                  const mmnav::Points3& level_normal, const Eigen::VectorXd& step,
                                  const Eigen::VectorXd& roughness, const Eigen::VectorXd& clearance,
                                  const Eigen::VectorXi& num_points, const mmnav::LabelVector& level_label) {
  const Eigen::Index n = points.rows(), L = elevation.size();
  require_rows("labels", labels.size(), n);
  require_rows("normals", normals.rows(), n);
  require_rows("slope", slope.size(), n);
  require_rows("point_level", point_level.size(), n);
  if (!(resolution > 0.0)) throw std::invalid_argument("resolution must be > 0 [m]");
  if (nx < 0 || ny < 0) throw std::invalid_argument("nx and ny must be >= 0");
  require_rows("cell_start", cell_start.size(), static_cast<Eigen::Index>(nx) * ny + 1);
  for (const auto* v : {&cell, &num_points}) require_rows("level arrays", v->size(), L);
  for (const auto* v : {&bottom, &level_slope, &step, &roughness, &clearance}) require_rows("level arrays", v->size(), L);
  require_rows("level normal", level_normal.rows(), L);
  require_rows("level label", level_label.size(), L);
  if (cell_start[0] != 0 || cell_start[cell_start.size() - 1] != L)
    throw std::invalid_argument("cell_start must run from 0 to the number of levels");
  for (Eigen::Index k = 0; k < point_level.size(); ++k)
    if (point_level[k] < 0 || point_level[k] >= L) throw std::invalid_argument("point_level out of range");
  TraversabilityMap m;
  m.points = points;
  m.labels = labels;
  m.normals = normals;
  m.slope = slope;
  m.point_level = point_level;
  m.centroid = centroid;
  m.ground_plane = ground_plane;
  m.ground_plane_found = ground_plane_found;
  m.num_input = static_cast<std::size_t>(n);
  m.downsample_method = "tiled";
  auto& g = m.grid;
  g.resolution = resolution;
  g.x0 = x0;
  g.y0 = y0;
  g.nx = nx;
  g.ny = ny;
  g.cell_start = cell_start;
  g.cell = cell;
  g.elevation = elevation;
  g.bottom = bottom;
  g.slope = level_slope;
  g.normal = level_normal;
  g.step = step;
  g.roughness = roughness;
  g.clearance = clearance;
  g.num_points = num_points;
  g.label = level_label;
  return m;
}

}  // namespace

void bind_tiled_map(py::module_& m) {
  using mmnav::MapFrame;
  py::class_<MapFrame>(m, "MapFrame",
                       "The whole cloud's recentring offset, height filter bands and voxel method, "
                       "for build_map_window (C++ mmnav::MapFrame).")
      .def(py::init<>())
      .def_readwrite("centroid", &MapFrame::centroid, "float64 (3,) [m] recentring offset c, input frame")
      .def_readwrite("column_x0", &MapFrame::column_x0, "[m] recentred min x of the whole cloud")
      .def_readwrite("column_y0", &MapFrame::column_y0, "[m] recentred min y of the whole cloud")
      .def_readwrite("column_cell", &MapFrame::column_cell, "[m] height filter column edge")
      .def_readwrite("ncx", &MapFrame::ncx)
      .def_readwrite("ncy", &MapFrame::ncy)
      .def_readwrite("column_lo", &MapFrame::column_lo, "float32 (ncx*ncy,) [m] recentred lower band per column")
      .def_readwrite("column_hi", &MapFrame::column_hi, "float32 (ncx*ncy,) [m] recentred upper band per column")
      .def_readwrite("downsample_method", &MapFrame::downsample_method, "'pcl', 'hashed' or 'none'")
      .def("validate", &MapFrame::validate, py::arg("config"));

  m.def(
      "build_map_window",
      [](const Eigen::Ref<const mmnav::Points3>& points, const mmnav::RobotProfile& robot,
         const mmnav::TraversabilityConfig& config, const MapFrame& frame) {
        return mmnav_bindings::call_interruptible([&](const mmnav::CancelCheck& cancel) {
          return mmnav::build_map_window(points, robot, config, frame, cancel);
        });
      },
      py::arg("points"), py::arg("robot"), py::arg("config"), py::arg("frame"),
      "build_map of a window (finite float64 (N, 3) [m], input frame) of a larger cloud, with the whole "
      "cloud's frame (stages 2-4); no ground plane. Releases the GIL; Ctrl-C raises KeyboardInterrupt.");

  m.def(
      "fit_ground_plane_in_frame",
      [](const Eigen::Ref<const mmnav::Points3>& points, const mmnav::TraversabilityConfig& config,
         const Eigen::Vector3d& centroid) {
        TraversabilityMap out;
        {
          py::gil_scoped_release release;
          mmnav::fit_ground_plane_in_frame(points, config, centroid, out);
        }
        return py::make_tuple(out.ground_plane, out.ground_plane_found);
      },
      py::arg("points"), py::arg("config"), py::arg("centroid"),
      "Stage 5 (RANSAC ground plane) of points (N, 3) [m] recentred by centroid: (plane (a, b, c, d), found).");

  m.def("map_from_arrays", &map_from_arrays, py::arg("points"), py::arg("labels"), py::arg("normals"),
        py::arg("slope"), py::arg("point_level"), py::arg("centroid"), py::arg("ground_plane"),
        py::arg("ground_plane_found"), py::arg("resolution"), py::arg("x0"), py::arg("y0"), py::arg("nx"),
        py::arg("ny"), py::arg("cell_start"), py::arg("cell"), py::arg("elevation"), py::arg("bottom"),
        py::arg("level_slope"), py::arg("level_normal"), py::arg("step"), py::arg("roughness"),
        py::arg("clearance"), py::arg("num_points"), py::arg("level_label"),
        "A TraversabilityMap assembled from its arrays (stitched tiles, a map loaded from disk). "
        "Raises ValueError for inconsistent sizes or indices.");
}

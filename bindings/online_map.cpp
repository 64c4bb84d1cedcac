// Bindings of cpp/include/mmnav/online_map.hpp.  insert() checks the scan's
// shape and dtype and the pose's shape here (ValueError naming the
// argument); the core checks the values.  The GIL is released during
// insert() and snapshot().
#include "mmnav/online_map.hpp"

#include "interrupt.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>

namespace py = pybind11;
using mmnav::InsertStats;
using mmnav::OnlineMap;
using mmnav::OnlineMapConfig;

namespace {

std::string shape_of(const py::array& a) {
  std::ostringstream os;
  os << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) os << (i ? ", " : "") << a.shape(i);
  os << (a.ndim() == 1 ? ",)" : ")");
  return os.str();
}

/// The scan as an (N, 3) float64 matrix; ValueError for anything else.
mmnav::Points3 scan_points(const py::handle& obj) {
  if (!py::isinstance<py::array>(obj))
    throw py::value_error("points must be a numpy array of shape (N, 3) and dtype float64, got " +
                          std::string(py::str(py::type::of(obj).attr("__name__"))));
  const auto a = py::reinterpret_borrow<py::array>(obj);
  if (a.ndim() != 2 || a.shape(1) != 3) throw py::value_error("points must have shape (N, 3), got " + shape_of(a));
  if (!a.dtype().is(py::dtype::of<double>()))
    throw py::value_error("points must have dtype float64, got " + std::string(py::str(a.dtype())));
  const auto c = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  mmnav::Points3 p(static_cast<Eigen::Index>(a.shape(0)), 3);
  std::copy(c.data(), c.data() + c.size(), p.data());
  return p;
}

/// The sensor pose: a (7,) [x, y, z, qw, qx, qy, qz] or a (4, 4) array
/// (the core checks its values).
struct SensorPose {
  bool quaternion = false;
  Eigen::Matrix<double, 7, 1> xyz_wxyz;
  Eigen::Matrix4d transform;
};

SensorPose sensor_pose(const py::handle& obj) {
  py::array_t<double, py::array::c_style | py::array::forcecast> a;
  try {
    a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  } catch (const py::error_already_set&) {
  }
  if (!a) throw py::value_error("sensor_pose must be a numeric array of shape (7,) or (4, 4)");
  SensorPose p;
  if (a.ndim() == 1 && a.shape(0) == 7) {
    p.quaternion = true;
    std::copy(a.data(), a.data() + 7, p.xyz_wxyz.data());
    return p;
  }
  if (a.ndim() == 2 && a.shape(0) == 4 && a.shape(1) == 4) {
    Eigen::Matrix<double, 4, 4, Eigen::RowMajor> T;
    std::copy(a.data(), a.data() + 16, T.data());
    p.transform = T;
    return p;
  }
  throw py::value_error("sensor_pose must have shape (7,) [x, y, z, qw, qx, qy, qz] or (4, 4), got " + shape_of(a));
}

}  // namespace

void bind_online_map(py::module_& m) {
  py::class_<OnlineMapConfig>(m, "OnlineMapConfig",
                              "Settings of an OnlineMap (C++ mmnav::OnlineMapConfig). The Python dataclass "
                              "mmnav.OnlineMapConfig mirrors it.")
      .def(py::init<>())
      .def_readwrite("map", &OnlineMapConfig::map, "TraversabilityConfig of the map stages (voxel_size > 0, "
                                                   "grid_resolution a multiple of it)")
      .def_readwrite("window_size", &OnlineMapConfig::window_size, "[m] edge of the rolling window kept around the sensor")
      .def_readwrite("clear_seen_through", &OnlineMapConfig::clear_seen_through,
                     "remove stored voxels the scan's rays pass through")
      .def_readwrite("clear_tolerance", &OnlineMapConfig::clear_tolerance,
                     "[m] voxels within this height of a ray's endpoint are not cleared")
      .def_readwrite("update_tolerance", &OnlineMapConfig::update_tolerance,
                     "[m] a voxel's centroid is taken over (its cell recomputed) when it moved more than this; "
                     "0 = always")
      .def_readwrite("has_anchor", &OnlineMapConfig::has_anchor, "use `anchor` as the internal frame's centre")
      .def_readwrite("anchor", &OnlineMapConfig::anchor, "[m] (3,) frame anchor, world")
      .def("validate", py::overload_cast<>(&OnlineMapConfig::validate, py::const_),
           "Raises ValueError naming the bad field, its bound and value.")
      .def("validate_for", py::overload_cast<const mmnav::RobotProfile&>(&OnlineMapConfig::validate, py::const_),
           py::arg("robot"));

  py::class_<InsertStats>(m, "InsertStats", "What one OnlineMap.insert did.")
      .def_readonly("num_points", &InsertStats::num_points, "rows given")
      .def_readonly("num_nonfinite_dropped", &InsertStats::num_nonfinite_dropped, "NaN/Inf rows dropped")
      .def_readonly("num_outside_window", &InsertStats::num_outside_window, "finite rows outside the window, dropped")
      .def_readonly("num_voxels_cleared", &InsertStats::num_voxels_cleared, "stored voxels removed by ray casting")
      .def_readonly("num_cells_changed", &InsertStats::num_cells_changed, "cells whose voxels changed")
      .def_readonly("num_cells_updated", &InsertStats::num_cells_updated, "cells whose levels were recomputed")
      .def_readonly("num_cells_replaced", &InsertStats::num_cells_replaced,
                    "cells whose stored levels the recomputation replaced (moved by more than update_tolerance)")
      .def_readonly("seconds", &InsertStats::seconds, "[s] wall-clock time of the call")
      .def_readonly("seconds_clear", &InsertStats::seconds_clear, "[s] of which ray casting")
      .def_readonly("seconds_region", &InsertStats::seconds_region, "[s] of which stages 6-8 over the changed region")
      .def_readonly("seconds_normals", &InsertStats::seconds_normals, "[s] of which outliers and normals");

  py::class_<OnlineMap>(m, "OnlineMap",
                        "Traversability map updated scan by scan (C++ mmnav::OnlineMap); see "
                        "docs/traversability.md, 'Online map'.")
      .def(py::init<const mmnav::RobotProfile&, const OnlineMapConfig&>(), py::arg("robot"),
           py::arg_v("config", OnlineMapConfig(), "OnlineMapConfig()"))
      .def(
          "insert",
          [](OnlineMap& self, const py::object& points, const py::object& pose, std::optional<double> stamp) {
            const mmnav::Points3 p = scan_points(points);
            const SensorPose T = sensor_pose(pose);
            if (stamp && !std::isfinite(*stamp)) throw py::value_error("stamp must be finite, got " + std::to_string(*stamp));
            const double s = stamp ? *stamp : std::numeric_limits<double>::quiet_NaN();
            return mmnav_bindings::call_interruptible([&](const mmnav::CancelCheck& cancel) {
              return T.quaternion ? self.insert(p, T.xyz_wxyz, s, cancel) : self.insert(p, T.transform, s, cancel);
            });
          },
          py::arg("points"), py::arg("sensor_pose"), py::arg("stamp") = py::none(),
          "Insert a scan: points float64 (N, 3) [m] world frame; sensor_pose (7,) [x, y, z, qw, qx, qy, qz] or "
          "(4, 4) sensor-to-world; stamp [s] optional, must not go backwards. NaN rows are dropped and counted; "
          "an empty scan is a no-op. Raises ValueError on a wrong shape/dtype, a non-finite or non-rigid pose, "
          "or a stamp earlier than the last. Releases the GIL.")
      .def(
          "insert_prior",
          [](OnlineMap& self, const py::object& points) {
            const mmnav::Points3 p = scan_points(points);
            return mmnav_bindings::call_interruptible(
                [&](const mmnav::CancelCheck& cancel) { return self.insert_prior(p, cancel); });
          },
          py::arg("points"), "Seed with a prior cloud float64 (N, 3) [m], world frame, without ray casting.")
      .def(
          "snapshot",
          [](const OnlineMap& self) {
            return mmnav_bindings::call_interruptible(
                [&](const mmnav::CancelCheck& cancel) { return self.snapshot(cancel); });
          },
          "The map of the window's stored points (a TraversabilityMap). Releases the GIL.")
      .def_property_readonly("num_voxels", &OnlineMap::num_voxels)
      .def_property_readonly("num_cells", &OnlineMap::num_cells)
      .def_property_readonly("num_nonfinite_dropped", &OnlineMap::num_nonfinite_dropped)
      .def_property_readonly("num_voxels_cleared", &OnlineMap::num_voxels_cleared)
      .def_property_readonly("num_scans", &OnlineMap::num_scans)
      .def_property_readonly("anchored", &OnlineMap::anchored)
      .def_property_readonly("anchor", &OnlineMap::anchor, "[m] (3,) frame anchor, world")
      .def_property_readonly("window", &OnlineMap::window, "[m] (x_min, y_min, edge) of the rolling window")
      .def_property_readonly("config", &OnlineMap::config)
      .def_property_readonly("robot", &OnlineMap::robot);
}

// Bindings of cpp/include/mmnav/path_cost.hpp.  evaluate_path releases the GIL.
#include "mmnav/path_cost.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;
using mmnav::PathCost;

void bind_path_cost(py::module_& m) {
  py::class_<PathCost>(m, "PathCost", "Score of one path under the heading-aware A* cost (C++ mmnav::PathCost).")
      .def_readonly("length", &PathCost::length, "[m] 3D polyline length")
      .def_readonly("total_turning", &PathCost::total_turning, "[rad] sum of |wrap(psi_i - psi_{i-1})|")
      .def_readonly("node_cost", &PathCost::node_cost, "sum of c(v_i) over waypoints i >= 1 (Eq. 1 vertex part)")
      .def_readonly("distance_cost", &PathCost::distance_cost, "w_dist * length (Eq. 2)")
      .def_readonly("heading_cost", &PathCost::heading_cost, "w_psi * total_turning + soft goal term (Eq. 4)")
      .def_readonly("slope_cost", &PathCost::slope_cost, "sum of the non-negative Eq. 5 term")
      .def_readonly("base_cost", &PathCost::base_cost, "node_cost + distance_cost")
      .def_readonly("total", &PathCost::total, "base_cost + heading_cost + slope_cost (Eq. 6 summed)")
      .def_readonly("min_clearance", &PathCost::min_clearance, "[m] smallest vertex clearance under the samples")
      .def_readonly("on_graph", &PathCost::on_graph, "every sample lies on the graph's surface / a free voxel")
      .def_readonly("collision_free", &PathCost::collision_free, "on_graph and every sampled footprint is clear")
      .def_readonly("first_invalid_segment", &PathCost::first_invalid_segment, "first failing segment i, or -1")
      .def_readonly("samples", &PathCost::samples, "collision samples checked")
      .def_readonly("vertices", &PathCost::vertices, "int32 (K,) surface vertex per waypoint, -1 off the graph")
      .def_readonly("message", &PathCost::message, "what failed, where; empty when valid");

  m.def(
      "evaluate_path",
      [](const mmnav::TraversabilityGraph& g, const mmnav::Points3& path, const Eigen::VectorXd& headings,
         const mmnav::PlannerConfig& config, std::optional<double> goal_heading) {
        py::gil_scoped_release release;
        return mmnav::evaluate_path(g, path, headings, config, goal_heading);
      },
      py::arg("graph"), py::arg("path"), py::arg("headings"),
      py::arg_v("config", mmnav::PlannerConfig(), "PlannerConfig()"),
      py::arg("goal_heading") = py::none(),
      "Scores a path with the heading-aware A* step cost (Eq. 6 = Eq. 1 + Eq. 4 + non-negative Eq. 5) and checks "
      "its footprint densely (spacing resolution/2). path: float64 (K, 3) [m]; headings: float64 (K,) [rad]. "
      "Releases the GIL.");
  m.def(
      "surface_vertex",
      [](const mmnav::TraversabilityGraph& g, double x, double y, std::optional<double> z, double z_tolerance,
         double band) { return mmnav::surface_vertex(g, x, y, z, z_tolerance, band); },
      py::arg("graph"), py::arg("x"), py::arg("y"), py::arg("z") = py::none(), py::arg("z_tolerance") = 0.0,
      py::arg("band") = 0.0,
      "Graph vertex under (x, y[, z]) [m] (see path_cost.hpp), or -1.");
}

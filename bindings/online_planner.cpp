// Bindings of cpp/include/mmnav/online_planner.hpp.  The scan's shape and
// dtype and the pose's shape are checked here (ValueError naming the
// argument); the core checks the values.  The GIL is released during
// insert, insert_prior, update_graph, replan, path_blocked and needs_replan,
// which Ctrl-C cancels (KeyboardInterrupt).
#include "mmnav/online_planner.hpp"

#include "interrupt.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <limits>
#include <memory>
#include <optional>
#include <string>

namespace py = pybind11;
using mmnav::GraphUpdateStats;
using mmnav::OnlinePlanner;
using mmnav::OnlinePlannerConfig;

namespace {

std::string shape_text(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

/// `name` as an (N, 3) float64 matrix; ValueError for anything else.
mmnav::Points3 points_arg(const py::handle& obj, const char* name) {
  if (!py::isinstance<py::array>(obj))
    throw py::value_error(std::string(name) + " must be a numpy array of shape (N, 3) and dtype float64, got " +
                          std::string(py::str(py::type::of(obj).attr("__name__"))));
  const auto a = py::reinterpret_borrow<py::array>(obj);
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw py::value_error(std::string(name) + " must have shape (N, 3), got " + shape_text(a));
  if (!a.dtype().is(py::dtype::of<double>()))
    throw py::value_error(std::string(name) + " must have dtype float64, got " + std::string(py::str(a.dtype())));
  const auto c = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  mmnav::Points3 p(static_cast<Eigen::Index>(a.shape(0)), 3);
  std::copy(c.data(), c.data() + c.size(), p.data());
  return p;
}

/// A (3,) point; ValueError naming `name` for another shape.
Eigen::Vector3d point_arg(const py::handle& obj, const char* name) {
  py::array_t<double, py::array::c_style | py::array::forcecast> a;
  try {
    a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  } catch (const py::error_already_set&) {
  }
  if (!a || a.size() != 3 || a.ndim() > 2) throw py::value_error(std::string(name) + " must be 3 numbers (x, y, z) [m]");
  return Eigen::Vector3d(a.data()[0], a.data()[1], a.data()[2]);
}

/// Runs `f(cancel)` without the GIL; Ctrl-C raises KeyboardInterrupt.
template <class F>
auto interruptible(F&& f) {
  return mmnav_bindings::call_interruptible(std::forward<F>(f));
}

}  // namespace

void bind_online_planner(py::module_& m) {
  py::class_<OnlinePlannerConfig>(m, "OnlinePlannerConfig",
                                  "Replanning triggers of an OnlinePlanner (C++ mmnav::OnlinePlannerConfig). The "
                                  "Python dataclass mmnav.OnlinePlannerConfig mirrors it.")
      .def(py::init<>())
      .def_readwrite("horizon", &OnlinePlannerConfig::horizon, "[m] path length ahead checked for blocking")
      .def_readwrite("stray_tolerance", &OnlinePlannerConfig::stray_tolerance,
                     "[m] xy distance from the path beyond which the robot has strayed")
      .def("validate", &OnlinePlannerConfig::validate, "Raises ValueError naming the bad field, its bound and value.");

  py::class_<GraphUpdateStats>(m, "GraphUpdateStats", "What the last graph update of an OnlinePlanner did.")
      .def_readonly("updated", &GraphUpdateStats::updated, "the map had changed and the graph was brought up to date")
      .def_readonly("full_rebuild", &GraphUpdateStats::full_rebuild, "build_graph on the whole snapshot")
      .def_readonly("num_cells_changed", &GraphUpdateStats::num_cells_changed, "grid cells that changed")
      .def_readonly("num_cells_obstacles_changed", &GraphUpdateStats::num_cells_obstacles_changed,
                    "of which cells whose obstacle geometry changed")
      .def_readonly("num_levels_recomputed", &GraphUpdateStats::num_levels_recomputed, "levels in the recomputed halo")
      .def_readonly("num_vertices_recomputed", &GraphUpdateStats::num_vertices_recomputed,
                    "vertices recomputed (the others copied)")
      .def_readonly("num_vertices", &GraphUpdateStats::num_vertices, "vertices of the updated graph")
      .def_readonly("halo", &GraphUpdateStats::halo, "[m] reach of a change into the graph")
      .def_readonly("changed_box", &GraphUpdateStats::changed_box, "[m] (x_min, y_min, x_max, y_max) of the changed cells")
      .def_readonly("seconds_snapshot", &GraphUpdateStats::seconds_snapshot, "[s] OnlineMap snapshot")
      .def_readonly("seconds_graph", &GraphUpdateStats::seconds_graph, "[s] graph patch or build")
      .def_readonly("seconds_diff", &GraphUpdateStats::seconds_diff, "[s] of the patch: diff of the two snapshots")
      .def_readonly("seconds_obstacles", &GraphUpdateStats::seconds_obstacles,
                    "[s] of the patch: obstacle points and footprint checker of the new map")
      .def_readonly("seconds_region", &GraphUpdateStats::seconds_region,
                    "[s] of the patch: clearance and masks of the recomputed vertices")
      .def_readonly("seconds_splice", &GraphUpdateStats::seconds_splice,
                    "[s] of the patch: splice of the vertices, edges of the recomputed ones")
      .def_readonly("seconds_finish", &GraphUpdateStats::seconds_finish, "[s] of the patch: derived arrays");

  py::class_<OnlinePlanner>(m, "OnlinePlanner",
                            "OnlineMap + incrementally patched graph + replanning (C++ mmnav::OnlinePlanner); "
                            "see docs/online.md.")
      .def(py::init<const mmnav::RobotProfile&, const mmnav::OnlineMapConfig&, const mmnav::GraphConfig&,
                    const mmnav::PlannerConfig&, std::string, const OnlinePlannerConfig&>(),
           py::arg("robot"), py::arg_v("map_config", mmnav::OnlineMapConfig(), "OnlineMapConfig()"),
           py::arg_v("graph_config", mmnav::GraphConfig(), "GraphConfig()"),
           py::arg_v("planner_config", mmnav::PlannerConfig(), "PlannerConfig()"),
           py::arg("algorithm") = "heading_astar",
           py::arg_v("config", OnlinePlannerConfig(), "OnlinePlannerConfig()"))
      .def(
          "insert",
          [](OnlinePlanner& self, const py::object& points, const py::object& pose, std::optional<double> stamp) {
            const mmnav::Points3 p = points_arg(points, "points");
            py::array_t<double, py::array::c_style | py::array::forcecast> a;
            try {
              a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(pose);
            } catch (const py::error_already_set&) {
            }
            const bool quat = a && a.ndim() == 1 && a.shape(0) == 7;
            const bool mat = a && a.ndim() == 2 && a.shape(0) == 4 && a.shape(1) == 4;
            if (!quat && !mat)
              throw py::value_error("sensor_pose must have shape (7,) [x, y, z, qw, qx, qy, qz] or (4, 4)" +
                                    (a ? ", got " + shape_text(a) : std::string()));
            if (stamp && !std::isfinite(*stamp)) throw py::value_error("stamp must be finite, got " + std::to_string(*stamp));
            const double s = stamp ? *stamp : std::numeric_limits<double>::quiet_NaN();
            Eigen::Matrix<double, 7, 1> q;
            Eigen::Matrix<double, 4, 4, Eigen::RowMajor> T;
            if (quat) std::copy(a.data(), a.data() + 7, q.data());
            else std::copy(a.data(), a.data() + 16, T.data());
            const Eigen::Matrix4d Tc = T;
            return interruptible([&](const mmnav::CancelCheck& cancel) {
              return quat ? self.insert(p, q, s, cancel) : self.insert(p, Tc, s, cancel);
            });
          },
          py::arg("points"), py::arg("sensor_pose"), py::arg("stamp") = py::none(),
          "OnlineMap.insert (same arguments and errors); the graph is updated on next use. Releases the GIL.")
      .def(
          "insert_prior",
          [](OnlinePlanner& self, const py::object& prior) {
            if (py::isinstance<mmnav::TraversabilityMap>(prior)) {
              const auto& tm = prior.cast<const mmnav::TraversabilityMap&>();
              return interruptible([&](const mmnav::CancelCheck& cancel) { return self.insert_prior(tm, cancel); });
            }
            const mmnav::Points3 p = points_arg(prior, "prior");
            return interruptible([&](const mmnav::CancelCheck& cancel) { return self.insert_prior(p, cancel); });
          },
          py::arg("prior"), "Seed with a prior cloud float64 (N, 3) [m] or a TraversabilityMap, without ray casting.")
      .def(
          "set_goal",
          [](OnlinePlanner& self, const py::object& goal, std::optional<double> heading) {
            self.set_goal(point_arg(goal, "goal"), heading);
          },
          py::arg("goal"), py::arg("goal_heading") = py::none(), "Goal (3,) [m] and optional heading [rad].")
      .def_property_readonly("has_goal", &OnlinePlanner::has_goal)
      .def_property_readonly("goal", [](const OnlinePlanner& self) -> std::optional<Eigen::Vector3d> {
        if (!self.has_goal()) return std::nullopt;
        return self.goal();
      }, "[m] (3,) goal, or None")
      .def_property_readonly("goal_heading", &OnlinePlanner::goal_heading)
      .def(
          "update_graph",
          [](OnlinePlanner& self) {
            return interruptible([&](const mmnav::CancelCheck& cancel) { return self.update_graph(cancel); });
          },
          "Brings the graph up to date with the map (snapshot + patch); returns GraphUpdateStats.")
      .def(
          "replan",
          [](OnlinePlanner& self, const py::object& start, std::optional<double> heading) {
            const Eigen::Vector3d s = point_arg(start, "start");
            return interruptible([&](const mmnav::CancelCheck& cancel) { return self.replan(s, heading, cancel); });
          },
          py::arg("start"), py::arg("start_heading") = py::none(),
          "Update the graph, then plan from start (3,) [m] to the goal; a PlanResult with plan()'s statuses.")
      .def(
          "path_blocked",
          [](OnlinePlanner& self, double horizon, const py::object& from) {
            std::optional<Eigen::Vector3d> p;
            if (!from.is_none()) p = point_arg(from, "from_point");
            return interruptible([&](const mmnav::CancelCheck& cancel) { return self.path_blocked(horizon, p, cancel); });
          },
          py::arg("horizon_m"), py::arg("from_point") = py::none(),
          "Is the current path, over horizon_m [m] ahead of from_point, no longer collision-free?")
      .def(
          "needs_replan",
          [](OnlinePlanner& self, const py::object& position, std::optional<double> heading) {
            const Eigen::Vector3d p = point_arg(position, "position");
            return std::string(mmnav::to_string(interruptible(
                [&](const mmnav::CancelCheck& cancel) { return self.needs_replan(p, heading, cancel); })));
          },
          py::arg("position"), py::arg("heading") = py::none(),
          "'new_goal', 'blocked', 'strayed' or 'none'.")
      .def("map_snapshot", [](const OnlinePlanner& self) { return self.snapshot(); },
           "A copy of the map the current graph was built from (a TraversabilityMap).")
      .def("graph",
           [](const OnlinePlanner& self) { return std::const_pointer_cast<mmnav::TraversabilityGraph>(self.graph_ptr()); },
           "The current graph (never edited: an update replaces it).")
      .def_property_readonly("last_plan", [](const OnlinePlanner& self) { return self.last_plan(); },
                             "a copy of the last replan's PlanResult")
      .def_property_readonly("current_plan",
                             [](const OnlinePlanner& self) -> std::optional<mmnav::PlanResult> {
                               if (!self.has_current_plan()) return std::nullopt;
                               return self.current_plan();
                             },
                             "the last found PlanResult (the path to follow), or None")
      .def_property_readonly("last_update", [](const OnlinePlanner& self) { return self.last_update(); })
      .def_property_readonly("num_replans", &OnlinePlanner::num_replans)
      .def_property_readonly("num_voxels", [](const OnlinePlanner& self) { return self.map().num_voxels(); })
      .def_property_readonly("algorithm", &OnlinePlanner::algorithm)
      .def_property_readonly("config", [](const OnlinePlanner& self) { return self.config(); })
      .def_property_readonly("robot", [](const OnlinePlanner& self) { return self.robot(); });
}

#include "mmnav/robot_profile.hpp"

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;

void bind_robot_profile(py::module_& m) {
  py::class_<mmnav::RobotProfile>(m, "RobotProfile",
                                  "Robot body box and mobility limits (C++ mmnav::RobotProfile). "
                                  "The Python dataclass mmnav.RobotProfile mirrors it.")
      .def(py::init<>())
      .def_readwrite("name", &mmnav::RobotProfile::name)
      .def_readwrite("length", &mmnav::RobotProfile::length, "[m] body x extent L_robot")
      .def_readwrite("width", &mmnav::RobotProfile::width, "[m] body y extent W_robot")
      .def_readwrite("height", &mmnav::RobotProfile::height, "[m] vertical clearance needed")
      .def_readwrite("max_step", &mmnav::RobotProfile::max_step, "[m] highest climbable step")
      .def_readwrite("max_slope", &mmnav::RobotProfile::max_slope, "[rad] steepest traversable slope")
      .def_readwrite("max_speed", &mmnav::RobotProfile::max_speed, "[m/s] top linear speed")
      .def_readwrite("max_yaw_rate", &mmnav::RobotProfile::max_yaw_rate, "[rad/s] top yaw rate")
      .def_readwrite("min_turning_radius", &mmnav::RobotProfile::min_turning_radius,
                     "[m] smallest unicycle turning radius, 0 = turns in place")
      .def_readwrite("unicycle", &mmnav::RobotProfile::unicycle)
      .def_readwrite("omnidirectional", &mmnav::RobotProfile::omnidirectional)
      .def_readwrite("aerial", &mmnav::RobotProfile::aerial)
      .def("circumscribed_radius", &mmnav::RobotProfile::circumscribed_radius,
           "[m] r_robot = sqrt((L/2)^2 + (W/2)^2), paper Sec. 2.1")
      .def("inscribed_radius", &mmnav::RobotProfile::inscribed_radius, "[m] min(L, W)/2")
      .def("validate", &mmnav::RobotProfile::validate, "Raises ValueError naming the bad field.")
      .def_static("builtin", &mmnav::RobotProfile::builtin, py::arg("name"))
      .def_static("builtin_names", &mmnav::RobotProfile::builtin_names);
}

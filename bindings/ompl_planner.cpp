// Bindings of cpp/include/mmnav/ompl_planner.hpp.  plan_ompl releases the
// GIL.  Must run after bind_planner (it returns the PlanResult registered there).
#include "interrupt.hpp"
#include "mmnav/ompl_planner.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;
using mmnav::OmplConfig;

void bind_ompl_planner(py::module_& m) {
  py::class_<OmplConfig>(m, "OmplConfig",
                         "Parameters of the OMPL comparison planners (C++ mmnav::OmplConfig); mirrored by the "
                         "Python dataclass mmnav.OmplConfig.")
      .def(py::init<>())
      .def_readwrite("budget", &OmplConfig::budget, "[s] wall-time budget of the whole query, > 0")
      .def_readwrite("seed", &OmplConfig::seed, "seed of the query's samplers and planner generators")
      .def_readwrite("state_space", &OmplConfig::state_space, "'auto', 'se2', 'dubins', 'reeds_shepp' or 'xyz'")
      .def_readwrite("turning_radius", &OmplConfig::turning_radius, "[m] Dubins/Reeds-Shepp radius; 0 = derive")
      .def_readwrite("objective", &OmplConfig::objective, "'mmnav' (Eq. 6 cost density) or 'length'")
      .def_readwrite("range", &OmplConfig::range, "[m] RRT*/RRT-Connect extension length; 0 = OMPL default")
      .def_readwrite("goal_bias", &OmplConfig::goal_bias, "[-] RRT* goal bias in [0, 1]")
      .def_readwrite("goal_tolerance", &OmplConfig::goal_tolerance, "[m] goal reach distance; < 0 = resolution/2")
      .def_readwrite("stop_at_first_solution", &OmplConfig::stop_at_first_solution,
                     "stop anytime planners at their first solution")
      .def("validate", &OmplConfig::validate, "Raises ValueError naming the bad field, its bound and value.");

  m.def(
      "plan_ompl",
      [](const mmnav::TraversabilityGraph& g, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
         std::optional<double> start_heading, std::optional<double> goal_heading, const std::string& algorithm,
         const OmplConfig& config, const mmnav::PlannerConfig& planner) {
        return mmnav_bindings::call_interruptible([&](const mmnav::CancelCheck& cancel) {
          return mmnav::plan_ompl(g, start, goal, start_heading, goal_heading, algorithm, config, planner, cancel);
        });
      },
      py::arg("graph"), py::arg("start"), py::arg("goal"), py::arg("start_heading") = py::none(),
      py::arg("goal_heading") = py::none(), py::arg("algorithm") = "ompl:rrtstar",
      py::arg_v("config", OmplConfig(), "OmplConfig()"),
      py::arg_v("planner", mmnav::PlannerConfig(), "PlannerConfig()"),
      "OMPL comparison planner ('ompl:rrtstar', 'ompl:bitstar', 'ompl:prmstar', 'ompl:rrtconnect') on the graph's "
      "map with its footprint check; the result's cost is evaluate_path's (Eq. 6). start, goal: float64 (3,) [m]; "
      "headings [rad] or None. Releases the GIL; Ctrl-C raises KeyboardInterrupt within milliseconds.");
  m.def("ompl_algorithms", &mmnav::ompl_algorithms, "Names plan_ompl accepts.");
  m.def("ompl_state_space", &mmnav::ompl_state_space, py::arg("graph"),
        py::arg_v("config", OmplConfig(), "OmplConfig()"),
        "State space 'auto' resolves to for this graph ('se2', 'dubins', 'reeds_shepp', 'xyz').");
  m.def("ompl_turning_radius", &mmnav::ompl_turning_radius, py::arg("robot"),
        py::arg_v("config", OmplConfig(), "OmplConfig()"),
        "[m] Dubins/Reeds-Shepp turning radius derived from the robot profile.");
}

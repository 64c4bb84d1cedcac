// mmnav._core: thin bindings over the C++ core.  One file per concept, each
// exposing bind_<concept>(module); this file calls them all, in dependency
// order (profiles and maps before the graphs and planners that take them).
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_robot_profile(py::module_& m);
void bind_cloud_io(py::module_& m);
void bind_traversability_map(py::module_& m);
void bind_online_map(py::module_& m);
void bind_online_planner(py::module_& m);
void bind_graph(py::module_& m);
void bind_planner(py::module_& m);
void bind_path_cost(py::module_& m);
void bind_ompl_planner(py::module_& m);
void bind_tiled_map(py::module_& m);
void bind_pursuit_kernels(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "mmnav C++ core: traversability map, graph, heading-aware A*.";
  // pybind11 translates std::invalid_argument to ValueError, message intact.
  bind_robot_profile(m);
  bind_cloud_io(m);
  bind_traversability_map(m);
  bind_online_map(m);  // after bind_traversability_map: takes its config, returns its map
  bind_graph(m);
  bind_planner(m);
  bind_path_cost(m);
  bind_ompl_planner(m);  // after bind_planner: returns its PlanResult
  bind_tiled_map(m);  // after bind_traversability_map: returns its map
  bind_pursuit_kernels(m);
  bind_online_planner(m);  // after the map, graph and planner bindings: takes their configs, returns their results
}

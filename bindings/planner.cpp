// Bindings of cpp/include/mmnav/plan_types.hpp (PlannerConfig, PlanResult),
// plan.hpp (plan) and hierarchical.hpp (CoarseGraph, build_coarse_graph).  The search releases the GIL; concurrent plans on one
// graph from several Python threads are safe.
#include "mmnav/hierarchical.hpp"
#include "mmnav/path_smoothing.hpp"
#include "mmnav/plan.hpp"
#include "mmnav/plan_types.hpp"

#include "interrupt.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;
using mmnav::PlannerConfig;
using mmnav::PlanResult;

void bind_planner(py::module_& m) {
  py::class_<PlannerConfig>(m, "PlannerConfig",
                            "Search parameters (C++ mmnav::PlannerConfig); mirrored by the Python dataclass "
                            "mmnav.PlannerConfig.")
      .def(py::init<>())
      .def_readwrite("heading_weight", &PlannerConfig::heading_weight, "w_psi of Eq. 4 [cost/rad]")
      .def_readwrite("terrain_weight", &PlannerConfig::terrain_weight, "w_slope of Eq. 5 [cost per step]")
      .def_readwrite("uphill_bias", &PlannerConfig::uphill_bias, "beta in [0, 1] of the non-negative Eq. 5")
      .def_readwrite("goal_heading_weight", &PlannerConfig::goal_heading_weight, "w_psi^goal of Eq. 7 [cost/rad]")
      .def_readwrite("goal_heading_mode", &PlannerConfig::goal_heading_mode, "'soft', 'hard' or 'ignore'")
      .def_readwrite("goal_heading_tolerance", &PlannerConfig::goal_heading_tolerance, "[rad] 'hard' tolerance")
      .def_readwrite("goal_turn_in_place", &PlannerConfig::goal_turn_in_place,
                     "'hard': an omnidirectional robot may turn in place at the goal")
      .def_readwrite("distance_heuristic", &PlannerConfig::distance_heuristic, "'grid' (octile) or 'euclidean' (Eq. 7)")
      .def_readwrite("heuristic_inflation", &PlannerConfig::heuristic_inflation, "eps >= 1; 1 = optimal")
      .def_readwrite("snap_tolerance", &PlannerConfig::snap_tolerance, "[m] endpoint snap distance")
      .def_readwrite("max_expansions", &PlannerConfig::max_expansions, "expansion limit -> status 'limit'")
      .def_readwrite("time_limit", &PlannerConfig::time_limit, "[s] time budget -> status 'limit'")
      .def_readwrite("smoothing", &PlannerConfig::smoothing,
                     "'arcs' (shortcuts, then arcs within the robot's turning limits), 'shortcut' or 'none'")
      .def_readwrite("hierarchical", &PlannerConfig::hierarchical,
                     "'auto', 'on' or 'off': coarse route, then the search in a corridor around it")
      .def_readwrite("hierarchical_block", &PlannerConfig::hierarchical_block, "k: fine cells per coarse block side")
      .def_readwrite("hierarchical_corridor", &PlannerConfig::hierarchical_corridor,
                     "r: corridor half-width around the coarse route [blocks]")
      .def_readwrite("hierarchical_min_vertices", &PlannerConfig::hierarchical_min_vertices,
                     "'auto': smallest graph planned hierarchically [vertices]")
      .def_readwrite("hierarchical_min_distance", &PlannerConfig::hierarchical_min_distance,
                     "'auto': shortest start-goal xy distance planned hierarchically [m]")
      .def("validate", &PlannerConfig::validate, "Raises ValueError naming the bad field, its bound and value.");

  py::class_<PlanResult>(m, "PlanResult", "Result of plan (C++ mmnav::PlanResult).")
      .def_property_readonly("status", [](const PlanResult& r) { return std::string(mmnav::to_string(r.status)); },
                             "'found', 'no_path', 'start_invalid', 'goal_invalid' or 'limit'")
      .def_readonly("algorithm", &PlanResult::algorithm)
      .def_readonly("message", &PlanResult::message)
      .def_readonly("path", &PlanResult::path, "float64 (K, 3) [m] the (smoothed) path, start to goal")
      .def_readonly("headings", &PlanResult::headings, "float64 (K,) [rad] heading at each waypoint")
      .def_readonly("vertices", &PlanResult::vertices, "int32 (K,) graph vertex under each waypoint (-1: none)")
      .def_readonly("cost", &PlanResult::cost, "Eq. 6 cost of path = cost_base + cost_heading + cost_slope")
      .def_readonly("lattice_path", &PlanResult::lattice_path, "float64 (L, 3) [m] the search's own path")
      .def_readonly("lattice_headings", &PlanResult::lattice_headings, "float64 (L,) [rad] headings of lattice_path")
      .def_readonly("lattice_vertices", &PlanResult::lattice_vertices, "int32 (L,) vertex indices of lattice_path")
      .def_readonly("lattice_cost", &PlanResult::lattice_cost, "the search's cost of lattice_path (its optimum)")
      .def_readonly("smoothing", &PlanResult::smoothing, "stage of path: 'arcs', 'shortcut' or 'none'")
      .def_readonly("smoothing_time_s", &PlanResult::smoothing_time_s, "[s] smoothing wall time (not in time_s)")
      .def_readonly("cost_base", &PlanResult::cost_base, "sum of C_base = c(v_n) + w_dist*l")
      .def_readonly("cost_heading", &PlanResult::cost_heading, "sum of C_head (Eq. 4) plus the goal heading term")
      .def_readonly("cost_slope", &PlanResult::cost_slope, "sum of C_slope (non-negative Eq. 5)")
      .def_readonly("goal_turn", &PlanResult::goal_turn, "[rad] signed in-place turn at the goal ('hard' mode)")
      .def_readonly("expansions", &PlanResult::expansions)
      .def_readonly("time_s", &PlanResult::time_s, "[s] query wall time")
      .def_readonly("time_to_first_solution", &PlanResult::time_to_first_solution,
                    "[s] query start to the first solution (OMPL planners); NaN for the graph searches")
      .def_readonly("start_vertex", &PlanResult::start_vertex)
      .def_readonly("goal_vertex", &PlanResult::goal_vertex)
      .def_readonly("start_distance", &PlanResult::start_distance, "[m] start to its snapped (or nearest) vertex")
      .def_readonly("goal_distance", &PlanResult::goal_distance, "[m] goal to its snapped (or nearest) vertex")
      .def_readonly("scratch_bytes", &PlanResult::scratch_bytes, "bytes of this thread's search buffers")
      .def_readonly("hierarchical", &PlanResult::hierarchical, "the query was planned hierarchically")
      .def_readonly("hierarchical_fallback", &PlanResult::hierarchical_fallback,
                    "hierarchical, and the corridor held no path: the answer is the whole graph's search")
      .def_readonly("coarse_time_s", &PlanResult::coarse_time_s, "[s] coarse search and corridor (in time_s)")
      .def_readonly("coarse_expansions", &PlanResult::coarse_expansions, "coarse vertices expanded")
      .def_readonly("corridor_vertices", &PlanResult::corridor_vertices, "fine vertices inside the corridor");

  py::class_<mmnav::CoarseGraph>(m, "CoarseGraph",
                                 "Coarse graph over a TraversabilityGraph (C++ mmnav::CoarseGraph, hierarchical.hpp): "
                                 "one vertex per connected part of a block of k x k cells.")
      .def_readonly("block", &mmnav::CoarseGraph::block, "k: fine cells per block side")
      .def_property_readonly("num_vertices", &mmnav::CoarseGraph::num_vertices)
      .def_property_readonly("num_edges", &mmnav::CoarseGraph::num_edges)
      .def_readonly("centroid", &mmnav::CoarseGraph::centroid, "float64 (C, 3) [m] mean fine vertex position")
      .def_property_readonly(
          "fine_to_coarse",
          [](const mmnav::CoarseGraph& c) {
            return py::array_t<std::int32_t>(static_cast<py::ssize_t>(c.fine_to_coarse.size()), c.fine_to_coarse.data());
          },
          "int32 (V,) coarse vertex of each fine vertex (a copy)")
      .def_readonly("build_time_s", &mmnav::CoarseGraph::build_time_s, "[s] build wall time")
      .def("memory_bytes", &mmnav::CoarseGraph::memory_bytes)
      .def("matches", &mmnav::CoarseGraph::matches, py::arg("graph"), "built from this graph");

  m.def(
      "build_coarse_graph",
      [](const mmnav::TraversabilityGraph& g, int block) {
        return mmnav_bindings::call_interruptible(
            [&](const mmnav::CancelCheck& cancel) { return mmnav::build_coarse_graph(g, block, cancel); });
      },
      py::arg("graph"), py::arg("block"),
      "Coarse graph of `graph` with blocks of `block` cells per side (hierarchical.hpp). Releases the GIL.");
  m.def("uses_hierarchical", &mmnav::uses_hierarchical, py::arg("graph"), py::arg("start"), py::arg("goal"),
        py::arg("algorithm"), py::arg("config"), "plan() plans this query hierarchically (hierarchical.hpp)");

  m.def(
      "plan",
      [](const mmnav::TraversabilityGraph& g, const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
         std::optional<double> start_heading, std::optional<double> goal_heading, const std::string& algorithm,
         const PlannerConfig& config, const py::object& coarse_arg) {
        const mmnav::CoarseGraph* coarse = coarse_arg.is_none() ? nullptr : coarse_arg.cast<const mmnav::CoarseGraph*>();
        return mmnav_bindings::call_interruptible([&](const mmnav::CancelCheck& cancel) {
          return mmnav::plan(g, start, goal, start_heading, goal_heading, algorithm, config, cancel, coarse);
        });
      },
      py::arg("graph"), py::arg("start"), py::arg("goal"), py::arg("start_heading") = py::none(),
      py::arg("goal_heading") = py::none(), py::arg("algorithm") = "heading_astar",
      py::arg_v("config", PlannerConfig(), "PlannerConfig()"), py::arg("coarse") = py::none(),
      "Heading-aware A* (paper Algorithm 1; step cost Eq. 6 = Eq. 1 + Eq. 4 + non-negative Eq. 5; heuristic Eq. 7) "
      "or a baseline ('astar', 'dijkstra'). start, goal: float64 (3,) [m]; headings [rad] or None. "
      "coarse: the graph's CoarseGraph to reuse for hierarchical queries (None: built when needed). "
      "Releases the GIL; Ctrl-C raises KeyboardInterrupt within milliseconds.");
  m.def("surface_height", &mmnav::surface_height, py::arg("graph"), py::arg("x"), py::arg("y"), py::arg("z_hint"),
        "[m] ground surface z at (x, y) [m]: bilinear over the cell centres on the level of the surface vertex "
        "near z_hint [m] (path_smoothing.hpp); z_hint off the surface and on aerial graphs");
  m.def("planner_algorithms", &mmnav::planner_algorithms);
  m.def("wrap_angle", &mmnav::wrap_angle, py::arg("angle"), "angle [rad] normalised to (-pi, pi]");
}

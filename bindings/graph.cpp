// Bindings of cpp/include/mmnav/graph.hpp (and footprint.hpp's use through
// the graph).  Array fields are read-only numpy views into the C++ graph
// (they keep it alive); copy them with numpy.array(x) to modify.
#include "mmnav/graph.hpp"
#include "interrupt.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;
using mmnav::GraphConfig;
using mmnav::TraversabilityGraph;

namespace {

// Read-only numpy view of `n` x `cols` elements at `ptr`, owned by `base`.
template <class T>
py::array_t<T> view(const T* ptr, py::ssize_t n, py::ssize_t cols, py::handle base) {
  py::array_t<T> a = cols == 0 ? py::array_t<T>({n}, {static_cast<py::ssize_t>(sizeof(T))}, ptr, base)
                          : py::array_t<T>({n, cols}, {static_cast<py::ssize_t>(sizeof(T)) * cols,
                                                       static_cast<py::ssize_t>(sizeof(T))},
                                           ptr, base);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

}  // namespace

void bind_graph(py::module_& m) {
  py::class_<GraphConfig>(m, "GraphConfig",
                          "Parameters of build_graph (C++ mmnav::GraphConfig); mirrored by the Python dataclass "
                          "mmnav.GraphConfig. Vertex cost (paper Eq. 1): c(v) = w_coll*A*exp(-(clearance/sigma)^2) "
                          "+ w_slope*theta/max_slope; the distance term w_dist*l (Eq. 2) is added per edge.")
      .def(py::init<>())
      .def_readwrite("collision_weight", &GraphConfig::collision_weight, "w_coll of Eq. 1 [-]")
      .def_readwrite("distance_weight", &GraphConfig::distance_weight, "w_dist of Eq. 1 [cost/m]")
      .def_readwrite("slope_weight", &GraphConfig::slope_weight, "w_slope of Eq. 1 [-]")
      .def_readwrite("collision_penalty", &GraphConfig::collision_penalty, "A, the largest soft collision penalty [-]")
      .def_readwrite("collision_decay", &GraphConfig::collision_decay, "sigma [m] of the soft penalty")
      .def_readwrite("clearance_search_radius", &GraphConfig::clearance_search_radius,
                     "[m] obstacles farther than this give no penalty (clearance reported as inf)")
      .def_readwrite("obstacle_margin", &GraphConfig::obstacle_margin, "[m] obstacle points are spheres of this radius")
      .def_readwrite("obstacle_min_height", &GraphConfig::obstacle_min_height,
                     "[m] obstacles lower than this above the surface are ignored; < 0 = robot.max_step")
      .def_readwrite("aerial_resolution", &GraphConfig::aerial_resolution, "[m] voxel edge of the aerial graph")
      .def_readwrite("aerial_min_altitude", &GraphConfig::aerial_min_altitude, "[m] lowest voxel centre above ground")
      .def_readwrite("aerial_max_altitude", &GraphConfig::aerial_max_altitude, "[m] highest voxel centre above ground")
      .def_readwrite("num_threads", &GraphConfig::num_threads, "OpenMP threads, 0 = default")
      .def_readwrite("headings", &GraphConfig::headings,
                     "ground graph heading slots H, one of 8, 16, 32 (lattice moves: 8-neighbourhood, plus knight "
                     "moves, plus (1, 3) and (2, 3) moves)")
      .def("validate", &GraphConfig::validate, "Raises ValueError naming the bad field, its bound and value.");

  py::class_<TraversabilityGraph, std::shared_ptr<TraversabilityGraph>>(
      m, "TraversabilityGraph",
      "Traversability graph T_G = (V, E) (paper Sec. 2.1). Immutable; safe to plan on from many threads. "
      "Arrays are read-only views.")
      .def_property_readonly("kind",
                             [](const TraversabilityGraph& g) {
                               return g.kind == mmnav::GraphKind::Ground ? "ground" : "aerial";
                             })
      .def_readonly("robot", &TraversabilityGraph::robot)
      .def_readonly("config", &TraversabilityGraph::config)
      .def_readonly("num_dirs", &TraversabilityGraph::num_dirs, "D: config.headings (ground) or 26 (aerial) lattice directions")
      .def_readonly("resolution", &TraversabilityGraph::resolution, "[m] lattice spacing")
      .def_property_readonly("origin", [](const TraversabilityGraph& g) { return py::make_tuple(g.x0, g.y0, g.z0); },
                             "[m] min corner (x0, y0, z0) of lattice cell (0, 0, 0)")
      .def_property_readonly("shape", [](const TraversabilityGraph& g) { return py::make_tuple(g.nx, g.ny, g.nz); },
                             "lattice cells (nx, ny, nz)")
      .def_property_readonly("num_vertices", &TraversabilityGraph::num_vertices)
      .def_property_readonly("num_edges", &TraversabilityGraph::num_edges, "directed edges")
      .def_property_readonly(
          "positions", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.positions.data(), g.positions.rows(), 3, self);
          },
          "float64 (V, 3) [m] vertex positions, world frame")
      .def_property_readonly(
          "cost", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.cost.data(), g.cost.size(), 0, self);
          },
          "float64 (V,) vertex part of Eq. 1 (collision + slope), >= 0")
      .def_property_readonly(
          "slope", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.slope.data(), g.slope.size(), 0, self);
          },
          "float64 (V,) [rad] theta of Eq. 3")
      .def_property_readonly(
          "normals", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.normals.data(), g.normals.rows(), 3, self);
          },
          "float64 (V, 3) unit upward surface normals")
      .def_property_readonly(
          "clearance", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.clearance.data(), g.clearance.size(), 0, self);
          },
          "float64 (V,) [m] distance to the nearest relevant obstacle minus the margin; inf beyond the search radius")
      .def_property_readonly(
          "heading_mask", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.heading_mask.data(), static_cast<py::ssize_t>(g.heading_mask.size()), 0, self);
          },
          "uint32 (V,) bit k set = oriented footprint free at heading slot k (slot_heading(k))")
      .def_property_readonly(
          "neighbors", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.neighbors.data(), g.num_vertices(), g.num_dirs, self);
          },
          "int32 (V, D) neighbour in lattice direction d, or -1")
      .def_property_readonly(
          "obstacles", [](py::object self) {
            const auto& g = self.cast<const TraversabilityGraph&>();
            return view(g.obstacles.data(), g.obstacles.rows(), 3, self);
          },
          "float64 (M, 3) [m] obstacle points the footprint is checked against")
      .def("edges", &TraversabilityGraph::edges, "int32 (E, 2) directed edges (u, v) (a copy)")
      .def("direction", &TraversabilityGraph::direction, py::arg("d"), "lattice offset (dx, dy, dz) of direction d")
      .def("direction_slot", &TraversabilityGraph::direction_slot, py::arg("d"),
           "heading slot k of direction d (ground: d), -1 if vertical")
      .def_property_readonly("num_headings", &TraversabilityGraph::num_headings,
                             "H: heading slots (config.headings ground, 8 aerial)")
      .def("slot_heading", &TraversabilityGraph::slot_heading, py::arg("k"),
           "[rad] heading of slot k in (-pi, pi]: atan2 of direction k's cell offset (ground), k*pi/4 (aerial)")
      .def(
          "nearest_vertex",
          [](const TraversabilityGraph& g, const Eigen::Vector3d& p, double radius) {
            double d = 0;
            const int v = g.nearest_vertex(p, radius, &d);
            return py::make_tuple(v, d);
          },
          py::arg("point"), py::arg("radius"),
          "(vertex, distance [m]): nearest vertex within radius [m] of point (3,) [m], vertex -1 if none "
          "(distance then to the nearest vertex overall, inf for an empty graph)")
      .def("footprint_free", &TraversabilityGraph::footprint_free, py::arg("vertex"), py::arg("heading"),
           "Exact (FCL) oriented-footprint test of the robot at vertex, heading [rad].")
      .def("rotation_free", &TraversabilityGraph::rotation_free, py::arg("vertex"), py::arg("from_heading"),
           py::arg("to_heading"),
           "The turning rule: can the robot rotate in place at vertex from from_heading to to_heading [rad] "
           "(shorter way round), the footprint clear at every heading of the arc?")
      .def("memory_bytes", &TraversabilityGraph::memory_bytes, "bytes held by the graph's arrays")
      .def("check", &TraversabilityGraph::check, "Raises ValueError if an invariant is broken.");

  m.def(
      "build_graph",
      [](const mmnav::TraversabilityMap& map, const mmnav::RobotProfile& robot, const GraphConfig& config) {
        return mmnav_bindings::call_interruptible([&](const mmnav::CancelCheck& cancel) {
          return std::make_shared<TraversabilityGraph>(mmnav::build_graph(map, robot, config, cancel));
        });
      },
      py::arg("tmap"), py::arg("robot"), py::arg_v("config", GraphConfig(), "GraphConfig()"),
      "Traversability graph of a TraversabilityMap (paper Sec. 2.1, Eqs. 1-3): ground graph on every free level "
      "(8-connected, step/slope limits, oriented footprint), or aerial voxel graph (26-connected) for an aerial "
      "robot. Raises ValueError for a bad config/profile or inconsistent map. Releases the GIL; Ctrl-C raises "
      "KeyboardInterrupt within milliseconds.");
  m.def(
      "save_graph",
      [](const TraversabilityGraph& g, const std::string& path) {
        py::gil_scoped_release release;
        mmnav::save_graph(g, path);
      },
      py::arg("graph"), py::arg("path"), "Write the graph to a binary file.");
  m.def(
      "load_graph",
      [](const std::string& path) {
        py::gil_scoped_release release;
        return std::make_shared<TraversabilityGraph>(mmnav::load_graph(path));
      },
      py::arg("path"), "Read a graph file; ValueError naming the file and the problem if it is missing or corrupt.");
  m.def(
      "heightmap_to_map",
      [](const Eigen::MatrixXd& elevation, std::optional<Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>> obstacle,
         double resolution, double x0, double y0, std::optional<mmnav::Points3> obstacle_points) {
        return mmnav::heightmap_to_map(elevation,
                                       obstacle ? *obstacle : Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>(),
                                       resolution, x0, y0, obstacle_points ? *obstacle_points : mmnav::Points3(0, 3));
      },
      py::arg("elevation"), py::arg("obstacle") = py::none(), py::arg("resolution") = 0.1, py::arg("x0") = 0.0,
      py::arg("y0") = 0.0, py::arg("obstacle_points") = py::none(),
      "Single-level TraversabilityMap from a height grid. elevation: float64 (ny, nx) [m], NaN = no surface; "
      "obstacle: uint8 (ny, nx), nonzero = obstacle cell; obstacle_points: float64 (M, 3) [m]. Slope (Eq. 3) and "
      "normals from central differences.");
}

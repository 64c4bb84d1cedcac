// Bindings of cpp/include/mmnav/pursuit_kernels.hpp: the per-step kernels of the
// Python controller and rollout.  Each call takes microseconds, so none releases
// the GIL (releasing and taking it back would cost more than the call).
#include "mmnav/pursuit_kernels.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <tuple>

namespace py = pybind11;
using mmnav::PathProjector;
using mmnav::TerrainGround;
using Vec = std::vector<double>;
using ProjectorState = std::tuple<Vec, Vec, Vec, Vec, Vec, Vec, Vec, Vec>;  // the constructor's arguments

void bind_pursuit_kernels(py::module_& m) {
  py::class_<PathProjector>(m, "PathProjector",
                            "The segments of a reference path for the controller's monotone forward projection "
                            "(C++ mmnav::PathProjector; docs/controller.md, step 1).")
      .def(py::init<std::vector<double>, std::vector<double>, std::vector<double>, std::vector<double>,
                    std::vector<double>, std::vector<double>, std::vector<double>, std::vector<double>>(),
           py::arg("arc_start"), py::arg("x"), py::arg("y"), py::arg("z"), py::arg("ux"), py::arg("uy"),
           py::arg("uz"), py::arg("length"),
           "Per segment: arc length at its start [m], start point [m], unit direction, length [m] (equal sizes).")
      .def("project_forward", &PathProjector::project_forward, py::arg("segment"), py::arg("progress"),
           py::arg("window"), py::arg("x"), py::arg("y"), py::arg("z"),
           "(segment, progress [m]): the nearest point to (x, y, z) [m] on the segments from `segment` that start "
           "within `window` [m] past `progress` [m], clamped to [progress, progress + window]; the progress never "
           "decreases.")
      .def("__len__", &PathProjector::size)
      .def(py::pickle(
          [](const PathProjector& p) {
            return ProjectorState(p.arc_start(), p.x(), p.y(), p.z(), p.ux(), p.uy(), p.uz(), p.length());
          },
          [](const ProjectorState& t) {
            return PathProjector(std::get<0>(t), std::get<1>(t), std::get<2>(t), std::get<3>(t), std::get<4>(t),
                                 std::get<5>(t), std::get<6>(t), std::get<7>(t));
          }));

  py::class_<TerrainGround>(m, "TerrainGround",
                            "Ground height and normal from surface vertices (C++ mmnav::TerrainGround, the query "
                            "of mmnav.TerrainSurface).")
      .def(py::init<const TerrainGround::Points&, const TerrainGround::Points&, double, double, int>(),
           py::arg("positions"), py::arg("normals"), py::arg("cell"), py::arg("level_gap"), py::arg("blend_cells"),
           "positions (V, 3) [m]; normals (V, 3), unit, pointing up; cell [m]; level_gap [m]; blend_cells in [1, 4].")
      .def("nearest", &TerrainGround::nearest, py::arg("x"), py::arg("y"), py::arg("z"),
           "Index of the vertex nearest (3D) to (x, y, z) [m].")
      .def(
          "ground",
          [](const TerrainGround& g, double x, double y, double z) {
            const auto r = g.ground(x, y, z);
            return std::make_tuple(r[0], r[1], r[2], r[3]);
          },
          py::arg("x"), py::arg("y"), py::arg("z"),
           "(z_ground [m], nx, ny, nz) at (x, y) [m]; z [m] picks the level.")
      .def("__len__", &TerrainGround::size);
}

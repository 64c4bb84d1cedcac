#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_traversability_map(py::module_& /*m*/) {}

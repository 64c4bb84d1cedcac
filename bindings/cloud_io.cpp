#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_cloud_io(py::module_& /*m*/) {}

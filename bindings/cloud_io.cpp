// Bindings of cpp/include/mmnav/cloud_io.hpp: PCD/PLY readers and writers.
// mmnav.io (python/mmnav/io.py) wraps them with the numpy/text formats.
#include "mmnav/cloud_io.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Python.h>

namespace py = pybind11;

void bind_cloud_io(py::module_& m) {
  // mmnav::FileNotFound -> FileNotFoundError; every other std::invalid_argument
  // -> ValueError (pybind11's default), message intact.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const mmnav::FileNotFound& e) {
      PyErr_SetString(PyExc_FileNotFoundError, e.what());
    }
  });

  py::enum_<mmnav::PcdEncoding>(m, "PcdEncoding", "Body encoding of a PCD file (its DATA line).")
      .value("ascii", mmnav::PcdEncoding::Ascii)
      .value("binary", mmnav::PcdEncoding::Binary)
      .value("binary_compressed", mmnav::PcdEncoding::BinaryCompressed);
  py::enum_<mmnav::CloudPrecision>(m, "CloudPrecision", "Scalar type of x, y, z when writing.")
      .value("float32", mmnav::CloudPrecision::Float32)
      .value("float64", mmnav::CloudPrecision::Float64);

  const char* read_doc_tail =
      "Returns a float64 array of shape (N, 3) [m], coordinates as stored in the file "
      "(no VIEWPOINT applied); NaN/Inf rows are kept. Raises FileNotFoundError for a "
      "missing file and ValueError naming the file and the problem for anything else "
      "(directory, empty, truncated, malformed header, missing x/y/z, non-numeric text).";
  m.def(
      "read_pcd",
      [](const std::string& path) {
        py::gil_scoped_release release;
        return mmnav::read_pcd(path);
      },
      py::arg("path"),
      (std::string("Read the x, y, z fields of a PCD file (ascii, binary or binary_compressed) "
                   "through PCL, after checking its header and body size. ") +
       read_doc_tail)
          .c_str());
  m.def(
      "read_ply",
      [](const std::string& path) {
        py::gil_scoped_release release;
        return mmnav::read_ply(path);
      },
      py::arg("path"),
      (std::string("Read the x, y, z properties of the 'vertex' element of a PLY file (ascii or "
                   "binary) through PCL, after checking its header and body size. ") +
       read_doc_tail)
          .c_str());
  m.def(
      "read_cloud",
      [](const std::string& path) {
        py::gil_scoped_release release;
        return mmnav::read_cloud(path);
      },
      py::arg("path"), "read_pcd or read_ply by the (case-insensitive) extension .pcd / .ply.");
  m.def(
      "write_pcd",
      [](const std::string& path, const Eigen::Ref<const mmnav::Points3>& points, mmnav::PcdEncoding encoding,
         mmnav::CloudPrecision precision) {
        py::gil_scoped_release release;
        mmnav::write_pcd(path, points, encoding, precision);
      },
      py::arg("path"), py::arg("points"),
      py::arg_v("encoding", mmnav::PcdEncoding::BinaryCompressed, "PcdEncoding.binary_compressed"),
      py::arg_v("precision", mmnav::CloudPrecision::Float64, "CloudPrecision.float64"),
      "Write points (float64 array of shape (N, 3) [m], C-contiguous) as a PCD file with "
      "fields x y z through PCL's PCDWriter. precision float64 ('F 8') is lossless; float32 "
      "('F 4') is the common PCL convention. Raises ValueError naming the file if it cannot "
      "be written.");
  m.def(
      "write_ply",
      [](const std::string& path, const Eigen::Ref<const mmnav::Points3>& points, bool binary,
         mmnav::CloudPrecision precision) {
        py::gil_scoped_release release;
        mmnav::write_ply(path, points, binary, precision);
      },
      py::arg("path"), py::arg("points"), py::arg("binary") = true,
      py::arg_v("precision", mmnav::CloudPrecision::Float64, "CloudPrecision.float64"),
      "Write points (float64 array of shape (N, 3) [m]) as a PLY file with one 'vertex' "
      "element of properties x y z (binary_little_endian, or ascii when binary=False).");
}

// Point cloud files: PCD (ascii, binary, binary_compressed) and PLY (ascii,
// binary little/big endian), read through PCL's readers.  Public API only;
// PCL stays inside cpp/src/cloud_io.cpp.
//
// Frames and units: coordinates are returned exactly as stored in the file
// (the file's own frame, metres by convention), widened to float64.  A PCD
// VIEWPOINT (sensor pose) is not applied.  Rows whose coordinates are NaN or
// Inf are kept as they are; build_map() drops and counts them.
//
// Every failure is reported as an exception whose message names the file and
// what is wrong; nothing is printed and nothing crashes.  PCL's readers are
// fragile on corrupt input, so each file's header (and, for ascii and
// binary bodies, its size or tokens) is checked here before PCL sees it.
//
// Thread safety: the functions keep no state; concurrent calls on different
// files are safe.
#pragma once

#include "mmnav/types.hpp"

#include <Eigen/Core>

#include <stdexcept>
#include <string>

namespace mmnav {

/// Thrown when a cloud file does not exist (Python: FileNotFoundError).
/// Derives from std::invalid_argument so that a caller catching bad input
/// in general catches it too.
class FileNotFound : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Body encoding of a PCD file (the DATA header line).
enum class PcdEncoding {
  Ascii,             ///< "DATA ascii": one text line per point
  Binary,            ///< "DATA binary": packed little-endian records
  BinaryCompressed,  ///< "DATA binary_compressed": LZF-compressed, fields stored column by column
};

/// Scalar type used for x, y, z when writing.
enum class CloudPrecision {
  Float32,  ///< "F 4" / "float": the common PCL convention, ~7 significant digits
  Float64,  ///< "F 8" / "double": lossless for float64 input (e.g. UTM coordinates)
};

/// Reads the x, y, z fields of a PCD file of any encoding.  Fields may be
/// F (4 or 8 bytes), I or U (1, 2, 4 or 8 bytes); other fields are ignored.
/// Returns (N,3) float64 with N = the file's POINTS (WIDTH*HEIGHT), an
/// organised cloud flattened row by row.  Throws FileNotFound for a missing
/// file and std::invalid_argument for anything else (directory, empty or
/// truncated file, malformed header, missing x/y/z, non-numeric ascii, ...).
Points3 read_pcd(const std::string& path);

/// Reads the x, y, z properties of the "vertex" element of a PLY file
/// (ascii, binary_little_endian or binary_big_endian).  Same return value and
/// errors as read_pcd().
Points3 read_ply(const std::string& path);

/// Dispatches on the (case-insensitive) extension: ".pcd" or ".ply".
/// Throws std::invalid_argument for any other extension.
Points3 read_cloud(const std::string& path);

/// Writes `points` ((N,3), any values including NaN) as a PCD file with
/// fields x y z through PCL's PCDWriter.  N = 0 writes a valid empty cloud.
/// Throws std::invalid_argument naming the file if it cannot be written.
void write_pcd(const std::string& path, const Eigen::Ref<const Points3>& points,
               PcdEncoding encoding = PcdEncoding::BinaryCompressed,
               CloudPrecision precision = CloudPrecision::Float64);

/// Writes `points` as a PLY file with one "vertex" element of properties
/// x y z (binary_little_endian when `binary`, else ascii).
void write_ply(const std::string& path, const Eigen::Ref<const Points3>& points, bool binary = true,
               CloudPrecision precision = CloudPrecision::Float64);

}  // namespace mmnav

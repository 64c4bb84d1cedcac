// cloud_io: PCD/PLY round trips through PCL, the real files in tests/data, and the
// error contract (FileNotFound for a missing file, std::invalid_argument
// naming the file otherwise).  The full bad-input catalogue lives in
// tests/python/test_io.py.
#include "mmnav/cloud_io.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <random>
#include <string>

#include <unistd.h>

namespace fs = std::filesystem;
using mmnav::CloudPrecision;
using mmnav::PcdEncoding;
using mmnav::Points3;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("mmnav_test_cloud_io_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir / name;
}

Points3 random_cloud(int n, double offset) {
  std::mt19937 rng(42);
  std::normal_distribution<double> g(0.0, 10.0);
  Points3 p(n, 3);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) p(i, k) = offset + g(rng);
  p(3, 1) = std::numeric_limits<double>::quiet_NaN();
  return p;
}

bool same(const Points3& a, const Points3& b) {
  if (a.rows() != b.rows()) return false;
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (int k = 0; k < 3; ++k) {
      const double x = a(i, k), y = b(i, k);
      if (!(x == y || (std::isnan(x) && std::isnan(y)))) return false;
    }
  return true;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

class PcdRoundTrip : public ::testing::TestWithParam<PcdEncoding> {};

TEST_P(PcdRoundTrip, Float64IsLosslessFloat32RoundsLikeFloat) {
  const Points3 pts = random_cloud(500, 5.4e6);  // UTM-sized northings
  const std::string path = scratch("rt.pcd").string();
  mmnav::write_pcd(path, pts, GetParam(), CloudPrecision::Float64);
  EXPECT_TRUE(same(mmnav::read_pcd(path), pts));
  mmnav::write_pcd(path, pts, GetParam(), CloudPrecision::Float32);
  Points3 rounded = pts.cast<float>().cast<double>();
  EXPECT_TRUE(same(mmnav::read_cloud(path), rounded));
}

INSTANTIATE_TEST_SUITE_P(AllEncodings, PcdRoundTrip,
                         ::testing::Values(PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed));

TEST(CloudIo, PlyRoundTripAsciiAndBinary) {
  const Points3 pts = random_cloud(300, -12.0);
  const std::string path = scratch("rt.ply").string();
  for (bool binary : {true, false}) {
    mmnav::write_ply(path, pts, binary, CloudPrecision::Float64);
    EXPECT_TRUE(same(mmnav::read_ply(path), pts)) << "binary=" << binary;
  }
}

TEST(CloudIo, ReadsIsprsSample) {
  // PointCloudLibrary/data terrain/samp11-utm.pcd (ISPRS filter test, BSD-3):
  // binary_compressed, float32 UTM coordinates.
  const Points3 p = mmnav::read_pcd(std::string(MMNAV_TEST_DATA_DIR) + "/isprs_terrain/samp11-utm.pcd");
  ASSERT_EQ(p.rows(), 38010);
  EXPECT_TRUE(p.allFinite());
  EXPECT_GT(p.col(0).minCoeff(), 4e5);
  EXPECT_LT(p.col(1).maxCoeff(), 6e6);
}

TEST(CloudIo, MissingFileThrowsFileNotFound) {
  EXPECT_THROW(mmnav::read_pcd(scratch("absent.pcd").string()), mmnav::FileNotFound);
  EXPECT_THROW(mmnav::read_ply(scratch("absent.ply").string()), mmnav::FileNotFound);
}

TEST(CloudIo, TruncatedBinaryNamesFileAndSizes) {
  const Points3 pts = random_cloud(100, 0.0);
  const std::string path = scratch("trunc.pcd").string();
  mmnav::write_pcd(path, pts, PcdEncoding::Binary, CloudPrecision::Float32);
  fs::resize_file(path, 300);
  const std::string msg = message_of([&] { mmnav::read_pcd(path); });
  EXPECT_NE(msg.find("trunc.pcd"), std::string::npos) << msg;
  EXPECT_NE(msg.find("truncated: 100 points of 12 bytes need 1200 bytes"), std::string::npos) << msg;
}

TEST(CloudIo, MissingZFieldAndUnknownExtension) {
  const std::string path = scratch("noz.pcd").string();
  std::ofstream(path) << "FIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2\n";
  EXPECT_NE(message_of([&] { mmnav::read_pcd(path); }).find("no 'z' field"), std::string::npos);
  EXPECT_NE(message_of([&] { mmnav::read_cloud(scratch("c.las").string()); }).find("unsupported extension"),
            std::string::npos);
}

TEST(CloudIo, WriterRefusesMissingDirectory) {
  const Points3 pts = random_cloud(10, 0.0);
  const std::string path = (scratch("x").parent_path() / "no_dir" / "c.pcd").string();
  EXPECT_NE(message_of([&] { mmnav::write_pcd(path, pts); }).find("does not exist"), std::string::npos);
}

// Regression, found by fuzz_pcd (libFuzzer, CI run of 2026-12-12): PCL's
// header parser reads on past the DATA line and takes any line beginning
// with a header keyword as more header.  Data bytes reading "COUNT /4 4 4 4"
// made PCL crash (out-of-bounds read); "SIZE 4 4 4 4" made it silently
// re-declare the fields and return garbage coordinates.  Both are refused
// now, naming the line; real data after empty or '#' lines still reads.
TEST(CloudIo, HeaderKeywordsAfterTheDataLineAreRefusedNotMisread) {
  const std::string header =
      "# .PCD v0.7\nFIELDS x y z _\nSIZE 4 4 4 1\nTYPE F F F U\nCOUNT 1 1 1 4\n"
      "WIDTH 2\nHEIGHT 2\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA binary\n";
  std::string records;  // 4 points (i, i+1, i+2) [m] as float32 + 4 padding bytes
  for (int i = 0; i < 4; ++i) {
    for (int k = 0; k < 3; ++k) {
      const float v = static_cast<float>(3 * i + k);
      records.append(reinterpret_cast<const char*>(&v), 4);
    }
    records.append(4, '\0');
  }
  const std::string path = scratch("after_data.pcd").string();
  const auto write = [&](const std::string& body) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << header << body;
  };
  // The fuzzer's input, trimmed: PCL crashed on it.
  write("\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT /4 4 4 4\n\n1" + std::string(6, '\0'));
  std::string msg = message_of([&] { mmnav::read_pcd(path); });
  EXPECT_NE(msg.find("after_data.pcd': PCD data line 2 after the DATA line begins with the header keyword SIZE"),
            std::string::npos) << msg;
  // A re-declared SIZE that PCL would silently honour.
  write("SIZE 4 4 4 4\n" + records);
  msg = message_of([&] { mmnav::read_pcd(path); });
  EXPECT_NE(msg.find("line 1 after the DATA line begins with the header keyword SIZE"), std::string::npos) << msg;
  // Keywords match as prefixes, after comments and blank lines, as in PCL.
  write("\n# note\n\n  POINTSX 1\n" + records);
  msg = message_of([&] { mmnav::read_pcd(path); });
  EXPECT_NE(msg.find("line 4 after the DATA line begins with the header keyword POINTS"), std::string::npos) << msg;
  // The data itself starts with bytes that are neither: it reads exactly.
  write(records);
  const Points3 pts = mmnav::read_pcd(path);
  ASSERT_EQ(pts.rows(), 4);
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(pts(i, k), 3 * i + k);
}

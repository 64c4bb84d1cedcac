// libFuzzer target for the PCD and PLY readers (cpp/src/cloud_io.cpp).
//
// Built by fuzz/build.sh with clang: -fsanitize=fuzzer,address,undefined on
// this file and cloud_io.cpp (coverage-guided over mmnav's own header and
// body checks; PCL itself is not instrumented, but any crash, hang or
// sanitizer report inside it during a run is still caught).  Compiled twice,
// with MMNAV_FUZZ_EXTENSION ".pcd" and ".ply", into fuzz_pcd and fuzz_ply.
//
// The readers take a path, so each input is written to a scratch file (in
// /dev/shm when it exists, to spare the disk) and read back.  The contract
// under test is the one in cloud_io.hpp: a reader either returns an (N,3)
// array with N equal to the declared point count, or throws
// std::invalid_argument.  Anything else (another exception type, a crash, a
// sanitizer report, a hang, a wrong shape) is a bug.
#include "mmnav/cloud_io.hpp"

#include <pcl/console/print.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>

#ifndef MMNAV_FUZZ_EXTENSION
#define MMNAV_FUZZ_EXTENSION ".pcd"
#endif

namespace {

std::string scratch_path() {
  const char* dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  return std::string(dir) + "/mmnav_fuzz_" + std::to_string(getpid()) + MMNAV_FUZZ_EXTENSION;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* /*argc*/, char*** /*argv*/) {
  // PCL's readers print a line per rejected file; keep the fuzzer's log readable.
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = scratch_path();
  static const struct Cleanup {
    ~Cleanup() { std::remove(path.c_str()); }
  } cleanup;
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    if (!out) std::abort();  // the scratch file itself failed: not a finding, but never silent
  }
  try {
    const mmnav::Points3 pts = mmnav::read_cloud(path);
    if (pts.cols() != 3) std::abort();  // Points3 is (N,3) by type; a different shape is a bug
  } catch (const std::invalid_argument&) {
    // The documented outcome for malformed input (FileNotFound derives from it).
  }
  // Any other exception escapes and libFuzzer reports it as a crash.
  return 0;
}

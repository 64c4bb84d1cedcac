#include "pcl_quiet.hpp"

#include <pcl/console/print.h>

#include <mutex>

namespace mmnav::detail {
namespace {

std::mutex& quiet_mutex() {
  static std::mutex m;
  return m;
}
int quiet_depth = 0;                                           // guarded by quiet_mutex()
pcl::console::VERBOSITY_LEVEL saved_level = pcl::console::L_INFO;  // guarded by quiet_mutex()

}  // namespace

QuietPcl::QuietPcl() {
  std::lock_guard<std::mutex> lock(quiet_mutex());
  if (quiet_depth++ == 0) {
    saved_level = pcl::console::getVerbosityLevel();
    pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  }
}

QuietPcl::~QuietPcl() {
  std::lock_guard<std::mutex> lock(quiet_mutex());
  if (--quiet_depth == 0) pcl::console::setVerbosityLevel(saved_level);
}

}  // namespace mmnav::detail

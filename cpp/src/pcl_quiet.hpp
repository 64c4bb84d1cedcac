// PCL writes its warnings and errors to stderr; mmnav reports through return
// values and exceptions instead, so every call into PCL runs under QuietPcl.
// Internal header (cpp/src only).
#pragma once

namespace mmnav::detail {

/// While at least one QuietPcl is alive (in any thread), PCL's console
/// verbosity is L_ALWAYS, i.e. PCL prints nothing; the level the process had
/// before the first one is restored when the last one ends, so a host
/// program's own PCL logging is left as it was outside mmnav's calls.
class QuietPcl {
 public:
  QuietPcl();
  ~QuietPcl();
  QuietPcl(const QuietPcl&) = delete;
  QuietPcl& operator=(const QuietPcl&) = delete;
};

}  // namespace mmnav::detail

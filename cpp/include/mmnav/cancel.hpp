// Cooperative cancellation of long calls (build_map, build_graph, plan).
//
// A caller that wants to be able to stop a long call passes a CancelCheck: a
// function returning true once the call should be abandoned (a Ctrl-C seen by
// the Python binding, a deadline, a robot's emergency stop).  The long loops
// poll it through a CancelToken every few milliseconds, and the call ends by
// throwing mmnav::Cancelled at the next point where unwinding is safe.  The
// core stays free of Python: the Python binding supplies a check that takes
// the GIL for a moment and calls PyErr_CheckSignals() (bindings/cancel.hpp).
//
// Threading contract:
//  * the CancelCheck runs only on the thread that called the long function
//    (the token's owner), never on an OpenMP worker, at most once per
//    `period`; it may take locks (the GIL) and must not throw;
//  * CancelToken::cancelled() may be called from any thread: workers see the
//    latched result of the owner's last check, so a parallel loop can skip
//    its remaining iterations once cancelled;
//  * throw_if_cancelled() must only be called outside OpenMP parallel
//    regions (an exception may not leave one).
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <stdexcept>
#include <thread>
#include <utility>

namespace mmnav {

/// Thrown by a long call whose CancelCheck returned true.  A runtime_error,
/// not an invalid_argument: the input was fine, the caller gave up.  The
/// Python binding turns it back into the exception that caused it
/// (KeyboardInterrupt for Ctrl-C).
class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("mmnav: the call was cancelled") {}
  using std::runtime_error::runtime_error;
};

/// Returns true when the call should stop.  Empty = never cancel.
using CancelCheck = std::function<bool()>;

/// Rate-limited poller of one CancelCheck, created by the long call itself
/// (its creating thread is the owner that runs the check).
class CancelToken {
 public:
  /// Default period between two runs of the check: short enough to answer
  /// Ctrl-C well within 0.5 s, long enough that polling costs nothing.
  static constexpr std::chrono::microseconds kDefaultPeriod{2000};

  explicit CancelToken(CancelCheck check = {}, std::chrono::microseconds period = kDefaultPeriod)
      : check_(std::move(check)),
        period_(period),
        owner_(std::this_thread::get_id()),
        next_(std::chrono::steady_clock::now()) {}

  CancelToken(const CancelToken&) = delete;
  CancelToken& operator=(const CancelToken&) = delete;

  /// True if a check may ever cancel this call.
  bool active() const noexcept { return static_cast<bool>(check_); }

  /// Polls: on the owner thread, runs the check when `period` has passed
  /// since the last run; on any thread, returns whether a run said "cancel".
  /// Never throws.
  bool cancelled() noexcept {
    if (!check_) return false;
    if (cancelled_.load(std::memory_order_relaxed)) return true;
    if (std::this_thread::get_id() != owner_) return false;
    const auto now = std::chrono::steady_clock::now();
    if (now < next_) return false;
    next_ = now + period_;
    bool stop = false;
    try {
      stop = check_();
    } catch (...) {
      stop = true;  // a failing check cannot be trusted to say "go on"
    }
    if (stop) cancelled_.store(true, std::memory_order_relaxed);
    return stop;
  }

  /// For a hot loop's iteration `i`: polls as cancelled() when i is a
  /// multiple of 256, otherwise only reads the latched result (one relaxed
  /// load, no clock read).  Any thread; never throws.
  bool cancelled_at(long long i) noexcept {
    if ((i & 255) == 0) return cancelled();
    return cancelled_.load(std::memory_order_relaxed);
  }

  /// Polls and throws Cancelled if the call must stop.  Outside OpenMP
  /// parallel regions only.
  void throw_if_cancelled() {
    if (cancelled()) throw Cancelled();
  }

 private:
  CancelCheck check_;
  std::chrono::microseconds period_;
  std::thread::id owner_;
  std::chrono::steady_clock::time_point next_;  // owner thread only
  std::atomic<bool> cancelled_{false};
};

}  // namespace mmnav

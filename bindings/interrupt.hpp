// Ctrl-C for long calls made without the GIL (build_map, plan).
//
// call_interruptible(f) runs f(check) with the GIL released, where `check` is
// a mmnav::CancelCheck that the core polls every few milliseconds on the
// calling thread (cpp/include/mmnav/cancel.hpp).  The check takes the GIL for
// a moment and runs PyErr_CheckSignals(): when a signal handler raised (the
// default SIGINT handler raises KeyboardInterrupt), the Python error is kept
// and the check says "cancel"; the core then unwinds with mmnav::Cancelled
// and the kept error is raised in Python in its place.  So Ctrl-C, or any
// exception a user's signal handler raises, ends the call within a few
// milliseconds of the core's next poll.
//
// Signals are only handled on Python's main thread; on other threads the
// check is not installed (a worker thread's call is never interrupted by a
// signal, as in Python itself).
#pragma once

#include "mmnav/cancel.hpp"

#include <pybind11/pybind11.h>

#include <memory>
#include <utility>

namespace mmnav_bindings {

namespace detail {
inline bool on_python_main_thread() {
  namespace py = pybind11;
  static const unsigned long main_ident =
      py::module_::import("threading").attr("main_thread")().attr("ident").cast<unsigned long>();
  return PyThread_get_thread_ident() == main_ident;
}
}  // namespace detail

/// Runs f(mmnav::CancelCheck) with the GIL released (call with the GIL held).
/// Returns what f returns; raises the Python exception of a signal handler
/// (KeyboardInterrupt for Ctrl-C) if f was cancelled by one.
template <class F>
auto call_interruptible(F&& f) -> decltype(f(mmnav::CancelCheck{})) {
  namespace py = pybind11;
  struct State {
    std::unique_ptr<py::error_already_set> error;  // written with the GIL held
  };
  auto state = std::make_shared<State>();
  mmnav::CancelCheck check;
  if (detail::on_python_main_thread()) {
    check = [state]() -> bool {
      py::gil_scoped_acquire gil;
      if (PyErr_CheckSignals() == 0) return false;
      state->error = std::make_unique<py::error_already_set>();  // fetches (and clears) the error
      return true;
    };
  }
  try {
    py::gil_scoped_release release;
    return f(check);
  } catch (const mmnav::Cancelled&) {
    // The GIL is held again here (release's destructor ran while unwinding).
    if (state->error) throw py::error_already_set(*state->error);
    throw;
  }
}

}  // namespace mmnav_bindings

#!/usr/bin/env bash
# The C++ suite under AddressSanitizer (with LeakSanitizer) and
# UndefinedBehaviorSanitizer.  Configures and builds build/sanitize with
# -DMMNAV_SANITIZE=ON (core library and gtests; the Python module is not
# built: a sanitized extension would need the ASan runtime preloaded into the
# interpreter) and runs its ctest suite.  Any sanitizer report fails:
#   * every runtime halts on the first error (halt_on_error / abort_on_error,
#     -fno-sanitize-recover=all at compile time), so the test fails;
#   * the reports are also written to $BUILD/sanitizer-logs/ (ASan, LSan) and
#     looked for in ctest's full log (UBSan, which prints to stderr next to
#     ASan); a report found there fails this script even if its test passed.
# Usage: tests/sanitize.sh [build-dir [ctest args...]]   (default build/sanitize)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD=${1:-build/sanitize}
[ $# -gt 0 ] && shift
CTEST_ARGS=("$@")
export CMAKE_BUILD_PARALLEL_LEVEL=${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc 2>/dev/null || echo 2)}
log() { printf '\033[1m[sanitize]\033[0m %s\n' "$*" >&2; }

start=$(date +%s)
log "configuring $BUILD (ASan + UBSan, RelWithDebInfo, no Python module)"
cmake -S "$ROOT" -B "$BUILD" -DMMNAV_SANITIZE=ON -DMMNAV_BUILD_PYTHON=OFF -DMMNAV_BUILD_TESTS=ON \
  -DMMNAV_BUILD_BENCHMARKS=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null

LOGS="$ROOT/$BUILD/sanitizer-logs"
rm -rf "$LOGS"
mkdir -p "$LOGS"
# detect_leaks: LeakSanitizer at exit of every test program.
# abort_on_error / halt_on_error: the first report ends the program non-zero.
# log_path: a copy of each report, checked below (tests that fork or swallow
# the exit status cannot hide one).
# suppressions: tests/sanitizer/lsan.supp, each entry justified there.
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:halt_on_error=1:detect_stack_use_after_return=1:check_initialization_order=1:log_path=$LOGS/asan"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:log_path=$LOGS/ubsan"
export LSAN_OPTIONS="suppressions=$ROOT/tests/sanitizer/lsan.supp:print_suppressions=0"

log "building (the gtest programs are listed under the sanitizers at build time too)"
cmake --build "$BUILD"
built=$(date +%s)
log "build took $((built - start)) s"
if [ -n "${MMNAV_SANITIZE_BUILD_ONLY:-}" ]; then
  exit 0
fi

# Wall-clock bound tests are left out here (they still run unsanitized in
# ./dev.sh test): ASan and UBSan slow every call 2-3x, so a "within 10% of
# the time budget" assertion would measure the sanitizer, not the code.
# Nothing else is excluded.
EXCLUDE=${MMNAV_SANITIZE_EXCLUDE:-OmplPlanner.BudgetsHonouredWithinTenPercent}

status=0
ctest --test-dir "$BUILD" --output-on-failure --no-tests=error --timeout 900 -j "$CMAKE_BUILD_PARALLEL_LEVEL" \
  -E "$EXCLUDE" "${CTEST_ARGS[@]}" || status=$?
log "ctest took $(( $(date +%s) - built )) s (exit $status)"

# Reports that did not end up in a log file (UBSan prints to stderr when it
# shares the process with ASan) are caught in ctest's full log, which keeps
# the output of passing tests too.
pattern='ERROR: (Address|Leak)Sanitizer|runtime error:|SUMMARY: (Address|Leak|UndefinedBehavior)Sanitizer'
if grep -aEq "$pattern" "$BUILD/Testing/Temporary/LastTest.log" 2>/dev/null; then
  log "sanitizer report in the ctest log:"
  grep -aE -B2 -A20 "$pattern" "$BUILD/Testing/Temporary/LastTest.log" | head -n 80 >&2
  status=1
fi
shopt -s nullglob
reports=("$LOGS"/*)
if [ ${#reports[@]} -gt 0 ]; then
  log "sanitizer reports found (${#reports[@]} file(s)):"
  for f in "${reports[@]}"; do
    echo "=== $f" >&2
    head -n 60 "$f" >&2
  done
  status=1
fi
if [ "$status" -ne 0 ]; then
  log "FAILED"
  exit "$status"
fi
log "clean: no ASan, LSan or UBSan report"

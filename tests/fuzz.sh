#!/usr/bin/env bash
# Bounded coverage-guided fuzzing of the cloud loaders (part of ./dev.sh test).
# Three targets:
#   fuzz_pcd, fuzz_ply  libFuzzer + ASan/UBSan on the C++ readers
#                       (fuzz/fuzz_cloud_io.cpp, built by fuzz/build.sh)
#   load_cloud          atheris on mmnav.load_cloud (npy, xyz/txt/csv and,
#                       through the binding, pcd/ply): fuzz/fuzz_load_cloud.py
# Each starts from the committed seeds in fuzz/corpus/ (copied to a scratch
# corpus, so the committed one never changes).  Any crash, sanitizer report,
# undocumented exception, timeout (> 10 s per input) or out-of-memory
# (> 2 GiB) fails this script; the input that caused it is kept under
# $OUT/artifacts/ and printed (base64) so it can become a regression test.
# Two modes:
#   default       reproducible: a fixed seed (MMNAV_FUZZ_SEED, 1) and a fixed
#                 number of executions per target (MMNAV_FUZZ_RUNS: 300000 for
#                 the C++ targets, a tenth of it for the slower Python one), so
#                 a run that passes here passes in CI, and a finding reproduces.
#                 About 20 s per C++ target, 40 s for the Python one.
#   exploration   MMNAV_FUZZ_SECONDS=N: N seconds per target from a random
#                 seed, to look for new findings; keep what it finds as a
#                 regression test and as a seed in fuzz/corpus/.
# Usage: tests/fuzz.sh   (env: MMNAV_VENV, MMNAV_FUZZ_SEED, MMNAV_FUZZ_RUNS, MMNAV_FUZZ_SECONDS, MMNAV_FUZZ_DIR)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV=${MMNAV_VENV:-$ROOT/.venv}
SECONDS_PER_TARGET=${MMNAV_FUZZ_SECONDS:-}
RUNS=${MMNAV_FUZZ_RUNS:-300000}
SEED=${MMNAV_FUZZ_SEED:-1}
OUT=${MMNAV_FUZZ_DIR:-$ROOT/build/fuzz}
log() { printf '\033[1m[fuzz]\033[0m %s\n' "$*" >&2; }

fuzz/build.sh "$OUT"
if ! "$VENV/bin/python" -c "import atheris" 2>/dev/null; then
  log "installing atheris into $VENV"
  "$VENV/bin/python" -m pip install -q "atheris==3.0.0"
fi

rm -rf "$OUT/work" "$OUT/artifacts"
mkdir -p "$OUT/artifacts"
COMMON=(-timeout=10 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 -artifact_prefix="$OUT/artifacts/")
budget() {  # the per-target limits: runs -> the libFuzzer flags of this mode
  if [ -n "$SECONDS_PER_TARGET" ]; then
    echo "-max_total_time=$SECONDS_PER_TARGET"
  else  # fixed work; the time cap only guards against a machine far slower than ours
    echo "-seed=$SEED -runs=$1 -max_total_time=600"
  fi
}
total=0
failed=0

run_target() {  # label corpus-dir command...
  local label=$1 corpus=$2 runs=$3; shift 3
  local logf="$OUT/$label.log"
  local limits
  read -r -a limits <<<"$(budget "$runs")"
  log "fuzzing $label: ${limits[*]}"
  local rc=0
  "$@" "$corpus" "${COMMON[@]}" "${limits[@]}" >"$logf" 2>&1 || rc=$?
  runs=$(grep -Eo 'stat::number_of_executed_units: *[0-9]+' "$logf" | grep -Eo '[0-9]+$' | tail -1 || true)
  runs=${runs:-0}
  total=$((total + runs))
  if [ "$rc" -ne 0 ]; then
    failed=1
    log "$label FAILED (exit $rc) after $runs executions; log tail:"
    grep -v '^\[pcl' "$logf" | tail -n 40 >&2
  else
    log "$label: $runs executions, no finding"
  fi
}

# libFuzzer targets: their seeds are the files as they are.
for fmt in pcd ply; do
  mkdir -p "$OUT/work/$fmt"
  cp "$ROOT/fuzz/corpus/$fmt/"* "$OUT/work/$fmt/"
  run_target "fuzz_$fmt" "$OUT/work/$fmt" "$RUNS" "$OUT/fuzz_$fmt"
done

# atheris target: the first byte of an input picks the extension (the order
# of EXTENSIONS in fuzz_load_cloud.py), so each seed gets its own prefix.
mkdir -p "$OUT/work/py"
"$VENV/bin/python" - "$ROOT/fuzz/corpus" "$OUT/work/py" <<'PY'
import pathlib, sys
order = [".npy", ".xyz", ".txt", ".csv", ".pcd", ".ply", ".las", ".laz", ".bag", ".mcap"]
src, dst = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
for f in sorted(src.glob("*/*")):
    (dst / (f.parent.name + "_" + f.name)).write_bytes(bytes([order.index(f.suffix.lower())]) + f.read_bytes())
PY
run_target load_cloud "$OUT/work/py" $((RUNS / 10)) "$VENV/bin/python" "$ROOT/fuzz/fuzz_load_cloud.py"

log "total: $total executions over 3 targets"
if [ "$failed" -ne 0 ]; then
  for a in "$OUT"/artifacts/*; do
    [ -f "$a" ] || continue
    log "artifact $(basename "$a") (base64): $(base64 -w0 "$a" | head -c 4000)"
  done
  exit 1
fi
log "no crash, hang, leak or undocumented exception"

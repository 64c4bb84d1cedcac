#!/usr/bin/env bash
# mmnav developer entry point.  On a fresh Debian 12 machine:
#   ./dev.sh demo    install what is missing, build, run the demo (writes out/demo/)
#   ./dev.sh test    install what is missing, build, run every test: ctest, pytest,
#                    the C++ suite under ASan/LSan/UBSan (tests/sanitize.sh) and
#                    reproducible fuzzing of the cloud loaders (tests/fuzz.sh)
#   ./dev.sh test --quick   ctest and pytest only (the inner development loop)
#   ./dev.sh build   install what is missing and build only
# Debian packages are installed with apt (--no-install-recommends, via sudo
# when not root); Python packages go into the virtual environment .venv/.
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$(pwd)
VENV=${MMNAV_VENV:-$ROOT/.venv}
BUILD_DIR=${MMNAV_BUILD_DIR:-build/dev}
export CMAKE_BUILD_PARALLEL_LEVEL=${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc 2>/dev/null || echo 2)}

log() { printf '\033[1m[dev.sh]\033[0m %s\n' "$*" >&2; }

APT_PACKAGES=(
  g++ make cmake pkg-config python3 python3-venv python3-dev
  libeigen3-dev libpcl-dev libfcl-dev libompl-dev libgtest-dev libbenchmark-dev
  # headless MuJoCo rendering (MUJOCO_GL=egl or osmesa)
  libegl1 libgl1-mesa-dri libosmesa6
)
PY_PACKAGES=(numpy pyyaml matplotlib "pybind11>=2.11" "pybind11-stubgen>=2.5.5" "scikit-build-core>=0.10" pytest hypothesis "mujoco>=3"
  "rosbags>=0.11" "laspy[lazrs]>=2.4" "mypy>=1.8" types-PyYAML "daqp>=0.11" "quadprog>=0.1.11" "ray>=2.61")

install_apt() {
  local missing=()
  for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  # A compiler/cmake/python that is already on PATH (e.g. from pip or pyenv) is good enough.
  local keep=()
  for p in "${missing[@]}"; do
    case "$p" in
      g++) command -v g++ >/dev/null || keep+=("$p") ;;
      make) command -v make >/dev/null || command -v ninja >/dev/null || keep+=("$p") ;;
      cmake) command -v cmake >/dev/null || keep+=("$p") ;;
      python3) command -v python3 >/dev/null || keep+=("$p") ;;
      python3-venv) python3 -m venv --help >/dev/null 2>&1 && python3 -c 'import ensurepip' 2>/dev/null || keep+=("$p") ;;
      python3-dev) python3 -c 'import sysconfig,os,sys; sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()["include"],"Python.h")) else 1)' 2>/dev/null || keep+=("$p") ;;
      *) keep+=("$p") ;;
    esac
  done
  if [ ${#keep[@]} -eq 0 ]; then return; fi
  log "installing Debian packages: ${keep[*]}"
  local sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -q
  $sudo apt-get install -y -q --no-install-recommends "${keep[@]}" </dev/null
}

setup_venv() {
  if [ ! -x "$VENV/bin/python" ]; then
    log "creating virtual environment $VENV"
    python3 -m venv "$VENV"
  fi
  local stamp="$VENV/.mmnav-deps" want
  want=$(printf '%s\n' "${PY_PACKAGES[@]}" | sha1sum | cut -c1-12)
  if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    log "installing Python packages into $VENV"
    "$VENV/bin/python" -m pip install -q --upgrade pip
    # mujoco 4.x is wanted; an older 3.x copy must go first.
    if "$VENV/bin/python" -c 'import mujoco,sys; sys.exit(0 if mujoco.__version__.startswith("3.") else 1)' 2>/dev/null; then
      "$VENV/bin/python" -m pip uninstall -y -q mujoco
    fi
    "$VENV/bin/python" -m pip install -q "${PY_PACKAGES[@]}"
    echo "$want" >"$stamp"
  fi
}

build() {
  log "building mmnav (C++ core, tests, Python module) in $BUILD_DIR"
  # One CMake build serves ctest and the editable Python install.
  "$VENV/bin/python" -m pip install -q --no-build-isolation --no-deps -e "$ROOT" \
    -C build-dir="$BUILD_DIR" \
    -C cmake.define.MMNAV_BUILD_TESTS=ON \
    -C cmake.define.MMNAV_BUILD_BENCHMARKS=ON
}

PREBUILD_LOG=$ROOT/build/prebuild-checks.log
prebuild_checks() {  # the sanitized C++ tests and the fuzz targets, compiled at low priority beside pytest
  mkdir -p "$ROOT/build"
  {
    MMNAV_SANITIZE_BUILD_ONLY=1 nice tests/sanitize.sh &&
      nice fuzz/build.sh build/fuzz
  } >"$PREBUILD_LOG" 2>&1
}

cmd=${1:-}
case "$cmd" in
  build)
    install_apt; setup_venv; build ;;
  test)
    install_apt; setup_venv; build
    log "running the C++ tests (ctest)"
    ctest --test-dir "$BUILD_DIR" --output-on-failure --no-tests=error -j "$CMAKE_BUILD_PARALLEL_LEVEL"
    full=1
    [ "${2:-}" = "--quick" ] && full=0
    if [ "$full" -eq 1 ]; then
      log "compiling the sanitized tests and fuzz targets beside pytest ($PREBUILD_LOG)"
      set -m  # the background job gets its own process group, so the trap stops its compilers too
      prebuild_checks &
      prebuild=$!
      set +m
      trap 'kill -- -"$prebuild" 2>/dev/null || true' EXIT
    fi
    log "running the Python tests (pytest)"
    pytest_status=0
    MUJOCO_GL=${MUJOCO_GL:-egl} "$VENV/bin/python" -m pytest -q tests/python || pytest_status=$?
    [ "$pytest_status" -eq 0 ] || exit "$pytest_status"
    if [ "$full" -eq 1 ]; then
      wait "$prebuild" || { cat "$PREBUILD_LOG" >&2; log "building the sanitizer and fuzzing targets failed"; exit 1; }
      trap - EXIT
      log "running the C++ tests under sanitizers (tests/sanitize.sh)"
      tests/sanitize.sh
      log "fuzzing the cloud loaders (tests/fuzz.sh)"
      MMNAV_VENV="$VENV" tests/fuzz.sh
    fi
    ;;
  demo)
    install_apt; setup_venv; build
    shift
    MUJOCO_GL=${MUJOCO_GL:-egl} "$VENV/bin/python" -m mmnav demo "$@"
    ;;
  *)
    echo "usage: ./dev.sh {demo|test [--quick]|build}" >&2; exit 2 ;;
esac

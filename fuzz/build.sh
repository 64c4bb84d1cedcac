#!/usr/bin/env bash
# Builds the libFuzzer targets of the C++ cloud loaders with clang:
#   build/fuzz/fuzz_pcd, build/fuzz/fuzz_ply   (from fuzz/fuzz_cloud_io.cpp)
# Not part of the CMake build: it needs clang's libFuzzer runtime, which the
# default gcc toolchain lacks.  Installs clang-14 and libclang-rt-14-dev with
# apt when they are missing (through sudo when not root).
# Usage: fuzz/build.sh [build-dir]          (default build/fuzz)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-build/fuzz}
CXX=${MMNAV_FUZZ_CXX:-clang++-14}

if ! command -v "$CXX" >/dev/null || ! ls /usr/lib/llvm-14/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a >/dev/null 2>&1; then
  echo "[fuzz] installing clang-14 and libclang-rt-14-dev" >&2
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -q
  $sudo apt-get install -y -q --no-install-recommends clang-14 libclang-rt-14-dev </dev/null
fi

mkdir -p "$OUT"
# -O1 -g: libFuzzer's recommended trade-off between speed and useful stacks.
# The readers and their header/body checks (cloud_io.cpp) are instrumented
# for coverage and sanitizers; PCL comes from the system (uninstrumented).
FLAGS=(-std=c++17 -O1 -g -fno-omit-frame-pointer
       -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
       -Icpp/include -isystem /usr/include/eigen3 -isystem /usr/include/pcl-1.13)
LIBS=(-lpcl_io -lpcl_io_ply -lpcl_common)
# The readers, and the guard that keeps PCL quiet while they call it.
SOURCES=(cpp/src/cloud_io.cpp cpp/src/pcl_quiet.cpp)

build_target() {  # name extension
  local src
  if [ -x "$OUT/$1" ]; then  # up to date: nothing it is built from is newer
    src=$(find fuzz/fuzz_cloud_io.cpp "${SOURCES[@]}" cpp/src/pcl_quiet.hpp cpp/include/mmnav -newer "$OUT/$1" -print -quit)
    [ -z "$src" ] && return 0
  fi
  echo "[fuzz] building $OUT/$1" >&2
  "$CXX" "${FLAGS[@]}" -DMMNAV_FUZZ_EXTENSION="\"$2\"" \
    fuzz/fuzz_cloud_io.cpp "${SOURCES[@]}" "${LIBS[@]}" -o "$OUT/$1"
}
build_target fuzz_pcd .pcd
build_target fuzz_ply .ply

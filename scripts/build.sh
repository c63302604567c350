#!/usr/bin/env bash
# Configures and builds voxcap into build/ (or $VOXCAP_BUILD_DIR). Extra
# arguments go to CMake, e.g. scripts/build.sh -DVOXCAP_SANITIZE=ON.
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${VOXCAP_BUILD_DIR:-build}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=${VOXCAP_BUILD_TYPE:-RelWithDebInfo} "$@" >/dev/null
cmake --build "$build_dir" --parallel "$(nproc)"

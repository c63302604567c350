#!/usr/bin/env bash
# The README's test command: installs what is missing, builds, runs every test.
# VOXCAP_SANITIZE=1 builds into build-asan with ASan + UBSan and runs the same tests;
# VOXCAP_TSAN=1 builds into build-tsan with ThreadSanitizer and runs the server tests.
# Then every fuzzer runs briefly (VOXCAP_FUZZ_SECONDS each, default 20; 0 skips
# them), from the seed corpora, under ASan + UBSan (scripts/fuzz.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/web-setup.sh
scripts/detector-setup.sh
# The codebook is data (it does not depend on instrumentation): sanitizer
# builds copy a plain build's when there is one instead of building it slowly.
prebuilt=()
if [ -f build/codebook/default.vxcb ]; then prebuilt=(-DVOXCAP_PREBUILT_CODEBOOK="$PWD/build/codebook/default.vxcb"); fi
if [ "${VOXCAP_TSAN:-0}" = 1 ]; then
  # ThreadSanitizer: the server tests only (the rest is single-session code).
  export VOXCAP_BUILD_DIR=${VOXCAP_BUILD_DIR:-build-tsan}
  export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/tests/tsan.supp}
  # oneTBB rebuilt with TSan (scripts/tsan-deps.sh), found first and loaded
  # in place of Debian's libtbb.so.12 (OpenCV's too: one soname, one copy).
  deps=$(scripts/tsan-deps.sh)
  export LD_LIBRARY_PATH=$deps/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
  scripts/build.sh -DVOXCAP_TSAN=ON -DCMAKE_PREFIX_PATH="$deps" -DTBB_DIR="$deps/lib/cmake/TBB" "${prebuilt[@]}"
  exec ctest --test-dir "$VOXCAP_BUILD_DIR" --output-on-failure -j "$(nproc)" -L server
elif [ "${VOXCAP_SANITIZE:-0}" = 1 ]; then
  export VOXCAP_BUILD_DIR=${VOXCAP_BUILD_DIR:-build-asan}
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
  scripts/build.sh -DVOXCAP_SANITIZE=ON "${prebuilt[@]}"
else
  scripts/build.sh
fi
ctest --test-dir "${VOXCAP_BUILD_DIR:-build}" --output-on-failure -j "$(nproc)"
if [ "${VOXCAP_FUZZ_SECONDS:-20}" != 0 ]; then
  scripts/fuzz.sh "${VOXCAP_FUZZ_SECONDS:-20}"
fi

#!/usr/bin/env bash
# Builds the libFuzzer targets (clang 14, ASan + UBSan, into build-fuzz/) and
# runs each for SECONDS (default 60) from its seed corpus in
# tests/fuzz/corpus/<name>/, with the growing corpus kept in out/fuzz/<name>/.
# Prints each target's executions and the total; fails on any crash or
# sanitizer report (the reproducer is left in out/fuzz/crashes/).
#
#   scripts/fuzz.sh                 # every target, 60 s each
#   scripts/fuzz.sh 20              # every target, 20 s each (what CI runs)
#   scripts/fuzz.sh 600 http_fuzz   # one target, 10 minutes
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
all=(rig_fuzz scene_fuzz bvh_fuzz codebook_fuzz image_fuzz http_fuzz frameset_fuzz websocket_fuzz)
targets=("$@")
if ((${#targets[@]} == 0)); then targets=("${all[@]}"); fi

scripts/setup.sh >/dev/null
pkgs=()
for p in clang-14 libfuzzer-14-dev libclang-rt-14-dev; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || pkgs+=("$p")
done
if ((${#pkgs[@]})); then
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${pkgs[@]}" >/dev/null
fi

build=${VOXCAP_FUZZ_BUILD_DIR:-build-fuzz}
CC=clang-14 CXX=clang++-14 cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DVOXCAP_FUZZ=ON >/dev/null
cmake --build "$build" --parallel "$(nproc)" --target "${targets[@]}"

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:allocator_may_return_null=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
mkdir -p out/fuzz/crashes
total=0
failed=()
for t in "${targets[@]}"; do
  work=out/fuzz/$t
  mkdir -p "$work"
  log=out/fuzz/$t.log
  set +e
  "$build/tests/fuzz/$t" "$work" "tests/fuzz/corpus/$t" -max_total_time="$seconds" -print_final_stats=1 \
    -max_len=65536 -timeout=25 -rss_limit_mb=3072 -artifact_prefix="out/fuzz/crashes/$t-" >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | awk '{print $2}' | tail -1)
  execs=${execs:-0}
  total=$((total + execs))
  if [ $rc -ne 0 ]; then
    failed+=("$t")
    echo "fuzz: $t FAILED after $execs executions (log: $log)"
    grep -m5 -E "ERROR|runtime error|SUMMARY|Test unit written" "$log" || true
  else
    echo "fuzz: $t ok, $execs executions in ${seconds} s"
  fi
done
echo "fuzz: $total executions in total"
if ((${#failed[@]})); then
  echo "fuzz: failures: ${failed[*]}"
  exit 1
fi

#!/usr/bin/env bash
# The layering, checked: which module may include which (docs/architecture.md).
#   scripts/check-layers.sh            the include graph of the sources
#   scripts/check-layers.sh BUILD_DIR  also what the `voxcap` CLI links
# Exits 1 and names every offending line when a rule is broken.
set -uo pipefail
cd "$(dirname "$0")/.."
fail=0

# forbid DIR REGEX REASON [sources]: no file under DIR may include a header
# matching REGEX; with "sources", the unit tests beside the code are exempt
# (a stage's test may render its ground truth with the simulator).
forbid() {
  local dir=$1 re=$2 why=$3 hits
  local skip=()
  if [ "${4:-}" = sources ]; then skip=(--exclude='*_test.cc'); fi
  hits=$(grep -rnE --include='*.h' --include='*.cc' "${skip[@]}" "^[[:space:]]*#[[:space:]]*include[[:space:]]*[\"<]($re)" "$dir" || true)
  if [ -n "$hits" ]; then
    echo "layering: $dir must not include $re ($why):"
    echo "$hits" | sed 's/^/  /'
    fail=1
  fi
}

project='pipeline/|sim/|io/|storage/|server/|client/|proto/|tests/|bench/'
forbid core "$project" "core depends on nothing of the project"
forbid pipeline 'sim/|io/|storage/|server/|client/|proto/|tests/|bench/' "the pipeline is a library of stages" sources
forbid pipeline 'grpc|google/protobuf|sqlite3|boost/beast|boost/asio' "no network, wire or database code in the pipeline"
forbid io 'pipeline/(segment|carve|label|pose|pipeline)|sim/|storage/|server/|client/|proto/' "readers of recordings, no stages" sources
forbid storage 'pipeline/|sim/|io/|server/|client/|proto/' "storage keeps core types only"
forbid client 'sim/|pipeline/(segment|carve|label|pose|pipeline)|storage/|server/|tests/' "the client runs no stage and no simulator"
forbid sim 'storage/|server/|client/|proto/' "the simulator is offline"
forbid server 'sim/|client/|tests/' "the server ships without the simulator or test support"

if [ $# -ge 1 ]; then
  # What the CLI binary carries: no stage, no simulator, no solver.
  bin=$1/client/voxcap
  if [ ! -x "$bin" ]; then echo "layering: $bin not built"; exit 1; fi
  syms=$(nm -C "$bin" | grep -E ' [TtWw] ' | grep -E 'voxcap::(Segmenter|Carver|Labeler|PoseEstimator|Studio|Scene|Pipeline)\b|ceres::|hnswlib::' | head -5 || true)
  if [ -n "$syms" ]; then
    echo "layering: the voxcap CLI links code it does not run:"
    echo "$syms" | sed 's/^/  /'
    fail=1
  fi
fi
if [ $fail = 0 ]; then echo "layering: ok"; fi
exit $fail

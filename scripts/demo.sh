#!/usr/bin/env bash
# The README's demo command. For now (before the server exists) it renders the
# two-person studio scene into a dataset, runs every pipeline stage that exists
# through the evaluation harness, and prints a summary and where the output is.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
out=${VOXCAP_DEMO_OUT:-out/demo}
scene=${VOXCAP_DEMO_SCENE:-scenes/two_people.yaml}
build_dir=${VOXCAP_BUILD_DIR:-build}
rm -rf "$out"
"$build_dir"/sim/voxcap-studio render --scene "$scene" --out "$out/dataset"
"$build_dir"/sim/voxcap-studio info "$out/dataset"
echo
"$build_dir"/bench/voxcap-eval --scene "$scene" --report "$out/report.json"
echo
echo "dataset: $out/dataset   (images in frames/<camera>/, ground truth in gt/)"

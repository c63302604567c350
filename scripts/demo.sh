#!/usr/bin/env bash
# The README's demo command: the live service on this machine. Builds
# voxcap, renders the two-person studio scene (8 VGA cameras) once, starts
# voxcap-server on the embedded SQLite default (out/demo/voxcap.db), prints
# the address of the live page, and streams the scene through the server
# with the voxcap client at capture pace, one session per round, until
# Ctrl-C (VOXCAP_DEMO_ROUNDS=N stops after N rounds). The server stays up
# between rounds; Ctrl-C stops it gracefully.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/web-setup.sh
scripts/build.sh
build=${VOXCAP_BUILD_DIR:-build}
out=${VOXCAP_DEMO_OUT:-out/demo}
grpc=${VOXCAP_DEMO_GRPC:-127.0.0.1:50051}
http=${VOXCAP_DEMO_HTTP:-127.0.0.1:8080}
rounds=${VOXCAP_DEMO_ROUNDS:-0}
dataset="$out/scene"
mkdir -p "$out"
if [ ! -f "$dataset/dataset.yaml" ] || [ scenes/demo.yaml -nt "$dataset/dataset.yaml" ]; then
  rm -rf "$dataset"
  "$build"/sim/voxcap-studio render --scene scenes/demo.yaml --out "$dataset" --no-truth
fi
"$build"/server/voxcap-server --grpc "$grpc" --http "$http" --db "$out/voxcap.db" > "$out/server.log" 2>&1 &
server=$!
trap 'kill -TERM $server 2>/dev/null || true; wait $server 2>/dev/null || true; echo "demo: server stopped (log: $out/server.log)"' EXIT
for _ in $(seq 600); do
  grep -q "database" "$out/server.log" 2>/dev/null && break
  if ! kill -0 $server 2>/dev/null; then
    echo "demo: the server did not start:"; cat "$out/server.log"; exit 1
  fi
  sleep 0.1
done
cat "$out/server.log"
echo
echo "demo: live page  http://$http/live.html   (sessions: http://$http/ , metrics: http://$http/metrics)"
echo
round=0
while :; do
  round=$((round + 1))
  "$build"/client/voxcap --server "$grpc" upload "$dataset" --pace capture --close --name "demo round $round"
  if [ "$rounds" -gt 0 ] && [ "$round" -ge "$rounds" ]; then break; fi
done

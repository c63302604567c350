#!/usr/bin/env bash
# Installs every Debian package the project needs. Idempotent: packages that
# are already installed are skipped, so re-running it is cheap and safe.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libopencv-dev libeigen3-dev libtbb-dev
  libyaml-cpp-dev libspdlog-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libturbojpeg0-dev libtinyxml2-dev libsqlite3-dev
  libceres-dev libhnswlib-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libboost-dev
  libssl-dev openssl   # TLS for HTTP/WebSocket (gRPC brings its own); openssl makes the tests' certificates
  python3 python3-grpcio python3-protobuf   # the second, independent API client in the tests
  chromium   # the live page's browser test (driven by playwright-core from npm)
  opencv-doc   # ships vtest.avi (PETS 2009 S2L1 View_001), a real-data test fixture
)

# Node.js and npm for the web pages' packages: Debian's, unless a Node.js
# is already installed (its own npm included).
if ! command -v npm >/dev/null 2>&1; then packages+=(nodejs npm); fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all Debian packages present"
fi

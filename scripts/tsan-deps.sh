#!/usr/bin/env bash
# Builds the libraries whose thread hand-offs ThreadSanitizer must see, from
# Debian's own source of the installed version, with -fsanitize=thread, into
# build-tsan-deps/prefix (scripts/test.sh with VOXCAP_TSAN=1 calls it and
# links build-tsan against it). Debian's binaries are not instrumented, so
# TSan cannot see, for example, oneTBB passing a task from the thread that
# split a range to the thread that runs it, and reports the task's own
# fields as a race; nor Abseil's own locks inside gRPC (its deadlock
# detector's graph shows up as a race); nor gRPC's own hand-offs between its
# threads (reference counts, closures run on its executor). Built: oneTBB,
# Abseil and gRPC's C++ libraries (grpc, grpc++, gpr, upb, address_sorting),
# each with the soname of Debian's, so that the loader takes them in place
# of Debian's (LD_LIBRARY_PATH) for OpenCV and each other too. Idempotent: a
# finished build is kept. gRPC takes the longest (about 40 minutes on 2
# cores).
#
#   scripts/tsan-deps.sh          # prints the prefix
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD/build-tsan-deps
prefix=$root/prefix
if [ -f "$prefix/.done-onetbb" ] && [ -f "$prefix/.done-abseil" ] && [ -f "$prefix/.done-grpc" ]; then
  echo "$prefix"
  exit 0
fi
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
# apt-get source needs the archive's source index.
if ! apt-get source --print-uris -qq onetbb >/dev/null 2>&1; then
  printf 'Types: deb-src\nURIs: http://deb.debian.org/debian\nSuites: bookworm bookworm-updates\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' |
    "${sudo_cmd[@]}" tee /etc/apt/sources.list.d/voxcap-deb-src.sources >/dev/null
  "${sudo_cmd[@]}" apt-get update -qq >&2
fi
dpkg-query -W -f='${Status}' dpkg-dev 2>/dev/null | grep -q "install ok installed" ||
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends dpkg-dev >&2
mkdir -p "$root/src"
# fetch PACKAGE VERSION: Debian's source of that version, its patches
# applied (kept once fetched, so an interrupted build goes on where it was).
fetch() {
  local dir
  dir=$(ls -d "$root"/src/"$1"-*/ 2>/dev/null | head -1)
  if [ -z "$dir" ] || [ ! -f "$dir/.voxcap-fetched-$2" ]; then
    (cd "$root/src" && rm -rf "$1"-* && apt-get source -qq "$1=$2" >&2)
    dir=$(ls -d "$root"/src/"$1"-*/ | head -1)
    touch "$dir/.voxcap-fetched-$2"
  fi
  echo "$dir"
}
# configure NAME SRC [cmake options]: into build-tsan-deps/NAME, installing to
# the prefix; the sanitizer flags where the project has no option of its own.
configure() {
  local name=$1 src=$2
  shift 2
  cmake -S "$src" -B "$root/$name" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_INSTALL_PREFIX="$prefix" "$@" >&2
}
tsan_flags=(-DCMAKE_C_FLAGS=-fsanitize=thread -DCMAKE_CXX_FLAGS=-fsanitize=thread
  -DCMAKE_SHARED_LINKER_FLAGS=-fsanitize=thread)
if [ ! -f "$prefix/.done-onetbb" ]; then
  configure onetbb "$(fetch onetbb "$(dpkg-query -W -f='${Version}' libtbb-dev)")" \
    -DTBB_SANITIZE=thread -DTBB_TEST=OFF -DTBB_EXAMPLES=OFF -DTBB_STRICT=OFF -DTBBMALLOC_BUILD=OFF \
    -DTBB_ENABLE_IPO=OFF
  cmake --build "$root/onetbb" --parallel "$(nproc)" >&2
  cmake --install "$root/onetbb" >&2
  touch "$prefix/.done-onetbb"
fi
if [ ! -f "$prefix/.done-abseil" ]; then
  # Shared, C++17 as Debian builds it (the soname and the inline namespace
  # come from Debian's patches).
  configure abseil "$(fetch abseil "$(dpkg-query -W -f='${Version}' libabsl-dev)")" \
    -DBUILD_SHARED_LIBS=ON -DCMAKE_CXX_STANDARD=17 -DABSL_PROPAGATE_CXX_STD=ON -DBUILD_TESTING=OFF \
    "${tsan_flags[@]}"
  cmake --build "$root/abseil" --parallel "$(nproc)" >&2
  cmake --install "$root/abseil" >&2
  touch "$prefix/.done-abseil"
fi
if [ ! -f "$prefix/.done-grpc" ]; then
  # Debian's configuration of its shared build, with the libraries only (no
  # code generators, no tests) and the instrumented Abseil above.
  configure grpc "$(fetch grpc "$(dpkg-query -W -f='${source:Version}' libgrpc++-dev)")" \
    -DBUILD_SHARED_LIBS=ON -DCMAKE_CXX_STANDARD=17 -DCMAKE_PREFIX_PATH="$prefix" \
    -DgRPC_ABSL_PROVIDER=package -DgRPC_CARES_PROVIDER=package -DgRPC_PROTOBUF_PROVIDER=package \
    -DgRPC_RE2_PROVIDER=package -DgRPC_SSL_PROVIDER=package -DgRPC_ZLIB_PROVIDER=package \
    -DgRPC_BACKWARDS_COMPATIBILITY_MODE=OFF -DgRPC_BUILD_TESTS=OFF -DgRPC_BUILD_CODEGEN=OFF \
    -DgRPC_BUILD_GRPC_CPP_PLUGIN=OFF -DgRPC_BUILD_GRPC_CSHARP_PLUGIN=OFF -DgRPC_BUILD_GRPC_NODE_PLUGIN=OFF \
    -DgRPC_BUILD_GRPC_OBJECTIVE_C_PLUGIN=OFF -DgRPC_BUILD_GRPC_PHP_PLUGIN=OFF \
    -DgRPC_BUILD_GRPC_PYTHON_PLUGIN=OFF -DgRPC_BUILD_GRPC_RUBY_PLUGIN=OFF -DgRPC_INSTALL=OFF \
    -DProtobuf_PROTOC_LIBRARY="$(ls /usr/lib/*/libprotoc.so.* | head -1)" "${tsan_flags[@]}"
  cmake --build "$root/grpc" --parallel "$(nproc)" --target grpc grpc++ gpr >&2
  # Only the shared objects: voxcap still compiles against Debian's headers
  # (the same version) and links Debian's; the loader takes these.
  cp -a "$root"/grpc/lib{grpc,grpc++,gpr,upb,address_sorting}.so.* "$prefix/lib/"
  touch "$prefix/.done-grpc"
fi
echo "$prefix"

#!/usr/bin/env bash
# Builds the libraries whose thread hand-offs ThreadSanitizer must see, from
# Debian's own source of the installed version, with -fsanitize=thread, into
# build-tsan-deps/prefix (scripts/test.sh with VOXCAP_TSAN=1 calls it and
# links build-tsan against it). Debian's binaries are not instrumented, so
# TSan cannot see, for example, oneTBB passing a task from the thread that
# split a range to the thread that runs it, and reports the task's own
# fields as a race; nor Abseil's own locks inside gRPC (its deadlock
# detector's graph shows up as a race). Built: oneTBB and Abseil, each with
# the soname of Debian's, so that the loader takes them in place of
# Debian's (LD_LIBRARY_PATH) for gRPC and OpenCV too. Idempotent: a
# finished build is kept.
#
#   scripts/tsan-deps.sh          # prints the prefix
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD/build-tsan-deps
prefix=$root/prefix
if [ -f "$prefix/.done-onetbb" ] && [ -f "$prefix/.done-abseil" ]; then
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
# fetch PACKAGE VERSION: Debian's source of that version, its patches applied.
fetch() {
  (cd "$root/src" && rm -rf "$1"-* && apt-get source -qq "$1=$2" >&2)
  ls -d "$root"/src/"$1"-*/ | head -1
}
if [ ! -f "$prefix/.done-onetbb" ]; then
  src=$(fetch onetbb "$(dpkg-query -W -f='${Version}' libtbb-dev)")
  cmake -S "$src" -B "$root/onetbb" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_INSTALL_PREFIX="$prefix" -DTBB_SANITIZE=thread -DTBB_TEST=OFF -DTBB_EXAMPLES=OFF \
    -DTBB_STRICT=OFF -DTBBMALLOC_BUILD=OFF -DTBB_ENABLE_IPO=OFF >&2
  cmake --build "$root/onetbb" --parallel "$(nproc)" >&2
  cmake --install "$root/onetbb" >&2
  touch "$prefix/.done-onetbb"
fi
if [ ! -f "$prefix/.done-abseil" ]; then
  # Shared, C++17 as Debian builds it (the soname and the inline namespace
  # come from Debian's patches).
  src=$(fetch abseil "$(dpkg-query -W -f='${Version}' libabsl-dev)")
  cmake -S "$src" -B "$root/abseil" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_INSTALL_PREFIX="$prefix" -DBUILD_SHARED_LIBS=ON -DCMAKE_CXX_STANDARD=17 \
    -DABSL_PROPAGATE_CXX_STD=ON -DBUILD_TESTING=OFF \
    -DCMAKE_C_FLAGS=-fsanitize=thread -DCMAKE_CXX_FLAGS=-fsanitize=thread \
    -DCMAKE_SHARED_LINKER_FLAGS=-fsanitize=thread >&2
  cmake --build "$root/abseil" --parallel "$(nproc)" >&2
  cmake --install "$root/abseil" >&2
  touch "$prefix/.done-abseil"
fi
echo "$prefix"

#!/usr/bin/env bash
# Builds the libraries whose thread hand-offs ThreadSanitizer must see, from
# Debian's own source of the installed version, with -fsanitize=thread, into
# build-tsan-deps/prefix (scripts/test.sh with VOXCAP_TSAN=1 calls it and
# links build-tsan against it). Debian's binaries are not instrumented, so
# TSan cannot see, for example, oneTBB passing a task from the thread that
# split a range to the thread that runs it, and reports the task's own
# fields as a race. Idempotent: a finished build is kept.
#
#   scripts/tsan-deps.sh          # prints the prefix
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD/build-tsan-deps
prefix=$root/prefix
if [ -f "$prefix/.done-onetbb" ]; then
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
version=$(dpkg-query -W -f='${Version}' libtbb-dev)
(cd "$root/src" && rm -rf onetbb-* && apt-get source -qq "onetbb=$version" >&2)
src=$(ls -d "$root"/src/onetbb-*/ | head -1)
cmake -S "$src" -B "$root/onetbb" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_INSTALL_PREFIX="$prefix" -DTBB_SANITIZE=thread -DTBB_TEST=OFF -DTBB_EXAMPLES=OFF \
  -DTBB_STRICT=OFF -DTBBMALLOC_BUILD=OFF -DTBB_ENABLE_IPO=OFF >&2
cmake --build "$root/onetbb" --parallel "$(nproc)" >&2
cmake --install "$root/onetbb" >&2
touch "$prefix/.done-onetbb"
echo "$prefix"

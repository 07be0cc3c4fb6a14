#!/usr/bin/env bash
# Installs every Debian package agvd needs to build and test. Idempotent: packages already
# installed are skipped, and apt-get update runs once, only when something is missing.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkgconf      # toolchain
  catch2                                                 # unit tests (Catch2 2.x)
  libeigen3-dev                                          # planner geometry, localization
  nlohmann-json3-dev                                     # JSON in tools and tests (captures)
  zlib1g-dev                                             # PNG output of agv-plan show
  libmodbus-dev                                          # motor board: Modbus RTU/TCP
  libsqlite3-dev                                         # db/: missions, maps, keys
  libboost-dev                                           # agvd: Boost.Beast HTTP and WebSocket
  libssl-dev                                             # agvd: SHA-256 of API keys, random keys
  python3                                                # API end-to-end tests (a plain HTTP client)
  clang libclang-rt-14-dev                               # libFuzzer targets of the wire decoders
  nodejs chromium                                        # browser UI tests (node's test runner, playwright-core)
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# npm comes with some builds of nodejs (NodeSource) and apart in Debian's.
command -v npm >/dev/null || missing+=(npm)

if ((${#missing[@]} == 0)); then
  echo "bootstrap: all ${#PACKAGES[@]} packages present"
  exit 0
fi

SUDO=""
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "bootstrap: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  SUDO="sudo"
fi
echo "bootstrap: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "bootstrap: done"

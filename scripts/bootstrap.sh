#!/usr/bin/env bash
# Installs every Debian package agvd needs to build and test (--build-only: to build). Idempotent:
# packages already installed are skipped, and apt-get update runs once, only when something is
# missing.
set -euo pipefail

# What building agvd and its tools needs (the Dockerfile installs these with --build-only).
BUILD_PACKAGES=(
  build-essential cmake ninja-build ccache pkgconf      # toolchain
  catch2                                                 # unit tests (Catch2 2.x)
  libeigen3-dev                                          # planner geometry, localization
  nlohmann-json3-dev                                     # JSON in tools and tests (captures)
  libcli11-dev                                           # argument parsing of agv-plan and agv-devtool
  zlib1g-dev                                             # PNG output of agv-plan show
  libmodbus-dev                                          # motor board: Modbus RTU/TCP
  libsqlite3-dev                                         # db/: missions, maps, keys
  libboost-dev                                           # agvd: Boost.Beast HTTP and WebSocket
  libssl-dev                                             # agvd: SHA-256 of API keys, random keys
  libmosquitto-dev                                       # VDA 5050 over MQTT (agvd, agv-vehicle)
)
# What the tests need on top.
TEST_PACKAGES=(
  python3 python3-yaml                                   # API and compose-topology tests, scripts/agv-wms.py
  openssl                                                # the network test makes its TLS certificate
  clang libclang-rt-14-dev                               # libFuzzer targets of the wire decoders
  nodejs chromium                                        # browser UI tests (node's test runner, playwright-core)
  docker-compose                                         # `docker-compose config` checks docker/compose.yaml (no engine needed)
  mosquitto mosquitto-clients                            # VDA 5050 tests: a real broker, a client process to kill
)
PACKAGES=("${BUILD_PACKAGES[@]}")
[[ ${1:-} == --build-only ]] || PACKAGES+=("${TEST_PACKAGES[@]}")

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# npm comes with some builds of nodejs (NodeSource) and apart in Debian's.
[[ ${1:-} == --build-only ]] || command -v npm >/dev/null || missing+=(npm)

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

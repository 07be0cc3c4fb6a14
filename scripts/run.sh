#!/usr/bin/env bash
# The main job: installs what is missing, builds agvd and runs it in simulation mode: a warehouse
# floor with three vehicles whose LMS151, NAV200 and motor board are emulated in-process on
# loopback, the SQLite database in ./agvd-data, the UI and the API on http://localhost:8080.
# Usage: scripts/run.sh [agvd options, e.g. --port 9090 --data-dir DIR]   (agvd --help for all)
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;; esac

scripts/bootstrap.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)" --target agvd
exec build/bin/agvd --sim "$@"

#!/usr/bin/env bash
# The VDA 5050 benchmark: agvd --sim --vda5050 on a site (default: the 20-vehicle hall), one
# agv-vehicle process per vehicle, Mosquitto apart, missions to random stations; prints
# order-to-first-motion and state-to-stream latency (p50/p99, from the broker and the stream),
# state messages per second and the CPU of every process (tests/vda5050/node/bench.mjs).
# Usage: scripts/bench-vda5050.sh [--site FILE] [--missions N] [--rate R] [--timeout S] [--seed N]
#        (needs a Release build in build/; npm packages from tests/vda5050/node/package-lock.json)
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in -h|--help) sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;; esac
for bin in build/bin/agvd build/bin/agv-vehicle; do
  [[ -x $bin ]] || { echo "bench-vda5050.sh: $bin missing: build first (cmake --build build)" >&2; exit 2; }
done
node_dir=tests/vda5050/node
want=$(node -p "require('./$node_dir/package-lock.json').packages['node_modules/vda-5050-lib'].version")
have=$(node -p "try { require('./$node_dir/node_modules/vda-5050-lib/package.json').version } catch { '' }")
[[ $want == "$have" ]] || (cd "$node_dir" && npm ci --no-audit --no-fund --loglevel=error)
site_args=()
args=()
while (($#)); do
  case "$1" in
    --site) site_args=(--site "$(realpath "$2")"); shift 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
cd "$node_dir" && exec node bench.mjs "${site_args[@]}" "${args[@]}"

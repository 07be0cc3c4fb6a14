#!/usr/bin/env bash
# The planner and simulation demo: builds agv-plan and agv-sim, generates a warehouse map of
# agvd's own with queries and a dynamic scenario, runs A*, D* and D* Lite on them (static queries,
# dynamic patches, navigation in unknown terrain), then the shipped simulation scenarios.
# Usage: scripts/demo.sh [--size N] [--queries N]
set -euo pipefail
cd "$(dirname "$0")/.."

size=512
queries=300
while (($#)); do
  case "$1" in
    --size) size=$2; shift 2 ;;
    --queries) queries=$2; shift 2 ;;
    -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "demo.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done

scripts/bootstrap.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)" --target agv-plan agv-sim

out=build/demo
mkdir -p "$out"
plan=build/bin/agv-plan
map="$out/warehouse-$size.map"
echo "== generating $map (${size}x${size} cells of 0.30 m) with $queries queries"
"$plan" generate --kind warehouse --width "$size" --height "$size" --seed 7 --out "$map" \
  --scen "$map.scen" --queries "$queries" --dynamic "$out/warehouse-$size-dynamic.scen" --goals 40 --steps 12
"$plan" show --map "$map" --inflate --weight 1 --out "$out/warehouse-$size.png" --scale 2 \
  --start 20,20 --goal $((size - 20)),$((size - 30)) || true
for algo in astar dstarlite dstar; do
  echo "== bench $algo"
  "$plan" bench --map "$map" --scen "$map.scen" --algo "$algo"
  echo "== dynamic $algo"
  "$plan" dynamic --scen "$out/warehouse-$size-dynamic.scen" --algo "$algo"
done
echo "== navigate in unknown terrain (sense radius 10 cells)"
"$plan" navigate --map "$map" --scen "$map.scen" --algo dstarlite,dstar,astar --sense-radius 10 --limit 40
echo "== the paper's experiment and the warehouse floor, driven by the real loop (lockstep clock)"
sim=build/bin/agv-sim
"$sim" run --scenario "docker/scenarios/paper.json" --out "$out/paper" | tail -n 1 | cut -c1-400
"$sim" run --scenario "docker/scenarios/warehouse.json" --out "$out/warehouse-sim" | tail -n 1 | cut -c1-400
echo "== done: picture of the map and a planned path in $out/warehouse-$size.png; runs in $out/paper and $out/warehouse-sim"

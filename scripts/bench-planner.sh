#!/usr/bin/env bash
# Measures the planner's speed targets on the shared Moving AI 512x512 maps and prints a table:
# A* expansions per second, D* Lite's first plan against A* (median per query and total time),
# D* Lite state bytes per cell, and in `navigate` (sense radius 10) the planning time of D* Lite
# and D* against A* re-planned from scratch. Figures are medians and ratios from one run.
# Usage: scripts/bench-planner.sh [--limit N] [--nav-limit N]   (needs a Release build in build/;
# AGV_PLAN=path/to/agv-plan measures another build)
set -euo pipefail
cd "$(dirname "$0")/.."
limit=0
nav_limit=40
while (($#)); do
  case "$1" in
    --limit) limit=$2; shift 2 ;;
    --nav-limit) nav_limit=$2; shift 2 ;;
    -h|--help) sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "bench-planner.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
plan=${AGV_PLAN:-build/bin/agv-plan}  # AGV_PLAN=other/agv-plan compares another build
data=${AGV_SHARED_DATA:-../shared/data}/movingai
[[ -x $plan ]] || { echo "build first: cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release && cmake --build build" >&2; exit 2; }

field() { grep -o "\"$1\":[^,}]*" | head -n 1 | cut -d: -f2; }
# algo_field JSON ALGO KEY: a key inside "algorithms":{"ALGO":{...}}
algo_field() { grep -o "\"$2\":{[^}]*}" <<<"$1" | field "$3"; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", (b > 0 ? a / b : 0) }'; }

printf '%-16s %14s %12s %12s %10s %12s %10s %12s %12s\n' map "A* exp/s" "A* med us" "D*L med us" "med ratio" "total ratio" "D*L B/cell" "nav D*L x" "nav D* x"
for m in random512-10-0 maze512-1-0; do
  a=$("$plan" bench --quiet --map "$data/$m.map" --scen "$data/$m.map.scen" --algo astar --limit "$limit" | tail -n 1)
  l=$("$plan" bench --quiet --map "$data/$m.map" --scen "$data/$m.map.scen" --algo dstarlite --limit "$limit" | tail -n 1)
  n=$("$plan" navigate --quiet --map "$data/$m.map" --scen "$data/$m.map.scen" --algo dstarlite,dstar,astar \
        --sense-radius 10 --limit "$nav_limit" | tail -n 1)
  printf '%-16s %14.0f %12.1f %12.1f %10s %12s %10.1f %12.1f %12.1f\n' "$m" \
    "$(field expansionsPerSec <<<"$a")" "$(field medianUs <<<"$a")" "$(field medianUs <<<"$l")" \
    "$(ratio "$(field medianUs <<<"$l")" "$(field medianUs <<<"$a")")" \
    "$(ratio "$(field totalMs <<<"$l")" "$(field totalMs <<<"$a")")" \
    "$(field stateBytesPerCell <<<"$l")" \
    "$(algo_field "$n" dstarlite speedupVsAstar)" "$(algo_field "$n" dstar speedupVsAstar)"
  [[ $(field travelledCostEqual <<<"$n") == true ]] || echo "  warning: travelled costs differ on $m"
done

#!/usr/bin/env bash
# Drives build/bin/agv-plan the way a user does and checks its exit codes, JSON summaries and files.
# Needs AGV_PLAN (the binary) and AGV_SHARED_DATA (../shared/data).
set -uo pipefail
plan=${AGV_PLAN:?set AGV_PLAN to the agv-plan binary}
data=${AGV_SHARED_DATA:?set AGV_SHARED_DATA}/movingai
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failures=0
passes=0

ok() { passes=$((passes + 1)); }
bad() { echo "FAIL: $*"; failures=$((failures + 1)); }

# run NAME EXPECTED_STATUS ARGS...: runs agv-plan, keeps stdout/stderr in $tmp/NAME.{out,err}
run() {
  local name=$1 want=$2
  shift 2
  "$plan" "$@" >"$tmp/$name.out" 2>"$tmp/$name.err"
  local got=$?
  if [[ $got -ne $want ]]; then
    bad "$name: exit status $got, expected $want (agv-plan $*)"
    sed 's/^/    /' "$tmp/$name.err" | tail -5
    return 1
  fi
  ok
}
# expect NAME REGEX: the last stdout line of NAME matches
expect() {
  if tail -n 1 "$tmp/$1.out" | grep -Eq -- "$2"; then ok; else bad "$1: summary does not match /$2/: $(tail -n 1 "$tmp/$1.out" | cut -c1-300)"; fi
}
# expect_file WHAT FILE TEXT: FILE exists and contains TEXT (fixed string)
expect_file() {
  if [[ -s $2 ]] && grep -Fq -- "$3" "$2"; then ok; else bad "$1: $2 is missing, empty or lacks '$3'"; fi
}
# expect_err NAME TEXT: stderr of NAME contains TEXT
expect_err() {
  if grep -Fq -- "$2" "$tmp/$1.err"; then ok; else bad "$1: stderr lacks '$2': $(head -c 300 "$tmp/$1.err")"; fi
}

run help 0 --help && expect_file help "$tmp/help.out" "agv-plan bench    --map M.map --scen M.map.scen"

for algo in astar dstar dstarlite; do
  run "bench-$algo" 0 bench --map "$data/arena.map" --scen "$data/arena.map.scen" --algo "$algo" --quiet &&
    expect "bench-$algo" '"queries":160,"solved":160,"mismatches":0,'
  expect "bench-$algo" '"expansionsPerSec":[0-9]'
done

# A scenario with a wrong optimal length is a failed check (status 1), reported with its line.
sed '3s/\t[0-9.]*$/\t99.5/' "$data/arena.map.scen" >"$tmp/wrong.scen"
run wrong 1 bench --map "$data/arena.map" --scen "$tmp/wrong.scen" --algo dstarlite --quiet &&
  expect wrong '"mismatches":1,' && expect_err wrong "wrong.scen:3"

# Bad input: clear errors naming the file and line, status 2, a JSON error summary.
run missing 2 bench --map "$tmp/nope.map" --scen "$data/arena.map.scen" --algo astar && expect_err missing "nope.map: cannot open"
printf 'type octile\nheight 2\nwidth 3\nmap\n...\n.?.\n' >"$tmp/bad.map"
run malformed 2 bench --map "$tmp/bad.map" --scen "$data/arena.map.scen" --algo astar && expect_err malformed "bad.map:6: unknown terrain character '?'"
expect malformed '"error":true'
run badalgo 2 bench --map "$data/arena.map" --scen "$data/arena.map.scen" --algo dijkstra && expect_err badalgo "unknown algorithm 'dijkstra'"
run wrongsize 2 bench --map "$data/arena.map" --scen "$data/ht_chantry.map.scen" --algo astar && expect_err wrongsize "ht_chantry.map.scen:2: query is for a 162x141 map, but the map is 49x49"
run badflag 2 bench --map "$data/arena.map" --frobnicate 3 && expect_err badflag "unknown option --frobnicate"
run nocmd 2 fly && expect_err nocmd "unknown subcommand 'fly'"
run badlimit 2 bench --map "$data/arena.map" --scen "$data/arena.map.scen" --algo astar --limit -4 && expect_err badlimit "--limit must be an integer"

# Maps of our own: generate, bench, dynamic, navigate.
run generate 0 generate --kind warehouse --width 96 --height 80 --seed 3 --out "$tmp/w.map" \
  --scen "$tmp/w.map.scen" --queries 30 --dynamic "$tmp/w-dyn.scen" --goals 6 --steps 6 &&
  expect generate '"queries":30' && expect_file "generate's patch file" "$tmp/w-dyn.patch" "patch"
for algo in astar dstar dstarlite; do
  run "gen-bench-$algo" 0 bench --map "$tmp/w.map" --scen "$tmp/w.map.scen" --algo "$algo" --quiet &&
    expect "gen-bench-$algo" '"queries":30,"solved":30,"mismatches":0,'
  run "dynamic-$algo" 0 dynamic --scen "$tmp/w-dyn.scen" --algo "$algo" --quiet &&
    expect "dynamic-$algo" '"mismatches":0,'
done
# The dynamic scenario is the GPPC start kit's format (its header, then commands; patch 0, the
# whole base map, pasted first), and the base map may stand in for the open start.
if [[ $(head -6 "$tmp/w-dyn.scen" | tr '\n' '|') == "version 2|height 80|width 96|cost 1 octile|patch w-dyn.patch|commands|" ]] &&
   [[ $(sed -n 7p "$tmp/w-dyn.scen") == "P 0 0 0 0" ]]; then ok; else
  bad "generate --dynamic did not write the GPPC header: $(head -7 "$tmp/w-dyn.scen" | tr '\n' '|')"
fi
run dynamic-base 0 dynamic --map "$tmp/w.map" --scen "$tmp/w-dyn.scen" --algo dstarlite --quiet &&
  expect dynamic-base '"mismatches":0,'
run dynamic-wrongmap 2 dynamic --map "$data/arena.map" --scen "$tmp/w-dyn.scen" --algo astar --quiet &&
  expect_err dynamic-wrongmap "the scenario's map is 96 x 80 cells, $data/arena.map is 49 x 49"
printf 'version 2\nheight 80\nwidth 96\ncost 1 octile\npatch w-dyn.patch\ncommands\nQ 0 1 1 200 3 5\n' >"$tmp/bad-dyn.scen"
run dynamic-outside 2 dynamic --scen "$tmp/bad-dyn.scen" --algo astar &&
  expect_err dynamic-outside "bad-dyn.scen:7: query cell (200, 3) is outside the 96 x 80 map"
run navigate 0 navigate --map "$tmp/w.map" --scen "$tmp/w.map.scen" --algo dstarlite,dstar,astar --sense-radius 8 --limit 5 &&
  expect navigate '"travelMismatches":0,"travelledCostEqual":true' &&
  expect navigate '"dstarlite":\{"queries":5,"reached":5,' && expect navigate '"speedupVsAstar":' && expect navigate '"firstPlanMs":[0-9.]+,"medianReplanUs"' &&
  expect_err navigate "navigate: 5/5 queries"

# Formats: Moving AI -> ROS -> Moving AI is lossless for free/blocked maps.
run to-ros 0 convert --in "$data/arena.map" --out "$tmp/arena.yaml" && expect_file "the ROS YAML" "$tmp/arena.yaml" "image: arena.pgm"
# A binary PGM of the map's size: "P5", (comments), width and height 49, maximum value 255.
if [[ $(head -c 2 "$tmp/arena.pgm" 2>/dev/null) == P5 ]] &&
   [[ $(head -c 80 "$tmp/arena.pgm" | sed '/^#/d' | head -3 | tr -s ' \n' ' ') == "P5 49 49 255 "* ]]; then ok; else
  bad "convert did not write a 49x49 binary PGM: $(head -c 40 "$tmp/arena.pgm" 2>/dev/null | od -c | head -3)"
fi
run from-ros 0 convert --in "$tmp/arena.yaml" --out "$tmp/arena2.map"
"$plan" convert --in "$data/arena.map" --out "$tmp/arena1.map" >/dev/null
if cmp -s "$tmp/arena1.map" "$tmp/arena2.map"; then ok; else bad "Moving AI -> ROS -> Moving AI changed the map"; fi

# Pictures.
run show-png 0 show --map "$tmp/w.map" --inflate --out "$tmp/w.png" --start 10,10 --goal 80,70 &&
  expect show-png '"status":"found"'
if [[ $(head -c 8 "$tmp/w.png" | od -An -tx1 | tr -d ' \n') == 89504e470d0a1a0a ]]; then ok; else bad "show did not write a PNG"; fi
run show-svg 0 show --map "$data/arena.map" --out "$tmp/a.svg" --start 1,11 --goal 40,40 && expect_file show-svg "$tmp/a.svg" "<polyline"
# The path drawn is a polyline from the start cell's centre, of many points.
points=$(grep -o '<polyline[^>]*points="[^"]*"' "$tmp/a.svg" | head -1 | sed 's/.*points="//; s/"$//')
if [[ $points == "1.5,11.5 "* ]] && (($(wc -w <<<"$points") >= 10)); then ok; else
  bad "show-svg: the <polyline> does not start at (1.5, 11.5) with 10 points or more: '${points:0:80}'"
fi
run show-bad 2 show --map "$data/arena.map" --out "$tmp/a.gif" && expect_err show-bad "must end in .png or .svg"

echo "$passes passed, $failures failed"
((failures == 0))

#!/usr/bin/env bash
# Every query of one Moving AI map through `agv-plan bench` with one algorithm, the way a user
# runs the benchmark: all solved, none off the optimal length at the precision the file prints.
# Usage: movingai_bench_test.sh AGV_PLAN MAP SCEN ALGO [LIMIT]   (LIMIT: a spread sample, for the
# sanitizer build; default every query)
set -uo pipefail
plan=${1:?usage: movingai_bench_test.sh AGV_PLAN MAP SCEN ALGO [LIMIT]}
map=${2:?map} scen=${3:?scen} algo=${4:?algo} limit=${5:-0}
passes=0
failures=0
check() {
  if eval "$2"; then passes=$((passes + 1)); else echo "FAIL: $1"; failures=$((failures + 1)); fi
}

total=$(awk 'NR > 1 && NF >= 9' "$scen" | wc -l)
want=$total
((limit > 0 && limit < total)) && want=$limit
out=$("$plan" bench --map "$map" --scen "$scen" --algo "$algo" --limit "$limit" --quiet 2>/tmp/movingai.$$.err)
status=$?
summary=$(tail -n 1 <<<"$out")
num() { grep -o "\"$1\":[-0-9.e+]*" <<<"$summary" | head -1 | cut -d: -f2; }
check "agv-plan exits 0 (got $status: $(head -c 300 /tmp/movingai.$$.err))" "[[ $status -eq 0 ]]"
check "$want of $total queries run (got $(num queries))" "[[ '$(num queries)' == '$want' ]]"
check "every query solved (got $(num solved))" "[[ '$(num solved)' == '$want' ]]"
check "no answer off the optimal length (got $(num mismatches))" "[[ '$(num mismatches)' == 0 ]]"
rm -f /tmp/movingai.$$.err
echo "$(basename "$map") $algo: $(num queries) queries, largest difference $(num maxAbsError), median $(num medianUs) us"
echo "$passes passed, $failures failed"
((failures == 0))

#!/usr/bin/env bash
# scripts/agv-wms.py (the WMS load generator) on bad input: each refused with what was wrong and
# exit status 2 (1 when agvd cannot be reached or refuses the key), nothing posted. The real
# load runs in tests/compose/compose_topology_test.py against agvd.
set -uo pipefail
wms=${1:?path to agv-wms.py}
passes=0
failures=0
check() { if eval "$2"; then passes=$((passes + 1)); else echo "FAIL: $1"; failures=$((failures + 1)); fi; }
run() { out=$(python3 "$wms" "$@" 2>&1); status=$?; }

run --help
check "--help prints the usage" '[[ $status == 0 && $out == *"--rate N"* ]]'
run --key k
check "no --url: 2, says so" '[[ $status == 2 && $out == *"--url is required"* ]]'
run --url http://127.0.0.1:9 --key k --rate fast
check "a rate that is not a number" '[[ $status == 2 && $out == *"--rate must be a number"* ]]'
run --url http://127.0.0.1:9 --key k --rate 0
check "a rate out of range" '[[ $status == 2 && $out == *"(0, 600]"* ]]'
run --url http://127.0.0.1:9 --key k --count many
check "a count that is not a whole number" '[[ $status == 2 && $out == *"--count must be a whole number"* ]]'
run --url http://127.0.0.1:9
check "no key" '[[ $status == 2 && $out == *"--key"* ]]'
run --url http://127.0.0.1:9 --key k --bogus 1
check "an unknown option" '[[ $status == 2 && $out == *"unknown option --bogus"* ]]'
run --url http://127.0.0.1:9 --key k --wait 1
check "agvd not there: 1, says where" '[[ $status == 1 && $out == *"did not answer within 1 s"* ]]'

echo "$passes passed, $failures failed"
((failures == 0))

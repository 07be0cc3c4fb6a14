#!/usr/bin/env bash
# The VDA 5050 interoperability tests in node (tests/vda5050/node): npm packages from its lock
# file (vda-5050-lib 1.4.0, ajv), installed again only when the lock names other versions; then
# node's test runner on FILE (its tests whose names match PATTERN, when given). Ends with
# "N passed, M failed" for the summary.
# Usage: vda5050_node_test.sh AGV_VEHICLE AGVD FILE [PATTERN]
set -uo pipefail
usage="usage: vda5050_node_test.sh AGV_VEHICLE AGVD FILE [PATTERN]"
agv_vehicle=${1:?$usage}
agvd=${2:?$usage}
file=${3:?$usage}
pattern=${4:-}
cd "$(dirname "$0")/../vda5050/node" || exit 2
want=$(node -p "require('./package-lock.json').packages['node_modules/vda-5050-lib'].version")
have=$(node -p "try { require('./node_modules/vda-5050-lib/package.json').version } catch { '' }")
if [[ $want != "$have" ]]; then
  npm ci --no-audit --no-fund --loglevel=error || exit 2
fi
out=$(mktemp)
args=(--test --test-concurrency=1)
[[ -n $pattern ]] && args+=(--test-name-pattern="$pattern")
AGV_VEHICLE=$agv_vehicle AGVD=$agvd node "${args[@]}" "$file" 2>&1 | tee "$out"
status=${PIPESTATUS[0]}
pass=$(awk '/^# pass /{print $3}' "$out")
fail=$(awk '/^# fail /{print $3}' "$out")
rm -f "$out"
echo "${pass:-0} passed, ${fail:-1} failed"
[[ $status -eq 0 && ${pass:-0} -gt 0 ]]

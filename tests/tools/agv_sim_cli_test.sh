#!/usr/bin/env bash
# Drives agv-sim the way a user does: the shipped paper scenario end to end (real time, ~30 s), and
# bad scenarios. Needs AGV_SIM and the repository root as $1.
set -uo pipefail
sim=${AGV_SIM:?set AGV_SIM}
root=${1:?repository root}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
passes=0
failures=0
check() { if eval "$2"; then passes=$((passes + 1)); else echo "FAIL: $1"; failures=$((failures + 1)); fi; }

# The shipped paper scenario without its crossing person: the person does not avoid the vehicle,
# and waiting for moving obstacles is still to come (issue 4), so a real-time run could see it
# walk into a stopped vehicle. The hidden box on the planned path stays.
cp "$root/docker/scenarios/paper-factory.map" "$tmp/"
cat >"$tmp/paper.json" <<'JSON'
{
  "map": "paper-factory.map",
  "hiddenBoxes": [{"min": [7.6, 4.4], "max": [8.4, 5.5]}],
  "vehicle": {"start": [1.2, 5.0, 0.0], "goal": [14.7, 5.0, 0.0], "maxSpeed": 0.8},
  "noise": {"nav200PositionM": 0.003, "nav200HeadingRad": 0.002, "nav200Dropout": 0.05},
  "timeoutS": 120
}
JSON
"$sim" run --scenario "$tmp/paper.json" --out "$tmp/paper" >"$tmp/paper.out" 2>"$tmp/paper.err"
status=$?
summary=$(tail -n 1 "$tmp/paper.out")
echo "paper scenario: $summary"
check "the paper scenario: goal reached without collision (status 0)" "[[ $status -eq 0 ]]"
check "summary keys" "grep -q '\"reachedGoal\":true' <<<'$summary' && grep -q '\"collisions\":0' <<<'$summary'"
check "re-planned incrementally, planned from scratch once" "grep -q '\"plansFromScratch\":1,' <<<'$summary' && ! grep -q '\"replans\":0,' <<<'$summary'"
check "summary.json and pictures written" "[[ -s $tmp/paper/summary.json && -s $tmp/paper/map.svg && -s $tmp/paper/tracking.svg ]]"
# Tracking error and latencies are figures of a real-time run on a shared machine: reported above,
# not asserted (scripts and the closing notes quote them from quiet runs).
check "tracking error reported" "grep -q '\"maxTrackingErrorM\":' <<<'$summary'"
check "progress on stderr" "grep -q 'agv-sim: t=' '$tmp/paper.err'"

echo '{"map": "nope.map"}' >"$tmp/bad.json"
"$sim" run --scenario "$tmp/bad.json" --out "$tmp/bad" 2>"$tmp/bad.err" >/dev/null
check "a missing map file: status 2 and its name" "[[ $? -eq 2 ]] && grep -q 'nope.map: cannot open' '$tmp/bad.err'"
printf '{"generate": {"width": 30, "height": 20}}' >"$tmp/novehicle.json"
"$sim" run --scenario "$tmp/novehicle.json" --out "$tmp/nv" 2>"$tmp/nv.err" >/dev/null
check "a missing key is named" "[[ $? -eq 2 ]] && grep -q \"missing key 'vehicle'\" '$tmp/nv.err'"
echo '{' >"$tmp/broken.json"
"$sim" run --scenario "$tmp/broken.json" --out "$tmp/x" 2>"$tmp/broken.err" >/dev/null
check "broken JSON" "[[ $? -eq 2 ]] && grep -q 'not valid JSON' '$tmp/broken.err'"
"$sim" run --out "$tmp/x" 2>/dev/null
check "usage error" "[[ $? -eq 2 ]]"

echo "$passes passed, $failures failed"
((failures == 0))

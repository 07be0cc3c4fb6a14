#!/usr/bin/env bash
# Drives agv-sim the way a user does: the shipped scenarios on the lockstep clock (the paper's
# experiment with its crossing person, the warehouse, a seeded random one), the same run twice
# (deterministic), a real-time run, `serve` answering on its ports, and bad input.
# Needs AGV_SIM, AGV_DEVTOOL and the repository root as $1.
set -uo pipefail
sim=${AGV_SIM:?set AGV_SIM}
devtool=${AGV_DEVTOOL:?set AGV_DEVTOOL}
root=${1:?repository root}
tmp=$(mktemp -d)
serve_pid=
trap '[[ -n $serve_pid ]] && kill $serve_pid 2>/dev/null; rm -rf "$tmp"' EXIT
passes=0
failures=0
check() { if eval "$2"; then passes=$((passes + 1)); else echo "FAIL: $1"; failures=$((failures + 1)); fi; }
key() { python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(json.dumps(d$2))" "$1"; }

for name in paper warehouse; do
  "$sim" run --scenario "$root/docker/scenarios/$name.json" --out "$tmp/$name" >"$tmp/$name.out" 2>"$tmp/$name.err"
  status=$?
  echo "$name: $(tail -n 1 "$tmp/$name.out" | cut -c1-400)"
  check "$name: goal reached without collision (status 0)" "[[ $status -eq 0 ]]"
  check "$name: summary keys" "[[ \$(key $tmp/$name/summary.json \"['reachedGoal']\") == true && \$(key $tmp/$name/summary.json \"['collisions']\") == 0 ]]"
  check "$name: re-planned incrementally, from scratch once per vehicle" \
    "[[ \$(key $tmp/$name/summary.json \"['replans']\") -gt 0 && \$(key $tmp/$name/summary.json \"['vehicles'][0]['plansFromScratch']\") == 1 ]]"
  check "$name: pictures written" "[[ -s $tmp/$name/map.svg && -s $tmp/$name/tracking.svg ]]"
  check "$name: stopped at the goal" "[[ \$(key $tmp/$name/summary.json \"['stoppedAtEnd']\") == true ]]"
done
check "paper: the hidden box and the person were sensed" "grep -c 'url(#s)' $tmp/paper/map.svg | grep -qv '^0$'"
check "paper: the hidden box on the known way was met, and re-planned round" \
  "[[ \$(key $tmp/paper/summary.json \"['vehicles'][0]['metHiddenObstacle']\") == true && \$(key $tmp/paper/summary.json \"['vehicles'][0]['replansAfterMeeting']\") -gt 0 ]]"
# The paper's claim, measured from the world's truth: the true pose within 5 cm of the path being
# driven, RMS 2 cm; the tracking keys are the truth's; nothing struck while standing.
within() { python3 -c "import json,sys; d=json.load(open(sys.argv[1])); t=d['truth']; sys.exit(0 if $2 else 1)" "$1"; }
check "paper: truth figures within 5 cm / 2 cm" \
  "within $tmp/paper/summary.json \"0 < t['maxCrossTrackM'] <= 0.05 and 0 < t['rmsCrossTrackM'] <= 0.02 and d['maxTrackingErrorM'] == t['maxCrossTrackM'] and d['rmsTrackingErrorM'] == t['rmsCrossTrackM']\""
check "paper: localization and goal error from the truth" \
  "within $tmp/paper/summary.json \"0 < t['maxLocalizationErrorM'] < 0.05 and 0 < t['rmsLocalizationErrorM'] <= t['maxLocalizationErrorM'] and t['goalErrorM'] < 0.05 and t['goalHeadingErrorRad'] < 0.1 and d['struckWhileStopped'] == 0\""
check "warehouse: every vehicle reported" "[[ \$(key $tmp/warehouse/summary.json \"['vehicles'].__len__()\") -ge 2 ]]"
# Progress is printed once more than 2 s of wall time have passed at a step: a run that ends
# within a step of 2 s may print none (seen on a loaded CI machine at 2.0x s).
check "progress on stderr" "grep -q 'agv-sim: t=' '$tmp/paper.err' || [[ \$(key $tmp/paper/summary.json \"['wallTimeS']\" | cut -d. -f1) -lt 3 ]]"

# The same seed twice: the same run, to the last digit (timings aside).
for i in 1 2; do
  "$sim" run --scenario "$root/docker/scenarios/random.json" --seed 7 --out "$tmp/r$i" >/dev/null 2>&1
  python3 -c "import json,sys; d=json.load(open(sys.argv[1])); [d.pop(k) for k in ('wallTimeS','replanUs','scanToCommandUs','vehicles')]; print(json.dumps(d, sort_keys=True))" "$tmp/r$i/summary.json" >"$tmp/r$i.txt"
done
check "random seed 7: reached" "grep -q '\"reachedGoal\": true' $tmp/r1.txt"
check "lockstep: the same seed gives the same run" "cmp -s $tmp/r1.txt $tmp/r2.txt"
"$sim" run --scenario "$root/docker/scenarios/random.json" --seed 8 --out "$tmp/r3" >/dev/null 2>&1
python3 -c "import json,sys; d=json.load(open(sys.argv[1])); [d.pop(k) for k in ('wallTimeS','replanUs','scanToCommandUs','vehicles')]; print(json.dumps(d, sort_keys=True))" "$tmp/r3/summary.json" >"$tmp/r3.txt"
check "another seed, another run" "! cmp -s $tmp/r1.txt $tmp/r3.txt"

# Real time, a short scenario: the wall clock drives the world.
cp "$root/docker/scenarios/paper-factory.map" "$tmp/"
cat >"$tmp/short.json" <<'JSON'
{"map": "paper-factory.map", "vehicle": {"start": [1.2, 5.0, 0.0], "goal": [5.0, 5.0, 0.0], "maxSpeed": 0.8}, "timeoutS": 40}
JSON
"$sim" run --scenario "$tmp/short.json" --realtime --out "$tmp/rt" >"$tmp/rt.out" 2>&1
check "real time: reached, and it took real time" "[[ \$? -eq 0 && \$(key $tmp/rt/summary.json \"['realtime']\") == true ]] && python3 -c \"import json; d=json.load(open('$tmp/rt/summary.json')); assert d['wallTimeS'] >= d['durationS'] * 0.9\""

# serve: the world's emulators on fixed ports; the device tool reads each of them. The ports lie
# below the kernel's ephemeral range (32768 up by default), where no connection of another
# process on the machine (an in-process fleet run's drivers, say) holds one as its own.
low=$(cut -f1 /proc/sys/net/ipv4/ip_local_port_range 2>/dev/null || echo 32768)
port=$((10000 + RANDOM % (low - 10000 - 8)))
"$sim" serve --site "$root/docker/scenarios/warehouse.json" --bind 127.0.0.1 --base-port $port >"$tmp/serve.out" 2>"$tmp/serve.err" &
serve_pid=$!
for _ in $(seq 1 100); do grep -q '^ready' "$tmp/serve.out" 2>/dev/null && break; sleep 0.1; done
check "serve: ready with one line per vehicle" "grep -q '^ready' $tmp/serve.out && grep -q '\"lms151\":\"tcp://127.0.0.1:$port\"' $tmp/serve.out"
grep -q '^ready' "$tmp/serve.out" || { echo "agv-sim serve said:"; cat "$tmp/serve.err"; } >&2
check "serve: the LMS151 streams a scan" "$devtool probe tcp://127.0.0.1:$port lms151 --count 1 --timeout 5 | grep -q beams"
check "serve: the NAV200 gives a pose" "$devtool probe tcp://127.0.0.1:$((port + 1)) nav200 --count 1 --timeout 5 | grep -q '\"x'"
check "serve: the motor board answers" "$devtool probe tcp://127.0.0.1:$((port + 2)) motor --count 1 --timeout 5 | grep -qi 'left'"
check "serve: the second vehicle's scanner" "$devtool probe tcp://127.0.0.1:$((port + 3)) lms151 --count 1 --timeout 5 | grep -q beams"
kill -TERM $serve_pid
wait $serve_pid
check "serve: stops cleanly on SIGTERM" "[[ \$? -eq 0 ]]"
serve_pid=

echo '{"map": "nope.map", "vehicle": {"start": [1, 1, 0]}}' >"$tmp/bad.json"
"$sim" run --scenario "$tmp/bad.json" --out "$tmp/bad" 2>"$tmp/bad.err" >/dev/null
check "a missing map file: status 2 and its name" "[[ $? -eq 2 ]] && grep -q 'nope.map: cannot open' '$tmp/bad.err'"
printf '{"generate": {"width": 30, "height": 20}}' >"$tmp/novehicle.json"
"$sim" run --scenario "$tmp/novehicle.json" --out "$tmp/nv" 2>"$tmp/nv.err" >/dev/null
check "a missing key is named" "[[ $? -eq 2 ]] && grep -q \"missing key 'vehicle'\" '$tmp/nv.err'"
printf '{"generate": {"width": 30, "height": 20}, "vehicle": {"start": [1, 1, 0], "goal": [99, 1, 0]}}' >"$tmp/outside.json"
"$sim" run --scenario "$tmp/outside.json" --out "$tmp/o" 2>"$tmp/o.err" >/dev/null
check "a goal outside the map is named" "[[ $? -eq 2 ]] && grep -q 'vehicle.goal: (99' '$tmp/o.err'"
echo '{' >"$tmp/broken.json"
"$sim" run --scenario "$tmp/broken.json" --out "$tmp/x" 2>"$tmp/broken.err" >/dev/null
check "broken JSON" "[[ $? -eq 2 ]] && grep -q 'not valid JSON' '$tmp/broken.err'"
"$sim" run --out "$tmp/x" 2>/dev/null
check "usage error" "[[ $? -eq 2 ]]"
"$sim" run --scenario "$root/docker/scenarios/random.json" --seed x --out "$tmp/x" 2>"$tmp/seed.err"
check "a bad seed is named" "[[ $? -eq 2 ]] && grep -q -- '--seed must be' '$tmp/seed.err'"

"$sim" fleet --site "$root/tests/data/fleet/wide_aisle.json" --pass maybe --out "$tmp/pass" 2>"$tmp/pass.err" >/dev/null
status=$?
check "fleet: a bad --pass is named" "[[ $status -eq 2 ]] && grep -q -e \"--pass must be on or off, got .maybe.\" \"$tmp/pass.err\""
"$sim" fleet --help >"$tmp/fleet.help"
check "fleet --help names --pass" "grep -q -- '--pass on|off' '$tmp/fleet.help'"

echo "$passes passed, $failures failed"
((failures == 0))

#!/usr/bin/env bash
# Drives agv-devtool the way a user does. Needs AGV_DEVTOOL and AGV_SHARED_DATA.
set -uo pipefail
tool=${AGV_DEVTOOL:?set AGV_DEVTOOL}
data=${AGV_SHARED_DATA:?set AGV_SHARED_DATA}/sick
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
passes=0
failures=0
check() { if eval "$2"; then passes=$((passes + 1)); else echo "FAIL: $1"; failures=$((failures + 1)); fi; }

"$tool" sopas-decode "$data/20210302_lms111.pcapng.json" >"$tmp/b.jsonl" 2>"$tmp/b.err"
check "LMS111 capture decodes with status 0" "[[ $? -eq 0 ]]"
check "277 telegrams" "[[ \$(wc -l <'$tmp/b.jsonl') -eq 277 ]]"
check "175 scans" "[[ \$(grep -c '\"name\":\"LMDscandata\",.*\"scan\":' '$tmp/b.jsonl') -eq 175 ]]"
check "dialect B" "grep -q '^{\"dialect\":\"B\",\"type\":\"sSN\",\"name\":\"LMDscandata\"' '$tmp/b.jsonl'"
check "scan fields" "grep -q '\"scanFrequencyHz\":50.0' '$tmp/b.jsonl' && grep -q '\"startAngleDeg\":-45.0,\"stepDeg\":0.5' '$tmp/b.jsonl'"
check "time block" "grep -q '\"time\":\"1970-01-01T02:55:34.889000Z\"' '$tmp/b.jsonl'"
check "no errors" "! grep -q '\"error\"' '$tmp/b.jsonl'"

"$tool" sopas-decode "$data/20221018_rms_1xxx_ascii_rms2_objects.pcapng.json" >"$tmp/a.jsonl"
check "ASCII capture decodes" "[[ $? -eq 0 ]] && grep -q '\"dialect\":\"A\",\"type\":\"sRA\",\"name\":\"FirmwareVersion\"' '$tmp/a.jsonl'"

# A corrupted telegram prints an error with its offset and decoding goes on.
cat >"$tmp/bad.json" <<'JSON'
[{"_source":{"layers":{"tcp":{"tcp.payload":"02:02:02:02:00:00:00:09:73:52:4e:20:53:54:6c:6d:73:00"}}}},
 {"_source":{"layers":{"frame":{}}}},
 {"_source":{"layers":{"tcp":{"tcp.payload":"02:73:52:4e:20:53:54:6c:6d:73:03"}}}}]
JSON
"$tool" sopas-decode "$tmp/bad.json" >"$tmp/bad.jsonl"
check "status 1 on a bad telegram" "[[ $? -eq 1 ]]"
check "error with offset" "grep -q '\"error\":\"CoLa B checksum 0x00, expected 0x3A\",\"offset\":17' '$tmp/bad.jsonl'"
check "one error line for the bad telegram" "[[ \$(grep -c error '$tmp/bad.jsonl') -eq 1 ]]"
check "decoding goes on" "grep -q '\"dialect\":\"A\",\"type\":\"sRN\",\"name\":\"STlms\"' '$tmp/bad.jsonl'"

echo '[{"_source": ' >"$tmp/broken.json"
"$tool" sopas-decode "$tmp/broken.json" >/dev/null 2>"$tmp/broken.err"
check "unreadable JSON: status 2 and a message" "[[ $? -eq 2 ]] && grep -q 'not valid JSON' '$tmp/broken.err'"
"$tool" sopas-decode "$tmp/none.json" >/dev/null 2>"$tmp/none.err"
check "missing file" "[[ $? -eq 2 ]] && grep -q 'cannot open' '$tmp/none.err'"
"$tool" frobnicate >/dev/null 2>&1
check "unknown subcommand" "[[ $? -eq 2 ]]"

# emulate + probe: each device over its transport, as a user would check a wiring.
emulate() {  # emulate KIND LISTEN: starts an emulator in the background, sets $address
  "$tool" emulate "$1" --listen "$2" >"$tmp/emu-$1.out" 2>&1 &
  pids+=($!)
  for _ in $(seq 50); do
    address=$(grep -o '"listen":"[^"]*"' "$tmp/emu-$1.out" | cut -d'"' -f4)
    [[ -n $address ]] && return 0
    sleep 0.1
  done
  return 1
}
pids=()
trap 'kill "${pids[@]}" 2>/dev/null; rm -rf "$tmp"' EXIT
emulate lms151 tcp://127.0.0.1:0
for dialect in A B; do
  "$tool" probe "$address" lms151 --count 3 --dialect $dialect >"$tmp/probe-lms-$dialect.jsonl"
  check "probe lms151 CoLa $dialect" "[[ $? -eq 0 && \$(grep -c '\"beams\":1081' '$tmp/probe-lms-$dialect.jsonl') -eq 3 ]]"
done
emulate nav200 pty
"$tool" probe "$address" nav200 --count 2 >"$tmp/probe-nav.jsonl"
check "probe nav200 over a pty" "[[ $? -eq 0 ]] && grep -q '\"valid\":true' '$tmp/probe-nav.jsonl'"
emulate motor pty
"$tool" probe "$address" motor --count 2 >"$tmp/probe-motor-rtu.jsonl"
check "probe motor over Modbus RTU" "[[ $? -eq 0 ]] && grep -q '\"enabled\":true' '$tmp/probe-motor-rtu.jsonl'"
emulate motor tcp://127.0.0.1:0
"$tool" probe "$address" motor --count 1 >"$tmp/probe-motor-tcp.jsonl"
check "probe motor over Modbus TCP" "[[ $? -eq 0 ]] && grep -q '\"faults\":\[\]' '$tmp/probe-motor-tcp.jsonl'"
"$tool" probe tcp://127.0.0.1:1 nav200 --count 1 --timeout 1 2>"$tmp/probe-none.err"
check "probe of nothing: status 1 with the reason" "[[ $? -eq 1 ]] && grep -q 'cannot connect' '$tmp/probe-none.err'"
"$tool" probe tcp://127.0.0.1:1 laser 2>/dev/null
check "unknown device kind" "[[ $? -eq 2 ]]"

echo "$passes passed, $failures failed"
((failures == 0))

#!/usr/bin/env bash
# agvd's network layer against nginx serving the same bytes, side by side in one run on this
# machine: wrk (-t2 -c64, 10 s each) for GET /healthz, GET /api/v1/vehicles with a key,
# GET /api/v1/missions?limit=20 and POST /api/v1/missions (each with its own Idempotency-Key):
# requests/s, p50/p99 latency, ratio to nginx. Then 10,000 idle keep-alive connections held
# (agvd's threads, RSS, /healthz latency meanwhile) and 1000 WebSocket clients on `vehicles`
# for 20 s (rates, seq gaps). The last line is one JSON object with every figure.
# Each wrk pair runs --rounds times (default 3), nginx and agvd interleaved; the medians count.
# Usage: scripts/bench-http.sh [--seconds N] [--rounds N] [--idle N] [--ws N]   (needs a Release
# build in build/; installs wrk and nginx-light from Debian when missing)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=10 idle=10000 ws=1000 rounds=3
while (($#)); do
  case "$1" in
    --seconds) seconds=$2; shift 2 ;;
    --idle) idle=$2; shift 2 ;;
    --ws) ws=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    -h|--help) sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "bench-http.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
agvd=build/bin/agvd
[[ -x $agvd ]] || { echo "build first: cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release && cmake --build build" >&2; exit 2; }
missing=()
command -v wrk >/dev/null || missing+=(wrk)
[[ -x /usr/sbin/nginx ]] || missing+=(nginx-light)
if ((${#missing[@]})); then
  echo "bench-http: installing ${missing[*]}"
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO=sudo
  $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
ulimit -n "$(ulimit -Hn)"

tmp=$(mktemp -d /tmp/agvd-bench-http.XXXXXX)
chmod 755 "$tmp"  # nginx workers (not root) read the files below
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  [[ -f $tmp/nginx.pid ]] && kill "$(cat "$tmp/nginx.pid")" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

key=agv_bench_$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')
port=$(free_port)
# The cap a little above the idle (or WebSocket) connections, so that /healthz is still answered beside them.
AGV_ADMIN_KEY=$key "$agvd" --sim --port "$port" --data-dir "$tmp/data" --max-connections $(( (idle > ws ? idle : ws) + 64 )) \
  --log-format json >"$tmp/agvd.out" 2>"$tmp/agvd.err" &
pids+=($!)
agvd_pid=$!
# Its ready line (the JSON ready event, or the text line), parsed by the tests' harness.
base=$(python3 tests/support/agvd_harness.py ready --json --pid "$agvd_pid" --timeout 10 "$tmp/agvd.out" "$tmp/agvd.err") || exit 1
auth="Authorization: Bearer $key"
for s in A-west A-east B-west B-east; do  # a few missions, so that the list has something to page
  curl -sf -H "$auth" -d "{\"station\":\"$s\"}" "$base/api/v1/missions" >/dev/null
done
sleep 1

# nginx serving the same bytes from files, on its own loopback port with its own config.
www=$tmp/www; mkdir -p "$www/api/v1"
curl -sf "$base/healthz" >"$www/healthz"
curl -sf -H "$auth" "$base/api/v1/vehicles" >"$www/api/v1/vehicles"
curl -sf -H "$auth" "$base/api/v1/missions?limit=20" >"$www/api/v1/missions"
nport=$(free_port)
cat >"$tmp/nginx.conf" <<CONF
worker_processes $(nproc);
pid $tmp/nginx.pid;
error_log $tmp/nginx.err warn;
events { worker_connections 4096; }
http {
  access_log off;
  sendfile on;
  tcp_nopush on;
  tcp_nodelay on;
  open_file_cache max=64 inactive=60s;
  keepalive_requests 1000000;
  client_body_temp_path $tmp/nginx-body;
  default_type application/json;
  server { listen 127.0.0.1:$nport; root $www; location / { } }
}
CONF
/usr/sbin/nginx -c "$tmp/nginx.conf" -p "$tmp"
nbase=http://127.0.0.1:$nport
sleep 0.5
for f in healthz api/v1/vehicles api/v1/missions; do
  cmp -s <(curl -sf "$nbase/$f") "$www/$f" || { echo "bench-http: nginx does not serve $f" >&2; exit 1; }
done

cat >"$tmp/post.lua" <<'LUA'
local threads = 0
function setup(thread) threads = threads + 1; thread:set("tid", threads) end
function init(args) n = 0; stations = {"A-west", "A-east", "B-west", "B-east"}; token = os.getenv("KEY") end
function request()
  n = n + 1
  local body = '{"station":"' .. stations[n % 4 + 1] .. '"}'
  return wrk.format("POST", "/api/v1/missions", {["Authorization"] = "Bearer " .. token,
    ["Content-Type"] = "application/json", ["Idempotency-Key"] = "bench-" .. tid .. "-" .. n}, body)
end
LUA

# run NAME URL [wrk args...]: one wrk run, printed; its figures appended to NAME's lists
declare -A RPS P50 P99
ms() { awk '{v=$1; if (v ~ /us$/) {sub(/us/,"",v); v/=1000} else if (v ~ /ms$/) {sub(/ms/,"",v)} else if (v ~ /s$/) {sub(/s/,"",v); v*=1000}; printf "%.3f", v}'; }
run() {
  local name=$1 url=$2; shift 2
  local out; out=$(KEY=$key wrk -t2 -c64 -d"${seconds}s" --latency "$@" "$url")
  local rps p50 p99 non2xx
  rps=$(awk '/^Requests\/sec/ {print $2}' <<<"$out")
  p50=$(awk '$1 == "50%" {print $2}' <<<"$out" | ms)
  p99=$(awk '$1 == "99%" {print $2}' <<<"$out" | ms)
  non2xx=$(awk '/Non-2xx/ {print $5}' <<<"$out")
  RPS[$name]+="$rps "; P50[$name]+="$p50 "; P99[$name]+="$p99 "
  printf '%-22s %10s req/s   p50 %8s ms   p99 %8s ms   non-2xx %s\n' "$name" "$rps" "$p50" "$p99" "${non2xx:-0}"
  [[ -z $non2xx ]] || { echo "bench-http: $name answered errors" >&2; exit 1; }
}
median() { tr ' ' '\n' <<<"$1" | grep . | sort -g | awk '{v[NR]=$1} END {print (NR % 2 ? v[(NR+1)/2] : (v[NR/2] + v[NR/2+1]) / 2)}'; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", (b > 0 ? a / b : 0) }'; }

echo "== wrk -t2 -c64 -d${seconds}s, $rounds rounds: nginx and agvd (same bytes) interleaved"
for r in $(seq "$rounds"); do
  run nginx_healthz "$nbase/healthz"
  run agvd_healthz "$base/healthz"
  run nginx_vehicles "$nbase/api/v1/vehicles"
  run agvd_vehicles "$base/api/v1/vehicles" -H "$auth"
  run nginx_missions "$nbase/api/v1/missions"
  run agvd_missions "$base/api/v1/missions?limit=20" -H "$auth"
done
declare -A M
for n in nginx_healthz agvd_healthz nginx_vehicles agvd_vehicles nginx_missions agvd_missions; do M[$n]=$(median "${RPS[$n]}"); done
echo "medians: healthz agvd ${M[agvd_healthz]} / nginx ${M[nginx_healthz]} = $(ratio "${M[agvd_healthz]}" "${M[nginx_healthz]}")x," \
     "vehicles ${M[agvd_vehicles]} / ${M[nginx_vehicles]} = $(ratio "${M[agvd_vehicles]}" "${M[nginx_vehicles]}")x," \
     "missions?limit=20 ${M[agvd_missions]} / ${M[nginx_missions]} = $(ratio "${M[agvd_missions]}" "${M[nginx_missions]}")x"

echo "== $idle idle keep-alive connections held"
idle_json=$(python3 scripts/bench_http_clients.py idle 127.0.0.1 "$port" "$idle" "$agvd_pid")
echo "$idle_json"
echo "== $ws WebSocket clients on vehicles for 20 s"
ws_json=$(python3 scripts/bench_http_clients.py ws 127.0.0.1 "$port" "$ws" 20 "$key")
echo "$ws_json"

# Last: every POST queues a mission, and thousands of them keep the fleet busy afterwards.
echo "== POST /api/v1/missions (wrk Lua: a new Idempotency-Key per request)"
run agvd_post_missions "$base/api/v1/missions" -s "$tmp/post.lua"

python3 - "$idle_json" "$ws_json" <<PY
import json, sys, statistics
out = {"wrk": "-t2 -c64 -d${seconds}s", "rounds": $rounds}
figures = {$(for n in nginx_healthz agvd_healthz nginx_vehicles agvd_vehicles nginx_missions agvd_missions agvd_post_missions; do printf '"%s": ([%s], [%s], [%s]),' "$n" "$(tr ' ' ',' <<<"${RPS[$n]}")" "$(tr ' ' ',' <<<"${P50[$n]}")" "$(tr ' ' ',' <<<"${P99[$n]}")"; done)}
for name, (rps, p50, p99) in figures.items():
    out[name] = {"rps": statistics.median(rps), "p50_ms": statistics.median(p50), "p99_ms": statistics.median(p99)}
for k in ("healthz", "vehicles", "missions"):
    out[f"ratio_{k}"] = round(out[f"agvd_{k}"]["rps"] / out[f"nginx_{k}"]["rps"], 3)
out.update(json.loads(sys.argv[1]))
out.update(json.loads(sys.argv[2]))
print(json.dumps(out))
PY

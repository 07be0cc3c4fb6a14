#!/usr/bin/env bash
# Fails if a lower layer includes an upper one (shared/DESIGN.md: arrows point one way).
# planner/ may use std and Eigen only; devices/ and db/ may not include the server or JSON; the
# emulators are reached only by the simulator; the vehicle knows no server, database or simulator;
# simulator headers only in server/sim and agvd's composition (server/app); Beast and Asio live in
# server/net alone; SQL only in db/.
set -euo pipefail
root=${1:?usage: check_layering.sh REPO_ROOT}
status=0
passes=0
failures=0
check() {  # check DIR PATTERN WHY
  local dir=$root/$1
  if [[ ! -d $dir ]]; then
    echo "layering: $1/ is missing"
    status=1 failures=$((failures + 1))
    return 0
  fi
  if hits=$(grep -rnE "#include *[<\"]($2)" "$dir" --include='*.hpp' --include='*.cpp' --include='*.h'); then
    echo "layering violation in $1/ ($3):"
    echo "$hits"
    status=1 failures=$((failures + 1))
  else
    passes=$((passes + 1))
  fi
}
check planner/include 'boost/|agv/server|agv/devices|agv/db|nlohmann|sqlite|SQLiteCpp|thread>|mutex>' "std and Eigen only"
check planner/src 'boost/|agv/server|agv/devices|agv/db|nlohmann|sqlite|SQLiteCpp|thread>|mutex>' "std and Eigen only"
check devices/include 'agv/server|agv/db|agv/planner|nlohmann|sqlite|SQLiteCpp|boost/beast' "knows nothing of the server or the database"
check devices/src 'agv/server|agv/db|agv/planner|nlohmann|sqlite|SQLiteCpp|boost/beast' "knows nothing of the server or the database"
check devices/emulators 'agv/server|agv/db|agv/planner|agv/sim|nlohmann|sqlite|SQLiteCpp|boost/beast' "emulators know nothing of the server"
check server/vehicle 'agv/server|agv/db|agv/sim|agv/devices/emulators|sqlite|boost/' "the vehicle: planner and devices only"
check server/sim 'agv/server/(api|fleet|stream|http_server|json_codec)|agv/db|sqlite|boost/' "the simulator knows no fleet, database or API"
check server/core 'agv/sim/|agv/devices/emulators|agv/server/(api|auth|http_server|static_files)|sqlite|boost/' "core: vehicle and db only"
check server/fleetsim 'agv/server/(api|auth|http_server|static_files)|agv/devices/emulators|sqlite|boost/' "fleet simulation: sim and core, no API or network"
check server/vda5050/include 'agv/sim/|agv/db|agv/devices/emulators|agv/server/(api|fleet|http_server)|sqlite|boost/' "vda5050: the vehicle and MQTT only (agv-vehicle's --sim lives in its tool)"
check server/vda5050/src 'agv/sim/|agv/db|agv/devices/emulators|agv/server/(api|fleet|http_server)|sqlite|boost/' "vda5050: the vehicle and MQTT only (agv-vehicle's --sim lives in its tool)"
check server/api 'agv/sim/|agv/devices/emulators|agv/server/(http_server|static_files)|sqlite|boost/' "api: core only"
check server/net 'agv/sim/|agv/devices/emulators|sqlite' "net: api only"
check db 'agv/server|agv/devices|agv/planner|boost/' "knows nothing of the rest"
# Boost.Beast and Asio only in the network layer (server/net), nowhere else in the server.
if hits=$(grep -rnE '#include *[<"]boost/(beast|asio)' "$root/server" --include='*.hpp' --include='*.cpp' | grep -v "^$root/server/net/"); then
  echo "layering violation in server/ (Beast and Asio only in server/net):"
  echo "$hits"
  status=1 failures=$((failures + 1))
else
  passes=$((passes + 1))
fi
# SQL only in db/: no statement, transaction or SQL text anywhere in the server.
if hits=$(grep -rnE 'db::Statement|Database::Transaction|sqlite3|"(SELECT|INSERT|UPDATE|DELETE|CREATE|PRAGMA|BEGIN) ' "$root/server" --include='*.hpp' --include='*.cpp'); then
  echo "layering violation in server/ (SQL only in db/: use a store):"
  echo "$hits"
  status=1 failures=$((failures + 1))
else
  passes=$((passes + 1))
fi
echo "$passes passed, $failures failed"
exit $status

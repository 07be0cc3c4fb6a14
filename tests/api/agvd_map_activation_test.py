#!/usr/bin/env python3
"""A map imported and activated the way an integrator does it, against agvd --sim on the shipped
warehouse: POST /api/v1/maps (Moving AI text: the warehouse with a block where station B-east
stands), then POST /api/v1/maps/{id}/activate: admin only; 409 while a mission is queued or driven; 422
listing the station the new map blocks, unless {"force": true}; then the site map, the vehicles and
the simulated world drive it (a goal in the new block refused, a mission completed), the stream
sends a fresh grid snapshot of it, the session and the map list say which map is active, and the
choice survives a restart.

Usage: agvd_map_activation_test.py PATH/TO/agvd
"""
import json
import os
import shutil
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import Agvd, WebSocket, check, wait_for  # noqa: E402

AGVD = sys.argv[1]
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ADMIN = "map-admin-key"
# Station B-east of docker/scenarios/warehouse.json stands at (16.5, 8.4); the map is 60 x 40
# cells of 0.3 m, rows from the top.
BLOCK_X, BLOCK_Y = 16.5, 8.4


def blocked_map():
    """The shipped warehouse map with a 1.5 m block of obstacle centred on station B-east."""
    with open(os.path.join(ROOT, "docker", "scenarios", "warehouse.map")) as f:
        lines = f.read().splitlines()
    at = lines.index("map") + 1
    height = int(lines[1].split()[1])
    rows = [list(r) for r in lines[at:at + height]]
    col, row = int(BLOCK_X / 0.3), height - 1 - int(BLOCK_Y / 0.3)
    for r in range(row - 2, row + 3):
        for c in range(col - 2, col + 3):
            rows[r][c] = "@"
    return "\n".join(lines[:at] + ["".join(r) for r in rows]) + "\n"


def grid_snapshot(w, timeout=15):
    """The next grid snapshot's geometry (its text frame) and cells (the binary frame after it)."""
    deadline = time.time() + timeout
    meta = None
    while time.time() < deadline:
        op, payload = w.recv()
        if op == 1:
            m = json.loads(payload)
            if m.get("topic") == "grid" and m.get("type") == "snapshot":
                meta = m["data"]
        elif op == 2 and meta is not None and payload[20] == 0:
            return meta, payload
    return None, None


def main():
    tmp = tempfile.mkdtemp(prefix="agvd-maps-")
    try:
        run(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    sys.exit(check.summary())


def run(tmp):
    data = os.path.join(tmp, "data")
    a = Agvd(AGVD, data, env={"AGV_ADMIN_KEY": ADMIN})
    s, _, op = a.call("POST", "/api/v1/keys", key=ADMIN, body={"name": "wms", "role": "operator"})
    okey = op["key"]

    def vehicles():
        return a.call("GET", "/api/v1/vehicles", key=okey)[2]["items"]
    check("vehicles idle and localized", bool(wait_for(lambda: all(v["state"] == "idle" and v["localization"]["localized"]
                                                                   for v in vehicles()), 30)))
    s, _, session = a.call("GET", "/api/v1/session", key=okey)
    site_map = session["activeMapId"]
    check("session: the site file's map is active", s == 200 and session["mapId"] == site_map, str(session))

    s, _, m = a.call("POST", "/api/v1/maps?name=warehouse-blocked&resolution=0.3", key=ADMIN, body=blocked_map().encode(),
                     headers={"Content-Type": "text/plain"})
    check("the new map imported: 201, not active", s == 201 and m["active"] is False and m["width"] == 60, str(m))
    new = m["id"]
    s, _, listing = a.call("GET", "/api/v1/maps", key=okey)
    active = [x["id"] for x in listing["items"] if x["active"]]
    check("map list: only the site map active", active == [site_map], str(listing))

    # Refusals, none of which changes anything.
    s, _, b = a.call("POST", f"/api/v1/maps/{new}/activate", key=okey, body={})
    check("activate needs admin: 403", s == 403, str(b))
    s, _, b = a.call("POST", "/api/v1/maps/999999/activate", key=ADMIN, body={})
    check("activate an unknown map: 404", s == 404, str(b))
    s, _, b = a.call("POST", f"/api/v1/maps/{new}/activate", key=ADMIN, body={"force": "yes"})
    check("activate with force not a boolean: 422 on force", s == 422 and b.get("field") == "force", str(b))
    s, _, running = a.call("POST", "/api/v1/missions", key=okey, body={"station": "A-east", "vehicleId": "agv-1"})
    wait_for(lambda: a.call("GET", f"/api/v1/missions/{running['id']}", key=okey)[2]["state"] in ("assigned", "active"), 10)
    s, _, b = a.call("POST", f"/api/v1/maps/{new}/activate", key=ADMIN, body={"force": True})
    now = a.call("GET", f"/api/v1/missions/{running['id']}", key=okey)[2]
    check("activate while a vehicle has a mission: 409 naming it", s == 409 and "agv-1" in b.get("detail", ""),
          f"{b} (the mission: {now.get('state')}, {now.get('events')})")
    a.call("POST", f"/api/v1/missions/{running['id']}/cancel", key=okey)
    check("the mission cancelled, its vehicle idle again",
          bool(wait_for(lambda: a.call("GET", "/api/v1/vehicles/agv-1", key=okey)[2]["state"] == "idle", 30)))

    w = WebSocket(a, f"/api/v1/stream?key={okey}&topics=grid")
    meta, cells = grid_snapshot(w)
    check("stream: the grid snapshot is of the site map", meta is not None and meta["mapId"] == site_map, str(meta))

    s, _, b = a.call("POST", f"/api/v1/maps/{new}/activate", key=ADMIN)
    listed = [x["what"] for x in b.get("blocked", [])]
    check("activate over a station in its obstacles: 422 listing it, not activated",
          s == 422 and any("B-east" in x for x in listed) and b.get("field") == "force", str(b))
    check("refused: the site map still active", a.call("GET", "/api/v1/session", key=okey)[2]["activeMapId"] == site_map)

    s, _, b = a.call("POST", f"/api/v1/maps/{new}/activate", key=ADMIN, body={"force": True})
    check("activate with force: 200, active, the blocked station listed",
          s == 200 and b["activeMapId"] == new and b["map"]["active"] is True and any("B-east" in x["what"] for x in b["blocked"]), str(b))
    meta, cells = grid_snapshot(w)
    check("stream: a fresh grid snapshot of the new map", meta is not None and meta["mapId"] == new, str(meta))
    if cells is not None:
        width = int.from_bytes(cells[16:18], "little")
        col, row = int(BLOCK_X / 0.3), 40 - 1 - int(BLOCK_Y / 0.3)
        check("stream: the snapshot's cells have the new block", width == 60 and cells[24 + row * width + col] >= 253,
              str(cells[24 + row * width + col] if width == 60 else width))
    w.close()
    s, _, listing = a.call("GET", "/api/v1/maps", key=okey)
    check("map list: the new map active, only it", [x["id"] for x in listing["items"] if x["active"]] == [new], str(listing))
    check("session: the new map active", a.call("GET", "/api/v1/session", key=okey)[2]["activeMapId"] == new)

    # The site map is the new one: a goal inside its block is refused; the vehicles drive it.
    s, _, b = a.call("POST", "/api/v1/missions", key=okey, body={"steps": [{"x": BLOCK_X, "y": BLOCK_Y}]})
    check("a goal in the new map's block: 422", s == 422, str(b))
    s, _, m1 = a.call("POST", "/api/v1/missions", key=okey, body={"station": "A-east", "vehicleId": "agv-1"})
    ok = wait_for(lambda: a.call("GET", f"/api/v1/missions/{m1['id']}", key=okey)[2]["state"] in ("completed", "failed"), 120)
    end = a.call("GET", f"/api/v1/missions/{m1['id']}", key=okey)[2]
    check("a mission on the new map completes", bool(ok) and end["state"] == "completed", str(end.get("events")))
    a.stop()

    # The choice survives a restart.
    a = Agvd(AGVD, data, env={"AGV_ADMIN_KEY": ADMIN})
    check("after a restart: the new map active", a.call("GET", "/api/v1/session", key=okey)[2]["activeMapId"] == new)
    w = WebSocket(a, f"/api/v1/stream?key={okey}&topics=grid")
    meta, _ = grid_snapshot(w)
    check("after a restart: the stream's grid is the new map", meta is not None and meta["mapId"] == new, str(meta))
    w.close()
    check("after a restart: vehicles idle and localized on it",
          bool(wait_for(lambda: all(v["state"] == "idle" and v["localization"]["localized"] for v in vehicles()), 30)))
    s, _, m2 = a.call("POST", "/api/v1/missions", key=okey, body={"station": "A-west", "vehicleId": "agv-1"})
    ok = wait_for(lambda: a.call("GET", f"/api/v1/missions/{m2['id']}", key=okey)[2]["state"] in ("completed", "failed"), 120)
    end = a.call("GET", f"/api/v1/missions/{m2['id']}", key=okey)[2]
    check("after a restart: a mission on it completes", bool(ok) and end["state"] == "completed", str(end.get("events")))
    a.stop()


if __name__ == "__main__":
    main()

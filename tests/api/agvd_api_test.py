#!/usr/bin/env python3
"""The REST API of agvd over real sockets, the way a WMS drives it: agvd --sim on a free port with a
temporary data directory; keys and roles, missions (create, list, page, cancel, idempotent retry,
completion), every error case, the OpenAPI document, and kill -9 while missions are being created.

Usage: agvd_api_test.py PATH/TO/agvd
"""
import json
import math
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import Agvd, WebSocket, check, seq_of, wait_for  # noqa: E402

AGVD = sys.argv[1]
def ids_of(listing):
    return [x["id"] for x in listing["items"]]


def path_clearance(path, c):
    """The distance from the point c to the polyline path ([x, y, ...] points); inf for no path."""
    pts = [p[:2] for p in path]
    if len(pts) == 1:
        return math.hypot(pts[0][0] - c[0], pts[0][1] - c[1])
    best = math.inf
    for (ax, ay), (bx, by) in zip(pts, pts[1:]):
        dx, dy = bx - ax, by - ay
        n = dx * dx + dy * dy
        t = 0.0 if n == 0 else max(0.0, min(1.0, ((c[0] - ax) * dx + (c[1] - ay) * dy) / n))
        best = min(best, math.hypot(c[0] - ax - t * dx, c[1] - ay - t * dy))
    return best


def main():
    tmp = tempfile.mkdtemp(prefix="agvd-api-")
    try:
        run(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    sys.exit(check.summary())


def run(tmp):
    data = os.path.join(tmp, "data")
    env = {k: v for k, v in os.environ.items() if k != "AGV_ADMIN_KEY"}
    os.environ.pop("AGV_ADMIN_KEY", None)
    a = Agvd(AGVD, data)
    base = a.url
    key_file = os.path.join(data, "admin.key")
    check("admin key written on first start", os.path.exists(key_file))
    check("admin.key is mode 0600", stat.S_IMODE(os.stat(key_file).st_mode) == 0o600)
    admin = open(key_file).read().strip()
    check("admin key printed once", [line for line in a.lines if admin in line and "admin key (shown once" in line] != [],
          "".join(a.lines))

    # --- auth and roles
    s, _, b = a.call("GET", "/healthz")
    check("healthz without a key", s == 200 and b["status"] == "ok")
    s, h, b = a.call("GET", "/api/v1/vehicles")
    check("no key: 401 problem+json", s == 401 and b["status"] == 401 and "Authorization" in b["detail"], str(b))
    s, _, b = a.call("GET", "/api/v1/vehicles", key="wrong")
    check("wrong key: 401", s == 401 and "not valid" in b["detail"])
    s, _, viewer = a.call("POST", "/api/v1/keys", key=admin, body={"name": "wall screen", "role": "viewer"})
    check("admin creates a viewer key", s == 201 and viewer["key"].startswith("agv_"))
    s, _, operator = a.call("POST", "/api/v1/keys", key=admin, body={"name": "wms", "role": "operator"})
    check("admin creates an operator key", s == 201)
    vkey, okey = viewer["key"], operator["key"]
    s, _, b = a.call("GET", "/api/v1/keys", key=admin)
    check("keys listed without secrets", s == 200 and all("key" not in k for k in b["items"]) and len(b["items"]) == 3)
    s, _, b = a.call("GET", "/api/v1/keys", key=okey)
    check("keys need admin: 403", s == 403 and "admin" in b["detail"])
    s, _, b = a.call("POST", "/api/v1/keys", key=admin, body={"name": "x", "role": "god"})
    check("a bad role: 422 with the field", s == 422 and b["field"] == "role")
    s, _, b = a.call("GET", "/api/v1/session", key=vkey)
    check("session: the key's name and role, simulation", s == 200 and b["name"] == "wall screen" and b["role"] == "viewer"
          and b["simulation"] is True, str(b))
    s, _, b = a.call("GET", "/api/v1/session", key="wrong")
    check("session with a wrong key: 401", s == 401)

    # --- vehicles
    s, _, b = a.call("GET", "/api/v1/vehicles", key=vkey)
    check("viewer lists vehicles", s == 200 and len(b["items"]) >= 3)
    ids = [v["id"] for v in b["items"]]

    def all_idle_and_localized():
        items = a.call("GET", "/api/v1/vehicles", key=vkey)[2]["items"]
        return len(items) == len(ids) and all(v["state"] == "idle" and v["localization"]["localized"] for v in items)
    online = wait_for(all_idle_and_localized, 30)
    check("vehicles come up idle and localized", bool(online))
    s, _, b = a.call("GET", "/api/v1/vehicles/" + ids[0], key=vkey)
    check("one vehicle: pose, links, path", s == 200 and b["id"] == ids[0] and set(b["pose"]) == {"x", "y", "theta"}
          and set(b["links"]) == {"lms151", "nav200", "motor"} and isinstance(b.get("path"), list), str(b))
    check("a vehicle: footprint, tracking error, last re-plan time",
          b["size"]["lengthM"] > 0 and b["size"]["widthM"] > 0 and set(b["tracking"]) == {"errorM", "maxM", "rmsM"}
          and "lastReplanUs" in b, str(b))
    # Traffic control's view: an idle vehicle is free and holds the cells under it (its footprint
    # with the margin), in grid cells inside the map.
    t = b.get("traffic", {})
    check("a vehicle: traffic {state, waitingFor, claimedCells}, idle: free, its own cells claimed",
          t.get("state") == "free" and t.get("waitingFor") is None and isinstance(t.get("claimedCells"), list)
          and 4 <= len(t["claimedCells"]) <= 200 and all(len(c) == 2 and c[0] >= 0 and c[1] >= 0 for c in t["claimedCells"]), str(t))
    claims = [{tuple(c) for c in v["traffic"]["claimedCells"]} for v in a.call("GET", "/api/v1/vehicles", key=vkey)[2]["items"]]
    check("claims of different vehicles never share a cell",
          all(not (claims[i] & claims[j]) for i in range(len(claims)) for j in range(i + 1, len(claims))), str([len(c) for c in claims]))
    s, _, b = a.call("GET", "/api/v1/vehicles/nope", key=vkey)
    check("unknown vehicle: 404", s == 404)
    s, _, b = a.call("POST", "/api/v1/vehicles/" + ids[0] + "/actions", key=okey, body={"action": "fly"})
    check("unknown action: 422", s == 422 and b["field"] == "action")
    s, _, b = a.call("POST", "/api/v1/vehicles/" + ids[0] + "/actions", key=vkey, body={"action": "pause"})
    check("actions need operator: 403", s == 403)

    # --- missions: errors first, none of them stores anything
    def count():
        return len(a.call("GET", "/api/v1/missions?limit=500", key=vkey)[2]["items"])
    before = count()
    cases = [
        ("bad JSON", dict(body=b'{"goal":'), 400, None),
        ("no goal", dict(body={"priority": 1}), 422, "goal"),
        ("goal outside the map", dict(body={"goal": {"x": 500, "y": 1}}), 422, "goal.x"),
        ("goal inside an obstacle", dict(body={"goal": {"x": 3.0, "y": 3.0}}), 422, "goal.x"),
        ("x not a number", dict(body={"goal": {"x": "a", "y": 1}}), 422, "goal.x"),
        ("unknown station", dict(body={"station": "moon"}), 422, "station"),
        ("unknown vehicle", dict(body={"station": "A-east", "vehicleId": "agv-99"}), 422, "vehicleId"),
        ("bad priority", dict(body={"station": "A-east", "priority": "high"}), 422, "priority"),
        ("bad deadline", dict(body={"station": "A-east", "deadline": "tomorrow"}), 422, "deadline"),
        ("a bad step", dict(body={"steps": [{"station": "A-east"}, {"x": 1}]}), 422, "steps[1].y"),
    ]
    for name, kw, status, field in cases:
        s, _, b = a.call("POST", "/api/v1/missions", key=okey, **kw)
        ok = s == status and isinstance(b, dict) and b.get("status") == status and b.get("detail")
        if field:
            ok = ok and b.get("field") == field
        check(f"mission error: {name} -> {status}", ok, f"{s} {b}")
    # A body over the limit: refused from its Content-Length, before it is read.
    import http.client
    conn = http.client.HTTPConnection(base.replace("http://", ""), timeout=10)
    conn.putrequest("POST", "/api/v1/missions")
    conn.putheader("Authorization", "Bearer " + okey)
    conn.putheader("Content-Type", "application/json")
    conn.putheader("Content-Length", str(2 << 20))
    conn.endheaders()
    try:
        conn.send(b"{" + b" " * 1000)
    except OSError:
        pass
    r = conn.getresponse()
    b = json.loads(r.read())
    check("mission error: huge body -> 413", r.status == 413 and b["status"] == 413 and "larger than" in b["detail"], str(b))
    conn.close()
    s, _, b = a.call("POST", "/api/v1/missions", key=vkey, body={"station": "A-east"})
    check("missions need operator: 403", s == 403)
    check("no error stored a mission", count() == before)
    s, _, b = a.call("GET", "/api/v1/missions/999999", key=vkey)
    check("unknown mission: 404", s == 404)
    s, _, b = a.call("GET", "/api/v1/missions?state=flying", key=vkey)
    check("unknown state filter: 400", s == 400 and b["field"] == "state")

    # --- a mission driven to completion, with an idempotent retry
    body = {"station": "B-east", "priority": 5}
    s, h, m1 = a.call("POST", "/api/v1/missions", key=okey, body=body, headers={"Idempotency-Key": "order-4711"})
    check("mission created: 201 with Location", s == 201 and m1["state"] == "queued" and h["Location"].endswith(str(m1["id"])))
    n_after_first = count()
    s, h, m1b = a.call("POST", "/api/v1/missions", key=okey, body=body, headers={"Idempotency-Key": "order-4711"})
    check("retried POST: the first answer, no second mission", s == 200 and m1b["id"] == m1["id"] and
          h.get("Idempotent-Replayed") == "true" and count() == n_after_first, f"{s} {h.get('Idempotent-Replayed')}")
    s, _, b = a.call("POST", "/api/v1/missions", key=okey, body={"station": "A-east"}, headers={"Idempotency-Key": "order-4711"})
    check("the key reused for another request: 422", s == 422 and b["field"] == "Idempotency-Key")
    done = wait_for(lambda: a.call("GET", f"/api/v1/missions/{m1['id']}", key=vkey)[2]["state"] in
                    ("completed", "failed"), 120)
    s, _, m = a.call("GET", f"/api/v1/missions/{m1['id']}", key=vkey)
    check("the mission reaches completed", m["state"] == "completed", str(m))
    reasons = [e["reason"] for e in m["events"]]
    check("its history: accepted, assigned, active, goal reached",
          reasons[0] == "accepted" and any(r.startswith("assigned to") for r in reasons) and reasons[-1] == "goal reached", str(reasons))
    s, _, v = a.call("GET", "/api/v1/vehicles/" + m["vehicleId"], key=vkey)
    check("the vehicle stands at the station", abs(v["pose"]["x"] - 16.5) < 0.15 and abs(v["pose"]["y"] - 8.4) < 0.15, str(v["pose"]))

    # --- paging, filters, cancel
    m1_on = m["vehicleId"]  # the vehicle that drove m1
    created = []
    for i in range(5):
        s, _, b = a.call("POST", "/api/v1/missions", key=okey,
                       body={"steps": [{"station": "A-west"}, {"x": 7.2, "y": 6.6, "theta": 1.57}], "vehicleId": "agv-1"})
        created.append(b["id"])
    s, _, p1 = a.call("GET", "/api/v1/missions?limit=2", key=vkey)
    check("page 1: newest first, a cursor", s == 200 and [x["id"] for x in p1["items"]] == created[::-1][:2] and p1["nextCursor"])
    s, _, p2 = a.call("GET", "/api/v1/missions?limit=2&cursor=" + p1["nextCursor"], key=vkey)
    check("page 2 continues", [x["id"] for x in p2["items"]] == created[::-1][2:4])
    # The vehicle filter is on the vehicle a mission was assigned to: created[0] once agv-1 has it,
    # not the four queued behind it (no vehicle yet), m1 only if agv-1 drove it.
    assigned = wait_for(lambda: a.call("GET", f"/api/v1/missions/{created[0]}", key=vkey)[2]["vehicleId"] == "agv-1", 10, step=0.1)
    s, _, b = a.call("GET", "/api/v1/missions?vehicleId=agv-1&limit=100", key=vkey)
    got = ids_of(b)
    check("filter by vehicle: agv-1's missions, only those", s == 200 and bool(assigned) and created[0] in got
          and not set(created[1:]) & set(got) and (m1["id"] in got) == (m1_on == "agv-1")
          and all(x["vehicleId"] == "agv-1" for x in b["items"]), f"{got} created {created} m1 {m1['id']} on {m1_on}")
    other = next(v for v in ids if v != "agv-1")
    s, _, b = a.call("GET", f"/api/v1/missions?vehicleId={other}&limit=100", key=vkey)
    got = ids_of(b)
    check("filter by another vehicle: none of agv-1's", s == 200 and not set(created) & set(got)
          and all(x["vehicleId"] == other for x in b["items"]) and (m1["id"] in got) == (m1_on == other), str(got))
    s, _, b = a.call("GET", "/api/v1/missions?cursor=abc", key=vkey)
    check("a bad cursor: 400", s == 400 and b["field"] == "cursor")
    s, _, b = a.call("POST", f"/api/v1/missions/{created[-1]}/cancel", key=okey)
    check("cancel: cancelled with the reason", s == 200 and b["state"] == "cancelled" and "wms" in b["failureReason"])
    s, _, b = a.call("POST", f"/api/v1/missions/{created[-1]}/cancel", key=okey)
    check("cancel again: 409", s == 409)
    s, _, b = a.call("GET", "/api/v1/missions?state=cancelled&limit=100", key=vkey)
    got = ids_of(b)
    check("filter by state: the cancelled one, no other", s == 200 and created[-1] in got and m1["id"] not in got
          and not set(created[:-1]) & set(got) and all(x["state"] == "cancelled" for x in b["items"]), str(got))
    s, _, b = a.call("GET", "/api/v1/missions?state=completed&limit=100", key=vkey)
    got = ids_of(b)
    check("filter by state: completed has m1, not the cancelled one", s == 200 and m1["id"] in got and created[-1] not in got
          and all(x["state"] == "completed" for x in b["items"]), str(got))

    # --- stations and maps
    s, _, b = a.call("GET", "/api/v1/stations", key=vkey)
    check("stations of the site", s == 200 and any(x["name"] == "A-east" for x in b["items"]))
    s, _, b = a.call("POST", "/api/v1/stations", key=okey, body={"name": "charger", "pose": {"x": 12.0, "y": 4.8, "theta": 0}})
    listed = [x for x in a.call("GET", "/api/v1/stations", key=vkey)[2]["items"] if x["name"] == "charger"]
    check("a station added: 201, then listed with its pose", s == 201 and len(listed) == 1
          and (listed[0]["pose"]["x"], listed[0]["pose"]["y"]) == (12.0, 4.8), f"{s} {listed}")
    s, _, b = a.call("POST", "/api/v1/stations", key=okey, body={"name": "charger", "pose": {"x": 12.0, "y": 4.8}})
    check("a duplicate station: 409", s == 409)
    s, _, b = a.call("DELETE", "/api/v1/stations/charger", key=okey)
    left = [x["name"] for x in a.call("GET", "/api/v1/stations", key=vkey)[2]["items"]]
    check("a station removed: 204, no longer listed", s == 204 and "charger" not in left and "A-east" in left, f"{s} {left}")
    s, _, maps = a.call("GET", "/api/v1/maps", key=vkey)
    check("the site's map", s == 200 and maps["items"] and maps["items"][0]["width"] > 0)
    mid = maps["items"][0]["id"]
    s, h, grid = a.call("GET", f"/api/v1/maps/{mid}/grid", key=vkey)
    check("the grid: width x height bytes", s == 200 and len(grid) == int(h["X-Grid-Width"]) * int(h["X-Grid-Height"]))

    # --- map import: Moving AI text and a ROS map_server PGM + YAML
    text = "type octile\nheight 3\nwidth 4\nmap\n....\n.@@.\n....\n"
    s, h, b = a.call("POST", "/api/v1/maps?name=hall&resolution=0.5", key=admin, body=text.encode(),
                   headers={"Content-Type": "text/plain"})
    check("a Moving AI map imported", s == 201 and b["width"] == 4 and b["height"] == 3 and b["resolution"] == 0.5, str(b))
    s, _, g = a.call("GET", f"/api/v1/maps/{b['id']}/grid", key=vkey)
    check("its grid: the obstacles where the text has them", s == 200 and list(g[4:8]) == [0, 254, 254, 0], str(list(g)))
    s, _, b2 = a.call("POST", "/api/v1/maps?name=hall", key=admin, body=text.encode(), headers={"Content-Type": "text/plain"})
    check("the same name again: version 2", s == 201 and b2["version"] == 2)
    import base64
    pgm = b"P5\n3 2\n255\n" + bytes([254, 0, 254, 205, 254, 254])
    yaml = "image: some/dir/hall.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n"
    s, _, b3 = a.call("POST", "/api/v1/maps", key=admin, body={"name": "ros-hall", "yaml": yaml, "pgm": base64.b64encode(pgm).decode()})
    check("a ROS map imported", s == 201 and b3["width"] == 3 and b3["origin"] == [1.0, 2.0], str(b3))
    s, _, g = a.call("GET", f"/api/v1/maps/{b3['id']}/grid", key=vkey)
    check("its grid: free, lethal, unknown", s == 200 and list(g) == [0, 254, 0, 255, 0, 0], str(list(g)))
    s, _, b = a.call("POST", "/api/v1/maps?name=bad", key=admin, body=b"type octile\nheight x\n", headers={"Content-Type": "text/plain"})
    check("a broken map: 422 and why", s == 422 and "not a map" in b["detail"], str(b))
    s, _, b = a.call("POST", "/api/v1/maps?name=hall", key=okey, body=text.encode(), headers={"Content-Type": "text/plain"})
    check("map import needs admin", s == 403)

    # --- the OpenAPI document: every route in it answers, every route answered is in it
    s, _, doc = a.call("GET", "/api/v1/openapi.json", key=vkey)
    check("openapi 3", s == 200 and doc["openapi"].startswith("3."))
    subst = {"{id}": str(created[0]), "{name}": "A-east"}
    for path, ops in doc["paths"].items():
        for method in ops:
            concrete = path
            if path.startswith("/api/v1/vehicles/"):
                concrete = concrete.replace("{id}", ids[0])
            elif path.startswith("/api/v1/maps/"):
                concrete = concrete.replace("{id}", str(mid))
            elif path.startswith("/api/v1/keys/"):
                concrete = concrete.replace("{id}", "999999")
            for k, v in subst.items():
                concrete = concrete.replace(k, v)
            if method.upper() == "DELETE" and "stations" in path:
                concrete = "/api/v1/stations/none-such"
            s, _, b = a.call(method.upper(), concrete, key=admin, body={} if method.upper() == "POST" else None)
            # Answers: routed (not "no such route", not 405), and not broken (a 5xx is a failure;
            # /readyz's own 503 is its answer "not ready", with what is not).
            not_ready = path == "/readyz" and s == 503 and isinstance(b, dict) and b.get("ready") is False
            routed = (not (isinstance(b, dict) and "no such route" in str(b.get("detail", ""))) and s != 405
                      and (0 < s < 500 or not_ready))
            check(f"openapi route answers: {method.upper()} {path}", routed, f"{s} {b}")
    s, _, metrics = a.call("GET", "/metrics", key=vkey)
    metrics = metrics.decode() if isinstance(metrics, bytes) else metrics
    seen = set(re.findall(r'route="([A-Z]+ [^"]+)"', metrics))
    for name in ("agvd_traffic_waits_total", "agvd_traffic_yields_total", "agvd_traffic_deadlocks_detected_total",
                 "agvd_traffic_deadlocks_resolved_total", "agvd_traffic_max_wait_seconds"):
        check(f"metrics: {name}", re.search(rf"^{name} [0-9.e+-]+$", metrics, re.M) is not None)
    # Latencies of the loop and the fleet: every vehicle's scan-to-command p99 (real scans by now,
    # measured, well under a second), and the choice of a vehicle for the missions assigned so far.
    # (NaN for a vehicle that has not driven yet: the figure is of scans that led to a command.)
    s2c = {v: float(x) for v, x in re.findall(r'^agvd_scan_to_command_seconds\{vehicle="([^"]+)",quantile="0.99"\} ([0-9.e+-]+|NaN)$',
                                             metrics, re.M)}
    measured = [x for x in s2c.values() if x == x]
    check("metrics: scan-to-command p99 for every vehicle, measured for those that drove, under a second",
          set(s2c) == set(ids) and measured and all(0 < x < 1 for x in measured), str(s2c))
    assigned = re.search(r"^agvd_fleet_assign_seconds_count (\d+)$", metrics, re.M)
    assign99 = re.search(r'^agvd_fleet_assign_seconds\{quantile="0.99"\} ([0-9.e+-]+)$', metrics, re.M)
    check("metrics: the choice of a vehicle timed for the missions assigned (p99 under a second)",
          assigned and int(assigned.group(1)) >= 1 and assign99 and 0 < float(assign99.group(1)) < 1,
          f"{assigned and assigned.group(0)} {assign99 and assign99.group(0)}")
    # Each choice's CPU time lies within its wall time, so every quantile of the one within the
    # other's (1 us of slack for the two clocks).
    quantiles = {(kind, q): float(x) for kind, q, x in re.findall(
        r'^agvd_fleet_assign_(seconds|cpu_seconds)\{quantile="(0.5|0.99)"\} ([0-9.e+-]+)$', metrics, re.M)}
    check("metrics: ... and its CPU time, measured, each quantile within the wall time's",
          len(quantiles) == 4 and quantiles[("cpu_seconds", "0.5")] > 0
          and all(quantiles[("cpu_seconds", q)] <= quantiles[("seconds", q)] + 1e-6 for q in ("0.5", "0.99")),
          str(quantiles))
    documented = {f"{m.upper()} {p}" for p, ops in doc["paths"].items() for m in ops}
    check("openapi: a document with routes", len(documented) >= 20, str(sorted(documented)))
    # Every documented route was called just above: each must be counted under its own label.
    check("metrics: every route called is counted by its route label", documented <= seen, str(sorted(documented - seen)))
    check("every route answered is documented", seen and seen <= documented, str(seen - documented))
    n_created = re.search(r'agvd_http_requests_total\{route="POST /api/v1/missions",status="201"\} (\d+)', metrics)
    check("metrics: the missions created, by route and status", n_created and int(n_created.group(1)) >= len(created) + 1,
          str(n_created and n_created.group(0)))
    check("metrics: missions by state", 'agvd_missions{state="completed"}' in metrics)

    # --- the WebSocket stream
    w = WebSocket(a, "/api/v1/stream")
    check("stream without a key: 401", w.status == 401)
    w.close()
    w = WebSocket(a, f"/api/v1/stream?key={vkey}&topics=vehicles,paths,grid,missions,events")
    check("stream: upgraded", w.status == 101)
    frames = []
    deadline = time.time() + 5
    while time.time() < deadline and len(frames) < 8:
        frames.append(w.recv())
    texts = [json.loads(p) for op, p in frames if op == 1]
    snaps = {t["topic"] for t in texts if t["type"] == "snapshot"}
    check("stream: a snapshot of each topic first", {"vehicles", "paths", "grid", "missions", "events"} <= snaps, str(snaps))
    grid_meta = next(t for t in texts if t["topic"] == "grid")
    full = [p for op, p in frames if op == 2]
    check("stream: the grid snapshot as one binary frame", full and full[0][:4] == b"AGVG" and full[0][20] == 0 and
          len(full[0]) == 24 + grid_meta["data"]["width"] * grid_meta["data"]["height"])
    # The missions of the paging checks are not this section's business: cancelled, so that the
    # stream's mission runs at once (and its 180 s measure only it).
    for mm in a.call("GET", "/api/v1/missions?limit=100", key=vkey)[2]["items"]:
        if mm["state"] not in ("completed", "failed", "cancelled"):
            a.call("POST", f"/api/v1/missions/{mm['id']}/cancel", key=okey)
    wait_for(lambda: all(v["state"] == "idle" for v in a.call("GET", "/api/v1/vehicles", key=vkey)[2]["items"]), 20)
    s, _, m2 = a.call("POST", "/api/v1/missions", key=okey, body={"station": "A-east", "vehicleId": "agv-1"})
    seen_states, seqs, grid_updates, vehicle_updates = [], [seq_of(*f) for f in frames], [], 0
    dropped = False
    box, before, probes, last_probe = None, None, [], 0.0
    deadline = time.time() + 180
    while time.time() < deadline and "completed" not in seen_states and "failed" not in seen_states:
        op, p = w.recv()
        seqs.append(seq_of(op, p))
        if op == 2:
            grid_updates.append(p)
            continue
        t = json.loads(p)
        if t["topic"] == "missions" and t["type"] == "event" and t["data"]["mission"]["id"] == m2["id"]:
            seen_states.append(t["data"]["event"]["state"])
        if t["topic"] == "vehicles":
            vehicle_updates += 1
            v = next(x for x in t["data"] if x["id"] == "agv-1")
            if not dropped and v["state"] == "moving" and v["pose"]["x"] > 3.0:
                # The operator drops a box on the vehicle's planned path, 2.5 m ahead (into the
                # world, not the map): the paper's experiment, live.
                before = a.call("GET", "/api/v1/vehicles/agv-1", key=vkey)[2]
                path = before["path"]
                along, target = 0.0, None
                for (ax, ay), (bx, by) in zip(path, path[1:]):
                    along += math.hypot(bx - ax, by - ay)
                    if along >= 2.5:
                        target = (bx, by)
                        break
                if target:
                    box = (target[0], target[1], 0.4)
                    dropped = a.call("POST", "/api/v1/sim/obstacles", key=okey,
                                     body={"x": box[0], "y": box[1], "size": box[2]})[0] == 201
            elif dropped and time.time() - last_probe >= 0.1:
                # From then on, at up to 10 Hz: re-plans, the planned path's distance from the
                # box's centre, and where the world has the vehicle (its truth, not the estimate).
                last_probe = time.time()
                d = a.call("GET", "/api/v1/vehicles/agv-1", key=vkey)[2]
                tp = d["sim"]["truePose"]
                probes.append({"replans": d["replans"], "dist": math.hypot(tp["x"] - box[0], tp["y"] - box[1]),
                               "clearance": path_clearance(d["path"], box) if d["path"] else None, "contacts": d["sim"]["contacts"]})
    check("stream: the mission's events as they happen", seen_states[:3] == ["assigned", "active", "completed"][:len(seen_states[:3])]
          and "completed" in seen_states, str(seen_states))
    check("stream: sequence numbers without gaps", seqs == list(range(seqs[0], seqs[0] + len(seqs))), str(seqs[:20]))
    check("stream: poses at up to 10 Hz", vehicle_updates > 20)
    check("a box dropped into the simulated world", dropped)
    # The box: it was on the planned path (the path through its centre), 2.5 m along it; the
    # vehicle re-planned around it before it got there (a path that keeps its half-width plus the
    # box's half-size off the box's centre), no path after that went through it again, its true
    # centre never came nearer, the world counted no contact, and the mission completed.
    if dropped:
        need = before["size"]["widthM"] / 2 + box[2] / 2
        tp0 = before["sim"]["truePose"]
        ahead = math.hypot(tp0["x"] - box[0], tp0["y"] - box[1])
        on_path = path_clearance(before["path"], box)
        trace = [(round(p["dist"], 2), p["clearance"] and round(p["clearance"], 2), p["replans"]) for p in probes[:40]]
        check("box drop: on the planned path, ahead of the vehicle", on_path < box[2] / 2 and 1.0 <= ahead <= 3.5,
              f"path {on_path:.2f} m from the box, the vehicle {ahead:.2f} m")
        around = next((i for i, p in enumerate(probes) if p["clearance"] is not None and p["clearance"] >= need), None)
        closest = min(range(len(probes)), key=lambda i: probes[i]["dist"]) if probes else None
        check("box drop: the vehicle re-planned around it before reaching it", around is not None and around <= closest
              and probes[around]["replans"] > before["replans"] and probes[around]["dist"] >= need,
              f"need {need:.2f} m, replans before {before['replans']}, around at {around}, closest at {closest}; "
              f"(distance, path clearance, replans): {trace}")
        later = [p for p in probes[around or 0:] if p["clearance"] is not None]
        check("box drop: every path from then on keeps half-width + half-size off its centre",
              around is not None and later and min(p["clearance"] for p in later) >= need,
              f"need {need:.2f} m; {len(later)} paths, nearest {later and min(p['clearance'] for p in later)}; {trace}")
        check("box drop: the vehicle's true centre never nearer the box than that", probes and min(p["dist"] for p in probes) >= need,
              f"need {need:.2f} m, nearest {probes and min(p['dist'] for p in probes)}")
        after = a.call("GET", "/api/v1/vehicles/agv-1", key=vkey)[2]["sim"]["contacts"]
        c_before = before["sim"]["contacts"]
        check("box drop: no contact with it (the world's count)", after["static"] == c_before["static"]
              and after["whileDriving"] == c_before["whileDriving"], f"{c_before} -> {after}")
        s, _, b = a.call("GET", f"/api/v1/missions/{m2['id']}", key=vkey)
        check("box drop: the vehicle still completes its mission", b["state"] == "completed", f"{b['state']} {b.get('failureReason')}")
    check("stream: grid changes as small rectangles, not the map",
          grid_updates and all(g[20] == 1 and int.from_bytes(g[16:18], "little") * int.from_bytes(g[18:20], "little") <
                                grid_meta["data"]["width"] * grid_meta["data"]["height"] for g in grid_updates), str(len(grid_updates)))
    w.send_text('{"subscribe": ["bogus"]}')
    err = None
    for _ in range(50):
        op, p = w.recv()
        if op == 1 and "error" in json.loads(p):
            err = json.loads(p)["error"]
            break
    check("stream: an unknown topic is refused in words", err and "bogus" in err, str(err))
    w.close()
    s, _, metrics = a.call("GET", "/metrics", key=vkey)

    # --- device faults during a mission (the fault policy of docs/devices.md). A NAV200 stall of
    # 3 s is bridged by odometry and then held: the stall never pauses the mission, the vehicle's alarms
    # name the device, and it completes.
    def vehicle(vid="agv-2"):
        return a.call("GET", f"/api/v1/vehicles/{vid}", key=vkey)[2]

    def mission(mid):
        return a.call("GET", f"/api/v1/missions/{mid}", key=vkey)[2]

    s, _, m3 = a.call("POST", "/api/v1/missions", key=okey, body={"station": "B-west", "vehicleId": "agv-2"})
    wait_for(lambda: mission(m3["id"])["state"] == "active", 20)
    time.sleep(2)
    s, _, b = a.call("POST", "/api/v1/sim/faults", key=okey, body={"vehicleId": "agv-2", "device": "nav200", "fault": "stall", "seconds": 3})
    check("a NAV200 stall injected: 202, the seconds echoed", s == 202 and b.get("seconds") == 3, str(b))
    alarms = set()
    deadline = time.time() + 3.5
    while time.time() < deadline:
        alarms |= {(a["code"], a["device"]) for a in vehicle()["alarms"]}
        time.sleep(0.05)
    check("NAV200 stall: the vehicle's alarms name the positioning", ("deadReckoning", "nav200") in alarms or ("positionLost", "nav200") in alarms, str(alarms))
    done = wait_for(lambda: mission(m3["id"])["state"] in ("completed", "failed"), 120)
    b = mission(m3["id"])
    states = [e["state"] for e in b["events"]]
    # A pause may only come from the vehicle's check of its motor board (motorSilent: no reading
    # for two scan periods, 80 ms), which on a loaded 2-core machine has fired once in CI: a safe
    # stop and resume, the vehicle in error for that alone. Such a pause is printed; any other
    # (an offline pause, whose reason lists every alarm, included) fails.
    pauses = [e["reason"] for e in b["events"] if e["state"] == "paused"]
    foreign = [r for r in pauses if r.startswith("vehicle agv-2 in error: motor board: no feedback for ")]
    if foreign:
        print(f"note: the NAV200 stall's mission was paused by the motor-silence check, not the stall: {foreign}", flush=True)
    check("NAV200 stall of 3 s: the mission completes and the stall never pauses it",
          b["state"] == "completed" and len(pauses) == len(foreign), f"{states} {pauses}")

    # A NAV200 switched off for 8 s: refused connections for all of it, the vehicle offline after
    # 5 s, the mission paused, then resumed once the unit is back, and completed.
    s, _, m4 = a.call("POST", "/api/v1/missions", key=okey, body={"station": "B-east", "vehicleId": "agv-2"})
    wait_for(lambda: mission(m4["id"])["state"] == "active", 20)
    time.sleep(1)
    t0 = time.time()
    s, _, b = a.call("POST", "/api/v1/sim/faults", key=okey, body={"vehicleId": "agv-2", "device": "nav200", "fault": "disconnect", "seconds": 8})
    check("a NAV200 disconnect of 8 s injected", s == 202, str(b))
    paused = wait_for(lambda: mission(m4["id"])["state"] == "paused", 12, step=0.1)
    check("switched off: the mission pauses once the vehicle is offline", bool(paused) and time.time() - t0 >= 4.5, f"{time.time() - t0:.1f} s")
    offline = vehicle()
    check("switched off: the vehicle is offline, the link named", offline["state"] == "offline" and offline["links"]["nav200"] != "up", str(offline["links"]))
    back = wait_for(lambda: vehicle()["links"]["nav200"] == "up", 15, step=0.1)
    check("switched off for 8 s: the link is down for all of it, back within 1.5 s after", bool(back) and 8.0 <= time.time() - t0 <= 9.5,
          f"{time.time() - t0:.1f} s")
    done = wait_for(lambda: mission(m4["id"])["state"] in ("completed", "failed"), 120)
    b = mission(m4["id"])
    reasons = [e["reason"] for e in b["events"]]
    check("link back: the mission resumes and completes", b["state"] == "completed" and any("back; resuming" in r for r in reasons), str(reasons))

    # A motor over-current whose cause lasts 3 s: the vehicle in error with the fault's name,
    # resetError refused (409, why) while the board reports it, accepted after; and the bad fault
    # names refused.
    s, _, b = a.call("POST", "/api/v1/sim/faults", key=okey, body={"vehicleId": "agv-2", "device": "motor", "fault": "overcurrent", "seconds": 3})
    check("a motor over-current injected", s == 202, str(b))
    err = wait_for(lambda: vehicle()["state"] == "error", 5, step=0.05)
    v2 = vehicle()
    check("over-current: the vehicle is in error, the fault named", bool(err) and "over-current" in v2.get("error", ""), str(v2.get("error")))
    check("over-current: the alarm is the motor's", any(a["code"] == "motorFault" and a["device"] == "motor" for a in v2["alarms"]), str(v2["alarms"]))
    s, _, b = a.call("POST", "/api/v1/vehicles/agv-2/actions", key=okey, body={"action": "resetError"})
    check("resetError while the board reports the fault: 409 with why", s == 409 and "over-current" in b.get("detail", ""), f"{s} {b}")
    check("refused: the vehicle still in error", vehicle()["state"] == "error")
    time.sleep(3.2)
    s, _, b = a.call("POST", "/api/v1/vehicles/agv-2/actions", key=okey, body={"action": "resetError"})
    check("resetError once the cause is gone: 202", s == 202, f"{s} {b}")
    cleared = wait_for(lambda: vehicle()["state"] == "idle", 5, step=0.05)
    check("reset: the vehicle is idle again, no alarms", bool(cleared) and vehicle()["alarms"] == [], str(vehicle()))
    for body, field in [({"vehicleId": "agv-2", "device": "nav200", "fault": "explode"}, "fault"),
                        ({"vehicleId": "agv-2", "device": "nav200", "fault": "overcurrent"}, "fault"),
                        ({"vehicleId": "agv-2", "device": "nav200", "fault": "stall", "seconds": 0}, "seconds")]:
        s, _, b = a.call("POST", "/api/v1/sim/faults", key=okey, body=body)
        check(f"sim fault refused: {body['fault']} -> 422 on {field}", s == 422 and b.get("field") == field, str(b))
    # A person pacing across aisle B at 1 m/s, where round 1's vehicle spun in place for minutes:
    # in real time the missions end, completed or failed with a reason, within the progress
    # watchdog's limit (30 s without progress), never active for good.
    s, _, b = a.call("POST", "/api/v1/sim/obstacles", key=okey,
                   body={"type": "moving", "waypoints": [[11.0, 7.5], [11.0, 9.3]], "speed": 1.0, "radius": 0.25})
    check("the pacing person added", s == 201, str(b))
    s, _, m5 = a.call("POST", "/api/v1/missions", key=okey,
                    body={"steps": [{"x": 9.82, "y": 8.6, "theta": -0.84}, {"station": "B-east"}], "vehicleId": "agv-2"})
    check("a mission across the pacing person's way accepted", s == 201, str(m5))
    ended = wait_for(lambda: mission(m5["id"])["state"] in ("completed", "failed", "cancelled"), 150, step=0.5)
    b = mission(m5["id"])
    check("pacing person: the mission ends by itself (completed, or failed with a reason)",
          bool(ended) and (b["state"] == "completed" or (b["state"] == "failed" and b["events"][-1]["reason"])),
          f"{b['state']}: {[e['reason'] for e in b['events']]}")
    # The contacts of the simulated world's truth: none so far; a box dropped onto a standing
    # vehicle is one (counted on the vehicle and in /metrics, as not driving). The world counts a
    # contact when one begins, of one kind at a time: the vehicle must not be touching the pacing
    # person then (agv-2 may have stopped in its way), so the box goes onto the idle vehicle
    # farthest from the person's line x = 11, y 7.5..9.3, where the world has it.
    c0 = vehicle()["sim"]["contacts"]
    check("sim contacts: none with anything static so far, none with a vehicle", c0["static"] == 0 and c0["vehicles"] == 0, str(c0))

    def from_person(v):
        tp = v["sim"]["truePose"]
        return path_clearance([[11.0, 7.5], [11.0, 9.3]], (tp["x"], tp["y"]))
    idle = [vehicle(vid) for vid in ids]
    idle = [v for v in idle if v["state"] == "idle" and v["sim"]["contacts"]["static"] == 0]
    standing = max(idle, key=from_person) if idle else None
    check("sim contacts: an idle vehicle clear of the pacing person", standing and from_person(standing) > 1.5,
          str(standing and (standing["id"], standing["state"], from_person(standing))))
    if standing:
        sid, here, cs0 = standing["id"], standing["sim"]["truePose"], standing["sim"]["contacts"]
        s, _, b = a.call("POST", "/api/v1/sim/obstacles", key=okey, body={"x": here["x"], "y": here["y"], "size": 0.3})
        touched = wait_for(lambda: vehicle(sid)["sim"]["contacts"]["static"] == cs0["static"] + 1, 3, step=0.05)
        c1 = vehicle(sid)["sim"]["contacts"]
        check("sim contacts: a box dropped onto the standing vehicle is one static contact, not while driving",
              s == 201 and bool(touched) and c1["whileDriving"] == cs0["whileDriving"], f"{sid}: {cs0} -> {c1}")
        s, _, metrics = a.call("GET", "/metrics", key=vkey)
        metrics = metrics.decode() if isinstance(metrics, bytes) else str(metrics)
        check("sim contacts in /metrics", f'agvd_sim_contacts_total{{vehicle="{sid}",with="static"}} 1' in metrics.splitlines(),
              str([line for line in metrics.splitlines() if "sim_contacts_total" in line]))

    s, _, b = a.call("POST", "/api/v1/sim/faults", key=okey, body={"vehicleId": "agv-2", "device": "laser", "fault": "stall"})
    check("an unknown device: 422", s == 422 and b["field"] == "device")
    # A person walking a loop, for the UI's simulation tools; and what is wrong with bad ones.
    s, _, b = a.call("POST", "/api/v1/sim/obstacles", key=okey,
                   body={"type": "moving", "waypoints": [[8.0, 2.0], [8.0, 3.0]], "speed": 0.5, "radius": 0.2})
    check("a person added to the world: 201", s == 201 and b["type"] == "moving" and b["speed"] == 0.5, str(b))
    for name, body, field in [
            ("one waypoint", {"type": "moving", "waypoints": [[8.0, 2.0]]}, "waypoints"),
            ("a waypoint not [x, y]", {"type": "moving", "waypoints": [[8.0, 2.0], {"x": 1}]}, "waypoints"),
            ("a waypoint off the map", {"type": "moving", "waypoints": [[8.0, 2.0], [900.0, 2.0]]}, "waypoints"),
            ("too fast", {"type": "moving", "waypoints": [[8.0, 2.0], [8.0, 3.0]], "speed": 40}, "speed"),
            ("an unknown type", {"type": "ufo", "x": 1, "y": 1}, "type")]:
        s, _, b = a.call("POST", "/api/v1/sim/obstacles", key=okey, body=body)
        check("sim obstacle refused: " + name, s == 422 and b.get("field") == field, str(b))
    s, _, b = a.call("POST", "/api/v1/sim/obstacles", key=vkey, body={"x": 8.0, "y": 2.0})
    check("sim obstacles need operator: 403", s == 403)

    # --- kill -9 while missions are being created; restart; every 201 is there
    acknowledged = []
    stop = threading.Event()

    def writer():
        i = 0
        while not stop.is_set():
            try:
                s, _, b = a.call("POST", "/api/v1/missions", key=okey, body={"station": "A-west", "priority": -1},
                               headers={"Idempotency-Key": f"bulk-{i}"})
                if s == 201:
                    acknowledged.append(b["id"])
            except Exception:
                pass
            i += 1
    threads = [threading.Thread(target=writer) for _ in range(3)]
    for t in threads:
        t.start()
    wait_for(lambda: len(acknowledged) >= 30, 30, step=0.05)
    a.stop(signal.SIGKILL)
    stop.set()
    for t in threads:
        t.join()
    check("some missions acknowledged before the kill", len(acknowledged) >= 30, str(len(acknowledged)))
    a = Agvd(AGVD, data)
    base = a.url
    missing = [i for i in acknowledged if a.call("GET", f"/api/v1/missions/{i}", key=okey)[0] != 200]
    check("after kill -9 every acknowledged mission is there", not missing, str(missing[:10]))
    s, _, b = a.call("GET", f"/api/v1/missions/{acknowledged[-1]}", key=okey)
    check("queued missions note the restart", any("restarted" in e["reason"] for e in b["events"]), str(b["events"]))
    s, _, b = a.call("GET", "/api/v1/vehicles", key=okey)
    check("the old keys still work after the restart", s == 200)
    check("no new admin key on restart", not any("admin key (shown once" in line for line in a.lines))
    a.stop()

    # Bad start-up input is refused with the key and the reason
    site = os.path.join(tmp, "site.json")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    with open(site, "w") as f:
        json.dump({"map": os.path.join(root, "docker", "scenarios", "warehouse.map"),
                   "vehicles": [{"name": "real-1", "start": [2, 4.8, 0]}]}, f)
    r = subprocess.run([AGVD, "--config", site, "--data-dir", os.path.join(tmp, "d3")], capture_output=True, text=True, timeout=30)
    check("--config without device URIs: refused with the key", r.returncode == 2 and "vehicles[0].devices: missing" in r.stderr, r.stderr)
    with open(site, "w") as f:
        json.dump({"map": os.path.join(root, "docker", "scenarios", "warehouse.map"),
                   "vehicles": [{"name": "real-1", "start": [2, 4.8, 0],
                                 "devices": {"lms151": "tcp://10.0.0.5:2111", "nav200": "ftp://x", "motor": "tcp://10.0.0.6:502"}}]}, f)
    r = subprocess.run([AGVD, "--config", site, "--data-dir", os.path.join(tmp, "d3")], capture_output=True, text=True, timeout=30)
    check("--config with a bad URI: refused with the key", r.returncode == 2 and "devices.nav200" in r.stderr, r.stderr)
    r = subprocess.run([AGVD, "--port", "http"], capture_output=True, text=True, timeout=30)
    check("a bad flag value: status 2 and why", r.returncode == 2 and "--port must be" in r.stderr, r.stderr)
    r = subprocess.run([AGVD, "--assign", "fastest"], capture_output=True, text=True, timeout=30)
    check("--assign of neither length nor cost: status 2 and why", r.returncode == 2 and "--assign must be length or cost, got 'fastest'" in r.stderr, r.stderr)
    r = subprocess.run([AGVD, "--help"], capture_output=True, text=True, timeout=30)
    check("--help", r.returncode == 0 and "--data-dir" in r.stdout and "--assign length|cost" in r.stdout)

    # AGV_ADMIN_KEY is taken as the admin key
    b2 = Agvd(AGVD, os.path.join(tmp, "data2"), env={"AGV_ADMIN_KEY": "let-me-in"})
    s, _, _ = b2.call("GET", "/api/v1/keys", key="let-me-in")
    check("AGV_ADMIN_KEY is the admin key", s == 200)
    check("no admin.key file written with AGV_ADMIN_KEY", not os.path.exists(os.path.join(tmp, "data2", "admin.key")))
    b2.stop()


if __name__ == "__main__":
    main()

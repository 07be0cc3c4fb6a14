#!/usr/bin/env python3
"""agv-wms: a warehouse management system's load on agvd: missions to stations at a steady rate.

Posts one mission every 60/RATE seconds to a station drawn (seeded) from the site's stations, each
with its own Idempotency-Key (a POST retried after a network error cannot create a second
mission), follows the missions it created until they end, and prints one JSON line per event on
stdout and a summary when it stops (after --count missions have ended, or on SIGINT/SIGTERM).

  agv-wms.py --url http://127.0.0.1:8080 --key-file agvd-data/admin.key --rate 6
  agv-wms.py --url http://agvd:8080 --key KEY --rate 30 --count 10 --stations A-east,B-east

Options:
  --url URL         agvd's base URL (required)
  --key KEY         an operator or admin API key (or --key-file FILE, or the AGV_KEY environment variable)
  --key-file FILE   read the key from FILE (waits for it to appear, as agvd writes it on first start)
  --rate N          missions per minute (default 6; 0 < N <= 600)
  --count N         stop once N missions have been created and have ended (default 0: run until stopped)
  --stations LIST   comma-separated station names (default: every station of the site)
  --vehicle ID      send every mission to this vehicle (default: the fleet chooses)
  --wait S          wait up to S seconds for agvd to answer (default 120)
  --seed N          seed of the station choice (default 1)
Exit status: 0 done, 1 agvd refused the key or never answered, 2 bad usage.
"""
import json
import os
import random
import signal
import sys
import time
import urllib.error
import urllib.request

USAGE = __doc__


def say(**event):
    print(json.dumps({"time": round(time.time(), 3), **event}), flush=True)


def parse(argv):
    opts = {"url": None, "key": os.environ.get("AGV_KEY"), "key_file": None, "rate": 6.0, "count": 0,
            "stations": None, "vehicle": None, "wait": 120.0, "seed": 1}
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in ("-h", "--help"):
            print(USAGE)
            sys.exit(0)
        if i + 1 >= len(argv):
            raise ValueError(f"option {a} needs a value" if a.startswith("--") else f"unexpected argument '{a}'")
        v = argv[i + 1]
        i += 2
        if a == "--url":
            opts["url"] = v.rstrip("/")
        elif a == "--key":
            opts["key"] = v
        elif a == "--key-file":
            opts["key_file"] = v
        elif a in ("--rate", "--wait"):
            try:
                opts[a[2:]] = float(v)
            except ValueError:
                raise ValueError(f"{a} must be a number, got '{v}'")
        elif a in ("--count", "--seed"):
            if not v.isdigit():
                raise ValueError(f"{a} must be a whole number, got '{v}'")
            opts[a[2:]] = int(v)
        elif a == "--stations":
            opts["stations"] = [s for s in v.split(",") if s]
        elif a == "--vehicle":
            opts["vehicle"] = v
        else:
            raise ValueError(f"unknown option {a}")
    if not opts["url"]:
        raise ValueError("--url is required")
    if not (0 < opts["rate"] <= 600):
        raise ValueError("--rate must be in (0, 600] missions per minute")
    if not opts["key"] and not opts["key_file"]:
        raise ValueError("give --key, --key-file or AGV_KEY")
    return opts


class Agvd:
    def __init__(self, url, key):
        self.url, self.key = url, key

    def call(self, method, path, body=None, headers=None):
        data = json.dumps(body).encode() if body is not None else None
        req = urllib.request.Request(self.url + path, data=data, method=method)
        req.add_header("Authorization", "Bearer " + self.key)
        if data is not None:
            req.add_header("Content-Type", "application/json")
        for k, v in (headers or {}).items():
            req.add_header(k, v)
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                return r.status, json.loads(r.read() or b"null")
        except urllib.error.HTTPError as e:
            try:
                return e.code, json.loads(e.read())
            except ValueError:
                return e.code, {"detail": e.reason}


def read_key(opts, deadline):
    if opts["key"]:
        return opts["key"]
    while True:
        try:
            with open(opts["key_file"]) as f:
                key = f.read().strip()
            if key:
                return key
        except OSError as e:
            if time.time() > deadline:
                raise RuntimeError(f"no key in {opts['key_file']}: {e.strerror}")
        time.sleep(1)


def main():
    try:
        opts = parse(sys.argv[1:])
    except ValueError as e:
        print(f"agv-wms: {e} (--help for usage)", file=sys.stderr)
        return 2
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    deadline = time.time() + opts["wait"]
    try:
        agvd = Agvd(opts["url"], read_key(opts, deadline))
    except RuntimeError as e:
        print(f"agv-wms: {e}", file=sys.stderr)
        return 1
    # Wait for agvd, then learn the stations.
    while True:
        try:
            status, body = agvd.call("GET", "/api/v1/stations")
            if status == 401 or status == 403:
                print(f"agv-wms: agvd refused the key: {body.get('detail')}", file=sys.stderr)
                return 1
            if status == 200:
                break
        except (urllib.error.URLError, OSError) as e:
            body = {"detail": str(e)}
        if time.time() > deadline or stopping:
            print(f"agv-wms: agvd at {opts['url']} did not answer within {opts['wait']:.0f} s: {body.get('detail')}", file=sys.stderr)
            return 1
        time.sleep(1)
    names = [s["name"] for s in body["items"]]
    stations = opts["stations"] or names
    unknown = [s for s in stations if s not in names]
    if unknown or not stations:
        print(f"agv-wms: no such station(s) {', '.join(unknown) or '(none on the site)'}; the site has {', '.join(names)}", file=sys.stderr)
        return 2
    say(event="started", url=opts["url"], ratePerMin=opts["rate"], stations=stations)

    rng = random.Random(opts["seed"])
    run = f"wms-{os.getpid()}-{int(time.time())}"
    period = 60.0 / opts["rate"]
    open_missions, ended, created, errors = {}, {}, 0, 0
    next_post, next_poll = time.time(), time.time() + 2
    while not stopping:
        now = time.time()
        if (opts["count"] == 0 or created < opts["count"]) and now >= next_post:
            body = {"station": rng.choice(stations)}
            if opts["vehicle"]:
                body["vehicleId"] = opts["vehicle"]
            key = f"{run}-{created}"
            for attempt in range(5):  # the same Idempotency-Key on every retry
                try:
                    status, m = agvd.call("POST", "/api/v1/missions", body, {"Idempotency-Key": key})
                    break
                except (urllib.error.URLError, OSError) as e:
                    status, m = 0, {"detail": str(e)}
                    time.sleep(1 + attempt)
            if status in (200, 201):
                created += 1
                open_missions[m["id"]] = body["station"]
                say(event="created", id=m["id"], station=body["station"], state=m["state"])
            else:
                errors += 1
                say(event="error", status=status, detail=m.get("detail"), field=m.get("field"))
            next_post += period
        if now >= next_poll and open_missions:
            next_poll = now + 2
            for mid in list(open_missions):
                try:
                    status, m = agvd.call("GET", f"/api/v1/missions/{mid}")
                except (urllib.error.URLError, OSError):
                    break  # agvd restarting: ask again later
                if status == 200 and m["state"] in ("completed", "failed", "cancelled"):
                    ended[mid] = m["state"]
                    say(event="ended", id=mid, station=open_missions.pop(mid), state=m["state"],
                        reason=m.get("failureReason"))
        if opts["count"] and created >= opts["count"] and not open_missions:
            break
        time.sleep(0.2)
    states = list(ended.values())
    say(event="summary", created=created, completed=states.count("completed"), failed=states.count("failed"),
        cancelled=states.count("cancelled"), open=len(open_missions), errors=errors)
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Durability beyond one kill: agvd --sim on one data directory, killed with SIGKILL at a random
moment, again and again, while several threads create missions (with and without an
Idempotency-Key) and one cancels some. After every restart: every mission answered 201 is there
with its steps, priority and deadline as answered; every acknowledged cancel is cancelled; a
retried POST answers the same mission (a retry of one whose answer was lost in the kill makes at
most one, never a second beside a first that was stored); ids never repeat; no mission appears
that no request asked for; and the database holds no half mission (a row without its 'queued'
event, steps that do not parse, an idempotency key or events without their mission) and passes
integrity_check. Each kill prints what was acknowledged and what was checked.

Usage: agvd_durability_test.py PATH/TO/agvd [CYCLES]   (AGVD_DURABILITY_SEED=N repeats a run)
"""
import os
import random
import shutil
import signal
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import Agvd, check, half_missions, request  # noqa: E402

AGVD = sys.argv[1]
CYCLES = int(sys.argv[2]) if len(sys.argv) > 2 else 12
KEY = "agv_durability_test_admin_key_0123456789"
WRITERS = 3

STATIONS = ["A-west", "A-east", "B-west", "B-east", "dock-west", "dock-east", "cross-west", "cross-east"]
GOALS = [(16.5, 4.8, 0.0), (2.0, 8.4, 0.0), (7.2, 6.6, 1.5708), (14.4, 6.6, -1.5708), (6.0, 1.2, 0.0)]


def mission_body(rng):
    """A mission of 1..4 steps (stations and goals), a priority, sometimes a vehicle and a deadline:
    enough that a mission's fields tell it apart from its neighbours."""
    steps = []
    for _ in range(rng.randint(1, 4)):
        if rng.random() < 0.5:
            steps.append({"station": rng.choice(STATIONS)})
        else:
            x, y, theta = rng.choice(GOALS)
            steps.append({"x": x, "y": y, "theta": theta})
    body = {"steps": steps, "priority": rng.randint(-1000, 1000)}
    if rng.random() < 0.3:
        body["vehicleId"] = rng.choice(["agv-1", "agv-2", "agv-3"])
    if rng.random() < 0.3:
        body["deadline"] = f"2031-0{rng.randint(1, 9)}-1{rng.randint(0, 9)}T{rng.randint(10, 23)}:{rng.randint(10, 59)}:00Z"
    return body


def same_mission(a, b):
    """The fields a client gave (as agvd answered them): steps, priority, deadline, vehicle asked for."""
    return all(a[k] == b[k] for k in ("steps", "priority", "deadline", "requestedVehicleId"))


def all_missions(agvd, key):
    """id -> mission (without events), every page."""
    out, cursor = {}, ""
    while True:
        s, _, b = request(agvd, "GET", "/api/v1/missions?limit=500" + (f"&cursor={cursor}" if cursor else ""), key=key)
        if s != 200:
            raise RuntimeError(f"listing missions: {s} {b}")
        for m in b["items"]:
            if m["id"] in out:
                raise RuntimeError(f"mission {m['id']} listed twice")
            out[m["id"]] = m
        cursor = b["nextCursor"]
        if not cursor:
            return out


class Ledger:
    """What agvd answered, across all cycles (only what it acknowledged counts as promised)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.missions = {}        # id -> the mission answered with the 201
        self.keyed = {}           # Idempotency-Key -> (body, id)
        self.cancelled = set()    # ids whose cancel was answered 200 'cancelled'
        self.doubt_keyed = []     # (key, body) of POSTs without an answer (the kill)
        self.doubt_plain = 0      # POSTs without a key and without an answer
        self.duplicate_ids = []   # a 201 with an id answered before
        self.low_ids = []         # a 201 with an id at or below the highest one in the database at the restart

    def created(self, m, floor, key=None, body=None):
        """A 201: promised from now on; its id must be new (never answered, above `floor`)."""
        with self.lock:
            if m["id"] in self.missions:
                self.duplicate_ids.append(m["id"])
            if m["id"] <= floor:
                self.low_ids.append((m["id"], floor))
            self.missions[m["id"]] = m
            if key:
                self.keyed[key] = (body, m["id"])


def writers_until_killed(k, a, rng, ledger, operator):
    """Concurrent writers and a canceller on agvd `a`, SIGKILL at a random moment."""
    floor = max(all_missions(a, KEY), default=0)  # every id answered from now on is above it
    stop = threading.Event()
    mine = []  # ids acknowledged in this run (for the canceller)
    counts = {"created": 0, "keyed": 0, "cancels": 0, "doubt": 0}

    def in_doubt(key, body):
        with ledger.lock:  # sent, no answer: it may or may not be there
            if key:
                ledger.doubt_keyed.append((key, body))
            else:
                ledger.doubt_plain += 1
            counts["doubt"] += 1

    def writer(t):
        wrng = random.Random(rng.random())
        i = 0
        while not stop.is_set():
            body = mission_body(wrng)
            key = f"c{k}-w{t}-{i}" if wrng.random() < 0.5 else None
            i += 1
            try:
                s, _, b = request(a, "POST", "/api/v1/missions", key=operator, body=body,
                                  headers={"Idempotency-Key": key} if key else None)
            except ConnectionRefusedError:
                return  # never sent: agvd is gone
            except OSError:
                return in_doubt(key, body)
            if s == 0:  # the connection closed before an answer
                return in_doubt(key, body)
            if s == 201:
                ledger.created(b, floor, key, body)
                with ledger.lock:
                    counts["keyed"] += 1 if key else 0
                    counts["created"] += 1
                    mine.append(b["id"])
            # Paced (at most ~100 a second each): the missions left queued are what a restart
            # goes through, one by one; unpaced, a fast machine would make the later restarts slow.
            time.sleep(wrng.uniform(0, 0.02))

    def canceller():
        crng = random.Random(rng.random())
        while not stop.is_set():
            with ledger.lock:
                pick = crng.choice(mine) if mine else None
                if pick in ledger.cancelled:
                    pick = None
            if pick is None:
                time.sleep(0.01)
                continue
            try:
                s, _, b = request(a, "POST", f"/api/v1/missions/{pick}/cancel", key=operator)
            except OSError:
                return
            if s == 200 and b["state"] == "cancelled":
                with ledger.lock:
                    ledger.cancelled.add(pick)
                    counts["cancels"] += 1
            time.sleep(crng.uniform(0, 0.03))

    threads = [threading.Thread(target=writer, args=(t,)) for t in range(WRITERS)] + [threading.Thread(target=canceller)]
    for t in threads:
        t.start()
    alive = rng.uniform(0.4, 2.5)
    time.sleep(alive)
    a.stop(signal.SIGKILL)
    stop.set()
    for t in threads:
        t.join(timeout=30)
    return alive, counts


def verify(k, a, data, ledger, operator, progress):
    """Right after the restart that follows kill k: every promise kept. Returns the number of
    missions checked, of those checked with their events, the retries made and the missions in
    the database."""
    present = all_missions(a, KEY)
    with ledger.lock:
        promised = dict(ledger.missions)
        cancelled = set(ledger.cancelled)
    missing = [i for i in promised if i not in present]
    check(f"kill {k}: every mission answered 201 is there", not missing, str(missing[:10]))
    changed = [i for i in promised if i in present and not same_mission(promised[i], present[i])]
    check(f"kill {k}: with its steps, priority, deadline and vehicle as answered", not changed,
          str([(promised[i], present[i]) for i in changed[:2]]))
    lost = [i for i in cancelled if present.get(i, {}).get("state") != "cancelled"]
    check(f"kill {k}: every acknowledged cancel is cancelled", not lost,
          str([(i, present.get(i, {}).get("state")) for i in lost[:10]]))
    # The missions of the last run one by one, with their history: 'queued', 'accepted' first.
    fresh = [i for i in promised if i > progress["floor"]]
    no_first = []
    for i in fresh:
        s, _, m = request(a, "GET", f"/api/v1/missions/{i}", key=KEY)
        if s != 200 or not m["events"] or (m["events"][0]["state"], m["events"][0]["reason"]) != ("queued", "accepted"):
            no_first.append((i, s, m.get("events", [])[:1] if isinstance(m, dict) else m))
    check(f"kill {k}: each new mission's history begins 'queued', 'accepted'", fresh and not no_first,
          f"{len(fresh)} new; {no_first[:3]}")
    # A retried POST answers the first mission: the acknowledged ones of the last run ...
    retries = 0
    with ledger.lock:
        keyed_now = [(key, body, mid) for key, (body, mid) in ledger.keyed.items() if mid in fresh]
    bad = []
    for key, body, mid in keyed_now[:15]:
        s, h, b = request(a, "POST", "/api/v1/missions", key=operator, body=body, headers={"Idempotency-Key": key})
        retries += 1
        if s != 200 or b["id"] != mid or h.get("idempotent-replayed") != "true":
            bad.append((key, mid, s, b.get("id") if isinstance(b, dict) else b))
    check(f"kill {k}: a retried POST answers the acknowledged mission", keyed_now and not bad, f"{len(keyed_now)} keyed; {bad[:5]}")
    # ... and those whose answer the kill took: the retry makes at most one, a second retry the same.
    with ledger.lock:
        doubtful = ledger.doubt_keyed[progress["keyed"]:]
        progress["keyed"] = len(ledger.doubt_keyed)
    bad = []
    with ledger.lock:
        unclaimed = [m for i, m in present.items() if i not in ledger.missions]
    for key, body in doubtful:
        s1, _, b1 = request(a, "POST", "/api/v1/missions", key=operator, body=body, headers={"Idempotency-Key": key})
        s2, _, b2 = request(a, "POST", "/api/v1/missions", key=operator, body=body, headers={"Idempotency-Key": key})
        retries += 2
        if s1 not in (200, 201) or s2 != 200 or b1["id"] != b2["id"]:
            bad.append((key, s1, s2))
            continue
        if (s1 == 200) != (b1["id"] in present):
            bad.append((key, s1, "the first committed" if b1["id"] in present else "not there before", b1["id"]))
        twins = [m["id"] for m in unclaimed if s1 == 201 and same_mission(m, b1)]
        if twins:  # the first POST was stored, its key not: the retry made a second mission
            bad.append((key, s1, b1["id"], "the same mission, stored before without its key", twins))
        if s1 == 201:  # answered now: promised from here on
            ledger.created(b1, max(present, default=0), key, body)
        else:
            with ledger.lock:
                ledger.missions[b1["id"]] = b1
                ledger.keyed[key] = (body, b1["id"])
    check(f"kill {k}: a POST whose answer was lost, retried: one mission, the retry again the same", not bad, str(bad[:5]))
    # Nothing that no request asked for: missions never acknowledged are at most the POSTs in doubt.
    with ledger.lock:
        unknown = [i for i in present if i not in ledger.missions]
        doubt = ledger.doubt_plain + len(ledger.doubt_keyed)
    check(f"kill {k}: no mission that no request asked for", len(unknown) <= doubt, f"{len(unknown)} unknown, {doubt} in doubt")
    check(f"kill {k}: ids never repeat (no 201 with an id answered before, or at or below one in the database)",
          not ledger.duplicate_ids and not ledger.low_ids, f"{ledger.duplicate_ids[:5]} {ledger.low_ids[:5]}")
    bad, integrity, in_db = half_missions(os.path.join(data, "agvd.db"))
    check(f"kill {k}: no half mission in the database", not bad, str(bad[:5]))
    check(f"kill {k}: the database's integrity_check", integrity == "ok", integrity)
    s, _, b = request(a, "GET", "/api/v1/session", key=operator)
    check(f"kill {k}: the operator key made before the kills still works", s == 200 and b["role"] == "operator", f"{s} {b}")
    progress["floor"] = max(ledger.missions, default=0)
    return len(promised), len(fresh), retries, len(in_db)


def main():
    seed = int(os.environ.get("AGVD_DURABILITY_SEED", str(int(time.time()))))
    print(f"seed {seed} ({CYCLES} cycles of kill -9; AGVD_DURABILITY_SEED={seed} repeats the moments)", flush=True)
    rng = random.Random(seed)
    tmp = tempfile.mkdtemp(prefix="agvd-durability-")
    t_start = time.time()
    a = None
    try:
        data = os.path.join(tmp, "data")
        a = Agvd(AGVD, data, env={"AGV_ADMIN_KEY": KEY})
        s, _, b = request(a, "POST", "/api/v1/keys", key=KEY, body={"name": "wms", "role": "operator"})
        a.stop()
        if not check("an operator key for the writers", s == 201, f"{s} {b}"):
            sys.exit(check.summary())
        operator = b["key"]
        ledger = Ledger()
        progress = {"keyed": 0, "floor": 0}
        last = None  # (kill, its moment, what its run acknowledged, when it began)
        verified = 0
        for k in range(1, CYCLES + 2):
            t_up = time.time()
            try:
                a = Agvd(AGVD, data, env={"AGV_ADMIN_KEY": KEY})
            except RuntimeError as e:
                check(f"kill {k - 1}: agvd starts again on its data directory", False, str(e)[-2000:])
                break
            t_up = time.time() - t_up
            if last:
                checked, fresh, retries, rows = verify(last[0], a, data, ledger, operator, progress)
                n, alive, counts, t0 = last
                print(f"kill {n} after {alive:.2f} s: {counts['created']} missions acknowledged ({counts['keyed']} with a key), "
                      f"{counts['cancels']} cancels acknowledged, {counts['doubt']} requests in doubt; after the restart "
                      f"{checked} missions checked ({fresh} new, with their events), {retries} retries, {rows} in the database "
                      f"(up again in {t_up:.2f} s; {time.time() - t0:.1f} s in all)", flush=True)
                check(f"kill {n}: missions acknowledged before it", counts["created"] > 0, str(counts))
                verified += 1
            if k > CYCLES:
                check("after the last restart agvd stops cleanly (SIGTERM: status 0)", a.stop() == 0)
                break
            t0 = time.time()
            alive, counts = writers_until_killed(k, a, rng, ledger, operator)
            last = (k, alive, counts, t0)
        total = len(ledger.missions)
        check(f"all {CYCLES} kills survived and checked", verified == CYCLES, f"{verified} of {CYCLES}")
        check("over all kills: missions acknowledged, cancels acknowledged", total >= 10 * CYCLES and len(ledger.cancelled) >= CYCLES,
              f"{total} missions, {len(ledger.cancelled)} cancels")
        print(f"{total} missions and {len(ledger.cancelled)} cancels acknowledged in {verified} kills, "
              f"{ledger.doubt_plain + len(ledger.doubt_keyed)} requests in doubt; {time.time() - t_start:.1f} s", flush=True)
    finally:
        if a and a.proc.poll() is None:  # an exception on the way: no agvd left behind
            a.stop(signal.SIGKILL)
        shutil.rmtree(tmp, ignore_errors=True)
    sys.exit(check.summary())


if __name__ == "__main__":
    main()

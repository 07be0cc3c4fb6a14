#!/usr/bin/env python3
"""One fleet simulation as a test: runs `agv-sim fleet` with the given arguments and checks what it
wrote against the world's truth and the summary's contract (issue 16): every mission sent was
completed, none failed or is left, no contact of any kind while driving, every deadlock found was
resolved, the keys of summary.json as documented, and trails.svg with a trail per vehicle.

Usage: fleet_scenario_test.py AGV_SIM OUT_DIR [--expect-deadlock] [--expect-wait] [--expect-against-one-way]
                              [--expect-handover] [--max-mission-s S] -- ARGS...
(ARGS go to `agv-sim fleet`, which gets --out OUT_DIR added). --max-mission-s: no mission took longer
(simulated seconds, which the lockstep clock makes the same on every run)."""

import json
import os
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import check  # noqa: E402

KEYS = ["missions", "failureReasons", "missionsPerHour", "missionS", "waits", "deadlocks", "collisions",
        "maxTrackingErrorM", "oneWayAgainstM", "scanToCommandP99Ms", "simulatedS", "wallS"]


def main(argv):
    if "--" not in argv or len(argv) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    split = argv.index("--")
    agv_sim, out = argv[1], argv[2]
    flags = argv[3:split]
    args = argv[split + 1:]
    shutil.rmtree(out, ignore_errors=True)
    run = subprocess.run([agv_sim, "fleet", *args, "--out", out], capture_output=True, text=True, timeout=3000)
    tail = run.stderr.strip().splitlines()[-3:]
    if not check("agv-sim fleet ran (exit 0: every mission completed without collision)", run.returncode == 0,
                 f"exit {run.returncode}: {run.stdout[-2000:]} {tail}"):
        pass
    try:
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
    except (OSError, ValueError) as e:
        check("summary.json written", False, str(e))
        return check.summary()
    check("summary.json has every key of the contract", all(k in s for k in KEYS), str(sorted(s)))
    wall, cpu = s.get("assignMs", {}), s.get("assignCpuMs", {})
    # Each choice's CPU time lies within its wall time: so does every order statistic (1 us of
    # slack for the two clocks), and some CPU time was measured.
    check("the choice of a vehicle timed in wall and CPU time, each figure of the CPU time within the wall time's",
          {"median", "p99", "max"} <= set(wall) and {"median", "p99", "max"} <= set(cpu) and cpu["max"] > 0
          and all(cpu[k] <= wall[k] + 1e-3 for k in ("median", "p99", "max")), f"{wall} {cpu}")
    m = s["missions"]
    check("missions: every one sent was completed", m["sent"] > 0 and m["completed"] == m["sent"], str(m))
    check("missions: none failed, cancelled or left", m["failed"] == 0 and m["cancelled"] == 0 and m["unfinished"] == 0,
          f"{m} {s['failureReasons']}")
    check("no failure reasons", s["failureReasons"] == {}, str(s["failureReasons"]))
    c = s["collisions"]
    check("no contact with anything static, another vehicle or a person (the world's truth)",
          c == {"static": 0, "vehicle": 0, "moving": 0}, str(c))
    if "--expect-against-one-way" in flags:  # the control: without traffic control the check sees it
        check("metres driven against the one-way aisle (the world's truth)", s["oneWayAgainstM"] >= 1.0,
              f"{s['oneWayAgainstM']:.2f} m")
    else:
        check("no metre driven against a one-way aisle (the world's truth)", s["oneWayAgainstM"] <= 0.05,
              f"{s['oneWayAgainstM']:.2f} m")
    d = s["deadlocks"]
    check("every deadlock found was resolved", d["resolved"] == d["detected"], str(d))
    if "--expect-deadlock" in flags:
        check("the scenario made a deadlock for traffic control to break", d["detected"] >= 1, str(d))
    if "--expect-wait" in flags:
        check("a vehicle waited for another", s["waits"]["count"] >= 1, str(s["waits"]))
    if "--expect-handover" in flags:
        check("a mission was handed over to a vehicle standing idle at its next stop", s.get("handovers", 0) >= 1,
              str(s.get("handovers")))
    w = s["waits"]
    if w["count"] > 0:
        lw = w["longest"]
        check("waits: the longest is named (a vehicle of the site, whom it waited for) and lies within the run",
              lw["vehicle"] != "" and lw["waitingFor"] not in ("", lw["vehicle"]) and
              0 <= lw["fromS"] and lw["fromS"] + w["maxS"] <= s["simulatedS"] + 0.2, str(w))
    if "--pass" in args:
        want = args[args.index("--pass") + 1]
        check(f"summary.json says pass {want}", s.get("pass") == want, str(s.get("pass")))
    if "--max-mission-s" in flags:
        limit = float(flags[flags.index("--max-mission-s") + 1])
        check(f"no mission took longer than {limit:g} s (simulated)", s["missionS"]["max"] <= limit, str(s["missionS"]))
    check("mission times: median <= p95 <= max, all positive",
          0 < s["missionS"]["median"] <= s["missionS"]["p95"] <= s["missionS"]["max"], str(s["missionS"]))
    check("the lockstep clock runs: simulated time and wall time measured", s["simulatedS"] > 0 and s["wallS"] > 0,
          f"{s['simulatedS']} {s['wallS']}")
    try:
        with open(os.path.join(out, "trails.svg")) as f:
            svg = f.read()
    except OSError as e:
        svg = ""
        check("trails.svg written", False, str(e))
    check("trails.svg: a trail per vehicle", svg.count("<polyline") >= s["vehicles"], f"{svg.count('<polyline')} trails")
    print(json.dumps(s), flush=True)
    return check.summary()


if __name__ == "__main__":
    sys.exit(main(sys.argv))

#!/usr/bin/env python3
"""The fleet simulation is the same run on any number of threads: `agv-sim fleet` with --threads 1
and with --threads 2 on one site and seed must write the same summary.json, figure for figure,
but for what the clocks measure (wallS, scanToCommandP99Ms, assignMs, assignCpuMs).

Usage: fleet_threads_test.py AGV_SIM OUT_DIR -- ARGS...   (ARGS go to `agv-sim fleet`)"""

import json
import os
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import check  # noqa: E402

WALL = {"wallS", "scanToCommandP99Ms", "assignMs", "assignCpuMs"}


def run(agv_sim, out, threads, args):
    shutil.rmtree(out, ignore_errors=True)
    p = subprocess.run([agv_sim, "fleet", *args, "--threads", str(threads), "--out", out], capture_output=True, text=True,
                       timeout=1200)
    check(f"agv-sim fleet --threads {threads} ran", p.returncode == 0, f"exit {p.returncode}: {p.stderr[-1500:]}")
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def main(argv):
    if "--" not in argv or len(argv) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    agv_sim, out = argv[1], argv[2]
    args = argv[argv.index("--") + 1:]
    one = run(agv_sim, os.path.join(out, "threads-1"), 1, args)
    two = run(agv_sim, os.path.join(out, "threads-2"), 2, args)
    check("the run did something: missions completed, time simulated",
          one["missions"]["completed"] > 0 and one["simulatedS"] > 10, str(one["missions"]))
    differ = sorted(k for k in set(one) | set(two) if k not in WALL and one.get(k) != two.get(k))
    check("the same summary on 1 and 2 threads (but for wall-clock figures)", not differ,
          "; ".join(f"{k}: {one.get(k)} vs {two.get(k)}" for k in differ))
    with open(os.path.join(out, "threads-1", "trails.svg")) as a, open(os.path.join(out, "threads-2", "trails.svg")) as b:
        check("the same trails on 1 and 2 threads", a.read() == b.read())
    return check.summary()


if __name__ == "__main__":
    sys.exit(main(sys.argv))

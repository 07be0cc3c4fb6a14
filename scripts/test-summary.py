#!/usr/bin/env python3
"""Reads ctest's JUnit report and prints one line per suite (the entries' prefix before ':').

Every entry must say how many checks it ran: Catch2's "All tests passed (N assertions in M test
cases)" or our scripts' "N passed, M failed". An entry that passed without saying so, or with
none, is counted as empty, and the summary fails (status 1) when there is one, as when an entry
failed. Usage: test-summary.py LABEL JUNIT.xml"""
import re
import sys
import xml.etree.ElementTree as ET

CATCH = re.compile(r"All tests passed \((\d+) assertions? in (\d+) test cases?\)")
SCRIPT = re.compile(r"^(\d+) passed, (\d+) failed$", re.M)


def checks_in(output):
    """The number of checks an entry's output reports, or None."""
    m = CATCH.findall(output)
    if m:
        return int(m[-1][0])
    m = SCRIPT.findall(output)
    if m:
        return int(m[-1][0])
    return None


def main(argv):
    if len(argv) != 3 or argv[1].startswith("-"):
        print(__doc__, file=sys.stderr)
        return 2
    label, report = argv[1], argv[2]
    try:
        cases = ET.parse(report).getroot().iter("testcase")
    except (OSError, ET.ParseError) as e:
        print(f"test-summary: {report}: {e}", file=sys.stderr)
        return 2
    suites = {}
    bad = 0
    for case in cases:
        name = case.get("name", "")
        suite = name.split(":", 1)[0].strip() if ":" in name else name
        s = suites.setdefault(suite, {"entries": 0, "checks": 0, "failed": 0, "empty": 0, "seconds": 0.0})
        s["entries"] += 1
        s["seconds"] += float(case.get("time", "0") or 0)
        if case.get("status") != "run" or case.find("failure") is not None:
            s["failed"] += 1
            bad += 1
            continue
        out = case.findtext("system-out") or ""
        n = checks_in(out)
        if not n:
            s["empty"] += 1
            bad += 1
            print(f"{label}: '{name}' passed without running a check", file=sys.stderr)
            continue
        s["checks"] += n
    if not suites:
        print(f"{label}: {report} has no entries", file=sys.stderr)
        return 1
    for suite, s in sorted(suites.items()):
        verdict = "ok" if not s["failed"] and not s["empty"] else f"FAILED {s['failed']}, EMPTY {s['empty']}"
        print(f"{label:<8} {suite:<12} {s['entries']:>4} entries {s['checks']:>9} checks {s['seconds']:>8.1f} s  {verdict}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

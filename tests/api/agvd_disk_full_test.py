#!/usr/bin/env python3
"""A data directory agvd cannot write to, for real: a full disk, and a read-only one. A write it
cannot make is answered 503 problem+json ("database: ...") and logged at level error as
"METHOD TARGET answered 503: database: ..."; reads and /healthz go on; nothing is half-written;
once there is room again a write succeeds, and after a restart every acknowledged mission is
there, no other, none half (its 'queued' event, steps that parse).

As root the data directory is a small tmpfs (mount -t tmpfs -o size=...): full once a filler file
takes the rest. Read-only: `mount -o remount,ro` under the running agvd (Linux refuses it while a
process has files there open for writing: said so, and then the ways a data directory does become
read-only are tried: ext4 on a loop device with errors=remount-ro after an error (the kernel's
emergency read-only, under the running agvd), and agvd started on a read-only mount). Where mount
is not permitted (or with --rlimit): RLIMIT_FSIZE on agvd (SIGXFSZ ignored) for the full disk.
The method that ran is printed.

Usage: agvd_disk_full_test.py PATH/TO/agvd [--rlimit]
"""
import errno
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import Agvd, check, half_missions, request, wait_for  # noqa: E402

AGVD = sys.argv[1]
FORCE_RLIMIT = "--rlimit" in sys.argv[2:]
KEY = "agv_disk_full_test_admin_key_0123456789"
ENV = {"AGV_ADMIN_KEY": KEY}
LOG_503 = re.compile(r"\berror\b.*\bPOST /api/v1/missions answered 503: database: ")


def sh(*cmd):
    return subprocess.run(list(cmd), capture_output=True, text=True, timeout=60)


def post(a, body, key=None):
    return request(a, "POST", "/api/v1/missions", key=KEY, body=body, headers={"Idempotency-Key": key} if key else None)


def fill(path):
    """A filler file that takes every free byte of path's file system (tmpfs: in pages)."""
    with open(path, "wb", buffering=0) as f:
        for chunk in (1 << 20, 1 << 16, 4096, 512, 1):
            try:
                while True:
                    f.write(b"\0" * chunk)
            except OSError:
                pass
    st = os.statvfs(os.path.dirname(path))
    return st.f_bavail * st.f_frsize


def logged_503s(a):
    return sum(1 for line in list(a.errors) if LOG_503.search(line))


def refused_writes(a, label, n=6):
    """POST missions agvd cannot store: 503 problem+json every time, the line in the log for each,
    and reads, /healthz meanwhile. Returns the Idempotency-Keys used (nothing may be stored)."""
    logged0 = logged_503s(a)
    answers, keys = [], []
    for i in range(n):
        key = f"{label}-{i}" if i % 2 else None
        if key:
            keys.append(key)
        answers.append(post(a, {"station": "A-west", "priority": 7}, key))
    statuses = [s for s, _, _ in answers]
    problem = all(h.get("content-type") == "application/problem+json" and isinstance(b, dict) and b.get("status") == 503
                  and str(b.get("detail", "")).startswith("database: ") for _, h, b in answers)
    check(f"{label}: every POST it cannot store: 503 problem+json 'database: ...'", statuses == [503] * n and problem,
          f"{statuses} {answers[0][2]}")
    print(f"  {label}: agvd answered {answers[0][2].get('detail') if isinstance(answers[0][2], dict) else answers[0][2]}", flush=True)
    got = wait_for(lambda: logged_503s(a) - logged0 >= n, 5, step=0.05)
    check(f"{label}: each 503 logged at level error: 'POST /api/v1/missions answered 503: database: ...'", bool(got),
          f"{logged_503s(a) - logged0} of {n}; log tail: {''.join(a.errors[-3:])}")
    s, _, b = request(a, "GET", "/api/v1/missions?limit=500", key=KEY)
    check(f"{label}: reads answered (the missions)", s == 200 and isinstance(b, dict) and b.get("items") is not None, f"{s}")
    s, _, b = request(a, "GET", "/api/v1/vehicles", key=KEY)
    check(f"{label}: reads answered (the vehicles)", s == 200 and len(b["items"]) == 3, f"{s}")
    s, _, b = request(a, "GET", "/healthz")
    check(f"{label}: /healthz answered", s == 200 and b == {"status": "ok"}, f"{s} {b}")
    s, _, b = request(a, "GET", "/readyz", key=KEY)
    print(f"  {label}: /readyz says {s} {b}", flush=True)
    check(f"{label}: /readyz is not ready while writes fail, and says why",
          s == 503 and isinstance(b, dict) and b.get("ready") is False and str(b.get("database", "")).startswith("writes failing: database"),
          f"{s} {b}")
    return keys


def recovered(a, label, refused_keys, acked):
    """Room again: a POST succeeds; a key whose POST was refused makes its mission now (nothing of
    the refused one was kept), its retry answers that one."""
    s, _, b = post(a, {"station": "A-east"})
    check(f"{label}: room again: the next POST succeeds", s == 201, f"{s} {b}")
    if s == 201:
        acked.append(b["id"])
    for key in refused_keys:
        s1, _, b1 = post(a, {"station": "A-west", "priority": 7}, key)
        s2, h2, b2 = post(a, {"station": "A-west", "priority": 7}, key)
        check(f"{label}: the refused key {key}: a new mission now, its retry the same", s1 == 201 and s2 == 200
              and b1["id"] == b2["id"] and h2.get("idempotent-replayed") == "true", f"{s1} {s2}")
        if s1 == 201:
            acked.append(b1["id"])


def after_restart(data, label, acked, preexec_fn=None):
    """A restart: every acknowledged mission there, no mission that was not acknowledged, none half."""
    a = Agvd(AGVD, data, env=ENV, preexec_fn=preexec_fn)
    try:
        missing = [i for i in acked if request(a, "GET", f"/api/v1/missions/{i}", key=KEY)[0] != 200]
        check(f"{label}: after a restart every acknowledged mission is there", acked and not missing, f"{len(acked)} acked, missing {missing}")
        bad, integrity, ids = half_missions(os.path.join(data, "agvd.db"))
        check(f"{label}: no half mission in the database", not bad, str(bad[:5]))
        check(f"{label}: no mission that was not acknowledged (none from a 503)", sorted(ids) == sorted(acked),
              f"database {ids}, acknowledged {sorted(acked)}")
        check(f"{label}: integrity_check", integrity == "ok", integrity)
        s, _, b = post(a, {"station": "B-west"})
        check(f"{label}: after the restart a POST succeeds", s == 201, f"{s} {b}")
        if s == 201:
            acked.append(b["id"])
    finally:
        a.stop()


def seed_missions(a, acked, n=4):
    """A few missions stored while there is room, once the vehicles are up (so that /readyz says
    what it thinks of the database, not of links coming up)."""
    wait_for(lambda: request(a, "GET", "/readyz", key=KEY)[0] == 200, 15, step=0.1)
    for i in range(n):
        s, _, b = post(a, {"station": "B-east", "priority": i}, f"seed-{len(acked)}-{i}" if i % 2 else None)
        if s == 201:
            acked.append(b["id"])
    check("missions stored while there is room", len(acked) >= n, str(acked))


def disk_full_tmpfs(tmp):
    mnt = os.path.join(tmp, "mnt")
    os.makedirs(mnt)
    r = sh("mount", "-t", "tmpfs", "-o", "size=6m,mode=0755", "tmpfs", mnt)
    if r.returncode != 0:
        return False, r.stderr.strip()
    print("method: tmpfs (mount -t tmpfs -o size=6m): full by a filler file; read-only by remount", flush=True)
    data = os.path.join(mnt, "data")
    acked = []
    a = None
    try:
        a = Agvd(AGVD, data, env=ENV)
        seed_missions(a, acked)
        filler = os.path.join(mnt, "filler")
        free = fill(filler)
        check("disk full: the tmpfs has no byte left", free == 0, f"{free} bytes free")
        refused = refused_writes(a, "disk full")
        os.remove(filler)
        recovered(a, "disk full", refused, acked)
        # A cancel it cannot store, of a mission being driven: 503 as well. (What the fleet keeps
        # of it is printed.) The other missions cancelled first, so that agv-3 takes this one.
        for m in request(a, "GET", "/api/v1/missions?limit=500", key=KEY)[2]["items"]:
            if m["state"] not in ("completed", "failed", "cancelled"):
                request(a, "POST", f"/api/v1/missions/{m['id']}/cancel", key=KEY)
        s, _, b = post(a, {"station": "dock-east", "vehicleId": "agv-3"})
        cancel_me = b["id"] if s == 201 else None
        if cancel_me:
            acked.append(cancel_me)
            active = wait_for(lambda: request(a, "GET", f"/api/v1/missions/{cancel_me}", key=KEY)[2]["state"] == "active", 60, step=0.1)
            check("disk full: a mission being driven, to cancel", bool(active))
            fill(filler)
            s, h, b = request(a, "POST", f"/api/v1/missions/{cancel_me}/cancel", key=KEY)
            check("disk full: a cancel it cannot store: 503 problem+json", s == 503 and h.get("content-type") == "application/problem+json",
                  f"{s} {b}")
            os.remove(filler)
            time.sleep(1.0)
            m = request(a, "GET", f"/api/v1/missions/{cancel_me}", key=KEY)[2]
            v = request(a, "GET", "/api/v1/vehicles/agv-3", key=KEY)[2]
            print(f"  disk full: after the refused cancel, room again: mission {cancel_me} is {m['state']}, "
                  f"agv-3 is {v['state']} (mission {v.get('missionId')})", flush=True)
            # Nothing of the refused cancel happened: the mission is still active and agv-3 drives it on.
            check("disk full: the refused cancel left the mission driven by its vehicle",
                  m["state"] == "active" and v.get("missionId") == cancel_me, f"mission {m['state']}, agv-3 on {v.get('missionId')}")
            s, _, b = request(a, "POST", f"/api/v1/missions/{cancel_me}/cancel", key=KEY)
            check("disk full: the cancel retried with room again: cancelled", s == 200 and b["state"] == "cancelled", f"{s} {b}")
        a.stop()
        a = None
        after_restart(data, "disk full", acked)

        # Read-only: remount under the running agvd.
        a = Agvd(AGVD, data, env=ENV)
        r = sh("mount", "-o", "remount,ro", mnt)
        if r.returncode == 0:
            print("  read-only: remounted ro under the running agvd", flush=True)
            refused = refused_writes(a, "read-only")
            r = sh("mount", "-o", "remount,rw", mnt)
            check("read-only: remounted rw", r.returncode == 0, r.stderr)
            recovered(a, "read-only", refused, acked)
        else:
            print(f"  read-only: `mount -o remount,ro` refused while agvd runs (it holds agvd.db, -wal, -shm open for "
                  f"writing): {r.stderr.strip().splitlines()[0]}", flush=True)
        a.stop()
        a = None
        # agvd started on a read-only data directory: refused at once, in words, with status 2.
        r = sh("mount", "-o", "remount,ro", mnt)
        check("read-only at start: the idle mount remounted ro", r.returncode == 0, r.stderr)
        t0 = time.time()
        try:
            p = subprocess.run([AGVD, "--sim", "--port", "0", "--data-dir", data], capture_output=True, text=True, timeout=15,
                               env={**os.environ, **ENV})
            status, err = p.returncode, p.stderr
        except subprocess.TimeoutExpired as e:  # it started (and was killed by run)
            status, err = None, (e.stderr or b"").decode(errors="replace") if isinstance(e.stderr, bytes) else str(e.stderr)
        print(f"  read-only at start: status {status} in {time.time() - t0:.1f} s: {err.strip().splitlines()[-1:]}", flush=True)
        check("read-only at start: agvd refuses to start, status 2, the database named",
              status == 2 and "agvd.db" in err, f"{status} {err[-500:]}")
        r = sh("mount", "-o", "remount,rw", mnt)
        check("read-only at start: remounted rw", r.returncode == 0, r.stderr)
        after_restart(data, "read-only at start, rw again", acked)
    finally:
        if a:
            a.stop(signal.SIGKILL)
        r = sh("umount", mnt)
        if r.returncode != 0:
            sh("umount", "-l", mnt)
    return True, ""


def emergency_read_only(tmp):
    """The kernel's read-only: ext4 with errors=remount-ro after an error (what a failing disk
    does), under the running agvd. Returns False when there is no loop device or ext4 here."""
    if not shutil.which("mkfs.ext4") or not shutil.which("e2fsck") or not os.path.exists("/dev/loop-control"):
        return False
    img, mnt = os.path.join(tmp, "ext4.img"), os.path.join(tmp, "ext4")
    os.makedirs(mnt)
    with open(img, "wb") as f:
        f.truncate(32 << 20)
    if sh("mkfs.ext4", "-q", "-F", img).returncode != 0:
        return False
    r = sh("mount", "-o", "loop,errors=remount-ro", img, mnt)
    if r.returncode != 0:
        print(f"  emergency read-only: no loop mount here ({r.stderr.strip()})", flush=True)
        return False
    print("method: ext4 on a loop device, errors=remount-ro, an error triggered (/sys/fs/ext4/DEV/trigger_fs_error)", flush=True)
    data = os.path.join(mnt, "data")
    acked = []
    a = None
    mounted = True
    try:
        dev = os.path.basename(sh("findmnt", "-no", "SOURCE", mnt).stdout.strip())
        trigger = f"/sys/fs/ext4/{dev}/trigger_fs_error"
        if not os.path.exists(trigger):
            print(f"  emergency read-only: not tested ({trigger} missing: an older kernel)", flush=True)
            return True
        a = Agvd(AGVD, data, env=ENV)
        seed_missions(a, acked)
        with open(trigger, "w") as f:
            f.write("agvd_disk_full_test\n")

        def read_only():
            try:
                with open(os.path.join(mnt, "probe"), "w"):
                    return False
            except OSError as e:
                return e.errno == errno.EROFS
        ro = wait_for(read_only, 5, step=0.1)
        check("emergency read-only: the kernel made the mount read-only (a new file: EROFS)", bool(ro),
              sh("findmnt", "-no", "OPTIONS", mnt).stdout)
        refused_writes(a, "emergency read-only")
        r = sh("mount", "-o", "remount,rw", mnt)
        print(f"  emergency read-only: remount rw: {'done' if r.returncode == 0 else 'refused by the kernel (' + r.stderr.strip().splitlines()[0] + ')'}",
              flush=True)
        a.stop()
        a = None
        # Recovery the way an operator does it: unmount, fsck, mount, start agvd.
        sh("umount", mnt)
        mounted = False
        fsck = sh("e2fsck", "-fy", img)
        check("emergency read-only: e2fsck repairs the file system", fsck.returncode in (0, 1), fsck.stdout[-300:])
        r = sh("mount", "-o", "loop,errors=remount-ro", img, mnt)
        mounted = r.returncode == 0
        check("emergency read-only: mounted again", mounted, r.stderr)
        if mounted:
            after_restart(data, "emergency read-only", acked)
    finally:
        if a:
            a.stop(signal.SIGKILL)
        if mounted:
            if sh("umount", mnt).returncode != 0:
                sh("umount", "-l", mnt)
    return True


def disk_full_rlimit(tmp):
    """No mount here: the largest file agvd may write lowered to what its files have now
    (RLIMIT_FSIZE, set at start by preexec_fn, lowered and raised again with prlimit)."""
    print("method: RLIMIT_FSIZE (SIGXFSZ ignored): the file size limit lowered to agvd's largest file", flush=True)
    hard = 256 << 20

    def limits():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (hard, hard))
    data = os.path.join(tmp, "rlimit-data")
    acked = []
    a = Agvd(AGVD, data, env=ENV, preexec_fn=limits)
    try:
        seed_missions(a, acked)
        largest = max(os.path.getsize(os.path.join(data, f)) for f in os.listdir(data))
        resource.prlimit(a.proc.pid, resource.RLIMIT_FSIZE, (largest, hard))
        refused = refused_writes(a, "file size limit")
        resource.prlimit(a.proc.pid, resource.RLIMIT_FSIZE, (hard, hard))
        recovered(a, "file size limit", refused, acked)
        check("file size limit: agvd still runs (SIGXFSZ ignored)", a.proc.poll() is None, str(a.proc.poll()))
    finally:
        a.stop()
    after_restart(data, "file size limit", acked, preexec_fn=limits)
    print("  read-only: not tested (needs mount)", flush=True)


def main():
    tmp = tempfile.mkdtemp(prefix="agvd-disk-full-")
    t0 = time.time()
    try:
        ran, why = (False, "--rlimit given") if FORCE_RLIMIT else disk_full_tmpfs(tmp)
        if ran:
            if not emergency_read_only(tmp):
                print("  emergency read-only: not tested (no ext4 on a loop device here)", flush=True)
        else:
            print(f"no tmpfs ({why}): RLIMIT_FSIZE instead", flush=True)
            disk_full_rlimit(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{time.time() - t0:.1f} s", flush=True)
    sys.exit(check.summary())


if __name__ == "__main__":
    main()

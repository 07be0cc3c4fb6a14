#!/usr/bin/env python3
"""agvd's network layer driven as a client and as an attacker would, over real sockets on
loopback: static files confined to the web root. Usage: agvd_net_test.py AGVD"""

import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import Agvd, Checks, request  # noqa: E402

AGVD = sys.argv[1]
KEY = "agv_net_test_admin_key_0123456789"
check = Checks()


def static_files(tmp):
    """No target yields a file outside the web root; the UI's files come with nosniff and a CSP."""
    web = os.path.join(tmp, "web")
    os.makedirs(os.path.join(web, "js"))
    with open(os.path.join(web, "index.html"), "w") as f:
        f.write("<!doctype html><title>agvd</title>")
    with open(os.path.join(web, "js", "app.js"), "w") as f:
        f.write("export const ok = 1;")
    secret = os.path.join(tmp, "secret.txt")
    with open(secret, "w") as f:
        f.write("SECRET-CONTENT")
    os.symlink(secret, os.path.join(web, "leak.txt"))
    os.symlink(tmp, os.path.join(web, "up"))
    data = os.path.join(tmp, "data")
    agvd = Agvd(AGVD, data, ["--web-root", web], env={"AGV_ADMIN_KEY": KEY})
    try:
        s, h, b = request(agvd, "GET", "/")
        check("GET / serves index.html", s == 200 and b.startswith(b"<!doctype html>"), f"{s} {b[:60]}")
        check("static files say nosniff", h.get("x-content-type-options") == "nosniff", str(h))
        check("static files carry a Content-Security-Policy", "default-src 'self'" in h.get("content-security-policy", ""), str(h))
        s, h, b = request(agvd, "GET", "/js/app.js")
        check("a module is served as JavaScript", s == 200 and h.get("content-type", "").startswith("text/javascript"), f"{s} {h}")
        s, h, _ = request(agvd, "GET", "/healthz")
        check("API answers say nosniff too", s == 200 and h.get("x-content-type-options") == "nosniff", f"{s} {h}")

        db = os.path.abspath(os.path.join(data, "agvd.db"))
        sec = os.path.abspath(secret)
        targets = [
            b"//etc/passwd", ("/" + db).encode(), ("/" + sec).encode(), b"//" + sec[1:].encode(),
            b"/../secret.txt", b"/js/../../secret.txt", b"/%2e%2e/secret.txt", b"/%2E%2E/secret.txt",
            b"/%2e%2E/%2E%2e/secret.txt", b"/.%2e/secret.txt", b"/js%2f..%2f..%2fsecret.txt",
            b"/js%2F..%2F..%2Fsecret.txt", b"/%252e%252e/secret.txt", b"/%25%32%65%25%32%65/secret.txt",
            b"/..%5csecret.txt", b"/..\\secret.txt", b"/%5c%5cetc%5cpasswd", b"/index.html%00.txt",
            b"/%00", b"/leak.txt", b"/up/secret.txt", b"/up/data/agvd.db", b"/js/", b"/js",
            b"/%2fetc%2fpasswd", b"/..", b"/.", b"/%", b"/%zz", b"/" + b"../" * 20 + b"etc/passwd",
        ]
        for t in targets:
            s, h, b = request(agvd, "GET", None, raw_target=t)
            body = b if isinstance(b, bytes) else str(b).encode()
            leaked = b"SECRET-CONTENT" in body or b"root:" in body or b"SQLite format" in body
            check(f"GET {t!r} gives no file", not leaked, f"{s} {body[:80]}")
            # 404 problem+json, or 400 when the target is not even a request target
            check(f"GET {t!r} is refused with problem+json", s in (400, 404) and "problem+json" in h.get("content-type", ""),
                  f"{s} {h}")
        s, h, b = request(agvd, "GET", None, raw_target=b"/index.html\x00")
        check("a NUL in the target gives no file", s in (0, 400, 404), f"{s}")
    finally:
        agvd.stop()

    # The data directory inside the web root is refused at start (it would be served).
    inside = os.path.join(web, "data")
    try:
        Agvd(AGVD, inside, ["--web-root", web], env={"AGV_ADMIN_KEY": KEY}, timeout=10)
        check("a data directory inside the web root is refused", False, "agvd started")
    except RuntimeError as e:
        check("a data directory inside the web root is refused", "inside the web root" in str(e), str(e)[-300:])


def main():
    tmp = tempfile.mkdtemp(prefix="agvd-net-")
    try:
        static_files(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    sys.exit(check.summary())


if __name__ == "__main__":
    main()

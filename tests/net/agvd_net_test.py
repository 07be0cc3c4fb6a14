#!/usr/bin/env python3
"""agvd's network layer driven as a client and as an attacker would, over real sockets on
loopback: static files confined to the web root; deadlines on headers, bodies and idle
connections; 408, 413 before the body, 431; the connection cap (503); bounded threads; WebSocket
limits (1009), a client that stops reading, pings that never stop the frames; 429 after repeated
bad keys; TLS (https and wss) with a certificate made here by openssl; SIGTERM while streaming
and posting missions: exit 0 within 5 s and no acknowledged mission lost.
Usage: agvd_net_test.py AGVD"""

import json
import os
import shutil
import signal
import socket
import ssl
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from agvd_harness import Agvd, WebSocket, check, read_response, request, seq_of, wait_for  # noqa: E402

AGVD = sys.argv[1]
KEY = "agv_net_test_admin_key_0123456789"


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
        # HEAD: the length GET would send, no body: the next response on the connection is intact.
        c = agvd.connect()
        c.sendall(b"HEAD / HTTP/1.1\r\nHost: x\r\n\r\nGET /js/app.js HTTP/1.1\r\nHost: x\r\n\r\n")
        st1, h1, b1 = read_response(c, head_only=True)
        st2, h2, b2 = read_response(c)
        c.close()
        check("HEAD: the length without the body", st1 == 200 and h1.get("content-length") == "34", f"{st1} {h1}")
        check("HEAD then GET on one connection", st2 == 200 and b2 == b"export const ok = 1;", f"{st2} {b2[:40]}")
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
        stopped(agvd)

    # The data directory inside the web root is refused at start (it would be served).
    inside = os.path.join(web, "data")
    try:
        Agvd(AGVD, inside, ["--web-root", web], env={"AGV_ADMIN_KEY": KEY}, timeout=10)
        check("a data directory inside the web root is refused", False, "agvd started")
    except RuntimeError as e:
        check("a data directory inside the web root is refused", "inside the web root" in str(e), str(e)[-300:])


def stopped(agvd):
    """SIGTERM: agvd exits 0 (under the sanitizers: no leak, no error at exit)."""
    code = agvd.stop()
    check("agvd exits 0 on SIGTERM", code == 0, f"exit {code}: {''.join(agvd.errors[-20:])}")


def threads_of(agvd):
    return len(os.listdir(f"/proc/{agvd.proc.pid}/task"))


def stream_clients(agvd):
    s, _, body = request(agvd, "GET", "/metrics", key=KEY)
    for line in (body.decode() if isinstance(body, bytes) else "").splitlines():
        if line.startswith("agvd_stream_clients "):
            return int(float(line.split()[1]))
    return -1


def closed_within(sock, seconds):
    """(closed?, response status or 0, seconds taken): reads until EOF or `seconds` pass."""
    t0 = time.time()
    sock.settimeout(seconds)
    data = b""
    try:
        while True:
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    except socket.timeout:
        return False, 0, time.time() - t0
    except (ConnectionResetError, ssl.SSLError, OSError):
        pass
    status = int(data.split(b" ")[1]) if data.startswith(b"HTTP/1.1 ") else 0
    return True, status, time.time() - t0


def deadlines_and_limits(tmp):
    """Short deadlines (--header-timeout 1) so that each case takes a second or two."""
    agvd = Agvd(AGVD, os.path.join(tmp, "d1"), ["--header-timeout", "1", "--idle-timeout", "2", "--max-connections", "40"],
                env={"AGV_ADMIN_KEY": KEY})
    try:
        # Half a request header: 408, closed within the header timeout (not held for good).
        s = agvd.connect()
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        closed, status, took = closed_within(s, 5)
        check("half a header: closed within the header timeout", closed and took < 2.5, f"closed={closed} took={took:.2f}")
        check("half a header: answered 408", status == 408, f"{status}")
        s.close()
        # A connection that sends nothing: closed, nothing to answer.
        s = agvd.connect()
        closed, status, took = closed_within(s, 5)
        check("a silent connection is closed within the header timeout", closed and took < 2.5 and status == 0,
              f"closed={closed} took={took:.2f} status={status}")
        s.close()
        # A header that trickles in byte by byte still has to be complete within the timeout.
        s = agvd.connect()
        t0 = time.time()
        try:
            for b in b"GET /healthz HTTP/1.1\r\nX-Slow: " + b"a" * 40:
                s.sendall(bytes([b]))
                time.sleep(0.05)
        except OSError:
            pass
        closed, status, took = closed_within(s, 5)
        check("a trickled header is cut off at the header timeout", closed and time.time() - t0 < 3.5,
              f"closed={closed} total={time.time() - t0:.2f}")
        s.close()
        # Keep-alive: a second request on the same connection, then idle: closed after the idle timeout.
        s = agvd.connect()
        for _ in range(2):
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            st, h, b = read_response(s)
        check("keep-alive: two requests on one connection", st == 200 and h.get("connection", "") != "close", f"{st} {h}")
        closed, status, took = closed_within(s, 6)
        check("an idle keep-alive connection is closed after the idle timeout", closed and 1.5 < took < 4,
              f"closed={closed} took={took:.2f}")
        s.close()

        # A slow but steady body is read (the deadline is renewed while bytes arrive).
        body = json.dumps({"station": "A-east", "priority": 1}).encode()
        s = agvd.connect()
        s.sendall(b"POST /api/v1/missions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + KEY.encode() +
                  b"\r\nContent-Type: application/json\r\nContent-Length: " + str(len(body)).encode() + b"\r\n\r\n")
        t0 = time.time()
        for i in range(0, len(body), 4):
            s.sendall(body[i:i + 4])
            time.sleep(0.3)
        st, h, b = read_response(s)
        check("a slow steady body (longer than the timeout in all) is read", st == 201 and time.time() - t0 > 1.5,
              f"{st} {b[:200]} took {time.time() - t0:.1f}")
        s.close()
        # A body that stops: 408.
        s = agvd.connect()
        s.sendall(b"POST /api/v1/missions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + KEY.encode() +
                  b"\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"station\":")
        closed, status, took = closed_within(s, 5)
        check("a stalled body: 408 and closed", closed and status == 408 and took < 2.5, f"{closed} {status} {took:.2f}")
        s.close()
        # 413 as soon as Content-Length is over the limit, without waiting for (or reading) the body.
        s = agvd.connect()
        t0 = time.time()
        s.sendall(b"POST /api/v1/missions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + KEY.encode() +
                  b"\r\nContent-Type: application/json\r\nContent-Length: 500000000\r\n\r\n")
        st, h, b = read_response(s)
        check("413 before the body is read", st == 413 and time.time() - t0 < 0.9 and "problem+json" in h.get("content-type", ""),
              f"{st} {time.time() - t0:.2f} {h}")
        s.close()
        # A header over 16 KiB: 431.
        s = agvd.connect()
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"b" * 17000 + b"\r\n\r\n")
        st, h, b = read_response(s)
        check("a header over 16 KiB: 431 problem+json", st == 431 and "problem+json" in h.get("content-type", ""), f"{st} {h}")
        s.close()
        # Garbage: 400 problem+json, and agvd is still there.
        s, h, b = request(agvd, "GET", None, raw_target=b"/healthz HTTP/1.1\r\nBad Header Line")
        check("a malformed request: 400", s == 400, f"{s}")

        # The connection cap: 40 open, the next answered 503 problem+json and closed; threads stay put.
        base_threads = threads_of(agvd)
        held = []
        for _ in range(40):
            c = agvd.connect()
            c.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            read_response(c)  # answered, then idle on keep-alive: still open, still counted
            held.append(c)
        extra = agvd.connect()
        st, h, b = read_response(extra)
        check("past --max-connections: 503 problem+json", st == 503 and "problem+json" in h.get("content-type", ""), f"{st} {h} {b}")
        extra.close()
        check("40 open connections add no threads", threads_of(agvd) <= base_threads + 1, f"{base_threads} -> {threads_of(agvd)}")
        for c in held:
            c.close()
        ok = wait_for(lambda: request(agvd, "GET", "/healthz")[0] == 200, 5)
        check("connections closed: served again", ok)
    finally:
        stopped(agvd)


def websockets(tmp):
    agvd = Agvd(AGVD, os.path.join(tmp, "d2"), ["--write-timeout", "2"], env={"AGV_ADMIN_KEY": KEY})
    try:
        # A client message over 64 KiB: closed with 1009.
        ws = WebSocket(agvd, f"/api/v1/stream?key={KEY}&topics=missions")
        ws.recv()  # the missions snapshot
        ws.send_text(json.dumps({"subscribe": ["vehicles"], "pad": "x" * 70000}))
        try:
            while True:
                ws.recv()
        except (EOFError, OSError):
            pass
        check("a client message over 64 KiB: closed with 1009", ws.close_code == 1009, f"{ws.close_code}")
        ws.sock.close()
        # A bad message is answered, the stream goes on.
        ws = WebSocket(agvd, f"/api/v1/stream?key={KEY}&topics=vehicles")
        ws.send_text("{\"subscribe\": [\"nope\"]}")
        got_error = False
        for _ in range(30):
            op, p = ws.recv()
            if op == 1 and "error" in json.loads(p):
                got_error = True
                break
        check("a bad client message is answered with an error", got_error)
        ws.close()

        # A client pinging every second (for 5 s) keeps getting vehicles at 10 Hz, and its pongs.
        ws = WebSocket(agvd, f"/api/v1/stream?key={KEY}&topics=vehicles")
        ws.sock.settimeout(2)
        frames, seqs, last_ping = 0, [], 0.0
        t0 = time.time()
        while time.time() - t0 < 5:
            if time.time() - last_ping >= 1:
                ws.send(9, b"are you there")
                last_ping = time.time()
            op, p = ws.recv()
            frames += 1
            seqs.append(seq_of(op, p))
        check("pings every second never stop the frames (10 Hz for 5 s)", frames >= 40, f"{frames} frames")
        check("every ping answered", ws.pongs >= 4, f"{ws.pongs} pongs")
        check("no seq gaps", seqs == list(range(seqs[0], seqs[0] + len(seqs))), str(seqs[:10]))
        ws.close()

        # A client that stops reading is closed (its write stalls past --write-timeout 2) while a
        # second client keeps its 10 Hz.
        stalled = socket.socket()
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.connect(("127.0.0.1", agvd.port))
        stalled.sendall((f"GET /api/v1/stream?key={KEY}&topics=vehicles,scans,grid,paths HTTP/1.1\r\nHost: x\r\n"
                         "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                         "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        reader = WebSocket(agvd, f"/api/v1/stream?key={KEY}&topics=vehicles")
        reader.sock.settimeout(2)
        check("two stream clients", wait_for(lambda: stream_clients(agvd) == 2, 5))
        frames, seqs = 0, []
        t0 = time.time()
        while time.time() - t0 < 8:
            op, p = reader.recv()
            if op == 1 and json.loads(p).get("type") == "update":
                frames += 1
            seqs.append(seq_of(op, p))
        check("the reading client keeps its 10 Hz beside a stalled one", frames >= 70, f"{frames} in 8 s")
        check("the reading client sees no seq gaps", seqs == list(range(seqs[0], seqs[0] + len(seqs))))
        check("the client that stopped reading was closed", wait_for(lambda: stream_clients(agvd) == 1, 5),
              f"clients {stream_clients(agvd)}")
        stalled.close()
        reader.close()

        # 429 after repeated bad keys, for any key from that address (guessing stays slow).
        statuses = [request(agvd, "GET", "/api/v1/vehicles", key=f"agv_wrong_{i}")[0] for i in range(30)]
        check("bad keys: 401 first", statuses[0] == 401, str(statuses))
        check("more than 20 bad keys in a second: 429", 429 in statuses and statuses.index(429) >= 20, str(statuses))
        s, h, b = request(agvd, "GET", "/api/v1/vehicles", key=KEY)
        check("while refused, even a good key gets 429 with Retry-After", s == 429 and "retry-after" in h, f"{s} {h}")
        s, h, b = request(agvd, "GET", "/healthz")
        check("/healthz needs no key and is still answered", s == 200)
    finally:
        stopped(agvd)


def tls(tmp):
    cert, key = os.path.join(tmp, "cert.pem"), os.path.join(tmp, "key.pem")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", cert, "-days", "1",
                    "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"], check=True, capture_output=True)
    agvd = Agvd(AGVD, os.path.join(tmp, "d3"), ["--tls-cert", cert, "--tls-key", key], env={"AGV_ADMIN_KEY": KEY})
    try:
        check("with --tls-cert agvd serves https", agvd.url.startswith("https://"), agvd.url)
        ctx = ssl.create_default_context(cafile=cert)  # verified against the certificate made above
        with ctx.wrap_socket(socket.create_connection(("127.0.0.1", agvd.port), timeout=10), server_hostname="127.0.0.1") as s:
            s.sendall(f"GET /api/v1/vehicles HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {KEY}\r\n\r\n".encode())
            st, h, b = read_response(s)
            check("https: vehicles with a key, certificate verified", st == 200 and len(json.loads(b)["items"]) == 3, f"{st}")
            s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            st, h, b = read_response(s)
            check("https: the UI on the same connection (keep-alive)", st == 200 and b"<" in b, f"{st}")
        ws = WebSocket(agvd, f"/api/v1/stream?key={KEY}&topics=vehicles")
        op, p = ws.recv()
        check("wss: the vehicles snapshot", ws.status == 101 and json.loads(p)["type"] == "snapshot", f"{ws.status}")
        ws.close()
        plain = socket.create_connection(("127.0.0.1", agvd.port), timeout=5)
        plain.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        closed, status, took = closed_within(plain, 15)
        check("plain HTTP on the TLS port gets no answer", closed and status == 0, f"{closed} {status}")
        plain.close()
    finally:
        stopped(agvd)


def graceful_stop(tmp):
    """SIGTERM while two clients stream and a WMS posts missions: exit 0 within 5 s, WebSockets
    closed with 1001, every acknowledged mission there after a restart."""
    data = os.path.join(tmp, "d4")
    agvd = Agvd(AGVD, data, env={"AGV_ADMIN_KEY": KEY})
    acked, stop_posting = [], threading.Event()
    stations = ["A-west", "A-east", "B-west", "B-east"]

    def post():
        i = 0
        while not stop_posting.is_set():
            i += 1
            try:
                st, h, b = request(agvd, "POST", "/api/v1/missions", key=KEY, body={"station": stations[i % 4]},
                                   headers={"Idempotency-Key": f"stop-{i}"})
                if st == 201:
                    acked.append(b["id"])
            except OSError:
                pass

    closes = []

    def stream():
        try:
            ws = WebSocket(agvd, f"/api/v1/stream?key={KEY}&topics=vehicles,missions")
            ws.sock.settimeout(10)
            while True:
                ws.recv()
        except (EOFError, OSError):
            closes.append(getattr(ws, "close_code", None))

    workers = [threading.Thread(target=post) for _ in range(2)] + [threading.Thread(target=stream) for _ in range(2)]
    for w in workers:
        w.start()
    time.sleep(3)
    t0 = time.time()
    agvd.proc.send_signal(signal.SIGTERM)
    try:
        code = agvd.proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        agvd.proc.kill()
        code = None
    took = time.time() - t0
    stop_posting.set()
    for w in workers:
        w.join(timeout=15)
    check("SIGTERM while streaming and posting: exit 0", code == 0, f"exit {code}")
    check("SIGTERM: stopped within 5 s", took < 5.5, f"{took:.2f} s")
    check("SIGTERM: the stream clients got 1001 going away", closes.count(1001) == 2, str(closes))
    check("missions were acknowledged before the stop", len(acked) >= 5, str(len(acked)))
    agvd = Agvd(AGVD, data, env={"AGV_ADMIN_KEY": KEY})
    try:
        missing = [i for i in acked if request(agvd, "GET", f"/api/v1/missions/{i}", key=KEY)[0] != 200]
        check("no acknowledged mission lost over the stop", not missing, f"missing {missing} of {len(acked)}")
    finally:
        stopped(agvd)


def main():
    tmp = tempfile.mkdtemp(prefix="agvd-net-")
    try:
        static_files(tmp)
        deadlines_and_limits(tmp)
        websockets(tmp)
        tls(tmp)
        graceful_stop(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    sys.exit(check.summary())


if __name__ == "__main__":
    main()

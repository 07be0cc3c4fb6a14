"""Shared harness for tests that drive agvd over real sockets: start and stop it, raw HTTP
requests (exact bytes on the wire), a small RFC 6455 WebSocket client, checks."""

import base64
import json
import os
import re
import signal
import socket
import ssl
import subprocess
import threading
import time


class Checks:
    def __init__(self):
        self.failures = []
        self.passes = 0

    def __call__(self, name, ok, detail=""):
        if ok:
            self.passes += 1
        else:
            self.failures.append(name)
            print(f"FAIL: {name} {detail}", flush=True)
        return ok

    def summary(self):
        print(f"{self.passes} passed, {len(self.failures)} failed", flush=True)
        return 1 if self.failures or self.passes == 0 else 0


class Agvd:
    """agvd --sim on a free port; `url` is http(s)://127.0.0.1:PORT. `preexec_fn` runs in the child
    before agvd (limits, signal dispositions); `errors` collects its stderr (the log)."""

    def __init__(self, binary, data_dir, args=(), env=None, timeout=30, preexec_fn=None):
        self.proc = subprocess.Popen([binary, "--sim", "--port", "0", "--data-dir", data_dir, *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env={**os.environ, **(env or {})}, preexec_fn=preexec_fn)
        self.lines, self.errors = [], []
        self.url = None
        deadline = time.time() + timeout
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.lines.append(line)
            m = re.search(r"serving (https?://[0-9.]+:\d+)/", line)
            if m:
                self.url = m.group(1)
                break
        if not self.url:
            self.proc.kill()
            raise RuntimeError("agvd did not start: " + "".join(self.lines) + self.proc.stderr.read())
        self.port = int(self.url.rsplit(":", 1)[1])
        self.tls = self.url.startswith("https")
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self):
        for line in self.proc.stderr:
            self.errors.append(line)

    def stop(self, sig=signal.SIGTERM, timeout=20):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.proc.wait(timeout=timeout)

    def connect(self, timeout=10):
        s = socket.create_connection(("127.0.0.1", self.port), timeout=timeout)
        if self.tls:
            ctx = ssl.create_default_context()
            ctx.check_hostname = False
            ctx.verify_mode = ssl.CERT_NONE
            s = ctx.wrap_socket(s)
        return s


_leftover = {}  # id(socket) -> bytes read past the last response (pipelined answers)


def read_response(sock, head_only=False):
    """(status, headers dict lowercase, body bytes) of one HTTP/1.1 response; status 0 when the
    connection closed before a status line. head_only: the answer to HEAD (no body follows)."""
    data = _leftover.pop(id(sock), b"")
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            return 0, {}, data
        data += chunk
    head, body = data.split(b"\r\n\r\n", 1)
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split(" ")[1])
    headers = {}
    for line in lines[1:]:
        k, _, v = line.partition(":")
        headers[k.strip().lower()] = v.strip()
    n = 0 if head_only else int(headers.get("content-length", "0"))
    while len(body) < n:
        chunk = sock.recv(65536)
        if not chunk:
            break
        body += chunk
    if len(body) > n:
        _leftover[id(sock)] = body[n:]
    return status, headers, body[:n]


def request(agvd, method, target, key=None, body=None, headers=None, raw_target=None):
    """One request on a fresh connection, the target sent exactly as given (bytes or str)."""
    with agvd.connect() as s:
        t = raw_target if raw_target is not None else target.encode("latin-1")
        data = body if isinstance(body, (bytes, type(None))) else json.dumps(body).encode()
        head = method.encode() + b" " + t + b" HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n"
        if key:
            head += f"Authorization: Bearer {key}\r\n".encode()
        for k, v in (headers or {}).items():
            head += f"{k}: {v}\r\n".encode()
        if data is not None:
            head += f"Content-Type: application/json\r\nContent-Length: {len(data)}\r\n".encode()
        s.sendall(head + b"\r\n" + (data or b""))
        status, hdrs, payload = read_response(s)
    parsed = payload
    if "json" in hdrs.get("content-type", "") and payload:
        try:
            parsed = json.loads(payload)
        except ValueError:
            pass
    return status, hdrs, parsed


class WebSocket:
    """A minimal RFC 6455 client: handshake, masked frames out, frames in, pings answered."""

    def __init__(self, agvd, path, timeout=10):
        self.sock = agvd.connect(timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(1)
            if not chunk:
                break
            head += chunk
        self.status = int(head.split(b" ")[1]) if head else 0
        self.buf = b""
        self.close_code = None
        self.pongs = 0

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError("closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def recv(self):
        """(opcode, payload) of the next data message; EOFError on a close frame (close_code set)."""
        op0, parts = None, []
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = int.from_bytes(self._read(2), "big")
            elif n == 127:
                n = int.from_bytes(self._read(8), "big")
            payload = self._read(n)
            op = b0 & 0x0F
            if op == 9:
                self.send(10, payload)
                continue
            if op == 10:
                self.pongs += 1
                continue
            if op == 8:
                self.close_code = int.from_bytes(payload[:2], "big") if len(payload) >= 2 else 1005
                self.close_reason = payload[2:].decode(errors="replace")
                raise EOFError("close frame")
            if op != 0:
                op0 = op
            parts.append(payload)
            if b0 & 0x80:
                return op0, b"".join(parts)

    def send(self, op, payload):
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | op])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + n.to_bytes(2, "big")
        else:
            head += bytes([0x80 | 127]) + n.to_bytes(8, "big")
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload)) if n < 4096 else _mask_fast(payload, mask)
        self.sock.sendall(head + mask + masked)

    def send_text(self, text):
        self.send(1, text.encode())

    def close(self):
        try:
            self.send(8, (1000).to_bytes(2, "big"))
        except OSError:
            pass
        self.sock.close()


def _mask_fast(payload, mask):
    m = (mask * (len(payload) // 4 + 1))[:len(payload)]
    return (int.from_bytes(payload, "big") ^ int.from_bytes(m, "big")).to_bytes(len(payload), "big")


def seq_of(op, payload):
    if op == 2:
        return int.from_bytes(payload[4:8], "little")
    return json.loads(payload)["seq"]


def half_missions(db_file):
    """What agvd's database (agvd.db) holds half: missions without 'queued' / 'accepted' as their
    first event, or whose steps do not parse as a non-empty list of {x, y, theta}; idempotency
    keys and events without their mission. Returns (those problems, what PRAGMA integrity_check
    says, the missions' ids). Opened read-only: it may run beside agvd (in WAL mode a reader) and
    never checkpoints."""
    import sqlite3
    con = sqlite3.connect(f"file:{db_file}?mode=ro", uri=True, timeout=10)
    try:
        bad = []
        first = {mid: (state, reason) for mid, state, reason in con.execute(
            "SELECT mission_id, state, reason FROM mission_events e WHERE id = "
            "(SELECT MIN(id) FROM mission_events WHERE mission_id = e.mission_id)")}
        ids = []
        for mid, steps in con.execute("SELECT id, steps FROM missions ORDER BY id"):
            ids.append(mid)
            if first.get(mid) != ("queued", "accepted"):
                bad.append(f"mission {mid}: first event {first.get(mid)}")
            try:
                parsed = json.loads(steps)
                ok = (isinstance(parsed, list) and parsed != []
                      and all(isinstance(s, dict) and {"x", "y", "theta"} <= set(s) for s in parsed))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                bad.append(f"mission {mid}: steps {str(steps)[:80]!r}")
        for key, mid in con.execute("SELECT key, mission_id FROM idempotency_keys k WHERE NOT EXISTS "
                                    "(SELECT 1 FROM missions m WHERE m.id = k.mission_id)"):
            bad.append(f"idempotency key {key}: mission {mid} is not there")
        for (mid,) in con.execute("SELECT DISTINCT mission_id FROM mission_events e WHERE NOT EXISTS "
                                  "(SELECT 1 FROM missions m WHERE m.id = e.mission_id)"):
            bad.append(f"events of mission {mid}, which is not there")
        integrity = con.execute("PRAGMA integrity_check").fetchone()[0]
        return bad, integrity, ids
    finally:
        con.close()


def wait_for(fn, timeout, step=0.2):
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = fn()
        if v:
            return v
        time.sleep(step)
    return None

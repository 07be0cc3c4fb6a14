"""The one harness of the Python tests that drive agvd (tests/api, tests/net, tests/compose, the
load generator of scripts/bench-http.sh): start and stop agvd (`Agvd`), find where it serves
(`parse_ready`, the only parser of its ready line), HTTP calls (`call`: the usual client; `request`:
exact bytes on the wire), a small RFC 6455 WebSocket client, counted checks (`check`) and polling
(`wait_for`).

Run as a program it waits for a started agvd's ready line for a shell script (scripts/bench-http.sh):
  agvd_harness.py ready [--json] [--pid PID] STDOUT_FILE STDERR_FILE   (prints the URL; see `main`)
"""

import base64
import http.client
import json
import os
import re
import signal
import socket
import ssl
import subprocess
import sys
import threading
import time
import urllib.parse


class Checks:
    """Counted checks: check(name, ok, detail) prints FAIL with the detail when ok is falsy and
    returns ok; summary() prints the counts and is the exit status (1 on a failure or no check)."""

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


check = Checks()  # the test's checks (one test per process)


def wait_for(predicate, timeout, what=None, step=0.2, ignore=()):
    """Polls predicate() every `step` seconds until it returns a truthy value, which is returned;
    None after `timeout` seconds (then, with `what`, says what it waited for and the last value).
    Exceptions of the types in `ignore` count as a falsy answer (a server restarting)."""
    deadline = time.time() + timeout
    last = None
    while True:
        try:
            last = predicate()
        except ignore as e:  # noqa: PERF203
            last = e
        else:
            if last:
                return last
        if time.time() >= deadline:
            break
        time.sleep(step)
    if what:
        print(f"  wait_for: no {what} within {timeout} s (last: {str(last)[:300]})", flush=True)
    return None


_TEXT_READY = re.compile(r"\bserving (https?)://(\[[^\]]+\]|[^/\s:]+):(\d+)/")


def parse_ready(line):
    """Where agvd serves, from one line of its output, or None: the JSON ready event of
    --log-format json on stderr, {"event": "ready", "url": "http://127.0.0.1:PORT/", "port": PORT,
    "tls": false, ...}, or the text line on stdout, "agvd: serving http://HOST:PORT/ (UI and API,
    data in DIR)". Returns {"url": "http://HOST:PORT" (no trailing slash), "port": PORT, "tls": bool,
    "source": "json" or "text"}."""
    line = line.strip()
    if line.startswith("{"):
        try:
            event = json.loads(line)
        except ValueError:
            return None
        if not isinstance(event, dict) or event.get("event") != "ready":
            return None
        url = str(event.get("url", "")).rstrip("/")
        port = event.get("port")
        if not isinstance(port, int):
            m = re.search(r":(\d+)$", url)
            port = int(m.group(1)) if m else None
        if not url or port is None:
            return None
        tls = event.get("tls")
        return {"url": url, "port": port, "tls": bool(tls) if tls is not None else url.startswith("https"), "source": "json"}
    m = _TEXT_READY.search(line)
    if not m:
        return None
    return {"url": f"{m.group(1)}://{m.group(2)}:{m.group(3)}", "port": int(m.group(3)), "tls": m.group(1) == "https",
            "source": "text"}


class Agvd:
    """agvd started and stopped: by default `binary --sim --port 0 --data-dir DATA_DIR ARGS
    --log-format json` (sim=False, port=None, data_dir=None leave those out; a --log-format in
    ARGS is kept). Waits for the ready line (parse_ready: the JSON ready event preferred, the text
    line when there is none), then `url` is http(s)://HOST:PORT, `port`, `tls`, `ready` (what
    parse_ready found). `lines` and `errors` keep its stdout and stderr (the log), `output()` both
    for a failure message. `preexec_fn` runs in the child before agvd (limits, signals). A context
    manager: leaving it stops agvd (`stop`: SIGTERM, SIGKILL after a bound)."""

    JSON_GRACE = 1.0  # seconds to wait for the JSON ready event once the text line is there

    def __init__(self, binary, data_dir=None, args=(), env=None, timeout=30, preexec_fn=None, *,
                 sim=True, port=0, log_format="json"):
        cmd = [binary]
        if sim:
            cmd.append("--sim")
        if port is not None:
            cmd += ["--port", str(port)]
        if data_dir is not None:
            cmd += ["--data-dir", data_dir]
        cmd += list(args)
        if log_format and "--log-format" not in cmd:
            cmd += ["--log-format", log_format]
        self.cmd = cmd
        self.json_log = "--log-format" in cmd and cmd[cmd.index("--log-format") + 1:][:1] == ["json"]
        self.lines, self.errors = [], []
        self.url = self.port = self.tls = self.ready = None
        self._found = {}  # source -> what parse_ready found first
        self._cv = threading.Condition()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, errors="replace",
                                     env={**os.environ, **(env or {})}, preexec_fn=preexec_fn)
        self._readers = [threading.Thread(target=self._read, args=(self.proc.stdout, self.lines), daemon=True),
                         threading.Thread(target=self._read, args=(self.proc.stderr, self.errors), daemon=True)]
        for t in self._readers:
            t.start()
        try:
            self.ready = self._wait_ready(timeout)
        except BaseException:
            self.kill()
            raise
        self.url, self.port, self.tls = self.ready["url"], self.ready["port"], self.ready["tls"]

    def _read(self, stream, into):
        for line in stream:
            r = parse_ready(line)
            with self._cv:
                into.append(line)
                if r and r["source"] not in self._found:
                    self._found[r["source"]] = r
                self._cv.notify_all()
        with self._cv:
            self._cv.notify_all()

    def _wait_ready(self, timeout):
        deadline = time.time() + timeout
        text_at = None
        with self._cv:
            while True:
                if "json" in self._found:
                    return self._found["json"]
                now = time.time()
                exited = self.proc.poll() is not None and not any(t.is_alive() for t in self._readers)
                if "text" in self._found:
                    text_at = text_at or now
                    # Without --log-format json there is no event to wait for; with it, agvd from
                    # before the ready event prints only the text line.
                    if not self.json_log or exited or now - text_at >= self.JSON_GRACE:
                        return self._found["text"]
                if exited:
                    raise RuntimeError(f"agvd exited with {self.proc.returncode} before it served: {' '.join(self.cmd)}\n"
                                       + self.output())
                if now >= deadline:
                    raise RuntimeError(f"agvd did not start within {timeout} s: {' '.join(self.cmd)}\n" + self.output())
                self._cv.wait(0.1)

    def output(self, tail=60):
        """The last `tail` lines of its stdout and of its stderr, for a failure message."""
        with self._cv:
            out, err = list(self.lines[-tail:]), list(self.errors[-tail:])
        return "--- agvd stdout\n" + "".join(out) + "--- agvd stderr\n" + "".join(err)

    def stop(self, sig=signal.SIGTERM, timeout=20):
        """Sends `sig` (unless it has exited) and returns its exit status. One that is still there
        after `timeout` seconds is killed (SIGKILL) and RuntimeError raised with its output."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise RuntimeError(f"agvd did not exit within {timeout} s of signal {sig}: killed\n" + self.output())
        for t in self._readers:
            t.join(timeout=5)
        return code

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            try:
                self.stop()
            except RuntimeError as e:
                print(str(e)[:2000], flush=True)
        return False

    def call(self, method, path, **kw):
        """call() on this agvd: `path` relative to its url."""
        return call(method, path, base=self.url, **kw)

    def connect(self, timeout=10):
        s = socket.create_connection(("127.0.0.1", self.port), timeout=timeout)
        if self.tls:
            s = _insecure_tls().wrap_socket(s)
        return s


def _insecure_tls():
    ctx = ssl.create_default_context()
    ctx.check_hostname = False
    ctx.verify_mode = ssl.CERT_NONE  # the tests' certificates are made on the spot
    return ctx


def call(method, url_or_path, key=None, body=None, headers=None, timeout=20, base=None):
    """One HTTP request: `url_or_path` a full URL, or a path on `base` (Agvd.call passes its url).
    `body`: bytes sent as they are, anything else as JSON; both with Content-Type application/json
    unless `headers` name one. `key`: Authorization: Bearer KEY. Returns (status, headers, answer):
    headers case-insensitive (an http.client.HTTPMessage), the answer parsed JSON when the
    Content-Type says json, text for text/*, bytes otherwise. Connection errors raise OSError."""
    url = url_or_path if re.match(r"https?://", url_or_path) else (base or "").rstrip("/") + url_or_path
    if not re.match(r"https?://", url):
        raise ValueError(f"call: {url_or_path!r} is not a URL and no base was given")
    u = urllib.parse.urlsplit(url)
    if u.scheme == "https":
        conn = http.client.HTTPSConnection(u.hostname, u.port, timeout=timeout, context=_insecure_tls())
    else:
        conn = http.client.HTTPConnection(u.hostname, u.port, timeout=timeout)
    data = None if body is None else body if isinstance(body, bytes) else json.dumps(body).encode()
    hdrs = {}
    if key:
        hdrs["Authorization"] = "Bearer " + key
    if data is not None:
        hdrs["Content-Type"] = "application/json"
    for k, v in (headers or {}).items():
        hdrs = {h: x for h, x in hdrs.items() if h.lower() != k.lower()}
        hdrs[k] = v
    try:
        conn.request(method, (u.path or "/") + (f"?{u.query}" if u.query else ""), body=data, headers=hdrs)
        r = conn.getresponse()
        payload = r.read()
    finally:
        conn.close()
    ctype = r.headers.get("Content-Type", "")
    answer = payload
    if "json" in ctype and payload:
        try:
            answer = json.loads(payload)
        except ValueError:
            pass
    elif ctype.startswith("text/"):
        answer = payload.decode("utf-8", errors="replace")
    return r.status, r.headers, answer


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


def main(argv):
    """agvd_harness.py ready [--timeout S] [--pid PID] [--json] FILE...: waits until one of the
    files (agvd's stdout, its stderr) holds its ready line and prints the URL (http(s)://HOST:PORT).
    With --json (agvd runs with --log-format json) the JSON ready event is preferred: the text line
    is taken once no event has come for a second. Exit 1 on the timeout (default 30 s) or when PID
    has exited, with the files' tails on stderr."""
    args = list(argv)
    if not args or args[0] != "ready":
        print(main.__doc__, file=sys.stderr)
        return 2
    args.pop(0)
    timeout, pid, json_log, files = 30.0, None, False, []
    while args:
        a = args.pop(0)
        if a == "--timeout":
            timeout = float(args.pop(0))
        elif a == "--pid":
            pid = int(args.pop(0))
        elif a == "--json":
            json_log = True
        else:
            files.append(a)

    def alive():
        if pid is None:
            return True
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        try:  # a zombie (our parent's child, not yet reaped) has exited too
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return True

    def scan():
        found = {}
        for path in files:
            try:
                with open(path, errors="replace") as f:
                    for line in f:
                        r = parse_ready(line)
                        if r:
                            found.setdefault(r["source"], r)
            except OSError:
                pass
        return found

    deadline, text_at = time.time() + timeout, None
    while True:
        found, running = scan(), alive()
        now = time.time()
        if "json" in found:
            print(found["json"]["url"])
            return 0
        if "text" in found:
            text_at = text_at or now
            if not json_log or not running or now - text_at >= Agvd.JSON_GRACE:
                print(found["text"]["url"])
                return 0
        if not running or now >= deadline:
            print(f"agvd_harness: agvd {'exited' if not running else f'did not serve within {timeout} s'}", file=sys.stderr)
            for path in files:
                try:
                    print(f"--- {path}\n" + "".join(open(path, errors="replace").readlines()[-30:]), file=sys.stderr)
                except OSError:
                    pass
            return 1
        time.sleep(0.1)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

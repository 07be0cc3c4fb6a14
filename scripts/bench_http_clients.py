#!/usr/bin/env python3
"""Load clients for scripts/bench-http.sh (asyncio, no dependencies).

  idle HOST PORT N PID      hold N idle keep-alive connections (each answered once), then print
                            agvd's threads, RSS and /healthz latency (median, p99) meanwhile
  ws HOST PORT N SECONDS KEY  N WebSocket clients on the vehicles topic: updates per second
                            per client (median, min) and seq gaps

Each prints one JSON line."""

import asyncio
import base64
import json
import os
import re
import resource
import statistics
import sys
import time


def raise_nofile():
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))


async def healthz(host, port):
    t0 = time.perf_counter()
    r, w = await asyncio.open_connection(host, port)
    w.write(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
    data = await r.read()
    w.close()
    ok = data.startswith(b"HTTP/1.1 200")
    return (time.perf_counter() - t0) * 1000, ok


def proc_figures(pid):
    threads = len(os.listdir(f"/proc/{pid}/task"))
    rss_kb = 0
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                rss_kb = int(line.split()[1])
    return threads, rss_kb / 1024


async def idle(host, port, n, pid):
    raise_nofile()
    base_threads, base_rss = proc_figures(pid)
    conns = []
    sem = asyncio.Semaphore(200)

    async def one():
        async with sem:
            r, w = await asyncio.open_connection(host, port)
            w.write(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            await r.readuntil(b'{"status":"ok"}')
            conns.append((r, w))

    t0 = time.time()
    results = await asyncio.gather(*[one() for _ in range(n)], return_exceptions=True)
    failed = sum(1 for x in results if isinstance(x, Exception))
    opened = time.time() - t0
    await asyncio.sleep(1)
    threads, rss = proc_figures(pid)
    lat, bad = [], 0
    for _ in range(50):
        ms, ok = await healthz(host, port)
        lat.append(ms)
        bad += 0 if ok else 1
        await asyncio.sleep(0.02)
    still = sum(1 for r, w in conns if not r.at_eof())
    for r, w in conns:
        w.close()
    lat.sort()
    print(json.dumps({"idle_connections": len(conns), "failed_to_open": failed, "open_seconds": round(opened, 1),
                      "still_open_after": still, "threads_before": base_threads, "threads": threads,
                      "rss_mb_before": round(base_rss, 1), "rss_mb": round(rss, 1),
                      "healthz_ms_p50": round(statistics.median(lat), 2), "healthz_ms_p99": round(lat[int(len(lat) * 0.99) - 1], 2),
                      "healthz_failed": bad}))


SEQ = re.compile(rb'^\{"seq":(\d+),"topic":"vehicles","type":"(\w+)"')


async def ws_client(host, port, key, seconds, out, start_evt):
    r, w = await asyncio.open_connection(host, port)
    k = base64.b64encode(os.urandom(16)).decode()
    w.write((f"GET /api/v1/stream?key={key}&topics=vehicles HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n"
             f"Connection: Upgrade\r\nSec-WebSocket-Key: {k}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = await r.readuntil(b"\r\n\r\n")
    if b" 101 " not in head.split(b"\r\n")[0]:
        out.append(None)
        return
    updates, gaps, last = 0, 0, None
    t_end = None
    try:
        while t_end is None or time.time() < t_end:
            if t_end is None and start_evt.is_set():  # frames before the common start are not counted
                t_end = time.time() + seconds
                updates, gaps = 0, 0
            h = await asyncio.wait_for(r.readexactly(2), timeout=5)
            n = h[1] & 0x7F
            if n == 126:
                n = int.from_bytes(await r.readexactly(2), "big")
            elif n == 127:
                n = int.from_bytes(await r.readexactly(8), "big")
            payload = await r.readexactly(n)
            op = h[0] & 0x0F
            if op == 9:  # ping: pong (masked, empty key)
                w.write(bytes([0x8A, 0x80 | len(payload)]) + b"\0\0\0\0" + payload)
                continue
            if op == 8:
                break
            m = SEQ.match(payload[:60])
            if not m:
                continue
            seq = int(m.group(1))
            if last is not None and seq != last + 1:
                gaps += seq - last - 1
            last = seq
            if m.group(2) == b"update":
                updates += 1
    except (asyncio.TimeoutError, asyncio.IncompleteReadError, ConnectionError):
        pass
    w.close()
    out.append((updates / seconds, gaps))


async def ws(host, port, n, seconds, key):
    raise_nofile()
    out = []
    start = asyncio.Event()
    tasks = []
    for i in range(n):
        tasks.append(asyncio.create_task(ws_client(host, port, key, seconds, out, start)))
        if i % 100 == 99:
            await asyncio.sleep(0.05)
    await asyncio.sleep(2)
    start.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    good = [x for x in out if x]
    rates = sorted(r for r, g in good)
    print(json.dumps({"ws_clients": n, "ws_connected": len(good), "ws_seconds": seconds,
                      "ws_rate_hz_median": round(statistics.median(rates), 2) if rates else 0,
                      "ws_rate_hz_min": round(rates[0], 2) if rates else 0,
                      "ws_seq_gaps": sum(g for r, g in good)}))


def main():
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return 0
    mode = sys.argv[1]
    if mode == "idle" and len(sys.argv) == 6:
        asyncio.run(idle(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])))
    elif mode == "ws" and len(sys.argv) == 7:
        asyncio.run(ws(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]), sys.argv[6]))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

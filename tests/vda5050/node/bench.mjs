// The VDA 5050 benchmark (not a test): agvd as master control of one agv-vehicle process per
// vehicle of a site (agvd --sim --vda5050), Mosquitto apart, a WMS sending missions to random
// stations. It prints figures taken outside agvd: from the broker (every order, state and
// visualization as a subscriber sees it) and from agvd's WebSocket stream, with the CPU of every
// process read from /proc.
//
//   node bench.mjs [--site FILE] [--missions N] [--rate R] [--settle S] [--timeout S] [--seed N]
//
// - orderToFirstMotionMs: an order published to an idle vehicle -> its first state with
//   driving=true (broker timestamps, both seen by the same subscriber);
// - stateToStreamMs: a state or visualization on the broker -> the first `vehicles` frame of the
//   stream that shows that vehicle at that position (matched to the millimetre; the stream ticks
//   at 10 Hz, so half its period is in the figure);
// - messagesPerS: state / visualization / all messages from the vehicles per second;
// - cpuPercent: each process's user+system time over the run (100 % = one core).
// The last line on stdout is the summary as JSON.
import fs from "node:fs";
import path from "node:path";
import { createRequire } from "node:module";
import { Broker, mqtt, startAgvd, until, sleep, repo } from "./harness.mjs";

const require = createRequire(import.meta.url);
const WebSocket = require("ws");

function args() {
  const o = { site: path.join(repo, "docker/scenarios/hall20.json"), missions: 40, rate: 12, settle: 10, timeout: 900, seed: 1 };
  const a = process.argv.slice(2);
  for (let i = 0; i < a.length; i++) {
    const k = a[i].replace(/^--/, "");
    if (k === "help" || k === "h") {
      console.log(fs.readFileSync(new URL(import.meta.url)).toString().split("\n").slice(0, 16).map((l) => l.replace(/^\/\/ ?/, "")).join("\n"));
      process.exit(0);
    }
    if (!(k in o) || i + 1 >= a.length) { console.error(`bench.mjs: unknown option or missing value: ${a[i]}`); process.exit(2); }
    o[k] = k === "site" ? path.resolve(a[++i]) : Number(a[++i]);
    if (k !== "site" && !(o[k] >= 0)) { console.error(`bench.mjs: --${k} must be a number >= 0`); process.exit(2); }
  }
  return o;
}

const now = () => performance.timeOrigin + performance.now();
const pct = (xs, p) => {
  if (!xs.length) return null;
  const s = [...xs].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.floor(p * (s.length - 1) + 0.5))];
};
const round = (x, d = 1) => (x === null ? null : Math.round(x * 10 ** d) / 10 ** d);
const poseKey = (x, y) => `${Math.round(x * 1000)},${Math.round(y * 1000)}`;

/// utime + stime of a process in seconds (0 once it is gone).
function cpuSeconds(pid) {
  try {
    const stat = fs.readFileSync(`/proc/${pid}/stat`, "utf8");
    const f = stat.slice(stat.lastIndexOf(")") + 2).split(" ");
    return (Number(f[11]) + Number(f[12])) / 100;  // fields 14 and 15, clock ticks of 10 ms
  } catch { return 0; }
}
function childrenOf(pid, name) {
  const out = [];
  for (const d of fs.readdirSync("/proc")) {
    if (!/^\d+$/.test(d)) continue;
    try {
      const stat = fs.readFileSync(`/proc/${d}/stat`, "utf8");
      const comm = stat.slice(stat.indexOf("(") + 1, stat.lastIndexOf(")"));
      const ppid = Number(stat.slice(stat.lastIndexOf(")") + 2).split(" ")[1]);
      if (ppid === pid && comm === name) out.push(Number(d));
    } catch { /* gone */ }
  }
  return out;
}

async function main() {
  const o = args();
  const site = JSON.parse(fs.readFileSync(o.site, "utf8"));
  const stations = site.stations.map((s) => s.name);
  const vehicles = site.vehicles.length;
  const broker = await new Broker().start();
  const agvd = await startAgvd(["--sim", "--vda5050", "--site", o.site, "--broker", broker.tcpUrl, "--seed", String(o.seed)]);
  const log = (m) => process.stderr.write(`bench: ${m}\n`);
  let ws;
  const sub = mqtt.connect(broker.url, { clientId: `bench-${process.pid}`, clean: true });
  const cleanup = async () => {
    if (ws) ws.terminate();
    await new Promise((r) => sub.end(true, {}, r));
    await agvd.close();
    await broker.close();
  };
  try {
    // What the broker carries, as a subscriber sees it.
    const firstSeen = new Map();   // serial -> Map(poseKey -> t it came there)
    const lastKey = new Map();     // serial -> its last poseKey on the broker
    const lastDriving = new Map(); // serial -> bool
    const pendingOrders = new Map(); // serial -> t of an order sent while it stood still
    const orderToMotion = [];
    const counts = { state: 0, visualization: 0, other: 0 };
    let counting = false;
    sub.on("message", (topic, payload) => {
      const t = now();
      const [, , , serial, leaf] = topic.split("/");
      let m;
      try { m = JSON.parse(payload.toString()); } catch { return; }
      if (counting) counts[leaf === "state" || leaf === "visualization" ? leaf : "other"] += 1;
      if (leaf === "order") {
        if (!lastDriving.get(serial) && !pendingOrders.has(serial)) pendingOrders.set(serial, t);
        return;
      }
      if (leaf !== "state" && leaf !== "visualization") return;
      const p = m.agvPosition;
      if (p && Number.isFinite(p.x) && Number.isFinite(p.y)) {
        let seen = firstSeen.get(serial);
        if (!seen) firstSeen.set(serial, (seen = new Map()));
        // When it came to this position (last time: a vehicle comes back to a station).
        const k = poseKey(p.x, p.y);
        if (lastKey.get(serial) !== k) {
          lastKey.set(serial, k);
          seen.delete(k);
          seen.set(k, t);
          if (seen.size > 5000) seen.delete(seen.keys().next().value);
        }
      }
      if (leaf === "state") {
        lastDriving.set(serial, m.driving === true);
        if (m.driving === true && pendingOrders.has(serial)) {
          orderToMotion.push(t - pendingOrders.get(serial));
          pendingOrders.delete(serial);
        }
      }
    });
    await new Promise((resolve, reject) => {
      sub.once("connect", () => sub.subscribe("uagv/#", { qos: 0 }, (e) => (e ? reject(e) : resolve())));
      sub.once("error", reject);
    });
    const list = (b) => (Array.isArray(b) ? b : b.items);
    const started = now();
    await until(async () => {
      const vs = list((await agvd.api("GET", "/api/v1/vehicles")).body);
      return vs.length === vehicles && vs.every((v) => v.state === "idle" && v.localization.localized);
    }, 180000, `${vehicles} agv-vehicle processes idle and localised`);
    log(`${vehicles} agv-vehicle processes idle and localised after ${round((now() - started) / 1000)} s`);

    // The stream: the first frame that shows a vehicle where the broker last put it.
    const streamLatency = [];
    const lastStreamPose = new Map();
    ws = new WebSocket(`${agvd.url.replace(/^http/, "ws")}/api/v1/stream?topics=vehicles&key=vda-test-key`);
    ws.on("message", (data, binary) => {
      if (binary) return;
      const t = now();
      let f;
      try { f = JSON.parse(data.toString()); } catch { return; }
      if (f.topic !== "vehicles" || !counting) return;
      const items = Array.isArray(f.data) ? f.data : (f.data?.items ?? f.data?.vehicles ?? []);
      for (const v of items) {
        if (!v.pose) continue;
        const k = poseKey(v.pose.x, v.pose.y);
        if (lastStreamPose.get(v.id) === k) continue;
        lastStreamPose.set(v.id, k);
        const t0 = firstSeen.get(v.id)?.get(k);
        if (t0 !== undefined) streamLatency.push(t - t0);
      }
    });
    await new Promise((resolve, reject) => { ws.once("open", resolve); ws.once("error", reject); });

    // The WMS: missions to random stations at `rate` per minute (a seeded generator).
    let rng = o.seed >>> 0 || 1;
    const random = () => { rng ^= rng << 13; rng >>>= 0; rng ^= rng >>> 17; rng ^= rng << 5; rng >>>= 0; return rng / 2 ** 32; };
    const procs = { agvd: [agvd.pid], mosquitto: [broker.proc.pid], "agv-vehicle": childrenOf(agvd.pid, "agv-vehicle") };
    const cpu0 = Object.fromEntries(Object.entries(procs).map(([k, ps]) => [k, ps.map(cpuSeconds)]));
    const t0 = now();
    counting = true;
    const ids = [];
    for (let i = 0; i < o.missions; i++) {
      const station = stations[Math.floor(random() * stations.length)];
      const r = await agvd.api("POST", "/api/v1/missions", { station });
      if (r.status !== 201 && r.status !== 202 && r.status !== 200) throw new Error(`mission ${i}: ${r.status} ${JSON.stringify(r.body)}`);
      ids.push(r.body.id);
      if (i + 1 < o.missions) await sleep(60000 / Math.max(o.rate, 0.001));
    }
    log(`${ids.length} missions sent in ${round((now() - t0) / 1000)} s`);
    const ended = new Map();
    const deadline = now() + o.timeout * 1000;
    let lastReport = 0;
    while (ended.size < ids.length && now() < deadline) {
      for (const id of ids) {
        if (ended.has(id)) continue;
        const m = (await agvd.api("GET", `/api/v1/missions/${id}`)).body;
        if (["completed", "failed", "cancelled"].includes(m.state)) ended.set(id, m);
      }
      if (now() - lastReport > 15000) { log(`${ended.size}/${ids.length} missions ended`); lastReport = now(); }
      await sleep(1000);
    }
    const wall = (now() - t0) / 1000;
    counting = false;
    const cpu = {};
    for (const [k, ps] of Object.entries(procs)) {
      const each = ps.map((p, i) => round((100 * (cpuSeconds(p) - cpu0[k][i])) / wall));
      cpu[k] = ps.length === 1 ? each[0] : { median: pct(each, 0.5), max: Math.max(...each), sum: round(each.reduce((a, b) => a + b, 0)), each };
    }
    const states = [...ended.values()].map((m) => m.state);
    const failures = {};
    for (const m of ended.values()) {
      if (m.state !== "completed") failures[m.failureReason ?? m.state] = (failures[m.failureReason ?? m.state] ?? 0) + 1;
    }
    const summary = {
      benchmark: "vda5050", site: path.relative(repo, o.site), vehicles, processes: { agvVehicle: procs["agv-vehicle"].length },
      missions: { sent: ids.length, completed: states.filter((s) => s === "completed").length, failed: states.filter((s) => s === "failed").length,
                  cancelled: states.filter((s) => s === "cancelled").length, unfinished: ids.length - ended.size },
      failureReasons: failures,
      wallS: round(wall),
      orderToFirstMotionMs: { samples: orderToMotion.length, p50: round(pct(orderToMotion, 0.5)), p99: round(pct(orderToMotion, 0.99)) },
      stateToStreamMs: { samples: streamLatency.length, p50: round(pct(streamLatency, 0.5)), p99: round(pct(streamLatency, 0.99)) },
      messagesPerS: { state: round(counts.state / wall), visualization: round(counts.visualization / wall),
                      all: round((counts.state + counts.visualization + counts.other) / wall) },
      cpuPercent: cpu,
      cores: (await import("node:os")).cpus().length,
    };
    console.log(JSON.stringify(summary));
    await cleanup();
    process.exit(summary.missions.completed === summary.missions.sent ? 0 : 1);
  } catch (e) {
    console.error("bench:", e.message);
    console.error("agvd:", agvd.log.slice(-3000));
    await cleanup();
    process.exit(2);
  }
}

main();

// What the VDA 5050 tests share: a Mosquitto of their own on a free loopback port (temporary
// config, no persistence), a sniffer on uagv/# that validates every message against the 2.0.0
// JSON schemas (ajv, draft 2020-12), and agv-vehicle processes.
import { spawn } from "node:child_process";
import fs from "node:fs";
import net from "node:net";
import os from "node:os";
import path from "node:path";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
export const mqtt = require("mqtt");
export const vda = require("vda-5050-lib");
const Ajv2020 = require("ajv/dist/2020").default;
const addFormats = require("ajv-formats").default;

const here = path.dirname(new URL(import.meta.url).pathname);
export const repo = path.resolve(here, "../../..");
export const schemas = process.env.AGV_VDA5050_SCHEMAS ?? path.resolve(repo, "../shared/data/vda5050-2.0.0/json_schemas");
export const agvVehicle = process.env.AGV_VEHICLE ?? path.join(repo, "build/bin/agv-vehicle");

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/// Resolves with f()'s first truthy value, polling; rejects after `ms` with `what`.
export async function until(f, ms, what) {
  const end = Date.now() + ms;
  for (;;) {
    const v = await f();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out after ${ms} ms: ${what}`);
    await sleep(50);
  }
}

function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.listen(0, "127.0.0.1", () => {
      const { port } = s.address();
      s.close(() => resolve(port));
    });
    s.on("error", reject);
  });
}

function accepting(port) {
  return new Promise((resolve) => {
    const c = net.connect(port, "127.0.0.1");
    c.on("connect", () => { c.destroy(); resolve(true); });
    c.on("error", () => resolve(false));
  });
}

export class Broker {
  async start() {
    this.port ??= await freePort();
    this.dir ??= fs.mkdtempSync(path.join(os.tmpdir(), "agv-vda-mosquitto-"));
    const conf = path.join(this.dir, "mosquitto.conf");
    fs.writeFileSync(conf, `listener ${this.port} 127.0.0.1\nallow_anonymous true\npersistence false\nlog_dest stderr\nlog_type error\n`);
    this.proc = spawn("/usr/sbin/mosquitto", ["-c", conf], { stdio: ["ignore", "ignore", "inherit"] });
    await until(() => accepting(this.port), 10000, "mosquitto listening");
    return this;
  }
  get url() { return `mqtt://127.0.0.1:${this.port}`; }
  get tcpUrl() { return `tcp://127.0.0.1:${this.port}`; }
  async stop() {
    if (!this.proc) return;
    const p = this.proc;
    this.proc = undefined;
    const gone = new Promise((r) => p.once("exit", r));
    p.kill("SIGTERM");
    await gone;
  }
  async close() {
    await this.stop();
    fs.rmSync(this.dir, { recursive: true, force: true });
  }
}

/// The official schemas, compiled once (strict off: they carry a "subtopic" keyword of their own).
export function validators() {
  const ajv = new Ajv2020({ strict: false, allErrors: true, allowUnionTypes: true });
  addFormats(ajv);
  const load = (f) => ajv.compile(JSON.parse(fs.readFileSync(path.join(schemas, f), "utf8")));
  return {
    order: load("order.schema"),
    instantActions: load("instantActions.schema"),
    state: load("state.schema"),
    visualization: load("visualization.schema"),
    connection: load("connection.schema"),
    factsheet: load("factsheet.json"),
  };
}

/// Every message on uagv/# with its QoS and retain flag (MQTT 5, retain as published), each
/// published by `serials` validated against its topic's schema.
export class Sniffer {
  /// `serials`: vehicles whose messages are checked; `masterTo`: vehicles whose orders and
  /// instant actions (from the master under test) are checked.
  constructor(broker, serials, masterTo = []) {
    this.broker = broker;
    this.serials = new Set(serials);
    this.masterTo = new Set(masterTo);
    this.validate = validators();
    this.messages = [];
    this.invalid = [];
  }
  async start() {
    this.client = mqtt.connect(this.broker.url, { protocolVersion: 5, clientId: `sniffer-${process.pid}-${Date.now()}`, clean: true, reconnectPeriod: 200 });
    this.client.on("message", (topic, payload, packet) => {
      const [, , , serial, leaf] = topic.split("/");
      let obj;
      try { obj = JSON.parse(payload.toString()); } catch { obj = undefined; }
      const m = { t: Date.now(), topic, serial, leaf, qos: packet.qos, retain: packet.retain, obj, raw: payload.toString() };
      this.messages.push(m);
      const fromVehicle = ["state", "visualization", "connection", "factsheet"].includes(leaf);
      const fromMaster = ["order", "instantActions"].includes(leaf);
      if ((this.serials.has(serial) && fromVehicle) || (this.masterTo.has(serial) && fromMaster)) {
        const v = this.validate[leaf];
        if (obj === undefined || !v(obj)) this.invalid.push({ topic, errors: v.errors, raw: m.raw.slice(0, 400) });
      }
    });
    await new Promise((resolve, reject) => {
      this.client.once("connect", () => this.client.subscribe("uagv/#", { qos: 2, rap: true }, (e) => (e ? reject(e) : resolve())));
      this.client.once("error", reject);
    });
    return this;
  }
  of(serial, leaf) { return this.messages.filter((m) => m.serial === serial && m.leaf === leaf); }
  lastState(serial) { const s = this.of(serial, "state"); return s.length ? s[s.length - 1].obj : undefined; }
  /// A raw message from a master control we write by hand (malformed ones too).
  publish(topic, payload) {
    return new Promise((resolve, reject) => this.client.publish(topic, payload, { qos: 0 }, (e) => (e ? reject(e) : resolve())));
  }
  async stop() { await new Promise((r) => this.client.end(true, {}, r)); }
}

/// An agv-vehicle process; its stderr is kept (and shown when a test fails).
export function startVehicle(broker, args) {
  const p = spawn(agvVehicle, ["--broker", broker.tcpUrl, ...args], { stdio: ["ignore", "ignore", "pipe"] });
  p.log = "";
  p.stderr.on("data", (d) => { p.log += d.toString(); });
  p.exited = new Promise((r) => p.once("exit", (code, signal) => r({ code, signal })));
  return p;
}

export async function stopVehicle(p, signal = "SIGTERM") {
  if (p.exitCode !== null || p.signalCode !== null) return p.exited;
  p.kill(signal);
  return p.exited;
}

/// A process of ours (node script or program), its output kept.
export function startProcess(cmd, args, env = {}) {
  const p = spawn(cmd, args, { stdio: ["ignore", "pipe", "pipe"], env: { ...process.env, ...env } });
  p.log = "";
  p.stdout.on("data", (d) => { p.log += d.toString(); });
  p.stderr.on("data", (d) => { p.log += d.toString(); });
  p.exited = new Promise((r) => p.once("exit", (code, signal) => r({ code, signal })));
  return p;
}

export const agvd = process.env.AGVD ?? path.join(repo, "build/bin/agvd");

/// agvd on a free port with its own data directory; resolves once it serves, with `api(method,
/// path, body)` for its REST API (admin key).
export async function startAgvd(args) {
  const data = fs.mkdtempSync(path.join(os.tmpdir(), "agvd-vda-"));
  const p = startProcess(agvd, ["--port", "0", "--data-dir", data, ...args], { AGV_ADMIN_KEY: "vda-test-key" });
  const url = await until(() => /serving (http:\/\/[^/ ]+)\//.exec(p.log)?.[1], 60000, "agvd serving");
  p.url = url;
  p.data = data;
  p.api = async (method, route, body) => {
    const r = await fetch(url + route, {
      method, headers: { authorization: "Bearer vda-test-key", "content-type": "application/json" },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    const text = await r.text();
    return { status: r.status, body: text.startsWith("{") || text.startsWith("[") ? JSON.parse(text) : text };
  };
  p.close = async () => {
    if (p.exitCode === null && p.signalCode === null) { p.kill("SIGTERM"); await p.exited; }
    fs.rmSync(data, { recursive: true, force: true });
  };
  return p;
}

/// Waits for mission `id` to end; resolves with it (events included).
export async function missionEnd(agvdProc, id, ms) {
  return until(async () => {
    const r = await agvdProc.api("GET", `/api/v1/missions/${id}`);
    return ["completed", "failed", "cancelled"].includes(r.body.state) && r.body;
  }, ms, `mission ${id} to end`);
}

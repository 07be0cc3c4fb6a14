// agvd as VDA 5050 master control. Its vehicles are vda-5050-lib 1.4.0's virtual AGVs (an
// implementation we did not write), each in a process of its own, registered in a site file as
// "interface": "vda5050"; then agv-vehicle processes under agvd --sim --vda5050. Faults: the
// broker stopped and started during a mission (it pauses and resumes), a vehicle process killed
// (its last will: offline, the mission paused and queued again for another), garbage on the
// vehicles' topics (refused, counted). Every order and instant action agvd sends is validated
// against the 2.0.0 schemas, as is every message the agv-vehicle processes send.
import { test } from "node:test";
import assert from "node:assert/strict";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { Broker, Sniffer, startAgvd, startProcess, missionEnd, until, sleep, repo } from "./harness.mjs";

const here = path.dirname(new URL(import.meta.url).pathname);

/// The shipped warehouse as a real site of VDA 5050 vehicles (its map, its stations).
function siteFile(vehicles) {
  const w = JSON.parse(fs.readFileSync(path.join(repo, "docker/scenarios/warehouse.json"), "utf8"));
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), "agv-vda-site-"));
  const file = path.join(dir, "libsite.json");
  fs.writeFileSync(file, JSON.stringify({
    description: "the warehouse, its vehicles vda-5050-lib virtual AGVs",
    map: path.join(repo, "docker/scenarios", w.map), resolution: w.resolution, stations: w.stations,
    vehicles: vehicles.map((v) => ({ name: v.serial, interface: "vda5050", manufacturer: "vdalib", serialNumber: v.serial, start: [v.x, v.y, 0] })),
  }));
  return { file, dir };
}

function virtualAgv(broker, serial, x, y) {
  return startProcess(process.execPath, [path.join(here, "virtual_agv.mjs"), broker.url, "vdalib", serial, "libsite", String(x), String(y), "0", "2"]);
}

const metric = async (agvd, name) => {
  const text = (await agvd.api("GET", "/metrics")).body;
  const line = text.split("\n").find((l) => l.startsWith(name + " "));
  return line ? Number(line.split(" ")[1]) : NaN;
};

test("agvd drives vda-5050-lib's virtual AGVs: missions, a broker restart, a killed vehicle, garbage", { timeout: 300000 }, async (t) => {
  const broker = await new Broker().start();
  const sniffer = await new Sniffer(broker, [], ["v1", "v2"]).start();
  const site = siteFile([{ serial: "v1", x: 2.0, y: 4.8 }, { serial: "v2", x: 2.0, y: 8.4 }]);
  const v1 = virtualAgv(broker, "v1", 2.0, 4.8), v2 = virtualAgv(broker, "v2", 2.0, 8.4);
  let agvd;
  t.after(async () => {
    for (const p of [v1, v2]) if (p.exitCode === null && p.signalCode === null) p.kill("SIGKILL");
    if (agvd) await agvd.close();
    await sniffer.stop();
    await broker.close();
    fs.rmSync(site.dir, { recursive: true, force: true });
  });
  try {
    await until(() => v1.log.includes("ready") && v2.log.includes("ready"), 20000, "virtual AGVs up");
    agvd = await startAgvd(["--config", site.file, "--broker", broker.tcpUrl, "--vda5050-timeout", "2", "--reassign-offline", "8"]);
    const vehicles = async () => (await agvd.api("GET", "/api/v1/vehicles")).body;
    const list = (b) => (Array.isArray(b) ? b : b.items);
    await until(async () => list(await vehicles()).every((v) => v.state === "idle"), 20000, "both vehicles idle (their state requested)");
    const pose = list(await vehicles()).find((v) => v.id === "v1").pose;
    assert.ok(Math.hypot(pose.x - 2.0, pose.y - 4.8) < 0.1, `v1 where its adapter put it: ${JSON.stringify(pose)}`);

    // Missions to stations, the fleet choosing the vehicle: each completed.
    for (const station of ["A-east", "B-east"]) {
      const m = (await agvd.api("POST", "/api/v1/missions", { station })).body;
      const end = await missionEnd(agvd, m.id, 60000);
      assert.equal(end.state, "completed", `${station}: ${JSON.stringify(end.events)}`);
    }
    assert.ok(await metric(agvd, "agvd_vda5050_orders_sent_total") >= 2);
    assert.ok(await metric(agvd, "agvd_vda5050_order_updates_sent_total") >= 1, "the base extended by order updates as traffic claimed the way");
    // A new order releases no more than traffic control has claimed for it: never the whole way
    // of a mission at once (it was, when the order went out before traffic's next round).
    const firsts = ["v1", "v2"].flatMap((sn) => sniffer.of(sn, "order")).map((m) => m.obj).filter((o) => o.orderUpdateId === 0);
    assert.ok(firsts.length >= 2, `the missions' first orders seen: ${firsts.length}`);
    for (const o of firsts) {
      const released = o.nodes.filter((n) => n.released).length;
      assert.ok(o.nodes.length <= 2 || released < o.nodes.length, `${o.orderId}: ${released} of ${o.nodes.length} nodes released at once`);
    }

    // The broker stopped for a while during a mission: paused (offline), resumed, completed.
    const far = (await agvd.api("POST", "/api/v1/missions", { station: "A-west" })).body;
    await until(async () => (await agvd.api("GET", `/api/v1/missions/${far.id}`)).body.state === "active", 10000, "far mission active");
    await sleep(1000);
    await broker.stop();
    await sleep(4000);
    await broker.start();
    const farEnd = await missionEnd(agvd, far.id, 90000);
    assert.equal(farEnd.state, "completed", JSON.stringify(farEnd.events));
    assert.ok(farEnd.events.some((e) => e.state === "paused"), `paused while the broker was away: ${JSON.stringify(farEnd.events)}`);

    // Garbage on a vehicle's state topic: refused and counted; agvd answers on.
    const before = await metric(agvd, "agvd_vda5050_invalid_messages_total");
    await sniffer.publish("uagv/v2/vdalib/v1/state", "{garbage");
    await sniffer.publish("uagv/v2/vdalib/v1/state", JSON.stringify({ headerId: 1, orderId: 7 }));
    await sniffer.publish("uagv/v2/vdalib/v1/connection", JSON.stringify({ connectionState: "MAYBE" }));
    await until(async () => (await metric(agvd, "agvd_vda5050_invalid_messages_total")) >= before + 3, 5000, "garbage counted");
    assert.equal((await agvd.api("GET", "/healthz")).status, 200);

    // A vehicle process killed mid-mission: its will says CONNECTIONBROKEN, the mission pauses
    // and, after --reassign-offline, goes to the other vehicle, which completes it.
    const victim = (await agvd.api("POST", "/api/v1/missions", { station: "dock-east", vehicleId: undefined })).body;
    const owner = await until(async () => {
      const m = (await agvd.api("GET", `/api/v1/missions/${victim.id}`)).body;
      return m.state === "active" && m.vehicleId;
    }, 15000, "victim mission active");
    (owner === "v1" ? v1 : v2).kill("SIGKILL");
    const victimEnd = await missionEnd(agvd, victim.id, 90000);
    assert.equal(victimEnd.state, "completed", JSON.stringify(victimEnd.events));
    assert.notEqual(victimEnd.vehicleId, owner, "completed by the other vehicle");
    assert.ok(victimEnd.events.some((e) => /offline for 8 s: queued again/.test(e.reason)), JSON.stringify(victimEnd.events));
    const dead = list(await vehicles()).find((v) => v.id === owner);
    assert.equal(dead.state, "offline");

    assert.deepEqual(sniffer.invalid, [], "agvd's orders and instant actions against the 2.0.0 schemas");
  } catch (e) {
    console.error("agvd:", agvd?.log.slice(-4000));
    if (agvd) console.error("vehicles:", JSON.stringify((await agvd.api("GET", "/api/v1/vehicles")).body).slice(0, 3000));
    for (const sn of ["v1", "v2"]) {
      const st = sniffer.of(sn, "state").slice(-2).map((m) => m.raw.slice(0, 900));
      const ia = sniffer.of(sn, "instantActions").slice(-3).map((m) => m.raw.slice(0, 300));
      const od = sniffer.of(sn, "order").slice(-2).map((m) => m.raw.slice(0, 600));
      console.error(sn, "states:", st, "instant:", ia, "orders:", od);
    }
    throw e;
  }
});

test("agvd --sim --vda5050: three agv-vehicle processes, agvd and Mosquitto apart, missions completed", { timeout: 400000 }, async (t) => {
  const agvd = await startAgvd(["--sim", "--vda5050"]);
  let sniffer;
  t.after(async () => {
    await agvd.close();
    if (sniffer) await sniffer.stop();
  });
  try {
    const brokerUrl = /mosquitto for the VDA 5050 vehicles on tcp:\/\/127\.0\.0\.1:(\d+)/.exec(agvd.log);
    assert.ok(brokerUrl, "agvd started a Mosquitto of its own");
    const port = Number(brokerUrl[1]);
    sniffer = await new Sniffer({ url: `mqtt://127.0.0.1:${port}` }, ["agv-1", "agv-2", "agv-3"], ["agv-1", "agv-2", "agv-3"]).start();
    const list = (b) => (Array.isArray(b) ? b : b.items);
    await until(async () => {
      const vs = list((await agvd.api("GET", "/api/v1/vehicles")).body);
      return vs.length === 3 && vs.every((v) => v.state === "idle" && v.localization.localized);
    }, 60000, "three agv-vehicle processes idle and localised");
    const ids = [];
    for (const [vehicleId, station] of [["agv-1", "cross-west"], ["agv-2", "B-east"], ["agv-3", "dock-east"]]) {
      ids.push((await agvd.api("POST", "/api/v1/missions", { station, vehicleId })).body.id);
    }
    const ends = [];
    for (const id of ids) ends.push(await missionEnd(agvd, id, 240000));
    for (const e of ends) assert.equal(e.state, "completed", JSON.stringify(e.events));
    assert.equal(new Set(ends.map((e) => e.vehicleId)).size, 3, "one mission per vehicle");
    // Into the aisle where the site's hidden pallet stands (9.0-9.6 x 4.1-5.5), which agvd's map
    // does not show: the vehicle drives as far as it can along the order, says which node it
    // could not reach (nodeSkipped), and agvd plans round it; the mission completes. (It stood in
    // the cross aisle for good: its goal a few nodes ahead lay in the pallet, every node before
    // it was given up, and the next way led into the pallet again.)
    for (const station of ["dock-west", "A-east"]) {
      const m = (await agvd.api("POST", "/api/v1/missions", { station, vehicleId: "agv-3" })).body;
      const end = await missionEnd(agvd, m.id, 180000);
      assert.equal(end.state, "completed", `agv-3 to ${station}: ${JSON.stringify(end.events)}`);
    }
    const learned = /agvd_vda5050_obstacles_learned_total (\d+)/.exec((await agvd.api("GET", "/metrics")).body);
    assert.ok(learned && Number(learned[1]) >= 1, `the pallet learned from a nodeSkipped: ${learned && learned[0]}`);
    const metrics = (await agvd.api("GET", "/metrics")).body;
    assert.match(metrics, /agvd_vda5050_broker_connected 1/);
    assert.deepEqual(sniffer.invalid, [], "every message of agvd and the agv-vehicle processes against the 2.0.0 schemas");
    t.diagnostic(`messages on the broker while the missions ran: ${sniffer.messages.length}`);
  } catch (e) {
    console.error("agvd:", agvd.log.slice(-4000));
    throw e;
  }
});

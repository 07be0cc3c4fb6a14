// agv-vehicle as a VDA 5050 AGV, driven by the master controller of vda-5050-lib 1.4.0 (an
// implementation we did not write) through a real Mosquitto: an order of three nodes, an order
// update, a pause and a cancel, with the states the specification prescribes; then what a
// hostile or confused master sends (malformed JSON, a wrong schema, a stale orderUpdateId,
// unknown maps), and the last will when the process is killed. Every message agv-vehicle
// publishes is validated against the 2.0.0 JSON schemas.
import { test } from "node:test";
import assert from "node:assert/strict";
import { Broker, Sniffer, startVehicle, stopVehicle, until, sleep, vda } from "./harness.mjs";

const { MasterController, Topic } = vda;
const agvId = { manufacturer: "agvd", serialNumber: "agv-1" };
const node = (id, seq, x, y, released = true) => ({ nodeId: id, sequenceId: seq, released, nodePosition: { x, y, mapId: "warehouse" }, actions: [] });
const edge = (id, seq, a, b, released = true) => ({ edgeId: id, sequenceId: seq, startNodeId: a, endNodeId: b, released, actions: [] });
const header = (n) => ({ headerId: n, timestamp: new Date().toISOString(), version: "2.0.0", manufacturer: "agvd", serialNumber: "agv-1" });

test("agv-vehicle --sim speaks VDA 5050 2.0.0 with vda-5050-lib's master controller", { timeout: 240000 }, async (t) => {
  const broker = await new Broker().start();
  const sniffer = await new Sniffer(broker, ["agv-1"]).start();
  const proc = startVehicle(broker, ["--sim", "--manufacturer", "agvd", "--serial", "agv-1"]);
  const master = new MasterController({ interfaceName: "uagv", transport: { brokerUrl: broker.url }, vdaVersion: "2.0.0" },
                                      { targetAgvs: { manufacturer: "agvd" } });
  t.after(async () => {
    await master.stop().catch(() => {});
    await stopVehicle(proc, "SIGKILL");
    await sniffer.stop();
    await broker.close();
  });
  try {
    await master.start();
    const connection = [];
    master.trackAgvs((id, state) => connection.push(`${id.serialNumber}:${state}`));
    const states = [];
    await master.subscribe(Topic.State, agvId, (s) => states.push(s));

    // Connection ONLINE (retained, QoS 1), the factsheet (retained), a state with its position.
    await until(() => connection.includes("agv-1:ONLINE"), 30000, "agv-1 ONLINE");
    // The sniffer is a client of its own: the broker hands it the message in its own time.
    const connectionAtSniffer = (state) =>
      until(() => sniffer.of("agv-1", "connection").find((m) => m.obj?.connectionState === state), 10000, `${state} at the sniffer`);
    const online = await connectionAtSniffer("ONLINE");
    assert.equal(online.retain, true, "connection is retained");
    assert.equal(online.qos, 1, "connection goes with QoS 1");
    await until(() => sniffer.of("agv-1", "factsheet").length > 0, 10000, "a factsheet");
    const start = await until(() => sniffer.lastState("agv-1")?.agvPosition?.positionInitialized && sniffer.lastState("agv-1"), 30000, "a localised state");
    assert.equal(start.agvPosition.mapId, "warehouse");
    assert.ok(Math.hypot(start.agvPosition.x - 2.0, start.agvPosition.y - 4.8) < 0.3, `agv-1 at its start pose: ${JSON.stringify(start.agvPosition)}`);

    // An order of three nodes: the first where it stands (passed at once), two to drive to.
    const traversed = [];
    let processed;
    const handlers = (tag) => ({
      onOrderProcessed: (withError, byCancelation, active) => { processed = { tag, withError, byCancelation, active }; },
      onNodeTraversed: (n) => traversed.push(n.nodeId),
    });
    const sentAt = Date.now();
    await master.assignOrder(agvId, {
      orderId: "o-1", orderUpdateId: 0,
      nodes: [node("n1", 0, 2.0, 4.8), node("n2", 2, 5.0, 4.8), node("n3", 4, 7.2, 6.6)],
      edges: [edge("e12", 1, "n1", "n2"), edge("e23", 3, "n2", "n3")],
    }, handlers("o-1/0"));
    await until(() => states.some((s) => s.orderId === "o-1" && s.driving), 15000, "driving on the order");
    const firstMotion = states.find((s) => s.orderId === "o-1" && s.driving);
    t.diagnostic(`order to first motion (state driving:true): ${new Date(firstMotion.timestamp) - sentAt} ms`);
    const accepted = states.find((s) => s.orderId === "o-1");
    assert.equal(accepted.lastNodeId, "n1", "the first node, where it stands, is passed at once");
    assert.deepEqual(accepted.nodeStates.map((n) => n.nodeId), ["n2", "n3"]);
    assert.deepEqual(accepted.edgeStates.map((e) => e.edgeId), ["e12", "e23"]);
    await until(() => traversed.includes("n2"), 40000, "n2 traversed");
    const atN2 = states.find((s) => s.lastNodeId === "n2");
    assert.deepEqual(atN2.nodeStates.map((n) => n.nodeId), ["n3"], "passing n2 removes it and the edge to it");
    assert.deepEqual(atN2.edgeStates.map((e) => e.edgeId), ["e23"]);
    assert.ok(Math.hypot(atN2.agvPosition.x - 5.0, atN2.agvPosition.y - 4.8) < 0.5, `near n2 when it is passed: ${JSON.stringify(atN2.agvPosition)}`);

    // An update: the same order, the next orderUpdateId, from the last base node on.
    await master.assignOrder(agvId, {
      orderId: "o-1", orderUpdateId: 1,
      nodes: [node("n3", 4, 7.2, 6.6), node("n4", 6, 7.2, 8.4), node("n5", 8, 14.0, 8.4)],
      edges: [edge("e34", 5, "n3", "n4"), edge("e45", 7, "n4", "n5")],
    }, handlers("o-1/1"));
    await until(() => states.some((s) => s.orderUpdateId === 1), 10000, "the update taken");
    const updated = states.find((s) => s.orderUpdateId === 1);
    assert.deepEqual(updated.nodeStates.map((n) => n.nodeId).filter((id) => id !== "n3"), ["n4", "n5"]);
    await until(() => traversed.includes("n4"), 60000, "n4 traversed");

    // A pause on the way to n5: it stands, paused, and the order waits; stopPause drives on.
    const instant = (type) => master.initiateInstantActions(agvId, { instantActions: [{ actionId: `ia-${type}-${Date.now()}`, actionType: type, blockingType: "HARD" }] }, {
      onActionStateChanged: () => {}, onActionError: () => {},
    });
    await instant("startPause");
    const paused = await until(() => states.find((s) => s.paused && !s.driving && s.actionStates.some((a) => a.actionType === "startPause" && a.actionStatus === "FINISHED")), 10000, "paused and standing");
    await sleep(1500);
    const still = sniffer.lastState("agv-1");
    assert.ok(Math.hypot(still.agvPosition.x - paused.agvPosition.x, still.agvPosition.y - paused.agvPosition.y) < 0.05, "it does not move while paused");
    assert.deepEqual(still.nodeStates.map((n) => n.nodeId), ["n5"], "the order is kept while paused");
    await instant("stopPause");
    await until(() => sniffer.lastState("agv-1").driving && !sniffer.lastState("agv-1").paused, 10000, "driving again");

    // cancelOrder: it stops, nodeStates and edgeStates go, the orderId stays, cancelOrder FINISHED.
    await instant("cancelOrder");
    await until(() => processed?.byCancelation, 15000, "the order processed by cancelation");
    const cancelled = await until(() => states.find((s) => s.actionStates.some((a) => a.actionType === "cancelOrder" && a.actionStatus === "FINISHED")), 15000, "cancelOrder FINISHED");
    assert.equal(cancelled.nodeStates.length, 0);
    assert.equal(cancelled.edgeStates.length, 0);
    assert.equal(cancelled.orderId, "o-1");
    assert.equal(cancelled.driving, false);
    // A second cancel: nothing to cancel.
    await instant("cancelOrder");
    await until(() => sniffer.lastState("agv-1").errors.some((e) => e.errorType === "noOrderToCancel"), 5000, "noOrderToCancel");

    // What a hostile or confused master sends: each refused with an error in the state, none
    // taken, the vehicle answering on.
    const orderTopic = "uagv/v2/agvd/agv-1/order";
    const errorOf = (type) => until(() => sniffer.lastState("agv-1").errors.find((e) => e.errorType === type), 5000, type);
    await sniffer.publish(orderTopic, "{not json");
    assert.match((await errorOf("validationError")).errorDescription, /not valid JSON/);
    await sniffer.publish(orderTopic, JSON.stringify({ ...header(90), orderId: "o-2", orderUpdateId: 0, nodes: "n1" }));
    await until(() => sniffer.lastState("agv-1").errors.some((e) => e.errorType === "validationError" && /nodes: expected an array/.test(e.errorDescription)), 5000, "nodes refused");
    await sniffer.publish(orderTopic, JSON.stringify({ ...header(91), orderId: "o-1", orderUpdateId: 0, nodes: [node("n9", 0, 7, 7)], edges: [] }));
    const stale = await errorOf("orderUpdateError");
    assert.ok(stale.errorReferences.some((r) => r.referenceKey === "orderUpdateId" && r.referenceValue === "0"), JSON.stringify(stale));
    await sniffer.publish(orderTopic, JSON.stringify({ ...header(92), orderId: "o-3", orderUpdateId: 0, nodes: [{ ...node("m1", 0, 7, 7), nodePosition: { x: 7, y: 7, mapId: "elsewhere" } }], edges: [] }));
    assert.match((await errorOf("orderError")).errorDescription, /map 'elsewhere'/);
    await sniffer.publish("uagv/v2/agvd/agv-1/instantActions", JSON.stringify({ ...header(93), instantActions: [{ actionId: "x", actionType: "selfDestruct", blockingType: "NONE" }] }));
    await errorOf("instantActionError");
    const after = sniffer.lastState("agv-1");
    assert.equal(after.orderId, "o-1", "no refused order was taken");

    // A fresh order is taken after all that (and clears the order errors).
    const here = after.agvPosition;
    await master.assignOrder(agvId, { orderId: "o-4", orderUpdateId: 0, nodes: [node("h1", 0, here.x, here.y)], edges: [] }, handlers("o-4"));
    await until(() => processed?.tag === "o-4" && !processed.withError, 10000, "o-4 processed");

    // Killed: the broker publishes the last will, retained.
    await stopVehicle(proc, "SIGKILL");
    await until(() => connection.includes("agv-1:CONNECTIONBROKEN"), 10000, "CONNECTIONBROKEN");
    const will = await connectionAtSniffer("CONNECTIONBROKEN");
    assert.equal(will.retain, true);

    // Every message it published is valid against the 2.0.0 schemas, and state came at least
    // once a second while it drove.
    assert.deepEqual(sniffer.invalid, [], "schema violations");
    const vis = sniffer.of("agv-1", "visualization");
    const visSpan = (vis[vis.length - 1].t - vis[0].t) / 1000;
    t.diagnostic(`visualization: ${vis.length} messages over ${visSpan.toFixed(1)} s (${(vis.length / visSpan).toFixed(1)} Hz); states: ${sniffer.of("agv-1", "state").length}`);
    assert.ok(vis.length / visSpan > 7, "visualization at about 10 Hz");
    // After every state that says it drives, the next comes within about a second.
    const all = sniffer.of("agv-1", "state");
    let gap = 0;
    for (let i = 1; i < all.length; ++i) if (all[i - 1].obj.driving) gap = Math.max(gap, all[i].t - all[i - 1].t);
    assert.ok(gap < 1500, `state every second while driving (largest gap ${gap} ms)`);
  } catch (e) {
    console.error(proc.log.slice(-3000));
    throw e;
  }
});

test("agv-vehicle keeps to the order's route, not its own shortest way to the last node", { timeout: 240000 }, async (t) => {
  // agv-3 from the dock at (6.0, 1.2) to (12.0, 1.2) by a detour the master chose (up the west
  // cross aisle, along aisle B, down the east cross aisle): a vehicle that drives to the last
  // node on its own shortest way goes straight along the dock, up to 7 m from the cells traffic
  // control holds for it.
  const broker = await new Broker().start();
  const sniffer = await new Sniffer(broker, ["agv-3"]).start();
  const proc = startVehicle(broker, ["--sim", "--vehicle", "agv-3", "--manufacturer", "agvd", "--serial", "agv-3"]);
  t.after(async () => {
    await stopVehicle(proc, "SIGKILL");
    await sniffer.stop();
    await broker.close();
  });
  try {
    await until(() => sniffer.lastState("agv-3")?.agvPosition?.positionInitialized, 30000, "agv-3 localised");
    // Nodes about 1 m apart along the corners, as agvd's master places them.
    const corners = [[6.0, 1.2], [7.2, 1.8], [7.2, 8.4], [14.4, 8.4], [14.4, 1.8], [13.2, 1.2], [12.0, 1.2]];
    const route = [corners[0]];
    for (let i = 1; i < corners.length; ++i) {
      const [ax, ay] = corners[i - 1], [bx, by] = corners[i];
      const k = Math.max(1, Math.round(Math.hypot(bx - ax, by - ay)));
      for (let j = 1; j <= k; ++j) route.push([ax + ((bx - ax) * j) / k, ay + ((by - ay) * j) / k]);
    }
    const nodes = route.map(([x, y], i) => ({ nodeId: `r${i}`, sequenceId: 2 * i, released: true, actions: [],
                                              nodePosition: { x, y, mapId: "warehouse", ...(i + 1 === route.length ? { theta: 0 } : {}) } }));
    const edges = route.slice(1).map((_, i) => ({ edgeId: `r${i}-${i + 1}`, sequenceId: 2 * i + 1, startNodeId: `r${i}`,
                                                   endNodeId: `r${i + 1}`, released: true, actions: [] }));
    const h = { headerId: 1, timestamp: new Date().toISOString(), version: "2.0.0", manufacturer: "agvd", serialNumber: "agv-3" };
    const from = sniffer.messages.length;
    await sniffer.publish("uagv/v2/agvd/agv-3/order", JSON.stringify({ ...h, orderId: "route-1", orderUpdateId: 0, nodes, edges }));
    const done = await until(() => {
      const s = sniffer.lastState("agv-3");
      return s?.orderId === "route-1" && s.nodeStates.length === 0 && !s.driving && s;
    }, 180000, "the order driven to its last node");
    assert.equal(done.lastNodeId, `r${route.length - 1}`);
    assert.deepEqual(done.errors, [], "no node passed by, no error");
    // How far it ever was from the route (the polyline through the nodes).
    const toSegment = (px, py, [ax, ay], [bx, by]) => {
      const dx = bx - ax, dy = by - ay;
      const u = Math.max(0, Math.min(1, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)));
      return Math.hypot(px - ax - u * dx, py - ay - u * dy);
    };
    let worst = 0;
    for (const m of sniffer.messages.slice(from)) {
      if (m.serial !== "agv-3" || m.leaf !== "visualization" || !m.obj?.agvPosition) continue;
      const { x, y } = m.obj.agvPosition;
      let d = Infinity;
      for (let i = 1; i < route.length; ++i) d = Math.min(d, toSegment(x, y, route[i - 1], route[i]));
      worst = Math.max(worst, d);
    }
    t.diagnostic(`largest distance from the order's route: ${worst.toFixed(2)} m`);
    assert.ok(worst < 1.0, `within 1 m of the route all the way (largest ${worst.toFixed(2)} m)`);
    assert.deepEqual(sniffer.invalid, [], "schema violations");
  } catch (e) {
    console.error(proc.log.slice(-3000));
    throw e;
  }
});

// The operator's UI in real Chromium against agvd --sim, driven the way an operator uses it:
// sign in, watch the map, dispatch by clicking on the map, cancel from the list, drop a box in
// front of a moving vehicle, see errors in words, survive an agvd restart. A screenshot of each
// test is saved in tests/web/screenshots/ (kept on failure too).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import {
  ADMIN_KEY, agvdFetch, api as harnessApi, clickWorld, launchBrowser, openUi as harnessOpenUi, shot, signIn, sleep, startAgvd, until, waitInPage,
} from './harness.js';

let agvd, browser;

before(async () => {
  agvd = await startAgvd();
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await agvd?.stop();
  agvd?.cleanup();
});

/// The UI signed in, the map and the site's three vehicles drawn (harness.js).
const openUi = (name) => harnessOpenUi(browser, agvd, name);

async function waitMissionState(page, id, states, timeout) {
  return waitInPage(page, ([mid, want]) => {
    const s = document.querySelector(`#missions tr[data-id="${mid}"]`)?.dataset.state;
    return want.includes(s) ? s : null;
  }, [id, states], { timeout, what: `mission ${id} to be ${states.join(' or ')}` });
}

/// The id of the newest mission in the list (the one just sent).
async function newestMissionId(page, after = 0) {
  return waitInPage(page, (min) => {
    const id = Number(document.querySelector('#missions tr')?.dataset.id || 0);
    return id > min ? id : null;
  }, after, { what: 'the new mission in the list' });
}

/// An agvd route with the admin key (POST when `body` is given); its JSON answer (harness.js, on
/// the agvd of the moment: the restart test starts another).
const api = (route, body) => harnessApi(agvd, route, body);
const vehicle = (id) => api(`/api/v1/vehicles/${id}`);

/// Asserts that `selector` is in the page (once) and hidden: a missing element is not "hidden".
async function assertHidden(page, selector) {
  assert.equal(await page.locator(selector).count(), 1, `${selector} is in the page`);
  assert.equal(await page.isVisible(selector), false, `${selector} is hidden`);
}

// --- plane geometry for the checks against the world's truth (independent of web/js) ----------

/// The distance from (x, y) to the segment a-b ([x, y] points).
function segmentDistance(x, y, a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1], len2 = dx * dx + dy * dy;
  const t = len2 > 0 ? Math.min(1, Math.max(0, ((x - a[0]) * dx + (y - a[1]) * dy) / len2)) : 0;
  return Math.hypot(a[0] + t * dx - x, a[1] + t * dy - y);
}

/// The least distance from (x, y) to a polyline [[x, y], ...]: to its segments, not only its points.
function polylineDistance(points, x, y) {
  if (points.length === 1) return Math.hypot(points[0][0] - x, points[0][1] - y);
  let best = Infinity;
  for (let i = 1; i < points.length; ++i) best = Math.min(best, segmentDistance(x, y, points[i - 1], points[i]));
  return best;
}

/// The corners [x, y] of a length x width footprint at `pose` (length along the heading).
function corners(pose, length, width) {
  const c = Math.cos(pose.theta), s = Math.sin(pose.theta), hl = length / 2, hw = width / 2;
  return [[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]].map(([bx, by]) => [pose.x + c * bx - s * by, pose.y + s * bx + c * by]);
}

/// Whether two convex polygons overlap: no separating axis among their edges' normals.
function convexOverlap(a, b) {
  for (const poly of [a, b]) {
    for (let i = 0; i < poly.length; ++i) {
      const p = poly[i], q = poly[(i + 1) % poly.length], nx = q[1] - p[1], ny = p[0] - q[0];
      const project = (pts) => pts.map(([x, y]) => x * nx + y * ny);
      const pa = project(a), pb = project(b);
      if (Math.max(...pa) < Math.min(...pb) || Math.max(...pb) < Math.min(...pa)) return false;
    }
  }
  return true;
}

/// The gap between two convex polygons: 0 when they overlap, else the least vertex-to-edge distance.
function clearance(a, b) {
  if (convexOverlap(a, b)) return 0;
  let best = Infinity;
  for (const [p, q] of [[a, b], [b, a]]) {
    for (const [x, y] of p) {
      for (let i = 0; i < q.length; ++i) best = Math.min(best, segmentDistance(x, y, q[i], q[(i + 1) % q.length]));
    }
  }
  return best;
}

/// What the map canvas shows within `halfM` metres of the world point (x, y): the pixels of
/// vehicle `id`'s fill (its state's colour over a white free cell, at an opacity of 0.6 to 1:
/// the three channels agree on one opacity), their count, their bounding box in canvas pixels,
/// and that box's centre turned back into world coordinates through the map's view. Read from
/// the canvas, not from the streamed pose.
async function drawnVehicle(page, id, x, y, halfM) {
  return page.evaluate(async ([vid, wx, wy, half]) => {
    const { STATE_COLORS } = await import('/js/map.js');
    const m = window.agvUi.map;
    await new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)));  // a pending frame drawn
    const veh = m.vehicles.find((v) => v.id === vid);
    const hex = STATE_COLORS[veh.state];
    const fill = [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16));
    const c = m.canvas, dpr = c.width / m.view.width, pxPerM = m.view.scale * dpr;
    const s = m.view.worldToScreen(wx, wy);
    const x0 = Math.max(0, Math.floor((s.x - half * m.view.scale) * dpr)), x1 = Math.min(c.width, Math.ceil((s.x + half * m.view.scale) * dpr));
    const y0 = Math.max(0, Math.floor((s.y - half * m.view.scale) * dpr)), y1 = Math.min(c.height, Math.ceil((s.y + half * m.view.scale) * dpr));
    const d = c.getContext('2d').getImageData(x0, y0, x1 - x0, y1 - y0).data;
    let count = 0, bx0 = Infinity, by0 = Infinity, bx1 = -Infinity, by1 = -Infinity;
    for (let py = y0; py < y1; ++py) {
      for (let px = x0; px < x1; ++px) {
        const i = ((py - y0) * (x1 - x0) + (px - x0)) * 4;
        const a = [0, 1, 2].map((k) => (255 - d[i + k]) / (255 - fill[k]));
        if (Math.min(...a) < 0.6 || Math.max(...a) > 1.01 || Math.max(...a) - Math.min(...a) > 0.03) continue;
        ++count;
        bx0 = Math.min(bx0, px); bx1 = Math.max(bx1, px); by0 = Math.min(by0, py); by1 = Math.max(by1, py);
      }
    }
    const centre = count ? m.view.screenToWorld((bx0 + bx1 + 1) / 2 / dpr, (by0 + by1 + 1) / 2 / dpr) : null;
    return { state: veh.state, colour: hex, size: veh.size, count, pxPerM, box: count ? [bx0, by0, bx1, by1] : null, centre };
  }, [id, x, y, halfM]);
}

/// The map's grid image at `cells` [{col, row}]: whether each is drawn dark (an obstacle: any of
/// its pixels darker than the lightest obstacle shading), and whether a dirty rectangle over it
/// has been flashed since `sinceMs` (the page's performance.now(); a flash lasts 1.5 s).
async function mapCells(page, cells, sinceMs) {
  return page.evaluate(([list, since]) => {
    const m = window.agvUi.map, p = m.cellPx;
    return list.map(({ col, row }) => {
      const gx = col * p, gy = row * p;
      const tile = m.tiles.find((tl) => gx >= tl.x && gx < tl.x + tl.canvas.width && gy >= tl.y && gy < tl.y + tl.canvas.height);
      const d = tile.ctx.getImageData(gx - tile.x, gy - tile.y, p, p).data;
      let dark = false;
      for (let i = 0; i < d.length; i += 4) dark ||= d[i] < 120;
      const flashed = m.flashes.some((f) => f.until - 1500 >= since && col >= f.x0 && col < f.x0 + f.w && row >= f.y0 && row < f.y0 + f.h);
      return { col, row, dark, flashed };
    });
  }, [cells, sinceMs]);
}

test('a bad key is refused with an error in words, and nothing else shows', async () => {
  const page = await signIn(browser, agvd.url, 'not-a-key');
  try {
    await page.waitForFunction(() => document.querySelector('#signin-error').textContent.length > 0, null, { timeout: 10000 });
    const text = await page.textContent('#signin-error');
    assert.match(text, /refused/i);
    await assertHidden(page, '#app');
  } finally {
    await shot(page, 'bad-key');
    await page.close();
  }
});

test('signed in: the map with its cost grid, stations and the vehicles appear', async () => {
  const page = await openUi('map');
  try {
    assert.match(await page.textContent('#who'), /\(admin\)/);
    assert.equal(await page.getAttribute('#conn-status', 'data-state'), 'live');
    const info = await page.evaluate(() => {
      const m = window.agvUi.map;
      // The offscreen grid holds the cost shading: some pixels white (free), some dark (walls).
      let white = 0, dark = 0;
      for (const t of m.tiles) {
        const d = t.ctx.getImageData(0, 0, t.canvas.width, t.canvas.height).data;
        for (let i = 0; i < d.length; i += 16) {
          if (d[i] === 255 && d[i + 1] === 255) white++;
          else if (d[i] < 120) dark++;
        }
      }
      // And the visible canvas shows the grid (not just the background).
      const c = document.getElementById('map');
      const v = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      let drawn = 0;
      for (let i = 0; i < v.length; i += 64) if (v[i] === 255 && v[i + 1] === 255 && v[i + 2] === 255) drawn++;
      return { white, dark, drawn, stations: m.stations.length, cards: document.querySelectorAll('#vehicles .vehicle').length };
    });
    assert.ok(info.white > 100 && info.dark > 100, JSON.stringify(info));
    assert.ok(info.drawn > 100, 'the grid is drawn on the canvas');
    assert.ok(info.stations >= 4);
    assert.equal(info.cards, 3);
    const pose = await page.textContent('#vehicles .vehicle[data-id="agv-1"] .pose');
    assert.match(pose, /x 2\.\d\d m/);
    assert.deepEqual(page.errors, []);
  } finally {
    await shot(page, 'map');
    await page.close();
  }
});

test('a mission dispatched by clicking on the map reaches completed; the vehicle is drawn at its goal', async (t) => {
  const page = await openUi('dispatch');
  try {
    const before = await page.evaluate(() => Number(document.querySelector('#missions tr')?.dataset.id || 0));
    await page.click('[data-mode="goal"]');
    await clickWorld(page, 12.0, 8.4, [13.0, 8.4]);  // press at the goal, drag east: heading 0
    assert.match(await page.textContent('#d-goal'), /x 12\.0\d m, y 8\.[34]\d m, heading -?0\.0\d rad/);
    await page.selectOption('#d-vehicle', 'agv-2');
    await page.click('#d-send');
    const id = await newestMissionId(page, before);
    await waitMissionState(page, id, ['completed'], 90000);
    await waitInPage(page, () => window.agvUi.map.vehicles.find((x) => x.id === 'agv-2')?.state === 'idle', null, { what: 'agv-2 idle' });
    // On the canvas, within 1 m of the goal: a footprint-sized blot of agv-2's colour, centred
    // within 0.2 m of the goal (the other vehicles stand metres away).
    // (Its last claims, drawn under it in its colour, may go a frame or a stream message after
    // it turns idle: until then its fill is over them, not over the floor. Up to 5 s.)
    const full = (d) => d.count >= 0.5 * d.size.lengthM * d.size.widthM * d.pxPerM ** 2;
    let drawn = await drawnVehicle(page, 'agv-2', 12.0, 8.4, 1.0);
    for (const until = Date.now() + 5000; !full(drawn) && Date.now() < until;) {
      await page.waitForTimeout(200);
      drawn = await drawnVehicle(page, 'agv-2', 12.0, 8.4, 1.0);
    }
    const what = JSON.stringify(drawn);
    const { lengthM, widthM } = drawn.size;
    assert.ok(full(drawn), `agv-2's colour fills its footprint around the goal: ${what}`);
    const [bx0, by0, bx1, by1] = drawn.box;
    const slack = 0.1 * drawn.pxPerM + 2;  // the heading within 0.1 rad, the outline over the fill's edge
    assert.ok(Math.abs(bx1 - bx0 + 1 - lengthM * drawn.pxPerM) <= slack && Math.abs(by1 - by0 + 1 - widthM * drawn.pxPerM) <= slack,
      `the blot is the footprint (${lengthM} x ${widthM} m, heading 0): ${what}`);
    assert.ok(Math.hypot(drawn.centre.x - 12.0, drawn.centre.y - 8.4) < 0.2, `agv-2 is drawn within 0.2 m of its goal (12.0, 8.4): ${what}`);
    t.diagnostic(`drawn: ${what}`);
    // Its history is one click away.
    await page.click(`#missions tr[data-id="${id}"] td`);
    await page.waitForFunction(() => /goal reached/.test(document.getElementById('mission-detail').textContent), null, { timeout: 10000 });
    // The tracking chart has had samples of that mission.
    const stats = await page.textContent('#tracking-stats');
    assert.match(stats, /re-plans/);
    assert.deepEqual(page.errors, []);
  } finally {
    await shot(page, 'dispatch');
    await page.close();
  }
});

test('a mission is cancelled from the list', async () => {
  const page = await openUi('cancel');
  try {
    const before = await page.evaluate(() => Number(document.querySelector('#missions tr')?.dataset.id || 0));
    await page.selectOption('#d-station', 'A-east');
    await page.selectOption('#d-vehicle', 'agv-3');
    await page.click('#d-send');
    const id = await newestMissionId(page, before);
    await page.click(`#missions tr[data-id="${id}"] button.cancel`);
    await waitMissionState(page, id, ['cancelled'], 15000);
    // Its row (there, once) says cancelled and offers no cancel: both read from the same row.
    const row = await page.evaluate((mid) => {
      const rows = document.querySelectorAll(`#missions tr[data-id="${mid}"]`);
      return { rows: rows.length, state: rows[0]?.dataset.state, buttons: rows[0]?.querySelectorAll('button.cancel').length };
    }, id);
    assert.deepEqual(row, { rows: 1, state: 'cancelled', buttons: 0 }, 'no cancel on a final mission');
  } finally {
    await shot(page, 'cancel');
    await page.close();
  }
});

test('a box dropped on the path ahead of a moving vehicle: the drawn path goes round it, the vehicle never touches it and arrives', async (t) => {
  const page = await openUi('obstacle');
  let id = null;
  try {
    // Along aisle B to its far end from where agv-2 stands (the dispatch test leaves it at x 12).
    const from = (await vehicle('agv-2')).sim.truePose;
    const station = from.x < 9 ? 'B-east' : 'B-west';
    // The box goes where aisle B crosses the west cross aisle (the one station cross-west is in):
    // between the shelves, 2.4 m apart, agv-2 plans round a box there but does not get past it
    // (it stalls by the shelf and the mission fails, goal unreachable: issue 14).
    const crossX = (await api('/api/v1/stations')).items.find((st) => st.name === 'cross-west').pose.x;
    const before = await page.evaluate(() => Number(document.querySelector('#missions tr')?.dataset.id || 0));
    await page.selectOption('#d-station', station);
    await page.selectOption('#d-vehicle', 'agv-2');
    await page.click('#d-send');
    id = await newestMissionId(page, before);
    await waitInPage(page, () => {
      const v = window.agvUi.map.vehicles.find((x) => x.id === 'agv-2');
      const path = window.agvUi.map.paths.get('agv-2');
      return v && v.state === 'moving' && v.speed > 0.3 && path && path.length > 5;
    }, null, { timeout: 30000, what: 'agv-2 moving with a path' });
    await page.click('[data-mode="box"]');
    // Where the box goes: the point of agvd's planned path nearest the crossing, a few metres
    // ahead of the vehicle (the truth of where it is), on the path drawn too.
    const v0 = await vehicle('agv-2');
    const plan = v0.path, p0 = v0.sim.truePose, { lengthM, widthM } = v0.size;
    let at = 0;
    for (let i = 1; i < plan.length; ++i) if (Math.abs(plan[i][0] - crossX) < Math.abs(plan[at][0] - crossX)) at = i;
    let alongM = 0;
    for (let i = 1; i <= at; ++i) alongM += Math.hypot(plan[i][0] - plan[i - 1][0], plan[i][1] - plan[i - 1][1]);
    const target = plan[at];
    const aheadM = (target[0] - p0.x) * Math.cos(p0.theta) + (target[1] - p0.y) * Math.sin(p0.theta);
    assert.ok(alongM >= 2.5 && alongM <= 8 && aheadM >= 2, `the crossing is a few metres ahead on the path: ${alongM.toFixed(2)} m along it, ` +
      `${aheadM.toFixed(2)} m ahead of agv-2 at ${JSON.stringify(p0)}`);
    const drawnBefore = await page.evaluate(() => window.agvUi.map.paths.get('agv-2'));
    assert.ok(polylineDistance(drawnBefore, target[0], target[1]) < 0.05, 'the path drawn runs through the drop point too');
    // The map's cells around the drop point are light before it (so dark after it means the box).
    const around = await page.evaluate(([x, y]) => {
      const g = window.agvUi.map.geometry, c = g.worldToCell(x, y), out = [];
      for (let dr = -2; dr <= 2; ++dr) for (let dc = -2; dc <= 2; ++dc) out.push({ col: c.col + dc, row: c.row + dr });
      return out;
    }, target);
    const dropMs = await page.evaluate(() => performance.now());
    assert.deepEqual((await mapCells(page, around, dropMs)).filter((c) => c.dark), [], 'no dark cell where the box goes, before it');
    // Dropped with a click, as an operator does: what the UI sent, and that agvd took it.
    const [req] = await Promise.all([
      page.waitForRequest((r) => r.method() === 'POST' && r.url().endsWith('/api/v1/sim/obstacles')),
      clickWorld(page, target[0], target[1]),
    ]);
    assert.equal((await req.response()).status(), 201, 'agvd took the box');
    const box = req.postDataJSON();
    // In the way: its centre on the path agv-2 was driving when it was dropped.
    const onPathM = polylineDistance(plan, box.x, box.y);
    assert.ok(onPathM < 0.05, `the box (${box.x.toFixed(2)}, ${box.y.toFixed(2)}) is on agv-2's planned path (${onPathM.toFixed(3)} m off)`);
    const hs = box.size / 2, boundM = hs + widthM / 2;  // a footprint centre nearer than this overlaps the box
    const square = [[box.x - hs, box.y - hs], [box.x + hs, box.y - hs], [box.x + hs, box.y + hs], [box.x - hs, box.y + hs]];
    assert.equal(clearance(corners({ x: box.x, y: box.y, theta: p0.theta }, lengthM, widthM), square), 0, 'the overlap test sees a footprint on the box');
    const cell = await page.evaluate(([x, y]) => window.agvUi.map.geometry.worldToCell(x, y), [box.x, box.y]);

    // Until the mission ends, every 0.1 s and the round trips: the truth of the world (agv-2's true
    // footprint clear of the box square), the path drawn (once round the box, every one after
    // keeps boundM from its centre, along its segments), the box's cell on the map.
    const t0 = Date.now();
    let round = null, flashed = false, shown = false, state = null, samples = 0, minPathM = Infinity, minBodyM = Infinity, last = v0;
    while (Date.now() - t0 < 90000) {
      const v = await vehicle('agv-2');
      const seen = await page.evaluate((mid) => ({
        path: window.agvUi.map.paths.get('agv-2') || [],
        state: document.querySelector(`#missions tr[data-id="${mid}"]`)?.dataset.state ?? null,
      }), id);
      const [here] = await mapCells(page, [cell], dropMs);
      const ms = Date.now() - t0;
      ++samples;
      last = v;
      const bodyM = clearance(corners(v.sim.truePose, lengthM, widthM), square);
      minBodyM = Math.min(minBodyM, bodyM);
      assert.ok(bodyM > 0, `agv-2's true footprint overlaps the box ${ms} ms after the drop: ${JSON.stringify(v.sim.truePose)}`);
      if (seen.path.length > 1) {
        const d = polylineDistance(seen.path, box.x, box.y);
        if (!round && d >= boundM) {
          round = { ms, replans: v.replans };
          await shot(page, 'obstacle');
        }
        if (round) {
          minPathM = Math.min(minPathM, d);
          assert.ok(d >= boundM, `${ms} ms after the drop the path drawn comes ${d.toFixed(2)} m from the box centre ` +
            `(at least ${boundM} m: box half-size + vehicle half-width)`);
        }
      }
      assert.ok(round || ms < 10000, `no path round the box drawn within 10 s of the drop (replans ${v0.replans} -> ${v.replans})`);
      flashed ||= here.flashed;
      shown ||= here.dark;
      state = seen.state;
      if (['completed', 'failed', 'cancelled'].includes(state)) break;
      await sleep(100);
    }
    const ms = Date.now() - t0;
    const mission = await api(`/api/v1/missions/${id}`);
    assert.equal(state, 'completed', `mission ${id} to ${station} is ${state ?? 'not final'} ${ms} ms after the drop ` +
      `(${mission.failureReason ?? 'no reason'}); agv-2 truly at ${JSON.stringify(last.sim.truePose)}`);
    // A re-plan went round it: the counter had gone up when the path round it was drawn.
    assert.ok(round, 'a path round the box was drawn');
    assert.ok(round.replans > v0.replans, `re-plans ${v0.replans} before the drop, ${round.replans} when the path round it was drawn`);
    // The world counted no contact with a wall or box at any of its steps from the drop to the goal.
    const end = await vehicle('agv-2');
    assert.equal(end.sim.contacts.static, v0.sim.contacts.static,
      `agv-2's static contacts ${JSON.stringify(v0.sim.contacts)} before the drop, ${JSON.stringify(end.sim.contacts)} at its goal`);
    assert.ok(samples >= 20, `${samples} samples of the true pose`);
    assert.ok(flashed, `the box's cell (${cell.col}, ${cell.row}) was flashed on the map (a dirty rectangle from the stream)`);
    assert.ok(shown, `the box's cell (${cell.col}, ${cell.row}) is drawn dark in the map's grid`);
    assert.match(await page.textContent('#events'), /box dropped/);
    t.diagnostic(`box (${box.x.toFixed(2)}, ${box.y.toFixed(2)}) ${box.size} m, ${alongM.toFixed(1)} m ahead; path round it drawn after ${round.ms} ms ` +
      `(re-plans ${v0.replans} -> ${round.replans}); arrived ${ms} ms after the drop; ${samples} samples: path >= ${minPathM.toFixed(2)} m ` +
      `from the centre (bound ${boundM}), true footprint >= ${minBodyM.toFixed(2)} m from the box; contacts ${JSON.stringify(end.sim.contacts)}`);
  } finally {
    await shot(page, 'obstacle-end');
    if (id !== null) await api(`/api/v1/missions/${id}`).then((m) => (['completed', 'failed', 'cancelled'].includes(m.state) ? null : api(`/api/v1/missions/${id}/cancel`, {}))).catch(() => {});
    await page.close();
  }
});

test('a moving vehicle paused and resumed from its panel; a person added in simulation', async () => {
  const page = await openUi('pause');
  try {
    const before = await page.evaluate(() => Number(document.querySelector('#missions tr')?.dataset.id || 0));
    await page.selectOption('#d-station', 'dock-east');
    await page.selectOption('#d-vehicle', 'agv-3');
    await page.click('#d-send');
    const id = await newestMissionId(page, before);
    const card = '#vehicles .vehicle[data-id="agv-3"]';
    await page.waitForSelector(`${card}[data-state="moving"]`, { timeout: 20000 });
    await page.click(`${card} button[data-action="pause"]`);
    await page.waitForSelector(`${card}[data-state="paused"]`, { timeout: 10000 });
    await waitMissionState(page, id, ['paused'], 10000);
    const stopped = await waitInPage(page, () => {
      const v = window.agvUi.vehicles.find((x) => x.id === 'agv-3');
      return v && Math.abs(v.speed) < 0.01 ? v : null;
    }, null, { what: 'agv-3 standing' });
    assert.equal(stopped.state, 'paused');
    await page.click(`${card} button[data-action="resume"]`);
    await page.waitForSelector(`${card}[data-state="moving"]`, { timeout: 10000 });
    await page.click(`#missions tr[data-id="${id}"] button.cancel`);
    await waitMissionState(page, id, ['cancelled'], 10000);
    // A person walking from here to there and back, into the world (not the map).
    await page.click('[data-mode="walker"]');
    const [req] = await Promise.all([
      page.waitForRequest((r) => r.method() === 'POST' && r.url().endsWith('/api/v1/sim/obstacles')),
      clickWorld(page, 10.0, 6.6, [13.0, 6.6]),
    ]);
    assert.equal((await req.response()).status(), 201, 'agvd took the person');
    const walker = req.postDataJSON();
    assert.equal(walker.type, 'moving');
    assert.ok(walker.waypoints.length === 2 && [[10.0, 6.6], [13.0, 6.6]].every(([x, y], i) =>
      Math.hypot(walker.waypoints[i][0] - x, walker.waypoints[i][1] - y) < 0.05), `from the press to the release: ${JSON.stringify(walker)}`);
    await page.waitForFunction(() => /person added at \(10\.00, 6\.60\)/.test(document.getElementById('events').textContent), null, { timeout: 10000 });
  } finally {
    await shot(page, 'pause');
    await page.close();
  }
});

test('errors from the API are shown in words: a goal inside a wall', async () => {
  const page = await openUi('api-error');
  try {
    await page.click('[data-mode="goal"]');
    await clickWorld(page, 0.1, 0.1);  // the outer wall
    await page.selectOption('#d-station', '');
    await page.click('#d-send');
    await page.waitForFunction(() => document.getElementById('d-error').textContent.length > 0, null, { timeout: 10000 });
    const text = await page.textContent('#d-error');
    assert.match(text, /Unprocessable Entity: .*(obstacle|outside)/);
    assert.match(await page.textContent('#toast'), /Unprocessable/);
  } finally {
    await shot(page, 'api-error');
    await page.close();
  }
});

test('the UI says it is offline while agvd restarts, then recovers with fresh snapshots', async () => {
  const page = await openUi('restart');
  try {
    // Missions of its own to look for after the restart: one completed (a goal where agv-1
    // stands), one cancelled (which the filter must leave out).
    const p = (await vehicle('agv-1')).pose;
    const done = await api('/api/v1/missions', { goal: { x: p.x, y: p.y, theta: p.theta }, vehicleId: 'agv-1' });
    await until(async () => (await api(`/api/v1/missions/${done.id}`)).state === 'completed', { timeout: 20000, what: `mission ${done.id} completed` });
    const cancelled = await api('/api/v1/missions', { station: 'A-east', vehicleId: 'agv-1' });
    await api(`/api/v1/missions/${cancelled.id}/cancel`, {});
    const port = agvd.port, dataDir = agvd.dataDir;
    await agvd.stop();
    await page.waitForFunction(() => document.getElementById('conn-status').dataset.state === 'offline', null, { timeout: 15000 });
    assert.match(await page.textContent('#conn-status'), /offline/);
    await shot(page, 'restart-offline');
    // What the old process sent last: nothing more can come from it.
    const oldVehicles = await page.evaluateHandle(() => window.agvUi.vehicles);
    const oldGrid = await page.evaluate(() => window.agvUi.map.gridUpdates);
    agvd = await startAgvd({ port, dataDir });
    await page.waitForFunction(() => document.getElementById('conn-status').dataset.state === 'live', null, { timeout: 30000 });
    // Fresh snapshots: a grid frame and a vehicle list from the new process.
    await waitInPage(page, ([old, n]) => window.agvUi.map.gridUpdates > n && window.agvUi.vehicles !== old && window.agvUi.vehicles.length === 3,
      [oldVehicles, oldGrid], { timeout: 30000, what: 'fresh snapshots after the restart' });
    assert.match(await page.textContent('#events'), /back: fresh snapshots/);
    assert.equal(await page.isVisible('#signin'), false, 'still signed in (the key is kept for the session)');
    // And it still works: the API answers through the UI. The completed filter lists what agvd
    // has completed (this test's mission among them, the cancelled one not), row for row.
    await page.selectOption('#m-state', 'completed');
    const want = (await api('/api/v1/missions?state=completed&limit=15')).items.map((m) => m.id);
    assert.ok(want.includes(done.id), `agvd lists mission ${done.id} as completed: ${want}`);
    const rows = await waitInPage(page, (ids) => {
      const list = [...document.querySelectorAll('#missions tr')].map((r) => ({ id: Number(r.dataset.id), state: r.dataset.state }));
      return list.length === ids.length && list.every((r, i) => r.id === ids[i] && r.state === 'completed') ? list : null;
    }, want, { timeout: 10000, what: `the completed missions ${want} listed` });
    assert.ok(rows.some((r) => r.id === done.id) && !rows.some((r) => r.id === cancelled.id), JSON.stringify(rows));
  } finally {
    await shot(page, 'restart');
    await page.close();
  }
});

test('a viewer key sees the map but no controls', async () => {
  const res = await agvdFetch(agvd, '/api/v1/keys', { body: { name: 'wall-screen', role: 'viewer' } });
  assert.equal(res.status, 201);
  const { key } = await res.json();
  const page = await signIn(browser, agvd.url, key);
  try {
    await page.waitForFunction(() => !document.getElementById('app').hidden, null, { timeout: 10000 });
    assert.match(await page.textContent('#who'), /viewer/);
    await assertHidden(page, '#dispatch');
    await assertHidden(page, '[data-mode="box"]');
    // The map: its grid and the three vehicles drawn; their cards, without buttons.
    await waitInPage(page, () => {
      const m = window.agvUi.map;
      return m && m.geometry && m.gridUpdates >= 1 && m.vehicles.length === 3 && m.frames > 0;
    }, null, { timeout: 10000, what: 'the map and three vehicles' });
    await page.waitForFunction(() => document.querySelectorAll('#vehicles .vehicle').length === 3, null, { timeout: 10000 });
    assert.equal(await page.locator('#vehicles button').count(), 0);
  } finally {
    await shot(page, 'viewer');
    await page.close();
  }
});

test('a map activated over the API: the UI redraws the map with it', async () => {
  const page = await openUi('map-activated');
  try {
    // The shipped warehouse with a block of obstacle in the gap between two rack rows (cells 23..24
    // of rows 24..25, free and far from any wall in the site's map), imported as Moving AI text
    // and activated.
    const cells = [{ col: 23, row: 24 }, { col: 24, row: 25 }];
    assert.ok((await mapCells(page, cells, 0)).every((c) => !c.dark), 'the corridor drawn free before');
    const text = readFileSync(new URL('../../../docker/scenarios/warehouse.map', import.meta.url), 'utf8').split('\n');
    const at = text.indexOf('map') + 1;
    for (const row of [24, 25]) text[at + row] = text[at + row].slice(0, 23) + '@@' + text[at + row].slice(25);
    const res = await fetch(`${agvd.url}/api/v1/maps?name=warehouse-north-block&resolution=0.3`, {
      method: 'POST', headers: { Authorization: `Bearer ${agvd.key || ADMIN_KEY}`, 'Content-Type': 'text/plain' }, body: text.join('\n'),
    });
    assert.equal(res.status, 201, await res.clone().text());
    const map = await res.json();
    const updates = await page.evaluate(() => window.agvUi.map.gridUpdates);
    // Activated once no vehicle has a mission (an earlier test's may still be ending).
    const activated = await until(async () => {
      const r = await agvdFetch(agvd, `/api/v1/maps/${map.id}/activate`, { body: { force: true } });
      return r.status === 200 ? r.json() : null;
    }, { timeout: 30000, what: 'the map activated' });
    assert.equal(activated.activeMapId, map.id);
    await waitInPage(page, (n) => window.agvUi.map.gridUpdates > n, updates, { timeout: 10000, what: 'a fresh grid snapshot drawn' });
    await until(async () => (await mapCells(page, cells, 0)).every((c) => c.dark), { timeout: 10000, what: 'the new block drawn dark' });
  } finally {
    await shot(page, 'map-activated');
    await page.close();
  }
});

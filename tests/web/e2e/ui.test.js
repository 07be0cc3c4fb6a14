// The operator's UI in real Chromium against agvd --sim, driven the way an operator uses it:
// sign in, watch the map, dispatch by clicking on the map, cancel from the list, drop a box in
// front of a moving vehicle, see errors in words, survive an agvd restart. A screenshot of each
// test is saved in tests/web/screenshots/ (kept on failure too).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { ADMIN_KEY, clickWorld, launchBrowser, shot, signIn, startAgvd, waitInPage } from './harness.js';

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

/// Signs in and waits until the map, its grid and the three vehicles of the site are drawn.
async function openUi(name) {
  const page = await signIn(browser, agvd.url);
  try {
    await waitInPage(page, () => {
      const m = window.agvUi?.map;
      return m && m.geometry && m.gridUpdates >= 1 && m.vehicles.length === 3 && m.frames > 0 &&
        window.agvUi.vehicles.every((v) => v.localization?.localized);
    }, null, { timeout: 30000, what: 'the map and three localized vehicles' });
  } catch (e) {
    await shot(page, name);
    throw e;
  }
  return page;
}

async function missionRowState(page, id) {
  return page.evaluate((mid) => document.querySelector(`#missions tr[data-id="${mid}"]`)?.dataset.state ?? null, id);
}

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

test('a bad key is refused with an error in words, and nothing else shows', async () => {
  const page = await signIn(browser, agvd.url, 'not-a-key');
  try {
    await page.waitForFunction(() => document.querySelector('#signin-error').textContent.length > 0, null, { timeout: 10000 });
    const text = await page.textContent('#signin-error');
    assert.match(text, /refused/i);
    assert.equal(await page.isVisible('#app'), false);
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

test('a mission dispatched by clicking on the map reaches completed; the vehicle is drawn at its goal', async () => {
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
    const v = await waitInPage(page, () => {
      const veh = window.agvUi.map.vehicles.find((x) => x.id === 'agv-2');
      return veh && veh.state === 'idle' ? veh : null;
    }, null, { what: 'agv-2 idle' });
    assert.ok(Math.hypot(v.pose.x - 12.0, v.pose.y - 8.4) < 0.2, JSON.stringify(v.pose));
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
    assert.equal(await missionRowState(page, id), 'cancelled');
    assert.equal(await page.locator(`#missions tr[data-id="${id}"] button.cancel`).count(), 0, 'no cancel on a final mission');
  } finally {
    await shot(page, 'cancel');
    await page.close();
  }
});

test('a box dropped in front of a moving vehicle makes its drawn path change', async () => {
  const page = await openUi('obstacle');
  try {
    const before = await page.evaluate(() => Number(document.querySelector('#missions tr')?.dataset.id || 0));
    await page.selectOption('#d-station', 'B-east');
    await page.selectOption('#d-vehicle', 'agv-2');
    await page.click('#d-send');
    const id = await newestMissionId(page, before);
    // Moving along aisle B with a path drawn.
    const start = await waitInPage(page, () => {
      const v = window.agvUi.map.vehicles.find((x) => x.id === 'agv-2');
      const path = window.agvUi.map.paths.get('agv-2');
      return v && v.state === 'moving' && v.speed > 0.3 && path && path.length > 5 ? { pose: v.pose, path } : null;
    }, null, { timeout: 30000, what: 'agv-2 moving with a path' });
    // A point on the drawn path about 2.5 m ahead of the vehicle.
    const ahead = start.path.find((p) => Math.hypot(p[0] - start.pose.x, p[1] - start.pose.y) > 2.5 &&
      (p[0] - start.pose.x) * Math.cos(start.pose.theta) + (p[1] - start.pose.y) * Math.sin(start.pose.theta) > 0);
    assert.ok(ahead, 'the path runs ahead of the vehicle');
    await page.click('[data-mode="box"]');
    await clickWorld(page, ahead[0], ahead[1]);
    // The path drawn now goes round the box: no point of it within 0.3 m of the box centre.
    const changed = await waitInPage(page, ([bx, by]) => {
      const path = window.agvUi.map.paths.get('agv-2');
      return path && path.length > 1 && path.every((p) => Math.hypot(p[0] - bx, p[1] - by) > 0.45) ? path : null;
    }, ahead, { timeout: 30000, what: 'a path round the box' });
    assert.ok(changed.length > 1);
    assert.match(await page.textContent('#events'), /box dropped/);
    // The changed cells were flashed on the map (dirty rectangles from the stream).
    assert.ok(await page.evaluate(() => window.agvUi.map.gridUpdates > 1));
    await shot(page, 'obstacle');
    await page.click(`#missions tr[data-id="${id}"] button.cancel`).catch(() => {});
  } finally {
    await shot(page, 'obstacle-end');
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
    await clickWorld(page, 10.0, 6.6, [13.0, 6.6]);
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
    const port = agvd.port, dataDir = agvd.dataDir;
    await agvd.stop();
    await page.waitForFunction(() => document.getElementById('conn-status').dataset.state === 'offline', null, { timeout: 15000 });
    assert.match(await page.textContent('#conn-status'), /offline/);
    await shot(page, 'restart-offline');
    agvd = await startAgvd({ port, dataDir });
    await page.waitForFunction(() => document.getElementById('conn-status').dataset.state === 'live', null, { timeout: 30000 });
    const t0 = await page.evaluate(() => window.agvUi.map.gridUpdates);
    // Fresh snapshots: the grid again, the vehicles moving on in the new process.
    await waitInPage(page, (n) => window.agvUi.map.gridUpdates > n && window.agvUi.vehicles.length === 3, t0 - 1,
      { timeout: 30000, what: 'fresh snapshots after the restart' });
    assert.match(await page.textContent('#events'), /back: fresh snapshots/);
    assert.equal(await page.isVisible('#signin'), false, 'still signed in (the key is kept for the session)');
    // And it still works: the API answers through the UI.
    await page.selectOption('#m-state', 'completed');
    await page.waitForFunction(() => [...document.querySelectorAll('#missions tr')].every((r) => r.dataset.state === 'completed'), null, { timeout: 10000 });
  } finally {
    await shot(page, 'restart');
    await page.close();
  }
});

test('a viewer key sees the map but no controls', async () => {
  const res = await fetch(`${agvd.url}/api/v1/keys`, {
    method: 'POST',
    headers: { Authorization: `Bearer ${ADMIN_KEY}`, 'Content-Type': 'application/json' },
    body: JSON.stringify({ name: 'wall-screen', role: 'viewer' }),
  });
  assert.equal(res.status, 201);
  const { key } = await res.json();
  const page = await signIn(browser, agvd.url, key);
  try {
    await page.waitForFunction(() => !document.getElementById('app').hidden, null, { timeout: 10000 });
    assert.match(await page.textContent('#who'), /viewer/);
    assert.equal(await page.isVisible('#dispatch'), false);
    assert.equal(await page.isVisible('[data-mode="box"]'), false);
    await page.waitForFunction(() => document.querySelectorAll('#vehicles .vehicle').length === 3, null, { timeout: 10000 });
    assert.equal(await page.locator('#vehicles button').count(), 0);
  } finally {
    await shot(page, 'viewer');
    await page.close();
  }
});

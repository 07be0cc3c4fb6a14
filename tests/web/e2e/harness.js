// The one harness of the end-to-end tests: agvd --sim on a free port with a temporary data
// directory (started, its ready line parsed, stopped), calls of its API with the key, waiting, and
// Debian's chromium driven by playwright-core (no browser download): signing in, opening the UI.
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import assert from 'node:assert/strict';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
export const repo = path.resolve(here, '../../..');
export const AGVD = process.env.AGVD || path.join(repo, 'build/bin/agvd');
export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
export const ADMIN_KEY = 'ui-test-admin-key-0123456789';
export const SHOTS = path.join(here, '..', 'screenshots');

/// Where agvd serves, from one line of its output, or null: the JSON ready event of
/// --log-format json on stderr ({"event":"ready","url":"http://127.0.0.1:PORT/","port":PORT,"tls":false,...})
/// or the text line on stdout ("agvd: serving http://HOST:PORT/ (UI and API, data in DIR)").
/// {url (no trailing slash), port, tls, source: 'json' | 'text'}. (tests/support/agvd_harness.py's
/// parse_ready is the same for the Python tests.)
export function parseReady(line) {
  const text = line.trim();
  if (text.startsWith('{')) {
    let e;
    try { e = JSON.parse(text); } catch { return null; }
    if (!e || e.event !== 'ready' || !e.url) return null;
    const url = String(e.url).replace(/\/+$/, '');
    const port = Number.isInteger(e.port) ? e.port : Number((url.match(/:(\d+)$/) || [])[1]);
    if (!port) return null;
    return { url, port, tls: e.tls ?? url.startsWith('https'), source: 'json' };
  }
  const m = text.match(/\bserving (https?):\/\/(\[[^\]]+\]|[^/\s:]+):(\d+)\//);
  if (!m) return null;
  return { url: `${m[1]}://${m[2]}:${m[3]}`, port: Number(m[3]), tls: m[1] === 'https', source: 'text' };
}

/// How long the JSON ready event is waited for once the text line is there (an agvd from before the event).
const JSON_GRACE_MS = 1000;

/// Starts agvd --sim with --log-format json (the admin key ADMIN_KEY, the repository's web/);
/// resolves once it serves (parseReady: the JSON event preferred, the text line without one) with
/// {url, port, tls, key, dataDir, proc, log(), stop(), cleanup()}. stop() sends SIGTERM and
/// SIGKILL after `stopTimeout` ms; log() is the tail of its stdout and stderr.
export function startAgvd({ port = 0, dataDir, args = [], env = {}, timeout = 30000, stopTimeout = 20000 } = {}) {
  const dir = dataDir || mkdtempSync(path.join(tmpdir(), 'agvd-ui-'));
  const argv = ['--sim', '--port', String(port), '--data-dir', dir, '--web-root', path.join(repo, 'web'), ...args];
  if (!argv.includes('--log-format')) argv.push('--log-format', 'json');
  const jsonLog = argv[argv.indexOf('--log-format') + 1] === 'json';
  const proc = spawn(AGVD, argv, {
    env: { ...process.env, AGV_ADMIN_KEY: ADMIN_KEY, ...env },
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  let log = '';
  const found = {};
  let onReady = () => {};
  for (const stream of [proc.stdout, proc.stderr]) {
    let partial = '';
    stream.on('data', (d) => {
      log = (log + d).slice(-20000);
      const lines = (partial + d).split('\n');
      partial = lines.pop();
      for (const line of lines) {
        const r = parseReady(line);
        if (r && !found[r.source]) found[r.source] = r;
      }
      onReady();
    });
  }
  return new Promise((resolve, reject) => {
    let graceTimer = null;
    const timer = setTimeout(() => finish(new Error(`agvd did not start within ${timeout} ms:\n${log}`)), timeout);
    const finish = (err, ready) => {
      clearTimeout(timer);
      clearTimeout(graceTimer);
      onReady = () => {};
      proc.off('exit', onExit);
      if (err) {
        if (proc.exitCode === null) proc.kill('SIGKILL');
        return reject(err);
      }
      resolve({
        url: ready.url,
        port: ready.port,
        tls: ready.tls,
        ready,
        key: ADMIN_KEY,
        dataDir: dir,
        proc,
        log: () => log,
        stop: () => new Promise((done) => {
          if (proc.exitCode !== null || proc.signalCode !== null) return done();
          const kill = setTimeout(() => proc.kill('SIGKILL'), stopTimeout);
          proc.once('exit', () => { clearTimeout(kill); done(); });
          proc.kill('SIGTERM');
        }),
        cleanup: () => rmSync(dir, { recursive: true, force: true }),
      });
    };
    onReady = () => {
      if (found.json) return finish(null, found.json);
      if (found.text && !jsonLog) return finish(null, found.text);
      if (found.text && !graceTimer) graceTimer = setTimeout(() => finish(null, found.json || found.text), JSON_GRACE_MS);
    };
    const onExit = (code) => finish(new Error(`agvd exited with ${code}:\n${log}`));
    proc.once('exit', onExit);
  });
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/// Polls `fn` (async, in node) until it returns a truthy value; that value.
export async function until(fn, { timeout = 30000, what = 'a condition' } = {}) {
  const deadline = Date.now() + timeout;
  let last;
  while (Date.now() < deadline) {
    last = await fn();
    if (last) return last;
    await sleep(200);
  }
  throw new Error(`timed out after ${timeout} ms waiting for ${what}`);
}

/// fetch() of an agvd route with a key (the admin key unless told): POST with `body` as JSON
/// when it is given, GET otherwise (or `method`). The Response.
export function agvdFetch(agvd, route, { body, method, key = agvd.key || ADMIN_KEY } = {}) {
  return fetch(agvd.url + route, {
    method: method || (body === undefined ? 'GET' : 'POST'),
    headers: { Authorization: `Bearer ${key}`, 'Content-Type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
}

/// An agvd route with the admin key (POST when `body` is given); its JSON answer, asserting a 2xx.
export async function api(agvd, route, body, options = {}) {
  const res = await agvdFetch(agvd, route, { ...options, body });
  assert.ok(res.ok, `${route}: HTTP ${res.status} ${await res.clone().text()}`);
  return res.json();
}

export async function launchBrowser() {
  mkdirSync(SHOTS, { recursive: true });
  return chromium.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-dev-shm-usage'],
  });
}

export async function shot(page, name) {
  await page.screenshot({ path: path.join(SHOTS, `${name}.png`) });
}

/// Polls `fn` in the page until it returns a truthy value; that value.
export async function waitInPage(page, fn, arg, { timeout = 30000, what = 'a condition' } = {}) {
  const deadline = Date.now() + timeout;
  let last;
  while (Date.now() < deadline) {
    last = await page.evaluate(fn, arg).catch((e) => ({ error: String(e) }));
    if (last && !last.error) return last;
    await new Promise((r) => setTimeout(r, 200));
  }
  throw new Error(`timed out after ${timeout} ms waiting for ${what} (last: ${JSON.stringify(last)})`);
}

/// Signs in with `key` on a fresh page of `browser` at `url`.
export async function signIn(browser, url, key = ADMIN_KEY) {
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.errors = errors;
  await page.goto(url + '/');
  await page.fill('#key', key);
  await page.click('#signin-button');
  return page;
}

/// Clicks the map canvas at the world point (x, y); with `to`, presses there and releases at `to`.
export async function clickWorld(page, x, y, to) {
  const box = await page.locator('#map').boundingBox();
  const s = await page.evaluate(([wx, wy]) => window.agvUi.map.view.worldToScreen(wx, wy), [x, y]);
  await page.mouse.move(box.x + s.x, box.y + s.y);
  await page.mouse.down();
  if (to) {
    const e = await page.evaluate(([wx, wy]) => window.agvUi.map.view.worldToScreen(wx, wy), to);
    await page.mouse.move(box.x + e.x, box.y + e.y, { steps: 5 });
  }
  await page.mouse.up();
}

/// Signs in on a fresh page and waits until the map, its grid and the site's `vehicles` vehicles
/// (localized) are drawn; the page (a screenshot `name` when that does not come).
export async function openUi(browser, agvd, name, { key = ADMIN_KEY, vehicles = 3, timeout = 30000 } = {}) {
  const page = await signIn(browser, agvd.url, key);
  try {
    await waitInPage(page, (n) => {
      const m = window.agvUi?.map;
      const list = window.agvUi.vehicles;
      return m && m.geometry && m.gridUpdates >= 1 && m.vehicles.length === n && m.frames > 0 &&
        list.length === n && list.every((v) => v.localization?.localized);
    }, vehicles, { timeout, what: `the map and ${vehicles} localized vehicles` });
  } catch (e) {
    await shot(page, name);
    throw e;
  }
  return page;
}

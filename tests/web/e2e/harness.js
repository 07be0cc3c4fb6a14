// What the end-to-end tests stand on: agvd --sim on a free port with a temporary data directory,
// and Debian's chromium driven by playwright-core (no browser download).
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
export const repo = path.resolve(here, '../../..');
export const AGVD = process.env.AGVD || path.join(repo, 'build/bin/agvd');
export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
export const ADMIN_KEY = 'ui-test-admin-key-0123456789';
export const SHOTS = path.join(here, '..', 'screenshots');

/// Starts agvd --sim; resolves with {url, port, stop()} once it serves.
export function startAgvd({ port = 0, dataDir } = {}) {
  const dir = dataDir || mkdtempSync(path.join(tmpdir(), 'agvd-ui-'));
  const proc = spawn(AGVD, ['--sim', '--port', String(port), '--data-dir', dir, '--web-root', path.join(repo, 'web')], {
    env: { ...process.env, AGV_ADMIN_KEY: ADMIN_KEY },
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  let log = '';
  proc.stderr.on('data', (d) => { log = (log + d).slice(-20000); });
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`agvd did not start within 30 s:\n${log}`)), 30000);
    let out = '';
    proc.stdout.on('data', (d) => {
      out += d;
      const m = out.match(/serving (http:\/\/[0-9.]+:(\d+))\//);
      if (m) {
        clearTimeout(timer);
        resolve({
          url: m[1],
          port: Number(m[2]),
          dataDir: dir,
          proc,
          log: () => log,
          stop: () => new Promise((done) => {
            if (proc.exitCode !== null) return done();
            proc.once('exit', () => done());
            proc.kill('SIGTERM');
          }),
          cleanup: () => rmSync(dir, { recursive: true, force: true }),
        });
      }
    });
    proc.once('exit', (code) => {
      clearTimeout(timer);
      reject(new Error(`agvd exited with ${code}:\n${log}`));
    });
  });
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

#!/usr/bin/env node
// Render benchmark of the UI's map (web/js/map.js) in headless chromium: a 1000x1000-cell map,
// 20 vehicles moving every frame, their scans and a 32x32 dirty rectangle at 10 Hz, paths at 1 Hz.
// Prints frame intervals (median, p99, frames over 1.5x the median: visibly dropped), draw and
// patch times. Usage: node tests/web/bench/render-bench.js [--ms 5000]
import { createServer } from 'node:http';
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import { repo, launchBrowser } from '../e2e/harness.js';

const ms = Number(process.argv[process.argv.indexOf('--ms') + 1]) || 5000;
const types = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css' };
const server = createServer(async (req, res) => {
  const file = path.join(repo, path.normalize(decodeURIComponent(new URL(req.url, 'http://x').pathname)));
  if (!file.startsWith(repo)) return res.writeHead(403).end();
  let body;
  try {
    body = await readFile(file);
  } catch {
    return res.writeHead(404).end();
  }
  res.writeHead(200, { 'Content-Type': types[path.extname(file)] || 'application/octet-stream' }).end(body);
});
await new Promise((r) => server.listen(0, '127.0.0.1', r));
const browser = await launchBrowser();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  page.on('pageerror', (e) => { console.error(String(e)); process.exitCode = 1; });
  await page.goto(`http://127.0.0.1:${server.address().port}/tests/web/bench/bench.html?ms=${ms}`);
  const r = await page.waitForFunction(() => window.benchResult, null, { timeout: ms + 30000 }).then((h) => h.jsonValue());
  const q = (a, p) => { const s = [...a].sort((x, y) => x - y); return s[Math.min(s.length - 1, Math.floor(p * s.length))] || 0; };
  const med = q(r.intervals, 0.5);
  const dropped = r.intervals.filter((i) => i > 1.5 * med).length;
  const out = {
    cells: '1000x1000', vehicles: 20, viewport: `${r.width}x${r.height}`, frames: r.intervals.length,
    frameIntervalMs: { median: +med.toFixed(2), p99: +q(r.intervals, 0.99).toFixed(2), max: +Math.max(...r.intervals).toFixed(2) },
    framesOver1_5xMedian: dropped,
    drawMs: { median: +q(r.draws, 0.5).toFixed(2), p99: +q(r.draws, 0.99).toFixed(2) },
    gridPatchMs: { median: +q(r.patches, 0.5).toFixed(3), p99: +q(r.patches, 0.99).toFixed(3) },
  };
  console.log(JSON.stringify(out));
} finally {
  await browser.close();
  server.close();
}

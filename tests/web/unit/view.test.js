// Coordinate transforms of the map (web/js/view.js): world, grid cells, screen.
import test from 'node:test';
import assert from 'node:assert/strict';
import { GridGeometry, View, footprint, dragHeading, trafficText, vehicleColor, VEHICLE_COLORS } from '../../../web/js/view.js';

const near = (a, b, eps = 1e-9) => assert.ok(Math.abs(a - b) <= eps, `${a} != ${b}`);

test('cells: row 0 is the top of the map, as agvd sends grids', () => {
  const g = new GridGeometry({ width: 10, height: 5, resolution: 0.3, origin: [1, 2] });
  const top = g.cellCenter(0, 0);
  near(top.x, 1.15);
  near(top.y, 2 + 4.5 * 0.3);
  const bottom = g.cellCenter(9, 4);
  near(bottom.x, 1 + 9.5 * 0.3);
  near(bottom.y, 2.15);
  assert.deepEqual(g.worldToCell(top.x, top.y), { col: 0, row: 0 });
  assert.deepEqual(g.worldToCell(bottom.x, bottom.y), { col: 9, row: 4 });
  assert.equal(g.worldToCell(0.9, 2.1), null);
  assert.equal(g.worldToCell(1.1, 3.6), null);
  near(g.widthM(), 3);
});

test('screen and world round-trip, y up in the world and down on screen', () => {
  const v = new View(800, 600);
  v.scale = 50;
  v.cx = 10;
  v.cy = 5;
  assert.deepEqual(v.worldToScreen(10, 5), { x: 400, y: 300 });
  const up = v.worldToScreen(10, 6);
  near(up.y, 250);
  const w = v.screenToWorld(123, 456);
  const s = v.worldToScreen(w.x, w.y);
  near(s.x, 123);
  near(s.y, 456);
});

test('zoom keeps the point under the cursor; pan moves with the drag', () => {
  const v = new View(800, 600);
  const before = v.screenToWorld(100, 100);
  v.zoomAt(2.5, 100, 100);
  const after = v.screenToWorld(100, 100);
  near(before.x, after.x, 1e-9);
  near(before.y, after.y, 1e-9);
  near(v.scale, 50);
  const p = v.worldToScreen(3, 3);
  v.pan(10, -20);
  const q = v.worldToScreen(3, 3);
  near(q.x - p.x, 10);
  near(q.y - p.y, -20);
  v.zoomAt(1e9, 0, 0);
  assert.equal(v.scale, 400, 'zoom is bounded');
});

test('fit shows the whole rectangle', () => {
  const v = new View(800, 600);
  v.fit(0, 0, 60, 40, 20);
  const a = v.worldToScreen(0, 0), b = v.worldToScreen(60, 40);
  assert.ok(a.x >= 19.999 && b.x <= 780.001 && b.y >= 19.999 && a.y <= 580.001);
});

test('footprint corners around the pose; drag heading only for a real drag', () => {
  const c = footprint({ x: 1, y: 1, theta: Math.PI / 2 }, 0.8, 0.6);
  near(c[0].x, 1 - 0.3);
  near(c[0].y, 1.4);
  assert.equal(dragHeading({ x: 0, y: 0 }, { x: 0.05, y: 0 }), null);
  near(dragHeading({ x: 0, y: 0 }, { x: 0, y: 1 }), Math.PI / 2);
});

test('traffic in words: waiting names whom, free says nothing', () => {
  assert.equal(trafficText({ state: 'waiting', waitingFor: 'agv-2', claimedCells: [] }), 'waiting for agv-2');
  assert.equal(trafficText({ state: 'waiting', waitingFor: null }), 'waiting');
  assert.equal(trafficText({ state: 'yielding' }), 'yielding');
  assert.equal(trafficText({ state: 'parking' }), 'parking');
  assert.equal(trafficText({ state: 'free', waitingFor: null }), '');
  assert.equal(trafficText(undefined), '');
});

test('each vehicle its own colour, the palette going round', () => {
  assert.notEqual(vehicleColor(0), vehicleColor(1));
  assert.equal(vehicleColor(0), vehicleColor(VEHICLE_COLORS.length));
  assert.match(vehicleColor(3), /^#[0-9a-f]{6}$/);
});

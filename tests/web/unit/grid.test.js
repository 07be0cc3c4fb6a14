// The binary grid frames of /api/v1/stream and the painting of cells (web/js/grid.js).
import test from 'node:test';
import assert from 'node:assert/strict';
import { decodeGridFrame, FrameError, costColor, paintCells, cellPixels, LETHAL, UNKNOWN, INSCRIBED } from '../../../web/js/grid.js';

/// A frame as agvd's StreamHub::gridFrame writes it.
function frame({ seq = 7, mapId = 3, x0 = 0, y0 = 0, w = 2, h = 2, kind = 1, costs } = {}) {
  const b = new Uint8Array(24 + w * h);
  b.set([0x41, 0x47, 0x56, 0x47]);
  const v = new DataView(b.buffer);
  v.setUint32(4, seq, true);
  v.setUint32(8, mapId, true);
  v.setUint16(12, x0, true);
  v.setUint16(14, y0, true);
  v.setUint16(16, w, true);
  v.setUint16(18, h, true);
  b[20] = kind;
  b.set(costs ?? Array.from({ length: w * h }, (_, i) => i), 24);
  return b;
}

test('decodes the header and the cost bytes, little-endian', () => {
  const f = decodeGridFrame(frame({ seq: 0x01020304, mapId: 9, x0: 300, y0: 2, w: 3, h: 1, kind: 1, costs: [0, 254, 255] }).buffer);
  assert.equal(f.seq, 0x01020304);
  assert.equal(f.mapId, 9);
  assert.deepEqual([f.x0, f.y0, f.w, f.h], [300, 2, 3, 1]);
  assert.equal(f.kind, 'update');
  assert.deepEqual([...f.costs], [0, 254, 255]);
  assert.equal(decodeGridFrame(frame({ kind: 0 })).kind, 'snapshot');
});

test('refuses frames that are short, foreign or of the wrong length, saying why', () => {
  assert.throws(() => decodeGridFrame(new Uint8Array(10)), (e) => e instanceof FrameError && /too short/.test(e.message));
  const bad = frame();
  bad[0] = 0x58;
  assert.throws(() => decodeGridFrame(bad), /AGVG/);
  const truncated = frame({ w: 4, h: 4 }).subarray(0, 30);
  assert.throws(() => decodeGridFrame(truncated), /4x4 cells needs 40 bytes, got 30/);
  const long = new Uint8Array(frame().length + 1);
  long.set(frame());
  assert.throws(() => decodeGridFrame(long), /needs 28 bytes, got 29/);
});

test('colours: free white, darker with cost, distinct unknown, dark obstacles', () => {
  assert.deepEqual(costColor(0), [255, 255, 255]);
  assert.ok(costColor(200)[0] < costColor(50)[0], 'costlier is darker');
  assert.ok(costColor(INSCRIBED)[0] < costColor(252)[0]);
  assert.ok(costColor(LETHAL)[0] < costColor(INSCRIBED)[0]);
  const u = costColor(UNKNOWN);
  assert.ok(u[2] > u[0], 'unknown is tinted, not a grey of the cost scale');
});

test('paints only the frame rectangle, at cellPx pixels per cell, lethal cells hatched', () => {
  const gridW = 4, gridH = 3, px = 4;
  const rgba = new Uint8ClampedArray(gridW * px * gridH * px * 4);
  const f = decodeGridFrame(frame({ x0: 1, y0: 1, w: 2, h: 1, costs: [LETHAL, 0] }));
  paintCells(rgba, gridW, px, f);
  const at = (x, y) => Array.from(rgba.subarray((y * gridW * px + x) * 4, (y * gridW * px + x) * 4 + 4));
  assert.deepEqual(at(0, 0), [0, 0, 0, 0], 'outside the rectangle: untouched');
  assert.deepEqual(at(8, 4), [255, 255, 255, 255], 'cell (2, 1) free');
  // Cell (1, 1) lethal: pixels 4..7 x 4..7, two shades in diagonal stripes.
  const shades = new Set();
  for (let y = 4; y < 8; ++y) for (let x = 4; x < 8; ++x) shades.add(at(x, y)[0]);
  assert.equal(shades.size, 2);
  assert.deepEqual(at(12, 4), [0, 0, 0, 0], 'cell (3, 1) untouched');
});

test('a patch painted into its own image matches the same cells painted into the whole grid', () => {
  const gridW = 6, gridH = 4, px = 4;
  const f = decodeGridFrame(frame({ x0: 3, y0: 1, w: 2, h: 2, costs: [LETHAL, 10, UNKNOWN, LETHAL] }));
  const whole = new Uint8ClampedArray(gridW * px * gridH * px * 4);
  paintCells(whole, gridW, px, f);
  const patch = new Uint8ClampedArray(2 * px * 2 * px * 4);
  paintCells(patch, 2, px, f, { x: 0, y: 0 });
  for (let y = 0; y < 2 * px; ++y) {
    for (let x = 0; x < 2 * px; ++x) {
      const a = ((y + px) * gridW * px + x + 3 * px) * 4, b = (y * 2 * px + x) * 4;
      assert.deepEqual([...whole.subarray(a, a + 4)], [...patch.subarray(b, b + 4)], `pixel ${x},${y}`);
    }
  }
});

test('the offscreen image stays bounded for big maps', () => {
  assert.equal(cellPixels(200, 134), 6);
  assert.equal(cellPixels(1000, 1000), 2);
  assert.equal(cellPixels(5000, 10), 1);
});

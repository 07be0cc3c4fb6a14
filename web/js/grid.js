// The cost grid: decoding the stream's binary frames and painting cells into an RGBA buffer.
// Pure functions (no DOM), tested with node's test runner.

export const FREE = 0;
export const INSCRIBED = 253;
export const LETHAL = 254;
export const UNKNOWN = 255;

export class FrameError extends Error {}

/// Decodes a binary grid frame of /api/v1/stream:
/// "AGVG", seq u32 @4, map id u32 @8, x0 y0 w h u16 @12..19, kind u8 @20 (0 snapshot, 1 update),
/// cost bytes (rows from the top) from byte 24. All little-endian.
export function decodeGridFrame(buffer) {
  const bytes = buffer instanceof Uint8Array ? buffer : new Uint8Array(buffer);
  if (bytes.length < 24) throw new FrameError(`grid frame too short: ${bytes.length} bytes, the header alone is 24`);
  if (bytes[0] !== 0x41 || bytes[1] !== 0x47 || bytes[2] !== 0x56 || bytes[3] !== 0x47) {
    throw new FrameError('not a grid frame: it does not start with "AGVG"');
  }
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const frame = {
    seq: view.getUint32(4, true),
    mapId: view.getUint32(8, true),
    x0: view.getUint16(12, true),
    y0: view.getUint16(14, true),
    w: view.getUint16(16, true),
    h: view.getUint16(18, true),
    kind: bytes[20] === 0 ? 'snapshot' : 'update',
  };
  const need = 24 + frame.w * frame.h;
  if (bytes.length !== need) {
    throw new FrameError(`grid frame of ${frame.w}x${frame.h} cells needs ${need} bytes, got ${bytes.length}`);
  }
  frame.costs = bytes.subarray(24, need);
  return frame;
}

/// The colour of a cost as in the paper's Fig. 7: free white, darker with cost, the inscribed
/// zone dark grey, unknown a pale blue. Lethal cells are hatched by paintCells.
export function costColor(cost) {
  if (cost === UNKNOWN) return [205, 216, 232];
  if (cost === LETHAL) return [40, 40, 40];
  if (cost === INSCRIBED) return [110, 110, 110];
  if (cost === FREE) return [255, 255, 255];
  const g = Math.round(250 - (cost / 252) * 120);  // 1..252: 250 down to 130
  return [g, g, Math.min(255, g + 6)];
}

/// Paints a rectangle of cells into `rgba`, an image `rowCells` cells (of cellPx pixels) wide,
/// with the frame's first cell at cell (`at.x`, `at.y`) of that image: the whole grid's image by
/// default, or an image of just the rectangle with at = {x: 0, y: 0}. Lethal cells are hatched
/// with diagonal stripes in the grid's own pixel coordinates, so that patches line up.
export function paintCells(rgba, rowCells, cellPx, frame, at = { x: frame.x0, y: frame.y0 }) {
  const rowPx = rowCells * cellPx;
  const lethalLight = [150, 150, 150];
  for (let r = 0; r < frame.h; ++r) {
    for (let c = 0; c < frame.w; ++c) {
      const cost = frame.costs[r * frame.w + c];
      const base = costColor(cost);
      const px0 = (at.x + c) * cellPx, py0 = (at.y + r) * cellPx;
      const gx = (frame.x0 + c) * cellPx, gy = (frame.y0 + r) * cellPx;
      for (let dy = 0; dy < cellPx; ++dy) {
        let i = ((py0 + dy) * rowPx + px0) * 4;
        for (let dx = 0; dx < cellPx; ++dx, i += 4) {
          let col = base;
          if (cost === LETHAL && cellPx >= 3 && ((gx + dx + gy + dy) % 4) >= 2) col = lethalLight;
          rgba[i] = col[0];
          rgba[i + 1] = col[1];
          rgba[i + 2] = col[2];
          rgba[i + 3] = 255;
        }
      }
    }
  }
}

/// Pixels per cell for the offscreen image of a grid: the image stays under ~2400 px a side.
export function cellPixels(width, height) {
  return Math.max(1, Math.min(6, Math.floor(2400 / Math.max(width, height, 1))));
}

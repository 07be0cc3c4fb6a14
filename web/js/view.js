// Coordinates: the world (metres, y up), the grid (cells, row 0 at the top, as agvd sends them)
// and the screen (canvas pixels, y down). Pure, tested with node's test runner.

/// The grid's geometry from the stream's grid snapshot: {width, height, resolution, origin: [x, y]}.
export class GridGeometry {
  constructor({ width, height, resolution, origin }) {
    this.width = width;
    this.height = height;
    this.resolution = resolution;
    this.originX = origin ? origin[0] : 0;
    this.originY = origin ? origin[1] : 0;
  }
  /// The world position of a cell's centre.
  cellCenter(col, row) {
    return {
      x: this.originX + (col + 0.5) * this.resolution,
      y: this.originY + (this.height - 1 - row + 0.5) * this.resolution,
    };
  }
  /// The cell a world point lies in, or null outside the grid.
  worldToCell(x, y) {
    const col = Math.floor((x - this.originX) / this.resolution);
    const row = this.height - 1 - Math.floor((y - this.originY) / this.resolution);
    if (col < 0 || row < 0 || col >= this.width || row >= this.height) return null;
    return { col, row };
  }
  widthM() { return this.width * this.resolution; }
  heightM() { return this.height * this.resolution; }
}

/// The camera: `scale` pixels per metre, (`cx`, `cy`) the world point at the canvas centre.
export class View {
  constructor(width = 800, height = 600) {
    this.width = width;
    this.height = height;
    this.scale = 20;
    this.cx = 0;
    this.cy = 0;
  }
  resize(width, height) {
    this.width = width;
    this.height = height;
  }
  worldToScreen(x, y) {
    return { x: this.width / 2 + (x - this.cx) * this.scale, y: this.height / 2 - (y - this.cy) * this.scale };
  }
  screenToWorld(sx, sy) {
    return { x: this.cx + (sx - this.width / 2) / this.scale, y: this.cy - (sy - this.height / 2) / this.scale };
  }
  /// Drags the world by (dx, dy) screen pixels.
  pan(dx, dy) {
    this.cx -= dx / this.scale;
    this.cy += dy / this.scale;
  }
  /// Zooms by `factor` keeping the world point under (sx, sy) where it is.
  zoomAt(factor, sx, sy) {
    const before = this.screenToWorld(sx, sy);
    this.scale = Math.min(400, Math.max(0.5, this.scale * factor));
    const after = this.screenToWorld(sx, sy);
    this.cx += before.x - after.x;
    this.cy += before.y - after.y;
  }
  /// Shows the rectangle [x0, x1] x [y0, y1] whole, with `margin` pixels around it.
  fit(x0, y0, x1, y1, margin = 20) {
    const w = Math.max(1e-6, x1 - x0), h = Math.max(1e-6, y1 - y0);
    this.scale = Math.max(0.5, Math.min((this.width - 2 * margin) / w, (this.height - 2 * margin) / h));
    this.cx = (x0 + x1) / 2;
    this.cy = (y0 + y1) / 2;
  }
  centerOn(x, y) {
    this.cx = x;
    this.cy = y;
  }
}

/// The four corners of a vehicle's footprint (length along its heading, width across) in the world.
export function footprint(pose, length = 0.8, width = 0.6) {
  const c = Math.cos(pose.theta), s = Math.sin(pose.theta);
  const hl = length / 2, hw = width / 2;
  return [[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]].map(([bx, by]) => ({
    x: pose.x + c * bx - s * by,
    y: pose.y + s * bx + c * by,
  }));
}

/// The heading from a press at `from` dragged to `to` (world points); null for a mere click.
export function dragHeading(from, to, minM = 0.2) {
  const dx = to.x - from.x, dy = to.y - from.y;
  if (Math.hypot(dx, dy) < minM) return null;
  return Math.atan2(dy, dx);
}

/// A vehicle's own colour (its claimed cells and label), by its place in the fleet's list.
export const VEHICLE_COLORS = ['#1565c0', '#2e7d32', '#6a1b9a', '#ef6c00', '#00838f', '#ad1457', '#558b2f', '#4e342e'];
export function vehicleColor(index) {
  return VEHICLE_COLORS[((index % VEHICLE_COLORS.length) + VEHICLE_COLORS.length) % VEHICLE_COLORS.length];
}

/// What traffic control says of a vehicle, in words ('' when it is free): "waiting for agv-2",
/// "yielding", "parking".
export function trafficText(traffic) {
  if (!traffic || !traffic.state || traffic.state === 'free') return '';
  if (traffic.state === 'waiting') return traffic.waitingFor ? `waiting for ${traffic.waitingFor}` : 'waiting';
  if (traffic.state === 'yielding') return 'yielding';
  if (traffic.state === 'parking') return 'parking';
  return traffic.state;
}

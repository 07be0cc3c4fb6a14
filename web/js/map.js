// The live map on a canvas: the grid drawn once into offscreen tiles and patched with the
// stream's dirty rectangles; stations, vehicles, paths, trails, scans and recent changes drawn
// over it each animation frame, only when something changed.

import { cellPixels, paintCells } from './grid.js';
import { GridGeometry, View, footprint, trafficText, vehicleColor } from './view.js';

const TILE_PX = 256;

export const STATE_COLORS = {
  idle: '#546e7a',
  moving: '#2e7d32',
  paused: '#f9a825',
  blocked: '#ef6c00',
  error: '#c62828',
  offline: '#9e9e9e',
};

export class MapView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.view = new View(canvas.clientWidth || 800, canvas.clientHeight || 600);
    this.geometry = null;
    this.offscreen = null;
    this.image = null;
    this.cellPx = 1;
    this.vehicles = [];
    this.paths = new Map();      // vehicle id -> [[x, y], ...]
    this.trails = new Map();     // vehicle id -> [{x, y}, ...]
    this.scans = new Map();      // vehicle id -> [[x, y], ...]
    this.stations = [];
    this.flashes = [];           // {x0, y0, w, h, until} recently changed rectangles (cells)
    this.goalMarker = null;      // {x, y, theta}
    this.layers = { grid: true, stations: true, claims: true, paths: true, trails: true, scans: true, changes: true };
    this.follow = null;          // vehicle id
    this.dirty = true;
    this.fitted = false;
    this.frames = 0;
    this.resize();
    // The canvas changes size with the layout (panels filling, the window): keep the view's
    // size that of the canvas, or clicks land beside where they are drawn.
    new ResizeObserver(() => this.resize()).observe(canvas);
    const loop = () => {
      if (this.follow) {
        const v = this.vehicles.find((x) => x.id === this.follow);
        if (v) {
          this.view.centerOn(v.pose.x, v.pose.y);
          this.dirty = true;
        }
      }
      if (this.flashes.length) this.dirty = true;
      if (this.dirty) this.draw();
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  resize() {
    const r = this.canvas.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    this.canvas.width = Math.max(1, Math.round(r.width * dpr));
    this.canvas.height = Math.max(1, Math.round(r.height * dpr));
    this.dpr = dpr;
    this.view.resize(r.width, r.height);
    this.dirty = true;
  }

  /// A grid snapshot: the geometry (text frame), then the cells (binary frame).
  setGeometry(meta) {
    const fresh = !this.geometry || this.geometry.width !== meta.width || this.geometry.height !== meta.height;
    this.geometry = new GridGeometry(meta);
    if (fresh) {
      // The grid's image in tiles of TILE_PX: a canvas drawn from and then changed is copied
      // whole by the browser (about 50 ms for a 2000 px square here), so each change should
      // touch a small canvas.
      this.cellPx = cellPixels(meta.width, meta.height);
      const wPx = meta.width * this.cellPx, hPx = meta.height * this.cellPx;
      this.tiles = [];
      for (let ty = 0; ty * TILE_PX < hPx; ++ty) {
        for (let tx = 0; tx * TILE_PX < wPx; ++tx) {
          const canvas = document.createElement('canvas');
          canvas.width = Math.min(TILE_PX, wPx - tx * TILE_PX);
          canvas.height = Math.min(TILE_PX, hPx - ty * TILE_PX);
          this.tiles.push({ x: tx * TILE_PX, y: ty * TILE_PX, canvas, ctx: canvas.getContext('2d') });
        }
      }
      this.offscreen = { width: wPx, height: hPx };
    }
    if (!this.fitted) this.fit();
  }

  /// Patches the cells of a grid frame into the offscreen image: an image of just that rectangle
  /// is painted and put there (a dirty rectangle of a whole-map image would copy the whole map).
  applyGrid(frame) {
    if (!this.geometry || !this.offscreen) return;
    const g = this.geometry;
    if (frame.x0 + frame.w > g.width || frame.y0 + frame.h > g.height) return;  // another map's frame
    const p = this.cellPx;
    const patch = new ImageData(frame.w * p, frame.h * p);
    paintCells(patch.data, frame.w, p, frame, { x: 0, y: 0 });
    const x0 = frame.x0 * p, y0 = frame.y0 * p, x1 = x0 + frame.w * p, y1 = y0 + frame.h * p;
    for (const t of this.tiles) {
      const ix0 = Math.max(x0, t.x), iy0 = Math.max(y0, t.y);
      const ix1 = Math.min(x1, t.x + t.canvas.width), iy1 = Math.min(y1, t.y + t.canvas.height);
      if (ix0 >= ix1 || iy0 >= iy1) continue;
      // The patch placed relative to the tile, only its overlap with the tile put.
      t.ctx.putImageData(patch, x0 - t.x, y0 - t.y, ix0 - x0, iy0 - y0, ix1 - ix0, iy1 - iy0);
    }
    if (frame.kind === 'update') this.flashes.push({ ...frame, costs: null, until: performance.now() + 1500 });
    this.gridUpdates = (this.gridUpdates || 0) + 1;
    this.dirty = true;
  }

  fit() {
    if (!this.geometry) return;
    const g = this.geometry;
    this.view.fit(g.originX, g.originY, g.originX + g.widthM(), g.originY + g.heightM());
    this.fitted = true;
    this.dirty = true;
  }

  setVehicles(list) {
    this.vehicles = list;
    for (const v of list) {
      const trail = this.trails.get(v.id) || [];
      const last = trail[trail.length - 1];
      if (!last || Math.hypot(last.x - v.pose.x, last.y - v.pose.y) > 0.05) trail.push({ x: v.pose.x, y: v.pose.y });
      if (trail.length > 4000) trail.splice(0, trail.length - 4000);
      this.trails.set(v.id, trail);
    }
    this.dirty = true;
  }

  clearTrail(id) {
    this.trails.set(id, []);
    this.dirty = true;
  }

  setPath(id, path) {
    this.paths.set(id, path);
    this.dirty = true;
  }

  setScan(id, points) {
    this.scans.set(id, points);
    this.dirty = true;
  }

  setStations(list) {
    this.stations = list;
    this.dirty = true;
  }

  setLayer(name, on) {
    this.layers[name] = on;
    this.dirty = true;
  }

  polyline(points, style, width, dash) {
    if (!points || points.length < 2) return;
    const c = this.ctx;
    c.beginPath();
    points.forEach((p, i) => {
      const s = this.view.worldToScreen(p.x ?? p[0], p.y ?? p[1]);
      if (i === 0) c.moveTo(s.x, s.y); else c.lineTo(s.x, s.y);
    });
    c.strokeStyle = style;
    c.lineWidth = width;
    c.setLineDash(dash || []);
    c.stroke();
    c.setLineDash([]);
  }

  draw() {
    this.dirty = false;
    this.frames++;
    const c = this.ctx, v = this.view;
    c.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    c.fillStyle = '#eceff1';
    c.fillRect(0, 0, v.width, v.height);
    const g = this.geometry;
    if (g && this.tiles && this.layers.grid) {
      const tl = v.worldToScreen(g.originX, g.originY + g.heightM());
      const k = (g.resolution * v.scale) / this.cellPx;  // screen pixels per image pixel
      c.imageSmoothingEnabled = false;
      for (const t of this.tiles) {
        const sx = tl.x + t.x * k, sy = tl.y + t.y * k, sw = t.canvas.width * k, sh = t.canvas.height * k;
        if (sx > v.width || sy > v.height || sx + sw < 0 || sy + sh < 0) continue;  // off screen
        c.drawImage(t.canvas, sx, sy, sw, sh);
      }
    }
    const now = performance.now();
    this.flashes = this.flashes.filter((f) => f.until > now);
    if (g && this.layers.changes) {
      for (const f of this.flashes) {
        const a = g.cellCenter(f.x0, f.y0);
        const s = v.worldToScreen(a.x - g.resolution / 2, a.y + g.resolution / 2);
        c.fillStyle = `rgba(255, 193, 7, ${0.6 * (f.until - now) / 1500})`;
        c.fillRect(s.x, s.y, f.w * g.resolution * v.scale, f.h * g.resolution * v.scale);
      }
    }
    if (this.layers.stations) {
      c.font = '12px system-ui, sans-serif';
      for (const st of this.stations) {
        const s = v.worldToScreen(st.pose.x, st.pose.y);
        c.fillStyle = '#6a1b9a';
        c.beginPath();
        c.arc(s.x, s.y, 4, 0, 2 * Math.PI);
        c.fill();
        c.fillText(st.name, s.x + 6, s.y - 6);
      }
    }
    if (g && this.layers.claims) {
      // Traffic control's claims: the cells each vehicle holds, in its colour.
      const cell = g.resolution * v.scale;
      this.vehicles.forEach((veh, i) => {
        const cells = veh.traffic?.claimedCells;
        if (!cells || !cells.length) return;
        c.fillStyle = vehicleColor(i);
        c.globalAlpha = 0.22;
        for (const [col, row] of cells) {
          const m = g.cellCenter(col, row);
          const s = v.worldToScreen(m.x - g.resolution / 2, m.y + g.resolution / 2);
          c.fillRect(s.x, s.y, cell, cell);
        }
        c.globalAlpha = 1;
      });
    }
    if (this.layers.trails) for (const [, t] of this.trails) this.polyline(t, '#43a047', 2);
    if (this.layers.paths) for (const [, p] of this.paths) this.polyline(p, '#1565c0', 3, [1, 6]);
    if (this.layers.scans) {
      c.fillStyle = '#d81b60';
      for (const [, pts] of this.scans) {
        for (const p of pts) {
          const s = v.worldToScreen(p[0], p[1]);
          c.fillRect(s.x - 1, s.y - 1, 2, 2);
        }
      }
    }
    if (this.goalMarker) {
      const s = v.worldToScreen(this.goalMarker.x, this.goalMarker.y);
      c.strokeStyle = '#1565c0';
      c.lineWidth = 2;
      c.beginPath();
      c.arc(s.x, s.y, 8, 0, 2 * Math.PI);
      c.stroke();
      if (this.goalMarker.theta !== undefined && this.goalMarker.theta !== null) {
        c.beginPath();
        c.moveTo(s.x, s.y);
        c.lineTo(s.x + 16 * Math.cos(this.goalMarker.theta), s.y - 16 * Math.sin(this.goalMarker.theta));
        c.stroke();
      }
    }
    for (const veh of this.vehicles) {
      const corners = footprint(veh.pose, veh.size?.lengthM, veh.size?.widthM).map((p) => v.worldToScreen(p.x, p.y));
      c.beginPath();
      corners.forEach((p, i) => (i ? c.lineTo(p.x, p.y) : c.moveTo(p.x, p.y)));
      c.closePath();
      c.fillStyle = STATE_COLORS[veh.state] || '#546e7a';
      c.globalAlpha = 0.85;
      c.fill();
      c.globalAlpha = 1;
      c.strokeStyle = '#263238';
      c.lineWidth = 1;
      c.stroke();
      const centre = v.worldToScreen(veh.pose.x, veh.pose.y);
      const nose = v.worldToScreen(veh.pose.x + 0.5 * Math.cos(veh.pose.theta), veh.pose.y + 0.5 * Math.sin(veh.pose.theta));
      c.beginPath();
      c.moveTo(centre.x, centre.y);
      c.lineTo(nose.x, nose.y);
      c.strokeStyle = '#fff';
      c.lineWidth = 2;
      c.stroke();
      c.fillStyle = '#263238';
      c.font = '12px system-ui, sans-serif';
      c.fillText(veh.id, centre.x + 10, centre.y + 16);
      const traffic = trafficText(veh.traffic);
      if (traffic) {
        c.fillStyle = '#b71c1c';
        c.fillText(traffic, centre.x + 10, centre.y + 30);
      }
    }
  }
}

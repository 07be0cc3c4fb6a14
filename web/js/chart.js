// The tracking error of the current or last mission over time, with the +-5 cm band of the
// seed paper's Fig. 9.

export function drawTrackingChart(canvas, samples, limitM = 0.05) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth || 300, h = canvas.clientHeight || 100;
  canvas.width = Math.round(w * dpr);
  canvas.height = Math.round(h * dpr);
  const c = canvas.getContext('2d');
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.fillStyle = '#fafafa';
  c.fillRect(0, 0, w, h);
  const top = Math.max(limitM * 2, ...samples.map((s) => s.e));
  const y = (e) => h - 14 - (e / top) * (h - 20);
  c.strokeStyle = '#c62828';
  c.setLineDash([4, 3]);
  c.beginPath();
  c.moveTo(30, y(limitM));
  c.lineTo(w, y(limitM));
  c.stroke();
  c.setLineDash([]);
  c.fillStyle = '#555';
  c.font = '10px system-ui, sans-serif';
  c.fillText(`${(limitM * 100).toFixed(0)} cm`, 2, y(limitM) + 3);
  c.fillText('0', 2, y(0) + 3);
  if (samples.length < 2) return;
  const t0 = samples[0].t, t1 = samples[samples.length - 1].t;
  const x = (t) => 30 + ((t - t0) / Math.max(1e-3, t1 - t0)) * (w - 34);
  c.strokeStyle = '#1565c0';
  c.lineWidth = 1.5;
  c.beginPath();
  samples.forEach((s, i) => (i ? c.lineTo(x(s.t), y(s.e)) : c.moveTo(x(s.t), y(s.e))));
  c.stroke();
  c.fillText(`${((t1 - t0) / 1000).toFixed(0)} s`, w - 28, h - 2);
}

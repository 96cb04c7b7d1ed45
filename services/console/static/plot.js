// A small trace plot on a canvas: a few series of (t, value) over a sliding window, y scaled to fit.
// Written for this console; no library.
"use strict";

class TracePlot {
  constructor(canvas, { windowS = 20, unit = "", series = [], minSpan = 0.1 } = {}) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.windowS = windowS;
    this.unit = unit;
    this.minSpan = minSpan; // the smallest y range shown: a steady trace is a line, not magnified noise
    this.series = series.map((s) => ({ ...s, t: [], v: [] }));
    this.dirty = true;
  }

  // Add one sample of every series at time t (values in the order of the series).
  push(t, values) {
    const last = this.series[0].t.length ? this.series[0].t[this.series[0].t.length - 1] : -Infinity;
    if (t < last) this.clear(); // a new coil: its clock starts again
    values.forEach((value, i) => {
      const s = this.series[i];
      s.t.push(t);
      s.v.push(value);
      while (s.t.length && s.t[0] < t - this.windowS) {
        s.t.shift();
        s.v.shift();
      }
    });
    this.dirty = true;
  }

  clear() {
    for (const s of this.series) {
      s.t.length = 0;
      s.v.length = 0;
    }
    this.dirty = true;
  }

  range() {
    let lo = Infinity;
    let hi = -Infinity;
    for (const s of this.series) {
      for (const v of s.v) {
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    if (!isFinite(lo)) return [0, 1];
    const span = Math.max((hi - lo) * 1.2, this.minSpan);
    const mid = (hi + lo) / 2;
    return [mid - span / 2, mid + span / 2];
  }

  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const { ctx, canvas } = this;
    const w = canvas.width;
    const h = canvas.height;
    const left = 52;
    const bottom = h - 14;
    ctx.clearRect(0, 0, w, h);
    ctx.fillStyle = "#10161c";
    ctx.fillRect(0, 0, w, h);
    const ts = this.series[0].t;
    if (!ts.length) return;
    const tEnd = ts[ts.length - 1];
    const tStart = tEnd - this.windowS;
    const [lo, hi] = this.range();
    const decimals = Math.max(0, Math.min(4, 1 - Math.floor(Math.log10((hi - lo) / 3))));
    const x = (t) => left + ((t - tStart) / this.windowS) * (w - left - 4);
    const y = (v) => 4 + (1 - (v - lo) / (hi - lo)) * (bottom - 4);
    ctx.strokeStyle = "#2a343d";
    ctx.fillStyle = "#8a98a5";
    ctx.font = "10px sans-serif";
    ctx.lineWidth = 1;
    for (let i = 0; i <= 3; i++) {
      const v = lo + ((hi - lo) * i) / 3;
      ctx.beginPath();
      ctx.moveTo(left, y(v));
      ctx.lineTo(w, y(v));
      ctx.stroke();
      ctx.fillText(v.toFixed(decimals), 2, y(v) + 3);
    }
    ctx.fillText(`${tStart.toFixed(1)} s`, left, h - 2);
    ctx.fillText(`${tEnd.toFixed(1)} s`, w - 44, h - 2);
    ctx.fillText(this.unit, left + 4, 12);
    this.series.forEach((s, i) => {
      ctx.strokeStyle = s.color;
      ctx.setLineDash(s.dash || []);
      ctx.lineWidth = s.width || 1.5;
      ctx.beginPath();
      for (let k = 0; k < s.t.length; k++) {
        const px = x(s.t[k]);
        const py = y(s.v[k]);
        if (k === 0) ctx.moveTo(px, py);
        else ctx.lineTo(px, py);
      }
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = s.color;
      ctx.fillText(s.name, w - 46 * (this.series.length - i), 12);
    });
  }
}

window.TracePlot = TracePlot;

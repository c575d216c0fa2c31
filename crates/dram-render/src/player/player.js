// dram-render player: plays a dyadic session (the avatar's forecast and the
// interlocutor) from the JSON payload in #dram-data. No network, no libraries.
// The projection mirrors crates/dram-render/src/view.rs.
(function () {
  'use strict';

  // ---------------------------------------------------------------- errors
  const errors = [];
  const status = { ok: false, errors: errors };
  function report(msg) {
    errors.push(String(msg));
    const el = document.getElementById('status');
    if (el) el.textContent = JSON.stringify(status);
    const n = document.getElementById('notice');
    if (n) { n.textContent = 'Player error: ' + msg; n.hidden = false; }
  }
  window.addEventListener('error', function (e) {
    report('error: ' + (e.message || e.type) + (e.filename ? ' (' + e.filename + ':' + e.lineno + ')' : ''));
  });
  window.addEventListener('unhandledrejection', function (e) {
    report('unhandled rejection: ' + (e.reason && e.reason.message ? e.reason.message : e.reason));
  });
  const consoleError = console.error.bind(console);
  console.error = function () {
    report('console.error: ' + Array.prototype.join.call(arguments, ' '));
    consoleError.apply(null, arguments);
  };

  const D = JSON.parse(document.getElementById('dram-data').textContent);
  const TEST = /^#test\b/.test(location.hash);
  // In the self-test, audio drives the clock only when asked (#test&audio=1).
  const TEST_AUDIO = TEST && /[&?]audio=1\b/.test(location.hash);
  const T = D.frames, FPS = D.fps, DUR = T / FPS;
  const S = D.style;
  const $ = function (id) { return document.getElementById(id); };

  // -------------------------------------------------------------- decoding
  function b64bytes(s) {
    const bin = atob(s);
    const u = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
    return u;
  }
  function decodeI16(s, q) {
    const b = b64bytes(s);
    const dv = new DataView(b.buffer);
    const n = b.length >> 1;
    const f = new Float32Array(n);
    for (let i = 0; i < n; i++) f[i] = dv.getInt16(2 * i, true) * q;
    return f;
  }
  const figs = D.figures.map(function (f) {
    const pts = decodeI16(f.data, D.quantum);
    return Object.assign({}, f, { pts: pts, nd: f.dynamic, np: f.dynamic + f.statics.length, data: null });
  });
  const byId = {};
  figs.forEach(function (f) { byId[f.id] = f; });

  // ------------------------------------------------------------ projection
  const cam0 = { azim: D.view.azim_deg, elev: D.view.elev_deg };
  const cam = { azim: cam0.azim, elev: cam0.elev, dist: D.view.dist };
  function local(f, t, i, out) {
    if (i < f.nd) {
      const k = (t * f.nd + i) * 3;
      out[0] = f.pts[k]; out[1] = f.pts[k + 1]; out[2] = f.pts[k + 2];
    } else {
      const s = f.statics[i - f.nd];
      out[0] = s[0]; out[1] = s[1]; out[2] = s[2];
    }
    return out;
  }
  function project(f, p) {
    const sy = Math.sin(f.yaw), cy = Math.cos(f.yaw);
    const wx = cy * p[0] + sy * p[2] + f.x, wy = p[1], wz = -sy * p[0] + cy * p[2];
    const a = cam.azim * Math.PI / 180, e = cam.elev * Math.PI / 180;
    const sa = Math.sin(a), ca = Math.cos(a), se = Math.sin(e), ce = Math.cos(e);
    const x = ca * wx + sa * wz, z = -sa * wx + ca * wz;
    const y = wy * ce - z * se, depth = z * ce + wy * se;
    const k = cam.dist / Math.max(cam.dist - depth, 1e-3 * cam.dist);
    return { x: x * k, y: y * k, depth: depth };
  }
  const tmp = [0, 0, 0];
  function projectFrame(f, t) {
    const out = new Array(f.np);
    for (let i = 0; i < f.np; i++) out[i] = project(f, local(f, t, i, tmp));
    return out;
  }
  function makeFit(box, left, top, width, height) {
    const w = Math.max(box[1] - box[0], 1e-9), h = Math.max(box[3] - box[2], 1e-9);
    const scale = Math.min(width / w, height / h);
    return {
      scale: scale,
      ox: left + 0.5 * width - scale * 0.5 * (box[0] + box[1]),
      oy: top + 0.5 * height + scale * 0.5 * (box[2] + box[3]),
    };
  }

  // --------------------------------------------------------------- colours
  function rgb(hex) { return [1, 3, 5].map(function (i) { return parseInt(hex.slice(i, i + 2), 16); }); }
  function mixHex(a, b, t) {
    const x = rgb(a), y = rgb(b);
    return 'rgb(' + [0, 1, 2].map(function (k) { return Math.round(x[k] + (y[k] - x[k]) * t); }).join(',') + ')';
  }
  function farFade(rel) { return Math.min(1, Math.max(0, -rel / S.far_depth)) * S.far_fade; }

  // ----------------------------------------------------------------- state
  const ui = {
    ghost: !!byId.ghost && D.options.ghost,
    earlier: D.options.earlier,
    hidden: {},
    reactionsOnly: D.options.reactions_only,
  };
  (D.options.hidden_events || []).forEach(function (k) { ui.hidden[k] = true; });
  // Without audio the clock counts the time the page is visible, in full
  // however far apart the ticks are (a slow machine keeps real time), and
  // none of the time it is hidden (requestAnimationFrame stops in a
  // background tab: coming back must not jump by the time away).
  const clock = { playing: false, rate: 1, t: 0, lastNow: 0, away: document.hidden };
  function frameAt(t) { return Math.min(T - 1, Math.max(0, Math.floor(t * FPS + 1e-6))); }
  // master: the track that set the clock at the last tick, -1 for the wall clock.
  const stats = { ticks: 0, draws: 0, lastDrawn: -1, audioTicks: 0, master: -1 };

  // ------------------------------------------------------------ the stage
  const stage = $('stage');
  const sctx = stage.getContext('2d');
  let SW = 0, SH = 0, fit = null, dpr = 1;
  function resizeStage() {
    dpr = window.devicePixelRatio || 1;
    SW = stage.clientWidth; SH = stage.clientHeight;
    stage.width = Math.round(SW * dpr); stage.height = Math.round(SH * dpr);
    const top = 50, bottom = 54;
    fit = makeFit(D.view.box, 12, top, SW - 24, Math.max(20, SH - top - bottom));
  }
  function px(p) { return [fit.ox + fit.scale * p.x, fit.oy - fit.scale * p.y]; }

  function drawFigure(f, t, style) {
    const P = projectFrame(f, t).map(function (p) { return { xy: px(p), depth: p.depth }; });
    const root = P[f.nd];
    const lw = style.width;
    const ctx = sctx;
    ctx.lineCap = 'round'; ctx.lineJoin = 'round';
    let head = null;
    if (f.head) {
      const b = P[f.head.base].xy, tp = P[f.head.tip].xy, ne = P[f.head.nose].xy;
      const c = [(b[0] + tp[0]) / 2, (b[1] + tp[1]) / 2];
      const reach = D.nose_reach;
      head = { c: c, r: f.head.radius * fit.scale, ns: [c[0] + (ne[0] - c[0]) / reach, c[1] + (ne[1] - c[1]) / reach], ne: ne };
    }
    if (style.alpha !== null) {
      // Translucent: one path, so overlapping bones do not darken.
      ctx.save();
      ctx.globalAlpha = style.alpha;
      ctx.strokeStyle = style.color; ctx.fillStyle = style.color;
      ctx.lineWidth = lw;
      ctx.beginPath();
      f.bones.forEach(function (bn) { const a = P[bn[0]].xy, b = P[bn[1]].xy; ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); });
      ctx.stroke();
      if (head) {
        ctx.lineWidth = 0.6 * lw;
        ctx.beginPath();
        ctx.moveTo(head.c[0] + head.r, head.c[1]);
        ctx.arc(head.c[0], head.c[1], head.r, 0, 2 * Math.PI);
        ctx.moveTo(head.ns[0], head.ns[1]); ctx.lineTo(head.ne[0], head.ne[1]);
        ctx.stroke();
      }
      ctx.beginPath();
      f.hands.forEach(function (h) { const q = P[h].xy; ctx.moveTo(q[0] + 0.75 * lw, q[1]); ctx.arc(q[0], q[1], 0.75 * lw, 0, 2 * Math.PI); });
      ctx.fill();
      ctx.restore();
      return;
    }
    const order = f.bones.map(function (bn, k) { return [0.5 * (P[bn[0]].depth + P[bn[1]].depth), k]; });
    order.sort(function (a, b) { return a[0] - b[0] || a[1] - b[1]; });
    ctx.lineWidth = lw;
    order.forEach(function (o) {
      const bn = f.bones[o[1]], a = P[bn[0]].xy, b = P[bn[1]].xy;
      ctx.strokeStyle = mixHex(style.color, S.bg, farFade(o[0] - root.depth));
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    });
    f.hands.forEach(function (h) {
      const q = P[h];
      ctx.fillStyle = mixHex(style.color, S.bg, farFade(q.depth - root.depth));
      ctx.beginPath(); ctx.arc(q.xy[0], q.xy[1], 0.75 * lw, 0, 2 * Math.PI); ctx.fill();
    });
    if (head) {
      ctx.fillStyle = mixHex(style.color, S.bg, 0.88);
      ctx.strokeStyle = style.color;
      ctx.lineWidth = 0.6 * lw;
      ctx.beginPath(); ctx.arc(head.c[0], head.c[1], head.r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(head.ns[0], head.ns[1]); ctx.lineTo(head.ne[0], head.ne[1]); ctx.stroke();
    }
  }

  function fmtTime(t) {
    // Rounded to hundredths first, so that 9.996 s reads 0:10.00, not 0:010.00.
    const c = Math.round(t * 100), m = Math.floor(c / 6000), s = (c - 6000 * m) / 100;
    return m + ':' + (s < 10 ? '0' : '') + s.toFixed(2);
  }

  function drawStage(frame) {
    const ctx = sctx;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = S.bg; ctx.fillRect(0, 0, SW, SH);
    const u = Math.max(0.6, Math.min(1.6, SW / 900));
    const second = Math.round(FPS);
    // Floor shadows under the two people.
    ['forecast', 'human'].forEach(function (id) {
      const f = byId[id]; if (!f) return;
      const r = px(project(f, f.statics[0]));
      const g = ctx.createRadialGradient(r[0], r[1], 0, r[0], r[1], 90 * u);
      g.addColorStop(0, 'rgba(0,0,0,0.045)'); g.addColorStop(1, 'rgba(0,0,0,0)');
      ctx.fillStyle = g; ctx.fillRect(r[0] - 90 * u, r[1] - 90 * u, 180 * u, 180 * u);
    });
    if (ui.earlier && frame >= second) {
      ['forecast', 'human'].forEach(function (id) {
        const f = byId[id]; if (f) drawFigure(f, frame - second, { color: f.color, alpha: S.earlier_alpha, width: 3.2 * u });
      });
    }
    if (ui.ghost && byId.ghost) drawFigure(byId.ghost, frame, { color: S.ghost, alpha: S.ghost_alpha, width: 4.2 * u });
    ['forecast', 'human'].forEach(function (id) {
      const f = byId[id]; if (f) drawFigure(f, frame, { color: f.color, alpha: null, width: 5.2 * u });
    });
    // Labels under the figures.
    ctx.textAlign = 'center'; ctx.textBaseline = 'alphabetic';
    ['forecast', 'human'].forEach(function (id) {
      const f = byId[id]; if (!f) return;
      const x = px(project(f, f.statics[0]))[0];
      ctx.font = '600 ' + Math.round(15 * Math.max(u, 0.85)) + 'px system-ui, -apple-system, "Segoe UI", Roboto, Arial, sans-serif';
      ctx.fillStyle = f.color;
      ctx.fillText(f.label, x, SH - 30);
      ctx.font = Math.round(12 * Math.max(u, 0.85)) + 'px system-ui, -apple-system, "Segoe UI", Roboto, Arial, sans-serif';
      const notes = [];
      if (id === 'forecast' && ui.ghost && byId.ghost) notes.push({ text: 'grey: ' + byId.ghost.label, color: S.ghost });
      if (ui.earlier) notes.push({ text: 'faded: 1 s earlier', color: S.muted });
      ctx.fillStyle = S.muted;
      const line = notes.map(function (n) { return n.text; }).join('   \u00B7   ');
      if (line) ctx.fillText(line, x, SH - 12);
    });
    // HUD: time and frame (left), dyadic attention (centre), speed (right).
    ctx.textAlign = 'left';
    ctx.fillStyle = S.ink;
    ctx.font = '600 20px ui-monospace, "SFMono-Regular", Menlo, Consolas, "DejaVu Sans Mono", monospace';
    ctx.fillText(fmtTime(frame / FPS), 16, 30);
    ctx.font = '12px system-ui, -apple-system, "Segoe UI", Roboto, Arial, sans-serif';
    ctx.fillStyle = S.muted;
    ctx.fillText('frame ' + frame + ' / ' + T + '  \u00B7  ' + FPS + ' fps' + (frame < D.seed_frames ? '  \u00B7  seed (recorded)' : ''), 16, 46);
    if (D.delta) {
      const v = D.delta.values[frame];
      const gw = Math.min(220, SW * 0.22), gx = SW / 2 - gw / 2, gy = 24;
      ctx.textAlign = 'center';
      ctx.fillStyle = S.delta;
      ctx.font = '600 12px system-ui, -apple-system, "Segoe UI", Roboto, Arial, sans-serif';
      ctx.fillText(D.delta.label + '  ' + (v === null ? '\u2013' : v.toFixed(3)), SW / 2, 16);
      ctx.fillStyle = S.seed; roundRect(ctx, gx, gy, gw, 8, 4); ctx.fill();
      if (v !== null) {
        ctx.fillStyle = S.delta;
        roundRect(ctx, gx, gy, Math.max(8, gw * Math.min(1, v / D.delta.ymax)), 8, 4); ctx.fill();
      }
    }
    if (clock.rate !== 1) {
      ctx.textAlign = 'right'; ctx.fillStyle = S.muted;
      ctx.font = '600 14px system-ui, -apple-system, "Segoe UI", Roboto, Arial, sans-serif';
      ctx.fillText(clock.rate + '\u00D7', SW - 16, 30);
    }
  }
  function roundRect(ctx, x, y, w, h, r) {
    ctx.beginPath();
    ctx.moveTo(x + r, y); ctx.lineTo(x + w - r, y); ctx.arcTo(x + w, y, x + w, y + r, r);
    ctx.lineTo(x + w, y + h - r); ctx.arcTo(x + w, y + h, x + w - r, y + h, r);
    ctx.lineTo(x + r, y + h); ctx.arcTo(x, y + h, x, y + h - r, r);
    ctx.lineTo(x, y + r); ctx.arcTo(x, y, x + r, y, r); ctx.closePath();
  }

  // ------------------------------------------------------------- the plot
  const plot = $('plot');
  const pctx = plot.getContext('2d');
  const plotLayer = document.createElement('canvas');
  let PW = 0, PH = 0, PA = null;
  const events = D.events || [];
  const speechKind = events.some(function (e) { return e.type === 'phrase'; }) ? 'phrase' : 'turn';
  const hasPlot = !!D.delta || events.length > 0;
  function resizePlot() {
    if (!hasPlot) return;
    PW = plot.clientWidth; PH = plot.clientHeight;
    plot.width = Math.round(PW * dpr); plot.height = Math.round(PH * dpr);
    plotLayer.width = plot.width; plotLayer.height = plot.height;
    const rows = events.length ? [10, 30] : null;
    const top = rows ? 54 : 10;
    PA = { x0: 92, x1: PW - 18, y0: D.delta ? top : top, y1: PH - 24, rows: rows, rowH: 16 };
    if (!D.delta && rows) PA.y1 = rows[1] + 16 + 4;
    drawPlotLayer();
  }
  function xOf(t) { return PA.x0 + (PA.x1 - PA.x0) * Math.min(1, Math.max(0, t / DUR)); }
  // A plot too narrow for its axis (x1 <= x0) reads every x as time 0.
  function tOf(x) { const w = PA.x1 - PA.x0; return w > 0 ? Math.min(DUR, Math.max(0, (x - PA.x0) / w * DUR)) : 0; }
  function yOf(v) { return PA.y1 - (PA.y1 - PA.y0) * Math.min(1, Math.max(0, v / D.delta.ymax)); }
  function niceStep(span, target) {
    const raw = span / target;
    const steps = [0.1, 0.2, 0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300, 600];
    for (let i = 0; i < steps.length; i++) if (steps[i] >= raw) return steps[i];
    return 1200;
  }
  function drawPlotLayer() {
    const ctx = plotLayer.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = S.bg; ctx.fillRect(0, 0, PW, PH);
    const font = '11px system-ui, -apple-system, "Segoe UI", Roboto, Arial, sans-serif';
    ctx.font = font; ctx.textBaseline = 'middle';
    if (D.seed_frames > 0) {
      ctx.fillStyle = S.seed;
      ctx.fillRect(PA.x0, PA.rows ? PA.rows[0] - 4 : PA.y0, xOf(D.seed_frames / FPS) - PA.x0, PA.y1 - (PA.rows ? PA.rows[0] - 4 : PA.y0));
      ctx.fillStyle = S.muted; ctx.textAlign = 'left';
      if (D.delta) ctx.fillText('seed', PA.x0 + 3, PA.y0 + 7);
    }
    // Time axis.
    const step = niceStep(DUR, Math.max(2, (PA.x1 - PA.x0) / 90));
    ctx.textAlign = 'center'; ctx.fillStyle = S.muted;
    ctx.strokeStyle = S.grid; ctx.lineWidth = 1;
    for (let t = 0; t <= DUR + 1e-9; t += step) {
      const x = Math.round(xOf(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(x, PA.y1); ctx.lineTo(x, PA.y1 + 4); ctx.stroke();
      ctx.fillText(step < 1 ? t.toFixed(1) + ' s' : fmtTime(t).replace(/\.00$/, ''), x, PA.y1 + 13);
    }
    // Event rows.
    if (PA.rows) {
      const rows = [{ who: 'interloctr', y: PA.rows[0], label: D.labels.human_short, color: byId.human.color },
                    { who: 'main-agent', y: PA.rows[1], label: D.labels.avatar_short, color: byId.forecast.color }];
      rows.forEach(function (r) {
        ctx.fillStyle = r.color; ctx.textAlign = 'right';
        ctx.font = '600 ' + font; ctx.fillText(r.label, PA.x0 - 8, r.y + PA.rowH / 2);
        ctx.font = font;
        ctx.fillStyle = S.grid; ctx.fillRect(PA.x0, r.y + PA.rowH / 2, PA.x1 - PA.x0, 1);
        if (!ui.hidden[speechKind]) {
          ctx.fillStyle = mixHex(r.color, S.bg, 0.62);
          events.forEach(function (e) {
            if (e.person !== r.who || e.type !== speechKind) return;
            const x0 = xOf(e.time), x1 = xOf(e.end === undefined ? e.time + 0.1 : e.end);
            ctx.fillRect(x0, r.y + 3, Math.max(1, x1 - x0), PA.rowH - 6);
          });
        }
      });
      // Reactions: a thin line from the cause (other row) to the reaction.
      events.forEach(function (e) {
        if (ui.hidden[e.type] || e.type === 'phrase' || e.type === 'turn') return;
        if (ui.reactionsOnly && e.cause !== 'interlocutor') return;
        const row = e.person === 'interloctr' ? rows[0] : rows[1];
        const other = e.person === 'interloctr' ? rows[1] : rows[0];
        const x = xOf(e.time);
        const color = S.events[e.type] || S.muted;
        if (e.cause === 'interlocutor' && e.cause_time !== undefined) {
          ctx.strokeStyle = mixHex(color, S.bg, 0.35); ctx.lineWidth = 1;
          ctx.beginPath(); ctx.moveTo(xOf(e.cause_time), other.y + PA.rowH / 2); ctx.lineTo(x, row.y + PA.rowH / 2); ctx.stroke();
        }
        ctx.fillStyle = color;
        if (e.cause === 'interlocutor') {
          ctx.beginPath(); ctx.moveTo(x, row.y + 1); ctx.lineTo(x + 5, row.y + PA.rowH - 1); ctx.lineTo(x - 5, row.y + PA.rowH - 1); ctx.closePath(); ctx.fill();
        } else {
          ctx.fillRect(Math.round(x) - 1, row.y + 2, 2, PA.rowH - 4);
        }
      });
    }
    // The series.
    if (D.delta) {
      ctx.strokeStyle = S.grid; ctx.lineWidth = 1;
      [0, 0.5, 1].forEach(function (k) {
        const y = Math.round(yOf(k * D.delta.ymax)) + 0.5;
        ctx.beginPath(); ctx.moveTo(PA.x0, y); ctx.lineTo(PA.x1, y); ctx.stroke();
        ctx.fillStyle = S.muted; ctx.textAlign = 'right';
        ctx.fillText(String(+(k * D.delta.ymax).toFixed(4)), PA.x0 - 8, y);
      });
      ctx.save();
      ctx.translate(14, (PA.y0 + PA.y1) / 2); ctx.rotate(-Math.PI / 2);
      ctx.fillStyle = S.delta; ctx.textAlign = 'center'; ctx.font = '600 ' + font;
      ctx.fillText('mean(\u03B4)', 0, 0);
      ctx.restore();
      const vals = D.delta.values, cols = Math.max(1, Math.floor(PA.x1 - PA.x0));
      const pts = [];
      for (let c = 0; c < cols; c++) {
        const f0 = Math.floor(c * T / cols), f1 = Math.min(T, Math.max(f0 + 1, Math.floor((c + 1) * T / cols)));
        let sum = 0, n = 0, lo = Infinity, hi = -Infinity;
        for (let f = f0; f < f1; f++) { const v = vals[f]; if (v !== null) { sum += v; n++; lo = Math.min(lo, v); hi = Math.max(hi, v); } }
        pts.push(n ? { x: PA.x0 + c + 0.5, v: sum / n, lo: lo, hi: hi } : null);
      }
      ctx.fillStyle = mixHex(S.delta, S.bg, 0.82);
      pts.forEach(function (p) { if (p) ctx.fillRect(p.x - 0.5, yOf(p.v), 1, PA.y1 - yOf(p.v)); });
      ctx.strokeStyle = mixHex(S.delta, S.bg, 0.55); ctx.lineWidth = 1;
      pts.forEach(function (p) { if (p && p.hi > p.lo) { ctx.beginPath(); ctx.moveTo(p.x, yOf(p.lo)); ctx.lineTo(p.x, yOf(p.hi)); ctx.stroke(); } });
      ctx.strokeStyle = S.delta; ctx.lineWidth = 1.6; ctx.lineJoin = 'round';
      ctx.beginPath();
      let pen = false;
      pts.forEach(function (p) { if (!p) { pen = false; return; } if (pen) ctx.lineTo(p.x, yOf(p.v)); else ctx.moveTo(p.x, yOf(p.v)); pen = true; });
      ctx.stroke();
    }
  }
  function drawPlot(frame) {
    if (!hasPlot || !PA) return;
    const ctx = pctx;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(plotLayer, 0, 0);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const t = frame / FPS, x = Math.round(xOf(t)) + 0.5;
    ctx.strokeStyle = S.ink; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(x, PA.rows ? PA.rows[0] - 4 : PA.y0); ctx.lineTo(x, PA.y1); ctx.stroke();
    if (D.delta && D.delta.values[frame] !== null) {
      ctx.fillStyle = S.delta; ctx.strokeStyle = S.bg; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(x, yOf(D.delta.values[frame]), 4.5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    }
    if (hover !== null) {
      ctx.strokeStyle = S.muted; ctx.lineWidth = 1; ctx.setLineDash([3, 3]);
      ctx.beginPath(); ctx.moveTo(hover + 0.5, PA.rows ? PA.rows[0] - 4 : PA.y0); ctx.lineTo(hover + 0.5, PA.y1); ctx.stroke();
      ctx.setLineDash([]);
    }
  }

  // ---------------------------------------------------------------- audio
  const audios = (D.audio || []).map(function (a, i) {
    const raw = b64bytes(a.data);
    const n = a.samples;
    const pcm = new Int16Array(n);
    if (a.encoding === 'mulaw') {
      for (let k = 0; k < n; k++) {
        const u = ~raw[k] & 0xFF, e = (u >> 4) & 7, m = u & 0x0F;
        const mag = (((m << 3) + 0x84) << e) - 0x84;
        pcm[k] = (u & 0x80) ? -mag : mag;
      }
    } else {
      const dv = new DataView(raw.buffer);
      for (let k = 0; k < n; k++) pcm[k] = dv.getInt16(2 * k, true);
    }
    let energy = 0;
    for (let k = 0; k < n; k++) { const v = pcm[k] / 32768; energy += v * v; }
    const header = new ArrayBuffer(44), h = new DataView(header);
    const put = function (o, s) { for (let k = 0; k < 4; k++) h.setUint8(o + k, s.charCodeAt(k)); };
    put(0, 'RIFF'); h.setUint32(4, 36 + 2 * n, true); put(8, 'WAVE'); put(12, 'fmt ');
    h.setUint32(16, 16, true); h.setUint16(20, 1, true); h.setUint16(22, 1, true);
    h.setUint32(24, a.rate, true); h.setUint32(28, 2 * a.rate, true); h.setUint16(32, 2, true); h.setUint16(34, 16, true);
    put(36, 'data'); h.setUint32(40, 2 * n, true);
    const el = new Audio();
    el.preload = 'auto';
    el.preservesPitch = true;
    const track = { meta: a, el: el, rms: Math.sqrt(energy / Math.max(1, n)), blocked: false, failed: false, index: i };
    track.ready = new Promise(function (resolve) {
      el.addEventListener('loadedmetadata', function () { resolve(true); }, { once: true });
      el.addEventListener('error', function () { track.failed = true; report('audio "' + a.label + '" cannot be decoded'); resolve(false); }, { once: true });
    });
    el.src = URL.createObjectURL(new Blob([header, pcm.buffer], { type: 'audio/wav' }));
    return track;
  });
  // The track whose time is the clock: the first one that plays. The two
  // voices may differ in length, and one may be blocked or fail to decode;
  // then the other one, if it plays, drives the clock.
  function master() {
    if (TEST && !TEST_AUDIO) return null;
    for (let i = 0; i < audios.length; i++) {
      const a = audios[i], el = a.el;
      if (a.failed || a.blocked) continue;
      if (el.paused || el.ended || el.readyState < 2 || !(clock.t < el.duration - 0.02)) continue;
      return a;
    }
    return null;
  }
  function syncAudio(seeking) {
    audios.forEach(function (a) {
      const el = a.el;
      if (a.failed || (TEST && !TEST_AUDIO)) return;
      const inside = clock.t < (isFinite(el.duration) ? el.duration : Infinity) - 0.02;
      if (clock.playing && inside && !a.blocked) {
        if (el.playbackRate !== clock.rate) el.playbackRate = clock.rate;
        // Not while a seek is pending: the clock runs on while it is, and
        // seeking again each tick kept the audio from ever playing.
        if (seeking || (!el.seeking && Math.abs(el.currentTime - clock.t) > 0.12)) el.currentTime = clock.t;
        if (el.paused) {
          const p = el.play();
          if (p && p.then) {
            p.then(function () {
              if (!audios.some(function (x) { return x.blocked; })) hideNotice(AUDIO_BLOCKED);
            }, function (err) {
              // A pause before playback started aborts play(): not a block.
              if (err && err.name === 'AbortError') return;
              // Blocked (the autoplay policy: NotAllowedError) until the
              // user starts playback again (play() retries it).
              a.blocked = true;
              showNotice(AUDIO_BLOCKED);
            });
          }
        }
      } else {
        if (!el.paused) el.pause();
        if (seeking && inside) el.currentTime = clock.t;
      }
    });
  }
  function esc(s) {
    return String(s).replace(/[&<>"']/g, function (c) { return { '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]; });
  }
  const AUDIO_BLOCKED = 'Audio could not start (the browser blocked it); playing without sound.';
  function showNotice(text) { const n = $('notice'); n.textContent = text; n.hidden = false; }
  function hideNotice(text) { const n = $('notice'); if (n.textContent === text) n.hidden = true; }

  // -------------------------------------------------------------- control
  function render(force) {
    const f = frameAt(clock.t);
    if (f !== stats.lastDrawn || force) {
      drawStage(f);
      drawPlot(f);
      stats.draws++;
      stats.lastDrawn = f;
      if (!dragging) $('seek').value = String(f);
      $('time').textContent = fmtTime(clock.t) + ' / ' + fmtTime(DUR);
    }
  }
  function tick(now) {
    stats.ticks++;
    if (clock.playing) {
      const m = master();
      if (m) { clock.t = m.el.currentTime; stats.audioTicks++; stats.master = m.index; }
      else {
        if (!clock.away) clock.t += Math.max(0, (now - clock.lastNow) / 1000) * clock.rate;
        stats.master = -1;
      }
      if (clock.t >= DUR) { clock.t = DUR; pause(); }
      syncAudio(false);
    }
    clock.lastNow = now;
    render(false);
  }
  // Called by the user's click or key only (a user gesture), so it retries
  // the tracks the browser blocked: autoplay policies let play() through
  // in a gesture.
  function play() {
    if (clock.t >= DUR - 1e-6) clock.t = 0;
    audios.forEach(function (a) { a.blocked = false; });
    clock.playing = true;
    clock.lastNow = performance.now();
    syncAudio(true);
    $('play').classList.add('playing');
    $('play').setAttribute('aria-label', 'Pause');
  }
  function pause() {
    clock.playing = false;
    syncAudio(false);
    $('play').classList.remove('playing');
    $('play').setAttribute('aria-label', 'Play');
    render(true);
  }
  function seek(t) {
    clock.t = Math.min(DUR, Math.max(0, t));
    clock.lastNow = performance.now();
    syncAudio(true);
    render(true);
  }
  function setRate(r) {
    clock.rate = r;
    $('speed').value = String(r);
    audios.forEach(function (a) { a.el.playbackRate = r; });
    render(true);
  }
  const RATES = [0.25, 0.5, 0.75, 1, 1.25, 1.5, 2];
  $('play').addEventListener('click', function () { if (clock.playing) pause(); else play(); });
  $('seek').max = String(T - 1);
  let dragging = false;
  $('seek').addEventListener('input', function () { dragging = true; seek(Number($('seek').value) / FPS); });
  $('seek').addEventListener('change', function () { dragging = false; seek(Number($('seek').value) / FPS); });
  $('speed').addEventListener('change', function () { setRate(Number($('speed').value)); });
  function bindToggle(id, key, redrawPlot) {
    const el = $(id); if (!el) return;
    el.checked = !!ui[key];
    el.addEventListener('change', function () { ui[key] = el.checked; if (redrawPlot) drawPlotLayer(); render(true); });
  }
  if (!byId.ghost) $('ghost-wrap').hidden = true;
  bindToggle('ghost', 'ghost');
  bindToggle('earlier', 'earlier');
  function toggle(key) { ui[key] = !ui[key]; const el = $(key); if (el) el.checked = ui[key]; render(true); }
  // Audio mute switches.
  const audioBox = $('audio');
  audios.forEach(function (a) {
    const lab = document.createElement('label'); lab.className = 'tog';
    const cb = document.createElement('input'); cb.type = 'checkbox'; cb.checked = true;
    cb.addEventListener('change', function () { a.el.muted = !cb.checked; });
    lab.appendChild(cb); lab.appendChild(document.createTextNode(' ' + a.meta.label));
    audioBox.appendChild(lab);
  });
  if (!audios.length) audioBox.hidden = true;
  // Event legend (click to show or hide a type).
  const legend = $('legend');
  const kinds = [];
  events.forEach(function (e) { if (kinds.indexOf(e.type) < 0 && e.type !== (speechKind === 'phrase' ? 'turn' : 'phrase')) kinds.push(e.type); });
  kinds.sort();
  const reacts = {};
  events.forEach(function (e) { if (e.cause === 'interlocutor') reacts[e.type] = true; });
  const chips = [];
  function dimChips() {
    chips.forEach(function (c) { c.el.classList.toggle('idle', ui.reactionsOnly && !reacts[c.kind] && c.kind !== speechKind); });
  }
  kinds.forEach(function (k) {
    const chip = document.createElement('button');
    chips.push({ el: chip, kind: k });
    chip.className = 'chip' + (ui.hidden[k] ? ' off' : '');
    chip.type = 'button';
    const sw = document.createElement('span'); sw.className = 'sw';
    sw.style.background = k === speechKind ? mixHex(S.ink, S.bg, 0.55) : (S.events[k] || S.muted);
    chip.appendChild(sw);
    chip.appendChild(document.createTextNode(k === speechKind ? 'speech (' + k + ')' : k.replace(/_/g, ' ')));
    chip.title = 'Show or hide ' + k + ' events';
    chip.addEventListener('click', function () { ui.hidden[k] = !ui.hidden[k]; chip.classList.toggle('off', !!ui.hidden[k]); drawPlotLayer(); render(true); });
    legend.appendChild(chip);
  });
  if (kinds.length) {
    const chip = document.createElement('button');
    chip.type = 'button';
    chip.className = 'chip strong' + (ui.reactionsOnly ? '' : ' off');
    chip.textContent = 'reactions only';
    chip.title = 'Show only the events caused by the other person (hide each person\'s own beats, accents, ...)';
    chip.addEventListener('click', function () {
      ui.reactionsOnly = !ui.reactionsOnly;
      chip.classList.toggle('off', !ui.reactionsOnly);
      dimChips();
      drawPlotLayer();
      render(true);
    });
    dimChips();
    legend.insertBefore(chip, legend.firstChild);
    const note = document.createElement('span'); note.className = 'note';
    note.textContent = '\u25B2 reaction to the other person (line from its cause) \u00B7 | own';
    legend.appendChild(note);
  }
  // Plot: click or drag to seek, hover for details.
  let hover = null, plotDrag = false;
  function eventsNear(t) {
    const tol = 0.6 * DUR / Math.max(1, PA.x1 - PA.x0) * 6;
    return events.filter(function (e) {
      return !ui.hidden[e.type] && e.type !== speechKind && !(ui.reactionsOnly && e.cause !== 'interlocutor') && Math.abs(e.time - t) <= Math.max(tol, 0.08);
    });
  }
  if (hasPlot) {
    plot.addEventListener('pointerdown', function (e) {
      plotDrag = true;
      try { plot.setPointerCapture(e.pointerId); } catch (err) { /* a synthetic pointer */ }
      seek(tOf(e.offsetX));
    });
    // A cancelled pointer (a touch taken over by the browser) ends the drag too.
    plot.addEventListener('pointerup', function () { plotDrag = false; });
    plot.addEventListener('pointercancel', function () { plotDrag = false; });
    plot.addEventListener('pointermove', function (e) {
      if (plotDrag) seek(tOf(e.offsetX));
      hover = e.offsetX >= PA.x0 && e.offsetX <= PA.x1 ? e.offsetX : null;
      const tip = $('tooltip');
      if (hover === null) { tip.hidden = true; render(true); return; }
      const t = tOf(hover), f = frameAt(t);
      let html = '<b>' + fmtTime(t) + '</b>';
      if (D.delta) { const v = D.delta.values[f]; html += ' \u00B7 mean(\u03B4) ' + (v === null ? '\u2013' : v.toFixed(3)); }
      eventsNear(t).slice(0, 4).forEach(function (ev) {
        html += '<br><span style="color:' + (S.events[ev.type] || S.muted) + '">\u25A0</span> ' +
          esc(ev.person === 'main-agent' ? D.labels.avatar_short : D.labels.human_short) + ': ' + esc(ev.type.replace(/_/g, ' ')) +
          (ev.cause === 'interlocutor' ? ' (reaction' + (ev.cause_time !== undefined ? ', ' + (ev.time - ev.cause_time).toFixed(2) + ' s after its cause' : '') + ')' : '');
      });
      tip.innerHTML = html;
      tip.hidden = false;
      const r = plot.getBoundingClientRect();
      tip.style.left = Math.min(r.width - tip.offsetWidth - 4, Math.max(4, hover + 12)) + 'px';
      tip.style.top = '6px';
      render(true);
    });
    plot.addEventListener('pointerleave', function () { hover = null; $('tooltip').hidden = true; render(true); });
  } else {
    $('plotcard').hidden = true;
  }
  // Stage: drag to turn the camera, double-click to reset.
  let orbit = null;
  stage.addEventListener('pointerdown', function (e) {
    orbit = { x: e.clientX, y: e.clientY, azim: cam.azim, elev: cam.elev };
    try { stage.setPointerCapture(e.pointerId); } catch (err) { /* a synthetic pointer */ }
  });
  stage.addEventListener('pointermove', function (e) {
    if (!orbit) return;
    cam.azim = orbit.azim + 0.35 * (e.clientX - orbit.x);
    cam.elev = Math.max(-20, Math.min(75, orbit.elev + 0.25 * (e.clientY - orbit.y)));
    render(true);
  });
  stage.addEventListener('pointerup', function () { orbit = null; });
  stage.addEventListener('pointercancel', function () { orbit = null; });
  function resetView() { cam.azim = cam0.azim; cam.elev = cam0.elev; render(true); }
  stage.addEventListener('dblclick', resetView);
  $('reset').addEventListener('click', resetView);
  // Keyboard.
  document.addEventListener('keydown', function (e) {
    if (e.target && e.target.tagName === 'SELECT') return;
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const f = frameAt(clock.t);
    let handled = true;
    switch (e.key) {
      case ' ': case 'k': if (clock.playing) pause(); else play(); break;
      case 'ArrowRight': seek(e.shiftKey ? clock.t + 1 : (f + 1) / FPS + 1e-9); break;
      case 'ArrowLeft': seek(e.shiftKey ? clock.t - 1 : (f - 1) / FPS + 1e-9); break;
      case 'ArrowUp': setRate(RATES[Math.min(RATES.length - 1, RATES.indexOf(clock.rate) + 1)]); break;
      case 'ArrowDown': setRate(RATES[Math.max(0, RATES.indexOf(clock.rate) - 1)]); break;
      case 'Home': seek(0); break;
      case 'End': seek(DUR); break;
      case 'g': case 'G': if (byId.ghost) toggle('ghost'); break;
      case 'e': case 'E': toggle('earlier'); break;
      case 'r': case 'R': resetView(); break;
      default: handled = false;
    }
    if (handled) e.preventDefault();
  });

  // Hidden: the time up to now counts, the time away does not.
  document.addEventListener('visibilitychange', function () {
    const now = performance.now();
    if (document.hidden) { tick(now); clock.away = true; } else { clock.away = false; clock.lastNow = now; }
  });

  // ----------------------------------------------------------------- start
  function resize() { resizeStage(); resizePlot(); render(true); }
  window.addEventListener('resize', resize);
  resize();
  // Whether the self-test's timer loop ticks (off while the test ticks by hand).
  let testLoop = true;
  if (TEST) {
    // Headless test hook: timers drive the clock (a headless page may not
    // produce animation frames), then it seeks, draws and reports.
    const loopT = function () { if (testLoop) tick(performance.now()); setTimeout(loopT, 16); };
    setTimeout(loopT, 16);
    runTest();
  } else {
    const loop = function (now) { tick(now); requestAnimationFrame(loop); };
    requestAnimationFrame(loop);
  }

  function sleep(ms) { return new Promise(function (r) { setTimeout(r, ms); }); }
  async function runTest() {
    const params = new URLSearchParams(location.hash.replace(/^#test[&?]?/, ''));
    const target = params.has('t') ? Number(params.get('t')) : DUR / 2;
    const timeout = sleep(4000).then(function () { return 'timeout'; });
    const ready = await Promise.race([Promise.all(audios.map(function (a) { return a.ready; })), timeout]);
    status.audio = audios.map(function (a) {
      return { label: a.meta.label, duration: a.el.duration, samples: a.meta.samples, rate: a.meta.rate, rms: a.rms, expected_rms: a.meta.rms };
    });
    status.audio_ready = ready !== 'timeout';
    // Play and pause at once (space pressed twice): the pending play() is
    // aborted, which must not silence the audio for good.
    play(); pause();
    await sleep(50);
    status.quick_toggle_blocked = audios.map(function (a) { return a.blocked; });
    status.time_texts = [9.996, 59.996, 119.9951, 0.1, 61.5].map(fmtTime);
    // A plot with no room for its axis (x1 = x0): time 0, not NaN.
    status.narrow_plot_time = PA ? (function () { const saved = PA; PA = { x0: 92, x1: 92 }; const t = tOf(100); PA = saved; return t; })() : 0;
    setRate(1);
    const ticks0 = stats.ticks, wall0 = performance.now();
    play();
    await sleep(500);
    // Under virtual time the page's clock runs ahead of real time while
    // audio plays in real time: spend real time (work) until cond() holds,
    // yielding so that the clock ticks in between.
    const spin = function () { let x = 0; for (let k = 0; k < 2e6; k++) x += Math.sqrt(k); return x; };
    const until = async function (cond) { for (let i = 0; i < 600 && !cond(); i++) { spin(); await sleep(4); } };
    if (TEST_AUDIO) await until(function () { return audios.length && audios[0].el.currentTime > 0.3; });
    // One tick now, so that the clock read below is of this moment (on a
    // loaded machine the timer ticks every 80 ms or more, not every 16).
    tick(performance.now());
    status.played = {
      wall: (performance.now() - wall0) / 1000, clock: clock.t, ticks: stats.ticks - ticks0, draws: stats.draws,
      audio_ticks: stats.audioTicks, audio_times: audios.map(function (a) { return a.el.currentTime; }),
      audio_blocked: audios.map(function (a) { return a.blocked; }),
    };
    pause();
    const key = function (k, shift) {
      document.dispatchEvent(new KeyboardEvent('keydown', { key: k, shiftKey: !!shift, bubbles: true, cancelable: true }));
    };
    const audioState = function () {
      return {
        clock: clock.t, master: stats.master, times: audios.map(function (a) { return a.el.currentTime; }),
        paused: audios.map(function (a) { return a.el.paused; }), blocked: audios.map(function (a) { return a.blocked; }),
        notice: $('notice').hidden ? null : $('notice').textContent,
      };
    };
    if (!TEST_AUDIO) {
      // Slow ticks (a slow machine: 0.4 s apart) keep real time. The timer
      // loop stops: the ticks here are the only ones.
      testLoop = false;
      seek(0); play();
      const s0 = performance.now();
      for (let i = 0; i < 3; i++) { await sleep(400); tick(performance.now()); }
      status.slow_ticks = { wall: (performance.now() - s0) / 1000, clock: clock.t };
      // A hidden tab: the time before it is hidden and after it is shown
      // again counts, the second away (and a tick while away) does not.
      const setHidden = function (h) {
        Object.defineProperty(document, 'hidden', { configurable: true, get: function () { return h; } });
        Object.defineProperty(document, 'visibilityState', { configurable: true, get: function () { return h ? 'hidden' : 'visible'; } });
        document.dispatchEvent(new Event('visibilitychange'));
      };
      const h0 = performance.now(), c0 = clock.t;
      await sleep(100);
      const hide = performance.now();
      setHidden(true);
      await sleep(500); tick(performance.now());
      await sleep(500);
      const show = performance.now();
      setHidden(false);
      await sleep(100);
      const h1 = performance.now();
      tick(h1);
      delete document.hidden; delete document.visibilityState;
      status.hidden_tab = { visible: (hide - h0 + h1 - show) / 1000, away: (show - hide) / 1000, clock: clock.t - c0 };
      pause();
      testLoop = true;
    }
    if (TEST_AUDIO && audios.length > 1) {
      const first = audios[0].el, second = audios[1].el;
      // The first track is the shorter: it ends while the second plays on,
      // and the second drives the clock.
      seek(Math.max(0, first.duration - 0.25)); play();
      await until(function () { return second.currentTime > first.duration + 0.3; });
      tick(performance.now());
      status.first_ended = Object.assign(audioState(), { first_duration: first.duration });
      pause();
      // The browser blocks the first track (as an autoplay policy does: play()
      // outside a user gesture is rejected with NotAllowedError); the second
      // drives the clock. The user's next key press that starts playback
      // retries it.
      let gesture = false;
      first.play = function () {
        return gesture ? HTMLMediaElement.prototype.play.call(first)
          : Promise.reject(new DOMException('play() needs a user gesture', 'NotAllowedError'));
      };
      seek(0.2); play();
      await until(function () { return second.currentTime > 0.6; });
      tick(performance.now());
      status.first_blocked = audioState();
      pause();
      gesture = true; key(' '); gesture = false;
      // (At most until the second has played 0.8 s: a first track never
      // retried stays paused.)
      const c = status.first_blocked.clock;
      await until(function () { return (!first.paused && first.currentTime > c + 0.3) || second.currentTime > c + 0.8; });
      tick(performance.now());
      status.retried = audioState();
      pause();
      delete first.play;
    }
    // Keyboard shortcuts and a click on the plot, as a user would.
    seek(1.0);
    const it = { f0: stats.lastDrawn };
    key('ArrowRight'); it.f1 = stats.lastDrawn;
    key('ArrowRight', true); it.f2 = stats.lastDrawn;
    key('ArrowUp'); it.rate_up = clock.rate;
    key('ArrowDown'); key('ArrowDown'); it.rate_down = clock.rate; key('ArrowUp');
    key(' '); it.play_toggle = [clock.playing];
    key(' '); it.play_toggle.push(clock.playing);
    const earlier0 = ui.earlier; key('e'); it.earlier_toggle = [earlier0, ui.earlier]; key('e');
    if (hasPlot) {
      const pr = plot.getBoundingClientRect();
      const cx = pr.left + PA.x0 + 0.75 * (PA.x1 - PA.x0);
      plot.dispatchEvent(new PointerEvent('pointerdown', { clientX: cx, clientY: pr.top + PA.y1 - 5, pointerId: 7, bubbles: true }));
      plot.dispatchEvent(new PointerEvent('pointerup', { clientX: cx, clientY: pr.top + PA.y1 - 5, pointerId: 7, bubbles: true }));
      it.plot_click_t = clock.t;
      it.plot_px = PA.x1 - PA.x0;
    }
    status.interaction = it;
    seek(target);
    render(true);
    const r = stage.getBoundingClientRect();
    status.stage = { x: r.left, y: r.top, width: r.width, height: r.height };
    status.frame = stats.lastDrawn;
    status.expected_frame = frameAt(target);
    status.frames = T;
    status.figures = figs.map(function (f) { return { id: f.id, points: f.np, frames: f.pts.length / (3 * f.nd) }; });
    status.notice = $('notice').hidden ? null : $('notice').textContent;
    status.ok = errors.length === 0;
    $('status').textContent = JSON.stringify(status);
    document.title = 'DRAM-TEST ' + (status.ok ? 'OK' : 'FAIL');
  }
})();

// underwalk tune: the page. Plain JavaScript and canvas, no library, nothing from the network but
// this server's WebSocket. The page holds the scenario's editable tables; every change sends them
// ({"type": "run"}) and the server answers with the simulated run, the checks and the constraint curves.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#e377c2"];
  const PIN_STYLE = [{ color: "#777", dash: [6, 4] }, { color: "#b58900", dash: [2, 3] }];
  const HIT_PX = 10;          // how close [CSS px] the pointer must be to grab a point

  const T = {                 // the state, exposed as window.tuner for tests and the benchmark
    hello: null, base: null, tables: null, history: [], seq: 0, lastSentSeq: -1, lastDrawnSeq: -1,
    lastResult: null, lastRun: null, inputTime: {}, latencies: [], pins: [], connected: false,
    errors: 0, views: [], drag: null, lastSaved: null, checks: null, checksSeq: -1, records: {},
  };
  window.tuner = T;

  // ------------------------------------------------------------------ connection

  let ws = null;
  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    ws = new WebSocket(`${proto}//${location.host}/ws`);
    ws.onopen = () => { T.connected = true; setBadge($("connection"), "connected", "ok"); };
    ws.onclose = () => {
      T.connected = false;
      setBadge($("connection"), "disconnected (reload the page when the server runs)", "bad");
    };
    ws.onmessage = (ev) => {
      let msg;
      try { msg = JSON.parse(ev.data); } catch (e) { showError("the server sent a message that is not JSON"); return; }
      if (msg.type === "hello") onHello(msg);
      else if (msg.type === "result") onResult(msg);
      else if (msg.type === "checks") onChecks(msg);
      else if (msg.type === "error") onError(msg);
      else if (msg.type === "saved") onSaved(msg);
    };
  }

  function send(type, fromInput) {
    if (!ws || ws.readyState !== WebSocket.OPEN) return -1;
    const seq = ++T.seq;
    if (fromInput !== undefined) T.inputTime[seq] = fromInput;
    ws.send(JSON.stringify({ type: type, seq: seq, tables: T.tables }));
    if (type === "run") { T.lastSentSeq = seq; $("status").classList.add("busy"); }
    return seq;
  }
  T.send = send;

  // ------------------------------------------------------------------ messages

  function onHello(msg) {
    T.hello = msg;
    T.base = clone(msg.tables);
    T.tables = clone(msg.tables);
    $("scenario-name").textContent = `${msg.name} (${msg.robot}, ${msg.method}) from ${msg.source}`;
    document.title = `underwalk tune: ${msg.name}`;
    buildConstraintCanvases();
    fillControls();
    send("run", performance.now());
  }

  function onResult(msg) {
    if (msg.seq < T.lastDrawnSeq) return;          // an older run that arrived late
    const t0 = T.inputTime[msg.seq];
    hideError();
    T.lastResult = msg;
    T.lastRun = msg.run;
    ANIM.start = performance.now();
    ANIM.frame = -1;
    if (msg.constraints) { T.views = msg.constraints.items; T.views.forEach(syncPoints); }
    if (!msg.constraints) { T.checks = null; T.checksSeq = msg.seq; }
    $("checks").classList.toggle("stale", T.checksSeq < msg.seq);
    drawAll();
    T.lastDrawnSeq = msg.seq;
    const st = $("status");
    st.dataset.seq = String(msg.seq);
    if (msg.seq >= T.lastSentSeq) st.classList.remove("busy");
    const drawn = performance.now();
    if (t0 !== undefined) {
      const rec = { seq: msg.seq, draw: drawn - t0, frame: null, checks: null, server: msg.timing_ms ? msg.timing_ms.total : null };
      T.latencies.push(rec);
      T.records = {}; T.records[msg.seq] = { rec, t0 };
      requestAnimationFrame(() => { rec.frame = performance.now() - t0; });
      for (const k of Object.keys(T.inputTime)) if (+k <= msg.seq) delete T.inputTime[k];
    }
    $("timing").textContent = `server ${msg.timing_ms.total.toFixed(1)} ms` +
      (t0 !== undefined ? `, input to redraw ${(drawn - t0).toFixed(1)} ms` : "") +
      (msg.superseded ? `, ${msg.superseded} inputs superseded` : "");
  }

  // the checks of underwalk check for run msg.seq (they follow its result unless a newer input was waiting)
  function onChecks(msg) {
    if (msg.seq < T.lastDrawnSeq) return;
    T.checks = msg.checks;
    T.checksSeq = msg.seq;
    $("checks").classList.remove("stale");
    drawChecks();
    drawConstraints();
    const r = T.records[msg.seq];
    if (r) r.rec.checks = performance.now() - r.t0;
  }

  function onError(msg) {
    T.errors += 1;
    showError(msg.message);
    const st = $("status");
    if (msg.seq !== null && msg.seq >= T.lastSentSeq) st.classList.remove("busy");
    st.dataset.errorSeq = String(msg.seq);
  }

  function onSaved(msg) {
    T.lastSaved = msg;
    $("saved-toml").textContent = msg.toml;
    $("saved-details").open = true;
    const blob = new Blob([msg.toml], { type: "application/toml" });
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = msg.filename;
    document.body.appendChild(a);
    a.click();
    setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  }

  function showError(text) { const e = $("error"); e.textContent = text; e.hidden = false; }
  function hideError() { const e = $("error"); e.hidden = true; e.textContent = ""; }
  function setBadge(el, text, cls) { el.textContent = text; el.className = "badge " + cls; }
  function clone(x) { return JSON.parse(JSON.stringify(x)); }

  // ------------------------------------------------------------------ controls and history

  function pushHistory() {
    T.history.push(JSON.stringify(T.tables));
    if (T.history.length > 200) T.history.shift();
  }

  // a field's text as a number when it reads as one, else as it is: the server judges it like a file value
  function value(text) {
    const s = String(text).trim();
    return /^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(s) ? Number(s) : s;
  }

  function table(name) { if (!T.tables[name]) T.tables[name] = {}; return T.tables[name]; }

  function fillControls() {
    const tb = T.tables;
    const ini = tb.initial || {};
    const dq1 = ini.dq ? ini.dq[0] : "";
    $("dq1").value = dq1; $("dq1-slider").value = dq1;
    const ctl = tb.control || {};
    const mode = "omega" in ctl ? "poles" : ("k1" in ctl ? "k" : "gain");
    $("gain-mode").value = mode;
    $("gain").value = "gain" in ctl ? ctl.gain : (mode === "gain" ? 100 : "");
    if (typeof ctl.gain === "number" && ctl.gain > 0) $("gain-slider").value = Math.log10(ctl.gain);
    $("omega").value = "omega" in ctl ? ctl.omega : "";
    $("zeta").value = "zeta" in ctl ? ctl.zeta : ("omega" in ctl ? 1 : "");
    $("k-lists").textContent = "k1" in ctl ? `k1 = [${ctl.k1}], k2 = [${ctl.k2}]` : "";
    $("gain-K").hidden = mode !== "gain"; $("gain-poles").hidden = mode !== "poles"; $("gain-k").hidden = mode !== "k";
    const passive = T.hello.method === "passive";
    for (const id of ["gain-mode", "gain", "gain-slider", "omega", "zeta"]) $(id).disabled = passive;
    const stop = tb.stop || {};
    $("strike-distance").value = "strike_distance" in stop ? stop.strike_distance : 0.05;
    $("strike-slider").value = $("strike-distance").value;
    const run = tb.run || {};
    $("t-max").value = "t_max" in run ? run.t_max : "";
    const walk = tb.walk || {};
    $("steps").value = "steps" in walk ? walk.steps : (passive ? 10 : 1);
    $("check-stance").checked = "check_stance" in walk ? walk.check_stance : true;
    const rl = tb.realloop || {};
    $("rl-rate").value = "rate" in rl ? rl.rate : "";
    $("rl-max-torque").value = "max_torque" in rl ? rl.max_torque : "";
  }

  // one key of [realloop]; an empty field removes it, an empty table is removed (continuous, unlimited)
  function realloopKey(key, v) {
    const rl = table("realloop");
    if (v === "") delete rl[key]; else rl[key] = v;
    if (!Object.keys(rl).length) delete T.tables.realloop;
  }

  function changed(fromInput) { send("run", fromInput); }

  function onField(id, apply, slider, toSlider) {
    const el = $(id);
    let armed = false;      // one history entry per focus
    el.addEventListener("focus", () => { armed = false; });
    el.addEventListener("input", () => {
      const t = performance.now();
      if (!armed) { pushHistory(); armed = true; }
      apply(value(el.value));
      if (slider && typeof value(el.value) === "number") $(slider).value = toSlider ? toSlider(value(el.value)) : el.value;
      changed(t);
    });
    if (slider) {
      const s = $(slider);
      s.addEventListener("pointerdown", () => pushHistory());
      s.addEventListener("keydown", () => pushHistory());
      s.addEventListener("input", () => {
        const t = performance.now();
        const v = s.dataset.map === "log" ? Number((10 ** Number(s.value)).toPrecision(4)) : Number(s.value);
        el.value = v;
        apply(v);
        changed(t);
      });
    }
  }

  function wireControls() {
    onField("dq1", (v) => { const ini = table("initial"); ini.dq = ini.dq.slice(); ini.dq[0] = v; }, "dq1-slider");
    $("gain-slider").dataset.map = "log";
    onField("gain", (v) => { T.tables.control = { gain: v }; }, "gain-slider", (v) => Math.log10(v));
    const poles = () => { T.tables.control = { omega: value($("omega").value), zeta: value($("zeta").value) }; };
    onField("omega", poles);
    onField("zeta", poles);
    $("gain-mode").addEventListener("change", () => {
      const t = performance.now();
      pushHistory();
      const m = $("gain-mode").value;
      const ctl = T.tables.control || {};
      if (m === "gain") T.tables.control = { gain: value($("gain").value || 100) };
      else if (m === "poles") T.tables.control = { omega: value($("omega").value || 20), zeta: value($("zeta").value || 1) };
      else if (!("k1" in ctl) && T.base.control && "k1" in T.base.control) T.tables.control = clone(T.base.control);
      fillControls();
      changed(t);
    });
    onField("strike-distance", (v) => { table("stop").strike_distance = v; }, "strike-slider");
    onField("t-max", (v) => { if (v === "") delete table("run").t_max; else table("run").t_max = v; });
    onField("steps", (v) => {
      const walk = table("walk");
      walk.steps = v;
      // one step without a [walk] table in the file: keep the file free of one (underwalk simulate ignores it)
      if (v === 1 && !(T.base.walk) && Object.keys(walk).length === 1) delete T.tables.walk;
    });
    onField("rl-rate", (v) => realloopKey("rate", v));
    onField("rl-max-torque", (v) => realloopKey("max_torque", v));
    $("check-stance").addEventListener("change", () => {
      const t = performance.now();
      pushHistory();
      table("walk").check_stance = $("check-stance").checked;
      changed(t);
    });
    $("undo").addEventListener("click", undo);
    document.addEventListener("keydown", (e) => {
      if ((e.ctrlKey || e.metaKey) && e.key === "z" && document.activeElement.tagName !== "INPUT") { e.preventDefault(); undo(); }
    });
    $("reset").addEventListener("click", () => {
      pushHistory();
      T.tables = clone(T.base);
      fillControls();
      changed(performance.now());
    });
    $("save").addEventListener("click", () => send("save"));
    $("pin").addEventListener("click", () => {
      if (!T.lastRun) return;
      T.pins.push({ run: T.lastRun, label: `${T.lastRun.status} (run ${T.lastDrawnSeq})` });
      if (T.pins.length > 2) T.pins.shift();
      showPins(); drawAll();
    });
    $("unpin").addEventListener("click", () => { T.pins = []; showPins(); drawAll(); });
  }

  function undo() {
    if (!T.history.length) return;
    T.tables = JSON.parse(T.history.pop());
    fillControls();
    changed(performance.now());
  }
  T.undo = undo;

  function showPins() {
    const el = $("pins");
    el.innerHTML = "";
    T.pins.forEach((p, i) => {
      const s = document.createElement("span");
      s.style.color = PIN_STYLE[i].color;
      s.textContent = `pin ${i + 1}: ${p.label} ${PIN_STYLE[i].dash[0] > 4 ? "(dashed)" : "(dotted)"}`;
      el.appendChild(s);
    });
  }

  // ------------------------------------------------------------------ plotting

  function setupCanvas(c) {
    const dpr = window.devicePixelRatio || 1;
    if (!c._cssW) c._cssW = c.clientWidth || c.width;     // read once (and on resize): no forced layout per redraw
    const w = c._cssW, h = Number(c.getAttribute("height"));
    if (c.width !== Math.round(w * dpr)) { c.width = Math.round(w * dpr); }
    if (c.height !== Math.round(h * dpr)) c.height = Math.round(h * dpr);
    c.style.height = h + "px";
    const ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    return { ctx, w, h };
  }

  function extent(arrs, pad) {
    let lo = Infinity, hi = -Infinity;
    for (const a of arrs) for (const v of a) if (v !== null && isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
    if (!isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < 1e-12) { lo -= 0.5 * Math.max(Math.abs(lo), 1e-3); hi += 0.5 * Math.max(Math.abs(hi), 1e-3); }
    const p = (hi - lo) * (pad === undefined ? 0.06 : pad);
    return [lo - p, hi + p];
  }

  function ticks(lo, hi, n) {
    const step0 = (hi - lo) / n, mag = 10 ** Math.floor(Math.log10(step0));
    const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= step0) || step0;
    const out = [];
    for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-12; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    return out;
  }

  function fmt(v) { const a = Math.abs(v); return a !== 0 && (a < 1e-3 || a >= 1e4) ? v.toExponential(1) : String(+v.toPrecision(4)); }

  // plot {series: [{x, y, color, dash, width, label}], xr, yr, bands, vlines, hlines, xlabel}; returns the mapping
  function plot(canvas, o) {
    const { ctx, w, h } = setupCanvas(canvas);
    const m = { l: 48, r: 8, t: 8, b: 24 };
    const xr = o.xr || extent(o.series.map((s) => s.x), 0);
    const yr = o.yr || extent(o.series.map((s) => s.y).concat(o.yextra || []));
    const X = (v) => m.l + (v - xr[0]) / (xr[1] - xr[0]) * (w - m.l - m.r);
    const Y = (v) => h - m.b - (v - yr[0]) / (yr[1] - yr[0]) * (h - m.t - m.b);
    ctx.save();
    ctx.beginPath(); ctx.rect(m.l, m.t, w - m.l - m.r, h - m.t - m.b); ctx.clip();
    for (const b of o.bands || []) {
      ctx.fillStyle = b.color; ctx.fillRect(X(b.x0), m.t, X(b.x1) - X(b.x0), h - m.t - m.b);
    }
    ctx.strokeStyle = "#eee"; ctx.lineWidth = 1;
    for (const v of ticks(yr[0], yr[1], 4)) { ctx.beginPath(); ctx.moveTo(m.l, Y(v)); ctx.lineTo(w - m.r, Y(v)); ctx.stroke(); }
    for (const l of o.hlines || []) line(ctx, [m.l, w - m.r], [Y(l.y), Y(l.y)], l.color, l.dash, 1);
    for (const l of o.vlines || []) line(ctx, [X(l.x), X(l.x)], [m.t, h - m.b], l.color, l.dash, l.width || 1);
    for (const s of o.series) {
      ctx.beginPath();
      let pen = false;
      for (let i = 0; i < s.x.length; i++) {
        const y = s.y[i];
        if (y === null || !isFinite(y)) { pen = false; continue; }
        if (pen) ctx.lineTo(X(s.x[i]), Y(y)); else { ctx.moveTo(X(s.x[i]), Y(y)); pen = true; }
      }
      ctx.strokeStyle = s.color; ctx.lineWidth = s.width || 1.5; ctx.setLineDash(s.dash || []); ctx.stroke();
    }
    ctx.setLineDash([]);
    for (const p of o.points || []) {
      ctx.beginPath(); ctx.arc(X(p.x), Y(p.y), p.r || 5, 0, 2 * Math.PI);
      ctx.fillStyle = p.fill || "#fff"; ctx.fill(); ctx.strokeStyle = p.color || "#000"; ctx.lineWidth = 2; ctx.stroke();
    }
    ctx.restore();
    ctx.strokeStyle = "#999"; ctx.lineWidth = 1; ctx.strokeRect(m.l, m.t, w - m.l - m.r, h - m.t - m.b);
    ctx.fillStyle = "#444"; ctx.font = "10px sans-serif"; ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (const v of ticks(yr[0], yr[1], 4)) ctx.fillText(fmt(v), m.l - 3, Y(v));
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (const v of ticks(xr[0], xr[1], 5)) ctx.fillText(fmt(v), X(v), h - m.b + 3);
    if (o.xlabel) { ctx.textAlign = "right"; ctx.fillText(o.xlabel, w - m.r, h - 11); }
    let lx = m.l + 4;
    ctx.textAlign = "left"; ctx.textBaseline = "top";
    for (const s of o.series) {
      if (!s.label) continue;
      ctx.fillStyle = s.color; ctx.fillText(s.label, lx, m.t + 2); lx += ctx.measureText(s.label).width + 10;
    }
    const map = { X, Y, xr, yr, m, w, h,
      invX: (px) => xr[0] + (px - m.l) / (w - m.l - m.r) * (xr[1] - xr[0]),
      invY: (py) => yr[0] + (h - m.b - py) / (h - m.t - m.b) * (yr[1] - yr[0]) };
    canvas._map = map;
    return map;
  }

  function line(ctx, xs, ys, color, dash, width) {
    ctx.beginPath(); ctx.moveTo(xs[0], ys[0]); ctx.lineTo(xs[1], ys[1]);
    ctx.strokeStyle = color; ctx.setLineDash(dash || []); ctx.lineWidth = width || 1; ctx.stroke(); ctx.setLineDash([]);
  }

  function timePlot(id, key, names, prefix) {
    const run = T.lastRun;
    const series = [];
    const rowsOf = (r) => { const a = r[key] || []; return a.length && !Array.isArray(a[0]) ? [a] : a; };
    const rows = rowsOf(run);
    rows.forEach((row, i) => series.push({ x: run.t, y: row, color: COLORS[i % COLORS.length], label: (prefix || "") + (names[i] || i) }));
    T.pins.forEach((p, j) => {
      rowsOf(p.run).forEach((row) => series.push({ x: p.run.t, y: row, color: PIN_STYLE[j].color, dash: PIN_STYLE[j].dash, width: 1.2 }));
    });
    if (!series.length) {                       // e.g. the constraint error of a passive walker
      const { ctx, w, h } = setupCanvas($(id));
      ctx.fillStyle = "#888"; ctx.font = "12px sans-serif"; ctx.textAlign = "center";
      ctx.fillText("nothing to show for this scenario", w / 2, h / 2);
      return;
    }
    const vlines = (run.events || []).map((e) => ({ x: e.t, color: e.name.indexOf("scuff") >= 0 ? "#d62728" : "#bbb", dash: [3, 3] }));
    const hl = key === "height" ? [{ y: 0, color: "#6b4f2a" }] : (key === "error" ? [{ y: 0, color: "#aaa" }] : []);
    const xr = extent(series.map((s) => s.x), 0);
    plot($(id), { series, vlines, hlines: hl, xlabel: "t [s]", xr, yextra: key === "height" ? [[0]] : [] });
  }

  function drawAll() {
    if (!T.lastRun) return;
    const run = T.lastRun;
    const st = $("status");
    setBadge(st, run.status, run.success ? "ok" : "bad");
    $("message").textContent = run.message;
    timePlot("plot-q", "q", run.names);
    timePlot("plot-dq", "dq", run.names, "d");
    timePlot("plot-tau", "tau", run.tau_names, "tau ");
    timePlot("plot-height", "height", ["swing foot"]);
    timePlot("plot-error", "error", run.error_names);
    drawFilm();
    drawConstraints();
    drawChecks();
    drawNumbers();
  }

  function drawFilm() {
    const run = T.lastRun;
    const c = $("film");
    const { ctx, w, h } = setupCanvas(c);
    const frames = run.frames || [];
    if (!frames.length) return;
    const single = run.kind === "step";
    let xmin = Infinity, xmax = -Infinity, ymax = 0.1;
    for (const f of frames) for (const p of f.P) { xmin = Math.min(xmin, p[0]); xmax = Math.max(xmax, p[0]); ymax = Math.max(ymax, p[1]); }
    const width = xmax - xmin;
    const gap = single ? width * 1.15 + 0.05 : 0;
    const total = single ? gap * (frames.length - 1) + width : width;
    const s = Math.min((w - 20) / Math.max(total, 1e-3), (h - 28) / (ymax + 0.05));
    const X = (x, k) => 10 + (x - xmin + (single ? k * gap : 0)) * s;
    const Y = (y) => h - 18 - y * s;
    const slope = run.slope || 0;
    ctx.strokeStyle = "#6b4f2a"; ctx.lineWidth = 1.4; ctx.beginPath();
    const gx0 = xmin - 0.2, gx1 = xmin + total + 0.2;
    ctx.moveTo(X(gx0, 0), Y(-Math.tan(slope) * gx0)); ctx.lineTo(X(gx1, 0), Y(-Math.tan(slope) * gx1)); ctx.stroke();
    const n = frames[0].P.length - 1, hip = Math.max(1, Math.floor(n / 2));
    frames.forEach((f, k) => {
      const legs = [[0, hip, "#1f4e99"], [hip, n, "#d62728"]];
      for (const [a, b, col] of legs) {
        ctx.beginPath();
        for (let i = a; i <= b; i++) { const p = f.P[i]; if (i === a) ctx.moveTo(X(p[0], k), Y(p[1])); else ctx.lineTo(X(p[0], k), Y(p[1])); }
        ctx.strokeStyle = col; ctx.lineWidth = 2.2; ctx.stroke();
      }
      ctx.fillStyle = "#222"; ctx.beginPath(); ctx.arc(X(f.P[hip][0], k), Y(f.P[hip][1]), 3, 0, 7); ctx.fill();
      if (single) { ctx.fillStyle = "#666"; ctx.font = "10px sans-serif"; ctx.textAlign = "center"; ctx.fillText(`${f.t.toFixed(3)} s`, X(f.P[0][0], k), h - 4); }
    });
  }

  // ------------------------------------------------------------------ animation of the step(s)

  const ANIM = { playing: true, start: 0, frame: -1, drawn: 0 };

  function drawAnimFrame(run, k) {
    const c = $("anim");
    const { ctx, w, h } = setupCanvas(c);
    const frames = run.anim || [];
    if (!frames.length) return;
    let xmin = Infinity, xmax = -Infinity, ymin = 0, ymax = 0.1;
    for (const f of frames) for (const p of f.P) {
      xmin = Math.min(xmin, p[0]); xmax = Math.max(xmax, p[0]); ymin = Math.min(ymin, p[1]); ymax = Math.max(ymax, p[1]);
    }
    const s = Math.min((w - 20) / Math.max(xmax - xmin, 1e-3), (h - 28) / Math.max(ymax - ymin + 0.05, 1e-3));
    const X = (x) => 10 + (x - xmin) * s;
    const Y = (y) => h - 18 - (y - ymin) * s;
    const slope = run.slope || 0;
    ctx.strokeStyle = "#6b4f2a"; ctx.lineWidth = 1.4; ctx.beginPath();
    ctx.moveTo(X(xmin - 0.2), Y(-Math.tan(slope) * (xmin - 0.2))); ctx.lineTo(X(xmax + 0.2), Y(-Math.tan(slope) * (xmax + 0.2)));
    ctx.stroke();
    const f = frames[((k % frames.length) + frames.length) % frames.length];
    const n = f.P.length - 1, hip = Math.max(1, Math.floor(n / 2));
    for (const [a, b, col] of [[0, hip, "#1f4e99"], [hip, n, "#d62728"]]) {
      ctx.beginPath();
      for (let i = a; i <= b; i++) { const p = f.P[i]; if (i === a) ctx.moveTo(X(p[0]), Y(p[1])); else ctx.lineTo(X(p[0]), Y(p[1])); }
      ctx.strokeStyle = col; ctx.lineWidth = 2.4; ctx.stroke();
    }
    ctx.fillStyle = "#444"; ctx.font = "11px sans-serif"; ctx.textAlign = "left";
    ctx.fillText(`t = ${f.t.toFixed(3)} s`, 8, 14);
    ANIM.drawn += 1;
    c.dataset.frame = String(k % frames.length);
    c.dataset.drawn = String(ANIM.drawn);
  }

  function animLoop(now) {
    const run = T.lastRun;
    if (run && run.anim && run.anim.length && ANIM.playing) {
      // the whole motion in about 3 s whatever its duration (slow motion for a 0.12 s step)
      // (a result that arrived within this frame set ANIM.start after the frame's time stamp `now`: the
      // elapsed time is then negative, and a negative k indexed no frame)
      const k = Math.floor((Math.max(0, now - ANIM.start) / 3000) * run.anim.length) % run.anim.length;
      if (k !== ANIM.frame) { ANIM.frame = k; drawAnimFrame(run, k); }
    }
    requestAnimationFrame(animLoop);
  }

  function wireAnim() {
    $("anim-toggle").addEventListener("click", () => {
      ANIM.playing = !ANIM.playing;
      $("anim-toggle").textContent = ANIM.playing ? "pause" : "play";
      if (ANIM.playing) ANIM.start = performance.now() - (ANIM.frame / Math.max(1, (T.lastRun.anim || [1]).length)) * 3000;
    });
    requestAnimationFrame(animLoop);
  }

  // ------------------------------------------------------------------ constraint editor

  function buildConstraintCanvases() {
    const box = $("constraint-plots");
    box.innerHTML = "";
    const names = T.hello.names, act = T.hello.actuated;
    if (T.hello.method === "passive") { box.textContent = "a passive scenario: no constraints to edit"; return; }
    if (!T.hello.editable_constraints) {
      const p = document.createElement("p"); p.className = "small";
      p.textContent = "these constraints have no editable points (e.g. polynomial coefficients): curves only";
      box.appendChild(p);
    }
    for (const coord of act) {
      const fig = document.createElement("figure");
      const cap = document.createElement("figcaption");
      cap.textContent = `${coord} = Phi(${names[0]}) [rad]`;
      const c = document.createElement("canvas");
      c.width = 330; c.setAttribute("height", "220"); c.id = `cons-${coord}`; c.dataset.coord = coord;
      fig.appendChild(cap); fig.appendChild(c); box.appendChild(fig);
      wireDrag(c);
    }
  }

  function viewOf(coord) { return T.views.find((v) => v.coord === coord); }

  function drawConstraints() {
    const run = T.lastRun, chk = T.checks;
    for (const v of T.views) {
      const c = $(`cons-${v.coord}`);
      if (!c) continue;
      drawConstraint(c, v, run, chk);
    }
  }

  function drawConstraint(c, v, run, chk) {
    const series = [{ x: v.q1, y: v.value, color: "#1f77b4", width: 2 }];
    const i = run.names.indexOf(v.coord);
    if (run.q && i >= 0) series.push({ x: run.q[0], y: run.q[i], color: "#2ca02c", width: 1.2, label: "simulated" });
    T.pins.forEach((p, j) => {
      if (p.run.q && i >= 0) series.push({ x: p.run.q[0], y: p.run.q[i], color: PIN_STYLE[j].color, dash: PIN_STYLE[j].dash, width: 1.2 });
    });
    const bands = [], vlines = [];
    if (chk && !chk.error) {
      for (const b of chk.below) bands.push({ x0: b.q1_enter, x1: b.q1_exit, color: b.before_strike ? "rgba(214,39,40,0.22)" : "rgba(255,127,14,0.12)" });
      for (const r of chk.singular) vlines.push({ x: r, color: "#d62728", dash: [4, 3], width: 2 });
      if (!chk.in_domain && chk.domain) {
        if (chk.domain[0] !== null) bands.push({ x0: v.q1[0], x1: chk.domain[0], color: "rgba(0,0,0,0.08)" });
        if (chk.domain[1] !== null) bands.push({ x0: chk.domain[1], x1: v.q1[v.q1.length - 1], color: "rgba(0,0,0,0.08)" });
      }
    }
    if (chk) { vlines.push({ x: chk.q1_start, color: "#999", dash: [2, 2] }); vlines.push({ x: chk.q1_end, color: "#999", dash: [2, 2] }); }
    const pts = v.points.map((p) => ({ x: p[0], y: p[1], color: "#1f4e99", fill: v.drag === "none" ? "#ccc" : "#fff" }));
    const drag = T.drag && T.drag.coord === v.coord ? T.drag : null;
    if (drag) pts[drag.k].fill = "#1f4e99";
    const yr = T.drag && T.drag.coord === v.coord ? T.drag.yr : extent([v.value, v.points.map((p) => p[1])], 0.12);
    const xr = T.drag && T.drag.coord === v.coord ? T.drag.xr : [v.q1[0], v.q1[v.q1.length - 1]];
    plot(c, { series, bands, vlines, points: pts, xr, yr, xlabel: run.names[0] + " [rad]" });
    c.classList.toggle("editable", v.drag !== "none");
  }

  function wireDrag(c) {
    c.addEventListener("pointerdown", (e) => {
      const v = viewOf(c.dataset.coord), map = c._map;
      if (!v || !map || v.drag === "none") return;
      const r = c.getBoundingClientRect(), px = e.clientX - r.left, py = e.clientY - r.top;
      let best = -1, bd = HIT_PX;
      v.points.forEach((p, k) => { const d = Math.hypot(map.X(p[0]) - px, map.Y(p[1]) - py); if (d <= bd) { bd = d; best = k; } });
      if (best < 0) return;
      pushHistory();
      T.drag = { coord: v.coord, k: best, xr: map.xr, yr: map.yr };
      c.setPointerCapture(e.pointerId);
      c.classList.add("dragging");
      e.preventDefault();
    });
    c.addEventListener("pointermove", (e) => {
      if (!T.drag || T.drag.coord !== c.dataset.coord) return;
      const t = performance.now();
      const v = viewOf(c.dataset.coord), map = c._map;
      const r = c.getBoundingClientRect();
      const q1 = map.invX(e.clientX - r.left), val = map.invY(e.clientY - r.top);
      movePoint(v, T.drag.k, q1, val);
      drawConstraint(c, v, T.lastRun, T.checks);
      changed(t);
    });
    const end = (e) => {
      if (!T.drag || T.drag.coord !== c.dataset.coord) return;
      T.drag = null;
      c.classList.remove("dragging");
      try { c.releasePointerCapture(e.pointerId); } catch (err) { /* already released */ }
      drawConstraints();
    };
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
  }

  // the points of view v from the page's tables (the truth while a drag is ahead of the server)
  function syncPoints(v) {
    const spec = T.tables.constraints && T.tables.constraints[v.coord];
    if (!spec || v.drag === "none") return;
    if (spec.kind === "lagrange" || spec.kind === "spline") v.points = spec.points.map((p) => p.slice());
    else if (spec.kind === "bezier") v.points = v.points.map((p, k) => [p[0], spec.control[k]]);
    else if (spec.kind === "constant") v.points = [[v.points[0][0], spec.value]];
  }

  // move point k of view v to (q1, val) in the tables (q1 kept between its neighbours for Lagrange and spline knots)
  function movePoint(v, k, q1, val) {
    const spec = T.tables.constraints[v.coord];
    const r6 = (x) => Number(x.toPrecision(7));
    val = r6(val);
    if (spec.kind === "lagrange" || spec.kind === "spline") {
      const pts = spec.points.map((p) => p.slice());
      if (v.drag === "xy") {
        const span = v.q1[v.q1.length - 1] - v.q1[0], eps = 1e-3 * span;
        const lo = k > 0 ? pts[k - 1][0] + eps : -Infinity, hi = k < pts.length - 1 ? pts[k + 1][0] - eps : Infinity;
        pts[k][0] = r6(Math.min(Math.max(q1, lo), hi));
      }
      pts[k][1] = val;
      spec.points = pts;
      v.points = pts.map((p) => p.slice());
    } else if (spec.kind === "bezier") {
      spec.control = spec.control.slice(); spec.control[k] = val; v.points[k] = [v.points[k][0], val];
    } else if (spec.kind === "constant") {
      spec.value = val; v.points[0] = [v.points[0][0], val];
    }
  }

  // where point k of a constraint is on the screen (client px): for tests and the benchmark
  T.pointClientXY = function (coord, k) {
    const c = $(`cons-${coord}`), v = viewOf(coord);
    const r = c.getBoundingClientRect(), p = v.points[k];
    return [r.left + c._map.X(p[0]), r.top + c._map.Y(p[1])];
  };

  // ------------------------------------------------------------------ checks and numbers

  function drawChecks() {
    const box = $("checks"), chk = T.checks;
    box.innerHTML = "";
    const c = $("check-foot");
    if (!chk) { box.textContent = "no constraints: nothing to check"; setupCanvas(c); return; }
    if (chk.ok) {
      const d = document.createElement("div"); d.className = "fine";
      d.textContent = `no problem over q1 = ${chk.q1_start} -> ${chk.q1_end} rad`;
      box.appendChild(d);
    }
    for (const p of chk.problems) { const d = document.createElement("div"); d.className = "problem"; d.textContent = "• " + p; box.appendChild(d); }
    if (chk.error || !chk.q1) { setupCanvas(c); return; }
    const bands = chk.below.map((b) => ({ x0: b.q1_enter, x1: b.q1_exit, color: b.before_strike ? "rgba(214,39,40,0.22)" : "rgba(255,127,14,0.12)" }));
    const vl = chk.singular.map((r) => ({ x: r, color: "#d62728", dash: [4, 3], width: 2 }));
    const preX = chk.foot_x.map((x) => x < chk.strike_distance);
    plot(c, { series: [{ x: chk.q1, y: chk.foot_y, color: "#1f77b4", label: "foot y [m]" },
      { x: chk.q1, y: chk.foot_y.map((y, i) => (preX[i] && y < 0 ? y : null)), color: "#d62728", width: 3 }],
    bands, vlines: vl, hlines: [{ y: 0, color: "#6b4f2a" }], xlabel: "q1 [rad]", yextra: [[0]] });
  }

  function drawNumbers() {
    const run = T.lastRun, sm = run.summary, tbl = $("numbers");
    const rows = [["status", sm.status]];
    if (run.kind === "step") {
      for (const k of ["t_end", "step_length", "min_clearance", "misalignment_max", "effort", "foot_height_end"]) rows.push([k, sm[k]]);
      for (const [j, v] of Object.entries(sm.peak_torque || {})) rows.push([`peak_torque.${j}`, v]);
      for (const [j, v] of Object.entries(sm.final_error || {})) rows.push([`final_error.${j}`, v]);
    } else {
      for (const k of ["steps_completed", "steps_requested", "distance", "duration", "average_speed"]) rows.push([k, sm[k]]);
      const last = (sm.steps || []).filter((s) => s.status === "foot_strike").slice(-1)[0];
      if (last) { rows.push(["last step duration", last.duration]); rows.push(["last step length", last.step_length]); }
    }
    tbl.innerHTML = "";
    for (const [k, v] of rows) {
      const tr = document.createElement("tr");
      const a = document.createElement("td"); a.textContent = k;
      const b = document.createElement("td"); b.dataset.key = k; b.textContent = v === null || v === undefined ? "–" : String(v);
      tr.appendChild(a); tr.appendChild(b); tbl.appendChild(tr);
    }
    $("reproduce").textContent = `save, then: ${run.reproduce}` + (run.kind === "walk" ? ` (${run.steps} steps)` : "");
    $("summary-json").textContent = JSON.stringify(sm, null, 1);
  }

  window.addEventListener("resize", () => {
    for (const c of document.querySelectorAll("canvas")) c._cssW = 0;
    drawAll();
  });
  wireControls();
  wireAnim();
  connect();
})();

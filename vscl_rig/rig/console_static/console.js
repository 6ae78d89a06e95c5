// vscl_rig flutter-test console: live strip charts, V-g / V-f with the model's p-k curves and the
// monitor's estimates, rig state and operator controls. Talks JSON over the WebSocket at /ws.
"use strict";

(function () {
  const WINDOW_S = 10;           // strip-chart window, s of simulation time
  const REDRAW_MS = 200;         // charts are redrawn at most this often (updates arrive 20 times a second)
  const G_RANGE = [-0.6, 0.4];   // the V-g plot's y range at most (p-k roots far from flutter leave it)
  const MODE_COLOURS = ["#1565c0", "#c62828", "#2e7d32", "#ef6c00", "#6a1b9a", "#00838f"];
  const params = new URLSearchParams(window.location.search);
  const token = params.get("token");

  const view = {
    frames: 0, samples: { airspeed: 0, tip: 0, voltage: 0 }, estimates: [], model: null,
    predictions: [], state: {}, controls: false, lastAck: null,
  };
  window.vsclConsole = view;     // read by the browser test
  const $ = (id) => document.getElementById(id);

  // ---------------------------------------------------------------- strip charts
  function stripChart(el, title, label, scale, colour) {
    const data = [[], []];
    const opts = {
      title: title, width: 560, height: 170,
      scales: { x: { time: false } },
      axes: [{ label: "simulation time [s]" }, { label: label, size: 60 }],
      series: [{ label: "t [s]" }, { label: label, stroke: colour, width: 1 }],
      legend: { show: false },
    };
    const chart = new uPlot(opts, data, el);
    let dirty = false;
    return {
      add(samples) {  // on every update: only store
        for (const [t, v] of samples) {
          if (data[0].length && t < data[0][data[0].length - 1]) { data[0].length = 0; data[1].length = 0; }
          data[0].push(t); data[1].push(v * scale);
        }
        dirty = true;
      },
      draw() {  // at most every REDRAW_MS
        if (!dirty) return;
        dirty = false;
        const tEnd = data[0].length ? data[0][data[0].length - 1] : 0;
        let cut = 0;
        while (cut < data[0].length && data[0][cut] < tEnd - WINDOW_S) cut++;
        if (cut) { data[0].splice(0, cut); data[1].splice(0, cut); }
        chart.setData(data);
      },
    };
  }
  const strips = {
    airspeed: stripChart($("chart-airspeed"), "airspeed", "V [m/s]", 1, "#1565c0"),
    tip: stripChart($("chart-tip"), "tip displacement", "w [mm]", 1e3, "#2e7d32"),
    voltage: stripChart($("chart-voltage"), "actuator voltage", "afc_actuator1 [V]", 1, "#ef6c00"),
  };

  // ---------------------------------------------------------------- V-g and V-f
  function drawMarkers(u) {
    const ctx = u.ctx, top = u.bbox.top, height = u.bbox.height;
    const xpos = (v) => u.valToPos(v, "x", true);
    ctx.save();
    for (const p of view.predictions) {
      if (p.predicted_flutter_m_s == null) continue;
      if (p.low_m_s != null && p.high_m_s != null) {
        ctx.fillStyle = "rgba(198, 40, 40, 0.12)";
        const x0 = xpos(p.low_m_s), x1 = xpos(p.high_m_s);
        ctx.fillRect(Math.min(x0, x1), top, Math.abs(x1 - x0), height);
      }
      ctx.strokeStyle = "#c62828"; ctx.lineWidth = 2; ctx.setLineDash([]);
      ctx.beginPath(); ctx.moveTo(xpos(p.predicted_flutter_m_s), top);
      ctx.lineTo(xpos(p.predicted_flutter_m_s), top + height); ctx.stroke();
    }
    const m = view.model || {};
    const marks = [[m.flutter_speed_m_s, "#555"], [m.closed_loop_verified_max_m_s, "#999"]];
    for (const [v, colour] of marks) {
      if (v == null) continue;
      ctx.strokeStyle = colour; ctx.lineWidth = 1; ctx.setLineDash([6, 4]);
      ctx.beginPath(); ctx.moveTo(xpos(v), top); ctx.lineTo(xpos(v), top + height); ctx.stroke();
    }
    ctx.restore();
  }

  function vPlot(el, quantity, title, label) {
    let chart = null, seriesKey = "";
    return {
      points: 0,
      update() {
        const curves = (view.model && view.model.pk_curves) || [];
        // one colour per tracked mode (the monitor's track id, stable across updates; not the per-update
        // index by frequency, which changes when a mode is missed or a spurious one appears)
        const trackOf = (e) => (e.track != null ? e.track : e.mode);
        const modes = [...new Set(view.estimates.map(trackOf))].sort((a, b) => a - b);
        const entries = [];  // [x, series index (1-based), y]
        curves.forEach((c, i) => c.airspeed_m_s.forEach((v, j) => {
          const y = c[quantity][j];
          if (y != null && isFinite(y)) entries.push([v, 1 + i, y]);
        }));
        let points = 0;
        for (const e of view.estimates) {
          const y = e[quantity];
          if (y == null || !isFinite(y)) continue;
          entries.push([e.airspeed_m_s, 1 + curves.length + modes.indexOf(trackOf(e)), y]);
          points++;
        }
        this.points = points;
        el.dataset.points = String(points);
        el.dataset.tracks = modes.join(",");  // the coloured series (read by the browser test)
        entries.sort((a, b) => a[0] - b[0]);
        const n = 1 + curves.length + modes.length;
        const data = [entries.map((e) => e[0])];
        for (let s = 1; s < n; s++) data.push(new Array(entries.length).fill(null));
        entries.forEach((e, k) => { data[e[1]][k] = e[2]; });
        const key = curves.length + ":" + modes.join(",");  // the series (and their colours) to draw
        if (key !== seriesKey) {
          const series = [{ label: "V [m/s]" }];
          curves.forEach((c, i) => series.push({
            label: "p-k mode " + c.mode, stroke: MODE_COLOURS[i % MODE_COLOURS.length], width: 1,
            spanGaps: true, points: { show: false },
          }));
          modes.forEach((track) => series.push({
            label: "estimate track " + track, stroke: MODE_COLOURS[(track - 1) % MODE_COLOURS.length],
            paths: () => null, points: { show: true, size: 7, fill: MODE_COLOURS[(track - 1) % MODE_COLOURS.length] },
          }));
          if (chart) chart.destroy();
          chart = new uPlot({
            title: title, width: 560, height: quantity === "damping_g" ? 350 : 175,
            axes: [{ label: "airspeed [m/s]" }, { label: label, size: 60 }],
            scales: quantity === "damping_g"
              ? { x: { time: false }, y: { range: (u, lo, hi) => [Math.max(lo, G_RANGE[0]), Math.min(hi, G_RANGE[1])] } }
              : { x: { time: false } },
            series: series, hooks: { draw: [drawMarkers] },
          }, data, el);
          seriesKey = key;
        } else {
          chart.setData(data);
        }
      },
      redraw() { if (chart) chart.redraw(false, false); },
    };
  }
  const vg = vPlot($("chart-vg"), "damping_g", "damping g vs airspeed", "g");
  const vf = vPlot($("chart-vf"), "frequency_hz", "frequency vs airspeed", "f [Hz]");

  // ---------------------------------------------------------------- state
  function fmt(v, digits) { return v == null ? "-" : Number(v).toFixed(digits); }
  function badge(id, on, textOn, textOff) {
    const el = $(id); el.dataset.on = String(!!on); el.textContent = on ? textOn : textOff;
  }
  function showState() {
    const s = view.state;
    badge("running", s.running, "running", "stopped");
    badge("held", s.held, "held" + (s.hold_reason ? " (" + s.hold_reason + ")" : ""), "not held");
    badge("tripped", s.tripped, "TRIPPED" + (s.trip_reason ? ": " + s.trip_reason : ""), "not tripped");
    badge("controller", s.controller_enabled, "controller on",
          s.controller_enabled === false ? "controller off" : "controller ?");
    $("overruns").textContent = "overruns " + (s.overruns == null ? "-" : s.overruns) +
      (s.steps == null ? "" : " / " + s.steps + " steps");
    $("sim-time").textContent = fmt(s.sim_time_s, 2);
    $("airspeed").textContent = fmt(currentAirspeed(), 2);
    $("setpoint-now").textContent = fmt(s.setpoint_m_s, 1);
    $("tunnel-state").textContent = s.tunnel_state || "-";
    const best = view.predictions.find((p) => p.predicted_flutter_m_s != null);
    $("prediction").textContent = best
      ? fmt(best.predicted_flutter_m_s, 1) + " m/s [" + fmt(best.low_m_s, 1) + ", " + fmt(best.high_m_s, 1) +
        "] (" + best.method + ", " + best.kind + ")"
      : "-";
  }
  let lastAirspeed = null;
  function currentAirspeed() { return lastAirspeed != null ? lastAirspeed : view.state.airspeed_m_s; }

  function onHello(msg) {
    view.model = msg.model || {};
    view.controls = msg.controls;
    view.estimates = msg.estimates || [];
    const m = view.model;
    $("plate").textContent = m.plate ? "(" + m.plate + ")" : "";
    $("pk-flutter").textContent = fmt(m.flutter_speed_m_s, 1);
    $("verified-max").textContent = fmt(m.closed_loop_verified_max_m_s, 0);
    if (m.n_actuators === 0) {  // nothing to draw: say why instead of an empty chart
      $("chart-voltage").textContent = "actuator voltage: none (" + (m.open_loop_only || "no actuator") +
        "; an open-loop model)";
      $("chart-voltage").className = "strip none";
    }
    for (const b of document.querySelectorAll("#controls button, #controls input")) b.disabled = !msg.controls;
    if (m.open_loop_only) {  // no controller schedule: "controller on" could only be refused
      $("ctrl-on").disabled = true;
      $("ctrl-on").title = "open loop only: " + m.open_loop_only;
    }
    if (!msg.controls) ack(msg.control_reason || "read-only", true);
    vg.update(); vf.update();
  }

  let estimatesDirty = false, predictionsText = "";
  function onFrame(msg) {  // only store: the drawing is done by redraw() on a timer
    view.frames++;
    for (const name of Object.keys(strips)) {
      const samples = msg.series[name] || [];
      view.samples[name] += samples.length;
      if (samples.length) strips[name].add(samples);
      if (name === "airspeed" && samples.length) lastAirspeed = samples[samples.length - 1][1];
    }
    view.predictions = msg.predictions || [];
    view.state = msg.state || {};
    if (msg.estimates && msg.estimates.length) {
      view.estimates = view.estimates.concat(msg.estimates).slice(-5000);
      estimatesDirty = true;
    }
  }

  function redraw() {
    for (const name of Object.keys(strips)) strips[name].draw();
    $("estimate-count").textContent = String(view.estimates.length);
    const text = JSON.stringify(view.predictions);
    if (estimatesDirty) { estimatesDirty = false; vg.update(); vf.update(); }
    else if (text !== predictionsText) { vg.redraw(); vf.redraw(); }
    predictionsText = text;
    if (view.frames) showState();
  }
  setInterval(redraw, REDRAW_MS);

  // ---------------------------------------------------------------- controls
  let ws = null, pending = null;
  function ack(text, error) { const el = $("ack"); el.textContent = text; el.className = error ? "error" : ""; }

  function needsConfirmation(command, value) {
    const vmax = view.model && view.model.closed_loop_verified_max_m_s;
    if (vmax == null) return false;
    const v = currentAirspeed();
    return (v != null && v > vmax) || (command === "setpoint" && value > vmax);
  }

  function send(command, value, what) {
    if (!ws || ws.readyState !== WebSocket.OPEN) { ack("not connected", true); return; }
    let confirmed = false;
    if (needsConfirmation(command, value)) {
      const vmax = view.model.closed_loop_verified_max_m_s;
      if (!window.confirm(what + ": the rig is, or would be, above the model's verified closed-loop range (" +
                          vmax + " m/s). Send it?")) { ack(what + ": cancelled"); return; }
      confirmed = true;
    }
    const msg = { type: "command", command: command, confirmed: confirmed };
    if (value !== undefined) msg.value = value;
    if (token) msg.token = token;
    pending = { command: command, value: value, what: what };
    ws.send(JSON.stringify(msg));
    ack(what + " ...");
  }

  function onAck(msg) {
    view.lastAck = msg;
    if (msg.ok) { ack("sent: " + msg.topic + (msg.value == null ? "" : " " + msg.value)); return; }
    if (msg.needs_confirmation && pending &&
        window.confirm(pending.what + ": above the model's verified closed-loop range. Send it?")) {
      const retry = { type: "command", command: pending.command, confirmed: true };
      if (pending.value !== undefined) retry.value = pending.value;
      if (token) retry.token = token;
      ws.send(JSON.stringify(retry));
      return;
    }
    ack("refused: " + msg.error, true);
  }

  $("setpoint-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const value = Number($("setpoint").value);
    if (!isFinite(value) || value < 0) { ack("set-point must be a number >= 0", true); return; }
    send("setpoint", value, "set-point " + value + " m/s");
  });
  $("hold").addEventListener("click", () => send("hold", true, "hold"));
  $("resume").addEventListener("click", () => send("hold", false, "resume"));
  $("ctrl-on").addEventListener("click", () => send("controller_enable", true, "controller on"));
  $("ctrl-off").addEventListener("click", () => send("controller_enable", false, "controller off"));
  $("reset-trip").addEventListener("click", () => send("reset_trip", undefined, "reset trip"));

  // ---------------------------------------------------------------- connection
  function connect() {
    const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws" +
      (token ? "?token=" + encodeURIComponent(token) : "");
    ws = new WebSocket(url);
    ws.onopen = () => badge("conn", true, "connected", "disconnected");
    ws.onclose = () => { badge("conn", false, "connected", "disconnected"); setTimeout(connect, 1000); };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === "hello") onHello(msg);
      else if (msg.type === "frame") onFrame(msg);
      else if (msg.type === "ack") onAck(msg);
    };
  }
  connect();
})();

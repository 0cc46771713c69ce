// The crane dashboard page: draws what /ws sends (docs/dashboard.md) and sends the changes.
"use strict";

const WINDOW_S = 20; // strip charts: the last 20 s
const hist = { t: [], x: [], target: [], theta: [], force: [], p_hat: [] };
let latest = null; // the newest state message
let t0 = null; // the first state's t: times are shown from there
let drawn = null; // the state the pictures show
let hatLabels = [];
const nodes = {}; // fqn -> {params: {name: entry}, services: []}
let ws = null;

// --- the wire ---------------------------------------------------------------------------

function connect() {
  ws = new WebSocket(`ws://${location.host}/ws`);
  const conn = document.getElementById("conn");
  ws.onopen = () => { conn.textContent = "connected"; conn.className = "conn on"; };
  ws.onclose = () => {
    conn.textContent = "disconnected"; conn.className = "conn off";
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    let m;
    try { m = JSON.parse(ev.data); } catch (e) { return; }
    const handler = handlers[m.type];
    if (handler) handler(m);
  };
}

function send(msg) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg));
}

const handlers = {
  state(m) {
    if (latest && m.t !== null && latest.t !== null && m.t < latest.t) clearHistory(); // restart
    latest = m;
    if (m.t === null) return;
    if (t0 === null) t0 = m.t;
    hist.t.push(m.t); hist.x.push(m.x); hist.target.push(m.target);
    hist.theta.push(m.theta); hist.force.push(m.force); hist.p_hat.push(m.p_hat);
    hatLabels = m.p_hat_labels;
    const cut = m.t - WINDOW_S;
    let n = 0;
    while (n < hist.t.length && hist.t[n] < cut) n++;
    if (n > 0) for (const k in hist) hist[k].splice(0, n);
  },
  graph(m) {
    for (const g of m.nodes) {
      const n = nodes[g.node] || (nodes[g.node] = { params: {}, services: [] });
      n.services = g.online ? g.services : [];
      n.online = g.online;
    }
    renderButtons();
  },
  parameters(m) {
    const n = nodes[m.node] || (nodes[m.node] = { params: {}, services: [], online: true });
    n.params = {};
    for (const p of m.params) n.params[p.name] = p;
    renderParams();
  },
  parameter_value(m) {
    const n = nodes[m.node];
    if (!n || !n.params[m.name]) return;
    n.params[m.name].value = m.value;
    showValue(m.node, m.name, m.value, false);
  },
  parameter_result(m) {
    const row = rowOf(m.node, m.name);
    if (!row) return;
    const msg = row.querySelector(".msg");
    msg.textContent = m.successful ? "set" : `refused: ${m.reason}`;
    msg.className = "msg " + (m.successful ? "accepted" : "refused");
    if (!m.successful && m.value !== undefined && m.value !== null) {
      showValue(m.node, m.name, m.value, true); // snap back to what the node keeps
    }
  },
  service_result(m) {
    const el = document.getElementById("action-msg");
    el.textContent = `${m.node}/${m.service}: ${m.successful ? "ok" : "failed"}` +
      (m.message ? ` (${m.message})` : "");
    el.className = "msg " + (m.successful ? "accepted" : "refused");
  },
  diagnostics(m) {
    const ul = document.getElementById("diagnostics");
    ul.replaceChildren();
    for (const s of m.status) {
      const li = document.createElement("li");
      const dot = document.createElement("span");
      dot.className = `dot lvl${s.level}`;
      const text = document.createElement("span");
      text.textContent = `${s.name}: ${s.message}`;
      li.dataset.node = s.node;
      li.dataset.level = s.level;
      li.append(dot, text);
      ul.append(li);
    }
  },
  error(m) {
    const el = document.getElementById("action-msg");
    el.textContent = `error: ${m.reason}`;
    el.className = "msg refused";
  },
};

function clearHistory() { for (const k in hist) hist[k].length = 0; t0 = null; }

// --- buttons ----------------------------------------------------------------------------

const BUTTONS = ["reset", "kick", "arm", "disarm", "emergency_stop"];

function renderButtons() {
  const box = document.getElementById("buttons");
  box.replaceChildren();
  for (const fqn of Object.keys(nodes).sort()) {
    const services = nodes[fqn].services.filter((s) => BUTTONS.includes(s));
    for (const s of services) {
      const b = document.createElement("button");
      b.textContent = `${fqn.replace(/^\//, "")} ${s.replace("_", " ")}`;
      b.dataset.node = fqn;
      b.dataset.service = s;
      if (s === "emergency_stop") b.className = "stop";
      b.onclick = () => send({ type: "call_service", node: fqn, service: s });
      box.append(b);
    }
  }
  if (!box.children.length) box.innerHTML = "<em>no crane node with services yet</em>";
}

// --- parameters -------------------------------------------------------------------------

function rowOf(node, name) {
  return document.querySelector(`.param[data-node="${CSS.escape(node)}"][data-param="${CSS.escape(name)}"]`);
}

function fmt(v) {
  if (typeof v === "number") return String(Number.isInteger(v) ? v : +v.toPrecision(6));
  if (Array.isArray(v)) return JSON.stringify(v);
  return String(v);
}

function showValue(node, name, value, force) {
  const row = rowOf(node, name);
  if (!row) return;
  for (const el of row.querySelectorAll("[data-role]")) {
    if (!force && el === document.activeElement && el.type !== "range") continue;
    if (el.type === "checkbox") el.checked = !!value;
    else el.value = el.tagName === "SELECT" || el.type === "range" ? value : fmt(value);
  }
}

function parseInput(p, text) {
  if (p.type === "double" || p.type === "int") {
    const v = Number(text);
    return text.trim() === "" || Number.isNaN(v) ? text : v; // the node says why not
  }
  if (p.type.endsWith("_array")) {
    try { return JSON.parse(text); } catch (e) { return text; }
  }
  return text;
}

function control(node, p) {
  const row = document.createElement("div");
  row.className = "param";
  row.dataset.node = node;
  row.dataset.param = p.name;
  const label = document.createElement("label");
  label.textContent = p.name;
  label.title = p.description;
  const ctl = document.createElement("span");
  ctl.className = "ctl";
  const unit = document.createElement("span");
  unit.className = "unit";
  unit.textContent = p.unit + (p.read_only ? " (read-only)" : "");
  const msg = document.createElement("span");
  msg.className = "msg";
  const set = (value) => {
    msg.textContent = "…"; msg.className = "msg";
    send({ type: "set_parameter", node, name: p.name, value });
  };
  const number = p.type === "double" || p.type === "int";
  if (p.type === "bool") {
    const box = document.createElement("input");
    box.type = "checkbox"; box.dataset.role = "value"; box.checked = !!p.value;
    box.onchange = () => set(box.checked);
    ctl.append(box);
  } else if (p.choices && p.choices.length) {
    const sel = document.createElement("select");
    sel.dataset.role = "value";
    for (const c of p.choices) {
      const o = document.createElement("option"); o.value = c; o.textContent = c; sel.append(o);
    }
    sel.value = p.value;
    sel.onchange = () => set(p.type === "int" ? Number(sel.value) : sel.value);
    ctl.append(sel);
  } else {
    const field = document.createElement("input");
    field.className = "field"; field.dataset.role = "value";
    field.type = number ? "number" : "text";
    if (number) field.step = "any";
    field.value = fmt(p.value);
    field.onchange = () => set(parseInput(p, field.value));
    if (number && p.min !== null && p.max !== null && isFinite(p.min) && isFinite(p.max)) {
      const slider = document.createElement("input");
      slider.type = "range"; slider.className = "slider"; slider.dataset.role = "value";
      slider.min = p.min; slider.max = p.max;
      slider.step = p.step || (p.type === "int" ? 1 : "any");
      slider.value = p.value;
      slider.oninput = () => { field.value = fmt(Number(slider.value)); };
      slider.onchange = () => set(Number(slider.value));
      slider.disabled = p.read_only;
      ctl.append(slider);
    }
    ctl.append(field);
  }
  for (const el of ctl.querySelectorAll("input, select")) el.disabled = p.read_only;
  row.append(label, ctl, unit, msg);
  return row;
}

const NODE_ORDER = ["/crane_controller", "/crane_sim", "/crane_driver", "/crane_logger"];

function renderParams() {
  const box = document.getElementById("params");
  const open = new Set([...box.querySelectorAll("details[open]")].map((d) => d.dataset.node));
  box.replaceChildren();
  const order = Object.keys(nodes).sort((a, b) =>
    (NODE_ORDER.indexOf(a) + 99) % 100 - (NODE_ORDER.indexOf(b) + 99) % 100 || a.localeCompare(b));
  for (const fqn of order) {
    const params = Object.values(nodes[fqn].params);
    if (!params.length) continue;
    const d = document.createElement("details");
    d.dataset.node = fqn;
    d.open = open.size ? open.has(fqn) : fqn === "/crane_controller";
    const s = document.createElement("summary");
    s.textContent = `${fqn} (${params.length})`;
    d.append(s);
    // live parameters first, the law's and the target at the top
    const rank = (p) => (p.name === "law" ? 0 : p.name === "target_position" ? 1 : p.read_only ? 3 : 2);
    params.sort((a, b) => rank(a) - rank(b) || a.name.localeCompare(b.name));
    for (const p of params) d.append(control(fqn, p));
    box.append(d);
  }
}

// --- drawing ----------------------------------------------------------------------------

function param(node, name, fallback) {
  const p = nodes[node] && nodes[node].params[name];
  return p && typeof p.value === "number" ? p.value : fallback;
}

function drawCrane(ctx, w, h) {
  ctx.clearRect(0, 0, w, h);
  const lo = param("/crane_controller", "travel_min", -0.1);
  const hi = param("/crane_controller", "travel_max", 1.1);
  const span = Math.max(hi - lo, 1e-3);
  const margin = 40;
  const scale = (w - 2 * margin) / (span * 1.1);
  const px = (x) => margin + (x - lo + 0.05 * span) * scale;
  const railY = 50;
  ctx.strokeStyle = "#444"; ctx.lineWidth = 4;
  ctx.beginPath(); ctx.moveTo(px(lo), railY); ctx.lineTo(px(hi), railY); ctx.stroke();
  ctx.fillStyle = "#666"; ctx.font = "12px system-ui";
  ctx.fillText(`${lo} m`, px(lo) - 10, railY - 10); ctx.fillText(`${hi} m`, px(hi) - 20, railY - 10);
  if (!latest || latest.x === null) {
    ctx.fillText("waiting for controller_state", w / 2 - 80, h / 2);
    return;
  }
  const s = latest;
  const len = param("/crane_sim", "cable_length", param("/crane_controller", "plant.cable_length", 0.75));
  const lpx = Math.min(len * scale, h - railY - 40);
  if (s.target !== null) { // the target: a dashed line down from the rail
    ctx.strokeStyle = "#1f9d55"; ctx.lineWidth = 2; ctx.setLineDash([6, 4]);
    ctx.beginPath(); ctx.moveTo(px(s.target), railY - 20); ctx.lineTo(px(s.target), railY + lpx + 20); ctx.stroke();
    ctx.setLineDash([]); ctx.fillStyle = "#1f9d55"; ctx.fillText("target", px(s.target) + 4, railY + lpx + 20);
  }
  const tx = px(s.x);
  const bx = tx + lpx * Math.sin(s.theta), by = railY + lpx * Math.cos(s.theta);
  ctx.strokeStyle = "#333"; ctx.lineWidth = 1.5; // the cable at the true swing angle
  ctx.beginPath(); ctx.moveTo(tx, railY); ctx.lineTo(bx, by); ctx.stroke();
  ctx.fillStyle = "#2f6fb2"; ctx.fillRect(tx - 25, railY - 12, 50, 24); // the trolley
  ctx.fillStyle = "#c0392b"; ctx.beginPath(); ctx.arc(bx, by, 12, 0, 2 * Math.PI); ctx.fill(); // payload
  if (s.force !== null && s.force !== 0) { // the force: an arrow on the trolley
    const max = param("/crane_controller", "max_force", 100);
    const a = (s.force / max) * 120;
    const ay = railY - 28;
    ctx.strokeStyle = s.saturated ? "#d0342c" : "#d9891a"; ctx.fillStyle = ctx.strokeStyle; ctx.lineWidth = 3;
    ctx.beginPath(); ctx.moveTo(tx, ay); ctx.lineTo(tx + a, ay); ctx.stroke();
    const d = Math.sign(a) * 8;
    ctx.beginPath(); ctx.moveTo(tx + a + d, ay); ctx.lineTo(tx + a, ay - 5); ctx.lineTo(tx + a, ay + 5); ctx.fill();
  }
}

const CHARTS = [
  { title: "x, target [m]", series: [["x", "#2f6fb2"], ["target", "#1f9d55"]] },
  { title: "θ [°]", series: [["theta", "#c0392b"]], k: 180 / Math.PI },
  { title: "F [N]", series: [["force", "#d9891a"]] },
  { title: "estimates (each scaled)", hats: true },
];
const HAT_COLORS = ["#7b4fb5", "#2a9d8f", "#b5651d", "#555"];

function drawSeries(ctx, xs, ys, x0, y0, w, h, tmin, lo, hi, color) {
  ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.beginPath();
  let pen = false;
  for (let i = 0; i < xs.length; i++) {
    const v = ys[i];
    if (v === null || v === undefined) { pen = false; continue; }
    const X = x0 + ((xs[i] - tmin) / WINDOW_S) * w, Y = y0 + h - ((v - lo) / (hi - lo)) * h;
    if (pen) ctx.lineTo(X, Y); else ctx.moveTo(X, Y);
    pen = true;
  }
  ctx.stroke();
}

function range(values) {
  let lo = Infinity, hi = -Infinity;
  for (const v of values) if (v !== null && v !== undefined) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (!isFinite(lo)) return [-1, 1];
  if (hi - lo < 1e-9) { lo -= 0.5 * (Math.abs(lo) || 1); hi += 0.5 * (Math.abs(hi) || 1); }
  const pad = 0.08 * (hi - lo);
  return [lo - pad, hi + pad];
}

function drawCharts(ctx, w, h) {
  ctx.clearRect(0, 0, w, h);
  const ch = h / CHARTS.length, x0 = 60, cw = w - x0 - 10;
  const t = hist.t, tmax = t.length ? t[t.length - 1] : 0, tmin = tmax - WINDOW_S;
  ctx.font = "12px system-ui";
  CHARTS.forEach((c, i) => {
    const y0 = i * ch + 18, hh = ch - 30;
    ctx.strokeStyle = "#d9dde2"; ctx.lineWidth = 1; ctx.strokeRect(x0, y0, cw, hh);
    ctx.fillStyle = "#1d232b"; ctx.fillText(c.title, x0 + 4, y0 - 4);
    if (c.hats) {
      hatLabels.forEach((label, j) => {
        const ys = hist.p_hat.map((v) => (v ? v[j] : null));
        const [lo, hi] = range(ys);
        drawSeries(ctx, t, ys, x0, y0, cw, hh, tmin, lo, hi, HAT_COLORS[j % 4]);
        ctx.fillStyle = HAT_COLORS[j % 4];
        const now = ys.length ? ys[ys.length - 1] : null;
        ctx.fillText(`${label} ${now === null ? "–" : fmt(now)}`, x0 + 190 + 170 * j, y0 - 4);
      });
      if (!hatLabels.length) { ctx.fillStyle = "#6b7580"; ctx.fillText("this law has no estimates", x0 + 10, y0 + 20); }
      return;
    }
    const k = c.k || 1;
    const data = c.series.map(([key]) => hist[key].map((v) => (v === null ? null : v * k)));
    const [lo, hi] = range(data.flat());
    ctx.fillStyle = "#6b7580";
    ctx.fillText(fmt(+hi.toPrecision(3)), 4, y0 + 10); ctx.fillText(fmt(+lo.toPrecision(3)), 4, y0 + hh);
    c.series.forEach(([, color], j) => drawSeries(ctx, t, data[j], x0, y0, cw, hh, tmin, lo, hi, color));
  });
  ctx.fillStyle = "#6b7580";
  ctx.fillText(`${WINDOW_S} s`, w - 40, h - 4);
}

let frames = 0, fpsStart = performance.now();

function frame() {
  const crane = document.getElementById("crane"), charts = document.getElementById("charts");
  if (drawn === null || latest !== drawn) { // redrawn for every new state, not in between
    drawn = latest;
    drawCrane(crane.getContext("2d"), crane.width, crane.height);
    drawCharts(charts.getContext("2d"), charts.width, charts.height);
  }
  if (latest && latest.t !== null) {
    document.getElementById("law").textContent = latest.law;
    document.getElementById("readout").textContent =
      `t ${(latest.t - t0).toFixed(1)} s  x ${latest.x === null ? "–" : latest.x.toFixed(3)} m  ` +
      `θ ${latest.theta === null ? "–" : (latest.theta * 180 / Math.PI).toFixed(2)}°  ` +
      `F ${latest.force === null ? "–" : latest.force.toFixed(1)} N`;
  }
  frames++;
  const now = performance.now();
  if (now - fpsStart >= 1000) {
    document.getElementById("fps").textContent = `${Math.round((frames * 1000) / (now - fpsStart))} fps`;
    document.body.dataset.fps = String(Math.round((frames * 1000) / (now - fpsStart)));
    frames = 0; fpsStart = now;
  }
  requestAnimationFrame(frame);
}

connect();
requestAnimationFrame(frame);

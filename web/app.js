// Runway Tracker dashboard: plain JavaScript, no build step, no third-party code.
// Data: GET api/station (once), GET api/track/history (at start), websocket ws/track (each
// update), GET api/health (every 2 s). Everything is drawn from the runway frame
// (x along the landing direction, y left, z up, metres; origin at the threshold centre).
"use strict";

const LOC_FULL_SCALE_DEG = 2.5;
const GS_FULL_SCALE_DEG = 0.7;
const NEEDLE_PX = 90;
const STALE_MS = 2000;
const HISTORY_MAX = 6000;

const state = {
  station: null,
  track: null,
  history: [],
  lastMsgMs: 0,
  updates: 0,
  health: null,
  ws: null,
  retryMs: 500,
  drawPending: false,
};

const $ = (id) => document.getElementById(id);

function fmt(v, digits, unit) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "–";
  return v.toFixed(digits) + (unit ? " " + unit : "");
}
function fmtDistance(m) {
  if (m === null || m === undefined || !Number.isFinite(m)) return "–";
  return Math.abs(m) >= 1000 ? (m / 1000).toFixed(2) + " km" : m.toFixed(0) + " m";
}
function clamp(v, lo, hi) { return Math.min(hi, Math.max(lo, v)); }

function setPill(id, cls, text) {
  const el = $(id);
  el.className = "pill " + cls;
  el.textContent = text;
}

// ---------------------------------------------------------------- ILS needles
function buildDots() {
  const loc = $("loc-dots");
  const gs = $("gs-dots");
  const ns = "http://www.w3.org/2000/svg";
  for (const k of [-2, -1, 1, 2]) {
    const a = document.createElementNS(ns, "circle");
    a.setAttribute("cx", String(k * NEEDLE_PX / 2)); a.setAttribute("cy", "0"); a.setAttribute("r", "5");
    loc.appendChild(a);
    const b = document.createElementNS(ns, "circle");
    b.setAttribute("cx", "0"); b.setAttribute("cy", String(k * NEEDLE_PX / 2)); b.setAttribute("r", "5");
    gs.appendChild(b);
  }
}

function updateNeedles(t) {
  const ap = t && t.approach;
  const loc = ap ? ap.localizer_deviation_deg : null;
  const gs = ap ? ap.glide_path_deviation_deg : null;
  // Aircraft right of the centreline -> needle left (fly towards the needle); above -> down.
  const lx = loc === null ? 0 : -clamp(loc / LOC_FULL_SCALE_DEG, -1, 1) * NEEDLE_PX;
  const gy = gs === null ? 0 : clamp(gs / GS_FULL_SCALE_DEG, -1, 1) * NEEDLE_PX;
  const ln = $("loc-needle");
  const gn = $("gs-needle");
  ln.setAttribute("transform", `translate(${lx.toFixed(1)} 0)`);
  gn.setAttribute("transform", `translate(0 ${gy.toFixed(1)})`);
  ln.dataset.deviationDeg = loc === null ? "" : loc.toFixed(4);
  gn.dataset.deviationDeg = gs === null ? "" : gs.toFixed(4);
  const valid = !!(t && t.valid);
  $("loc-flag").classList.toggle("hidden", valid && loc !== null);
  $("gs-flag").classList.toggle("hidden", valid && gs !== null);
}

// ---------------------------------------------------------------- numbers, banner, pills
function updateNumbers(t) {
  const ap = t.approach || {};
  $("v-range").textContent = fmtDistance(t.range_m);
  $("v-hat").textContent = fmt(ap.height_above_threshold_m, 1, "m");
  $("v-gs").textContent = ap.groundspeed_mps == null ? "–"
    : `${ap.groundspeed_mps.toFixed(1)} m/s (${(ap.groundspeed_mps * 1.943844).toFixed(0)} kt)`;
  $("v-ttt").textContent = fmt(ap.time_to_threshold_s, 1, "s");
  $("v-xtk").textContent = ap.cross_track_m == null ? "–"
    : `${Math.abs(ap.cross_track_m).toFixed(1)} m ${ap.cross_track_m >= 0 ? "right" : "left"}`;
  $("v-gpd").textContent = ap.glide_path_deviation_m == null ? "–"
    : `${Math.abs(ap.glide_path_deviation_m).toFixed(1)} m ${ap.glide_path_deviation_m >= 0 ? "above" : "below"}`;
  const acc = t.accuracy || {};
  $("v-acc").textContent = `${fmt(acc.sigma_h_m, 1)} / ${fmt(acc.sigma_v_m, 1)} m`;
  $("v-pl").textContent = `${fmt(t.protection_level_m, 1)} / ${fmt(t.alert_limit_m, 0)} m`;
  $("v-age").textContent = fmt(t.age_s === null ? null : t.age_s * 1000, 0, "ms");
  if (t.vehicle_gps) {
    const g = t.vehicle_gps;
    $("v-gps").textContent = `${g.lat_deg.toFixed(6)}, ${g.lon_deg.toFixed(6)}, ${g.alt_m.toFixed(1)} m`
      + (t.vehicle_gps_difference_m == null ? "" : ` · Δ ${t.vehicle_gps_difference_m.toFixed(1)} m`);
  } else {
    $("v-gps").textContent = "no GPS telemetry";
  }
}

function setValidity(valid, reason) {
  const b = $("banner");
  b.className = "banner " + (valid ? "valid" : "invalid");
  $("banner-text").textContent = valid ? "GUIDANCE VALID" : "GUIDANCE INVALID: " + (reason || "unknown");
  document.body.classList.toggle("invalid", !valid);
}

function updatePills(t) {
  const st = t.status;
  setPill("pill-track", st === "confirmed" ? "ok" : (st === "searching" || st === "lost") ? "bad" : "warn",
    "TRACK " + st.toUpperCase());
  if (t.protection_level_m == null) setPill("pill-integrity", "bad", "INTEGRITY –");
  else setPill("pill-integrity", t.integrity_ok ? "ok" : "bad",
    `INTEGRITY PL ${t.protection_level_m.toFixed(0)}/${t.alert_limit_m.toFixed(0)} m`);
  setPill("pill-rec", t.recording_session ? "warn" : "", t.recording_session ? `REC #${t.recording_session}` : "REC off");
}

function updateHealthPills() {
  const h = state.health;
  if (!h) return;
  const cam = h.camera || {};
  const fps = cam.fps == null ? "–" : cam.fps.toFixed(1);
  setPill("pill-camera", cam.healthy ? "ok" : "bad", `CAMERA ${cam.healthy ? fps + " fps" : "NO FRAMES"}`);
  const link = h.link;
  if (!link) setPill("pill-link", "", "MAVLINK not configured");
  else if (!link.link_ok) setPill("pill-link", "bad", "MAVLINK vehicle lost");
  else if (link.sending) setPill("pill-link", "ok", "MAVLINK sending");
  else setPill("pill-link", "warn", `MAVLINK ${link.armed ? "armed, " + link.gate_verdict : "disarmed"}`);
  updateSunPill(h.sun);
  const p = h.pipeline || {};
  const lag = (cam.lag_ms || {}).p50;
  const step = (p.step_ms || {}).p50;
  $("footer-health").textContent = `health ${h.status} · frames ${p.frames} · lag p50 ${fmt(lag, 1, "ms")}`
    + ` · step p50 ${fmt(step, 1, "ms")} · up ${fmt(h.uptime_s, 0, "s")}`;
  $("video-info").textContent = cam.size_wh ? `${cam.size_wh[0]}×${cam.size_wh[1]} · ${fps} fps` : "";
}

// The sun feeds the span model's sunlit near tip (chain.sun): known, below the horizon,
// unknown (no surveyed site: the chain falls back to its constant) or off.
function updateSunPill(sun) {
  const el = $("pill-sun");
  if (!sun || sun.source === "off") { setPill("pill-sun", "", "SUN off"); el.title = sun ? (sun.note || "") : ""; return; }
  if (!sun.known) { setPill("pill-sun", "warn", "SUN unknown"); el.title = sun.note || "the sun direction is not known"; return; }
  const where = `az ${sun.azimuth_deg.toFixed(0)}° el ${sun.elevation_deg.toFixed(0)}°`;
  setPill("pill-sun", sun.above_horizon ? "ok" : "", sun.above_horizon ? `SUN ${where}` : `SUN below horizon`);
  el.title = `sun from ${sun.source}: ${where}` + (sun.note ? ` (${sun.note})` : "");
}

// ---------------------------------------------------------------- track updates
function onTrack(t) {
  state.track = t;
  state.lastMsgMs = performance.now();
  state.updates += 1;
  document.body.dataset.updates = String(state.updates);
  document.body.dataset.seq = t.seq === null ? "" : String(t.seq);
  setValidity(t.valid, t.invalid_reason);
  updateNumbers(t);
  updatePills(t);
  updateNeedles(t);
  if (t.position_runway_m && !t.camera_stalled) {
    const last = state.history[state.history.length - 1];
    if (!last || last.seq !== t.seq) {
      state.history.push({ seq: t.seq, valid: t.valid, p: t.position_runway_m, gps: t.vehicle_gps });
      if (state.history.length > HISTORY_MAX) state.history.splice(0, state.history.length - HISTORY_MAX);
    }
  }
  scheduleDraw();
}

function checkStale() {
  if (state.lastMsgMs && performance.now() - state.lastMsgMs > STALE_MS) {
    setValidity(false, "no data from the station for " +
      ((performance.now() - state.lastMsgMs) / 1000).toFixed(0) + " s");
    updateNeedles(null);
  }
}

function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}${location.pathname.replace(/[^/]*$/, "")}ws/track`);
  state.ws = ws;
  ws.onopen = () => { state.retryMs = 500; };
  ws.onmessage = (ev) => {
    try { onTrack(JSON.parse(ev.data)); } catch (e) { console.warn("bad track message", e); }
  };
  ws.onclose = () => {
    state.ws = null;
    setTimeout(connect, state.retryMs);
    state.retryMs = Math.min(state.retryMs * 2, 5000);
  };
}

async function getJSON(path) {
  const r = await fetch(path, { cache: "no-store" });
  if (!r.ok && r.status !== 503) throw new Error(`${path}: HTTP ${r.status}`);
  return r.json();
}

async function pollHealth() {
  try { state.health = await getJSON("api/health"); updateHealthPills(); }
  catch (e) { setPill("pill-camera", "bad", "STATION unreachable"); }
}

// ---------------------------------------------------------------- plan and profile
function scheduleDraw() {
  if (state.drawPending) return;
  state.drawPending = true;
  requestAnimationFrame(() => { state.drawPending = false; drawPlan(); drawProfile(); });
}

function prepCanvas(c) {
  const dpr = window.devicePixelRatio || 1;
  const w = c.clientWidth || c.width;
  const h = Math.round(w / 3);
  if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
    c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
  }
  const ctx = c.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  return { ctx, w, h };
}

// Extents follow the valid track only (a tentative outlier must not rescale the views) and
// are capped; points beyond them are drawn on the edge.
const X_OUT_MAX_M = 6000, Y_MAX_M = 1500, Z_MAX_M = 800;
function validPoints() { return state.history.filter((h) => h.valid); }

function xExtent() {
  const rw = state.station ? state.station.runway : { length_m: 800 };
  let xmin = -3200;
  for (const h of validPoints()) xmin = Math.min(xmin, h.p[0] - 200);
  return [Math.max(xmin, -X_OUT_MAX_M), rw.length_m + 150];
}

function axisLabel(ctx, text, x, y) {
  ctx.fillStyle = "#8793a0"; ctx.font = "11px system-ui, sans-serif"; ctx.fillText(text, x, y);
}

function drawPoints(ctx, map, pick) {
  for (const h of state.history) {
    const [px, py] = map(pick(h.p));
    ctx.fillStyle = h.valid ? "#5aa9ff" : "#5b6470";
    ctx.fillRect(px - 1.5, py - 1.5, 3, 3);
  }
}

function drawCurrent(ctx, map, pick, gpsPick) {
  const t = state.track;
  if (!t || !t.position_runway_m) return;
  const [px, py] = map(pick(t.position_runway_m));
  ctx.beginPath(); ctx.arc(px, py, 7, 0, 2 * Math.PI);
  ctx.fillStyle = t.valid ? "#2fbf5b" : "#e5383b"; ctx.fill();
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5; ctx.stroke();
  if (!t.valid) { ctx.fillStyle = "#ff9c9e"; ctx.font = "bold 12px system-ui"; ctx.fillText("INVALID", px + 10, py - 8); }
  if (t.vehicle_gps && gpsPick) {
    const g = gpsPick(t);
    if (g) {
      const [gx, gy] = map(g);
      ctx.strokeStyle = "#ff9f1c"; ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(gx, gy); ctx.stroke();
      ctx.fillStyle = "#ff9f1c"; ctx.fillRect(gx - 4, gy - 4, 8, 8);
    }
  }
}

function gpsRunway(t) {
  // Aircraft GPS in the runway frame: small-offset approximation around the camera track
  // (the difference is metres, so a local tangent plane is exact enough for display).
  const g = t.vehicle_gps, c = t.position_geodetic, p = t.position_runway_m;
  if (!g || !c || !p || !state.station) return null;
  const R = 6378137.0, lat = c.lat_deg * Math.PI / 180;
  const dn = (g.lat_deg - c.lat_deg) * Math.PI / 180 * R;
  const de = (g.lon_deg - c.lon_deg) * Math.PI / 180 * R * Math.cos(lat);
  const du = g.alt_m - c.alt_m;
  const hd = state.station.runway.heading_deg * Math.PI / 180;
  const dx = de * Math.sin(hd) + dn * Math.cos(hd);
  const dy = -de * Math.cos(hd) + dn * Math.sin(hd);
  return [p[0] + dx, p[1] + dy, p[2] + du];
}

function drawPlan() {
  const { ctx, w, h } = prepCanvas($("plan"));
  if (!state.station) return;
  const rw = state.station.runway;
  const [xmin, xmax] = xExtent();
  let ymax = Math.max(150, rw.width_m * 3);
  for (const hp of validPoints()) ymax = Math.max(ymax, Math.abs(hp.p[1]) * 1.2);
  const cam = state.station.pose.position_runway_m;
  ymax = Math.min(Math.max(ymax, Math.abs(cam[1]) * 1.3), Y_MAX_M);
  const pad = 24;
  const sx = (w - 2 * pad) / (xmax - xmin), sy = (h - 2 * pad) / (2 * ymax);
  const map = ([x, y]) => [pad + (clamp(x, xmin, xmax) - xmin) * sx, h / 2 - clamp(y, -ymax, ymax) * sy];
  // runway and extended centreline
  const [r0x, r0y] = map([0, rw.width_m / 2]); const [r1x, r1y] = map([rw.length_m, -rw.width_m / 2]);
  ctx.fillStyle = "#3b4350"; ctx.fillRect(r0x, r0y, r1x - r0x, Math.max(2, r1y - r0y));
  ctx.strokeStyle = "#c9d1da"; ctx.setLineDash([8, 6]); ctx.lineWidth = 1;
  ctx.beginPath(); ctx.moveTo(...map([xmin, 0])); ctx.lineTo(...map([rw.length_m, 0])); ctx.stroke();
  ctx.setLineDash([]);
  // threshold and camera
  ctx.strokeStyle = "#fff"; ctx.beginPath(); ctx.moveTo(...map([0, rw.width_m])); ctx.lineTo(...map([0, -rw.width_m])); ctx.stroke();
  const [cx, cy] = map(cam);
  ctx.fillStyle = "#f2d13a"; ctx.beginPath(); ctx.moveTo(cx, cy - 7); ctx.lineTo(cx - 6, cy + 5); ctx.lineTo(cx + 6, cy + 5); ctx.fill();
  axisLabel(ctx, "camera", cx + 8, cy + 4);
  axisLabel(ctx, "threshold", map([0, 0])[0] + 4, h - 6);
  axisLabel(ctx, `${fmtDistance(-xmin)} out`, 4, h - 6);
  axisLabel(ctx, `lateral ±${ymax.toFixed(0)} m (exaggerated)`, w - 190, 14);
  drawPoints(ctx, map, (p) => [p[0], p[1]]);
  drawCurrent(ctx, map, (p) => [p[0], p[1]], (t) => { const g = gpsRunway(t); return g ? [g[0], g[1]] : null; });
}

function drawProfile() {
  const { ctx, w, h } = prepCanvas($("profile"));
  if (!state.station) return;
  const rw = state.station.runway;
  const [xmin, xmax] = xExtent();
  const tanGp = Math.tan(rw.glide_path_deg * Math.PI / 180);
  let zmax = Math.max(60, rw.threshold_crossing_height_m + -xmin * tanGp) * 1.15;
  for (const hp of validPoints()) zmax = Math.max(zmax, hp.p[2] * 1.15);
  zmax = Math.min(zmax, Z_MAX_M);
  const pad = 24;
  const sx = (w - 2 * pad) / (xmax - xmin), sz = (h - 2 * pad) / (zmax + 10);
  const map = ([x, z]) => [pad + (clamp(x, xmin, xmax) - xmin) * sx, h - pad - clamp(z, -10, zmax) * sz];
  ctx.strokeStyle = "#6b5b3e"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(...map([xmin, 0])); ctx.lineTo(...map([xmax, 0])); ctx.stroke();
  ctx.strokeStyle = "#3b4350"; ctx.lineWidth = 5;
  ctx.beginPath(); ctx.moveTo(...map([0, 0])); ctx.lineTo(...map([rw.length_m, 0])); ctx.stroke();
  // glide path from its ground intercept back out
  const gpipX = rw.threshold_crossing_height_m / tanGp;
  ctx.strokeStyle = "#c9d1da"; ctx.setLineDash([8, 6]); ctx.lineWidth = 1;
  ctx.beginPath(); ctx.moveTo(...map([gpipX, 0])); ctx.lineTo(...map([xmin, (gpipX - xmin) * tanGp])); ctx.stroke();
  ctx.setLineDash([]);
  axisLabel(ctx, `glide path ${rw.glide_path_deg.toFixed(1)}°`, pad + 4, map([xmin, (gpipX - xmin) * tanGp])[1] - 6);
  axisLabel(ctx, `${zmax.toFixed(0)} m`, 4, 14);
  axisLabel(ctx, "threshold", map([0, 0])[0] + 4, h - 6);
  drawPoints(ctx, map, (p) => [p[0], p[2]]);
  drawCurrent(ctx, map, (p) => [p[0], p[2]], (t) => { const g = gpsRunway(t); return g ? [g[0], g[2]] : null; });
}

// ---------------------------------------------------------------- start
async function start() {
  buildDots();
  updateNeedles(null);
  const img = $("video");
  img.addEventListener("error", () => { setTimeout(() => { img.src = "api/video?retry=" + Date.now(); }, 2000); });
  try {
    state.station = await getJSON("api/station");
    $("station-name").textContent = state.station.name;
  } catch (e) { console.warn("station info unavailable", e); }
  try {
    const hist = await getJSON("api/track/history?max_points=3000");
    for (const p of hist.points) {
      if (p.position_runway_m) state.history.push({ seq: p.seq, valid: p.valid, p: p.position_runway_m });
    }
  } catch (e) { console.warn("history unavailable", e); }
  connect();
  pollHealth();
  setInterval(pollHealth, 2000);
  setInterval(checkStale, 500);
  window.addEventListener("resize", scheduleDraw);
  scheduleDraw();
}

start();

// The millsim console: live traces from /console/telemetry, state from /mill/state, controls on the REST API.
// Only this server is contacted; the API token (when the server wants one) is kept in this tab's session.
"use strict";

const TOKEN_KEY = "millsim-token";
const WINDOW_S = 20;
const MAX_EVENTS = 100;
const $ = (id) => document.getElementById(id);

// --- REST ------------------------------------------------------------------------------------------

class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
  }
}

async function api(method, path, body, contentType = "application/json") {
  const headers = {};
  const token = sessionStorage.getItem(TOKEN_KEY);
  if (token && method !== "GET") headers.Authorization = `Bearer ${token}`;
  let payload;
  if (body !== undefined) {
    headers["Content-Type"] = contentType;
    payload = contentType === "application/json" ? JSON.stringify(body) : body;
  }
  const response = await fetch(path, { method, headers, body: payload });
  let data = null;
  try {
    data = await response.json();
  } catch (_) {
    data = null;
  }
  if (!response.ok) {
    const detail = data && data.detail ? data.detail : `${response.status} ${response.statusText}`;
    throw new ApiError(response.status, typeof detail === "string" ? detail : JSON.stringify(detail));
  }
  return data;
}

function show(element, text, isError = false) {
  element.textContent = text;
  element.classList.toggle("error", isError);
  element.classList.toggle("ok", !isError && text !== "");
}

function refusal(error) {
  if (error instanceof ApiError && error.status === 401) return `refused: ${error.message} (enter the API token above)`;
  return `refused: ${error.message}`;
}

// --- the finishing train: loopers and stands ---------------------------------------------------------

const loopers = new Map(); // number -> {panel, plots, readout}
const stands = new Map(); // number -> {plot, readout}
let layoutKey = "";
let controllerNames = [];

function buildLayout(state) {
  const key = `${state.loopers.map((l) => l.looper)}|${state.stands.map((s) => s.stand)}`;
  if (key === layoutKey) return;
  layoutKey = key;
  loopers.clear();
  stands.clear();
  const train = $("train");
  const looperBox = $("loopers");
  const standBox = $("stands");
  train.replaceChildren();
  looperBox.replaceChildren();
  standBox.replaceChildren();
  state.stands.forEach((stand, i) => {
    const cell = document.createElement("div");
    cell.className = "stand-cell";
    cell.innerHTML = `<b>${stand.name}</b><span class="speed">–</span><span class="gauge">–</span>`;
    train.append(cell);
    const panel = document.createElement("div");
    panel.className = "stand panel";
    panel.innerHTML = `<h3>${stand.name} <small>roll speed</small></h3><canvas class="plot" width="220" height="80"></canvas>`;
    standBox.append(panel);
    const plot = new TracePlot(panel.querySelector("canvas"), {
      windowS: WINDOW_S,
      unit: "m/s",
      minSpan: 0.01,
      series: [
        { name: "V_R", color: "#5fd3f3" },
        { name: "ref", color: "#f3c35f", dash: [4, 3], width: 1 },
      ],
    });
    stands.set(String(stand.stand), { plot, cell });
    const looper = state.loopers[i];
    if (looper && i < state.stands.length - 1) train.append(looperCell(looper));
  });
  for (const looper of state.loopers) looperBox.append(looperPanel(looper, state));
  fillControllerSelects();
  for (const looper of state.loopers) loopers.get(String(looper.looper)).panel.querySelector("select").value = looper.controller;
}

function looperCell(looper) {
  const cell = document.createElement("div");
  cell.className = "looper-cell";
  cell.dataset.looper = looper.looper;
  cell.innerHTML = `<span>L${looper.looper}</span><span class="theta">–</span><span class="sigma">–</span>`;
  return cell;
}

function looperPanel(looper, state) {
  const n = String(looper.looper);
  const panel = $("looper-template").content.firstElementChild.cloneNode(true);
  panel.id = `looper-${n}`;
  panel.dataset.looper = n;
  panel.querySelector(".n").textContent = n;
  const i = state.stands.findIndex((s) => s.stand === looper.looper);
  if (i >= 0 && state.stands[i + 1]) panel.querySelector(".between").textContent = `${state.stands[i].name}–${state.stands[i + 1].name}`;
  const plot = (selector, unit, series, minSpan) =>
    new TracePlot(panel.querySelector(selector), { windowS: WINDOW_S, unit, series, minSpan });
  const plots = {
    theta: plot(".theta", "θ deg", [
      { name: "θ", color: "#5fd3f3" },
      { name: "θ_r", color: "#f3c35f", dash: [4, 3], width: 1 },
    ], 0.2),
    sigma: plot(".sigma", "σ MPa", [
      { name: "σ", color: "#8cf35f" },
      { name: "σ_r", color: "#f3c35f", dash: [4, 3], width: 1 },
    ], 0.2),
    commands: plot(".commands", "u: torque kN·m, speed cm/s", [
      { name: "torque", color: "#f35fa4" },
      { name: "speed", color: "#b48cf3" },
    ], 0.2),
  };
  panel.querySelector("form.setpoint").addEventListener("submit", (e) => submitSetpoint(e, n, panel));
  panel.querySelector("form.switch").addEventListener("submit", (e) => submitController(e, n, panel));
  loopers.set(n, { panel, plots, cell: null });
  return panel;
}

function fillControllerSelects() {
  for (const select of document.querySelectorAll("select.controller-names")) {
    const keep = select.value;
    select.replaceChildren(...controllerNames.map((name) => new Option(name, name)));
    if (controllerNames.includes(keep)) select.value = keep;
  }
}

// --- telemetry over the WebSocket --------------------------------------------------------------------

let framesReceived = 0;
let lastReadout = 0;

function onFrame(frame) {
  framesReceived += 1;
  for (const [n, p] of Object.entries(frame.loopers)) {
    const looper = loopers.get(n);
    if (!looper) continue;
    looper.plots.theta.push(p.t, [p.theta_deg, p.theta_ref_deg]);
    looper.plots.sigma.push(p.t, [p.sigma_mpa, p.sigma_ref_mpa]);
    looper.plots.commands.push(p.t, [p.u0[0] + p.u1[0], p.u0[1] + p.u1[1]]);
  }
  for (const [n, p] of Object.entries(frame.stands)) {
    const stand = stands.get(n);
    if (stand) stand.plot.push(p.t, [p.speed_m_s, p.speed_ref_m_s]);
  }
  const now = performance.now();
  if (now - lastReadout > 100) {
    lastReadout = now;
    updateReadouts(frame);
  }
}

function updateReadouts(frame) {
  $("sim-time").textContent = frame.t.toFixed(2);
  $("sim-time").dataset.t = frame.t;
  $("frames").textContent = framesReceived;
  $("frames").dataset.count = framesReceived;
  for (const [n, p] of Object.entries(frame.loopers)) {
    const looper = loopers.get(n);
    if (!looper) continue;
    looper.panel.querySelector(".controller").textContent = p.controller;
    const cell = document.querySelector(`.looper-cell[data-looper="${n}"]`);
    if (cell) {
      cell.querySelector(".theta").textContent = `${p.theta_deg.toFixed(2)}°`;
      cell.querySelector(".sigma").textContent = `${p.sigma_mpa.toFixed(2)} MPa`;
    }
  }
  for (const [n, p] of Object.entries(frame.stands)) {
    const stand = stands.get(n);
    if (!stand) continue;
    stand.cell.querySelector(".speed").textContent = `${p.speed_m_s.toFixed(3)} m/s`;
    stand.cell.querySelector(".gauge").textContent = `${p.exit_thickness_mm.toFixed(2)} mm`;
  }
}

function onEvent(event) {
  const item = document.createElement("li");
  item.dataset.kind = event.kind;
  item.textContent = `t=${Number(event.t).toFixed(2)} s  ${event.kind}: ${event.detail}`;
  const list = $("events");
  list.prepend(item);
  while (list.children.length > MAX_EVENTS) list.lastElementChild.remove();
}

function connectTelemetry() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const socket = new WebSocket(`${scheme}://${location.host}/console/telemetry`);
  const badge = $("socket");
  socket.onopen = () => {
    badge.dataset.state = "open";
    badge.textContent = "telemetry: live";
  };
  socket.onmessage = (message) => {
    const data = JSON.parse(message.data);
    if (data.type === "telemetry") onFrame(data);
    else if (data.type === "event") onEvent(data);
    else if (data.type === "stats") $("frames-dropped").textContent = data.dropped;
    else if (data.type === "hello") badge.title = `${data.rate_hz.toFixed(0)} frames/s, queue of ${data.queue_frames}`;
  };
  socket.onclose = () => {
    badge.dataset.state = "closed";
    badge.textContent = "telemetry: reconnecting";
    setTimeout(connectTelemetry, 1000);
  };
}

function render() {
  for (const looper of loopers.values()) for (const plot of Object.values(looper.plots)) plot.draw();
  for (const stand of stands.values()) stand.plot.draw();
  requestAnimationFrame(render);
}

// --- the mill's state --------------------------------------------------------------------------------

async function pollState() {
  try {
    const state = await api("GET", "/mill/state");
    buildLayout(state);
    $("mill-name").textContent = state.mill;
    const status = $("status");
    status.dataset.status = state.status;
    status.textContent = state.status;
    $("coil").textContent = state.coil ?? "–";
    $("schedule").textContent = state.schedule ? state.schedule.name : "–";
    const lag = state.lag_ms;
    $("lag").textContent = lag.p50 === null ? "–" : `${lag.p50.toFixed(2)} / ${lag.p99.toFixed(2)}`;
    $("drops").textContent = state.telemetry.samples_dropped + state.telemetry.dropped;
    const problem = faultLine(state.fault) || state.last_error;
    $("error-line").hidden = !problem;
    $("error-line").textContent = problem || "";
    showPending(state.pending);
    for (const looper of state.loopers) {
      const entry = loopers.get(String(looper.looper));
      if (!entry) continue;
      entry.panel.querySelector("[name=theta_deg]").placeholder = looper.theta_ref_deg.toFixed(2);
      entry.panel.querySelector("[name=sigma_mpa]").placeholder = looper.sigma_ref_mpa.toFixed(2);
      entry.panel.querySelector(".controller").textContent = looper.controller;
    }
  } catch (error) {
    $("status").dataset.status = "unknown";
    $("status").textContent = "unreachable";
  }
  setTimeout(pollState, 1000);
}

// A schedule that faulted too often (GET /mill/state's `fault`, where the server reports one).
function faultLine(fault) {
  if (!fault) return "";
  return `faulted: ${fault.name}: ${fault.reason} (${fault.faults} faults in ${fault.window_s} s); ${fault.action} since ${fault.since_utc}`;
}

// Optional endpoints, found in the server's OpenAPI document rather than assumed.
let canCancelCoil = false;

async function detectEndpoints() {
  try {
    const paths = (await api("GET", "/openapi.json")).paths;
    canCancelCoil = Boolean(paths["/mill/schedule/pending"] && paths["/mill/schedule/pending"].delete);
  } catch (_) {
    canCancelCoil = false;
  }
}

function showPending(pending) {
  const parts = [];
  if (pending && pending.schedule) parts.push(`coil ${pending.schedule.name} synthesizing since ${pending.schedule.since_utc}`);
  if (pending && pending.controllers) {
    for (const [n, name] of Object.entries(pending.controllers)) parts.push(`looper ${n}: ${name} synthesizing`);
  }
  $("pending-line").hidden = parts.length === 0;
  $("pending-text").textContent = parts.join("; ");
  $("coil-cancel").hidden = !(canCancelCoil && pending && pending.schedule);
}

async function cancelCoil() {
  try {
    const cancelled = await api("DELETE", "/mill/schedule/pending");
    show($("coil-result"), `coil change to ${cancelled.name || "the pending schedule"} cancelled`);
  } catch (error) {
    show($("coil-result"), refusal(error), true);
  }
}

// --- controls ----------------------------------------------------------------------------------------

async function submitSetpoint(event, n, panel) {
  event.preventDefault();
  const form = event.target;
  const body = {};
  for (const name of ["theta_deg", "sigma_mpa"]) {
    if (form.elements[name].value !== "") body[name] = Number(form.elements[name].value);
  }
  const result = panel.querySelector(".result");
  try {
    const applied = await api("PUT", `/mill/loopers/${n}/setpoint`, body);
    show(result, `θ_r = ${applied.theta_ref_deg} deg, σ_r = ${applied.sigma_ref_mpa} MPa from t = ${applied.t_s.toFixed(2)} s`);
    form.reset();
  } catch (error) {
    show(result, refusal(error), true);
  }
}

async function submitController(event, n, panel) {
  event.preventDefault();
  const result = panel.querySelector(".result");
  const controller = event.target.elements.controller.value;
  try {
    await api("PUT", `/mill/loopers/${n}/controller`, { controller });
    show(result, `${controller}: synthesizing, switches when ready`);
  } catch (error) {
    show(result, refusal(error), true);
  }
}

async function uploadSchedule() {
  const file = $("schedule-file").files[0];
  if (!file) return;
  const text = await file.text();
  const type = file.name.endsWith(".json") ? "application/json" : "application/yaml";
  try {
    const stored = await api("POST", "/schedules", text, type);
    show($("schedule-result"), `stored ${stored.name} as ${stored.id}`);
    await loadSchedules(stored.id);
  } catch (error) {
    show($("schedule-result"), refusal(error), true);
  }
  $("schedule-file").value = "";
}

async function loadSchedules(selected) {
  const list = await api("GET", "/schedules");
  const select = $("schedule-select");
  select.replaceChildren(...list.map((s) => new Option(`${s.name} (${s.id.slice(0, 8)})`, s.id)));
  if (selected) select.value = selected;
}

async function changeCoil() {
  const body = { schedule_id: $("schedule-select").value, controller: $("coil-controller").value };
  try {
    const pending = await api("PUT", "/mill/schedule", body);
    show($("coil-result"), `${pending.name}: synthesizing since ${pending.since_utc}`);
  } catch (error) {
    show($("coil-result"), refusal(error), true);
  }
}

let scenarios = [];

async function loadScenarios() {
  scenarios = await api("GET", "/scenarios");
  const select = $("scenario-select");
  select.replaceChildren(...scenarios.map((s) => new Option(s.name, s.name)));
  describeScenario();
}

function describeScenario() {
  const s = scenarios.find((x) => x.name === $("scenario-select").value);
  $("scenario-description").textContent = s
    ? `${s.description} — ${s.schedule}, loopers ${s.loopers.join(", ")}, ${s.duration_s} s, controllers ${s.controllers.join(", ")}`
    : "";
}

let runEvents = null;

async function postRun() {
  const body = { scenario: $("scenario-select").value };
  const controllers = $("run-controllers").value.split(/[\s,]+/).filter(Boolean);
  if (controllers.length) body.controllers = controllers;
  $("run-links").hidden = true;
  try {
    const run = await api("POST", "/runs", body);
    show($("run-result"), `run ${run.id}: ${run.status}`);
    followRun(run.id);
  } catch (error) {
    show($("run-result"), refusal(error), true);
  }
}

function followRun(id) {
  if (runEvents) runEvents.close();
  runEvents = new EventSource(`/runs/${id}/events`);
  const update = (message) => {
    const data = JSON.parse(message.data);
    $("run-progress").value = data.progress ?? 0;
    $("run-status").textContent = `${data.status}${data.message ? `: ${data.message}` : ""}`;
    $("run-status").dataset.status = data.status;
    if (["done", "failed", "cancelled", "deleted"].includes(data.status)) {
      runEvents.close();
      runEvents = null;
      if (data.status === "done") {
        $("run-mcap").href = `/runs/${id}/archive`;
        $("run-json").href = `/runs/${id}`;
        $("run-links").hidden = false;
      }
    }
  };
  for (const name of ["queued", "running", "done", "failed", "cancelled", "deleted"]) runEvents.addEventListener(name, update);
}

async function setUpToken() {
  const form = $("token-form");
  const state = $("token-state");
  const describe = (required) => {
    const has = Boolean(sessionStorage.getItem(TOKEN_KEY));
    state.textContent = has ? "token set" : required ? "this server needs a token" : "no token needed";
  };
  let required = false;
  try {
    required = (await api("GET", "/health")).token_required;
  } catch (_) {
    required = false;
  }
  describe(required);
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const value = $("token").value.trim();
    if (value) sessionStorage.setItem(TOKEN_KEY, value);
    else sessionStorage.removeItem(TOKEN_KEY);
    $("token").value = "";
    describe(required);
  });
}

async function start() {
  controllerNames = await api("GET", "/controllers");
  fillControllerSelects();
  $("coil-controller").value = controllerNames.includes("ismc-hinf") ? "ismc-hinf" : controllerNames[0];
  $("schedule-file").addEventListener("change", uploadSchedule);
  $("schedule-switch").addEventListener("click", changeCoil);
  $("scenario-select").addEventListener("change", describeScenario);
  $("run-post").addEventListener("click", postRun);
  $("coil-cancel").addEventListener("click", cancelCoil);
  await Promise.all([setUpToken(), loadSchedules(), loadScenarios(), detectEndpoints()]);
  await pollState();
  connectTelemetry();
  requestAnimationFrame(render);
}

start();

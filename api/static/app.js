// The inspection page: plan list, plan page, create form, comparison. Views by path.

import { api, ApiError, clearToken, getToken, setToken, sleep, takeTokenFromHash } from "./api.js";
import { rateFor, rpyDeg, sampleAt } from "./geometry.js";
import { el, motorSeries, PLAN_COLOURS, plot, tablePlot } from "./plot.js";
import { RobotView } from "./robot3d.js";

const main = document.getElementById("main");
const PAGE = 20;
const POLL_MS = 150;
const FINISH_TIMEOUT_MS = 180000;

// ---------------------------------------------------------------- DOM helpers

/** h("tag.class", {attr: value, onclick: fn, text: "..."}, ...children) */
function h(spec, attrs = {}, ...children) {
  const [tag, ...classes] = spec.split(".");
  const node = document.createElement(tag || "div");
  if (classes.length) node.className = classes.join(" ");
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "text") node.textContent = v;
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else if (k === "value") node.value = v;
    else if (v === true) node.setAttribute(k, "");
    else node.setAttribute(k, String(v));
  }
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    node.appendChild(typeof c === "string" || typeof c === "number" ? document.createTextNode(String(c)) : c);
  }
  return node;
}

function clear(node) {
  while (node.firstChild) node.removeChild(node.firstChild);
  return node;
}

function num(v, digits = 3) {
  return v === null || v === undefined || !Number.isFinite(v) ? "—" : Number(v).toFixed(digits);
}

function pct(ratio, digits = 1) {
  return ratio === null || ratio === undefined ? "—" : `${(ratio * 100).toFixed(digits)} %`;
}

/** A time stamp in UTC, to the second, saying so: "2026-12-18 03:04:05 UTC" (the API's times are UTC). */
function when(iso) {
  if (!iso) return "—";
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : `${d.toISOString().slice(0, 19).replace("T", " ")} UTC`;
}

/** SI units of the members of planner.Limits (the singularity margin is a pure number). */
const LIMIT_UNITS = { force: "N", velocity: "m/s", acceleration: "m/s²", jerk: "m/s³", platform_speed: "m/s",
  platform_angular_speed: "rad/s", table_margin: "m", singularity_margin: "" };

/** Every limit that is set, with its unit: "force 13 N, velocity 1 m/s, jerk 500 m/s³". */
function limitsText(limits) {
  return Object.entries(limits || {}).filter(([, v]) => v !== null && v !== undefined)
    .map(([k, v]) => `${k.replaceAll("_", " ")} ${v}${LIMIT_UNITS[k] ? ` ${LIMIT_UNITS[k]}` : ""}`).join(", ") || "—";
}

function badge(status) {
  return h(`span.badge.status-${status}`, { text: status, "data-status": status });
}

function setTitle(text) {
  document.title = `${text} · planar-robot`;
}

// ------------------------------------------------------------------ problems

const KNOWN = new Set(["type", "title", "status", "detail", "instance", "errors"]);

/** A problem (RFC 9457) shown for people: title, status, detail, field errors, the rest. */
function problemView(err, { onRetry } = {}) {
  const p = err instanceof ApiError ? err.problem : { title: "Unexpected error", detail: String((err && err.message) || err) };
  const status = err instanceof ApiError ? err.status || p.status : p.status;
  const box = h("section.problem", { role: "alert", "data-problem-type": p.type || "" });
  box.appendChild(h("h2", { text: `${p.title || "Error"}${status ? ` (HTTP ${status})` : ""}` }));
  if (p.detail) box.appendChild(h("p.detail", { text: p.detail }));
  if (Array.isArray(p.errors) && p.errors.length) {
    box.appendChild(
      h("ul.field-errors", {}, p.errors.map((e) =>
        h("li", {}, h("code", { text: e.pointer || e.parameter || "" }), " ", e.detail || e.msg || JSON.stringify(e)))),
    );
  }
  const extra = Object.fromEntries(Object.entries(p).filter(([k]) => !KNOWN.has(k)));
  if (Object.keys(extra).length) {
    box.appendChild(h("details", { open: true }, h("summary", { text: "Explanation" }), h("pre", { text: JSON.stringify(extra, null, 2) })));
  }
  if (p.type) box.appendChild(h("p.meta", {}, "Type: ", h("code", { text: p.type }), p.instance ? ` at ${p.instance}` : ""));
  const actions = h("p.actions");
  if (status === 401 || status === 403) {
    actions.appendChild(h("button", { type: "button", text: "Use another token", onclick: () => { clearToken(); route(); } }));
  }
  if (onRetry) actions.appendChild(h("button", { type: "button", text: "Retry", onclick: onRetry }));
  if (actions.childNodes.length) box.appendChild(actions);
  return box;
}

/** The page's own "not found", for a path under /ui/ that is no page (no token needed). */
function notFoundView() {
  setTitle("Not found");
  clear(main).appendChild(h("section.problem.not-found", { role: "alert", id: "not-found" },
    h("h1", { text: "No such page" }),
    h("p.detail", {}, "There is nothing at ", h("code", { text: location.pathname }), "."),
    h("p", {}, "The pages are ", h("a", { href: "/ui/", text: "the plan list" }), ", ",
      h("a", { href: "/ui/new", text: "a new plan" }), ", ",
      h("a", { href: "/ui/compare", text: "the comparison" }), " and a plan's own page, /ui/plans/{id}.")));
  main.dataset.ready = "not-found";
}

function fail(err) {
  clear(main).appendChild(problemView(err, { onRetry: route }));
}

// --------------------------------------------------------------------- token

function tokenView(message) {
  setTitle("API token");
  const input = h("input", { id: "token-input", type: "password", autocomplete: "off", required: true, minlength: 1, "aria-describedby": "token-help" });
  const form = h("form.card.token-form", {
    "aria-labelledby": "token-heading",
    onsubmit: (e) => {
      e.preventDefault();
      if (!input.value.trim()) return;
      setToken(input.value);
      route();
    },
  },
  h("h1", { id: "token-heading", text: "API token" }),
  message ? h("p.problem", { role: "alert", text: message }) : null,
  h("p", { id: "token-help", text: "The API needs a Bearer token (scope read to look, plan to create plans). It is kept in this tab's session storage only; you can also open the page with #token=... in the address." }),
  h("label", { for: "token-input", text: "Token" }), input,
  h("p.actions", {}, h("button", { type: "submit", text: "Use token" })));
  clear(main).appendChild(form);
  input.focus();
}

function sessionBar() {
  const bar = clear(document.getElementById("session"));
  if (getToken()) {
    bar.appendChild(h("span", { text: "Token set" }));
    bar.appendChild(h("button.link", { type: "button", text: "Forget token", onclick: () => { clearToken(); route(); } }));
  }
}

// ---------------------------------------------------------------------- robot

let robotCache = null;
async function robotInfo() {
  if (!robotCache) robotCache = await api("/v1/robot");
  return robotCache;
}

// ------------------------------------------------------------------ plan list

async function listView() {
  setTitle("Plans");
  const q = new URLSearchParams(location.search);
  const offset = Math.max(0, parseInt(q.get("offset") || "0", 10) || 0);
  const size = Math.min(200, Math.max(1, parseInt(q.get("limit") || String(PAGE), 10) || PAGE));
  const filters = { status: q.get("status") || "", method: q.get("method") || "", name: q.get("name") || "" };
  const params = new URLSearchParams({ limit: String(size), offset: String(offset) });
  for (const [k, v] of Object.entries(filters)) if (v) params.set(k, v);
  const page = await api(`/v1/plans?${params}`);

  const go = (changes) => {
    const next = new URLSearchParams(location.search);
    for (const [k, v] of Object.entries(changes)) {
      if (v === "" || v === null || v === undefined) next.delete(k);
      else next.set(k, String(v));
    }
    history.pushState(null, "", `/ui/?${next}`);
    route();
  };
  const select = (name, label, options) =>
    h("label", {}, label, " ", h("select", { name, onchange: (e) => go({ [name]: e.target.value, offset: 0 }) },
      options.map(([v, t]) => h("option", { value: v, text: t, selected: filters[name] === v }))));
  const nameInput = h("input", { type: "search", name: "name", value: filters.name, placeholder: "exact name" });
  const filterForm = h("form.filters", { role: "search", onsubmit: (e) => { e.preventDefault(); go({ name: nameInput.value.trim(), offset: 0 }); } },
    select("status", "Status", [["", "any"], ["queued", "queued"], ["running", "running"], ["done", "done"], ["failed", "failed"]]),
    select("method", "Method", [["", "any"], ["path", "path"], ["optimal", "optimal"]]),
    h("label", {}, "Name ", nameInput),
    h("button", { type: "submit", text: "Filter" }));

  const chosen = new Set();
  const compare = h("button", { type: "button", id: "compare-selected", disabled: true, text: "Compare the two selected",
    onclick: () => { const [a, b] = [...chosen]; location.assign(`/ui/compare?a=${encodeURIComponent(a)}&b=${encodeURIComponent(b)}`); } });
  const rows = page.items.map((p) =>
    h("tr", { "data-plan-id": p.id },
      h("td", {}, h("input", { type: "checkbox", "aria-label": `select ${p.name || p.id} to compare`, disabled: p.status !== "done",
        onchange: (e) => { if (e.target.checked) chosen.add(p.id); else chosen.delete(p.id); compare.disabled = chosen.size !== 2; } })),
      h("td", {}, h("a", { href: `/ui/plans/${encodeURIComponent(p.id)}`, text: p.name || p.id.slice(0, 8) }),
        p.name ? h("div.sub", {}, h("code", { text: p.id.slice(0, 8) })) : null),
      h("td", { text: p.method }),
      h("td", {}, badge(p.status)),
      h("td.num", { text: p.duration === null ? "—" : `${num(p.duration, 3)} s` }),
      h("td.num", { text: p.waypoints }),
      h("td", { text: p.certificate ? p.certificate.binding : p.error ? p.error.title : "" }),
      h("td", { text: when(p.created_at) })));
  const last = Math.min(offset + page.items.length, page.total);
  const pager = h("nav.pager", { "aria-label": "Pages" },
    h("button", { type: "button", text: "← Newer", disabled: offset === 0, onclick: () => go({ offset: Math.max(0, offset - size) }) }),
    h("span", { id: "page-info", text: page.total ? `${offset + 1}–${last} of ${page.total}` : "no plans" }),
    h("button", { type: "button", text: "Older →", disabled: offset + size >= page.total, onclick: () => go({ offset: offset + size }) }));

  clear(main).append(
    h("div.heading", {}, h("h1", { text: "Plans" }), h("a.button", { href: "/ui/new", text: "New plan" })),
    filterForm,
    page.items.length
      ? h("table.plans", { id: "plan-table" },
        h("caption.visually-hidden", { text: "Plans, newest first" }),
        h("thead", {}, h("tr", {}, ["", "Plan", "Method", "Status", "Duration", "Waypoints", "Binding / error", "Created"].map((t) => h("th", { scope: "col", text: t })))),
        h("tbody", {}, rows))
      : h("p.empty", { text: "No plans yet. Create one with New plan." }),
    h("div.toolbar", {}, compare, pager));
}

// ----------------------------------------------------------------- plan form

function numberInput(name, value, { step = "any", label, required = true, min, max } = {}) {
  return h("input", { type: "number", name, step, value: value === null || value === undefined ? "" : String(value), required, min, max, "aria-label": label, inputmode: "decimal" });
}

async function newView() {
  setTitle("New plan");
  const robot = await robotInfo();
  const home = robot.home_pose.position.map((v) => Number(v.toFixed(4)));
  const limits = robot.default_limits;
  const body = h("tbody");
  const poses = [
    { position: home, rpy: [0, 0, 0] },
    { position: [home[0] + 0.03, home[1] + 0.01, home[2]], rpy: [0, 0, 10] },
  ];

  const renumber = () => {
    const rows = [...body.children];
    rows.forEach((row, i) => {
      const label = i === 0 ? "Start" : i === rows.length - 1 ? "Goal" : `Via ${i}`;
      row.querySelector("th").textContent = label;
      row.dataset.index = String(i);
      row.querySelectorAll("input").forEach((inp) => inp.setAttribute("aria-label", `${label} ${inp.dataset.field}`));
      const remove = row.querySelector("button.remove");
      remove.hidden = i === 0 || i === rows.length - 1;
    });
  };
  const poseRow = (pose) => {
    const cells = ["x", "y", "z"].map((f, k) => {
      const inp = numberInput(`${f}`, pose.position[k], { min: -100, max: 100 });
      inp.dataset.field = `${f} (m)`;
      return h("td", {}, inp);
    });
    const angles = ["roll", "pitch", "yaw"].map((f, k) => {
      const inp = numberInput(`${f}`, pose.rpy[k], { min: -3600, max: 3600 });
      inp.dataset.field = `${f} (deg)`;
      return h("td", {}, inp);
    });
    const row = h("tr.pose", {}, h("th", { scope: "row" }), cells, angles,
      h("td", {}, h("button.remove", { type: "button", text: "Remove", onclick: () => { row.remove(); renumber(); } })));
    return row;
  };
  poses.forEach((p) => body.appendChild(poseRow(p)));
  renumber();

  const addVia = () => {
    const rows = [...body.children];
    const goal = rows[rows.length - 1];
    const prev = rows[rows.length - 2];
    const mid = (name) => {
      const a = parseFloat(prev.querySelector(`input[name=${name}]`).value) || 0;
      const b = parseFloat(goal.querySelector(`input[name=${name}]`).value) || 0;
      return Number(((a + b) / 2).toFixed(4));
    };
    body.insertBefore(poseRow({ position: ["x", "y", "z"].map(mid), rpy: ["roll", "pitch", "yaw"].map(mid) }), goal);
    renumber();
  };

  const limitFields = [
    ["force", "Force per motor axis", "N", limits.force, true],
    ["velocity", "Speed per motor axis", "m/s", limits.velocity, true],
    ["acceleration", "Acceleration per motor axis", "m/s²", limits.acceleration, false],
    ["jerk", "Jerk per motor axis", "m/s³", limits.jerk, false],
    ["platform_speed", "Platform speed", "m/s", limits.platform_speed, false],
    ["platform_angular_speed", "Platform angular speed", "rad/s", limits.platform_angular_speed, false],
    ["table_margin", "Table margin", "m", limits.table_margin, true],
    ["singularity_margin", "Singularity margin", "", limits.singularity_margin, true],
  ];
  const limitInputs = {};
  const limitsBox = h("fieldset.limits", {}, h("legend", { text: "Limits (empty: none)" }),
    limitFields.map(([key, label, unit, value, required]) => {
      const id = `limit-${key}`;
      limitInputs[key] = numberInput(key, value, { required, min: 0 });
      limitInputs[key].id = id;
      limitInputs[key].removeAttribute("aria-label");
      return h("div.field", {}, h("label", { for: id, text: `${label}${unit ? `, ${unit}` : ""}` }), limitInputs[key]);
    }));

  const method = h("select", { id: "plan-method", name: "method" },
    h("option", { value: "path", text: "path: time-optimal along the path (toppra)" }),
    h("option", { value: "optimal", text: "optimal: time-optimal between the poses (CasADi/IPOPT)" }));
  const name = h("input", { id: "plan-name", name: "name", maxlength: 200, placeholder: "optional label" });
  const budget = h("input", { id: "plan-budget", name: "time_budget_s", type: "number", step: "any", min: 0.1, max: 3600, placeholder: "server default" });
  const status = h("div.status", { id: "create-status", role: "status", "aria-live": "polite" });
  const submit = h("button", { type: "submit", id: "create-plan", text: "Create plan" });

  const request = () => {
    const waypoints = [...body.children].map((row) => {
      const v = (n) => parseFloat(row.querySelector(`input[name=${n}]`).value);
      return { position: ["x", "y", "z"].map(v), rpy_deg: ["roll", "pitch", "yaw"].map(v) };
    });
    const lim = {};
    for (const [key] of limitFields) {
      const raw = limitInputs[key].value.trim();
      if (raw !== "") lim[key] = parseFloat(raw);
    }
    const out = { method: method.value, waypoints, limits: lim };
    if (name.value.trim()) out.name = name.value.trim();
    if (budget.value.trim()) out.time_budget_s = parseFloat(budget.value);
    return out;
  };

  const markInvalid = (problem) => {
    form.querySelectorAll("[aria-invalid]").forEach((n) => n.removeAttribute("aria-invalid"));
    for (const e of (problem && problem.errors) || []) {
      const m = /^\/waypoints\/(\d+)(?:\/(position|rpy_deg)(?:\/(\d))?)?/.exec(e.pointer || "");
      if (m) {
        const row = body.children[Number(m[1])];
        if (!row) continue;
        const names = m[2] === "rpy_deg" ? ["roll", "pitch", "yaw"] : ["x", "y", "z"];
        const which = m[3] !== undefined ? [names[Number(m[3])]] : m[2] ? names : [...names, "roll", "pitch", "yaw"];
        which.forEach((n) => row.querySelector(`input[name=${n}]`).setAttribute("aria-invalid", "true"));
      }
      const l = /^\/limits\/(\w+)/.exec(e.pointer || "");
      if (l && limitInputs[l[1]]) limitInputs[l[1]].setAttribute("aria-invalid", "true");
    }
  };

  const form = h("form.card.plan-form", { id: "plan-form", novalidate: false, "aria-labelledby": "form-heading",
    onsubmit: async (e) => {
      e.preventDefault();
      submit.disabled = true;
      clear(status).appendChild(h("p", { text: "Sending…" }));
      try {
        const created = await api("/v1/plans", { method: "POST", body: request(), headers: { "Idempotency-Key": crypto.randomUUID ? crypto.randomUUID() : String(Math.random()) } });
        markInvalid(null);
        const done = await follow(created.id, (p) => {
          clear(status).append(h("p", {}, "Plan ", h("a", { href: `/ui/plans/${created.id}`, text: created.id.slice(0, 8) }), " is ", badge(p.status), "…"));
        });
        if (done.status === "done") {
          location.assign(`/ui/plans/${encodeURIComponent(done.id)}`);
          return;
        }
        clear(status).append(h("p", {}, "Plan ", h("a", { href: `/ui/plans/${done.id}`, text: done.id.slice(0, 8) }), " ", badge(done.status)),
          done.error ? problemView(new ApiError(done.error.status || 0, done.error)) : null);
      } catch (err) {
        if (err instanceof ApiError) markInvalid(err.problem);
        clear(status).appendChild(problemView(err));
      } finally {
        submit.disabled = false;
      }
    } },
  h("h1", { id: "form-heading", text: "New plan" }),
  h("div.row", {}, h("div.field", {}, h("label", { for: "plan-method", text: "Method" }), method),
    h("div.field", {}, h("label", { for: "plan-name", text: "Name" }), name),
    h("div.field", {}, h("label", { for: "plan-budget", text: "Time budget, s" }), budget)),
  h("fieldset", {}, h("legend", { text: "Waypoints: position of K* in m, roll/pitch/yaw in degrees (R = Rz·Ry·Rx)" }),
    h("table.poses", {}, h("thead", {}, h("tr", {}, ["", "x", "y", "z", "roll", "pitch", "yaw", ""].map((t) => h("th", { scope: "col", text: t })))), body),
    h("p.actions", {}, h("button", { type: "button", id: "add-waypoint", text: "Add intermediate waypoint", onclick: addVia }))),
  limitsBox,
  h("p.actions", {}, submit),
  status);
  clear(main).appendChild(form);
}

/** Poll a plan until done or failed (or the time-out); onUpdate sees every state. */
async function follow(id, onUpdate) {
  const end = performance.now() + FINISH_TIMEOUT_MS;
  let wait = POLL_MS;
  for (;;) {
    const plan = await api(`/v1/plans/${encodeURIComponent(id)}`);
    if (onUpdate) onUpdate(plan);
    if (plan.status === "done" || plan.status === "failed") return plan;
    if (performance.now() > end) throw new ApiError(0, { title: "Still not finished", detail: `plan ${id} is ${plan.status} after ${FINISH_TIMEOUT_MS / 1000} s` });
    await sleep(wait);
    wait = Math.min(1000, wait * 1.3);
  }
}

// ------------------------------------------------------------------ plan page

/** The plan's exact motion: a uniform grid and both sides of every knot (where accelerations step). */
async function trajectoryOf(plan) {
  return api(`/v1/plans/${encodeURIComponent(plan.id)}/trajectory?rate_hz=${rateFor(plan.duration)}&knots=true`, { timeoutMs: 60000 });
}

/** Tolerances of certificates older than format 2, which do not state theirs (what they were checked with). */
const OLDER_TOLERANCES = { force: 0.01, velocity: 0.005 };
/** The validator's tolerance of a certificate row, as the certificate states it. */
function tolerance(r) {
  if (r.tolerance !== null && r.tolerance !== undefined) return r.tolerance;
  return OLDER_TOLERANCES[r.name] ?? 0.001;
}

/** Whether a limit is exceeded beyond its tolerance: the validator's own rule (its bound where known). */
function overLimit(r) {
  if (r.ratio === null || r.ratio === undefined) return false;
  const value = r.bound === null || r.bound === undefined ? r.ratio : r.bound;
  return value > 1 + tolerance(r);
}

/** Largest |value| drawn of a (T, 3, 2) series, and when. */
function peakOf(times, values) {
  let best = 0;
  let at = 0;
  values.forEach((s, i) => { for (const m of s) for (const v of m) if (Math.abs(v) > best) { best = Math.abs(v); at = times[i]; } });
  return { value: best, time: at };
}

/** What the platform carries, in words: "0.2 kg at [0, 0, 0.03] m in K" (and its inertia), or "none". */
function payloadText(payload) {
  if (!payload) return "none";
  const com = payload.com_m.map((v) => num(v, 4)).join(", ");
  const inertia = payload.inertia_kg_m2 || [];
  const spinning = inertia.some((row) => row.some((v) => v !== 0));
  const rows = inertia.map((row) => `[${row.map((v) => v.toExponential(2)).join(", ")}]`).join(", ");
  return `${num(payload.mass_kg, 4)} kg at [${com}] m in K` + (spinning ? `, inertia [${rows}] kg m²` : ", a point mass");
}

function summary(plan) {
  const rows = [
    ["Status", badge(plan.status)],
    ["Method", plan.method],
    ["Duration", plan.duration === null ? "—" : `${num(plan.duration, 4)} s`],
    ["Waypoints", String(plan.waypoints)],
    ["Samples", plan.samples === null ? "—" : String(plan.samples)],
    ["Planning time", plan.planning_time === null ? "—" : `${num(plan.planning_time * 1000, 1)} ms`],
    ["Limits", limitsText(plan.limits)],
    ["Payload", payloadText(plan.payload)],
    ["Created", when(plan.created_at)],
  ];
  // Method "optimal" may return the path plan: say which plan it is, and why.
  if (plan.optimal_failure) rows.splice(2, 0, ["Fallback", `${plan.plan_method}: ${plan.optimal_failure}`]);
  return h("dl.summary", { id: "plan-summary" }, rows.map(([k, v]) => [h("dt", { text: k }), h("dd", { "data-key": k.toLowerCase() }, v)]));
}

/** Indices of the waypoints a problem points at (errors[].pointer, a violation's waypoint). */
function blamedWaypoints(problem) {
  const out = new Set();
  for (const e of (problem && problem.errors) || []) {
    const m = /^\/waypoints\/(\d+)/.exec(e.pointer || "");
    if (m) out.add(Number(m[1]));
  }
  const v = problem && problem.violation;
  if (v && Number.isInteger(v.waypoint)) out.add(v.waypoint);
  return out;
}

/** The request a plan was made from: method, budget, limits, and its waypoints. */
function requestView(request, problem, box) {
  const blamed = blamedWaypoints(problem);
  const n = request.waypoints.length;
  const orientation = (w) => w.quaternion ? `q [${w.quaternion.map((v) => num(v, 4)).join(", ")}]`
    : w.rpy_deg ? `rpy [${w.rpy_deg.map((v) => num(v, 2)).join(", ")}]°` : "level";
  const limits = limitsText(request.limits);
  clear(box).append(
    h("h2", { id: "request-heading", text: "The request that failed" }),
    h("dl.summary", {},
      [["Method", request.method], ["Name", request.name || "—"],
        ["Time budget", request.time_budget_s === null ? "server default" : `${request.time_budget_s} s`],
        ["Limits", limits], ["Payload", payloadText(request.payload)]].map(([k, v]) => [h("dt", { text: k }), h("dd", { "data-key": `request-${k.toLowerCase().replace(" ", "-")}`, text: v })])),
    h("table.poses", { id: "request-waypoints" },
      h("caption", { text: `${n} waypoints: K* in m, orientation as sent` }),
      h("thead", {}, h("tr", {}, ["", "x", "y", "z", "orientation"].map((t) => h("th", { scope: "col", text: t })))),
      h("tbody", {}, request.waypoints.map((w, i) =>
        h("tr", { "data-index": String(i), class: blamed.has(i) ? "over" : "" },
          h("th", { scope: "row", text: i === 0 ? "Start" : i === n - 1 ? "Goal" : `Via ${i}` }),
          w.position.map((v) => h("td.num", { text: num(v, 4) })),
          h("td", { text: orientation(w) }))))));
}

function certificateView(cert, plan) {
  if (!cert) return h("p", { text: "No certificate." });
  const deg = 180 / Math.PI;
  const margins = [
    ["Work volume (length) margin", cert.min_work_volume_margin === null ? "—" : `${num(cert.min_work_volume_margin * 1000, 1)} mm`],
    ["Joint-angle margin", cert.min_joint_margin === null ? "—" : `${num(cert.min_joint_margin * deg, 1)}°`],
    ["Direct singularity measure (min)", num(cert.min_direct_singularity, 3)],
    ["Inverse singularity angle (min)", cert.min_inverse_singularity === null ? "—" : `${num(cert.min_inverse_singularity * deg, 1)}°`],
  ];
  const tolerances = [...new Set(cert.ratios.map((r) => tolerance(r)))];
  const motion = cert.exact === false
    ? `Checked: ${cert.motion} — interpolated samples, not a planner's law.`
    : cert.motion ? `Checked: ${cert.motion}, in continuous time (both sides of every knot, every segment bounded between ${cert.points} instants).` : null;
  return h("section.card.certificate", { id: "certificate", "aria-labelledby": "cert-heading" },
    h("h2", { id: "cert-heading", text: "Validation certificate" }),
    h("p", {}, "Binding: ", h("strong", { text: cert.binding }), ` · first pass at ${cert.rate_hz} Hz`),
    motion ? h("p.meta", { id: "cert-motion", text: motion }) : null,
    h("p", { id: "cert-tolerance" },
      `Tolerance: a limit may be exceeded by ${tolerances.map((t) => `${num(t * 100, 2)} %`).join(" / ")} (the planners' discretization); a row is red only beyond it.`),
    h("table", {}, h("caption", { text: "Largest use of each limit" }),
      h("thead", {}, h("tr", {}, ["Limit", "Max ratio", "", "Tolerance", "When", "Where"].map((t) => h("th", { scope: "col", text: t })))),
      h("tbody", {}, cert.ratios.map((r) =>
        h("tr", { class: overLimit(r) ? "over" : "", "data-limit": r.name },
          h("th", { scope: "row", text: r.name.replaceAll("_", " ") }),
          h("td.num", { text: pct(r.ratio, 2) }),
          h("td", {}, h("meter", { min: 0, max: 1.2, low: 0.9, high: 1 + tolerance(r), optimum: 0.3, value: r.ratio === null ? 0 : Math.min(1.2, r.ratio), "aria-label": `${r.name} ratio` })),
          h("td.num", { text: `+${num(tolerance(r) * 100, 2)} %` }),
          h("td.num", { text: r.time === null ? "—" : `${num(r.time, 3)} s` }),
          h("td", { text: r.axis }))))),
    h("dl.summary", {}, margins.map(([k, v]) => [h("dt", { text: k }), h("dd", { text: v })])),
    plan ? h("p.meta", { id: "cert-limits", text: `Limits: ${limitsText(plan.limits)}` }) : null);
}

/** What the force plot draws at its peak, beside what the certificate says. */
function peakNote(traj, limits, cert, key, name, unit, limit) {
  const drawn = peakOf(traj.times, traj[key]);
  const r = cert && cert.ratios.find((x) => x.name === name);
  const said = r ? ` · certificate: ${num(r.ratio * limit, 4)} ${unit} (${pct(r.ratio, 2)}) at ${num(r.time, 4)} s` : "";
  return h("p.chart-note", { "data-peak": name, "data-drawn": drawn.value, "data-certified": r ? r.ratio * limit : "",
    text: `Peak drawn: ${num(drawn.value, 4)} ${unit} at ${num(drawn.time, 4)} s${said}` });
}

function timePlots(grid, traj, limits, { prefix = "", yDomains = {}, xDomain, cert = null } = {}) {
  const t = traj.times;
  const charts = [];
  const card = (id, title, chartFn) => {
    const box = h("figure.card.chart", { id });
    grid.appendChild(box);
    const chart = chartFn(box);
    box.appendChild(h("figcaption.visually-hidden", { text: title }));
    charts.push(chart);
    return chart;
  };
  card(`${prefix}forces`, "Motor forces", (box) => {
    const chart = plot(box, {
      title: "Motor forces (x solid, y dashed)", xLabel: "t, s", yLabel: "F, N", xDomain, yDomain: yDomains.force,
      series: motorSeries(t, traj.motor_force),
      hlines: [{ y: limits.force, label: `+${limits.force} N` }, { y: -limits.force, label: `−${limits.force} N` }],
    });
    box.appendChild(peakNote(traj, limits, cert, "motor_force", "force", "N", limits.force));
    return chart;
  });
  card(`${prefix}velocities`, "Motor velocities", (box) => {
    const chart = plot(box, {
      title: "Motor velocities", xLabel: "t, s", yLabel: "v, m/s", xDomain, yDomain: yDomains.velocity,
      series: motorSeries(t, traj.motor_velocity),
      hlines: [{ y: limits.velocity, label: `+${limits.velocity} m/s` }, { y: -limits.velocity, label: `−${limits.velocity} m/s` }],
    });
    box.appendChild(peakNote(traj, limits, cert, "motor_velocity", "velocity", "m/s", limits.velocity));
    return chart;
  });
  if (!prefix) {
    card("position", "Platform position", (box) => plot(box, {
      title: "Platform position (K*)", xLabel: "t, s", yLabel: "m", xDomain,
      series: ["x", "y", "z"].map((n, k) => ({ name: n, colour: ["#c92a2a", "#2b8a3e", "#1f6fb4"][k], x: t, y: traj.positions.map((p) => p[k]) })),
    }));
    const rpy = traj.quaternions.map(rpyDeg);
    card("orientation", "Platform orientation", (box) => plot(box, {
      title: "Platform orientation (roll, pitch, yaw)", xLabel: "t, s", yLabel: "deg", xDomain,
      series: ["roll", "pitch", "yaw"].map((n, k) => ({ name: n, colour: ["#c92a2a", "#2b8a3e", "#1f6fb4"][k], x: t, y: rpy.map((r) => r[k]) })),
    }));
  }
  return charts;
}

const EXECUTION_COLOURS = ["#1f6fb4", "#d9480f", "#2b8a3e", "#862e9c", "#e67700"]; // = .swatch-k in ui.css
const FINAL_STATES = new Set(["completed", "stopped", "aborted"]);

/** The plan's executions on the controller: a table, the tracking of one, and tracking error.
 *
 * The view follows the controller for as long as the page shows it: every
 * half second while an execution runs (to its end, however long), every two
 * seconds otherwise, so that one started after the page loaded appears and is
 * followed too. It redraws only when something changed.
 */
async function executionsView(plan, box) {
  const heading = h("h2", { id: "executions-heading", text: "Executions" });
  const refresh = h("button", { type: "button", id: "executions-refresh", text: "Refresh" });
  const live = h("p.meta", { id: "executions-live", role: "status", "aria-live": "polite" });
  const body = h("div");
  clear(box).append(h("div.row", {}, heading, refresh), live, body);
  let selected = null; // the execution whose tracking is drawn (the newest by default)
  let shown = "";
  const load = async (force = false) => {
    let page;
    try {
      page = await api(`/v1/executions?plan_id=${encodeURIComponent(plan.id)}&limit=${EXECUTION_COLOURS.length}`);
    } catch (err) {
      clear(body).appendChild(h("p.meta", { text: `Executions unavailable: ${err.message}` }));
      shown = "";
      return false;
    }
    const running = page.items.find((e) => !FINAL_STATES.has(e.state));
    live.textContent = running
      ? `Execution ${running.id.slice(0, 8)} ${running.state}: plan time ${num(running.plan_time ?? 0, 3)} s of ${num(running.duration ?? 0, 3)} s.`
      : "";
    if (!page.items.length) {
      if (shown !== "none") clear(body).appendChild(h("p.meta", { id: "no-executions", text: "Not executed yet." }));
      shown = "none";
      return false;
    }
    if (!page.items.some((e) => e.id === selected)) selected = page.items[0].id;
    const signature = JSON.stringify([selected, page.items.map((e) => [e.id, e.state, e.progress, e.max_tracking_error])]);
    if (signature === shown && !force) return Boolean(running);
    shown = signature;
    const series = await Promise.all(page.items.map((e) => api(`/v1/executions/${encodeURIComponent(e.id)}/tracking`)));
    // An execution keeps its colour: the n-th execution of the plan (oldest first) gets
    // colour n, whatever newer ones come (the list is newest first).
    const colourOf = (k) => (page.total - 1 - k) % EXECUTION_COLOURS.length;
    const table = h("table.executions", { id: "execution-table" },
      h("caption", { text: `${page.total} execution${page.total === 1 ? "" : "s"}, newest first; choose one to see its tracking` }),
      h("thead", {}, h("tr", {}, ["", "Started", "State", "Reason", "Progress", "Max tracking error", "Least look-ahead"].map((t) => h("th", { scope: "col", text: t })))),
      h("tbody", {}, page.items.map((e, k) => {
        const row = h("tr", { "data-execution": e.id, "data-state": e.state, tabindex: 0, "aria-selected": String(e.id === selected) },
          h("td", {}, h(`span.swatch.swatch-${colourOf(k)}`, { "aria-hidden": "true", "data-colour": EXECUTION_COLOURS[colourOf(k)] })),
          h("td", { text: when(e.created_at) }),
          h("td", {}, badge(e.state)),
          h("td", { text: e.reason ? `${e.reason.replaceAll("_", " ")}${e.detail ? ` (${e.detail})` : ""}` : "—" }),
          h("td.num", { text: pct(e.progress) }),
          h("td.num", { text: e.max_tracking_error === null ? "—" : `${num(e.max_tracking_error * 1e3, 3)} mm` }),
          h("td.num.lookahead", { text: e.min_lookahead == null ? "—" : `${num(e.min_lookahead * 1e3, 0)} ms` }));
        const choose = () => { selected = e.id; load(true); };
        row.addEventListener("click", choose);
        row.addEventListener("keydown", (ev) => { if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); choose(); } });
        return row;
      })));
    const k = page.items.findIndex((e) => e.id === selected);
    const tracking = h("section.tracking", { id: "execution-tracking", "data-execution": selected, "aria-label": "Tracking of the chosen execution" });
    const chart = h("figure.card.chart", { id: "tracking-plot" });
    clear(body).append(table, tracking);
    trackingView(tracking, page.items[k], series[k]).appendChild(chart);
    plot(chart, {
      // drawn at the size it is shown, so that its text is the page's chart text, not scaled up
      width: Math.max(480, Math.round(chart.clientWidth) - 24), height: 280,
      title: "Tracking error (largest motor distance from its set-point)", xLabel: "t since the start, s", yLabel: "mm",
      yDomain: [0, Math.max(1e-3, ...series.flatMap((s) => s.tracking_error)) * 1e3 * 1.1],
      series: series.map((s, j) => ({
        name: `${page.items[j].state} ${page.items[j].id.slice(0, 8)}`, colour: EXECUTION_COLOURS[colourOf(j)],
        x: s.t, y: s.tracking_error.map((v) => v * 1e3),
      })),
    });
    chart.appendChild(h("figcaption.visually-hidden", { text: "Tracking error against time" }));
    return Boolean(running);
  };
  refresh.addEventListener("click", () => load(true));
  let running = await load();
  box.dataset.ready = "true";
  while (box.isConnected) {
    await sleep(running ? 500 : 2000);
    if (box.isConnected) running = await load();
  }
}

const AXIS_COLOURS = ["#1f6fb4", "#d9480f"]; // x, y

/** One execution's motor positions against plan time: set-point dashed, measured solid,
 * the approach (before plan time 0) shaded. Returns the grid of charts. */
function trackingView(box, execution, tracking) {
  const sp = tracking.setpoints;
  const origin = tracking.plan_start;
  const toPlan = (t) => (origin === null ? t : t - origin);
  const xs = sp.t.map(toPlan);
  const xm = tracking.t.map(toPlan);
  const all = [...xs, ...xm];
  const xDomain = all.length ? [Math.min(...all), Math.max(...all)] : [0, 1];
  const approach = tracking.approach;
  box.appendChild(h("h3", { text: `Tracking of ${execution.id.slice(0, 8)} (${execution.state})` }));
  box.appendChild(h("p.meta", {
    text: `${origin === null ? "The plan has not started yet." : "Plan time 0 at the plan's first set-point."}`
      + `${approach ? ` Approach move of ${num(approach.end - approach.start, 3)} s before it (shaded).` : ""}`,
  }));
  const grid = h("div.charts");
  box.appendChild(grid);
  for (let m = 0; m < 3; m++) {
    const fig = h("figure.card.chart", { id: `tracking-motor-${m}` });
    grid.appendChild(fig);
    const series = [];
    for (let a = 0; a < 2; a++) {
      series.push({ name: `set-point ${"xy"[a]}`, colour: AXIS_COLOURS[a], dash: "5 3", x: xs, y: sp.positions.map((p) => p[m][a] * 1e3) });
      series.push({ name: `measured ${"xy"[a]}`, colour: AXIS_COLOURS[a], width: 2, x: xm, y: tracking.measured.map((p) => p[m][a] * 1e3) });
    }
    plot(fig, {
      title: `Motor ${m}: set-point (dashed) and measured (solid) position`, xLabel: "plan time, s", yLabel: "mm",
      xDomain, series,
      decorate(g, sx) {
        if (!approach) return;
        const x0 = sx(toPlan(approach.start));
        const x1 = sx(toPlan(approach.end));
        // Full height: the data group is clipped to the plot area.
        const shade = el("rect", { x: Math.min(x0, x1), y: -1e4, width: Math.abs(x1 - x0), height: 2e4, class: "approach", "data-role": "approach" }, g);
        el("title", {}, shade).textContent = "approach move";
      },
    });
    fig.appendChild(h("figcaption.visually-hidden", { text: `Motor ${m} set-point and measured position against plan time` }));
  }
  return grid;
}

let stopAnimation = () => {};

async function planView(id) {
  setTitle(`Plan ${id.slice(0, 8)}`);
  let plan = await api(`/v1/plans/${encodeURIComponent(id)}`);
  const head = h("div.heading", {}, h("h1", { id: "plan-title", text: plan.name ? `Plan ${plan.name}` : `Plan ${id.slice(0, 8)}` }),
    h("code.plan-id", { text: id }));
  const summaryBox = h("div", {}, summary(plan));
  clear(main).append(head, summaryBox);
  if (plan.status === "queued" || plan.status === "running") {
    const note = h("p.status", { role: "status", "aria-live": "polite", text: `The plan is ${plan.status}; waiting…` });
    main.appendChild(note);
    plan = await follow(id, (p) => { note.textContent = `The plan is ${p.status}; waiting…`; clear(summaryBox).appendChild(summary(p)); });
    note.remove();
    clear(summaryBox).appendChild(summary(plan));
  }
  if (plan.status === "failed") {
    main.appendChild(h("h2", { text: "Why it failed" }));
    main.appendChild(problemView(new ApiError(plan.error ? plan.error.status || 0 : 0, plan.error || { title: "Failed" })));
    const requestBox = h("section.card.request", { id: "plan-request", "aria-labelledby": "request-heading" });
    main.appendChild(requestBox);
    try {
      requestView(await api(`/v1/plans/${encodeURIComponent(id)}/request`), plan.error, requestBox);
    } catch (err) {
      clear(requestBox).appendChild(h("p.meta", { text: `The request is unavailable: ${err.message}` }));
    }
    main.dataset.ready = "plan";
    return;
  }
  const [robot, traj] = await Promise.all([robotInfo(), trajectoryOf(plan)]);
  const params = robot.params;

  // Playback controls.
  const duration = traj.times[traj.times.length - 1];
  const slider = h("input", { type: "range", id: "time-slider", min: 0, max: 1000, step: 1, value: 0, "aria-label": "Time" });
  const readout = h("output", { id: "time-readout", for: "time-slider", text: "0.000 s" });
  const play = h("button", { type: "button", id: "play", "aria-pressed": "false", text: "Play" });
  const speed = h("select", { id: "speed", "aria-label": "Playback speed" },
    [0.05, 0.1, 0.25, 0.5, 1].map((v) => h("option", { value: v, text: `${v}×`, selected: v === 0.25 })));
  const reset = h("button", { type: "button", text: "Reset view" });

  const canvas = h("canvas", { id: "robot-view", tabindex: 0, role: "img", "aria-label": "3D view of the robot; drag or use the arrow keys to turn it, wheel or +/- to zoom" });
  const layout = h("div.plan-grid");
  const viewCard = h("figure.card.view3d", {}, h("h2", { text: "Robot (drag to rotate)" }), canvas,
    h("div.controls", {}, play, h("label", {}, "Speed ", speed), slider, readout, reset));
  const tableCard = h("figure.card.chart", { id: "table-plot" });
  layout.append(viewCard, tableCard);
  const grid = h("div.charts");
  const executionsBox = h("section.card.executions", { id: "executions", "aria-labelledby": "executions-heading" });
  main.append(layout, grid, certificateView(plan.certificate, plan), executionsBox);

  const table = tablePlot(tableCard, [{ label: "plan", traj }], params);
  const charts = timePlots(grid, traj, plan.limits, { cert: plan.certificate });
  const view = new RobotView(canvas, params, traj);
  reset.addEventListener("click", () => { view.resetCamera(); view.draw(); });

  let t = 0;
  let playing = false;
  let last = null;
  let frame = 0;
  const show = () => {
    const i = sampleAt(traj.times, t);
    view.setIndex(i);
    table.setSamples([i]);
    for (const c of charts) c.setCursor(t);
    slider.value = String(Math.round((t / duration) * 1000));
    readout.textContent = `${t.toFixed(3)} s / ${duration.toFixed(3)} s`;
  };
  const tick = (now) => {
    if (!playing) return;
    if (last !== null) {
      t += ((now - last) / 1000) * parseFloat(speed.value);
      if (t > duration) t = 0;
    }
    last = now;
    show();
    frame = requestAnimationFrame(tick);
  };
  const setPlaying = (on) => {
    playing = on;
    play.textContent = on ? "Pause" : "Play";
    play.setAttribute("aria-pressed", String(on));
    last = null;
    cancelAnimationFrame(frame);
    if (on) frame = requestAnimationFrame(tick);
  };
  play.addEventListener("click", () => setPlaying(!playing));
  slider.addEventListener("input", () => { t = (parseFloat(slider.value) / 1000) * duration; show(); });
  stopAnimation = () => setPlaying(false);
  show();
  setPlaying(true);
  main.dataset.ready = "plan";
  executionsView(plan, executionsBox).catch(() => {});
}

// ------------------------------------------------------------------- compare

async function comparePicker(a, b) {
  const page = await api("/v1/plans?status=done&limit=100");
  const pick = (name, value) => h("select", { name, id: `pick-${name}`, required: true },
    h("option", { value: "", text: "choose a plan" }),
    page.items.map((p) => h("option", { value: p.id, text: `${p.name || p.id.slice(0, 8)} · ${p.method} · ${num(p.duration, 3)} s`, selected: p.id === value })));
  clear(main).appendChild(h("form.card", { method: "get", action: "/ui/compare" },
    h("h1", { text: "Compare two plans" }),
    h("div.row", {}, h("label", { for: "pick-a", text: "Plan A" }), pick("a", a), h("label", { for: "pick-b", text: "Plan B" }), pick("b", b)),
    h("p.actions", {}, h("button", { type: "submit", text: "Compare" }))));
}

async function compareView() {
  setTitle("Compare plans");
  const q = new URLSearchParams(location.search);
  const ids = [q.get("a"), q.get("b")];
  if (!ids[0] || !ids[1]) return comparePicker(ids[0], ids[1]);
  const [robot, ...plans] = await Promise.all([robotInfo(), ...ids.map((id) => api(`/v1/plans/${encodeURIComponent(id)}`))]);
  const notDone = plans.filter((p) => p.status !== "done");
  if (notDone.length) {
    throw new ApiError(409, { title: "Not comparable yet", status: 409, detail: notDone.map((p) => `plan ${p.id} is ${p.status}`).join("; ") });
  }
  const trajs = await Promise.all(plans.map(trajectoryOf));
  const labels = plans.map((p, k) => `${"AB"[k]}: ${p.name || p.id.slice(0, 8)}`);

  const ratio = (p, name) => { const r = p.certificate && p.certificate.ratios.find((x) => x.name === name); return r ? pct(r.ratio) : "—"; };
  const rows = [
    ["Plan", (p, k) => h("a", { href: `/ui/plans/${encodeURIComponent(p.id)}`, text: labels[k] })],
    ["Method", (p) => p.method],
    ["Duration", (p) => `${num(p.duration, 4)} s`],
    ["Waypoints", (p) => String(p.waypoints)],
    ["Planning time", (p) => `${num(p.planning_time * 1000, 1)} ms`],
    ["Max force ratio", (p) => ratio(p, "force")],
    ["Max velocity ratio", (p) => ratio(p, "velocity")],
    ["Binding", (p) => (p.certificate ? p.certificate.binding : "—")],
    ["Force limit", (p) => `${p.limits.force} N`],
  ];
  const diff = plans[1].duration - plans[0].duration;
  const table = h("table.compare", { id: "compare-table" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col", text: "" }), labels.map((l) => h("th", { scope: "col", text: l })))),
    h("tbody", {}, rows.map(([name, f]) => h("tr", {}, h("th", { scope: "row", text: name }), plans.map((p, k) => h("td", {}, f(p, k)))))));
  const tableBox = h("figure.card.chart", { id: "compare-table-plot" });
  clear(main).append(
    h("h1", { text: "Compare plans" }),
    h("div.compare-top", {},
      h("section.card", { "aria-label": "Summaries" }, table,
        h("p", { id: "duration-diff", text: `B is ${Math.abs(diff).toFixed(4)} s ${diff >= 0 ? "longer" : "shorter"} than A (${diff >= 0 ? "+" : "−"}${num(Math.abs(diff / plans[0].duration) * 100, 1)} %).` })),
      tableBox),
  );
  const names = plans.map((p) => p.name || p.id.slice(0, 8));
  tablePlot(tableBox, [{ label: labels[0], key: "A", name: names[0], traj: trajs[0] },
    { label: labels[1], key: "B", name: names[1], traj: trajs[1], dash: "6 4" }], robot.params,
    { title: `Motor paths on the table: A ${PLAN_COLOURS[0].name} solid, B ${PLAN_COLOURS[1].name} dashed` });

  // Shared scales so that the two columns read alike.
  const span = (trs, key, limit) => {
    let m = limit;
    for (const tr of trs) for (const s of tr[key]) for (const mv of s) for (const v of mv) m = Math.max(m, Math.abs(v));
    return [-m * 1.08, m * 1.08];
  };
  const limitsMax = (k) => Math.max(...plans.map((p) => p.limits[k]));
  const yDomains = { force: span(trajs, "motor_force", limitsMax("force")), velocity: span(trajs, "motor_velocity", limitsMax("velocity")) };
  const xDomain = [0, Math.max(...plans.map((p) => p.duration))];
  const cols = h("div.side-by-side");
  main.appendChild(cols);
  plans.forEach((p, k) => {
    const col = h("section.column", { "aria-label": labels[k] }, h("h2", { text: labels[k] }));
    cols.appendChild(col);
    timePlots(col, trajs[k], p.limits, { prefix: `${"ab"[k]}-`, yDomains, xDomain, cert: p.certificate });
  });
  main.dataset.ready = "compare";
}

// --------------------------------------------------------------------- router

async function route() {
  stopAnimation();
  stopAnimation = () => {};
  delete main.dataset.ready;
  sessionBar();
  const path = location.pathname.replace(/\/+$/, "") || "/ui";
  document.querySelectorAll("nav [data-nav]").forEach((a) => a.removeAttribute("aria-current"));
  const mark = (name) => { const a = document.querySelector(`nav [data-nav=${name}]`); if (a) a.setAttribute("aria-current", "page"); };
  const m = /^\/ui\/plans\/([^/]+)$/.exec(path);
  const view = m ? () => planView(decodeURIComponent(m[1]))
    : path === "/ui/new" ? () => { mark("new"); return newView(); }
      : path === "/ui/compare" ? () => { mark("compare"); return compareView(); }
        : path === "/ui" ? () => { mark("list"); return listView(); }
          : null;
  if (!view) {
    notFoundView();
    return;
  }
  if (!getToken()) {
    tokenView();
    return;
  }
  try {
    await view();
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) {
      clearToken();
      tokenView(`The token was refused: ${err.problem.detail || err.problem.title}`);
      sessionBar();
      return;
    }
    fail(err);
  }
}

window.addEventListener("popstate", route);
// A token pasted into the address (#token=...) of an open page: taken at once, no reload.
window.addEventListener("hashchange", () => { if (takeTokenFromHash()) route(); });
window.addEventListener("unhandledrejection", (e) => { e.preventDefault(); fail(e.reason); });
takeTokenFromHash();
route();

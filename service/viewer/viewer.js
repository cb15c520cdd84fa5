// The viewer: lists stored buildings, draws a floor, picks a mission, runs the exit selection and a
// trajectory job over the app's own API, and plays the vehicle along each floor's trajectory.
// Plain ES module, no build step, nothing loaded from outside the app.

const SVG_NS = "http://www.w3.org/2000/svg";
const POLL_MS = 500;
const PLAY_SECONDS = 8; // a floor's playback lasts about this long, whatever its J*

const state = {
  stored: null, // GET /v1/buildings/{id}
  level: null,
  selection: null, // POST /v1/exit-selections
  job: null, // GET /v1/trajectory-jobs/{id}
  playing: false,
  paretoUrl: null,
};

const $ = (selector) => document.querySelector(selector);

// --- API -----------------------------------------------------------------------------------------

class ProblemError extends Error {
  constructor(problem) {
    super(`${problem.title}: ${problem.detail}`);
    this.problem = problem;
  }
}

const KEY_STORE = "agv-planner-api-key"; // kept for this tab only (sessionStorage)

function authorization() {
  const key = $("#api-key").value.trim();
  return key ? { Authorization: `Bearer ${key}` } : {};
}

async function api(path, { method = "GET", body, accept = "application/json" } = {}) {
  const headers = { Accept: accept, ...authorization() };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  if (!response.ok) {
    let problem = { title: `HTTP ${response.status}`, detail: response.statusText || "request failed" };
    try {
      problem = await response.json();
    } catch {
      // not a problem document: keep the status line
    }
    throw new ProblemError(problem);
  }
  return accept === "application/json" ? response.json() : response.blob();
}

function showProblem(error) {
  const box = $("#problem");
  box.textContent = error instanceof ProblemError ? error.message : `Unexpected error: ${error}`;
  box.hidden = false;
}

function clearProblem() {
  $("#problem").hidden = true;
  $("#problem").textContent = "";
}

async function guarded(action) {
  clearProblem();
  try {
    await action();
  } catch (error) {
    showProblem(error);
  }
}

// --- building and mission ------------------------------------------------------------------------

const building = () => state.stored.building;
const floorOf = (level) => building().floors.find((floor) => floor.level === level);

function option(select, value, text) {
  const item = document.createElement("option");
  item.value = value;
  item.textContent = text;
  select.append(item);
}

async function loadBuildings() {
  const list = await api("/v1/buildings?limit=500");
  const select = $("#building");
  select.replaceChildren();
  for (const item of list.items) option(select, item.id, `${item.id} (${item.name}, levels ${item.levels.join(", ")})`);
  $("#no-buildings").hidden = list.items.length > 0;
  if (list.items.length === 0) return;
  const linked = new URLSearchParams(location.hash.slice(1)).get("building"); // /#building=ID links to one
  const first = list.items.some((item) => item.id === linked) ? linked : list.items[0].id;
  select.value = first;
  await loadBuilding(first);
}

async function loadBuilding(id) {
  state.stored = await api(`/v1/buildings/${encodeURIComponent(id)}`);
  history.replaceState(null, "", `#building=${encodeURIComponent(id)}`);
  state.selection = null;
  state.job = null;
  $("#selection").hidden = true;
  $("#job").hidden = true;
  const levels = building().floors.map((floor) => floor.level).sort((a, b) => a - b);
  for (const select of [$("#level"), $("#start-level"), $("#goal-level")]) {
    select.replaceChildren();
    for (const level of levels) {
      const name = floorOf(level).name;
      option(select, level, name ? `${level} (${name})` : `${level}`);
    }
  }
  for (const select of [$("#start-place"), $("#goal-place")]) {
    select.replaceChildren();
    option(select, "", "(none: the pose below)");
    for (const place of building().places || []) option(select, place.name, `${place.name} (level ${place.level})`);
  }
  $("#use-default").disabled = !building().mission;
  if (building().mission) useDefaultMission();
  else showLevel(levels[0]);
}

function setPose(which, pose) {
  $(`#${which}-level`).value = pose.level;
  $(`#${which}-x`).value = round(pose.x);
  $(`#${which}-y`).value = round(pose.y);
  $(`#${which}-heading`).value = pose.heading === null || pose.heading === undefined ? "" : round((pose.heading * 180) / Math.PI);
}

const round = (value) => Math.round(value * 1000) / 1000;

function resolvedPose(pose) {
  if (pose.place === undefined) return pose;
  const place = (building().places || []).find((item) => item.name === pose.place);
  return { ...place, heading: pose.heading ?? place.heading };
}

function useDefaultMission() {
  const mission = building().mission;
  for (const which of ["start", "goal"]) {
    const pose = mission[which];
    $(`#${which}-place`).value = pose.place ?? "";
    setPose(which, resolvedPose(pose));
  }
  showLevel(resolvedPose(mission.start).level);
}

function pickPlace(which) {
  const name = $(`#${which}-place`).value;
  if (name) setPose(which, resolvedPose({ place: name }));
  draw();
}

function formPose(which) {
  const headingText = $(`#${which}-heading`).value.trim();
  const heading = headingText === "" ? null : (Number(headingText) * Math.PI) / 180;
  const place = $(`#${which}-place`).value;
  if (place) {
    const own = resolvedPose({ place }).heading;
    const sameHeading = heading === null || (own !== null && own !== undefined && Math.abs(own - heading) < 1e-9);
    return sameHeading ? { place } : { place, heading };
  }
  return { level: Number($(`#${which}-level`).value), x: Number($(`#${which}-x`).value), y: Number($(`#${which}-y`).value), heading };
}

const mission = () => ({ start: formPose("start"), goal: formPose("goal") });

function onFloorClick(event) {
  const group = $("#floor").querySelector("g.world");
  if (!group) return;
  const point = new DOMPoint(event.clientX, event.clientY).matrixTransform(group.getScreenCTM().inverse());
  const which = document.querySelector("input[name=click]:checked").value;
  $(`#${which}-place`).value = "";
  setPose(which, { level: state.level, x: point.x, y: point.y, heading: Number($(`#${which}-heading`).value || 0) * (Math.PI / 180) });
  if (which === "start") document.querySelector("input[name=click][value=goal]").checked = true;
  draw();
}

// --- drawing -------------------------------------------------------------------------------------

function node(name, attributes, parent, title) {
  const element = document.createElementNS(SVG_NS, name);
  for (const [key, value] of Object.entries(attributes)) element.setAttribute(key, value);
  if (title) {
    const tooltip = document.createElementNS(SVG_NS, "title");
    tooltip.textContent = title;
    element.append(tooltip);
  }
  parent.append(element);
  return element;
}

const points = (xy) => xy.map(([x, y]) => `${x},${y}`).join(" ");

function showLevel(level) {
  state.level = Number(level);
  $("#level").value = state.level;
  const link = `/v1/buildings/${encodeURIComponent(state.stored.id)}/floors/${state.level}.svg`;
  $("#floor-picture").href = link;
  draw();
}

function draw() {
  const svg = $("#floor");
  svg.replaceChildren();
  const floor = floorOf(state.level);
  if (!floor) return;
  const { x_min, y_min, x_max, y_max } = floor.bounds;
  const width = x_max - x_min;
  const height = y_max - y_min;
  const pad = 0.02 * Math.max(width, height);
  svg.setAttribute("viewBox", `${x_min - pad} ${-y_max - pad} ${width + 2 * pad} ${height + 2 * pad}`);
  $("#floor-title").textContent = `${state.stored.id}: level ${floor.level}${floor.name ? ` (${floor.name})` : ""}`;
  const world = node("g", { class: "world", transform: "scale(1,-1)" }, svg);
  const frame = [[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]];
  node("polygon", { class: "bounds", points: points(frame) }, world);
  if (floor.outline) {
    const ring = (xy) => `M${xy.map(([x, y]) => `${x},${y}`).join("L")}Z`;
    node("path", { class: "outside", d: ring(frame) + ring(floor.outline), "fill-rule": "evenodd" }, world);
    node("polygon", { class: "outline", points: points(floor.outline) }, world);
  }
  for (const obstacle of floor.obstacles || []) {
    if (obstacle.rect) {
      const [ax, ay, bx, by] = obstacle.rect;
      node("rect", { class: "obstacle", x: ax, y: ay, width: bx - ax, height: by - ay }, world, obstacle.id);
    } else {
      node("polygon", { class: "obstacle", points: points(obstacle.polygon) }, world, obstacle.id);
    }
  }
  const size = 0.012 * Math.max(width, height);
  for (const connector of building().connectors || []) {
    for (const stop of connector.stops.filter((item) => item.level === state.level)) {
      node("rect", { class: "stop", x: stop.x - size, y: stop.y - size, width: 2 * size, height: 2 * size }, world, `${connector.kind || "lift"} ${connector.id}`);
    }
  }
  for (const place of (building().places || []).filter((item) => item.level === state.level)) {
    const diamond = [[place.x, place.y - size], [place.x + size, place.y], [place.x, place.y + size], [place.x - size, place.y]];
    node("polygon", { class: "place", points: points(diamond) }, world, `place ${place.name}`);
  }
  drawPlan(world);
  drawMarker(world, "start", size);
  drawMarker(world, "goal", size);
  drawTrajectory(world);
}

function drawMarker(world, which, size) {
  const pose = formPose(which);
  const resolved = pose.place === undefined ? pose : resolvedPose(pose);
  if (!resolved || resolved.level !== state.level || !Number.isFinite(resolved.x) || !Number.isFinite(resolved.y)) return;
  node("circle", { class: which, cx: resolved.x, cy: resolved.y, r: size }, world, which);
  if (resolved.heading !== null && resolved.heading !== undefined) {
    const tip = [resolved.x + 3 * size * Math.cos(resolved.heading), resolved.y + 3 * size * Math.sin(resolved.heading)];
    node("polyline", { class: `${which}-heading`, points: points([[resolved.x, resolved.y], tip]) }, world);
  }
}

function drawPlan(world) {
  if (!state.selection) return;
  const chosen = state.selection.options.find((item) => item.case === state.selection.chosen);
  for (const leg of (chosen?.legs || []).filter((item) => item.level === state.level)) {
    node("polyline", { class: "path", points: points(leg.path) }, world, `chosen plan, leg on level ${leg.level}`);
  }
}

function jobFloor() {
  return state.job?.result?.floors.find((floor) => floor.level === state.level && floor.trajectory);
}

function drawTrajectory(world) {
  const floor = jobFloor();
  $("#player").hidden = !floor;
  if (!floor) return;
  const trajectory = floor.trajectory;
  node("polyline", { class: "trajectory", points: points(trajectory.x.map((x, k) => [x, trajectory.y[k]])) }, world, `trajectory, J* ${floor.j_star} s`);
  node("polygon", { class: "vehicle", id: "vehicle" }, world, "the vehicle");
  moveVehicle();
}

function poseAt(trajectory, t) {
  const times = trajectory.t;
  let k = 0;
  while (k < times.length - 2 && times[k + 1] < t) k += 1;
  const span = times[k + 1] - times[k];
  const share = span > 0 ? Math.min(Math.max((t - times[k]) / span, 0), 1) : 0;
  const mix = (values) => values[k] + share * (values[k + 1] - values[k]);
  return { x: mix(trajectory.x), y: mix(trajectory.y), theta: mix(trajectory.theta) };
}

function footprint(vehicle, pose) {
  const half = vehicle.width_m / 2;
  const front = vehicle.wheelbase_m + vehicle.front_overhang_m;
  const rear = -vehicle.rear_overhang_m;
  const corners = [[rear, -half], [front, -half], [front, half], [rear, half]];
  const cos = Math.cos(pose.theta);
  const sin = Math.sin(pose.theta);
  return corners.map(([u, w]) => [pose.x + cos * u - sin * w, pose.y + sin * u + cos * w]);
}

function moveVehicle() {
  const floor = jobFloor();
  const vehicle = document.getElementById("vehicle");
  if (!floor || !vehicle) return;
  const end = floor.trajectory.t[floor.trajectory.t.length - 1];
  const t = (Number($("#time").value) / 1000) * end;
  vehicle.setAttribute("points", points(footprint(state.job.result.vehicle, poseAt(floor.trajectory, t))));
  $("#time-value").textContent = `t = ${t.toFixed(2)} s of ${end.toFixed(2)} s`;
  $("#time").setAttribute("aria-valuetext", `${t.toFixed(1)} seconds of ${end.toFixed(1)}`);
}

function togglePlay() {
  state.playing = !state.playing;
  $("#play").textContent = state.playing ? "Pause" : "Play";
  if (!state.playing) return;
  if (Number($("#time").value) >= 1000) $("#time").value = 0;
  let last = performance.now();
  const step = (now) => {
    if (!state.playing) return;
    const slider = $("#time");
    slider.value = Math.min(1000, Number(slider.value) + ((now - last) / 1000) * (1000 / PLAY_SECONDS));
    last = now;
    moveVehicle();
    if (Number(slider.value) >= 1000) togglePlay();
    else requestAnimationFrame(step);
  };
  requestAnimationFrame(step);
}

// --- exit selection and jobs ---------------------------------------------------------------------

const source = () => ({ building_id: state.stored.id, mission: mission() });
const fixed = (value, digits) => (value === null || value === undefined ? "–" : Number(value).toFixed(digits));

async function selectExits() {
  const body = source();
  state.selection = await api("/v1/exit-selections", { method: "POST", body });
  const rows = $("#options tbody");
  rows.replaceChildren();
  for (const item of state.selection.options) {
    const row = document.createElement("tr");
    const chosen = item.case === state.selection.chosen;
    if (chosen) row.className = "chosen";
    for (const text of [item.case, item.exits.join(", ") || "(none: one floor)", fixed(item.length_m, 2), fixed(item.openness, 3), item.pareto_optimal ? "yes" : "no", chosen ? "chosen" : ""]) {
      const cell = document.createElement("td");
      cell.textContent = text;
      row.append(cell);
    }
    rows.append(row);
  }
  $("#selection").hidden = false;
  const plot = await api("/v1/exit-selections", { method: "POST", body, accept: "image/svg+xml" });
  if (state.paretoUrl) URL.revokeObjectURL(state.paretoUrl);
  state.paretoUrl = URL.createObjectURL(plot);
  $("#pareto").src = state.paretoUrl;
  draw();
}

async function submitJob() {
  $("#submit-job").disabled = true;
  try {
    let job = await api("/v1/trajectory-jobs", { method: "POST", body: source() });
    state.job = job;
    $("#job").hidden = false;
    $("#job-floors tbody").replaceChildren();
    $("#job-pictures").hidden = true;
    showJob();
    while (["queued", "running"].includes(job.status)) {
      await new Promise((resolve) => setTimeout(resolve, POLL_MS));
      if (state.job?.id !== job.id) return; // another building or job was chosen meanwhile: stop following this one
      job = await api(`/v1/trajectory-jobs/${job.id}`);
      if (state.job?.id !== job.id) return;
      state.job = job;
      showJob();
    }
    if (job.error) throw new ProblemError(job.error);
  } finally {
    $("#submit-job").disabled = false;
  }
}

function showJob() {
  const job = state.job;
  const { floors_done: done, floors_total: total } = job.progress;
  $("#job-progress").max = Math.max(total, 1);
  $("#job-progress").value = done;
  const result = job.result;
  const totals = result ? ` · J* total ${fixed(result.j_star_total, 2)} s · CPU ${fixed(result.cpu_time_s_total, 2)} s` : "";
  $("#job-status").textContent = `Job ${job.id.slice(0, 8)}: ${job.status}, ${done} of ${total} floors solved${totals}`;
  document.body.dataset.jobStatus = job.status;
  if (!result) return;
  const rows = $("#job-floors tbody");
  rows.replaceChildren();
  for (const floor of result.floors) {
    const row = document.createElement("tr");
    for (const text of [floor.level, floor.status, fixed(floor.j_star, 2), fixed(floor.cpu_time_s, 2)]) {
      const cell = document.createElement("td");
      cell.textContent = text;
      row.append(cell);
    }
    const cell = document.createElement("td");
    const button = document.createElement("button");
    button.type = "button";
    button.textContent = `Show level ${floor.level}`;
    button.disabled = !floor.trajectory;
    button.addEventListener("click", () => showJobLevel(floor.level));
    cell.append(button);
    row.append(cell);
    rows.append(row);
  }
  $("#job-pictures").hidden = false;
  $("#job-profiles-picture").href = `/v1/trajectory-jobs/${job.id}/profiles.svg`;
  $("#job-json").href = `/v1/trajectory-jobs/${job.id}`;
  const first = result.floors.find((floor) => floor.trajectory);
  if (first) showJobLevel(first.level);
}

function showJobLevel(level) {
  $("#time").value = 0;
  $("#job-floor-picture").href = `/v1/trajectory-jobs/${state.job.id}/floors/${level}.svg`;
  showLevel(level);
}

// --- wiring --------------------------------------------------------------------------------------

// A picture or JSON link opens in a new tab; with a key it is fetched with it first (a plain link cannot send one).
async function openWithKey(event) {
  if (!$("#api-key").value.trim()) return; // the browser follows the link itself
  event.preventDefault();
  const link = event.currentTarget;
  const accept = link.id === "job-json" ? "application/json" : "image/svg+xml";
  await guarded(async () => {
    const response = await fetch(link.href, { headers: { Accept: accept, ...authorization() } });
    if (!response.ok) throw new ProblemError(await response.json());
    window.open(URL.createObjectURL(await response.blob()), "_blank");
  });
}

function wire() {
  $("#api-key").value = sessionStorage.getItem(KEY_STORE) || "";
  $("#api-key").addEventListener("change", (event) => {
    sessionStorage.setItem(KEY_STORE, event.target.value.trim());
    guarded(loadBuildings);
  });
  for (const link of document.querySelectorAll("a.picture")) link.addEventListener("click", openWithKey);
  $("#building").addEventListener("change", (event) => guarded(() => loadBuilding(event.target.value)));
  $("#level").addEventListener("change", (event) => showLevel(event.target.value));
  $("#floor").addEventListener("click", onFloorClick);
  $("#use-default").addEventListener("click", useDefaultMission);
  $("#select-exits").addEventListener("click", () => guarded(selectExits));
  $("#submit-job").addEventListener("click", () => guarded(submitJob));
  $("#time").addEventListener("input", moveVehicle);
  $("#play").addEventListener("click", togglePlay);
  window.addEventListener("hashchange", () => {
    const linked = new URLSearchParams(location.hash.slice(1)).get("building");
    if (linked && linked !== state.stored?.id) {
      $("#building").value = linked;
      guarded(() => loadBuilding(linked));
    }
  });
  for (const which of ["start", "goal"]) {
    $(`#${which}-place`).addEventListener("change", () => pickPlace(which));
    for (const field of ["level", "x", "y", "heading"]) {
      $(`#${which}-${field}`).addEventListener("change", () => {
        if (field !== "heading") $(`#${which}-place`).value = "";
        draw();
      });
    }
  }
}

wire();
guarded(loadBuildings).finally(() => {
  performance.mark("viewer-ready");
  document.body.dataset.ready = "true";
});

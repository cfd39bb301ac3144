// The operator page: a live top-down map (SVG, scenario metres, y up), the behaviour tree as it
// ticks, the task timeline and the peers alive. Messages: guide_agent/kiosk/models.py.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const SVG = "http://www.w3.org/2000/svg";
  const svg = $("map");
  const treeBox = $("tree");
  const wholeTree = $("whole-tree");
  const timeline = $("timeline");
  const MAX_EVENTS = 300;
  const layers = {};
  for (const name of ["blocked", "walls", "places", "plan", "route", "agents"]) {
    layers[name] = document.createElementNS(SVG, "g");
    svg.append(layers[name]);
  }
  let unit = 0.05; // stroke width in metres, from the map's size
  let minRadius = 0.3; // agents are drawn at least this big (metres) to stay visible
  let bounds = [0, 0, 10, 10];
  let state = { target: null, plan: null, tree: null, world: { robot: null, visitors: [] } };
  let haveMap = false;

  // --- drawing helpers (y is flipped: SVG y grows down) ------------------------------------

  function el(layer, tag, attrs, text) {
    const node = document.createElementNS(SVG, tag);
    for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
    if (text !== undefined) node.textContent = text;
    layer.append(node);
    return node;
  }
  const pts = (path) => path.map(([x, y]) => `${x},${-y}`).join(" ");
  const clear = (layer) => { layer.textContent = ""; };

  function fit(b) {
    bounds = b;
    const [x0, y0, x1, y1] = b;
    const size = Math.max(x1 - x0, y1 - y0, 1);
    const pad = size * 0.03;
    unit = size / 400;
    minRadius = size / 60;
    svg.setAttribute("viewBox", `${x0 - pad} ${-y1 - pad} ${x1 - x0 + 2 * pad} ${y1 - y0 + 2 * pad}`);
    svg.style.fontSize = `${size / 75}px`;
  }

  function grow(x, y) {
    const [x0, y0, x1, y1] = bounds;
    if (x >= x0 && x <= x1 && y >= y0 && y <= y1) return;
    fit([Math.min(x0, x - 1), Math.min(y0, y - 1), Math.max(x1, x + 1), Math.max(y1, y + 1)]);
  }

  function label(layer, x, y, text, cls = "label", anchor = "middle") {
    const t = el(layer, "text", { x, y: -y, class: cls, "text-anchor": anchor }, text);
    t.style.fontSize = "1em";
    return t;
  }

  // --- the map ---------------------------------------------------------------------------------

  function drawMap(m) {
    haveMap = true;
    fit(m.bounds);
    $("scenario").textContent = `— ${m.scenario}`;
    clear(layers.blocked);
    for (const [x, y, w, h] of m.blocked) {
      el(layers.blocked, "rect", { x, y: -(y + h), width: w, height: h, class: "blocked" });
    }
    clear(layers.walls);
    for (const [x0, y0, x1, y1] of m.walls) {
      el(layers.walls, "line", { x1: x0, y1: -y0, x2: x1, y2: -y1, class: "wall", "stroke-width": unit * 3 });
    }
    state.map = m;
    drawPlaces();
  }

  function drawPlaces() {
    const m = state.map;
    clear(layers.places);
    if (!m) return;
    const s = unit * 2.5;
    el(layers.places, "circle", { cx: m.base.x, cy: -m.base.y, r: 0.45, class: "base", "stroke-width": unit * 2 });
    const current = state.plan && state.plan.landmark;
    for (const lm of m.landmarks) {
      const cls = lm.name === current ? "landmark current" : "landmark";
      el(layers.places, "rect", {
        x: lm.x - s, y: -lm.y - s, width: 2 * s, height: 2 * s, class: cls,
        transform: `rotate(45 ${lm.x} ${-lm.y})`,
      });
      if (lm.name === current) label(layers.places, lm.x, lm.y + 0.6, lm.name, "label");
    }
    const target = state.target && state.target.name;
    for (const d of m.destinations) {
      const here = d.name === target;
      const r = here ? s * 3 : s * 2;
      el(layers.places, "circle", { cx: d.x, cy: -d.y, r, class: here ? "dest current" : "dest" });
      // two places face to face across a corridor: each label goes to its own side
      const near = m.destinations.find((o) => o !== d && Math.abs(o.y - d.y) < 1.5 && Math.abs(o.x - d.x) < 4);
      const side = near ? (d.x < near.x ? -1 : 1) : 0;
      const anchor = side < 0 ? "end" : side > 0 ? "start" : "middle";
      const t = label(layers.places, d.x + side * r * 1.3, d.y - (side ? 0.25 : r + 0.5), d.title, "label", anchor);
      if (here) t.style.fontWeight = "700";
    }
  }

  function drawPlan() {
    clear(layers.plan);
    const p = state.plan;
    const line = $("plan-line");
    if (!p || p.status === "pending") { line.textContent = p ? "Planning…" : ""; drawPlaces(); return; }
    if (p.status !== "ok") { line.textContent = `No plan: ${p.reason || "no solution"}`; drawPlaces(); return; }
    const w = unit * 2.5;
    if (p.guide_path.length > 1) el(layers.plan, "polyline", { points: pts(p.guide_path), class: "gpath", "stroke-width": w });
    if (p.visitor_path.length > 1) el(layers.plan, "polyline", { points: pts(p.visitor_path), class: "vpath", "stroke-width": w });
    if (p.landmark_xy) {
      el(layers.plan, "polygon", {
        points: pts([[p.guide.x, p.guide.y], [p.visitor.x, p.visitor.y], [p.landmark_xy.x, p.landmark_xy.y]]),
        class: "triangle", "stroke-width": w,
      });
    }
    el(layers.plan, "circle", { cx: p.guide.x, cy: -p.guide.y, r: 0.3, class: "placement g", "stroke-width": w });
    el(layers.plan, "circle", { cx: p.visitor.x, cy: -p.visitor.y, r: 0.25, class: "placement v", "stroke-width": w });
    const cost = p.cost === null || p.cost === undefined ? "" : `, cost ${p.cost.toFixed(1)}`;
    line.textContent = `Plan: point at ${p.landmark}; ${p.guiding ? "guide the visitor there first" : "no guiding"}${cost}.`;
    drawPlaces();
  }

  function drawRoute(r) {
    clear(layers.route);
    if (r && r.path.length > 1) {
      el(layers.route, "polyline", { points: pts(r.path), class: "route", "stroke-width": unit * 3 });
    }
  }

  function agent(x, y, yaw, radius, cls, name) {
    if (!haveMap) grow(x, y);
    const g = el(layers.agents, "g", {});
    radius = Math.max(radius, minRadius);
    el(g, "circle", { cx: x, cy: -y, r: radius, class: `agent ${cls}` });
    el(g, "line", {
      x1: x, y1: -y, x2: x + radius * Math.cos(yaw), y2: -(y + radius * Math.sin(yaw)),
      class: "heading", "stroke-width": unit * 2.5,
    });
    el(g, "title", {}, name);
  }

  function drawWorld(w) {
    state.world = w;
    clear(layers.agents);
    for (const v of w.visitors) agent(v.x, v.y, v.yaw, 0.25, "visitor", `visitor ${v.visitor_id}`);
    if (w.robot) agent(w.robot.x, w.robot.y, w.robot.yaw, 0.3, "robot", "robot");
  }

  // --- tree, timeline, peers -----------------------------------------------------------------

  const STATUS = { "✓": "s-success", "✕": "s-failure", "*": "s-running", "-": "s-invalid" };

  function drawTree() {
    const t = state.tree;
    treeBox.textContent = "";
    if (!t) { treeBox.textContent = "(no snapshot yet)"; return; }
    const lines = t.text.split("\n");
    const frag = document.createDocumentFragment();
    lines.forEach((line, i) => {
      const m = line.match(/\[(✓|✕|\*|-)\](?!.*\[(✓|✕|\*|-)\])/);
      const cls = m ? STATUS[m[1]] : "";
      if (!wholeTree.checked && cls === "s-invalid" && i > 0) return;
      const span = document.createElement("span");
      span.className = cls;
      // py_trees indents by four: two keep deep branches readable in a narrow panel
      const indent = line.match(/^ */)[0].length;
      span.textContent = `${" ".repeat(indent / 2)}${line.slice(indent)}\n`;
      frag.append(span);
    });
    treeBox.append(frag);
  }
  wholeTree.addEventListener("change", drawTree);

  function clock(t) {
    const d = new Date(t * 1000);
    const pad = (n, k = 2) => String(n).padStart(k, "0");
    return `${pad(d.getHours())}:${pad(d.getMinutes())}:${pad(d.getSeconds())}.${pad(Math.floor(d.getMilliseconds() / 100), 1)}`;
  }

  function addEvent(e) {
    const stick = timeline.scrollTop + timeline.clientHeight >= timeline.scrollHeight - 20;
    const li = document.createElement("li");
    li.className = `k-${e.kind}`;
    const time = document.createElement("time");
    time.textContent = clock(e.t);
    const kind = document.createElement("span");
    kind.className = "kind";
    kind.textContent = e.kind;
    const text = document.createElement("span");
    text.textContent = e.text;
    li.append(time, kind, text);
    timeline.append(li);
    while (timeline.children.length > MAX_EVENTS) timeline.firstChild.remove();
    if (stick) timeline.scrollTop = timeline.scrollHeight;
  }

  function drawPeers(p) {
    const ul = $("peers");
    ul.textContent = "";
    const names = [...new Set([...p.seen, ...p.alive])].sort();
    for (const name of names) {
      const li = document.createElement("li");
      const up = p.alive.includes(name);
      li.className = up ? "up" : "down";
      li.textContent = `${name} ${up ? "alive" : "down"}`;
      ul.append(li);
    }
  }

  // --- messages --------------------------------------------------------------------------------

  const handlers = {
    map: drawMap,
    snapshot(s) {
      $("robot").textContent = `— robot ${s.robot_id}`;
      state.target = s.target;
      state.plan = s.plan;
      state.tree = s.tree;
      timeline.textContent = "";
      for (const e of s.events) addEvent(e);
      drawPeers(s.peers);
      drawPlan();
      drawRoute(s.route);
      drawTree();
      drawWorld(s.world);
    },
    world: drawWorld,
    target(t) { state.target = t; drawPlaces(); },
    plan(p) {
      state.plan = p;
      layers.plan.classList.remove("done");
      drawPlan();
      if (p.status === "pending") drawRoute(null);
    },
    route: drawRoute,
    tree(t) { state.tree = t; drawTree(); },
    event(e) {
      addEvent(e);
      // a finished task's plan stays on the map, faded, until the next request
      if (e.kind === "result" && state.plan && e.request_id === state.plan.request_id) layers.plan.classList.add("done");
    },
    peers: drawPeers,
  };

  function wsUrl() {
    const url = new URL("/ws/operator", location.href);
    url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
    const token = new URLSearchParams(location.search).get("token");
    if (token) url.searchParams.set("token", token);
    return url.href;
  }

  let retryMs = 500;
  function connect() {
    const ws = new WebSocket(wsUrl());
    ws.onopen = () => { $("connection").textContent = ""; retryMs = 500; };
    ws.onmessage = (event) => {
      try {
        const m = JSON.parse(event.data);
        if (handlers[m.type]) handlers[m.type](m);
      } catch (err) { console.error(err); }
    };
    ws.onclose = (event) => {
      if (event.code === 1008) { $("connection").textContent = "not authorised (token missing or wrong)"; return; }
      $("connection").textContent = "disconnected; reconnecting…";
      setTimeout(connect, retryMs);
      retryMs = Math.min(retryMs * 2, 5000);
    };
  }
  fit(bounds);
  connect();
})();

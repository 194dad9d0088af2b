/* sayhi live view: stations now (server-sent events) and stored sessions (replay).
 *
 * Everything from the server is put into the page as text (textContent),
 * never as HTML: utterances are visitors' words.
 * window.sayhiView exposes the page's state for the browser tests.
 */
"use strict";

(function () {
  const LABELS = ["wait", "speak", "listen"];
  const COLORS = { wait: "#7f7f7f", speak: "#d62728", listen: "#1f77b4", greet: "#2ca02c" };
  const STATE_TEXT = {
    idle: "idle", waiting_consent: "waiting for consent",
    present: "person present", in_session: "in session",
  };
  // MediaPipe pose landmarks (33) joined as in its POSE_CONNECTIONS.
  const BONES = [[0, 1], [1, 2], [2, 3], [3, 7], [0, 4], [4, 5], [5, 6], [6, 8], [9, 10],
    [11, 12], [11, 13], [13, 15], [15, 17], [15, 19], [15, 21], [17, 19], [12, 14], [14, 16],
    [16, 18], [16, 20], [16, 22], [18, 20], [11, 23], [12, 24], [23, 24], [23, 25], [24, 26],
    [25, 27], [26, 28], [27, 29], [28, 30], [29, 31], [30, 32], [27, 31], [28, 32]];

  const view = window.sayhiView = {
    updates: 0, batches: 0, items: 0, errors: [], stations: {}, charts: {}, replay: null, config: null,
  };
  window.addEventListener("error", (e) => view.errors.push(String(e.message)));

  // --- small DOM helpers --------------------------------------------------------------

  function el(tag, attrs, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "class") node.className = v;
      else if (k === "text") node.textContent = v;
      else node.setAttribute(k, v);
    }
    for (const c of children) node.append(c);
    return node;
  }
  const $ = (sel, root) => (root || document).querySelector(sel);
  const fmt = (x, n = 2) => (typeof x === "number" && isFinite(x) ? x.toFixed(n) : "–");
  const num = (x) => (typeof x === "number" && isFinite(x) ? x : null);

  async function getJSON(url) {
    const r = await fetch(url, { credentials: "same-origin", headers: { Accept: "application/json" } });
    if (r.status === 401) { location.reload(); throw new Error("logged out"); }
    if (!r.ok) throw new Error(url + ": HTTP " + r.status);
    return r.json();
  }

  // --- chart (uPlot) with commit / greeting / cursor markers ------------------------

  function makeChart(container, markers) {
    const opts = {
      width: Math.max(300, container.clientWidth || 600), height: 220,
      scales: { x: { time: false }, y: { range: [0, 1] } },
      legend: { live: false },
      cursor: { drag: { x: false, y: false } },
      series: [{ label: "t (s)" }].concat(LABELS.map((k) => ({
        label: k, stroke: COLORS[k], width: 2, spanGaps: false,
      }))),
      axes: [{ label: "session time (s)", size: 40 }, { label: "score", size: 45 }],
      hooks: { draw: [(u) => drawMarkers(u, markers())] },
    };
    const u = new uPlot(opts, [[], [], [], []], container);
    new ResizeObserver(() => {
      const w = Math.max(300, container.clientWidth);
      if (w !== u.width) u.setSize({ width: w, height: 220 });
    }).observe(container);
    return u;
  }

  function drawMarkers(u, marks) {
    const ctx = u.ctx, { top, height } = u.bbox;
    ctx.save();
    ctx.font = `${12 * devicePixelRatio}px system-ui, sans-serif`;
    for (const m of marks) {
      if (m.t == null || m.t < u.scales.x.min || m.t > u.scales.x.max) continue;
      const x = Math.round(u.valToPos(m.t, "x", true));
      ctx.strokeStyle = m.color; ctx.fillStyle = m.color;
      ctx.lineWidth = (m.kind === "cursor" ? 1 : 2) * devicePixelRatio;
      ctx.setLineDash(m.kind === "cursor" ? [4, 4] : []);
      ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, top + height); ctx.stroke();
      if (m.label) ctx.fillText(m.label, x + 3 * devicePixelRatio, top + 14 * devicePixelRatio);
    }
    ctx.restore();
  }

  function commitMarks(commits, greeting) {
    const marks = commits.map((c) => ({
      t: num(c.t), kind: "commit", label: c.action,
      color: c.action === "greet" ? COLORS.speak : COLORS.listen,
    }));
    if (greeting && num(greeting.t) != null) {
      marks.push({ t: greeting.t, kind: "greeting", label: "“hi”", color: COLORS.greet });
    }
    return marks;
  }

  // --- shared renderers -----------------------------------------------------------

  function renderDecision(box, d) {
    box.replaceChildren();
    if (!d) { box.append(el("div", { class: "hint", text: "no decision yet" })); return; }
    box.append(el("div", { class: "action action-" + d.action, text: d.action || "?" }));
    for (const k of LABELS) {
      const v = num(d[k]);
      const fill = el("div", { class: "fill fill-" + k });
      fill.style.width = v == null ? "0" : Math.round(100 * v) + "%";
      box.append(el("div", { class: "bar", "data-label": k },
        el("span", { text: k }), el("div", { class: "track" }, fill), el("span", { text: fmt(v) })));
    }
    box.append(el("div", { class: "meta",
      text: `frame ${d.frame ?? "–"} · t ${fmt(d.t, 1)} s · ${d.forecasted ? "forecast" : "direct"}` }));
  }

  function renderGreeting(box, g, now) {
    box.replaceChildren();
    const shown = g && (now == null || (num(g.t) != null && now >= g.t));
    box.classList.toggle("empty", !shown);
    if (!shown) { box.textContent = "no greeting yet"; return; }
    box.append(el("strong", { text: g.opener === "user" ? "visitor opened · " : "robot opened · " }),
      el("span", { class: "greeting-text", text: g.text || "" }),
      el("span", { class: "meta", text: ` (${g.type || "?"}, ${g.language || "?"}, t ${fmt(g.t, 1)} s)` }));
  }

  function utteranceItem(u) {
    const li = el("li", { "data-seq": String(u.seq) },
      el("span", { class: "speaker", text: u.speaker === "user" ? "visitor" : "robot" }),
      el("span", { class: "text", text: u.text || "" }));
    if (u.speaker === "robot" && u.source && u.source !== "robot") {
      const detail = [u.source, u.intent, u.latency_ms != null ? fmt(u.latency_ms, 0) + " ms" : null]
        .filter(Boolean).join(" · ");
      li.append(el("span", { class: "source source-" + u.source, "data-source": u.source, text: detail }));
    }
    return li;
  }

  function drawSkeleton(canvas, pose) {
    const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
    ctx.fillStyle = "#111"; ctx.fillRect(0, 0, w, h);
    if (!Array.isArray(pose)) return;
    const ok = (p) => Array.isArray(p) && num(p[0]) != null && num(p[1]) != null && (p[0] || p[1]);
    const at = (p) => [p[0] * w, p[1] * h];
    ctx.strokeStyle = "#6cf"; ctx.lineWidth = 2;
    for (const [a, b] of BONES) {
      if (!ok(pose[a]) || !ok(pose[b])) continue;
      ctx.beginPath(); ctx.moveTo(...at(pose[a])); ctx.lineTo(...at(pose[b])); ctx.stroke();
    }
    ctx.fillStyle = "#fff";
    for (const p of pose) if (ok(p)) { const [x, y] = at(p); ctx.fillRect(x - 1.5, y - 1.5, 3, 3); }
    if (!pose.some(ok)) { ctx.fillStyle = "#999"; ctx.fillText("no person detected", 8, h / 2); }
  }

  // --- live: stations ----------------------------------------------------------------

  function newStation(id) {
    return { id, state: "idle", since: "", session: null, decisions: [], commits: [],
      greeting: null, utterances: [], latency: null, presence: null, pose: null, dirty: true };
  }

  function clearSession(st, sessionId) {
    st.session = sessionId ? { id: sessionId, condition: null, ended: null } : null;
    st.decisions = []; st.commits = []; st.greeting = null; st.utterances = [];
    st.latency = null; st.presence = null; st.pose = null;
  }

  function apply(item) {
    const id = item.station_id;
    const st = view.stations[id] || (view.stations[id] = newStation(id));
    const d = item.data || {};
    st.dirty = true;
    view.items++;
    if (item.type === "state") { st.state = d.state; st.since = item.at; return; }
    if (item.type === "forget") {
      if (st.session && st.session.id === item.session_id) clearSession(st, null);
      return;
    }
    if (item.session_id && (!st.session || st.session.id !== item.session_id)) {
      clearSession(st, item.session_id);
    }
    switch (item.type) {
      case "session_start": st.session.condition = d.condition; break;
      case "timing_decision": {
        const s = d.scores || {};
        st.decisions.push({ t: num(d.t), frame: d.frame, action: d.action, forecasted: d.forecasted,
          wait: num(s.wait), speak: num(s.speak), listen: num(s.listen) });
        st.pose = Array.isArray(d.pose2d) ? d.pose2d : null;
        const last = st.decisions[st.decisions.length - 1].t;
        const span = (view.config && view.config.window_s) || 30;
        while (last != null && st.decisions.length > 1 && st.decisions[0].t < last - span) st.decisions.shift();
        break;
      }
      case "commit": st.commits.push({ t: num(d.t), action: d.action, frame: d.frame }); break;
      case "greeting": st.greeting = d; break;
      case "utterance":
        // by id: a late utterance takes its place by time and moves the later seqs up
        if (!st.utterances.some((u) => u.id === d.id)) {
          st.utterances.push(d);
          st.utterances.sort((a, b) => Date.parse(a.spoken_at) - Date.parse(b.spoken_at));
        }
        break;
      case "latency": st.latency = d; break;
      case "presence": st.presence = d; break;
      case "session_end": st.session.ended = d.reason || "ended"; break;
      default: break;
    }
  }

  function stationCard(st) {
    const card = el("section", { class: "station", "data-station": st.id },
      el("header", {},
        el("h2", { text: st.id }), el("span", { class: "state" }),
        el("span", { class: "since" }), el("span", { class: "session-info" })),
      el("div", { class: "live-grid" },
        el("div", {}, el("div", { class: "decision" }), el("div", { class: "greeting empty" })),
        el("div", { class: "chart" }),
        el("div", { class: "camera" }, el("h3", { text: "What the camera sees" }),
          el("canvas", { class: "skeleton", width: "160", height: "120", hidden: "" }),
          el("div", { class: "camera-note hint" }),
          el("div", { class: "latency" }, el("h3", { text: "Loop latency (ms)" }), el("table", {}))),
        el("div", { class: "transcript" }, el("h3", { text: "Dialogue" }), el("ol", {}))));
    $("#stations").append(card);
    $("#no-stations").hidden = true;
    const chart = makeChart($(".chart", card), () => commitMarks(st.commits, st.greeting));
    view.charts[st.id] = chart;
    return card;
  }

  function renderLatency(table, lat) {
    table.replaceChildren();
    if (!lat || !lat.stages) { table.append(el("tr", {}, el("td", { class: "hint", text: "no figures yet" }))); return; }
    table.append(el("tr", {}, el("th", { text: "stage" }), el("th", { text: "median" }), el("th", { text: "p99" })));
    for (const [name, v] of Object.entries(lat.stages)) {
      table.append(el("tr", { "data-stage": name }, el("td", { text: name }),
        el("td", { text: fmt(v && v.median_ms, 1) }), el("td", { text: fmt(v && v.p99_ms, 1) })));
    }
    table.append(el("tr", {}, el("td", { class: "meta", text: `${lat.n_frames ?? "–"} frames, ${lat.overruns ?? 0} overruns` })));
  }

  function renderStation(st) {
    const card = document.querySelector(`[data-station="${CSS.escape(st.id)}"]`) || stationCard(st);
    const badge = $(".state", card);
    badge.className = "state state-" + st.state;
    badge.textContent = STATE_TEXT[st.state] || st.state;
    $(".since", card).textContent = st.since ? "since " + new Date(st.since).toLocaleTimeString() : "";
    const s = st.session;
    $(".session-info", card).textContent = !s ? "" :
      `session ${s.id.slice(0, 8)}${s.condition ? " · " + s.condition : ""}${s.ended ? " · ended (" + s.ended + ")" : ""}`;
    const last = st.decisions[st.decisions.length - 1];
    renderDecision($(".decision", card), last);
    renderGreeting($(".greeting", card), st.greeting, null);
    const ds = st.decisions;
    const chart = view.charts[st.id];
    chart.setData([ds.map((d) => d.t), ds.map((d) => d.wait), ds.map((d) => d.speak), ds.map((d) => d.listen)], false);
    const tmax = last && last.t != null ? last.t : 0;
    const span = (view.config && view.config.window_s) || 30;
    chart.setScale("x", { min: Math.max(0, tmax - span), max: Math.max(span, tmax) });
    const canvas = $(".skeleton", card), note = $(".camera-note", card);
    canvas.hidden = !st.pose;
    if (st.pose) drawSkeleton(canvas, st.pose);
    note.textContent = st.pose ? "skeleton only (no image)" :
      s ? "the station does not share the skeleton" : "nothing before consent";
    renderLatency($(".latency table", card), st.latency);
    const ol = $(".transcript ol", card);
    if (ol.childElementCount !== st.utterances.length) {
      ol.replaceChildren(...st.utterances.map(utteranceItem));
      ol.scrollTop = ol.scrollHeight;
    }
    st.dirty = false;
  }

  let scheduled = false;
  function scheduleRender() {
    if (scheduled) return;
    scheduled = true;
    requestAnimationFrame(() => {
      scheduled = false;
      for (const st of Object.values(view.stations)) if (st.dirty) renderStation(st);
      view.updates++;
    });
  }

  function connect() {
    const status = $("#connection");
    const source = new EventSource("/view/stream");
    source.addEventListener("snapshot", (e) => {
      for (const st of Object.values(view.stations)) { clearSession(st, null); st.state = "idle"; st.dirty = true; }
      JSON.parse(e.data).forEach(apply);
      scheduleRender();
    });
    source.addEventListener("items", (e) => {
      view.batches++;
      JSON.parse(e.data).forEach(apply);
      scheduleRender();
    });
    source.onopen = () => { status.textContent = "live"; status.classList.add("live"); };
    source.onerror = () => { status.textContent = "reconnecting…"; status.classList.remove("live"); };
    view.source = source;
  }

  // --- sessions: list with filters and paging ---------------------------------------------

  let page = { offset: 0, limit: 20, total: 0 };

  function filterQuery() {
    const q = new URLSearchParams();
    for (const [k, v] of new FormData($("#filters"))) if (v) q.set(k, v);
    q.set("limit", String(page.limit));
    q.set("offset", String(page.offset));
    return q;
  }

  async function loadSessions() {
    page.limit = Number($("#f-limit").value);
    const data = await getJSON("/view/api/sessions?" + filterQuery());
    page.total = data.total;
    const body = $("#session-table tbody");
    body.replaceChildren(...data.sessions.map((s) => {
      const dur = s.ended_at ? ((new Date(s.ended_at) - new Date(s.started_at)) / 1000).toFixed(1) + " s" : "running";
      const tr = el("tr", { "data-session": s.session_id },
        el("td", { text: s.started_at.replace("T", " ").slice(0, 19) }), el("td", { text: s.station_id }),
        el("td", { text: s.condition || "–" }), el("td", { text: s.opener || "–" }),
        el("td", { text: s.end_reason || "–" }), el("td", { text: dur }), el("td", { text: String(s.events) }));
      tr.addEventListener("click", () => { location.hash = "#session=" + s.session_id; });
      return tr;
    }));
    const pages = Math.max(1, Math.ceil(page.total / page.limit));
    $("#page-info").textContent = `page ${Math.floor(page.offset / page.limit) + 1} of ${pages} · ${page.total} sessions`;
    $("#prev").disabled = page.offset === 0;
    $("#next").disabled = page.offset + page.limit >= page.total;
  }

  // --- sessions: replay -------------------------------------------------------------------

  function valueAt(list, t) {  // the last entry with .t <= t (list sorted by t)
    let found = null;
    for (const x of list) { if (x.t != null && x.t <= t) found = x; else if (x.t > t) break; }
    return found;
  }

  async function openReplay(id) {
    const data = await getJSON(`/view/api/sessions/${encodeURIComponent(id)}/replay`);
    const tl = data.timeline, s = data.session;
    const dec = tl.decisions;
    const rows = dec.t.map((t, i) => ({ t, frame: i, action: dec.action[i], forecasted: dec.forecasted[i],
      wait: dec.wait[i], speak: dec.speak[i], listen: dec.listen[i], pose: dec.pose2d[i] }));
    const r = view.replay = { id, session: s, timeline: tl, rows, now: 0, playing: false };
    $("#replay").hidden = false;
    $("#replay-title").textContent = `Session ${id.slice(0, 8)} at ${s.station_id}`;
    $("#replay-info").textContent = `started ${s.started_at.replace("T", " ").slice(0, 19)} UTC · ` +
      `${s.condition || "no experiment"} · ${tl.greeting ? (tl.greeting.opener === "user" ? "visitor" : "robot") + " opened" : "no greeting"} · ` +
      `ended: ${s.end_reason || "not yet"} · ${rows.length} decisions`;
    const box = $("#replay-chart");
    if (view.replayChart) view.replayChart.destroy();
    box.replaceChildren();
    const marks = () => commitMarks(tl.commits, tl.greeting).concat(
      tl.presence.map((p) => ({ t: p.t, kind: "presence", label: p.present ? "present" : "gone", color: "#999" })),
      [{ t: r.now, kind: "cursor", label: "", color: "#000" }]);
    const chart = view.replayChart = makeChart(box, marks);
    chart.setData([dec.t, dec.wait, dec.speak, dec.listen], false);
    chart.setScale("x", { min: 0, max: Math.max(1, tl.duration) });
    const slider = $("#replay-slider");
    slider.max = String(Math.max(0.1, tl.duration));
    $("#replay-transcript").replaceChildren(...tl.utterances.map((u) => {
      const li = utteranceItem(u);
      li.prepend(el("span", { class: "meta", text: fmt(u.t, 1) + " s " }));
      return li;
    }));
    document.querySelectorAll("tr[data-session]").forEach((tr) => tr.classList.toggle("selected", tr.dataset.session === id));
    seek(0);
  }

  function seek(t) {
    const r = view.replay;
    if (!r) return;
    r.now = Math.min(Math.max(0, t), r.timeline.duration);
    $("#replay-slider").value = String(r.now);
    $("#replay-time").textContent = r.now.toFixed(1);
    renderDecision($("#replay-decision"), valueAt(r.rows, r.now));
    renderGreeting($("#replay-greeting"), r.timeline.greeting, r.now);
    const presence = valueAt(r.timeline.presence, r.now);
    $("#replay-presence").textContent = presence ? (presence.present ? "person present" : "person gone") : "";
    const row = valueAt(r.rows, r.now), canvas = $("#replay-skeleton");
    canvas.hidden = !(row && row.pose);
    if (row && row.pose) drawSkeleton(canvas, row.pose);
    document.querySelectorAll("#replay-transcript li").forEach((li, i) => {
      li.classList.toggle("future", r.timeline.utterances[i].t > r.now);
    });
    view.replayChart.redraw(false, false);
  }

  function togglePlay() {
    const r = view.replay;
    if (!r) return;
    r.playing = !r.playing;
    $("#replay-play").textContent = r.playing ? "❚❚ pause" : "▶ play";
    if (!r.playing) return;
    if (r.now >= r.timeline.duration) seek(0);
    let last = performance.now();
    const step = (now) => {
      if (!r.playing || view.replay !== r) return;
      seek(r.now + ((now - last) / 1000) * Number($("#replay-speed").value));
      last = now;
      if (r.now >= r.timeline.duration) { togglePlay(); return; }
      requestAnimationFrame(step);
    };
    requestAnimationFrame(step);
  }

  // --- tabs and start -------------------------------------------------------------------------

  function route() {
    const hash = location.hash || "#now";
    const sessions = hash.startsWith("#session") && view.config.sessions;
    $("#now").hidden = sessions;
    $("#sessions").hidden = !sessions;
    $("#tab-now").classList.toggle("active", !sessions);
    $("#tab-sessions").classList.toggle("active", sessions);
    if (!sessions) { for (const st of Object.values(view.stations)) st.dirty = true; scheduleRender(); return; }
    loadSessions().catch(report);
    const m = hash.match(/^#session=([0-9a-f-]{36})$/);
    if (m) openReplay(m[1]).catch(report);
  }

  function report(err) { view.errors.push(String(err)); console.error(err); }

  async function start() {
    view.config = await getJSON("/view/api/config");
    $("#tab-sessions").hidden = !view.config.sessions;
    $("#filters").addEventListener("submit", (e) => { e.preventDefault(); page.offset = 0; loadSessions().catch(report); });
    $("#prev").addEventListener("click", () => { page.offset = Math.max(0, page.offset - page.limit); loadSessions().catch(report); });
    $("#next").addEventListener("click", () => { page.offset += page.limit; loadSessions().catch(report); });
    $("#replay-slider").addEventListener("input", (e) => seek(Number(e.target.value)));
    $("#replay-play").addEventListener("click", togglePlay);
    window.addEventListener("hashchange", route);
    connect();
    route();
  }

  start().catch(report);
})();

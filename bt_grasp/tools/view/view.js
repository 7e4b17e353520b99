/* The web view of a run (bt-grasp view, bt-grasp run --serve).
 *
 * The page holds the run's events as the run log has them (start, tick, fault, device, picture, end).  A tick event
 * carries only the nodes whose status or feedback changed and the blackboard writes of the tick, so the state at a
 * tick is the start's, with every tick up to it applied; a copy of the state is kept every CHECKPOINT ticks, so that
 * going to any tick applies at most that many.  An event that is not a tick (a fault, a device call, a decision
 * picture) belongs to the tick that names it, or else to the tick in flight: the next tick event.  Live, the page
 * asks its server for the events that follow (events?since=N) and follows the last tick unless the user went back.
 */
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("run-data").textContent);
  var CHECKPOINT = 200;
  var MAX_MARKS = 2000;
  var run = { start: null, ticks: [], end: null, pending: [], nodes: [], index: new Map(), checkpoints: [] };
  var groups = [];
  var cur = 0, following = true, selected = -1, nextEvent = 0, done = !data.live, player = null, failed = "";

  var $ = function (id) { return document.getElementById(id); };
  var slider = $("slider");

  function el(tag, attrs, children) {
    var node = document.createElement(tag);
    if (attrs) Object.keys(attrs).forEach(function (k) { if (k === "text") node.textContent = attrs[k]; else node.setAttribute(k, attrs[k]); });
    (children || []).forEach(function (c) { node.appendChild(typeof c === "string" ? document.createTextNode(c) : c); });
    return node;
  }
  function show(value) {
    var text = typeof value === "string" ? value : JSON.stringify(value);
    return text === undefined ? "" : text.length > 400 ? text.slice(0, 399) + "…" : text;
  }
  function seconds(t) { return "t = " + Number(t).toFixed(3) + " s"; }

  /* ---- events into ticks ---- */
  function ingest(events) {
    events.forEach(function (e) {
      if (e.event === "start") {
        run.start = e;
        run.nodes = e.nodes;
        run.nodes.forEach(function (n, i) { run.index.set(n.path, i); });
        run.ticks = [{ tick: 0, time: 0, status: [], writes: [], events: [], pictures: [] }];
        run.checkpoints = [];
        bindTree();
      } else if (e.event === "tick") {
        var tick = { tick: e.tick, time: e.time, status: e.status, writes: e.writes, events: [], pictures: [] };
        run.ticks.push(tick);
        var waiting = run.pending;
        run.pending = [];
        waiting.forEach(function (p) {
          if (typeof p.tick === "number" && p.tick > tick.tick) { run.pending.push(p); return; }
          var k = typeof p.tick === "number" ? findTick(p.tick) : -1;
          attach(k > 0 ? k : run.ticks.length - 1, p);
        });
      } else if (e.event === "end") {
        run.end = e.result;
        var left = run.pending;
        run.pending = [];
        left.forEach(function (p) { attach(run.ticks.length - 1, p); });
      } else {
        place(e);
      }
    });
  }
  function findTick(number) {
    for (var k = run.ticks.length - 1; k > 0 && run.ticks[k].tick >= number; k--) if (run.ticks[k].tick === number) return k;
    return -1;
  }
  function place(e) {
    var k = typeof e.tick === "number" ? findTick(e.tick) : -1;
    if (k > 0) attach(k, e);
    else if (!run.start) return;
    else run.pending.push(e);
  }
  function attach(k, e) {
    if (k < 0) return;
    (e.event === "picture" ? run.ticks[k].pictures : run.ticks[k].events).push(e);
  }

  /* ---- the state at a tick ---- */
  function blank() {
    var bb = new Map();
    Object.keys(run.start.blackboard).forEach(function (k) { bb.set(k, { value: run.start.blackboard[k], tick: 0 }); });
    return { status: run.nodes.map(function () { return "INVALID"; }), feedback: run.nodes.map(function () { return ""; }),
             changed: run.nodes.map(function () { return 0; }), bb: bb };
  }
  function copy(s) { return { status: s.status.slice(), feedback: s.feedback.slice(), changed: s.changed.slice(), bb: new Map(s.bb) }; }
  function apply(s, k) {
    var t = run.ticks[k];
    t.status.forEach(function (change) {
      var i = run.index.get(change[0]);
      if (i === undefined) return;
      s.status[i] = change[1]; s.feedback[i] = change[2]; s.changed[i] = t.tick;
    });
    t.writes.forEach(function (w) { s.bb.set(w[0], { value: w[1], tick: t.tick }); });
  }
  function stateAt(k) {
    var c = Math.floor(k / CHECKPOINT);
    while (run.checkpoints.length <= c) {
      var j = run.checkpoints.length;
      if (j === 0) { run.checkpoints.push(blank()); continue; }
      var s = copy(run.checkpoints[j - 1]);
      for (var m = (j - 1) * CHECKPOINT + 1; m <= j * CHECKPOINT; m++) apply(s, m);
      run.checkpoints.push(s);
    }
    var state = copy(run.checkpoints[c]);
    for (var n = c * CHECKPOINT + 1; n <= k; n++) apply(state, n);
    return state;
  }

  /* ---- drawing ---- */
  function bindTree() {
    groups = run.nodes.map(function () { return null; });
    document.querySelectorAll("#tree g.node").forEach(function (g) {
      var i = Number(g.getAttribute("data-index"));
      if (!(i >= 0 && i < run.nodes.length)) return;
      groups[i] = g;
      g.addEventListener("click", function () { select(i); });
    });
  }
  function select(i) { selected = i; draw(); }
  function fitted(text, g) {
    var box = g.querySelector("rect.box");
    var room = Math.max(4, Math.floor((Number(box.getAttribute("width")) - 14) / 6.3));
    return text.length > room ? text.slice(0, room - 1) + "…" : text;
  }
  function drawTree(state, k) {
    var number = run.ticks[k].tick;
    groups.forEach(function (g, i) {
      if (!g) return;
      g.setAttribute("data-status", state.status[i]);
      g.classList.toggle("changed", k > 0 && state.changed[i] === number);
      g.classList.toggle("selected", i === selected);
      var fb = g.querySelector("text.feedback");
      if (fb) {
        fb.textContent = fitted(state.feedback[i], g);
        var full = g.querySelector("title");
        if (full && !full.dataset.base) full.dataset.base = full.textContent;
        if (full) full.textContent = full.dataset.base + "\n\n" + state.status[i] + (state.feedback[i] ? ": " + state.feedback[i] : "");
      }
    });
  }
  function nodeCell(i, path) {
    var name = i === undefined ? path : run.nodes[i].name;
    var link = el("a", { "class": "jump", text: name, title: path });
    if (i !== undefined) link.addEventListener("click", function () { select(i); });
    return el("td", null, [link]);
  }
  function drawChanges(before, state, k) {
    var box = $("changes");
    box.textContent = "";
    var t = run.ticks[k];
    if (k === 0) { box.appendChild(el("div", { "class": "muted", text: "the start: no node ticked yet" })); return; }
    if (!t.status.length) { box.appendChild(el("div", { "class": "muted", text: "no status or feedback changed" })); return; }
    var table = el("table");
    t.status.forEach(function (change) {
      var i = run.index.get(change[0]);
      var was = i === undefined ? "" : before.status[i];
      var status = el("td", { "class": "status " + change[1], text: (was && was !== change[1] ? was + " → " : "") + change[1] });
      table.appendChild(el("tr", null, [nodeCell(i, change[0]), status, el("td", { text: change[2] })]));
    });
    box.appendChild(table);
  }
  function drawNode(state) {
    var box = $("node-detail");
    box.textContent = "";
    if (selected < 0) { box.className = "muted"; box.textContent = "click a node of the tree"; return; }
    box.className = "";
    var n = run.nodes[selected];
    var rows = [["path", n.path], ["type", n.type === n.kind ? n.kind : n.type + " (" + n.kind + ")"],
                ["status", state.status[selected] + (state.changed[selected] ? " since tick " + state.changed[selected] : "")],
                ["feedback", state.feedback[selected]]];
    Object.keys(n.attrs || {}).forEach(function (k) { rows.push([k, show(n.attrs[k])]); });
    if (n.reads && n.reads.length) rows.push(["reads", n.reads.join(", ")]);
    if (n.writes && n.writes.length) rows.push(["writes", n.writes.join(", ")]);
    var table = el("table");
    rows.forEach(function (r) { table.appendChild(el("tr", null, [el("th", { text: r[0] }), el("td", { "class": "value", text: r[1] })])); });
    box.appendChild(table);
  }
  function drawPictures(k) {
    var box = $("pictures");
    box.textContent = "";
    var from = k;
    while (from > 0 && !run.ticks[from].pictures.length) from--;
    if (!run.ticks[from].pictures.length) { box.appendChild(el("div", { "class": "muted", text: "none up to this tick" })); return; }
    if (from !== k) {
      var back = el("a", { "class": "jump", text: "tick " + run.ticks[from].tick });
      back.addEventListener("click", function () { go(from); });
      box.appendChild(el("div", { "class": "muted" }, ["none at this tick; the last, of ", back, ":"]));
    }
    run.ticks[from].pictures.forEach(function (p) {
      var caption = el("figcaption", { text: (p.node || "") + " — " + (p.file || "") });
      if (p.src) box.appendChild(el("figure", null, [el("img", { src: p.src, alt: "decision picture " + (p.file || "") }), caption]));
      else box.appendChild(el("figure", null, [el("div", { "class": "missing", text: "picture missing: " + (p.missing || "not found") }), caption]));
    });
  }
  function describeEvent(e) {
    if (e.event === "fault") return "fault injected: " + e.device + " " + e.kind + (e.detail ? " (" + e.detail + ")" : "") + ", " + seconds(e.time);
    var rest = {};
    Object.keys(e).forEach(function (k) { if (["event", "device", "call", "tick"].indexOf(k) < 0) rest[k] = e[k]; });
    if (e.event === "device") return e.device + "." + e.call + " " + show(rest);
    return e.event + " " + show(rest);
  }
  function drawEvents(k) {
    var box = $("events");
    box.textContent = "";
    var here = run.ticks[k].events;
    if (!here.length) box.appendChild(el("div", { "class": "muted", text: "none at this tick" }));
    here.forEach(function (e) { box.appendChild(el("div", { "class": "event " + e.event, text: describeEvent(e) })); });
    var faults = [];
    run.ticks.forEach(function (t, m) { if (t.events.some(function (e) { return e.event === "fault"; })) faults.push(m); });
    if (faults.length) {
      var line = el("div", { "class": "muted" }, [faults.length + " tick" + (faults.length > 1 ? "s" : "") + " with faults: "]);
      faults.slice(0, 30).forEach(function (m, n) {
        var a = el("a", { "class": "jump", text: String(run.ticks[m].tick) });
        a.addEventListener("click", function () { go(m); });
        if (n) line.appendChild(document.createTextNode(", "));
        line.appendChild(a);
      });
      if (faults.length > 30) line.appendChild(document.createTextNode(", …"));
      box.appendChild(line);
    }
  }
  function drawBlackboard(state, k) {
    var box = $("blackboard");
    box.textContent = "";
    var number = run.ticks[k].tick;
    var keys = Array.from(state.bb.keys()).sort();
    if (!keys.length) { box.appendChild(el("div", { "class": "muted", text: "empty" })); return; }
    var written = run.ticks[k].writes.length;
    box.appendChild(el("div", { "class": "muted", text: k === 0 ? "the initial values" : written + " write" + (written === 1 ? "" : "s") +
                                                      " at this tick (highlighted); the others as they were" }));
    var table = el("table");
    table.appendChild(el("tr", null, [el("th", { text: "key" }), el("th", { text: "value" }), el("th", { text: "written" })]));
    keys.forEach(function (key) {
      var entry = state.bb.get(key);
      var row = el("tr", { "class": k > 0 && entry.tick === number ? "written" : "" },
                   [el("td", { "class": "value", text: key }), el("td", { "class": "value", text: show(entry.value) }),
                    el("td", { text: entry.tick ? "tick " + entry.tick : "initial" })]);
      table.appendChild(row);
    });
    box.appendChild(table);
  }
  function drawHeader() {
    var box = $("run-result");
    box.className = "result";
    if (run.end) {
      var r = run.end;
      box.classList.add(r.status);
      box.textContent = r.status + (r.error && r.error !== "none" ? " (" + r.error + ")" : "") + " after " + r.ticks + " ticks, " +
        seconds(r.time) + (r.message ? " — " + r.message + (r.node ? " at " + r.node : "") : "");
    } else if (data.cut_short) {
      box.classList.add("FAILURE");
      box.textContent = "the log was " + data.cut_short + ": the result is unknown";
    } else if (failed) {
      box.classList.add("FAILURE");
      box.textContent = failed;
    } else if (data.live) {
      box.classList.add("live");
      box.textContent = run.start ? "live: running…" : "live: waiting for the run to start…";
    }
    if (run.start) $("run-title").textContent = run.start.tree + " — " + run.start.file + ", seed " + run.start.seed + ", " + run.start.tick_rate + " Hz";
  }
  function drawMarks() {
    var box = $("marks");
    box.textContent = "";
    var last = run.ticks.length - 1, count = 0;
    if (last < 1) return;
    for (var k = 1; k <= last && count < MAX_MARKS; k++) {
      var t = run.ticks[k], kind = "";
      if (t.events.some(function (e) { return e.event === "fault"; })) kind = "fault";
      else if (t.pictures.length) kind = "picture";
      else if (t.status.some(function (c) { return c[1] === "FAILURE"; })) kind = "failure";
      if (!kind) continue;
      var mark = el("span", { "class": kind, title: kind + " at tick " + t.tick });
      mark.style.left = (100 * k / last) + "%";
      box.appendChild(mark);
      count++;
    }
  }
  function draw() {
    if (!run.start) { drawHeader(); return; }
    var k = cur, t = run.ticks[k];
    var before = stateAt(Math.max(0, k - 1));
    var state = copy(before);
    if (k > 0) apply(state, k);
    slider.max = String(run.ticks.length - 1);
    slider.value = String(k);
    $("tick-label").textContent = k === 0 ? "start (before tick 1)" : "tick " + t.tick + " of " + run.ticks[run.ticks.length - 1].tick;
    $("time-label").textContent = k === 0 ? "" : seconds(t.time);
    document.body.setAttribute("data-tick", String(t.tick));
    drawTree(state, k);
    drawChanges(before, state, k);
    drawNode(state);
    drawPictures(k);
    drawEvents(k);
    drawBlackboard(state, k);
    drawHeader();
  }

  /* ---- moving ---- */
  function go(k) {
    var last = run.ticks.length - 1;
    cur = Math.max(0, Math.min(last, k));
    following = cur === last;
    draw();
  }
  function stopPlaying() { if (player) { clearInterval(player.id); player = null; $("play").textContent = "▶ play"; } }
  function play() {
    if (player) { stopPlaying(); return; }
    if (cur >= run.ticks.length - 1) go(0);
    var wall0 = performance.now(), time0 = run.ticks[cur].time;
    player = { id: setInterval(function () {
      var target = time0 + (performance.now() - wall0) / 1000, k = cur;
      while (k < run.ticks.length - 1 && run.ticks[k + 1].time <= target) k++;
      if (k !== cur) go(k);
      if (cur >= run.ticks.length - 1 && done) stopPlaying();
    }, 40) };
    $("play").textContent = "❚❚ pause";
  }
  $("first").addEventListener("click", function () { stopPlaying(); go(0); });
  $("prev").addEventListener("click", function () { stopPlaying(); go(cur - 1); });
  $("next").addEventListener("click", function () { stopPlaying(); go(cur + 1); });
  $("last").addEventListener("click", function () { stopPlaying(); go(run.ticks.length - 1); });
  $("play").addEventListener("click", play);
  slider.addEventListener("input", function () { stopPlaying(); go(Number(slider.value)); });
  $("fit").addEventListener("change", function () { $("tree").classList.toggle("fit", $("fit").checked); });
  $("tree").classList.toggle("fit", $("fit").checked);
  document.addEventListener("keydown", function (e) {
    if (e.target === slider && (e.key === "ArrowLeft" || e.key === "ArrowRight" || e.key === "Home" || e.key === "End")) return;
    var step = e.shiftKey ? 10 : 1;
    if (e.key === "ArrowRight") { stopPlaying(); go(cur + step); }
    else if (e.key === "ArrowLeft") { stopPlaying(); go(cur - step); }
    else if (e.key === "Home") { stopPlaying(); go(0); }
    else if (e.key === "End") { stopPlaying(); go(run.ticks.length - 1); }
    else if (e.key === " " && e.target.tagName !== "BUTTON") play();
    else return;
    e.preventDefault();
  });

  /* ---- live ---- */
  function poll() {
    fetch("events?since=" + nextEvent, { cache: "no-store" }).then(function (response) {
      if (!response.ok) throw new Error("HTTP " + response.status);
      return response.json();
    }).then(function (answer) {
      ingest(answer.events);
      nextEvent = answer.next;
      done = answer.done;
      drawMarks();
      if (following) go(run.ticks.length - 1); else draw();
      if (!done) setTimeout(poll, answer.events.length ? 0 : data.poll_ms);
    }).catch(function (error) {
      failed = "live: the server stopped answering (" + error.message + "); the page shows what it had";
      done = true;
      drawHeader();
    });
  }

  ingest(data.events);
  nextEvent = data.events.length;
  drawMarks();
  go(data.live ? run.ticks.length - 1 : 0);
  if (data.live && !run.end) poll();
})();

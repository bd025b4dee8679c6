/* nnfdi operator page: the plant overview, a valve's page and the event log.
   Vanilla JavaScript, no dependency: the data come from the service's JSON API and its
   server-sent events (/api/stream); the charts are inline SVG drawn here. */
(function () {
  "use strict";

  var STATES = [
    "fault isolated",
    "fault suspected",
    "outside the training envelope",
    "data problem",
    "normal",
  ];
  var HISTORY_S = 3600;
  var EPOCH = 1e9; // plant times above this are wall-clock seconds since 1970
  var PALETTE = ["#c62828", "#1f6fa8", "#2e7d32", "#d98e04", "#7b3fa0", "#00838f", "#6d4c41",
    "#ad1457", "#455a64", "#9e9d24"];
  var SVGNS = "http://www.w3.org/2000/svg";

  // ---------------------------------------------------------------- helpers

  function slug(s) {
    return "state-" + String(s).toLowerCase().replace(/[^a-z0-9]+/g, "-").replace(/^-|-$/g, "");
  }

  function el(tag, attrs) {
    var node = document.createElement(tag);
    if (attrs) {
      Object.keys(attrs).forEach(function (k) {
        var v = attrs[k];
        if (v === null || v === undefined || v === false) return;
        if (k === "text") node.textContent = v;
        else if (k === "cls") node.className = v;
        else node.setAttribute(k, v === true ? "" : v);
      });
    }
    for (var i = 2; i < arguments.length; i++) {
      var c = arguments[i];
      if (c === null || c === undefined) continue;
      node.appendChild(typeof c === "string" ? document.createTextNode(c) : c);
    }
    return node;
  }

  function svg(tag, attrs) {
    var node = document.createElementNS(SVGNS, tag);
    Object.keys(attrs || {}).forEach(function (k) {
      if (attrs[k] !== null && attrs[k] !== undefined) node.setAttribute(k, attrs[k]);
    });
    return node;
  }

  function $(sel, root) { return (root || document).querySelector(sel); }
  function $$(sel, root) { return Array.prototype.slice.call((root || document).querySelectorAll(sel)); }

  function finite(x) { return typeof x === "number" && isFinite(x); }

  function num(x, digits) {
    return finite(x) ? x.toFixed(digits === undefined ? 2 : digits) : "–";
  }

  function pad2(n) { return (n < 10 ? "0" : "") + n; }

  /** A plant time [s]: a clock time for wall-clock plants, else h:mm:ss since the start. */
  function fmtTime(t, short) {
    if (!finite(t)) return "–";
    if (t > EPOCH) {
      var d = new Date(t * 1000);
      var hms = pad2(d.getHours()) + ":" + pad2(d.getMinutes()) + (short ? "" : ":" + pad2(d.getSeconds()));
      if (short) return hms;
      return d.getFullYear() + "-" + pad2(d.getMonth() + 1) + "-" + pad2(d.getDate()) + " " + hms;
    }
    var s = Math.max(0, Math.round(t));
    var h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = s % 60;
    return short ? h + ":" + pad2(m) : h + ":" + pad2(m) + ":" + pad2(sec);
  }

  function fmtSize(v) {
    if (!finite(v.strength)) return "–";
    var s = num(v.strength);
    if (finite(v.strength_low) && finite(v.strength_high)) {
      s += " [" + num(v.strength_low) + "–" + num(v.strength_high) + "]";
    }
    return s;
  }

  function fmtDuration(s) {
    if (!finite(s)) return "–";
    if (s < 90) return Math.round(s) + " s";
    if (s < 5400) return Math.round(s / 60) + " min";
    return (s / 3600).toFixed(1) + " h";
  }

  function isFault(label) { return label && label !== "fault-free"; }

  function api(method, url, body) {
    var init = { method: method, headers: { Accept: "application/json" } };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    return fetch(url, init).then(function (r) {
      return r.text().then(function (text) {
        var data = null;
        try { data = text ? JSON.parse(text) : null; } catch (e) { data = null; }
        if (!r.ok) {
          throw new Error((data && data.error) || r.status + " " + r.statusText);
        }
        return data;
      });
    });
  }

  function operator() {
    var input = $("[data-testid=operator]");
    var name = input ? input.value.trim() : "";
    return name || null;
  }

  function setupOperator() {
    var input = $("[data-testid=operator]");
    if (!input) return;
    try { input.value = localStorage.getItem("nnfdi.operator") || ""; } catch (e) { /* none */ }
    input.addEventListener("change", function () {
      try { localStorage.setItem("nnfdi.operator", input.value.trim()); } catch (e) { /* none */ }
    });
  }

  // ---------------------------------------------------------------- live status

  var plantT = null;

  var lastEventAt = null;
  var STALE_S = 10; // no new cycle for this long: the page says its data are old

  function setLive(state, text) {
    var dot = $(".live-dot");
    if (!dot) return;
    dot.setAttribute("data-live", state);
    $(".live-text").textContent = text || (state === "live" ? "live" : state === "lost"
      ? "connection lost" : "connecting");
    document.body.classList.toggle("stale", state === "lost");
  }

  function watchStaleness() {
    setInterval(function () {
      var dot = $(".live-dot");
      if (!dot || lastEventAt === null || dot.getAttribute("data-live") === "lost") return;
      var idle = (Date.now() - lastEventAt) / 1000;
      if (idle > STALE_S) setLive("idle", "no new cycle for " + fmtDuration(idle));
      else if (dot.getAttribute("data-live") === "idle") setLive("live");
    }, 1000);
  }

  function setClock(data) {
    if (data.t !== undefined) plantT = data.t;
    var c = $("[data-field=cycle]");
    if (c) c.textContent = finite(data.cycle) ? String(data.cycle) : "–";
    var t = $("[data-field=plant-time]");
    if (t) t.textContent = fmtTime(data.t);
    var lag = $("[data-field=lag]");
    if (lag && data.late_cycles !== undefined) {
      var late = data.late_cycles || 0;
      var behind = data.behind_s || 0;
      lag.hidden = !(late > 0 || behind > 0);
      lag.textContent = (behind >= 1 ? "behind " + fmtDuration(behind) + " · " : "") + late + " late cycles";
      lag.classList.toggle("warn", behind >= 1);
    }
  }

  /** Server-sent events of `url`, event `name`, to `onData`; the browser reconnects. */
  function stream(url, name, onData) {
    if (!window.EventSource) return null;
    var source = new EventSource(url);
    source.onopen = function () { setLive("live"); };
    source.onerror = function () { setLive("lost"); }; // the browser retries by itself
    source.addEventListener(name, function (ev) {
      lastEventAt = Date.now();
      setLive("live");
      var data;
      try { data = JSON.parse(ev.data); } catch (e) { return; }
      onData(data);
    });
    window.addEventListener("beforeunload", function () { source.close(); });
    return source;
  }

  // ---------------------------------------------------------------- overview page

  function overviewPage() {
    var tbody = $("[data-testid=valve-table] tbody");
    var rows = {};

    function counts(data) {
      var box = $("[data-testid=state-counts]");
      box.textContent = "";
      STATES.forEach(function (s) {
        var n = (data.counts && data.counts[s]) || 0;
        box.appendChild(el("div", { cls: "count " + slug(s) + (n ? "" : " zero"),
          "data-testid": "count-" + slug(s).slice(6), "data-state": s, "data-count": n },
          el("span", { cls: "n", text: String(n) }), el("span", { cls: "label", text: s })));
      });
    }

    function makeRow(valve) {
      var href = "/valve/" + encodeURIComponent(valve);
      var tr = el("tr", { "data-testid": "valve-row", "data-valve": valve });
      tr.appendChild(el("td", { cls: "col-valve" },
        el("a", { cls: "valve-link", href: href, "data-testid": "valve-link", text: valve })));
      ["state", "fault", "p", "cf", "size", "detected", "unack"].forEach(function (k) {
        var numeric = ["p", "cf", "size", "detected", "unack"].indexOf(k) >= 0;
        tr.appendChild(el("td", { cls: numeric ? "num" : null, "data-cell": k,
          "data-testid": "valve-" + k }));
      });
      tr.addEventListener("click", function (ev) {
        if (ev.target.tagName !== "A") window.location.href = href;
      });
      tr.style.cursor = "pointer";
      return tr;
    }

    function fill(tr, v) {
      var key = JSON.stringify(v);
      if (tr._key === key) return; // unchanged since the last update
      tr._key = key;
      tr.className = slug(v.state);
      tr.setAttribute("data-state", v.state);
      var cell = function (k) { return $("[data-cell=" + k + "]", tr); };
      var st = cell("state");
      st.textContent = "";
      st.appendChild(el("span", { cls: "state-badge " + slug(v.state), text: v.state }));
      if (v.quality && v.quality !== "ok") st.appendChild(el("span", { cls: "detail", text: v.quality }));
      var fault = cell("fault");
      fault.textContent = "";
      if (isFault(v.most_probable)) {
        fault.appendChild(el("span", { cls: "fault-name", text: v.most_probable }));
        if (v.candidates && v.candidates.length > 1) {
          fault.appendChild(el("span", { cls: "detail", text: "candidates " + v.candidates.join(", ") }));
        }
      } else {
        // a decision suspended by the data quality names no fault and no fault-free valve
        fault.appendChild(el("span", { cls: "dim", text: v.decided === false ? "not decided" : (v.most_probable || "–") }));
      }
      var faulty = isFault(v.most_probable);
      cell("p").textContent = num(v.probability);
      cell("cf").textContent = num(v.confidence);
      cell("p").classList.toggle("dim", !faulty);
      cell("cf").classList.toggle("dim", !faulty);
      cell("size").textContent = fmtSize(v);
      cell("detected").textContent = fmtTime(v.detection_time);
      var unack = cell("unack");
      unack.textContent = "";
      var n = v.unacknowledged || 0;
      unack.appendChild(el("span", { cls: "alarm-count" + (n ? "" : " zero"), text: String(n) }));
    }

    var shown = -1;

    function render(data) {
      if (data.cycle < shown) return; // an answer older than what the page shows
      shown = data.cycle;
      setClock(data);
      counts(data);
      var valves = data.valves || [];
      var seen = {};
      valves.forEach(function (v) {
        var tr = rows[v.valve] || (rows[v.valve] = makeRow(v.valve));
        fill(tr, v);
        tbody.appendChild(tr); // (re)placed in the API's order, by severity
        seen[v.valve] = true;
      });
      Object.keys(rows).forEach(function (name) {
        if (!seen[name]) { rows[name].remove(); delete rows[name]; }
      });
      var bad = valves.length - ((data.counts && data.counts.normal) || 0);
      $("[data-testid=summary]").textContent = valves.length + " valves monitored · " +
        (bad ? bad + " need attention" : "all normal");
      $("[data-testid=no-valves]").hidden = valves.length > 0;
      document.body.setAttribute("data-cycle", data.cycle);
    }

    api("GET", "/api/overview").then(render).catch(function () { setLive("lost"); });
    stream("/api/stream", "overview", render);
  }

  // ---------------------------------------------------------------- charts

  function niceStep(span, n) {
    var raw = span / Math.max(1, n);
    var mag = Math.pow(10, Math.floor(Math.log10(raw)));
    var f = raw / mag;
    return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * mag;
  }

  function fmtTick(y, step) {
    var digits = Math.max(0, Math.min(4, -Math.floor(Math.log10(step) + 1e-9)));
    var s = y.toFixed(digits);
    return s === "-0" || /^-0\.0*$/.test(s) ? s.slice(1) : s;
  }

  function timeStep(span) {
    var steps = [10, 30, 60, 120, 300, 600, 900, 1800, 3600, 7200];
    for (var i = 0; i < steps.length; i++) if (span / steps[i] <= 6) return steps[i];
    return 14400;
  }

  /** Points of (t, y) with y finite, min and max per pixel column beyond 2 points a pixel. */
  function decimate(t, y, x, width) {
    var out = [], seg = [];
    var n = t.length;
    var bucket = n > width * 2 ? (t[n - 1] - t[0]) / width : 0;
    var lo = null, hi = null, start = null;
    function flush() {
      if (lo === null) return;
      if (lo[0] <= hi[0]) { seg.push(lo); if (hi !== lo) seg.push(hi); } else { seg.push(hi); seg.push(lo); }
      lo = hi = null;
    }
    for (var i = 0; i < n; i++) {
      var v = y[i];
      if (!finite(v) || !finite(t[i])) { flush(); if (seg.length) out.push(seg); seg = []; start = null; continue; }
      if (!bucket) { seg.push([t[i], v]); continue; }
      if (start === null || t[i] - start >= bucket) { flush(); start = t[i]; }
      if (lo === null || v < lo[1]) lo = [t[i], v];
      if (hi === null || v > hi[1]) hi = [t[i], v];
    }
    flush();
    if (seg.length) out.push(seg);
    return out;
  }

  /** Draw a time chart into `box`: spec {t0, t1, series, band, hlines, spans, vlines, yMin, yMax}. */
  function drawChart(box, spec) {
    var W = box.clientWidth || 600, H = box.clientHeight || 190;
    var m = { l: 52, r: 12, t: 20, b: 22 };
    var pw = Math.max(10, W - m.l - m.r), ph = Math.max(10, H - m.t - m.b);
    var t0 = spec.t0, t1 = spec.t1;
    box.textContent = "";
    var hasData = spec.series.some(function (s) { return s.y.some(finite); });
    if (!finite(t0) || !finite(t1) || !hasData) {
      box.appendChild(el("div", { cls: "no-data", text: spec.empty || "no data yet" }));
      return;
    }
    if (t1 <= t0) t1 = t0 + 1;
    var lo = Infinity, hi = -Infinity;
    function take(v) { if (finite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } }
    spec.series.forEach(function (s) { s.y.forEach(take); });
    if (spec.band) { spec.band.lo.forEach(take); spec.band.hi.forEach(take); }
    (spec.hlines || []).forEach(function (h) { take(h.y); });
    if (spec.symmetric) { var a = Math.max(Math.abs(lo), Math.abs(hi)); lo = -a; hi = a; }
    if (finite(spec.yMin)) lo = spec.yMin;
    if (finite(spec.yMax)) hi = spec.yMax;
    if (!(hi > lo)) { var c = finite(lo) ? lo : 0; lo = c - 1; hi = c + 1; }
    if (!finite(spec.yMin) || !finite(spec.yMax)) {
      var padY = (hi - lo) * 0.08;
      if (!finite(spec.yMin)) lo -= padY;
      if (!finite(spec.yMax)) hi += padY;
    }
    var X = function (t) { return m.l + (t - t0) / (t1 - t0) * pw; };
    var Y = function (v) { return m.t + (1 - (v - lo) / (hi - lo)) * ph; };
    var root = svg("svg", { viewBox: "0 0 " + W + " " + H, preserveAspectRatio: "none",
      role: "img", "aria-label": spec.title || "chart" });
    var clipId = "clip" + Math.random().toString(36).slice(2);
    var defs = svg("defs");
    var clip = svg("clipPath", { id: clipId });
    clip.appendChild(svg("rect", { x: m.l, y: m.t, width: pw, height: ph }));
    defs.appendChild(clip);
    root.appendChild(defs);

    // data-problem spans
    (spec.spans || []).forEach(function (sp) {
      var a = Math.max(X(sp[0]), m.l), b = Math.min(X(sp[1]), m.l + pw);
      if (b > a) root.appendChild(svg("rect", { x: a, y: m.t, width: Math.max(1, b - a), height: ph,
        fill: "#dcebf7", opacity: 0.8, "data-span": "data problem" }));
    });

    // grid and axes
    var grid = svg("g", { class: "grid" });
    var axis = svg("g", { class: "axis" });
    var ystep = niceStep(hi - lo, 4);
    for (var v = Math.ceil(lo / ystep) * ystep; v <= hi + ystep * 1e-6; v += ystep) {
      var yy = Y(v);
      grid.appendChild(svg("line", { x1: m.l, x2: m.l + pw, y1: yy, y2: yy }));
      var label = svg("text", { x: m.l - 6, y: yy + 4, "text-anchor": "end" });
      label.textContent = fmtTick(v, ystep);
      axis.appendChild(label);
    }
    var tstep = timeStep(t1 - t0);
    for (var tt = Math.ceil(t0 / tstep) * tstep; tt <= t1; tt += tstep) {
      var xx = X(tt);
      grid.appendChild(svg("line", { x1: xx, x2: xx, y1: m.t, y2: m.t + ph }));
      var tl = svg("text", { x: xx, y: H - 6, "text-anchor": "middle" });
      tl.textContent = fmtTime(tt, true);
      axis.appendChild(tl);
    }
    axis.appendChild(svg("path", { d: "M" + m.l + " " + m.t + "V" + (m.t + ph) + "H" + (m.l + pw),
      fill: "none" }));
    root.appendChild(grid);

    var plot = svg("g", { "clip-path": "url(#" + clipId + ")" });
    // interval band
    if (spec.band) {
      var b = spec.band, segs = [], cur = [];
      for (var i = 0; i < b.t.length; i++) {
        if (finite(b.lo[i]) && finite(b.hi[i])) cur.push(i);
        else if (cur.length) { segs.push(cur); cur = []; }
      }
      if (cur.length) segs.push(cur);
      segs.forEach(function (s) {
        var d = "";
        s.forEach(function (k, j) { d += (j ? "L" : "M") + X(b.t[k]).toFixed(1) + " " + Y(b.hi[k]).toFixed(1); });
        for (var j = s.length - 1; j >= 0; j--) d += "L" + X(b.t[s[j]]).toFixed(1) + " " + Y(b.lo[s[j]]).toFixed(1);
        plot.appendChild(svg("path", { d: d + "Z", fill: b.color, stroke: "none", "data-band": b.label || "" }));
      });
    }
    // horizontal reference lines (thresholds)
    (spec.hlines || []).forEach(function (h) {
      if (!finite(h.y)) return;
      plot.appendChild(svg("line", { x1: m.l, x2: m.l + pw, y1: Y(h.y), y2: Y(h.y), stroke: h.color,
        "stroke-width": 1.2, "stroke-dasharray": h.dash || "5 4", "data-hline": h.kind || "" }));
    });
    // series
    spec.series.forEach(function (s) {
      decimate(s.t, s.y, X, pw).forEach(function (seg) {
        var d = "";
        seg.forEach(function (p, j) { d += (j ? "L" : "M") + X(p[0]).toFixed(1) + " " + Y(p[1]).toFixed(1); });
        if (seg.length === 1) d += "h1";
        plot.appendChild(svg("path", { d: d, fill: "none", stroke: s.color, "stroke-width": s.width || 1.3,
          "stroke-dasharray": s.dash || null, "stroke-linejoin": "round", "data-series": s.label }));
      });
    });
    root.appendChild(plot);
    // vertical markers (detection); a label that would run into an earlier one goes a line
    // lower (a fault injected at 300 s and detected at 302 s)
    var labelEnds = [];
    (spec.vlines || []).filter(function (vl) {
      return finite(vl.t) && vl.t >= t0 && vl.t <= t1;
    }).sort(function (a, b) { return a.t - b.t; }).forEach(function (vl) {
      var x = X(vl.t);
      root.appendChild(svg("line", { x1: x, x2: x, y1: m.t, y2: m.t + ph, stroke: vl.color,
        "stroke-width": 1.2, "stroke-dasharray": "2 3" }));
      var line = 0;
      while (line < labelEnds.length && labelEnds[line] > x) line++;
      labelEnds[line] = x + 8 + 6.5 * vl.label.length; // about 6.5 px a character at 11 px
      var txt = svg("text", { x: x + 4, y: m.t + 11 + 14 * line, fill: vl.color });
      txt.textContent = vl.label;
      txt.setAttribute("style", "fill:" + vl.color);
      root.appendChild(txt);
    });
    root.appendChild(axis);
    // legend
    var legend = svg("g", { class: "legend" });
    var lx = m.l;
    spec.series.concat(spec.legendExtra || []).forEach(function (s) {
      if (!s.label) return;
      legend.appendChild(svg("line", { x1: lx, x2: lx + 16, y1: 9, y2: 9, stroke: s.color,
        "stroke-width": s.swatchWidth || 2.2, "stroke-dasharray": s.dash || null }));
      var t = svg("text", { x: lx + 20, y: 13 });
      t.textContent = s.label;
      legend.appendChild(t);
      lx += 28 + s.label.length * 6.4;
    });
    root.appendChild(legend);
    box.appendChild(root);
  }

  // ---------------------------------------------------------------- valve page

  var ALARM_ORDER = { UNACKNOWLEDGED: 0, RTN_UNACK: 1, ACKNOWLEDGED: 2, SHELVED: 3, OUT_OF_SERVICE: 4, NORMAL: 5 };

  function valvePage() {
    var parts = window.location.pathname.split("/");
    var valve = decodeURIComponent(parts[parts.length - 1]);
    var base = "/api/valve/" + encodeURIComponent(valve);
    var hist = null;
    var detail = null;
    var alarmRows = {};
    var drawTimer = null;
    var lastDraw = 0;
    var actedAt = -1; // cycle of the last alarm action: older states do not overwrite its result

    document.title = valve + " · nnfdi";
    $("[data-testid=valve-name]").textContent = valve;
    $("[data-field=valve-crumb]").textContent = valve;
    $("[data-testid=valve-events-link]").href = "/events?valve=" + encodeURIComponent(valve);

    function facts(d) {
      var badge = $("[data-testid=valve-state]");
      badge.className = "state-badge " + slug(d.state);
      badge.textContent = d.state;
      badge.setAttribute("data-state", d.state);
      document.body.setAttribute("data-state", d.state);
      $("[data-testid=fact-fault]").textContent = isFault(d.most_probable) ? d.most_probable
        : (d.decided === false ? "not decided (data quality)" : "none");
      $("[data-testid=fact-p]").textContent = num(d.probability);
      $("[data-testid=fact-cf]").textContent = num(d.confidence);
      var size = $("[data-testid=fact-size]");
      size.textContent = num(d.strength);
      if (finite(d.strength_low) && finite(d.strength_high)) {
        size.appendChild(el("span", { cls: "fact-sub", text: "[" + num(d.strength_low) + "–" + num(d.strength_high) + "]" }));
      }
      $("[data-testid=fact-growth]").textContent = finite(d.growth_per_hour)
        ? (d.growth_per_hour >= 0 ? "+" : "") + num(d.growth_per_hour, 3) + " /h" : "–";
      $("[data-testid=fact-detected]").textContent = fmtTime(d.detection_time);
      $("[data-testid=rearm]").hidden = !finite(d.detection_time);
      var cands = $("[data-testid=fact-candidates]");
      cands.textContent = d.candidates && d.candidates.length ? d.candidates.join(", ") : "–";
      cands.className = "fact-value small";
      var q = $("[data-testid=fact-quality]");
      q.textContent = d.quality || "–";
      q.className = "fact-value small";
      q.title = d.quality || "";
    }

    function act(alarm, what, body) {
      var err = $("[data-testid=action-error]");
      err.hidden = true;
      var url = base + "/alarms/" + encodeURIComponent(alarm) + "/" + what;
      return api("POST", url, body).then(function (res) {
        actedAt = res.cycle;
        alarms(res.alarms);
        return refresh();
      }).catch(function (e) {
        err.textContent = what + " " + alarm + ": " + e.message;
        err.hidden = false;
      });
    }

    function makeAlarmRow(name) {
      var tr = el("tr", { "data-testid": "alarm-row", "data-alarm": name });
      var what = /^f\d+$/.test(name) ? "fault " + name + " isolated" : "fault detected (detection alarm)";
      tr.appendChild(el("td", { "data-testid": "alarm-name" }, el("b", { text: name }),
        el("span", { cls: "detail", text: what })));
      tr.appendChild(el("td", {}, el("span", { cls: "alarm-state", "data-testid": "alarm-state" })));
      tr.appendChild(el("td", { "data-testid": "alarm-active" }));
      tr.appendChild(el("td", { cls: "num", "data-testid": "alarm-since" }));
      tr.appendChild(el("td", { cls: "num", "data-testid": "alarm-until" }));
      var ack = el("button", { type: "button", cls: "btn", "data-testid": "ack-button", text: "Acknowledge" });
      var shelve = el("button", { type: "button", cls: "btn btn-quiet", "data-testid": "shelve-button", text: "Shelve…" });
      var unshelve = el("button", { type: "button", cls: "btn btn-quiet", "data-testid": "unshelve-button", text: "Unshelve" });
      var duration = el("select", { "data-testid": "shelve-duration", "aria-label": "Shelve for" },
        el("option", { value: "900", text: "15 min" }), el("option", { value: "3600", text: "1 h", selected: true }),
        el("option", { value: "28800", text: "8 h" }), el("option", { value: "", text: "until unshelved" }));
      var reason = el("input", { type: "text", placeholder: "reason", "data-testid": "shelve-reason", "aria-label": "Reason" });
      var confirm = el("button", { type: "button", cls: "btn", "data-testid": "shelve-confirm", text: "Shelve" });
      var cancel = el("button", { type: "button", cls: "btn btn-quiet", text: "Cancel" });
      var form = el("div", { cls: "shelve-form" }, el("span", { cls: "form-label", text: "Shelve " + name + " for" }),
        duration, reason, confirm, cancel);
      tr.appendChild(el("td", { cls: "actions-col" }, el("div", { cls: "actions" }, ack, shelve, unshelve)));
      // the shelve form opens in a row of its own under the alarm
      tr._formRow = el("tr", { cls: "shelve-row", "data-testid": "shelve-form", "data-alarm": name, hidden: true },
        el("td", { colspan: "6" }, form));
      ack.addEventListener("click", function () {
        ack.disabled = true;
        act(name, "acknowledge", { user: operator() }).then(function () { ack.disabled = false; });
      });
      shelve.addEventListener("click", function () {
        tr._formRow.hidden = !tr._formRow.hidden;
        if (!tr._formRow.hidden) reason.focus();
      });
      cancel.addEventListener("click", function () { tr._formRow.hidden = true; });
      confirm.addEventListener("click", function () {
        var d = duration.value ? Number(duration.value) : null;
        confirm.disabled = true;
        act(name, "shelve", { duration_s: d, user: operator(), reason: reason.value.trim() || null })
          .then(function () { confirm.disabled = false; tr._formRow.hidden = true; reason.value = ""; });
      });
      unshelve.addEventListener("click", function () {
        unshelve.disabled = true;
        act(name, "unshelve", { user: operator() }).then(function () { unshelve.disabled = false; });
      });
      return tr;
    }

    function alarms(list) {
      list = (list || []).slice().sort(function (a, b) {
        var rank = function (x) { return x.state in ALARM_ORDER ? ALARM_ORDER[x.state] : 9; };
        var d = rank(a) - rank(b);
        if (d) return d;
        var fa = /^f\d+$/.test(a.alarm), fb = /^f\d+$/.test(b.alarm);
        if (fa !== fb) return fa ? 1 : -1; // the detection alarm first
        return fa ? Number(a.alarm.slice(1)) - Number(b.alarm.slice(1)) : (a.alarm < b.alarm ? -1 : 1);
      });
      var tbody = $("[data-testid=alarm-table] tbody");
      var seen = {};
      var unack = 0;
      // a row is moved only when it is out of place: moving a node blurs what it holds, and
      // the rows are updated at every cycle while an operator may be typing a reason in one
      var cursor = tbody.firstChild;
      function place(node) {
        if (node === cursor) cursor = node.nextSibling;
        else tbody.insertBefore(node, cursor);
      }
      list.forEach(function (a) {
        var tr = alarmRows[a.alarm] || (alarmRows[a.alarm] = makeAlarmRow(a.alarm));
        seen[a.alarm] = true;
        tr.className = "alarm-" + a.state;
        tr.setAttribute("data-state", a.state);
        var st = $("[data-testid=alarm-state]", tr);
        st.textContent = a.state.replace(/_/g, " ");
        st.className = "alarm-state " + a.state;
        $("[data-testid=alarm-active]", tr).textContent = a.active ? "active" : "clear";
        $("[data-testid=alarm-since]", tr).textContent = fmtTime(a.since);
        $("[data-testid=alarm-until]", tr).textContent = a.state === "SHELVED"
          ? (finite(a.until_t) ? fmtTime(a.until_t) : "unshelved by hand") : "";
        var ackable = a.state === "UNACKNOWLEDGED" || a.state === "RTN_UNACK";
        if (ackable) unack++;
        $("[data-testid=ack-button]", tr).hidden = !ackable;
        $("[data-testid=shelve-button]", tr).hidden = a.state === "SHELVED" || a.state === "OUT_OF_SERVICE";
        $("[data-testid=unshelve-button]", tr).hidden = a.state !== "SHELVED";
        place(tr);
        place(tr._formRow);
      });
      Object.keys(alarmRows).forEach(function (k) {
        if (!seen[k]) { alarmRows[k]._formRow.remove(); alarmRows[k].remove(); delete alarmRows[k]; }
      });
      $("[data-testid=no-alarms]").hidden = list.length > 0;
      $("[data-testid=alarm-table]").hidden = list.length === 0;
      var pill = $("[data-testid=unack-count]");
      pill.hidden = unack === 0;
      pill.textContent = unack + " unacknowledged";
    }

    function merge(d) {
      var h = d.history;
      if (!hist) { hist = h; return; }
      var last = hist.t.length ? hist.t[hist.t.length - 1] : -Infinity;
      var keep = [];
      for (var i = 0; i < h.t.length; i++) if (h.t[i] > last) keep.push(i);
      if (!keep.length) return;
      var n = hist.t.length;
      Object.keys(h).forEach(function (k) {
        if (k === "probabilities") return;
        if (!hist[k]) hist[k] = new Array(n).fill(null);
        keep.forEach(function (i) { hist[k].push(h[k][i]); });
      });
      var probs = h.probabilities || {};
      hist.probabilities = hist.probabilities || {};
      Object.keys(probs).forEach(function (lab) {
        if (!hist.probabilities[lab]) hist.probabilities[lab] = new Array(n).fill(null);
      });
      Object.keys(hist.probabilities).forEach(function (lab) {
        var src = probs[lab];
        keep.forEach(function (i) { hist.probabilities[lab].push(src ? src[i] : null); });
      });
      // keep the last hour
      var tEnd = hist.t[hist.t.length - 1];
      var cut = 0;
      while (cut < hist.t.length && hist.t[cut] <= tEnd - HISTORY_S) cut++;
      if (cut > 0) {
        Object.keys(hist).forEach(function (k) {
          if (k === "probabilities") {
            Object.keys(hist.probabilities).forEach(function (lab) { hist.probabilities[lab].splice(0, cut); });
          } else hist[k].splice(0, cut);
        });
      }
    }

    function spans(h) {
      var out = [], start = null;
      for (var i = 0; i < h.t.length; i++) {
        var bad = h.quality && h.quality[i] && h.quality[i] !== "ok";
        if (bad && start === null) start = h.t[i];
        if (!bad && start !== null) { out.push([start, h.t[i]]); start = null; }
      }
      if (start !== null) out.push([start, h.t[h.t.length - 1]]);
      return out;
    }

    function draw() {
      lastDraw = Date.now();
      drawTimer = null;
      if (!hist || !detail) return;
      var h = hist, t = h.t;
      var t1 = t.length ? t[t.length - 1] : null;
      var t0 = t.length ? Math.max(t[0], t1 - HISTORY_S) : null;
      var thr = detail.thresholds || {};
      var det = finite(detail.detection_time) ? [{ t: detail.detection_time, label: "detected", color: "#b35c00" }] : [];
      (detail.scenario || []).forEach(function (f) { // the demo's simulated faults
        det.push({ t: f.onset_s, label: f.fault + " injected", color: "#7a8591" });
      });
      var sp = spans(h);
      var common = { t0: t0, t1: t1, spans: sp, vlines: det };
      var measured = "#1c232b", model = "#8dbbe3", resid = "#1d5f9a";
      function spec(extra) { return Object.assign({}, common, extra); }
      var boxes = {};
      $$("[data-chart]").forEach(function (f) { boxes[f.getAttribute("data-chart")] = $(".plot", f); });
      // the model's estimate wide and light under the measurement, so both show where they part
      drawChart(boxes.X, spec({ title: "X", series: [
        { label: "X̂ model", t: t, y: h.X_hat || [], color: model, width: 3 },
        { label: "X measured", t: t, y: h.X || [], color: measured, width: 1.1 }] }));
      drawChart(boxes.F, spec({ title: "F", series: [
        { label: "F̂ model", t: t, y: h.F_hat || [], color: model, width: 3 },
        { label: "F measured", t: t, y: h.F || [], color: measured, width: 1.1 }] }));
      [["rX", "r_X", "X"], ["rF", "r_F", "F"]].forEach(function (r) {
        var s = thr[r[2]];
        drawChart(boxes[r[0]], spec({ title: r[1], symmetric: true, series: [
          { label: r[1].replace("_", " "), t: t, y: h[r[1]] || [], color: resid, width: 1.2 }],
          hlines: finite(s) ? [{ y: s, color: "#c62828", kind: "threshold" }, { y: -s, color: "#c62828", kind: "threshold" }] : [],
          legendExtra: finite(s) ? [{ label: "±S = " + fmtTick(s, s / 100), color: "#c62828", dash: "5 4", swatchWidth: 1.4 }] : [] }));
      });
      var probs = h.probabilities || {};
      var labels = Object.keys(probs).sort(function (a, b) {
        if (a === "fault-free" || b === "fault-free") return a === "fault-free" ? -1 : 1;
        var na = parseInt(a.replace(/\D/g, ""), 10), nb = parseInt(b.replace(/\D/g, ""), 10);
        return (na - nb) || (a < b ? -1 : 1);
      });
      var pseries = labels.map(function (lab) {
        var k = (detail.labels || []).indexOf(lab);
        var color = lab === "fault-free" ? "#7fae86" : PALETTE[(k >= 0 ? k : labels.indexOf(lab)) % PALETTE.length];
        return { label: "P " + lab, t: t, y: probs[lab], color: color, width: 1.6 };
      });
      pseries.push({ label: "CF", t: t, y: h.confidence || [], color: "#37414b", width: 1.3, dash: "4 3" });
      drawChart(boxes.P, spec({ title: "P and CF", yMin: 0, yMax: 1, series: pseries,
        empty: "no candidate yet: no fault detected in the last hour" }));
      drawChart(boxes.S, spec({ title: "size", yMin: 0, series: [
        { label: "estimated size", t: t, y: h.strength || [], color: "#263340", width: 1.6 }],
      band: { t: t, lo: h.strength_low || [], hi: h.strength_high || [], color: "rgba(47,111,173,0.22)", label: "interval" },
      legendExtra: [{ label: "interval", color: "rgba(47,111,173,0.45)", swatchWidth: 8 }],
      empty: "no size estimate: no fault isolated in the last hour" }));
      document.body.setAttribute("data-drawn", String(t.length));
    }

    function scheduleDraw() {
      if (drawTimer) return;
      var wait = Math.max(0, 500 - (Date.now() - lastDraw));
      drawTimer = setTimeout(function () { window.requestAnimationFrame(draw); }, wait);
    }

    function update(d) {
      detail = d;
      setClock(d);
      facts(d);
      if (!(d.cycle <= actedAt)) alarms(d.alarms); // a state sent before the action's answer
      merge(d);
      var demo = $("[data-testid=demo-panel]");
      if (d.demo && demo.hidden) {
        demo.hidden = false;
        var sel = $("[data-testid=inject-fault]");
        (d.labels || []).forEach(function (lab) { sel.appendChild(el("option", { value: lab, text: lab })); });
      }
      scenario(d.scenario);
      document.body.setAttribute("data-cycle", d.cycle);
      scheduleDraw();
    }

    function scenario(list) {
      var box = $("[data-testid=demo-scenario]");
      if (!box) return;
      var text = (list || []).map(function (f) {
        return f.fault + " of size " + num(f.strength) + " from " + fmtTime(f.onset_s) +
          (f.ramp_s ? " (a ramp of " + fmtDuration(f.ramp_s) + ")" : " (abrupt)");
      }).join("; ");
      box.textContent = text ? "Faults in this simulated valve: " + text + "." : "No fault simulated in this valve.";
    }

    function refresh() {
      return api("GET", base + "?seconds=60").then(function (d) {
        detail = d;
        facts(d);
        alarms(d.alarms); // asked for after the action's answer
        scenario(d.scenario);
        merge(d);
        scheduleDraw();
      });
    }

    $("[data-testid=rearm-button]").addEventListener("click", function () {
      var button = $("[data-testid=rearm-button]");
      var err = $("[data-testid=action-error]");
      err.hidden = true;
      button.disabled = true;
      api("POST", base + "/rearm", { user: operator() }).then(function (res) {
        actedAt = res.cycle;
        alarms(res.alarms);
        return refresh();
      }).catch(function (e) {
        err.textContent = "re-arm: " + e.message;
        err.hidden = false;
      }).then(function () { button.disabled = false; });
    });

    $("[data-testid=inject-form]").addEventListener("submit", function (ev) {
      ev.preventDefault();
      var out = $("[data-testid=inject-result]");
      var body = { valve: valve, fault: $("[data-testid=inject-fault]").value,
        strength: Number($("[data-testid=inject-strength]").value) };
      api("POST", "/api/demo/inject", body).then(function () {
        out.textContent = body.fault + " of size " + body.strength + " injected at " + fmtTime(plantT);
      }).catch(function (e) { out.textContent = e.message; });
    });

    window.addEventListener("resize", function () { scheduleDraw(); });
    api("GET", base + "?seconds=" + HISTORY_S).then(function (d) {
      update(d);
      stream("/api/stream?valve=" + encodeURIComponent(valve), "valve", update);
    }).catch(function (e) {
      setLive("lost");
      var err = $("[data-testid=action-error]");
      err.textContent = e.message;
      err.hidden = false;
    });
  }

  // ---------------------------------------------------------------- event log page

  /** Seconds of a time typed by the operator: plant seconds, h:mm[:ss], or a date and time. */
  function parseTime(text) {
    text = (text || "").trim();
    if (!text) return null;
    if (/^[-+]?\d+(\.\d*)?$/.test(text)) return Number(text);
    var hms = /^(\d+):(\d{1,2})(?::(\d{1,2}(?:\.\d*)?))?$/.exec(text);
    if (hms) return Number(hms[1]) * 3600 + Number(hms[2]) * 60 + Number(hms[3] || 0);
    var ms = Date.parse(text.replace(" ", "T"));
    if (isFinite(ms)) return ms / 1000;
    throw new Error("not a time: " + text);
  }

  function eventsPage() {
    var form = $("[data-testid=event-filters]");
    var tbody = $("[data-testid=event-table] tbody");
    var filled = false;
    var pending = false;
    var lastLoad = 0;
    var lastCycle = null;
    var seq = 0; // only the answer of the latest request fills the table
    var params = new URLSearchParams(window.location.search);
    ["valve", "kind", "alarm", "since", "until", "limit"].forEach(function (k) {
      var input = form.elements[k];
      if (!params.has(k) || !input) return;
      var v = params.get(k);
      if (input.tagName === "SELECT" && !$("option[value='" + CSS.escape(v) + "']", input)) {
        input.appendChild(el("option", { value: v, text: v })); // before the list is loaded
      }
      input.value = v;
    });

    function options(select, values) {
      var current = params.get(select.name) || select.value;
      values.forEach(function (v) {
        if (!$("option[value='" + CSS.escape(v) + "']", select)) select.appendChild(el("option", { value: v, text: v }));
      });
      select.value = current || "";
    }

    function query() {
      var q = new URLSearchParams();
      ["valve", "kind", "alarm"].forEach(function (k) {
        var v = form.elements[k].value.trim();
        if (v) q.set(k, v);
      });
      ["since", "until"].forEach(function (k) {
        var v = parseTime(form.elements[k].value);
        if (v !== null) q.set(k, String(v));
      });
      q.set("limit", form.elements.limit.value);
      return q;
    }

    function row(e) {
      var tr = el("tr", { "data-testid": "event-row", "data-kind": e.kind, "data-valve": e.valve, "data-alarm": e.alarm });
      tr.appendChild(el("td", { cls: "num", text: fmtTime(e.t) }));
      tr.appendChild(el("td", {}, el("a", { href: "/valve/" + encodeURIComponent(e.valve), text: e.valve })));
      tr.appendChild(el("td", { text: e.alarm }));
      tr.appendChild(el("td", {}, el("span", { cls: "kind kind-" + e.kind, text: e.kind })));
      tr.appendChild(el("td", { cls: "transition", text: e.state_from === e.state_to ? e.state_to : e.state_from + " → " + e.state_to }));
      tr.appendChild(el("td", { cls: "num", text: num(e.probability) }));
      tr.appendChild(el("td", { cls: "num", text: num(e.confidence) }));
      tr.appendChild(el("td", { cls: "num", text: fmtSize(e) }));
      tr.appendChild(el("td", { text: e.user || "" }));
      var msg = e.message || "";
      if (e.comment) msg += (msg ? " — " : "") + e.comment;
      tr.appendChild(el("td", { cls: "msg", text: msg }));
      return tr;
    }

    function load() {
      var err = $("[data-testid=filter-error]");
      var q;
      try { q = query(); } catch (e) { err.textContent = e.message; err.hidden = false; return Promise.resolve(); }
      err.hidden = true;
      lastLoad = Date.now();
      var mine = ++seq;
      return api("GET", "/api/events?" + q.toString()).then(function (data) {
        if (mine !== seq) return; // a later request (other filters) is on its way
        if (!filled) {
          options(form.elements.valve, data.valves || []);
          options(form.elements.kind, data.kinds || []);
          filled = true;
        }
        tbody.textContent = "";
        data.events.forEach(function (e) { tbody.appendChild(row(e)); });
        $("[data-testid=no-events]").hidden = data.events.length > 0;
        $("[data-testid=event-summary]").textContent = data.count + " events" +
          (data.count >= data.limit ? " (the newest " + data.limit + ")" : "") + ", newest first";
        document.body.setAttribute("data-loaded", String(lastLoad));
      }).catch(function (e) {
        if (mine === seq) { err.textContent = e.message; err.hidden = false; }
      });
    }

    form.addEventListener("submit", function (ev) {
      ev.preventDefault();
      var q;
      try { q = query(); } catch (e) { load(); return; }
      history.replaceState(null, "", "/events?" + q.toString());
      load();
    });
    $("[data-testid=filter-reset]").addEventListener("click", function () {
      form.reset();
      form.elements.valve.value = "";
      form.elements.kind.value = "";
      history.replaceState(null, "", "/events");
      load();
    });

    load();
    stream("/api/stream", "overview", function (data) {
      setClock(data);
      if (!form.elements.live.checked || form.elements.until.value.trim()) return;
      if (data.cycle === lastCycle || pending) return;
      lastCycle = data.cycle;
      var wait = Math.max(0, 2000 - (Date.now() - lastLoad));
      pending = true;
      setTimeout(function () { load().then(function () { pending = false; }); }, wait);
    });
  }

  // ---------------------------------------------------------------- start

  document.addEventListener("DOMContentLoaded", function () {
    setupOperator();
    watchStaleness();
    var page = document.body.getAttribute("data-page");
    if (page === "overview") overviewPage();
    else if (page === "valve") valvePage();
    else if (page === "events") eventsPage();
  });
})();

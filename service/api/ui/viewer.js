/* gnPN route viewer: plain JavaScript, no library, no build step.
 *
 * The page calls POST /allocate like any client (relative URLs, same origin). Client data (ids,
 * details) is only ever written with textContent or as SVG text nodes, never as HTML.
 * The drawing is built in one pass: one <path> per route (with data-robot-id), one per route for
 * its arrow heads, one for all tasks; hovering uses one listener and a grid index of the tasks.
 * A shipment's two stops are extra points after the tasks (view.tasks[numTasks..]): its pickup
 * a triangle, its delivery a square, linked by a dashed line with an arrow (pickup -> delivery).
 */
(function () {
  "use strict";

  var SVG_NS = "http://www.w3.org/2000/svg";
  var VIEW_WIDTH = 1000;
  var PADDING = 46;
  var PALETTE = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f",
  ];
  var HOVER_RADIUS_PX = 14;
  var STOP_KINDS = ["pickup", "delivery"];

  var $ = function (id) { return document.getElementById(id); };
  var els = {
    example: $("example"), upload: $("upload"), format: $("format"), request: $("request"),
    requestInfo: $("request-info"), timeLimit: $("time-limit"), weight: $("weight"),
    overrideInfo: $("override-info"), run: $("run"), status: $("status"), error: $("error"),
    apiKey: $("api-key"), model: $("model"), makespan: $("makespan"),
    summaryRest: $("summary-rest"), times: $("times"), svg: $("drawing"),
    wrap: $("drawing-wrap"), tooltip: $("tooltip"), emptyNote: $("empty-note"),
    routesBody: $("routes-body"), routesTable: $("routes-table"), routesCount: $("routes-count"),
    unassignedCard: $("unassigned-card"), unassignedBody: $("unassigned-body"),
    unassignedCount: $("unassigned-count"), legend: $("legend"),
    downloadJson: $("download-json"), downloadSvg: $("download-svg"),
    downloadPng: $("download-png"),
    gantt: $("gantt"), ganttWrap: $("gantt-wrap"), ganttTip: $("gantt-tooltip"),
  };

  // What is on screen: the request drawn, the answer (if any) and derived lookups.
  var view = null;
  var answerText = null;
  var overrides = { timeLimit: false, weight: false };
  var sort = { key: "index", dir: 1 };
  var previewTimer = 0;
  // /allocate's cap on time_limit_ms (the served spec states it); above it the page submits a
  // job and polls it, drawing the best makespan as it falls.
  var syncTimeLimitCap = 30000;
  var JOB_POLL_MS = 500;
  var job = null; // the job being followed: {id, headers, request, started, timer}
  var jobProgress = []; // best makespans seen while it ran (for the page's tests)

  // ---------------------------------------------------------------- small helpers

  function el(tag, className, text) {
    var node = document.createElement(tag);
    if (className) node.className = className;
    if (text !== undefined && text !== null) node.textContent = String(text);
    return node;
  }

  function svgEl(tag, attrs) {
    var node = document.createElementNS(SVG_NS, tag);
    for (var key in attrs) node.setAttribute(key, attrs[key]);
    return node;
  }

  function clear(node) { while (node.firstChild) node.removeChild(node.firstChild); }

  function isPoint(p) {
    return Array.isArray(p) && p.length === 2 && isFinite(p[0]) && isFinite(p[1]) &&
      typeof p[0] === "number" && typeof p[1] === "number";
  }

  function fmt(value, digits) {
    if (typeof value !== "number" || !isFinite(value)) return String(value);
    var d = digits === undefined ? 4 : digits;
    var abs = Math.abs(value);
    if (abs !== 0 && (abs >= 1e7 || abs < 1e-3)) return value.toExponential(3);
    return value.toFixed(abs >= 1e4 ? Math.min(d, 1) : d);
  }

  // What people read of a result: a few significant digits, no exponent in the everyday range
  // (the JSON answer, and each such element's data-value, keep every digit).
  function sig(value, digits) {
    if (typeof value !== "number" || !isFinite(value)) return String(value);
    if (value === 0) return "0";
    var d = digits === undefined ? 4 : digits;
    var abs = Math.abs(value);
    if (abs >= 1e9 || abs < 1e-6) return value.toExponential(d - 1);
    var decimals = Math.max(0, d - 1 - Math.floor(Math.log10(abs)));
    return String(Number(value.toFixed(decimals)));
  }

  // A duration given in ms, in µs below 0.001 ms (a skipped search takes well under a µs).
  function sigMs(ms) {
    if (typeof ms === "number" && ms !== 0 && Math.abs(ms) < 1e-3) return sig(ms * 1e3, 3) + " \u00b5s";
    return sig(ms, 3) + " ms";
  }

  function colourOf(index, count) {
    if (count <= PALETTE.length) return PALETTE[index];
    var hue = (index * 137.508) % 360;
    var light = 38 + (index % 3) * 8;
    return "hsl(" + hue.toFixed(1) + ", 68%, " + light + "%)";
  }

  function setState(state) { document.body.setAttribute("data-state", state); }

  function setStatus(text) { els.status.textContent = text; }

  function r2(v) { return Math.round(v * 100) / 100; }

  // ---------------------------------------------------------------- errors

  function hideError() {
    els.error.hidden = true;
    clear(els.error);
    els.request.classList.remove("invalid");
  }

  /** A problem+json body (or a client-side one of the same shape) in #error, with each
   * pointer as a button that selects the offending value in the textarea. */
  function showProblem(problem) {
    clear(els.error);
    var title = [problem.status, problem.title].filter(Boolean).join(" ");
    var head = el("p", "error-title", title || "Error");
    if (problem.code) {
      head.appendChild(document.createTextNode(" "));
      head.appendChild(el("span", "error-code", "(" + problem.code + ")"));
    }
    els.error.appendChild(head);
    if (problem.detail) els.error.appendChild(el("p", "error-detail", problem.detail));
    var errors = Array.isArray(problem.errors) ? problem.errors : [];
    if (errors.length) {
      var list = el("ul");
      errors.slice(0, 200).forEach(function (item) {
        var li = el("li");
        var pointer = typeof item.pointer === "string" ? item.pointer : "";
        var button = el("button", "pointer", pointer || "/");
        button.type = "button";
        button.title = "select it in the request";
        button.addEventListener("click", function () { selectPointer(pointer); });
        li.appendChild(button);
        li.appendChild(el("span", null, item.detail || ""));
        if (item.code) li.appendChild(el("span", "error-code", item.code));
        list.appendChild(li);
      });
      if (errors.length > 200) list.appendChild(el("li", null, "… and " + (errors.length - 200) + " more"));
      els.error.appendChild(list);
      els.request.classList.add("invalid");
    }
    els.error.hidden = false;
    // Show the first offending value in the textarea, then the message next to it.
    var first = errors.length && typeof errors[0].pointer === "string" ? errors[0].pointer : null;
    if (first) selectPointer(first);
    els.error.scrollIntoView({ block: "nearest" });
  }

  /** The [start, end) character range of the value at an RFC 6901 pointer in JSON text (the
   * deepest existing prefix of the pointer), or null when the text cannot be scanned. */
  function locatePointer(text, pointer) {
    var target = pointer === "" ? [] : pointer.split("/").slice(1).map(function (s) {
      return s.replace(/~1/g, "/").replace(/~0/g, "~");
    });
    var i = 0;
    var best = null;
    var n = text.length;
    function ws() { while (i < n && " \t\n\r".indexOf(text[i]) >= 0) i++; }
    function str() {
      i++;
      while (i < n && text[i] !== '"') { if (text[i] === "\\") i++; i++; }
      if (i >= n) throw new Error("eof");
      i++;
    }
    function value(depth, matches) {
      ws();
      if (i >= n) throw new Error("eof");
      var start = i;
      var c = text[i];
      if (c === "{" || c === "[") {
        var close = c === "{" ? "}" : "]";
        var index = 0;
        i++; ws();
        if (text[i] === close) { i++; }
        else {
          for (;;) {
            var key = String(index);
            if (c === "{") {
              ws();
              var ks = i;
              str();
              key = JSON.parse(text.slice(ks, i));
              ws();
              if (text[i] !== ":") throw new Error("colon");
              i++;
            }
            value(depth + 1, matches && depth < target.length && target[depth] === key);
            index++;
            ws();
            if (text[i] === ",") { i++; continue; }
            if (text[i] !== close) throw new Error("close");
            i++;
            break;
          }
        }
      } else if (c === '"') {
        str();
      } else {
        while (i < n && ",]} \t\n\r".indexOf(text[i]) < 0) i++;
        if (i === start) throw new Error("token");
      }
      if (matches && (best === null || depth > best.depth)) best = { start: start, end: i, depth: depth };
    }
    try { value(0, true); } catch (e) { /* malformed: keep the deepest match so far */ }
    return best;
  }

  function selectPointer(pointer) {
    var text = els.request.value;
    var found = locatePointer(text, pointer);
    if (!found) return;
    els.request.focus();
    els.request.setSelectionRange(found.start, found.end);
    var line = text.slice(0, found.start).split("\n").length - 1;
    var lineHeight = parseFloat(getComputedStyle(els.request).lineHeight) || 18;
    els.request.scrollTop = Math.max(0, line * lineHeight - els.request.clientHeight / 3);
  }

  // ---------------------------------------------------------------- request editing

  function parseRequest(text) {
    try { return { value: JSON.parse(text) }; } catch (e) { return { error: e.message }; }
  }

  /** Show the request's own time limit and weight in the controls (not overriding anything). */
  function syncControls(request) {
    overrides = { timeLimit: false, weight: false };
    var options = request && typeof request.options === "object" && request.options || {};
    var objective = request && typeof request.objective === "object" && request.objective || {};
    els.timeLimit.value = options.time_limit_ms !== undefined ? String(options.time_limit_ms) : "";
    els.timeLimit.placeholder = "0";
    els.weight.value = objective.makespan_weight !== undefined ? String(objective.makespan_weight) : "";
    els.weight.placeholder = "0.9";
    renderOverrideInfo();
  }

  function renderOverrideInfo() {
    els.timeLimit.classList.toggle("overridden", overrides.timeLimit);
    els.weight.classList.toggle("overridden", overrides.weight);
    var names = [];
    if (overrides.timeLimit) names.push("time_limit_ms");
    if (overrides.weight) names.push("makespan_weight");
    els.overrideInfo.textContent = names.length
      ? "Sent with " + names.join(" and ") + " from these controls (the text above is unchanged)."
      : "These two override the request only once you change them.";
  }

  function describeRequest(request) {
    if (!request || !Array.isArray(request.robots) || !Array.isArray(request.tasks)) return "";
    var bytes = new Blob([els.request.value]).size;
    return request.robots.length + " robots, " + request.tasks.length + " tasks, " +
      (bytes >= 1024 ? (bytes / 1024).toFixed(1) + " KiB" : bytes + " bytes");
  }

  function setRequestText(text) {
    els.request.value = text;
    var parsed = parseRequest(text);
    syncControls(parsed.value);
    hideError();
    preview();
  }

  function onRequestEdited() {
    clearTimeout(previewTimer);
    previewTimer = setTimeout(preview, 250);
  }

  /** Draw the request alone (no answer) while it is being edited. */
  function preview() {
    var parsed = parseRequest(els.request.value);
    if (parsed.error) {
      els.requestInfo.textContent = "not valid JSON yet: " + parsed.error;
      return;
    }
    els.requestInfo.textContent = describeRequest(parsed.value);
    showResult(parsed.value, null, null);
  }

  /** The body to send: the textarea's text as is, unless a control was changed. */
  function bodyToSend() {
    var text = els.request.value;
    if (!overrides.timeLimit && !overrides.weight) return { text: text };
    var parsed = parseRequest(text);
    if (parsed.error || !parsed.value || typeof parsed.value !== "object" || Array.isArray(parsed.value)) {
      return {
        problem: {
          title: "The request is not a JSON object", code: "client_invalid_json",
          detail: (parsed.error || "expected {...}") +
            " (the time-limit and weight controls can only be applied to a JSON object)",
        },
      };
    }
    var body = parsed.value;
    if (overrides.timeLimit && els.timeLimit.value !== "") {
      body.options = Object.assign({}, typeof body.options === "object" ? body.options : {});
      body.options.time_limit_ms = Number(els.timeLimit.value);
    }
    if (overrides.weight && els.weight.value !== "") {
      body.objective = Object.assign({}, typeof body.objective === "object" ? body.objective : {});
      body.objective.makespan_weight = Number(els.weight.value);
    }
    return { text: JSON.stringify(body) };
  }

  // ---------------------------------------------------------------- running

  function requestedTimeLimit(text) {
    var parsed = parseRequest(text);
    var options = parsed.value && typeof parsed.value === "object" && parsed.value.options;
    return options && typeof options.time_limit_ms === "number" ? options.time_limit_ms : 0;
  }

  function finishJob() {
    if (job && job.timer) clearTimeout(job.timer);
    job = null;
    els.run.textContent = "Run allocation";
    els.run.disabled = false;
  }

  /** A time limit above /allocate's cap: POST /jobs, then poll GET /jobs/{id}. */
  function runJob(body, headers) {
    setStatus("Submitting a job (time_limit_ms above the synchronous cap of " +
      syncTimeLimitCap + " ms)…");
    jobProgress = [];
    window.gnpnViewer.jobProgress = jobProgress;
    var started = performance.now();
    fetch("jobs", { method: "POST", headers: headers, body: body.text, cache: "no-store" })
      .then(function (response) {
        return response.json().then(function (data) { return { response: response, data: data }; });
      })
      .then(function (got) {
        if (!got.response.ok) {
          showProblem(got.data || { title: got.response.statusText, status: got.response.status });
          setStatus(got.response.status + " " + ((got.data && got.data.code) || ""));
          setState("error");
          els.run.disabled = false;
          return;
        }
        job = { id: got.data.id, headers: headers, request: JSON.parse(body.text), started: started };
        window.gnpnViewer.jobId = job.id;
        els.run.textContent = "Stop job";
        els.run.disabled = false;
        pollJob();
      })
      .catch(function (error) {
        showProblem({ title: "The service could not be reached", code: "network_error", detail: String(error) });
        setState("error");
        finishJob();
      });
  }

  function pollJob() {
    if (!job) return;
    var current = job;
    fetch("jobs/" + encodeURIComponent(current.id), { headers: current.headers, cache: "no-store" })
      .then(function (response) { return response.json(); })
      .then(function (data) {
        if (job !== current) return;
        var progress = data.progress || {};
        if (typeof progress.best_makespan === "number") jobProgress.push(progress.best_makespan);
        var best = typeof progress.best_makespan === "number" ? r2(progress.best_makespan) : "–";
        var line = "Job " + data.status + " · best makespan " + best + " · " +
          (progress.improvements || 0) + " improvements · " +
          ((progress.elapsed_ms || 0) / 1000).toFixed(1) + " s";
        if (data.status === "queued" || data.status === "running") {
          setStatus(line);
          current.timer = setTimeout(pollJob, JOB_POLL_MS);
          return;
        }
        if (data.result) {
          answerText = JSON.stringify(data.result);
          showResult(current.request, data.result, performance.now() - current.started);
          setStatus(line);
          setState("done");
        } else {
          showProblem(data.error || { title: "The job failed", code: data.status });
          setStatus(line);
          setState("error");
        }
        finishJob();
      })
      .catch(function (error) {
        showProblem({ title: "The service could not be reached", code: "network_error", detail: String(error) });
        setState("error");
        finishJob();
      });
  }

  function stopJob() {
    if (!job) return;
    els.run.disabled = true;
    setStatus("Stopping the job; its best plan so far becomes the answer…");
    fetch("jobs/" + encodeURIComponent(job.id), { method: "DELETE", headers: job.headers, cache: "no-store" });
  }

  function run() {
    if (job) { stopJob(); return; }
    // A preview still pending from the last edit would draw over the answer when it fires:
    // cancel it, keeping only its line about the request.
    clearTimeout(previewTimer);
    var edited = parseRequest(els.request.value);
    if (!edited.error) els.requestInfo.textContent = describeRequest(edited.value);
    var body = bodyToSend();
    hideError();
    if (body.problem) {
      showProblem(body.problem);
      setState("error");
      return;
    }
    var headers = { "Content-Type": "application/json", "Accept": "application/json" };
    var key = els.apiKey.value.trim();
    if (key) headers.Authorization = "Bearer " + key;
    setState("running");
    setStatus("Solving…");
    els.run.disabled = true;
    window.gnpnViewer.lastSentBody = body.text;
    if (requestedTimeLimit(body.text) > syncTimeLimitCap) { runJob(body, headers); return; }
    var started = performance.now();
    fetch("allocate", { method: "POST", headers: headers, body: body.text, cache: "no-store" })
      .then(function (response) {
        return response.text().then(function (text) { return { response: response, text: text }; });
      })
      .then(function (got) {
        var roundTrip = performance.now() - started;
        var response = got.response;
        var data = null;
        try { data = JSON.parse(got.text); } catch (e) { data = null; }
        if (!response.ok) {
          var problem = data && typeof data === "object" ? data : {
            status: response.status, title: response.statusText, detail: got.text.slice(0, 500),
          };
          showProblem(problem);
          if (response.status === 401) els.apiKey.focus();
          setStatus(response.status + " " + (problem.code || response.statusText) + " · " +
            roundTrip.toFixed(0) + " ms");
          setState("error");
          return;
        }
        var request = JSON.parse(body.text);
        answerText = got.text;
        var timing = showResult(request, data, roundTrip);
        setStatus(response.status + " OK · round trip " + roundTrip.toFixed(0) + " ms · drawn in " +
          timing.toFixed(1) + " ms");
        setState("done");
      })
      .catch(function (error) {
        showProblem({ title: "The service could not be reached", code: "network_error", detail: String(error) });
        setStatus("");
        setState("error");
      })
      .then(function () { els.run.disabled = false; });
  }

  // ---------------------------------------------------------------- the drawing

  /** Everything the drawing and the tables need, in view coordinates. */
  function buildView(request, answer) {
    var robots = Array.isArray(request && request.robots) ? request.robots : [];
    var plainTasks = Array.isArray(request && request.tasks) ? request.tasks : [];
    var shipments = Array.isArray(request && request.shipments) ? request.shipments : [];
    // Each shipment's pickup and delivery as points after the tasks, drawn and hovered as stops.
    // A carried shipment was picked up before the plan: its pickup is drawn where its robot
    // starts (the goods are on board there), not where it was picked up.
    var carrier = new Map();
    robots.forEach(function (r) {
      if (r && Array.isArray(r.carrying)) r.carrying.forEach(function (id) { if (!carrier.has(id)) carrier.set(id, r); });
    });
    var stops = [];
    shipments.forEach(function (s, k) {
      if (!s) return;
      var robot = carrier.get(s.id);
      STOP_KINDS.forEach(function (kind) {
        var stop = s[kind] || {};
        var carried = kind === "pickup" && robot !== undefined;
        var at = carried ? (isPoint(robot.start) ? robot.start : robot.depot) : stop.location;
        stops.push({
          id: s.id, kind: kind, shipment: k, amount: s.amount, location: at,
          service_time: carried ? 0 : stop.service_time, time_windows: carried ? null : stop.time_windows,
          carriedBy: carried ? String(robot.id) : null,
        });
      });
    });
    var tasks = plainTasks.concat(stops);
    var xs = [], ys = [];
    function add(p) { if (isPoint(p)) { xs.push(p[0]); ys.push(p[1]); } }
    robots.forEach(function (r) { if (r) { add(r.depot); add(r.start); add(r.end); } });
    tasks.forEach(function (t) { if (t) add(t.location); });
    // Only travel-cost matrices, no coordinates: nothing to place on the map, but the answer's
    // routes, summary and table are still shown (over an empty frame).
    var noCoordinates = !xs.length;
    if (noCoordinates) {
      if (!answer) return null;
      xs = [0, 1]; ys = [0, 1];
    }
    var minX = Infinity, maxX = -Infinity, minY = Infinity, maxY = -Infinity;
    for (var i = 0; i < xs.length; i++) {
      if (xs[i] < minX) minX = xs[i];
      if (xs[i] > maxX) maxX = xs[i];
      if (ys[i] < minY) minY = ys[i];
      if (ys[i] > maxY) maxY = ys[i];
    }
    var spanX = maxX - minX, spanY = maxY - minY;
    if (spanX <= 0 && spanY <= 0) { spanX = spanY = 1; minX -= 0.5; minY -= 0.5; maxY += 0.5; }
    else if (spanX <= 0) { spanX = spanY * 0.1; minX -= spanX / 2; }
    else if (spanY <= 0) { spanY = spanX * 0.1; minY -= spanY / 2; maxY += spanY / 2; }
    var width = VIEW_WIDTH;
    var height = Math.round(Math.min(1000, Math.max(560, width * spanY / spanX)));
    var scale = Math.min((width - 2 * PADDING) / spanX, (height - 2 * PADDING) / spanY);
    var ox = (width - spanX * scale) / 2, oy = (height - spanY * scale) / 2;
    var project = function (p) { return [ox + (p[0] - minX) * scale, oy + (maxY - p[1]) * scale]; };
    var n = tasks.length;
    return {
      request: request, answer: answer, robots: robots, tasks: tasks,
      numTasks: plainTasks.length, shipments: shipments,
      width: width, height: height, scale: scale, ox: ox, oy: oy, minX: minX, maxY: maxY,
      project: project,
      taskXY: tasks.map(function (t) { return t && isPoint(t.location) ? project(t.location) : null; }),
      dot: Math.max(1.3, Math.min(4.2, 150 / Math.sqrt(n + 1))),
      line: Math.max(0.9, Math.min(2.4, 95 / Math.sqrt(n + 1))),
      info: new Array(n),
      routes: [],
      longest: -1,
      noCoordinates: noCoordinates,
    };
  }

  function niceStep(span) {
    var raw = span / 6;
    var power = Math.pow(10, Math.floor(Math.log10(raw)));
    var unit = raw / power;
    return (unit < 1.5 ? 1 : unit < 3.5 ? 2 : unit < 7.5 ? 5 : 10) * power;
  }

  function drawAxes(group, v) {
    var left = v.minX, right = v.minX + (v.width - 2 * v.ox) / v.scale;
    var top = v.maxY, bottom = v.maxY - (v.height - 2 * v.oy) / v.scale;
    var step = niceStep(Math.max(right - left, top - bottom));
    var d = [];
    var labels = svgEl("g", { "font-size": "11", fill: "#94a3b8", "font-family": "system-ui, sans-serif" });
    var decimals = Math.max(0, -Math.floor(Math.log10(step)));
    for (var x = Math.ceil(left / step) * step; x <= right + step * 1e-9; x += step) {
      var px = r2(v.ox + (x - v.minX) * v.scale);
      d.push("M" + px + " " + r2(v.oy) + "V" + r2(v.height - v.oy));
      var tx = svgEl("text", { x: px, y: r2(v.height - v.oy + 15), "text-anchor": "middle" });
      tx.textContent = x.toFixed(decimals);
      labels.appendChild(tx);
    }
    for (var y = Math.ceil(bottom / step) * step; y <= top + step * 1e-9; y += step) {
      var py = r2(v.oy + (v.maxY - y) * v.scale);
      d.push("M" + r2(v.ox) + " " + py + "H" + r2(v.width - v.ox));
      var ty = svgEl("text", { x: r2(v.ox - 6), y: r2(py + 4), "text-anchor": "end" });
      ty.textContent = y.toFixed(decimals);
      labels.appendChild(ty);
    }
    group.appendChild(svgEl("path", { d: d.join(""), stroke: "#eef2f6", "stroke-width": "1", fill: "none" }));
    group.appendChild(labels);
  }

  /** Route geometry: the visited points (start or depot, tasks, end or depot), the cumulative
   * distance at each task (in the request's unit) and the arrival times when given. */
  function layoutRoutes(v) {
    var answer = v.answer;
    if (!answer || !Array.isArray(answer.routes)) return;
    var robotIndex = new Map();
    v.robots.forEach(function (r, i) { if (r && !robotIndex.has(r.id)) robotIndex.set(r.id, i); });
    var taskIndex = new Map();
    v.tasks.forEach(function (t, i) {
      if (t && i < v.numTasks && !taskIndex.has(t.id)) taskIndex.set(t.id, i);
    });
    v.stopIndex = new Map();
    v.tasks.forEach(function (t, i) {
      if (t && i >= v.numTasks && !v.stopIndex.has(t.kind + " " + t.id)) v.stopIndex.set(t.kind + " " + t.id, i);
    });
    v.nodeOfStep = function (step) {
      if (!step) return undefined;
      return step.type === "task" ? taskIndex.get(step.id) : v.stopIndex.get(step.type + " " + step.id);
    };
    var longestLength = -Infinity;
    var timed = isTimed(answer);
    answer.routes.forEach(function (route, k) {
      var robot = v.robots[robotIndex.has(route.robot_id) ? robotIndex.get(route.robot_id) : k] || {};
      var from = isPoint(robot.start) ? robot.start : robot.depot;
      // an open tour ends at its last task; otherwise at its end, else its depot, else its start
      var to = robot.open_tour === true ? null : isPoint(robot.end) ? robot.end : isPoint(robot.depot) ? robot.depot : from;
      var ids = Array.isArray(route.task_ids) ? route.task_ids : [];
      var points = [];
      var cumulative = 0;
      var previous = isPoint(from) ? from : null;
      if (previous) points.push(v.project(previous));
      var arrival = Array.isArray(route.arrival_times) ? route.arrival_times : null;
      var serviceStarts = Array.isArray(route.service_starts) ? route.service_starts : null;
      // With shipments or loads the answer's steps give every stop in order, with its times
      // and the load after it; otherwise task_ids do (tasks only).
      var steps = Array.isArray(route.steps) && route.steps.length ? route.steps : null;
      var stopCount = steps ? steps.length : ids.length;
      var visit = function (t, position, extra) {
        if (t === undefined || !isPoint(v.tasks[t].location)) return;
        var loc = v.tasks[t].location;
        if (previous) cumulative += Math.hypot(loc[0] - previous[0], loc[1] - previous[1]);
        previous = loc;
        points.push(v.taskXY[t]);
        v.info[t] = {
          route: k, position: position, count: stopCount, distance: cumulative,
          arrival: extra.arrival, serviceStart: extra.serviceStart, load: extra.load,
        };
      };
      if (steps) {
        steps.forEach(function (step, position) {
          if (!step) return;
          visit(v.nodeOfStep(step), position, {
            arrival: typeof step.arrival === "number" ? step.arrival : null,
            serviceStart: typeof step.service_start === "number" ? step.service_start : null,
            load: Array.isArray(step.load) ? step.load : null,
          });
        });
      } else {
        ids.forEach(function (id, position) {
          visit(taskIndex.get(id), position, {
            arrival: arrival && typeof arrival[position] === "number" ? arrival[position] : null,
            serviceStart: serviceStarts && typeof serviceStarts[position] === "number" ? serviceStarts[position] : null,
            load: null,
          });
        });
      }
      if (isPoint(to)) points.push(v.project(to));
      var length = typeof route.length === "number" ? route.length : NaN;
      var duration = typeof route.duration === "number" ? route.duration : null;
      // the makespan is the longest duration (the length when the answer has no durations),
      // the latest end time when the answer is timed (robots start at different times, wait)
      var measure = timed ? route.end_time : duration === null ? length : duration;
      if (measure > longestLength) { longestLength = measure; v.longest = k; }
      v.routes.push({
        index: k, robotId: String(route.robot_id), tasks: ids.length, length: length,
        duration: duration, measure: measure, capacity: Array.isArray(robot.capacity) ? robot.capacity : null,
        startLoad: Array.isArray(route.start_load) ? route.start_load : null,
        points: points, colour: colourOf(k, answer.routes.length),
      });
    });
  }

  function routePathData(points) {
    if (!points.length) return "";
    var d = "M" + r2(points[0][0]) + " " + r2(points[0][1]);
    for (var i = 1; i < points.length; i++) d += "L" + r2(points[i][0]) + " " + r2(points[i][1]);
    return d;
  }

  function arrowPathData(points, size) {
    var d = "";
    for (var i = 1; i < points.length; i++) {
      var a = points[i - 1], b = points[i];
      var dx = b[0] - a[0], dy = b[1] - a[1];
      var len = Math.hypot(dx, dy);
      if (len < size * 3) continue;
      var ux = dx / len, uy = dy / len;
      var mx = (a[0] + b[0]) / 2 + ux * size / 2, my = (a[1] + b[1]) / 2 + uy * size / 2;
      var bx = mx - ux * size, by = my - uy * size;
      var hw = size * 0.55;
      d += "M" + r2(mx) + " " + r2(my) + "L" + r2(bx - uy * hw) + " " + r2(by + ux * hw) +
        "L" + r2(bx + uy * hw) + " " + r2(by - ux * hw) + "Z";
    }
    return d;
  }

  function markerPaths(v) {
    var depots = "", starts = "", ends = "";
    var seen = new Set();
    var s = v.dot * 1.6 + 2;
    v.robots.forEach(function (r) {
      if (!r) return;
      if (isPoint(r.depot)) {
        var p = v.project(r.depot), key = r2(p[0]) + "," + r2(p[1]);
        if (!seen.has(key)) {
          seen.add(key);
          depots += "M" + r2(p[0] - s) + " " + r2(p[1] - s) + "h" + r2(2 * s) + "v" + r2(2 * s) + "h" + r2(-2 * s) + "Z";
        }
      }
      if (isPoint(r.start)) {
        var q = v.project(r.start);
        starts += "M" + r2(q[0]) + " " + r2(q[1]) + "h0";
      }
      if (isPoint(r.end)) {
        var e = v.project(r.end);
        ends += "M" + r2(e[0]) + " " + r2(e[1] - s) + "l" + r2(s) + " " + r2(s) + "l" + r2(-s) + " " + r2(s) + "l" + r2(-s) + " " + r2(-s) + "Z";
      }
    });
    return { depots: depots, starts: starts, ends: ends, size: s };
  }

  function dotsPath(xy) {
    var parts = [];
    for (var i = 0; i < xy.length; i++) {
      if (xy[i]) parts.push("M" + r2(xy[i][0]) + " " + r2(xy[i][1]) + "h0");
    }
    return parts.join("");
  }

  /** Shipment stops: pickups as triangles (apex up), deliveries as squares, one path each. */
  function stopMarkers(v) {
    var pickups = "", deliveries = "";
    var s = v.dot * 1.5 + 1.5;
    for (var i = v.numTasks; i < v.tasks.length; i++) {
      var p = v.taskXY[i];
      if (!p) continue;
      if (v.tasks[i].kind === "pickup") {
        pickups += "M" + r2(p[0]) + " " + r2(p[1] - s) + "L" + r2(p[0] + s) + " " + r2(p[1] + s * 0.8) +
          "L" + r2(p[0] - s) + " " + r2(p[1] + s * 0.8) + "Z";
      } else {
        var h = s * 0.8;
        deliveries += "M" + r2(p[0] - h) + " " + r2(p[1] - h) + "h" + r2(2 * h) + "v" + r2(2 * h) + "h" + r2(-2 * h) + "Z";
      }
    }
    return { pickups: pickups, deliveries: deliveries };
  }

  /** One dashed link per shipment from its pickup to its delivery, with an arrow head. */
  function drawShipmentLinks(svg, v) {
    if (v.numTasks >= v.tasks.length) return 0;
    var group = svgEl("g", { "class": "shipment-links" });
    var size = Math.max(4, Math.min(9, v.line * 3.6));
    var links = 0;
    for (var i = v.numTasks; i + 1 < v.tasks.length; i += 2) {
      var a = v.taskXY[i], b = v.taskXY[i + 1];
      if (!a || !b) continue;
      var link = svgEl("path", {
        d: routePathData([a, b]) + (arrowPathData([a, b], size) || ""),
        stroke: "#7c3aed", "stroke-width": r2(Math.max(1, v.line * 0.8)), "stroke-dasharray": "5 4",
        fill: "#7c3aed", "fill-opacity": "0.85", "stroke-opacity": "0.7", "class": "shipment-link",
      });
      link.setAttribute("data-shipment-id", String(v.tasks[i].id));
      group.appendChild(link);
      links++;
    }
    svg.appendChild(group);
    return links;
  }

  function loadText(values) {
    return "[" + values.map(function (x) { return String(x); }).join(", ") + "]";
  }

  var EMPTY_NOTE = "Load or paste a request, then run it.";
  var MATRIX_ONLY_NOTE = "This request gives only travel-cost matrices, no coordinates: there " +
    "is nothing to place on the map. Its routes are in the table below (send coordinates " +
    "alongside the matrices to draw them).";

  /** One pass over the request and the answer; returns the drawing time in ms. */
  function draw(v) {
    var svg = els.svg;
    clear(svg);
    if (!v) {
      els.emptyNote.textContent = EMPTY_NOTE;
      els.emptyNote.hidden = false;
      return;
    }
    els.emptyNote.textContent = v.noCoordinates ? MATRIX_ONLY_NOTE : EMPTY_NOTE;
    els.emptyNote.hidden = !v.noCoordinates;
    svg.setAttribute("viewBox", "0 0 " + v.width + " " + v.height);
    svg.appendChild(svgEl("rect", { x: 0, y: 0, width: v.width, height: v.height, fill: "#ffffff" }));
    var axes = svgEl("g", { "class": "axes" });
    drawAxes(axes, v);
    svg.appendChild(axes);

    var routesGroup = svgEl("g", { "class": "routes", fill: "none", "stroke-linejoin": "round", "stroke-linecap": "round" });
    var arrowsGroup = svgEl("g", { "class": "arrows", stroke: "none" });
    var arrowSize = Math.max(3, Math.min(9, v.line * 3.6));
    var many = v.routes.length > 50;
    v.routeElements = [];
    v.arrowElements = [];
    var order = v.routes.map(function (r) { return r.index; });
    if (v.longest >= 0) order = order.filter(function (k) { return k !== v.longest; }).concat([v.longest]);
    order.forEach(function (k) {
      var route = v.routes[k];
      var d = routePathData(route.points);
      var isLongest = k === v.longest;
      if (isLongest && d) {
        routesGroup.appendChild(svgEl("path", {
          d: d, stroke: "#f59e0b", "stroke-opacity": "0.45", "stroke-width": r2(v.line * 5 + 3), "class": "halo",
        }));
      }
      var path = svgEl("path", {
        d: d || "M0 0", stroke: route.colour, "stroke-width": r2(isLongest ? v.line * 1.9 : v.line),
        "stroke-opacity": isLongest ? "1" : many ? "0.75" : "0.9",
      });
      if (!d) path.setAttribute("visibility", "hidden");
      path.setAttribute("data-robot-id", route.robotId);
      path.setAttribute("data-route-index", String(k));
      if (isLongest) path.setAttribute("data-longest", "true");
      routesGroup.appendChild(path);
      v.routeElements[k] = path;
      var arrows = svgEl("path", {
        d: arrowPathData(route.points, isLongest ? arrowSize * 1.3 : arrowSize) || "M0 0",
        fill: route.colour, "fill-opacity": isLongest ? "1" : "0.9",
      });
      arrowsGroup.appendChild(arrows);
      v.arrowElements[k] = arrows;
    });
    svg.appendChild(routesGroup);
    svg.appendChild(arrowsGroup);

    var markers = markerPaths(v);
    var links = drawShipmentLinks(svg, v);
    var tasks = dotsPath(v.taskXY.slice(0, v.numTasks));
    var taskGroup = svgEl("g", { "class": "tasks", fill: "none", "stroke-linecap": "round" });
    taskGroup.appendChild(svgEl("path", { d: tasks || "M0 0", stroke: "#ffffff", "stroke-width": r2(v.dot * 2 + 1.6) }));
    taskGroup.appendChild(svgEl("path", { d: tasks || "M0 0", stroke: "#1e293b", "stroke-width": r2(v.dot * 2) }));
    svg.appendChild(taskGroup);
    var stops = stopMarkers(v);
    if (stops.pickups) {
      svg.appendChild(svgEl("path", { d: stops.pickups, fill: "#059669", stroke: "#ffffff", "stroke-width": "1.2", "class": "pickups" }));
    }
    if (stops.deliveries) {
      svg.appendChild(svgEl("path", { d: stops.deliveries, fill: "#7c3aed", stroke: "#ffffff", "stroke-width": "1.2", "class": "deliveries" }));
    }

    var unassigned = v.answer && Array.isArray(v.answer.unassigned) ? v.answer.unassigned : [];
    if (unassigned.length) {
      var index = new Map();
      v.tasks.forEach(function (t, i) { if (t && i < v.numTasks) index.set(t.id, i); });
      var xy = [];
      unassigned.forEach(function (u) {
        if (u && u.kind === "shipment" && v.stopIndex) {
          // a shipment is left out whole: both of its stops are marked
          STOP_KINDS.forEach(function (kind) {
            var s = v.stopIndex.get(kind + " " + u.task_id);
            xy.push(s === undefined ? null : v.taskXY[s]);
          });
          return;
        }
        var i = index.get(u && u.task_id);
        xy.push(i === undefined ? null : v.taskXY[i]);
      });
      svg.appendChild(svgEl("path", {
        d: dotsPath(xy) || "M0 0", fill: "none", stroke: "#dc2626", "stroke-width": r2(v.dot * 2 + 3),
        "stroke-linecap": "round", "stroke-opacity": "0.9", "class": "unassigned",
      }));
      svg.appendChild(svgEl("path", {
        d: dotsPath(xy) || "M0 0", fill: "none", stroke: "#ffffff", "stroke-width": r2(v.dot * 2 - 0.5),
        "stroke-linecap": "round",
      }));
    }

    if (markers.depots) {
      svg.appendChild(svgEl("path", { d: markers.depots, fill: "#111827", stroke: "#ffffff", "stroke-width": "1.5", "class": "depots" }));
    }
    if (markers.starts) {
      svg.appendChild(svgEl("path", { d: markers.starts, fill: "none", stroke: "#ffffff", "stroke-width": r2(markers.size * 1.6 + 3), "stroke-linecap": "round" }));
      svg.appendChild(svgEl("path", { d: markers.starts, fill: "none", stroke: "#059669", "stroke-width": r2(markers.size * 1.6), "stroke-linecap": "round", "class": "starts" }));
    }
    if (markers.ends) {
      svg.appendChild(svgEl("path", { d: markers.ends, fill: "#dc2626", stroke: "#ffffff", "stroke-width": "1.5", "class": "ends" }));
    }
    v.ring = svgEl("circle", { r: r2(v.dot + 5), fill: "none", stroke: "#0f172a", "stroke-width": "2", visibility: "hidden", "class": "hover-ring" });
    svg.appendChild(v.ring);
    v.routesGroup = routesGroup;
    v.arrowsGroup = arrowsGroup;
    els.legend.querySelector(".legend-start").hidden = !markers.starts;
    els.legend.querySelector(".legend-end").hidden = !markers.ends;
    els.legend.querySelector(".legend-unassigned").hidden = !unassigned.length;
    els.legend.querySelectorAll(".legend-shipment").forEach(function (item) { item.hidden = !links; });
  }

  // ---------------------------------------------------------------- hover (one listener)

  function buildGrid(v) {
    var cell = Math.max(8, Math.sqrt((v.width * v.height) / Math.max(1, v.tasks.length)) * 1.5);
    var cells = new Map();
    v.taskXY.forEach(function (p, i) {
      if (!p) return;
      var key = Math.floor(p[0] / cell) * 65536 + Math.floor(p[1] / cell);
      var bucket = cells.get(key);
      if (bucket) bucket.push(i); else cells.set(key, [i]);
    });
    v.grid = { cell: cell, cells: cells };
  }

  function nearestTask(v, x, y, radius) {
    var g = v.grid, cell = g.cell;
    var reach = Math.ceil(radius / cell);
    var cx = Math.floor(x / cell), cy = Math.floor(y / cell);
    var best = -1, bestD = radius * radius;
    for (var gx = cx - reach; gx <= cx + reach; gx++) {
      for (var gy = cy - reach; gy <= cy + reach; gy++) {
        var bucket = g.cells.get(gx * 65536 + gy);
        if (!bucket) continue;
        for (var j = 0; j < bucket.length; j++) {
          var p = v.taskXY[bucket[j]];
          var d = (p[0] - x) * (p[0] - x) + (p[1] - y) * (p[1] - y);
          if (d <= bestD) { bestD = d; best = bucket[j]; }
        }
      }
    }
    return best;
  }

  var hoverFrame = 0, lastEvent = null;

  function onPointerMove(event) {
    lastEvent = event;
    if (!hoverFrame) hoverFrame = requestAnimationFrame(updateHover);
  }

  function hideHover() {
    els.tooltip.hidden = true;
    if (view && view.ring) view.ring.setAttribute("visibility", "hidden");
    els.svg.classList.remove("hovering");
  }

  function updateHover() {
    hoverFrame = 0;
    var v = view;
    if (!v || !v.grid || !lastEvent) return;
    var ctm = els.svg.getScreenCTM();
    if (!ctm) return;
    var point = new DOMPoint(lastEvent.clientX, lastEvent.clientY).matrixTransform(ctm.inverse());
    var i = nearestTask(v, point.x, point.y, HOVER_RADIUS_PX / ctm.a);
    if (i < 0) { hideHover(); return; }
    var task = v.tasks[i], p = v.taskXY[i], info = v.info[i];
    v.ring.setAttribute("cx", r2(p[0]));
    v.ring.setAttribute("cy", r2(p[1]));
    v.ring.setAttribute("visibility", "visible");
    els.svg.classList.add("hovering");
    var tip = els.tooltip;
    clear(tip);
    tip.appendChild(el("div", "tip-id", task.id));
    if (i >= v.numTasks) {
      tip.appendChild(el("div", null, task.kind + " of shipment " + task.id +
        (Array.isArray(task.amount) ? " · amount " + loadText(task.amount) : "")));
      if (task.carriedBy !== null && task.carriedBy !== undefined) {
        tip.appendChild(el("div", "tip-muted", "on board robot " + task.carriedBy + " from its start"));
      }
    }
    tip.appendChild(el("div", "tip-muted", "at (" + fmt(task.location[0], 3) + ", " + fmt(task.location[1], 3) + ")"));
    if (info) {
      var route = v.routes[info.route];
      tip.appendChild(el("div", null, "robot " + route.robotId + " · stop " + (info.position + 1) + " of " + info.count));
      if (info.load) {
        tip.appendChild(el("div", "tip-load", "load after the stop " + loadText(info.load) +
          (route.capacity ? " of capacity " + loadText(route.capacity) : "")));
      }
      if (info.arrival !== null) {
        tip.appendChild(el("div", null, "arrival time " + fmt(info.arrival, 3) + " (from the answer)"));
      } else {
        tip.appendChild(el("div", null, "distance along the route " + fmt(info.distance, 3)));
        tip.appendChild(el("div", "tip-muted", "computed in the browser (the answer has no arrival_times)"));
      }
      appendSchedule(tip, v, i);
    } else if (v.unassignedById && v.unassignedById.has(task.id)) {
      var u = v.unassignedById.get(task.id);
      tip.appendChild(el("div", null, "unassigned: " + (u.code || "") + (u.detail ? " — " + u.detail : "")));
    } else if (v.answer) {
      tip.appendChild(el("div", "tip-muted", "not in any route"));
    }
    tip.hidden = false;
    var box = els.wrap.getBoundingClientRect();
    var left = lastEvent.clientX - box.left + 14, top = lastEvent.clientY - box.top + 14;
    if (left + tip.offsetWidth > box.width - 4) left = lastEvent.clientX - box.left - tip.offsetWidth - 14;
    if (top + tip.offsetHeight > box.height - 4) top = lastEvent.clientY - box.top - tip.offsetHeight - 14;
    tip.style.left = Math.max(4, left) + "px";
    tip.style.top = Math.max(4, top) + "px";
  }

  function focusRoute(k) {
    var v = view;
    if (!v || !v.routeElements) return;
    v.routesGroup.classList.toggle("dimmed", k !== null);
    v.arrowsGroup.classList.toggle("dimmed", k !== null);
    v.routeElements.forEach(function (p, i) { p.classList.toggle("focus", i === k); });
    v.arrowElements.forEach(function (p, i) { p.classList.toggle("focus", i === k); });
  }

  // ---------------------------------------------------------------- schedule (timed answers)

  var GANTT = { width: 1000, label: 120, right: 14, axis: 22, row: 30 };

  /** An answer is timed when its routes carry the schedule fields (requests with windows,
   * shifts, committed work or previous routes get them; others keep today's answer). */
  function isTimed(answer) {
    return Boolean(answer && Array.isArray(answer.routes) && answer.routes.length &&
      answer.routes.every(function (r) {
        return r && Array.isArray(r.service_starts) && typeof r.end_time === "number" &&
          typeof r.start_time === "number" && Array.isArray(r.arrival_times) &&
          r.service_starts.length === (Array.isArray(r.task_ids) ? r.task_ids.length : -1);
      }));
  }

  function fmtTime(value) { return fmt(value, 3); }

  function windowsText(windows) {
    if (!Array.isArray(windows) || !windows.length) return "";
    return windows.map(function (w) {
      return "[" + fmtTime(w[0]) + ", " + fmtTime(w[1]) + "]";
    }).join(" ");
  }

  function serviceTimeOf(task) {
    return task && typeof task.service_time === "number" ? task.service_time : 0;
  }

  /** The per-stop schedule lines of a task's tooltip (map or Gantt): service start and the
   * wait before it, when the service ends, the task's windows and the robot's shift. */
  function appendSchedule(tip, v, taskIndex) {
    var task = v.tasks[taskIndex], info = v.info[taskIndex];
    if (info && typeof info.serviceStart === "number") {
      var waited = info.arrival === null ? 0 : Math.max(0, info.serviceStart - info.arrival);
      tip.appendChild(el("div", null, "service start " + fmtTime(info.serviceStart) +
        " · waiting " + fmtTime(waited)));
      tip.appendChild(el("div", "tip-muted", "service ends " +
        fmtTime(info.serviceStart + serviceTimeOf(task))));
    }
    var windows = task && task.time_windows;
    if (Array.isArray(windows) && windows.length) {
      tip.appendChild(el("div", null, (windows.length > 1 ? "windows " : "window ") + windowsText(windows)));
    } else if (info && typeof info.serviceStart === "number") {
      tip.appendChild(el("div", "tip-muted", "no window (always open)"));
    }
    if (info) {
      var robot = v.robotById && v.robotById.get(v.routes[info.route].robotId);
      if (robot && Array.isArray(robot.time_window)) {
        tip.appendChild(el("div", "tip-muted", "robot shift " + windowsText([robot.time_window])));
      }
    }
  }

  /** The blocks of one timed route: travel, waiting and service, from the answer's times. */
  function routeBlocks(v, route) {
    var blocks = [];
    var ids = route.task_ids, arrivals = route.arrival_times, starts = route.service_starts;
    // with steps (shipments or loads) every stop is a block, shipment pickups and drops too
    var steps = Array.isArray(route.steps) && route.steps.length ? route.steps : null;
    var count = steps ? steps.length : ids.length;
    var depart = route.start_time;
    for (var p = 0; p < count; p++) {
      var t = steps ? v.nodeOfStep(steps[p]) : v.taskIndexById.get(ids[p]);
      var task = t === undefined ? null : v.tasks[t];
      var arrival = steps ? steps[p].arrival : arrivals[p], start = steps ? steps[p].service_start : starts[p];
      blocks.push({ kind: "travel", from: depart, to: arrival, task: t, position: p });
      if (start > arrival) blocks.push({ kind: "wait", from: arrival, to: start, task: t, position: p });
      var end = start + serviceTimeOf(task);
      blocks.push({ kind: "service", from: start, to: end, task: t, position: p });
      depart = end;
    }
    if (route.end_time > depart) blocks.push({ kind: "travel", from: depart, to: route.end_time, task: null, position: count });
    return blocks;
  }

  /** The Gantt strip under the map: a time axis, a row per robot with its travel, waiting and
   * service blocks, its shift and its tasks' windows as faint bars. Hidden for untimed answers. */
  function renderGantt(v) {
    var svg = els.gantt;
    clear(svg);
    els.ganttTip.hidden = true;
    var answer = v && v.answer;
    if (!isTimed(answer)) { els.ganttWrap.hidden = true; return; }
    els.ganttWrap.hidden = false;
    v.taskIndexById = new Map();
    v.tasks.forEach(function (t, i) { if (t && !v.taskIndexById.has(t.id)) v.taskIndexById.set(t.id, i); });
    v.robotById = new Map();
    v.robots.forEach(function (r) { if (r && !v.robotById.has(r.id)) v.robotById.set(r.id, r); });
    var horizon = 0;
    answer.routes.forEach(function (r) { horizon = Math.max(horizon, r.end_time, r.start_time); });
    if (!(horizon > 0)) horizon = 1;
    var g = GANTT;
    var plot = g.width - g.label - g.right;
    var scale = plot / horizon;
    var height = g.axis + g.row * answer.routes.length + 4;
    var x = function (t) { return r2(g.label + Math.max(0, Math.min(horizon, t)) * scale); };
    svg.setAttribute("viewBox", "0 0 " + g.width + " " + height);
    svg.setAttribute("data-origin", String(g.label));
    svg.setAttribute("data-scale", String(scale));
    svg.setAttribute("data-horizon", String(horizon));

    var axis = svgEl("g", { "font-size": "11", fill: "#64748b", "font-family": "system-ui, sans-serif" });
    var step = niceStep(horizon);
    var decimals = Math.max(0, -Math.floor(Math.log10(step)));
    var grid = [];
    for (var t = 0; t <= horizon + step * 1e-9; t += step) {
      grid.push("M" + x(t) + " " + (g.axis - 4) + "V" + (height - 2));
      var label = svgEl("text", { x: x(t), y: g.axis - 8, "text-anchor": "middle" });
      label.textContent = t.toFixed(decimals);
      axis.appendChild(label);
    }
    svg.appendChild(svgEl("path", { d: grid.join(""), stroke: "#eef2f6", "stroke-width": "1", fill: "none" }));
    svg.appendChild(axis);

    answer.routes.forEach(function (route, k) {
      var top = g.axis + k * g.row;
      var row = svgEl("g", { "class": "gantt-row", "data-robot-id": String(route.robot_id), "data-route-index": String(k) });
      var colour = v.routes[k] ? v.routes[k].colour : colourOf(k, answer.routes.length);
      var name = svgEl("text", {
        x: g.label - 8, y: top + g.row / 2 + 5, "text-anchor": "end", "font-size": "12",
        fill: "#0f172a", "font-family": "ui-monospace, monospace",
      });
      var id = String(route.robot_id);
      name.textContent = id.length > 18 ? id.slice(0, 17) + "…" : id;
      row.appendChild(name);
      row.appendChild(svgEl("rect", { x: 4, y: top + g.row / 2 - 4, width: 9, height: 9, rx: 2, fill: colour }));
      var robot = v.robotById.get(route.robot_id);
      if (robot && Array.isArray(robot.time_window)) {
        var from = x(robot.time_window[0]), to = x(robot.time_window[1]);
        row.appendChild(svgEl("rect", {
          x: from, y: top + 2, width: r2(Math.max(0, to - from)), height: g.row - 4,
          fill: "#f8fafc", stroke: "#94a3b8", "stroke-dasharray": "3 3", "stroke-width": "1", "class": "g-shift",
        }));
      }
      // with steps (shipments or loads) a pickup's and a drop's windows are bars too
      var stepList = Array.isArray(route.steps) && route.steps.length ? route.steps : null;
      var nodes = stepList
        ? stepList.map(function (step) { return v.nodeOfStep(step); })
        : route.task_ids.map(function (taskId) { return v.taskIndexById.get(taskId); });
      nodes.forEach(function (ti, p) {
        var windows = ti === undefined ? null : v.tasks[ti].time_windows;
        if (!Array.isArray(windows)) return;
        var taskId = v.tasks[ti].id;
        windows.forEach(function (w) {
          if (w[0] > horizon) return;
          var a = x(w[0]), b = x(w[1]);
          var bar = svgEl("rect", {
            x: a, y: top + 3, width: r2(Math.max(1, b - a)), height: 5, fill: colour,
            "fill-opacity": "0.25", "class": "g-window",
          });
          bar.setAttribute("data-task-id", String(taskId));
          bar.setAttribute("data-node", String(ti));
          bar.setAttribute("data-position", String(p));
          row.appendChild(bar);
        });
      });
      routeBlocks(v, route).forEach(function (b) {
        var a = x(b.from), w = r2(Math.max(b.kind === "service" ? 1.5 : 0, x(b.to) - a));
        var attrs = b.kind === "travel"
          ? { x: a, y: top + 15, width: w, height: 4, fill: "#94a3b8", rx: 1 }
          : b.kind === "wait"
            ? { x: a, y: top + 10, width: w, height: 14, fill: "#fef3c7", stroke: "#f59e0b", "stroke-width": "1" }
            : { x: a, y: top + 10, width: w, height: 14, fill: colour, rx: 2 };
        attrs["class"] = "g-" + b.kind;
        attrs["data-start"] = String(b.from);
        attrs["data-end"] = String(b.to);
        var rect = svgEl("rect", attrs);
        if (b.task !== null && b.task !== undefined) {
          rect.setAttribute("data-task-id", String(v.tasks[b.task].id));
          rect.setAttribute("data-node", String(b.task));
          rect.setAttribute("data-position", String(b.position));
        }
        row.appendChild(rect);
      });
      svg.appendChild(row);
    });
  }

  var ganttHovered = null;

  function onGanttMove(event) {
    var v = view;
    var target = event.target && event.target.closest ? event.target.closest("[data-task-id]") : null;
    if (ganttHovered && ganttHovered !== target) ganttHovered.classList.remove("hover");
    ganttHovered = target;
    var tip = els.ganttTip;
    if (!v || !target || !v.taskIndexById) { tip.hidden = true; return; }
    var node = target.getAttribute("data-node");
    var i = node !== null ? Number(node) : v.taskIndexById.get(target.getAttribute("data-task-id"));
    if (i === undefined) { tip.hidden = true; return; }
    if (target.tagName.toLowerCase() === "rect") target.classList.add("hover");
    var info = v.info[i];
    clear(tip);
    tip.appendChild(el("div", "tip-id", v.tasks[i].id));
    if (info) {
      var kind = (target.getAttribute("class") || "").replace(/^g-/, "").split(" ")[0];
      tip.appendChild(el("div", null, "robot " + v.routes[info.route].robotId + " · stop " + (info.position + 1) + " of " + info.count));
      if (kind === "travel" || kind === "wait") {
        tip.appendChild(el("div", "tip-muted", (kind === "travel" ? "travel " : "waiting ") +
          fmtTime(Number(target.getAttribute("data-start"))) + " → " + fmtTime(Number(target.getAttribute("data-end")))));
      }
      if (info.arrival !== null) tip.appendChild(el("div", null, "arrival time " + fmtTime(info.arrival)));
    }
    appendSchedule(tip, v, i);
    tip.hidden = false;
    var box = els.ganttWrap.getBoundingClientRect();
    var left = event.clientX - box.left + 14, top = event.clientY - box.top + 14;
    if (left + tip.offsetWidth > box.width - 4) left = event.clientX - box.left - tip.offsetWidth - 14;
    tip.style.left = Math.max(4, left) + "px";
    tip.style.top = Math.max(4, top) + "px";
  }

  function hideGanttTip() {
    els.ganttTip.hidden = true;
    if (ganttHovered) ganttHovered.classList.remove("hover");
    ganttHovered = null;
  }

  // ---------------------------------------------------------------- summary and tables

  function metric(label, value, className) {
    var box = el("div", "metric");
    box.appendChild(el("span", "metric-label", label));
    box.appendChild(el("span", "metric-value" + (className ? " " + className : ""), value));
    return box;
  }

  function renderSummary(v, roundTrip) {
    clear(els.summaryRest);
    clear(els.times);
    var answer = v && v.answer;
    if (!answer || !answer.summary) {
      els.makespan.textContent = "—";
      els.makespan.removeAttribute("data-value");
      els.makespan.removeAttribute("title");
      els.model.hidden = true;
      return;
    }
    var s = answer.summary;
    // Rounded for reading; the full float as the API returned it in data-value and the tooltip.
    els.makespan.textContent = sig(s.makespan);
    els.makespan.setAttribute("data-value", String(s.makespan));
    els.makespan.title = String(s.makespan);
    var labels = { total_length: "Total length", mean_length: "Mean length", objective: "Objective" };
    var known = ["total_length", "mean_length", "objective"];
    var keys = known.filter(function (k) { return k in s; }).concat(
      Object.keys(s).filter(function (k) { return k !== "makespan" && known.indexOf(k) < 0; }));
    keys.forEach(function (key) {
      els.summaryRest.appendChild(metric(labels[key] || key.replace(/_/g, " "), sig(s[key])));
    });
    els.summaryRest.appendChild(metric("Robots · tasks", v.routes.length + " · " + v.tasks.length));
    var times = answer.computing_times || {};
    if (Object.keys(times).length) els.times.appendChild(el("span", "times-label", "Computing times"));
    function time(label, ms) {
      var item = el("span", null, label + " ");
      item.appendChild(el("b", null, sigMs(ms)));
      els.times.appendChild(item);
    }
    Object.keys(times).forEach(function (key) {
      time(key.replace(/_ms$/, "").replace(/_/g, " "), times[key]);
    });
    if (typeof roundTrip === "number") time("round trip (browser)", roundTrip);
    if (answer.model) {
      els.model.textContent = [answer.model.name, answer.model.version].filter(Boolean).join(" ");
      els.model.title = "sha256 " + (answer.model.sha256 || "");
      els.model.hidden = false;
    }
  }

  var SORTERS = {
    index: function (r) { return r.index; },
    robot: function (r) { return r.robotId; },
    tasks: function (r) { return r.tasks; },
    length: function (r) { return r.length; },
    duration: function (r) { return r.duration === null ? -Infinity : r.duration; },
  };

  function renderRoutesTable(v) {
    var body = els.routesBody;
    clear(body);
    var routes = v ? v.routes : [];
    var hasDuration = routes.some(function (r) { return r.duration !== null; });
    els.routesTable.querySelectorAll(".duration-col").forEach(function (th) { th.hidden = !hasDuration; });
    els.routesTable.querySelectorAll("th button[data-sort]").forEach(function (b) {
      var th = b.parentNode;
      if (b.getAttribute("data-sort") === sort.key) th.setAttribute("aria-sort", sort.dir > 0 ? "ascending" : "descending");
      else th.removeAttribute("aria-sort");
    });
    els.routesCount.textContent = routes.length ? "(" + routes.length + ")" : "";
    if (!routes.length) return;
    var key = SORTERS[sort.key] || SORTERS.index;
    var rows = routes.slice().sort(function (a, b) {
      var x = key(a), y = key(b);
      var c = typeof x === "string" ? x.localeCompare(y) : x - y;
      return (c || a.index - b.index) * sort.dir;
    });
    var makespan = v.longest >= 0 ? v.routes[v.longest].measure : 0;
    var fragment = document.createDocumentFragment();
    rows.forEach(function (r) {
      var tr = el("tr");
      tr.setAttribute("data-route-index", String(r.index));
      if (r.index === v.longest) tr.className = "longest";
      tr.appendChild(el("td", "num", r.index + 1));
      var robot = el("td", "robot");
      var dot = el("span", "dot");
      dot.style.background = r.colour;
      robot.appendChild(dot);
      robot.appendChild(document.createTextNode(r.robotId));
      tr.appendChild(robot);
      tr.appendChild(el("td", "num", r.tasks));
      tr.appendChild(el("td", "num", fmt(r.length)));
      var duration = el("td", "num duration-col", r.duration === null ? "—" : fmt(r.duration));
      duration.hidden = !hasDuration;
      tr.appendChild(duration);
      var barCell = el("td", "bar-col");
      var bar = el("div", "bar");
      var fill = el("span");
      fill.style.width = (makespan > 0 ? Math.max(0, Math.min(100, 100 * r.measure / makespan)) : 0).toFixed(1) + "%";
      bar.appendChild(fill);
      barCell.appendChild(bar);
      tr.appendChild(barCell);
      fragment.appendChild(tr);
    });
    body.appendChild(fragment);
  }

  function renderUnassigned(v) {
    var list = v && v.answer && Array.isArray(v.answer.unassigned) ? v.answer.unassigned : null;
    els.unassignedCard.hidden = list === null;
    clear(els.unassignedBody);
    if (list === null) return;
    els.unassignedCount.textContent = "(" + list.length + ")";
    var fragment = document.createDocumentFragment();
    if (!list.length) {
      var empty = el("tr");
      var cell = el("td", null, "every task is in a route");
      cell.colSpan = 3;
      empty.appendChild(cell);
      fragment.appendChild(empty);
    }
    list.forEach(function (u) {
      var tr = el("tr");
      tr.appendChild(el("td", "robot", u && u.task_id));
      tr.appendChild(el("td", "mono", u && u.code));
      tr.appendChild(el("td", null, u && u.detail));
      fragment.appendChild(tr);
    });
    els.unassignedBody.appendChild(fragment);
  }

  /** Draw a request (and its answer, when given) and fill the tables; returns the ms taken. */
  function showResult(request, answer, roundTrip) {
    var started = performance.now();
    hideHover();
    var v = buildView(request, answer);
    if (v) {
      layoutRoutes(v);
      if (answer && Array.isArray(answer.unassigned)) {
        v.unassignedById = new Map();
        answer.unassigned.forEach(function (u) { if (u) v.unassignedById.set(u.task_id, u); });
      }
      buildGrid(v);
    }
    view = v;
    draw(v);
    renderSummary(v, roundTrip);
    renderRoutesTable(v);
    renderUnassigned(v);
    renderGantt(v);
    if (!answer) answerText = null;
    var ready = Boolean(answer);
    els.downloadJson.disabled = !ready;
    els.downloadSvg.disabled = !v;
    els.downloadPng.disabled = !v;
    var elapsed = performance.now() - started;
    els.svg.setAttribute("data-draw-ms", elapsed.toFixed(2));
    window.gnpnViewer.lastDrawMs = elapsed;
    window.gnpnViewer.lastRoundTripMs = roundTrip;
    return elapsed;
  }

  // ---------------------------------------------------------------- downloads

  function download(blob, name) {
    var url = URL.createObjectURL(blob);
    var a = document.createElement("a");
    a.href = url;
    a.download = name;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(function () { URL.revokeObjectURL(url); }, 2000);
  }

  /** A stand-alone SVG document of the drawing with a caption line (presentation attributes
   * only, so it looks the same outside the page). */
  function exportSvg() {
    var v = view;
    var caption = 36;
    var out = svgEl("svg", {
      xmlns: SVG_NS, width: v.width, height: v.height + caption,
      viewBox: "0 0 " + v.width + " " + (v.height + caption),
    });
    out.appendChild(svgEl("rect", { x: 0, y: 0, width: v.width, height: v.height + caption, fill: "#ffffff" }));
    var title = svgEl("text", { x: 16, y: 24, "font-size": "15", "font-weight": "600", fill: "#0f172a", "font-family": "system-ui, sans-serif" });
    var parts = [v.robots.length + " robots", v.tasks.length + " tasks"];
    if (v.answer && v.answer.summary) parts.unshift("makespan " + sig(v.answer.summary.makespan));
    if (v.answer && v.answer.model) parts.push(v.answer.model.name + " " + v.answer.model.version);
    title.textContent = parts.join(" · ");
    out.appendChild(title);
    var body = svgEl("g", { transform: "translate(0 " + caption + ")" });
    Array.prototype.forEach.call(els.svg.childNodes, function (child) {
      if (child === v.ring) return;
      var copy = child.cloneNode(true);
      if (copy.classList) copy.classList.remove("dimmed");
      body.appendChild(copy);
    });
    out.appendChild(body);
    return new XMLSerializer().serializeToString(out);
  }

  /** The drawing as a PNG (twice the view's size), through the exported SVG. */
  function exportPng() {
    return new Promise(function (resolve, reject) {
      var url = URL.createObjectURL(new Blob([exportSvg()], { type: "image/svg+xml" }));
      var image = new Image();
      image.onload = function () {
        var scale = 2;
        var canvas = document.createElement("canvas");
        canvas.width = image.width * scale;
        canvas.height = image.height * scale;
        var context = canvas.getContext("2d");
        context.scale(scale, scale);
        context.drawImage(image, 0, 0);
        URL.revokeObjectURL(url);
        canvas.toBlob(function (blob) { if (blob) resolve(blob); else reject(new Error("no PNG")); }, "image/png");
      };
      image.onerror = function () { URL.revokeObjectURL(url); reject(new Error("the SVG did not render")); };
      image.src = url;
    });
  }

  // ---------------------------------------------------------------- examples and wiring

  function loadExample(name) {
    setState("loading");
    return fetch("ui/examples/" + encodeURIComponent(name), { cache: "no-store" })
      .then(function (r) { if (!r.ok) throw new Error("HTTP " + r.status); return r.text(); })
      .then(function (text) { setRequestText(text); setStatus("Example " + name + " loaded."); setState("ready"); })
      .catch(function (e) { showProblem({ title: "Could not load the example", detail: String(e) }); setState("error"); });
  }

  function init() {
    // Read-only hooks for tests and the curious (the page itself does not use them).
    window.gnpnViewer = {
      lastDrawMs: null, lastRoundTripMs: null, lastSentBody: null,
      locatePointer: locatePointer, exportSvg: exportSvg, exportPng: exportPng,
      get view() { return view; },
      /** Draw the current request and answer again; returns the time taken in ms. */
      redraw: function () { return view ? showResult(view.request, view.answer, null) : null; },
      /** Show a request and an answer as if /allocate had returned it (fields the service
       * does not send yet, such as start, end, arrival_times, duration, unassigned, included). */
      show: function (request, answer) {
        answerText = JSON.stringify(answer);
        return showResult(request, answer, null);
      },
    };
    els.run.addEventListener("click", run);
    fetch("openapi.json", { cache: "no-store" })
      .then(function (r) { return r.ok ? r.json() : null; })
      .then(function (spec) {
        var cap = spec && spec.components.schemas.AllocateOptions.properties.time_limit_ms.maximum;
        if (typeof cap === "number") syncTimeLimitCap = cap;
      })
      .catch(function () { /* the default cap stands */ });
    els.request.addEventListener("input", onRequestEdited);
    els.request.addEventListener("keydown", function (event) {
      if ((event.ctrlKey || event.metaKey) && event.key === "Enter") { event.preventDefault(); run(); }
    });
    els.timeLimit.addEventListener("input", function () { overrides.timeLimit = true; renderOverrideInfo(); });
    els.weight.addEventListener("input", function () { overrides.weight = true; renderOverrideInfo(); });
    els.example.addEventListener("change", function () { loadExample(els.example.value); });
    els.upload.addEventListener("change", function () {
      var file = els.upload.files && els.upload.files[0];
      if (!file) return;
      file.text().then(function (text) {
        setRequestText(text);
        setStatus("Loaded " + file.name + ".");
        els.upload.value = "";
      });
    });
    els.format.addEventListener("click", function () {
      var parsed = parseRequest(els.request.value);
      if (parsed.error) { showProblem({ title: "Not valid JSON", code: "client_invalid_json", detail: parsed.error }); return; }
      var tasks = parsed.value && Array.isArray(parsed.value.tasks) ? parsed.value.tasks.length : 0;
      els.request.value = JSON.stringify(parsed.value, null, tasks > 2000 ? 0 : 2);
      onRequestEdited();
    });
    els.svg.addEventListener("pointermove", onPointerMove);
    els.svg.addEventListener("pointerleave", hideHover);
    els.gantt.addEventListener("pointermove", onGanttMove);
    els.gantt.addEventListener("pointerleave", hideGanttTip);
    els.routesTable.querySelector("thead").addEventListener("click", function (event) {
      var button = event.target.closest("button[data-sort]");
      if (!button) return;
      var key = button.getAttribute("data-sort");
      sort = { key: key, dir: sort.key === key ? -sort.dir : key === "length" || key === "tasks" || key === "duration" ? -1 : 1 };
      renderRoutesTable(view);
    });
    els.routesBody.addEventListener("pointerover", function (event) {
      var row = event.target.closest("tr[data-route-index]");
      focusRoute(row ? Number(row.getAttribute("data-route-index")) : null);
    });
    els.routesBody.addEventListener("pointerleave", function () { focusRoute(null); });
    els.downloadJson.addEventListener("click", function () {
      if (answerText) download(new Blob([answerText], { type: "application/json" }), "gnpn-answer.json");
    });
    els.downloadSvg.addEventListener("click", function () {
      if (view) download(new Blob([exportSvg()], { type: "image/svg+xml" }), "gnpn-routes.svg");
    });
    els.downloadPng.addEventListener("click", function () {
      if (view) exportPng().then(function (blob) { download(blob, "gnpn-routes.png"); });
    });

    fetch("ui/examples", { cache: "no-store" })
      .then(function (r) { return r.json(); })
      .then(function (data) {
        var names = data.examples || [];
        names.forEach(function (name) {
          var option = el("option", null, name.replace(/_/g, " "));
          option.value = name;
          els.example.appendChild(option);
        });
        if (names.length) return loadExample(names[0]);
        setState("ready");
      })
      .catch(function (e) { showProblem({ title: "Could not list the examples", detail: String(e) }); setState("error"); });
  }

  init();
})();

// avdb live page: the microphone → 16 kHz s16le PCM over a WebSocket (binary messages, then {"end": true});
// each frame the server answers ({"t", "phone", "latency_ms", "weights", "faps"}) poses the face. The face is
// the report player's: avdb.render.face's geometry, FAPs x FAPU moving the FDPs, controls following the FDPs
// (matrix A), drawn points following the controls (W). Plain JavaScript, no network but this server.
(function () {
  "use strict";
  var errors = document.getElementById("errors");
  function fail(msg) { errors.hidden = false; errors.textContent += msg + "\n"; result.errors.push(String(msg)); }
  window.addEventListener("error", function (e) { fail(e.message); });
  var data = JSON.parse(document.getElementById("live-data").textContent);
  var G = data.geometry, fapu = G.template_fapu, scale = [1, 1, 1];
  var result = { done: false, frames: 0, record: [], summary: null, errors: [], close: null, sent_s: 0 };
  window.avdbLive = { result: result };

  function controls(faps) {
    var fd = G.fdps.map(function () { return [0, 0, 0]; });
    if (faps) data.fap_ids.forEach(function (id, j) {
      var row = data.table[String(id)], v = faps[j], k = G.fdps.indexOf(row[0]);
      if (v === null || v === undefined || k < 0) return;
      fd[k][row[2]] += row[3] * v * fapu[row[1]];
    });
    return G.A.map(function (a) {
      var d = [0, 0, 0];
      for (var f = 0; f < a.length; f++) if (a[f]) for (var ax = 0; ax < 3; ax++) d[ax] += a[f] * fd[f][ax];
      return d;
    });
  }
  function posed(outline, D) {
    return outline.v0.map(function (p, i) {
      var q = [p[0] * scale[0], p[1] * scale[1], p[2] * scale[2]], w = outline.W[i];
      for (var c = 0; c < w.length; c++) if (w[c]) for (var ax = 0; ax < 3; ax++) q[ax] += w[c] * D[c][ax];
      return q;
    });
  }
  function path(pts, ax, closed) {
    return "M" + pts.map(function (p) { return p[ax].toFixed(2) + "," + (-p[1]).toFixed(2); }).join(" L") + (closed ? " Z" : "");
  }
  function fit(svg, outlines, ax) {
    var zero = controls(null), xs = [], ys = [];
    outlines.forEach(function (o) { posed(o, zero).forEach(function (p) { xs.push(p[ax]); ys.push(-p[1]); }); });
    var x0 = Math.min.apply(null, xs), x1 = Math.max.apply(null, xs), y0 = Math.min.apply(null, ys), y1 = Math.max.apply(null, ys);
    var size = 1.2 * Math.max(x1 - x0, y1 - y0), cx = (x0 + x1) / 2, cy = (y0 + y1) / 2 + 0.05 * size;
    svg.setAttribute("viewBox", [cx - size / 2, cy - size / 2, size, size].map(function (v) { return v.toFixed(1); }).join(" "));
  }
  var front = {}, profile = {};
  G.front.forEach(function (o) { front[o.name] = o; });
  G.profile.forEach(function (o) { profile[o.name] = o; });
  fit(document.getElementById("front-live"), G.front, 0);
  fit(document.getElementById("profile-live"), G.profile, 2);
  function set(id, d) { document.getElementById(id).setAttribute("d", d); }
  // the inner lips' centre points (key points 2 and 6 of the inner outline, per_segment points apart)
  var per = front.inner_lips.v0.length / 8, TOP = 2 * per, BOTTOM = 6 * per;
  function draw(faps) {
    var D = controls(faps), inner = posed(front.inner_lips, D);
    set("lip-live", path(posed(front.outer_lips, D), 0, true));
    set("inner-live", path(inner, 0, true));
    set("jaw-live", path(posed(front.jaw, D), 0, false));
    set("nose-live", path(posed(front.nose, D), 0, false));
    var up = posed(profile.upper, D), low = posed(profile.lower, D);
    set("upper-live", path(up, 2, false));
    set("lower-live", path(low, 2, false));
    set("gap-live", path(up.slice(-3).concat(low.slice(0, 3)), 2, true));
    return inner[TOP][1] - inner[BOTTOM][1];          // the drawn lip opening (mm, template face)
  }
  draw(null);

  var startBtn = document.getElementById("start"), stopBtn = document.getElementById("stop");
  var state = document.getElementById("state"), ws = null, ctx = null, media = null, t0 = null, sentSamples = 0;
  var limit = null, ended = false, pending = null;
  function show(id, text) { document.getElementById(id).textContent = text; }
  function end() {
    if (ended) return;
    ended = true;
    stopBtn.disabled = true;
    if (ws && ws.readyState === 1) ws.send(JSON.stringify({ end: true }));
    if (media) media.getTracks().forEach(function (t) { t.stop(); });
    if (ctx) ctx.close();
    state.textContent = "finishing…";
  }
  function onFrame(m) {
    var now = performance.now();
    if (m.end) {
      result.summary = m.summary || null;
      state.textContent = "done: " + JSON.stringify(m.summary);
      return;
    }
    var gap = draw(m.faps);
    result.frames += 1;
    var page = t0 === null ? null : now - (t0 + 1000 * m.t);
    result.record.push({ t: m.t, phone: m.phone, gap: Math.round(gap * 1000) / 1000, latency_ms: m.latency_ms,
                         page_ms: page === null ? null : Math.round(page * 10) / 10,
                         jaw: m.weights.JawOpen, close: m.weights.MouthClose });
    show("phone", m.phone);
    show("latency", m.latency_ms === null ? "–" : m.latency_ms.toFixed(0) + " ms");
    show("page-latency", page === null ? "–" : page.toFixed(0) + " ms");
    show("frames", String(result.frames));
  }
  async function start() {
    startBtn.disabled = true;
    try {
      media = await navigator.mediaDevices.getUserMedia({ audio: { channelCount: 1, echoCancellation: false,
                                                                   noiseSuppression: false, autoGainControl: false } });
      ctx = new AudioContext();
      await ctx.audioWorklet.addModule("worklet.js");
      var chunk = Math.round(16 * data.chunk_ms);
      var node = new AudioWorkletNode(ctx, "avdb-pcm16k", { processorOptions: { chunk: chunk } });
      var mute = ctx.createGain();
      mute.gain.value = 0;
      ctx.createMediaStreamSource(media).connect(node);
      node.connect(mute).connect(ctx.destination);
      ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
      ws.binaryType = "arraybuffer";
      ws.onmessage = function (e) { onFrame(JSON.parse(e.data)); };
      ws.onclose = function (e) {
        result.close = { code: e.code, reason: e.reason };
        result.done = true;
        if (e.code !== 1000) { state.textContent = "closed by the server: " + e.code + " " + e.reason; state.className = "bad"; }
        else if (!result.summary) state.textContent = "closed";
        startBtn.disabled = false;
      };
      ws.onopen = function () { state.textContent = "listening…"; stopBtn.disabled = false; };
      node.port.onmessage = function (e) {
        if (!ws || ws.readyState !== 1 || ended) return;
        var n = e.data.byteLength / 2;
        if (t0 === null) t0 = performance.now() - 1000 * n / 16000;
        ws.send(e.data);
        sentSamples += n;
        result.sent_s = sentSamples / 16000;
        show("sent", result.sent_s.toFixed(2) + " s");
        if (limit !== null && result.sent_s >= limit) end();
      };
    } catch (err) {
      fail("cannot start: " + err);
      result.done = true;
      startBtn.disabled = false;
    }
  }
  startBtn.addEventListener("click", start);
  stopBtn.addEventListener("click", end);
  var auto = /^#autotest=([0-9.]+)$/.exec(location.hash);   // headless tests: start, send N s, then end
  if (auto) { limit = Number(auto[1]); start(); }
})();

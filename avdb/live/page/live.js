// avdb live page: the microphone → 16 kHz s16le PCM over a WebSocket (binary messages, then {"end": true});
// each frame the server answers ({"t", "phone", "latency_ms", "weights", "faps"}) poses the face, drawn by the
// report player's own script (avdb/reports/templates/face.js). Plain JavaScript, no network but this server.
(function () {
  "use strict";
  var errors = document.getElementById("errors");
  function fail(msg) { errors.hidden = false; errors.textContent += msg + "\n"; result.errors.push(String(msg)); }
  window.addEventListener("error", function (e) { fail(e.message); });
  var data = JSON.parse(document.getElementById("live-data").textContent);
  var G = data.geometry, fapu = G.template_fapu, scale = [1, 1, 1];
  var result = { done: false, frames: 0, record: [], summary: null, errors: [], close: null, sent_s: 0 };
  window.avdbLive = { result: result };

  var face = window.avdbFace(G, data, fapu, scale);           // the report's face.js, inlined before this script
  face.fitViews("live");
  function draw(faps) { return face.draw("live", faps, false); }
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

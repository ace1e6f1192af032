// avdb lip/jaw player: front view (outer and inner lips, jaw) and profile (lips and jaw, so that
// protrusion shows), moved by FAP streams x FAPU, in sync with the take's audio. A midsagittal
// capture (no lateral FDPs) is drawn in profile only. Plain JavaScript, no network.
(function () {
  "use strict";
  var errors = document.getElementById("errors");
  window.addEventListener("error", function (e) { errors.hidden = false; errors.textContent += e.message + "\n"; });
  var data = JSON.parse(document.getElementById("player-data").textContent);
  // The face geometry is avdb.render.face's (the video's and the .glb's), sent as JSON, posed and drawn
  // by face.js (shared with the live page).
  var G = data.geometry, mid = !!data.midsagittal;
  var fapu = { MNS: data.fapu.MNS || G.template_fapu.MNS, MW: data.fapu.MW || G.template_fapu.MW };
  var sy = data.fapu.MNS ? data.fapu.MNS * 1024 / G.MNS0 : 1, sx = data.fapu.MW ? data.fapu.MW * 1024 / G.MW0 : sy;
  var scale = [sx, sy, sy];
  function frameAt(stream, t) {
    var ts = stream.t, n = ts.length;
    if (!n) return null;
    var lo = 0, hi = n - 1;
    if (t <= ts[0]) return stream.faps[0];
    if (t >= ts[n - 1]) return stream.faps[n - 1];
    while (hi - lo > 1) { var mid2 = (lo + hi) >> 1; if (ts[mid2] <= t) lo = mid2; else hi = mid2; }
    var w = (t - ts[lo]) / (ts[hi] - ts[lo]), a = stream.faps[lo], b = stream.faps[hi], out = [];
    for (var j = 0; j < a.length; j++) out.push(a[j] === null || b[j] === null ? null : a[j] + w * (b[j] - a[j]));
    return out;
  }
  var face = window.avdbFace(G, data, fapu, scale);           // face.js, inlined before this script
  ["recorded", "synth"].forEach(function (which) { face.fitViews(which); });
  function draw(which, faps) { face.draw(which, faps, mid); }
  var audio = document.getElementById("audio"), play = document.getElementById("play");
  var scrub = document.getElementById("scrub"), clock = document.getElementById("clock");
  var rec = data.recorded, syn = data.synth;
  var duration = Math.max(rec.t.length ? rec.t[rec.t.length - 1] : 0, syn.t.length ? syn.t[syn.t.length - 1] : 0) || 1;
  var playing = false, t = 0, wall0 = 0;
  function show(time) {
    t = Math.max(0, Math.min(duration, time));
    draw("recorded", frameAt(rec, t));
    draw("synth", frameAt(syn, t));
    scrub.value = String(Math.round(1000 * t / duration));
    clock.textContent = t.toFixed(2) + " s";
  }
  // The wall clock runs the animation; while the audio really plays, its clock is the master and
  // the wall clock is pulled onto it, so lips and sound stay in sync.
  function now() {
    var w = (performance.now() - wall0) / 1000;
    if (audio && !audio.paused && !audio.ended && audio.currentTime > 0 && Math.abs(audio.currentTime - w) > 0.04) {
      wall0 = performance.now() - audio.currentTime * 1000;
      return audio.currentTime;
    }
    return w;
  }
  function tick() {
    if (!playing) return;
    var time = now();
    if (time >= duration) { playing = false; play.textContent = "play"; show(duration); return; }
    show(time);
    requestAnimationFrame(tick);
  }
  play.addEventListener("click", function () {
    if (playing) {
      playing = false; play.textContent = "play";
      if (audio) audio.pause();
      return;
    }
    if (t >= duration) t = 0;
    playing = true; play.textContent = "pause";
    wall0 = performance.now() - t * 1000;
    if (audio) {
      try { audio.currentTime = t; } catch (e) { /* not loaded yet: the clock runs without it */ }
      var p = audio.play();
      if (p && p.catch) p.catch(function () { /* no audio output (e.g. headless): keep the clock */ });
    }
    requestAnimationFrame(tick);
  });
  scrub.addEventListener("input", function () {
    show(duration * Number(scrub.value) / 1000);
    wall0 = performance.now() - t * 1000;
    if (audio) { try { audio.currentTime = t; } catch (e) { /* ignore */ } }
  });
  window.avdbPlayer = { show: show, duration: duration, state: function () {
    return { t: t, playing: playing, profile: document.getElementById("lower-synth").getAttribute("d"),
      lip: mid ? null : document.getElementById("lip-synth").getAttribute("d") }; } };
  var at = /^#t=([0-9.]+)$/.exec(location.hash);       // a link to a moment: take.html#t=1.25
  show(at ? Number(at[1]) : 0);
  if (location.hash === "#autotest") {
    var watched = mid ? "lower-recorded" : "lip-recorded";
    var first = document.getElementById(watched).getAttribute("d");
    var firstProfile = document.getElementById("lower-recorded").getAttribute("d");
    play.click();
    setTimeout(function () {
      var out = document.createElement("pre");
      out.id = "autotest";
      out.textContent = JSON.stringify({ first: first, later: document.getElementById(watched).getAttribute("d"),
        firstProfile: firstProfile, laterProfile: document.getElementById("lower-recorded").getAttribute("d"),
        midsagittal: mid, inner: mid ? null : document.getElementById("inner-recorded").getAttribute("d"),
        t: t, playing: playing, errors: errors.textContent });
      document.body.appendChild(out);
    }, 700);
  }
})();

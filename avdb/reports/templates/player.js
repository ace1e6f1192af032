// avdb lip/jaw player: front view (outer and inner lips, jaw) and profile (lips and jaw, so that
// protrusion shows), moved by FAP streams x FAPU, in sync with the take's audio. A midsagittal
// capture (no lateral FDPs) is drawn in profile only. Plain JavaScript, no network.
(function () {
  "use strict";
  var errors = document.getElementById("errors");
  window.addEventListener("error", function (e) { errors.hidden = false; errors.textContent += e.message + "\n"; });
  var data = JSON.parse(document.getElementById("player-data").textContent);
  // The face geometry is avdb.render.face's (the video's and the .glb's), sent as JSON: FAPs x FAPU
  // move the FDPs, controls follow the FDPs (matrix A), drawn points follow the controls (W).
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
  function controls(faps) {
    var fd = G.fdps.map(function () { return [0, 0, 0]; });
    if (faps) data.fap_ids.forEach(function (id, j) {
      var row = data.table[String(id)], v = faps[j], k = G.fdps.indexOf(row[0]);
      if (v === null || k < 0) return;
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
  // screen coordinates: front (x, -y) with the face's left on the viewer's right; profile (z, -y)
  function path(pts, ax, closed) {
    return "M" + pts.map(function (p) { return p[ax].toFixed(2) + "," + (-p[1]).toFixed(2); }).join(" L") + (closed ? " Z" : "");
  }
  function fit(svg, outlines, ax) {
    if (!svg || !svg.setAttribute) return;
    var zero = controls(null), xs = [], ys = [];
    outlines.forEach(function (o) { posed(o, zero).forEach(function (p) { xs.push(p[ax]); ys.push(-p[1]); }); });
    var x0 = Math.min.apply(null, xs), x1 = Math.max.apply(null, xs), y0 = Math.min.apply(null, ys), y1 = Math.max.apply(null, ys);
    var size = 1.2 * Math.max(x1 - x0, y1 - y0), cx = (x0 + x1) / 2, cy = (y0 + y1) / 2 + 0.05 * size;
    svg.setAttribute("viewBox", [cx - size / 2, cy - size / 2, size, size].map(function (v) { return v.toFixed(1); }).join(" "));
  }
  var front = {}, profile = {};
  G.front.forEach(function (o) { front[o.name] = o; });
  G.profile.forEach(function (o) { profile[o.name] = o; });
  ["recorded", "synth"].forEach(function (which) {
    fit(document.getElementById("front-" + which), G.front, 0);
    fit(document.getElementById("profile-" + which), G.profile, 2);
  });
  function set(id, d) { var el = document.getElementById(id); if (el) el.setAttribute("d", d); }
  function draw(which, faps) {
    var D = controls(faps);
    if (!mid) {
      set("lip-" + which, path(posed(front.outer_lips, D), 0, true));
      set("inner-" + which, path(posed(front.inner_lips, D), 0, true));
      set("jaw-" + which, path(posed(front.jaw, D), 0, false));
      set("nose-" + which, path(posed(front.nose, D), 0, false));
    }
    var up = posed(profile.upper, D), low = posed(profile.lower, D);
    set("upper-" + which, path(up, 2, false));
    set("lower-" + which, path(low, 2, false));
    set("gap-" + which, path(up.slice(-3).concat(low.slice(0, 3)), 2, true));
  }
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

// avdb lip/jaw player: a 2-D front view moved by FAP streams x FAPU, in sync with the take's audio.
// Plain JavaScript, no network. Screen x = MPEG-4 x (the face's left is the viewer's right), y up.
(function () {
  "use strict";
  var errors = document.getElementById("errors");
  window.addEventListener("error", function (e) { errors.hidden = false; errors.textContent += e.message + "\n"; });
  var data = JSON.parse(document.getElementById("player-data").textContent);
  var DEFAULT = { "2.1": [0, -62, -6], "8.1": [0, -25, 2], "8.2": [0, -36, 1], "8.3": [25, -31, -9],
    "8.4": [-25, -31, -9], "8.5": [12, -26.5, 0.5], "8.6": [-12, -26.5, 0.5], "8.7": [12, -35, -0.5],
    "8.8": [-12, -35, -0.5] };
  var OUTER = ["8.4", "8.6", "8.1", "8.5", "8.3", "8.7", "8.2", "8.8"];
  var fapu = { MNS: data.fapu.MNS || 30 / 1024, MW: data.fapu.MW || 50 / 1024 };
  function neutral(fdp) { return data.neutral[fdp] || DEFAULT[fdp]; }
  var centre = neutral("8.1"), origin = [0, (neutral("8.1")[1] + neutral("2.1")[1]) / 2];
  function frameAt(stream, t) {
    var ts = stream.t, n = ts.length;
    if (!n) return null;
    var lo = 0, hi = n - 1;
    if (t <= ts[0]) return stream.faps[0];
    if (t >= ts[n - 1]) return stream.faps[n - 1];
    while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (ts[mid] <= t) lo = mid; else hi = mid; }
    var w = (t - ts[lo]) / (ts[hi] - ts[lo]), a = stream.faps[lo], b = stream.faps[hi], out = [];
    for (var j = 0; j < a.length; j++) out.push(a[j] === null || b[j] === null ? null : a[j] + w * (b[j] - a[j]));
    return out;
  }
  function positions(faps) {
    var pos = {}, fdp;
    for (fdp in DEFAULT) pos[fdp] = neutral(fdp).slice();
    if (!faps) return pos;
    data.fap_ids.forEach(function (id, j) {
      var row = data.table[String(id)], v = faps[j];
      if (v === null || !pos[row[0]]) return;
      pos[row[0]][row[2]] += row[3] * v * fapu[row[1]];
    });
    return pos;
  }
  function pt(p) { return (p[0] - origin[0]).toFixed(2) + "," + (-(p[1] - origin[1])).toFixed(2); }
  function draw(which, faps) {
    var pos = positions(faps);
    var d = "M" + OUTER.map(function (f) { return pt(pos[f]); }).join(" L") + " Z";
    document.getElementById("lip-" + which).setAttribute("d", d);
    var c = pos["2.1"], l = pos["8.3"], r = pos["8.4"];
    var jl = [l[0] + 14, l[1] - 4], jr = [r[0] - 14, r[1] - 4];
    document.getElementById("jaw-" + which).setAttribute("d",
      "M" + pt(jr) + " Q" + pt([jr[0] + 4, c[1]]) + " " + pt(c) + " Q" + pt([jl[0] - 4, c[1]]) + " " + pt(jl));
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
    return { t: t, playing: playing, lip: document.getElementById("lip-synth").getAttribute("d") }; } };
  show(0);
  if (location.hash === "#autotest") {
    var first = document.getElementById("lip-recorded").getAttribute("d");
    play.click();
    setTimeout(function () {
      var out = document.createElement("pre");
      out.id = "autotest";
      out.textContent = JSON.stringify({ first: first, later: document.getElementById("lip-recorded").getAttribute("d"),
        t: t, playing: playing, errors: errors.textContent });
      document.body.appendChild(out);
    }, 700);
  }
})();

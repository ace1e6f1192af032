// avdb face drawing, shared by the report's player (player.js) and the live page (avdb/live/page/live.js):
// avdb.render.face's geometry (the video's and the .glb's, sent as JSON) posed by FAPs x FAPU — the FAPs move
// the FDPs, controls follow the FDPs (matrix A), drawn points follow the controls (W) — and drawn as SVG paths,
// front (x, -y; the face's left on the viewer's right) and profile (z, -y). Plain JavaScript, no network.
// avdbFace(G, data, fapu, scale) → {fitViews(suffix), draw(suffix, faps, midsagittal)}; data holds fap_ids and
// table (FAP id → [FDP, FAPU, axis, sign]), the paths have ids lip-, inner-, jaw-, nose-, upper-, lower- and
// gap- followed by the suffix, the SVGs front- and profile-.
window.avdbFace = function (G, data, fapu, scale) {
  "use strict";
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
  // the inner lips' centre points (key points 2 and 6 of the inner outline, per_segment points apart)
  var per = front.inner_lips ? front.inner_lips.v0.length / 8 : 0, TOP = 2 * per, BOTTOM = 6 * per;
  function set(id, d) { var el = document.getElementById(id); if (el) el.setAttribute("d", d); }
  return {
    fitViews: function (suffix) {
      fit(document.getElementById("front-" + suffix), G.front, 0);
      fit(document.getElementById("profile-" + suffix), G.profile, 2);
    },
    // Pose the face by one frame of FAPs (null: the neutral face) and draw it; midsagittal: profile only.
    // Returns the drawn lip opening (inner lip centres apart, template face units; null in profile only).
    draw: function (suffix, faps, midsagittal) {
      var D = controls(faps), gap = null;
      if (!midsagittal) {
        var inner = posed(front.inner_lips, D);
        set("lip-" + suffix, path(posed(front.outer_lips, D), 0, true));
        set("inner-" + suffix, path(inner, 0, true));
        set("jaw-" + suffix, path(posed(front.jaw, D), 0, false));
        set("nose-" + suffix, path(posed(front.nose, D), 0, false));
        gap = inner[TOP][1] - inner[BOTTOM][1];
      }
      var up = posed(profile.upper, D), low = posed(profile.lower, D);
      set("upper-" + suffix, path(up, 2, false));
      set("lower-" + suffix, path(low, 2, false));
      set("gap-" + suffix, path(up.slice(-3).concat(low.slice(0, 3)), 2, true));
      return gap;
    }
  };
};

(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("ng-data").textContent);
  var canvas = document.getElementById("ng-canvas");
  var ctx = canvas.getContext("2d");
  var tip = document.getElementById("ng-tip");
  var BG = [30, 32, 38], NEAR = 1e-3, FOV = 45 * Math.PI / 180;
  var show = { points: true, normals: false, plane: true, rejected: false, checked: false };
  var state = { highlighted: null, hoverRejected: null };
  var api = window.normalgraspViewer = {
    ready: false, frames: 0, grippersDrawn: 0, rejectedDrawn: 0, checkedDrawn: 0, pointsDrawn: 0,
    grasps: D.grasps.length, rejected: D.rejected.length, highlighted: null,
    highlight: function (rank) { setHighlight(rank); },
    showRejected: function (on) { setToggle("rejected", !!on); },
    showChecked: function (on) { setToggle("checked", !!on); }
  };

  function decode(text, Type) {
    var bin = atob(text), bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }
  function abgr(c) { return (255 << 24 | c[2] << 16 | c[1] << 8 | c[0]) >>> 0; }
  function css(c) { return "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")"; }
  function mix(c, d, t) { return [c[0] + (d[0] - c[0]) * t | 0, c[1] + (d[1] - c[1]) * t | 0, c[2] + (d[2] - c[2]) * t | 0]; }

  // --- the cloud: positions (m, view frame), packed colours, optional normals
  var P = D.points, nPoints = 0, pxyz = null, pcol = null, pnormal = null;
  if (P) {
    var q = decode(P.xyz, Uint16Array), rgb = decode(P.rgb, Uint8Array);
    nPoints = P.count;
    pxyz = new Float32Array(3 * nPoints);
    pcol = new Uint32Array(nPoints);
    for (var i = 0; i < nPoints; i++) {
      for (var a = 0; a < 3; a++) pxyz[3 * i + a] = P.origin[a] + q[3 * i + a] * P.scale[a];
      pcol[i] = abgr([rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]]);
    }
    if (P.normals) pnormal = decode(P.normals, Int8Array);
  }

  // --- camera: turntable about the view frame's z axis
  var cam = {};
  function resetView() {
    cam.az = D.view.azimuth * Math.PI / 180;
    cam.el = D.view.elevation * Math.PI / 180;
    cam.dist = D.view.distance;
    cam.target = [0, 0, 0];
  }
  function basis() {
    var ce = Math.cos(cam.el), se = Math.sin(cam.el), ca = Math.cos(cam.az), sa = Math.sin(cam.az);
    var f = [-ce * ca, -ce * sa, -se], r = [-sa, ca, 0];
    var u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
    var e = [cam.target[0] - cam.dist * f[0], cam.target[1] - cam.dist * f[1], cam.target[2] - cam.dist * f[2]];
    return { f: f, r: r, u: u, e: e, focal: 0.5 * canvas.height / Math.tan(FOV / 2), cx: 0.5 * canvas.width, cy: 0.5 * canvas.height };
  }
  // screen x, y (px) and 1/depth of a view-frame point, or null behind the near plane
  function project(B, x, y, z) {
    var dx = x - B.e[0], dy = y - B.e[1], dz = z - B.e[2];
    var zc = dx * B.f[0] + dy * B.f[1] + dz * B.f[2];
    if (zc < NEAR) return null;
    var w = 1 / zc;
    return [B.cx + B.focal * w * (dx * B.r[0] + dy * B.r[1] + dz * B.r[2]),
            B.cy - B.focal * w * (dx * B.u[0] + dy * B.u[1] + dz * B.u[2]), w];
  }

  // --- software raster: colour and 1/depth buffers
  var W = 0, H = 0, image = null, color32 = null, depth = null;
  function resize() {
    var rect = canvas.getBoundingClientRect();
    W = canvas.width = Math.max(1, Math.round(rect.width));
    H = canvas.height = Math.max(1, Math.round(rect.height));
    image = ctx.createImageData(W, H);
    color32 = new Uint32Array(image.data.buffer);
    depth = new Float32Array(W * H);
    requestDraw();
  }
  function triangle(a, b, c, col, alpha) {
    var minX = Math.max(0, Math.floor(Math.min(a[0], b[0], c[0]))), maxX = Math.min(W - 1, Math.ceil(Math.max(a[0], b[0], c[0])));
    var minY = Math.max(0, Math.floor(Math.min(a[1], b[1], c[1]))), maxY = Math.min(H - 1, Math.ceil(Math.max(a[1], b[1], c[1])));
    var area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if (minX > maxX || minY > maxY || Math.abs(area) < 1e-9) return 0;
    var inv = 1 / area, n = 0, packed = abgr(col);
    for (var y = minY; y <= maxY; y++) {
      var py = y + 0.5;
      for (var x = minX; x <= maxX; x++) {
        var px = x + 0.5;
        var w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) * inv;
        var w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) * inv;
        var w2 = 1 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        var iz = w0 * a[2] + w1 * b[2] + w2 * c[2], k = y * W + x;
        if (iz <= depth[k]) continue;
        if (alpha < 1) {
          var o = 4 * k, d = image.data;
          d[o] += (col[0] - d[o]) * alpha; d[o + 1] += (col[1] - d[o + 1]) * alpha; d[o + 2] += (col[2] - d[o + 2]) * alpha;
        } else {
          depth[k] = iz; color32[k] = packed;
        }
        n++;
      }
    }
    return n;
  }
  function line(a, b, packed) {
    var steps = Math.ceil(Math.max(Math.abs(b[0] - a[0]), Math.abs(b[1] - a[1]), 1)), n = 0;
    if (steps > 4 * (W + H)) return 0;
    for (var s = 0; s <= steps; s++) {
      var t = s / steps, x = Math.round(a[0] + (b[0] - a[0]) * t), y = Math.round(a[1] + (b[1] - a[1]) * t);
      if (x < 0 || y < 0 || x >= W || y >= H) continue;
      var iz = (a[2] + (b[2] - a[2]) * t) * 1.002, k = y * W + x;
      if (iz < depth[k]) continue;
      depth[k] = iz; color32[k] = packed; n++;
    }
    return n;
  }

  var FACES = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
  var EDGES = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]];
  function corner(cs, box, i) { var o = 24 * box + 3 * i; return [cs[o], cs[o + 1], cs[o + 2]]; }
  // five shaded boxes; returns the number of pixels written
  function solidGripper(B, cs, col) {
    var n = 0, light = [-B.f[0] + 0.4 * B.u[0], -B.f[1] + 0.4 * B.u[1], -B.f[2] + 0.4 * B.u[2]];
    var ll = Math.hypot(light[0], light[1], light[2]);
    for (var box = 0; box < 5; box++) {
      var pr = [];
      for (var i = 0; i < 8; i++) { var c = corner(cs, box, i); pr.push(project(B, c[0], c[1], c[2])); }
      for (var f = 0; f < 6; f++) {
        var F = FACES[f], p0 = corner(cs, box, F[0]), p1 = corner(cs, box, F[1]), p2 = corner(cs, box, F[2]);
        var e1 = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]], e2 = [p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]];
        var nn = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        var toEye = (B.e[0] - p0[0]) * nn[0] + (B.e[1] - p0[1]) * nn[1] + (B.e[2] - p0[2]) * nn[2];
        if (toEye <= 0) continue;
        if (!pr[F[0]] || !pr[F[1]] || !pr[F[2]] || !pr[F[3]]) continue;
        var shade = 0.4 + 0.6 * Math.max(0, (nn[0] * light[0] + nn[1] * light[1] + nn[2] * light[2]) / (Math.hypot(nn[0], nn[1], nn[2]) * ll));
        var sc = [col[0] * shade | 0, col[1] * shade | 0, col[2] * shade | 0];
        n += triangle(pr[F[0]], pr[F[1]], pr[F[2]], sc, 1) + triangle(pr[F[0]], pr[F[2]], pr[F[3]], sc, 1);
      }
    }
    return n;
  }
  // the edges of every box of cs (24 numbers a box); returns the number of pixels written
  function wireGripper(B, cs, packed) {
    var n = 0;
    for (var box = 0; box < cs.length / 24; box++) {
      for (var e = 0; e < 12; e++) {
        var a = corner(cs, box, EDGES[e][0]), b = corner(cs, box, EDGES[e][1]);
        var pa = project(B, a[0], a[1], a[2]), pb = project(B, b[0], b[1], b[2]);
        if (pa && pb) n += line(pa, pb, packed);
      }
    }
    return n;
  }
  // edges drawn over everything on the 2-D context, for the selected grasp
  function outline(B, cs, style, width) {
    ctx.strokeStyle = style; ctx.lineWidth = width; ctx.beginPath();
    for (var box = 0; box < 5; box++) {
      for (var e = 0; e < 12; e++) {
        var a = corner(cs, box, EDGES[e][0]), b = corner(cs, box, EDGES[e][1]);
        var pa = project(B, a[0], a[1], a[2]), pb = project(B, b[0], b[1], b[2]);
        if (pa && pb) { ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); }
      }
    }
    ctx.stroke();
  }

  function drawPoints(B) {
    var n = 0, size0 = P.spacing * B.focal;
    for (var i = 0; i < nPoints; i++) {
      var x = pxyz[3 * i], y = pxyz[3 * i + 1], z = pxyz[3 * i + 2];
      var dx = x - B.e[0], dy = y - B.e[1], dz = z - B.e[2];
      var zc = dx * B.f[0] + dy * B.f[1] + dz * B.f[2];
      if (zc < NEAR) continue;
      var w = 1 / zc;
      var sx = (B.cx + B.focal * w * (dx * B.r[0] + dy * B.r[1] + dz * B.r[2])) | 0;
      var sy = (B.cy - B.focal * w * (dx * B.u[0] + dy * B.u[1] + dz * B.u[2])) | 0;
      var s = Math.min(6, Math.max(1, Math.round(size0 * w * 1.2)));
      var x0 = sx - (s >> 1), y0 = sy - (s >> 1), hit = false;
      for (var yy = Math.max(0, y0); yy < Math.min(H, y0 + s); yy++) {
        for (var xx = Math.max(0, x0); xx < Math.min(W, x0 + s); xx++) {
          var k = yy * W + xx;
          if (w > depth[k]) { depth[k] = w; color32[k] = pcol[i]; hit = true; }
        }
      }
      if (hit) n++;
    }
    return n;
  }
  function drawNormals(B) {
    var stride = P.normalStride, len = P.normalLength / 127, packed = abgr([255, 120, 220]);
    for (var j = 0; j * stride < nPoints; j++) {
      var i = j * stride, x = pxyz[3 * i], y = pxyz[3 * i + 1], z = pxyz[3 * i + 2];
      var a = project(B, x, y, z);
      var b = project(B, x + len * pnormal[3 * j], y + len * pnormal[3 * j + 1], z + len * pnormal[3 * j + 2]);
      if (a && b) line(a, b, packed);
    }
  }
  function drawPlane(B) {
    var q = D.plane.map(function (c) { return project(B, c[0], c[1], c[2]); });
    if (q.some(function (p) { return !p; })) return;
    triangle(q[0], q[1], q[2], [150, 180, 230], 0.22);
    triangle(q[0], q[2], q[3], [150, 180, 230], 0.22);
    var packed = abgr([120, 150, 200]);
    for (var i = 0; i < 4; i++) line(q[i], q[(i + 1) % 4], packed);
  }

  var pending = false;
  function requestDraw() {
    if (pending) return;
    pending = true;
    window.requestAnimationFrame(function () { pending = false; draw(); });
  }
  function draw() {
    var B = basis();
    color32.fill(abgr(BG));
    depth.fill(0);
    api.pointsDrawn = P && show.points ? drawPoints(B) : 0;
    if (pnormal && show.normals) drawNormals(B);
    // the highlighted gripper is drawn last, tested against the points only, so that the
    // (dimmed) others never hide it
    var drawn = 0, h = state.highlighted, pointsDepth = h === null ? null : depth.slice();
    D.grasps.forEach(function (g) {
      if (g.rank === h) return;
      if (solidGripper(B, g.corners, h === null ? g.color : mix(g.color, BG, 0.65)) > 0) drawn++;
    });
    if (h !== null) {
      var grippersDepth = depth;
      depth = pointsDepth;
      if (solidGripper(B, D.grasps[h - 1].corners, D.grasps[h - 1].color) > 0) drawn++;
      for (var k = 0; k < depth.length; k++) if (grippersDepth[k] > depth[k]) depth[k] = grippersDepth[k];
    }
    var rejectedDrawn = 0;
    if (show.rejected) {
      D.rejected.forEach(function (g) { if (wireGripper(B, g.corners, abgr(g.color)) > 0) rejectedDrawn++; });
    }
    // the volumes the collision test kept clear: the palm's path and the fingers swept in, with margins
    var checkedDrawn = 0;
    if (show.checked) {
      D.grasps.forEach(function (g) {
        if (g.checked && (h === null || g.rank === h) && wireGripper(B, g.checked, abgr(mix(g.color, [255, 255, 255], 0.5))) > 0) checkedDrawn++;
      });
    }
    if (D.plane && show.plane) drawPlane(B);
    ctx.putImageData(image, 0, 0);
    if (state.highlighted !== null) outline(B, D.grasps[state.highlighted - 1].corners, "#ffffff", 2);
    if (show.rejected && state.hoverRejected !== null) outline(B, D.rejected[state.hoverRejected].corners, "#ff6060", 2);
    api.grippersDrawn = drawn;
    api.rejectedDrawn = rejectedDrawn;
    api.checkedDrawn = checkedDrawn;
    api.frames++;
    api.ready = true;
  }

  // --- side panel
  document.getElementById("ng-title").textContent = D.title;
  document.getElementById("ng-meta").textContent = D.grasps.length + " grasps, " + D.rejected.length + " rejected candidates" +
    (P ? ", " + P.count.toLocaleString() + " of " + D.pointsTotal.toLocaleString() + " points" : ", no cloud");
  var toggles = document.getElementById("ng-toggles"), boxes = {};
  function addToggle(key, label, enabled) {
    if (!enabled) return;
    var el = document.createElement("label"), input = document.createElement("input");
    input.type = "checkbox"; input.checked = show[key]; input.id = "ng-toggle-" + key;
    input.addEventListener("change", function () { setToggle(key, input.checked); });
    el.appendChild(input); el.appendChild(document.createTextNode(" " + label));
    toggles.appendChild(el); boxes[key] = input;
  }
  function setToggle(key, on) {
    show[key] = on;
    if (boxes[key]) boxes[key].checked = on;
    if (key === "rejected") document.getElementById("ng-rejected-box").hidden = !on;
    requestDraw();
  }
  addToggle("points", "points", !!P);
  addToggle("normals", "normals", !!pnormal);
  addToggle("plane", "table plane", !!D.plane);
  addToggle("rejected", "rejected candidates (" + D.rejected.length + ")", D.rejected.length > 0);
  addToggle("checked", "checked volume (palm path, swept fingers, margins)", D.grasps.some(function (g) { return !!g.checked; }));

  function swatch(c) { var s = document.createElement("span"); s.className = "ng-sw"; s.style.background = css(c); return s; }
  var list = document.getElementById("ng-list"), items = [];
  D.grasps.forEach(function (g) {
    var li = document.createElement("li");
    li.className = "ng-grasp"; li.dataset.rank = g.rank;
    li.title = g.band + " band";
    li.appendChild(swatch(g.color));
    li.appendChild(document.createTextNode("#" + g.rank + "  " + g.score.toFixed(3) + "  " + g.widthMm.toFixed(1) + " mm"));
    li.addEventListener("click", function () { setHighlight(state.highlighted === g.rank ? null : g.rank); });
    list.appendChild(li); items.push(li);
  });
  if (!D.grasps.length) {
    var none = document.createElement("li");
    none.className = "ng-empty"; none.textContent = "no grasp" + (D.reason ? ": " + D.reason : "");
    list.appendChild(none);
  }
  var rlist = document.getElementById("ng-rejected-list");
  D.rejected.forEach(function (g, i) {
    var li = document.createElement("li");
    li.className = "ng-reject"; li.dataset.index = i; li.dataset.reason = g.reason;
    li.appendChild(swatch(g.color));
    li.appendChild(document.createTextNode(g.score.toFixed(3) + "  " + g.reason));
    li.addEventListener("mouseenter", function () { state.hoverRejected = i; requestDraw(); });
    li.addEventListener("mouseleave", function () { state.hoverRejected = null; requestDraw(); });
    rlist.appendChild(li);
  });
  var legend = document.getElementById("ng-legend");
  D.bands.forEach(function (b) {
    var d = document.createElement("div");
    d.appendChild(swatch(b.color));
    d.appendChild(document.createTextNode(b.name + (b.above === null ? "" : " > " + b.above.toFixed(2))));
    legend.appendChild(d);
  });
  D.reasons.forEach(function (r) {
    var d = document.createElement("div");
    d.appendChild(swatch(r.color));
    d.appendChild(document.createTextNode("rejected: " + r.name));
    legend.appendChild(d);
  });
  function setHighlight(rank) {
    state.highlighted = rank >= 1 && rank <= D.grasps.length ? rank : null;
    api.highlighted = state.highlighted;
    items.forEach(function (li, i) { li.classList.toggle("ng-on", i + 1 === state.highlighted); });
    requestDraw();
  }

  // --- interaction
  var drag = null;
  canvas.addEventListener("contextmenu", function (ev) { ev.preventDefault(); });
  canvas.addEventListener("mousedown", function (ev) {
    drag = { x: ev.clientX, y: ev.clientY, moved: false, pan: ev.shiftKey || ev.button === 2 };
    canvas.style.cursor = "grabbing";
  });
  window.addEventListener("mouseup", function (ev) {
    if (drag && !drag.moved && ev.target === canvas) {
      var hit = pick(ev);
      if (hit && hit.kind === "grasp") setHighlight(state.highlighted === hit.index + 1 ? null : hit.index + 1);
    }
    drag = null;
    canvas.style.cursor = "grab";
  });
  window.addEventListener("mousemove", function (ev) {
    if (!drag) { hover(ev); return; }
    var dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 2) drag.moved = true;
    drag.x = ev.clientX; drag.y = ev.clientY;
    if (drag.pan) {
      var B = basis(), s = cam.dist / B.focal;
      for (var a = 0; a < 3; a++) cam.target[a] += s * (-dx * B.r[a] + dy * B.u[a]);
    } else {
      cam.az -= dx * 0.008;
      cam.el = Math.max(-1.55, Math.min(1.55, cam.el + dy * 0.008));
    }
    tip.hidden = true;
    requestDraw();
  });
  canvas.addEventListener("wheel", function (ev) {
    ev.preventDefault();
    cam.dist = Math.max(0.01, Math.min(50 * D.view.radius, cam.dist * Math.exp(ev.deltaY * 0.001)));
    requestDraw();
  }, { passive: false });
  canvas.addEventListener("dblclick", function () { resetView(); requestDraw(); });
  document.getElementById("ng-reset").addEventListener("click", function () { resetView(); requestDraw(); });
  window.addEventListener("resize", resize);

  // nearest grasp (or shown rejected candidate) centre within 14 px of the mouse
  function pick(ev) {
    var rect = canvas.getBoundingClientRect(), mx = ev.clientX - rect.left, my = ev.clientY - rect.top;
    var B = basis(), best = null, bestD = 14 * 14;
    function test(g, kind, index) {
      var p = project(B, g.centre[0], g.centre[1], g.centre[2]);
      if (!p) return;
      var d = (p[0] - mx) * (p[0] - mx) + (p[1] - my) * (p[1] - my);
      if (d < bestD) { bestD = d; best = { kind: kind, index: index, x: mx, y: my }; }
    }
    D.grasps.forEach(function (g, i) { test(g, "grasp", i); });
    if (show.rejected) D.rejected.forEach(function (g, i) { test(g, "rejected", i); });
    return best;
  }
  function hover(ev) {
    var hit = ev.target === canvas ? pick(ev) : null;
    if (!hit) { tip.hidden = true; return; }
    var text;
    if (hit.kind === "grasp") {
      var g = D.grasps[hit.index];
      text = "#" + g.rank + "  score " + g.score.toFixed(3) + " (" + g.band + ")  width " + g.widthMm.toFixed(1) + " mm";
    } else {
      var r = D.rejected[hit.index];
      text = "rejected: " + r.reason + "  score " + r.score.toFixed(3);
    }
    tip.textContent = text;
    tip.style.left = (hit.x + 12) + "px"; tip.style.top = (hit.y + 12) + "px";
    tip.hidden = false;
  }

  resetView();
  resize();
  draw();
})();

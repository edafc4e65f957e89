"""A self-contained interactive HTML view of a :class:`~.scene.Scene`.

The page holds its data as inline JSON and its renderer as inline JavaScript: a small
software rasteriser on a 2-D canvas (points and gripper boxes with a depth buffer,
wireframes, a translucent table quad), so it needs neither a network nor a GPU.
Drag to orbit, shift-drag or right-drag to pan, wheel to zoom, double-click to reset.

For tests and scripting the page sets ``window.normalgraspViewer`` with ``ready``,
``grippersDrawn`` (kept grippers with at least one visible pixel in the last frame),
``rejectedDrawn``, ``pointsDrawn``, ``frames``, ``highlighted`` (rank, 1-based, or null) and
the methods ``highlight(rank | null)`` and ``showRejected(bool)``.
"""

from __future__ import annotations

import base64
import html
import json

import numpy as np

from ..errors import InputError
from ..io import write_atomic
from ..ranking import BANDS
from .scene import (REASON_COLORS, TABLE_BAND_M, Scene, box_corners, point_colors, point_spacing, subsample, table_z,
                    view_direction, world2view)

MAX_POINTS = 60_000
MAX_NORMALS = 4_000
NORMAL_LENGTH_M = 0.01
PLANE_MARGIN_M = 0.03


def write_html(scene: Scene, path, max_points: int = MAX_POINTS) -> None:
    """Write the interactive view of ``scene`` to ``path`` (atomically); at most ``max_points`` points."""
    text = html_document(scene, max_points)
    write_atomic(path, lambda f: f.write(text.encode("utf-8")))


def html_document(scene: Scene, max_points: int = MAX_POINTS) -> str:
    """The HTML page of ``scene`` as a string, with at most ``max_points`` cloud points."""
    if max_points < 1:
        raise InputError(f"max_points must be >= 1, got {max_points}")
    data = json.dumps(_payload(scene, max_points), separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    title = html.escape(f"normalgrasp: {scene.title}")
    return _PAGE.replace("@TITLE@", title).replace("@STYLE@", _STYLE).replace("@DATA@", data).replace("@SCRIPT@", _SCRIPT)


def _payload(scene: Scene, max_points: int) -> dict:
    """The page's data, lengths in metres in the view frame of :func:`~.scene.world2view`."""
    to_view = world2view(scene)
    R, t = to_view[:3, :3], to_view[:3, 3]

    def view(points_world):
        return np.asarray(points_world).reshape(-1, 3) @ R.T + t

    corners = view(box_corners(scene.gripper, scene.grasps2world, scene.openings)).reshape(-1, 5 * 8 * 3)
    rejected = view(box_corners(scene.gripper, scene.rejected2world, scene.rejected_openings)).reshape(-1, 5 * 8 * 3)
    grasps = [{
        "rank": i + 1, "score": round(float(scene.scores[i]), 4), "band": b,
        "widthMm": round(1000 * float(scene.widths[i]), 1), "color": _rgb255(c),
        "centre": _rounded(view(scene.grasps2world[i, :3, 3])[0]), "corners": _rounded(corners[i]),
    } for i, (b, c) in enumerate(zip(scene.bands, scene.band_colors))]
    rejects = [{
        "score": round(float(scene.rejected_scores[i]), 4), "reason": scene.rejected_reasons[i],
        "color": _rgb255(c), "centre": _rounded(view(scene.rejected2world[i, :3, 3])[0]), "corners": _rounded(rejected[i]),
    } for i, c in enumerate(scene.rejected_colors)]
    points, total = None, 0
    if scene.points_world is not None and len(scene.points_world):
        total = len(scene.points_world)
        keep = subsample(total, max_points)
        points = _points_payload(scene, view(scene.points_world[keep]), keep)
    focus = corners.reshape(-1, 3) if len(corners) else (
        np.percentile(points_xyz(points), [2, 98], axis=0) if points else np.zeros((1, 3)))
    radius = max(float(np.max(np.linalg.norm(focus, axis=1))), 0.05)
    azimuth, elevation = view_direction(scene, to_view)
    return {
        "title": scene.title,
        "reason": scene.reason,
        "grasps": grasps,
        "rejected": rejects,
        "points": points,
        "pointsTotal": total,
        "plane": _plane_quad(scene, to_view, points, radius),
        "view": {"azimuth": azimuth, "elevation": elevation, "distance": 2.6 * radius, "radius": radius},
        "bands": [{"name": name, "color": _rgb255(rgb), "above": None if not np.isfinite(low) else low}
                  for low, name, rgb in BANDS],
        "reasons": [{"name": name, "color": _rgb255(rgb)} for name, rgb in REASON_COLORS.items()],
    }


def _points_payload(scene: Scene, xyz_view: np.ndarray, keep: np.ndarray) -> dict:
    """Points (m, view frame) quantised to uint16 on their bounding box, colours as uint8 (the
    table's grey, see :func:`~.scene.point_colors`), a subsample of normals as int8, and a splat
    size from the mean point spacing."""
    to_view = world2view(scene)
    lo, hi = xyz_view.min(axis=0), xyz_view.max(axis=0)
    scale = np.maximum(hi - lo, 1e-9) / 65535.0
    q = np.round((xyz_view - lo) / scale).astype("<u2")
    colors = None if scene.colors is None else np.asarray(scene.colors)[keep]
    rgb, _ = point_colors(xyz_view, colors, table_z(scene, to_view))
    rgb8 = np.clip(np.round(255 * rgb), 0, 255).astype(np.uint8)
    out = {
        "count": int(len(q)), "origin": _rounded(lo, 6), "scale": [float(s) for s in scale],
        "xyz": _b64(q), "rgb": _b64(rgb8), "spacing": point_spacing(xyz_view),
        "normals": None, "normalStride": 0, "normalLength": NORMAL_LENGTH_M,
    }
    if scene.normals_world is not None:
        stride = max(1, -(-len(q) // MAX_NORMALS))
        normals = np.asarray(scene.normals_world)[keep[::stride]] @ to_view[:3, :3].T
        out["normals"] = _b64(np.clip(np.round(127 * normals), -127, 127).astype(np.int8))
        out["normalStride"] = stride
    return out


def points_xyz(points: dict) -> np.ndarray:
    """Decode the (n, 3) view-frame points of a payload made by :func:`_points_payload`, metres."""
    q = np.frombuffer(base64.b64decode(points["xyz"]), dtype="<u2").reshape(-1, 3).astype(float)
    return np.asarray(points["origin"]) + q * np.asarray(points["scale"])


def _plane_quad(scene: Scene, to_view: np.ndarray, points: "dict | None", radius: float) -> "list | None":
    """(4, 3) corners of the table quad in the view frame (m), 1 mm below the plane so points
    on it stay in front: the extent of the points on the table plus a margin, else 3 grasp radii."""
    if scene.plane is None:
        return None
    z = table_z(scene, to_view) - 0.001
    xyz = points_xyz(points) if points else np.zeros((0, 3))
    on_plane = xyz[np.abs(xyz[:, 2] - z) < TABLE_BAND_M, :2]
    if len(on_plane) >= 3:
        lo, hi = np.percentile(on_plane, [1, 99], axis=0)
        lo, hi = lo - PLANE_MARGIN_M, hi + PLANE_MARGIN_M
    else:
        lo, hi = np.full(2, -1.5 * radius), np.full(2, 1.5 * radius)
    return [_rounded([x, y, z]) for x, y in ((lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1]))]


def _b64(array: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(array).tobytes()).decode("ascii")


def _rgb255(rgb) -> list:
    return [int(round(255 * float(c))) for c in rgb]


def _rounded(values, digits: int = 5) -> list:
    return [round(float(v), digits) for v in np.ravel(values)]


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@TITLE@</title>
<style>@STYLE@</style>
</head>
<body>
<aside id="ng-side">
  <h1 id="ng-title"></h1>
  <p id="ng-meta"></p>
  <div id="ng-toggles"></div>
  <button id="ng-reset" type="button">reset view</button>
  <h2>Grasps</h2>
  <ol id="ng-list"></ol>
  <div id="ng-legend"></div>
  <div id="ng-rejected-box" hidden>
    <h2>Rejected candidates</h2>
    <ol id="ng-rejected-list"></ol>
  </div>
</aside>
<main id="ng-main">
  <canvas id="ng-canvas"></canvas>
  <div id="ng-tip" hidden></div>
  <div id="ng-help">drag: orbit &middot; shift- or right-drag: pan &middot; wheel: zoom &middot; double-click: reset</div>
</main>
<script type="application/json" id="ng-data">@DATA@</script>
<script>@SCRIPT@</script>
</body>
</html>
"""

_STYLE = """
html, body { margin: 0; height: 100%; font: 13px/1.35 system-ui, sans-serif; background: #1e2026; color: #ddd; }
body { display: flex; }
#ng-side { width: 260px; flex: none; overflow-y: auto; padding: 10px 12px; background: #272a31; box-sizing: border-box; }
#ng-side h1 { font-size: 15px; margin: 0 0 4px; word-break: break-all; }
#ng-side h2 { font-size: 13px; margin: 12px 0 4px; color: #aab; }
#ng-meta { margin: 0 0 8px; color: #99a; }
#ng-toggles label { display: block; cursor: pointer; }
#ng-reset { margin-top: 6px; }
ol { list-style: none; margin: 0; padding: 0; }
li.ng-grasp, li.ng-reject { padding: 2px 4px; cursor: pointer; border-radius: 3px; white-space: nowrap; font-variant-numeric: tabular-nums; }
li.ng-grasp:hover, li.ng-reject:hover { background: #353944; }
li.ng-grasp.ng-on { background: #4a5060; outline: 1px solid #fff; }
li.ng-empty { color: #e99; white-space: normal; }
.ng-sw { display: inline-block; width: 10px; height: 10px; margin-right: 6px; border-radius: 2px; vertical-align: -1px; }
#ng-legend { margin-top: 10px; color: #aab; }
#ng-legend div { white-space: nowrap; }
#ng-main { flex: auto; position: relative; overflow: hidden; }
#ng-canvas { display: block; width: 100%; height: 100%; cursor: grab; }
#ng-tip { position: absolute; pointer-events: none; background: #000c; color: #fff; padding: 3px 6px; border-radius: 3px; white-space: nowrap; }
#ng-help { position: absolute; left: 8px; bottom: 6px; color: #889; font-size: 11px; pointer-events: none; }
"""

_SCRIPT = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("ng-data").textContent);
  var canvas = document.getElementById("ng-canvas");
  var ctx = canvas.getContext("2d");
  var tip = document.getElementById("ng-tip");
  var BG = [30, 32, 38], NEAR = 1e-3, FOV = 45 * Math.PI / 180;
  var show = { points: true, normals: false, plane: true, rejected: false };
  var state = { highlighted: null, hoverRejected: null };
  var api = window.normalgraspViewer = {
    ready: false, frames: 0, grippersDrawn: 0, rejectedDrawn: 0, pointsDrawn: 0,
    grasps: D.grasps.length, rejected: D.rejected.length, highlighted: null,
    highlight: function (rank) { setHighlight(rank); },
    showRejected: function (on) { setToggle("rejected", !!on); }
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
  function wireGripper(B, cs, packed) {
    var n = 0;
    for (var box = 0; box < 5; box++) {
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
    if (D.plane && show.plane) drawPlane(B);
    ctx.putImageData(image, 0, 0);
    if (state.highlighted !== null) outline(B, D.grasps[state.highlighted - 1].corners, "#ffffff", 2);
    if (show.rejected && state.hoverRejected !== null) outline(B, D.rejected[state.hoverRejected].corners, "#ff6060", 2);
    api.grippersDrawn = drawn;
    api.rejectedDrawn = rejectedDrawn;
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
"""

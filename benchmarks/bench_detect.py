"""Detector speed: the thesis-scale tabletop, the dense scenes, the real captures, reference vs fast path, scaling.

    python benchmarks/bench_detect.py                 # thesis scale + dense scenes + real captures + reference ratio
    python benchmarks/bench_detect.py --scaling       # also time vs samples and vs cloud size (table + PNG)
    python benchmarks/bench_detect.py --json out.json
    python benchmarks/bench_detect.py --real-only     # only the real captures, seconds per stage

Prints seconds per stage (median of --repeat runs after one warm-up that compiles the kernels),
candidates evaluated per second, peak memory (RSS high-water mark of this process) and grasps found.
The reference implementation (one candidate at a time, plain numpy) runs on a random subset of the
same candidates; its time per candidate is extrapolated to the full set, and agreement is checked on
the subset (same status, scores within 1e-6).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from normalgrasp import detect, load_cloud, reference, scenes
from normalgrasp.config import DetectorConfig
from normalgrasp.contacts import close_fingers
from normalgrasp.errors import optional
from normalgrasp.io import make_cloud
from normalgrasp.normals import estimate_normals
from normalgrasp.preprocess import preprocess
from normalgrasp.sampling import candidate_frames, desired_normals, sample_points
from normalgrasp.spatial import build_grid

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
THESIS_SAMPLES = 19_200
REAL_CAPTURES = ["gpd/table_mug.pcd", "pcl/table_scene_mug_stereo_textured.pcd"] + [
    f"6dof_graspnet/{n}.npy" for n in ("blue_mug", "cheezit", "mustard", "sugar")]
# the tabletop seen closer up at 640 x 480 (the middle of the 1280 x 960 view of --scaling): objects about
# 0.7 mm apart, as dense as the real captures; and at 960 x 720 over the same field, 0.45 mm apart
DENSE_SCENES = {"dense scene": dict(width=640, height=480, fx=1050.0), "denser scene": dict(width=960, height=720, fx=1575.0)}


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cpu_jiffies():
    """``(steal, total)`` CPU time of this machine since boot (Linux ``/proc/stat``), or None.
    Steal is time the hypervisor gave to other guests while ours were runnable: on a shared VM
    it is why the same run takes 20% longer one minute than the next."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    except (OSError, ValueError):
        return None
    return fields[7], sum(fields)


def steal_percent(before, after):
    if before is None or after is None or after[1] == before[1]:
        return None
    return 100.0 * (after[0] - before[0]) / (after[1] - before[1])


def time_file(path, repeat: int, config: DetectorConfig, **kw):
    """Median seconds per stage of ``detect`` on a file (load included), after one warm-up."""
    runs = []
    for _ in range(repeat + 1):
        t0 = time.perf_counter()
        cloud = load_cloud(path, **kw)
        load = time.perf_counter() - t0
        result = detect(cloud, config=config)
        stages = {s["stage"]: s["seconds"] for s in result.report}
        stages["load"] += load
        stages["total"] = time.perf_counter() - t0
        runs.append((stages, result))
    runs = runs[1:]
    med = {k: float(np.median([r[0][k] for r in runs])) for k in runs[0][0]}
    totals = [r[0]["total"] for r in runs]
    result = runs[-1][1]
    contacts = next(s for s in result.report if s["stage"] == "contacts")
    n_cand = contacts["in"]
    return {"seconds": med, "total_min": float(min(totals)), "total_max": float(max(totals)), "candidates": n_cand, "candidates_per_s": n_cand / med["total"], "grasps": len(result),
            "points": result.report[0]["in"], "samples": next(s["samples"] for s in result.report if s["stage"] == "sampling"),
            "thinned_samples": contacts.get("thinned_samples", 0)}


def reference_ratio(points_camera, camera2world, config: DetectorConfig, subset: int = 300, seed: int = 0):
    """Fast kernel vs reference on the same candidates of one scene."""
    g = config.gripper
    cloud = make_cloud(points_camera, camera2world=camera2world)
    scene = preprocess(cloud.points_world, cloud.camera_position_world, config.preprocess)
    P = np.ascontiguousarray(scene.points_world)
    N = np.ascontiguousarray(estimate_normals(P, cloud.camera_position_world, config.normals))
    rng = np.random.default_rng(seed)
    region = np.flatnonzero(scene.object_mask)
    chosen = region[config.sampling.sample(P[region], rng)]
    S = P[chosen]
    grid = build_grid(P, max(0.01, 0.5 * g.pad_width))
    x, u, v = candidate_frames(desired_normals(grid, P, N, S, 0.5 * g.pad_width), scene.plane.normal, 12, rng)
    widths = config.sampling.resolved_widths(g.max_opening)
    close_fingers(P, N, grid, S[:4], x[:4], u[:4], v[:4], widths, g, config.contacts, 12)  # compile
    t0 = time.perf_counter()
    status, lo, hi, score, *_ = close_fingers(P, N, grid, S, x, u, v, widths, g, config.contacts, 12)
    fast_s = time.perf_counter() - t0
    n_total = status.size
    pairs = [(int(i), int(j)) for i, j in zip(rng.integers(len(S), size=subset), rng.integers(12, size=subset))]
    t0 = time.perf_counter()
    ref = reference.evaluate(P, N, S, x, u, v, widths, g, config.contacts, config.collision, scene.plane, 12, pairs)
    ref_s = time.perf_counter() - t0
    fast_status = np.array([status[i, j] for i, j in pairs])
    same_status = bool(np.array_equal(fast_status, ref["status"]))
    fast_scores = np.array([score[i, j, k] for (i, j, k) in ref["index"]]) if len(ref["index"]) else np.zeros(0)
    max_diff = float(np.max(np.abs(fast_scores - ref["scores"]))) if len(fast_scores) else 0.0
    ref_per_candidate = ref_s / (subset * len(widths))
    return {"candidates": int(n_total), "fast_seconds": fast_s, "reference_seconds_measured": ref_s,
            "reference_candidates_measured": subset * len(widths),
            "reference_seconds_extrapolated": ref_per_candidate * n_total,
            "speed_ratio": ref_per_candidate * n_total / fast_s, "same_status": same_status,
            "max_score_difference": max_diff, "agree": same_status and max_diff <= 1e-6}


def fps_spread(points, count, rng):
    """Coverage radius (max distance of a point to its nearest sample) of voxel vs exact FPS."""
    from scipy.spatial import cKDTree

    out = {}
    for method in ("fps", "voxel"):
        idx = sample_points(points, count, method, np.random.default_rng(0))
        d, _ = cKDTree(points[idx]).query(points)
        out[method] = {"coverage_radius_mm": float(d.max() * 1000), "mean_distance_mm": float(d.mean() * 1000)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scaling", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--png", default="benchmarks/scaling.png")
    ap.add_argument("--real-only", action="store_true", help="only the real captures, with seconds per stage "
                    "(to compare two versions of the code in the same hour: PYTHONPATH=OTHER/src)")
    args = ap.parse_args(argv)
    report = {}
    config = DetectorConfig()
    if args.real_only:
        return real_stages(config, args.repeat)
    points_camera, camera2world = scenes.tabletop(seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        import open3d as o3d

        path = Path(tmp) / "tabletop.ply"
        o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_camera)))
        pose = Path(tmp) / "pose.txt"
        np.savetxt(pose, camera2world)
        thesis = config.replace(sampling={"samples": THESIS_SAMPLES})
        before = cpu_jiffies()
        report["thesis_scale"] = time_file(path, args.repeat, thesis, camera2world=camera2world)
        report["thesis_scale"]["cpu_steal_percent"] = steal_percent(before, cpu_jiffies())
        print(f"thesis scale: {report['thesis_scale']['points']} points, {THESIS_SAMPLES} samples, "
              f"{report['thesis_scale']['candidates']} candidates")
        for k, v in report["thesis_scale"]["seconds"].items():
            print(f"  {k:<11} {v:7.3f} s")
        t = report["thesis_scale"]
        steal = "n/a" if t["cpu_steal_percent"] is None else f"{t['cpu_steal_percent']:.0f}%"
        print(f"  {t['candidates_per_s']:.3g} candidates/s, {t['grasps']} grasps, thesis 90 s -> x{90 / t['seconds']['total']:.0f}; "
              f"total over the {args.repeat} runs {t['total_min']:.3f}-{t['total_max']:.3f} s; CPU stolen by the hypervisor {steal}")
        report["dense"] = dense_scenes(config, tmp, args.repeat, t["seconds"]["total"])
        if args.scaling:
            report["scaling"] = scaling(points_camera, camera2world, config, tmp, args.png)
    report["reference"] = reference_ratio(points_camera, camera2world, config)
    r = report["reference"]
    print(f"reference vs fast (contacts+scores+collision vs contacts+scores kernel): x{r['speed_ratio']:.0f}, "
          f"agree={r['agree']} (max score difference {r['max_score_difference']:.2e})")
    cloud = make_cloud(points_camera, camera2world=camera2world)
    scene = preprocess(cloud.points_world, cloud.camera_position_world, config.preprocess)
    obj = scene.points_world[scene.object_mask]
    report["sampler_spread"] = fps_spread(obj, 2000, np.random.default_rng(0))
    print(f"sampler spread on {len(obj)} object points, 2000 samples: {report['sampler_spread']}")
    if REAL.is_dir():
        before = cpu_jiffies()
        report["real"] = {}
        for name in REAL_CAPTURES:
            res = time_file(REAL / name, args.repeat, config)
            report["real"][name] = res
            print(f"{name:<42} {res['points']:>7} pts {res['samples']:>6} samples {res['seconds']['total']:6.3f} s "
                  f"({res['total_min']:.3f}-{res['total_max']:.3f}) {res['grasps']} grasps")
        report["real_cpu_steal_percent"] = steal_percent(before, cpu_jiffies())
        if report["real_cpu_steal_percent"] is not None:
            print(f"CPU stolen by the hypervisor during the captures: {report['real_cpu_steal_percent']:.0f}%")
    report["peak_memory_mb"] = peak_mb()
    print(f"peak memory {report['peak_memory_mb']:.0f} MB")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


def real_stages(config, repeat: int) -> int:
    """Median seconds per stage of each real capture (:func:`time_file`), one row a capture."""
    if not REAL.is_dir():
        print(f"no real captures at {REAL}", file=sys.stderr)
        return 1
    rows = {name: time_file(REAL / name, repeat, config)["seconds"] for name in REAL_CAPTURES}
    stages = list(next(iter(rows.values())))
    print(f"{'capture':<14}" + "".join(f"{k[:10]:>11}" for k in stages))
    for name, seconds in rows.items():
        print(f"{Path(name).stem[:13]:<14}" + "".join(f"{seconds[k]:11.3f}" for k in stages))
    return 0


def dense_scenes(config, tmp, repeat: int, thesis_seconds: float):
    """Warm detect at default settings on the tabletop seen at the densities of :data:`DENSE_SCENES`,
    next to the thesis-scale tabletop's ``thesis_seconds``."""
    import open3d as o3d

    out = {}
    for name, view in DENSE_SCENES.items():
        points_camera, camera2world = scenes.tabletop(seed=0, **view)
        path = Path(tmp) / f"{name.replace(' ', '_')}.ply"
        o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_camera)))
        before = cpu_jiffies()
        res = time_file(path, repeat, config, camera2world=camera2world)
        res["cpu_steal_percent"] = steal_percent(before, cpu_jiffies())
        res["view"] = view
        out[name] = res
        s = res["seconds"]
        print(f"{name} ({view['width']} x {view['height']}, fx {view['fx']:.0f}): {res['points']} points, {res['samples']} samples, "
              f"{res['candidates']} candidates: {s['total']:.3f} s ({res['total_min']:.3f}-{res['total_max']:.3f}), "
              f"x{s['total'] / thesis_seconds:.2f} the thesis-scale tabletop; contacts {s['contacts']:.3f} s "
              f"({1e6 * s['contacts'] / res['samples']:.0f} us a sample, {res['thinned_samples']} closed on the thinned copy), "
              f"robustness {s['robustness']:.3f} s, {res['grasps']} grasps")
    return out


def scaling(points_camera, camera2world, config, tmp, png):
    """Total seconds vs samples (1k-50k, on a 1280 x 960 view whose objects hold enough points),
    and vs cloud size (25k-1.9M points, default samples)."""
    import open3d as o3d

    rows = {"samples": [], "points": []}
    dense, dense_pose = scenes.tabletop(seed=0, width=1280, height=960, fx=1050.0)
    path = Path(tmp) / "dense.ply"
    o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(dense)))
    for n in (1000, 5000, 10000, 19200, 30000, 50000):
        res = time_file(path, 2, config.replace(sampling={"samples": n, "max_samples": n}), camera2world=dense_pose)
        rows["samples"].append((res["samples"], res["seconds"]["total"]))
        print(f"  samples {res['samples']:>6} ({len(dense)} points): {res['seconds']['total']:.3f} s")
    for w, h in ((213, 160), (427, 320), (640, 480), (1280, 960), (1600, 1200)):
        pts, T = scenes.tabletop(seed=0, width=w, height=h, fx=525.0 * w / 640)
        p = Path(tmp) / f"t{w}.ply"
        o3d.io.write_point_cloud(str(p), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))
        res = time_file(p, 2, config, camera2world=T)
        rows["points"].append((len(pts), res["seconds"]["total"]))
        print(f"  points {len(pts):>8}: {res['seconds']['total']:.3f} s ({res['samples']} samples)")
    matplotlib = optional("matplotlib")  # only a missing matplotlib skips the plot; a broken one is raised
    if matplotlib is None:
        print("  (matplotlib missing: no plot; pip install 'normalgrasp[viz]')")
        return rows
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    for a, key, label in ((ax[0], "samples", "samples (a 1280 x 960 view)"), (ax[1], "points", "cloud points (default samples)")):
        xs, ys = zip(*rows[key])
        a.plot(xs, ys, "o-")
        a.set_xlabel(label)
        a.set_ylabel("seconds, load to top-10")
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"  plot -> {png}")
    return rows


if __name__ == "__main__":
    sys.exit(main())

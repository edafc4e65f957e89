"""The grasp service under a robot's load: ``normalgrasp serve`` on loopback, the six real captures.

    python benchmarks/bench_service.py                       # 100 sequential requests, then 4 clients for 120 s
    python benchmarks/bench_service.py --sequential 20 --clients 4 --duration 30 --workers 2
    python benchmarks/bench_service.py --sequential 0 --library-repeat 0 --load-rounds 3 --duration 60

1. ``--sequential`` requests one after the other, cycling over the captures: end-to-end latency on
   the client side (``normalgrasp.Client.detect``: reading the file, base64, HTTP, the detection,
   the JSON back into a ``GraspResult``), p50 and p99; beside it the same captures' warm
   in-process ``normalgrasp.detect`` (the library), so the service's own cost shows.
2. ``--clients`` threads for ``--duration`` s, each sending requests back to back: throughput,
   p50 and p99 of the answered requests, every status counted (200, 503 refusals, any 5xx), and
   the resident memory (RSS) of the server and its worker processes before and after.

The load average before and after is printed: on a shared machine every latency grows with it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

import normalgrasp
from normalgrasp.client import Client, ServiceError

CAPTURES = ["gpd/table_mug.pcd", "pcl/table_scene_mug_stereo_textured.pcd"] + [
    f"6dof_graspnet/{n}.npy" for n in ("blue_mug", "cheezit", "mustard", "sugar")]
SRC = Path(normalgrasp.__file__).resolve().parents[1]


def start_server(args) -> tuple:
    """The server process and its URL, once its ready line is printed."""
    command = [sys.executable, "-m", "normalgrasp", "serve", "--port", "0", "--workers", str(args.workers),
               "--queue", str(args.queue)]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                               env={**os.environ, "PYTHONPATH": str(SRC)})
    for line in process.stderr:
        if "ready on http://" in line:
            print(line.strip())
            threading.Thread(target=drain, args=(process.stderr,), daemon=True).start()
            return process, line.split("ready on ")[1].split()[0]
        print(line.rstrip(), file=sys.stderr)
    raise SystemExit(f"the server did not start (exit code {process.wait()})")


def drain(stream) -> None:
    for _ in stream:
        pass


def rss_mb(pid: int) -> dict:
    """Resident memory (MiB) of ``pid`` and of each of its child processes."""
    def rss(p):
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
        except OSError:
            pass
        return 0.0

    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            children.append(int(stat.parent.name))
    return {"server": round(rss(pid), 1), "children": [round(rss(c), 1) for c in sorted(children)]}


def percentiles(seconds) -> str:
    a = np.array(seconds)
    return f"p50 {np.percentile(a, 50):.3f} s, p99 {np.percentile(a, 99):.3f} s, max {a.max():.3f} s (n = {len(a)})"


def library_times(paths, repeat: int) -> dict:
    from normalgrasp import detect, load_cloud

    detect(load_cloud(paths[0]))  # loads the kernels
    out = {}
    for path in paths:
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            detect(load_cloud(path))
            times.append(time.perf_counter() - t0)
        out[path.name] = float(np.median(times))
    return out


def sequential(url: str, paths, n: int) -> list:
    client = Client(url)
    times = []
    for i in range(n):
        t0 = time.perf_counter()
        client.detect(paths[i % len(paths)])
        times.append(time.perf_counter() - t0)
    return times


def load(url: str, paths, clients: int, duration: float) -> dict:
    statuses, answered = {}, []
    lock = threading.Lock()
    stop = time.perf_counter() + duration

    def client_loop(k):
        client = Client(url, timeout=600)
        i = k
        while time.perf_counter() < stop:
            t0 = time.perf_counter()
            try:
                client.detect(paths[i % len(paths)])
                status = 200
            except ServiceError as exc:
                status = exc.status
            elapsed = time.perf_counter() - t0
            with lock:
                statuses[status] = statuses.get(status, 0) + 1
                if status == 200:
                    answered.append(elapsed)
            if status == 503:
                time.sleep(0.05)
            i += 1

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client_loop, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    return {"statuses": statuses, "answered": answered, "wall": wall}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data" / "real",
                   help="folder of the real captures (default ../shared/data/real)")
    p.add_argument("--sequential", type=int, default=100, help="sequential requests (default 100)")
    p.add_argument("--clients", type=int, default=4, help="concurrent clients of the load phase (default 4)")
    p.add_argument("--duration", type=float, default=120.0, help="seconds of the load phase (default 120)")
    p.add_argument("--load-rounds", type=int, default=1,
                   help="load phases one after the other on the same server, RSS after each (default 1): memory "
                        "that is bounded stops growing after the first")
    p.add_argument("--workers", type=int, default=1, help="the server's --workers (default 1)")
    p.add_argument("--queue", type=int, default=8, help="the server's --queue (default 8)")
    p.add_argument("--library-repeat", type=int, default=3, help="warm in-process repeats per capture (0: skip)")
    p.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    args = p.parse_args()
    paths = [args.real / c for c in CAPTURES]
    missing = [str(x) for x in paths if not x.is_file()]
    if missing:
        raise SystemExit(f"missing captures: {', '.join(missing)} (give --real)")
    report = {"load_before": os.getloadavg(), "cores": os.cpu_count()}
    print(f"load average before: {' '.join(f'{v:.2f}' for v in report['load_before'])} ({os.cpu_count()} cores)")
    if args.library_repeat:
        report["library_median_s"] = library_times(paths, args.library_repeat)
        print("library, warm, in-process (median of %d): %s" % (args.library_repeat, ", ".join(
            f"{k} {v:.3f} s" for k, v in report["library_median_s"].items())))
    process, url = start_server(args)
    try:
        Client(url).detect(paths[0])  # the first request of a warm worker
        times = sequential(url, paths, args.sequential)
        report["sequential_s"] = times
        print(f"sequential, {args.sequential} requests: {percentiles(times) if times else 'none'}")
        report["rss_before_mb"] = rss_mb(process.pid)
        for k in range(args.load_rounds - 1):  # earlier rounds: only their RSS is kept
            load(url, paths, args.clients, args.duration)
            report.setdefault("rss_after_round_mb", []).append(rss_mb(process.pid))
            print(f"  RSS MiB after load round {k + 1}: {report['rss_after_round_mb'][-1]}")
        result = load(url, paths, args.clients, args.duration)
        report["rss_after_mb"] = rss_mb(process.pid)
        statuses, answered = result["statuses"], result["answered"]
        five = sum(n for s, n in statuses.items() if s >= 500 and s != 503)
        report.update(load_statuses=statuses, load_answered_s=answered, load_wall_s=result["wall"])
        print(f"load, {args.clients} clients for {result['wall']:.0f} s: {len(answered) / result['wall']:.2f} answered/s, "
              f"{percentiles(answered) if answered else 'none answered'}")
        print(f"  statuses {dict(sorted(statuses.items()))}: {statuses.get(503, 0)} refused with 503, {five} other 5xx")
        print(f"  RSS MiB before {report['rss_before_mb']}, after {report['rss_after_mb']}")
    finally:
        process.terminate()
        process.wait(30)
    report["load_after"] = os.getloadavg()
    print(f"load average after: {' '.join(f'{v:.2f}' for v in report['load_after'])}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

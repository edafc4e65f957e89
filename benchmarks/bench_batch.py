"""Batch throughput: the nine real captures x 20 repeats (180 inputs), local and Ray, 1 and 2 workers.

    python benchmarks/bench_batch.py                          # 4 runs + the kill test (docs/scale.md)
    python benchmarks/bench_batch.py --repeats 4 --runs local:2 ray:2 --no-kill
    python benchmarks/bench_batch.py --json out.json --real ../shared/data/real

Every run is ``normalgrasp batch MANIFEST -o OUT --engine E --workers W --no-timing --quiet`` in a
fresh process and a fresh output folder, timed wall to wall (worker start, Ray start, imports
and the compiled kernels' loading included). The result files of every run are compared byte for
byte with the first run's. The kill test starts the same batch, SIGKILLs its process group once
``--kill-at`` inputs are in the journal, reruns it, and counts the results redone (on disk at
the kill but not yet journaled, so run again) and lost (journaled at the kill but run again or
missing at the end). It also measures the driver's own cost per input (writing a result file and
its journal line; hashing an input to check it on a rerun) and the bytes that travel per
input, and Ray's round trip per input without the detector. The machine's load average is printed before and after: on a shared machine every
figure moves with it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
CAPTURES = ["6dof_graspnet/blue_mug.npy", "6dof_graspnet/cheezit.npy", "6dof_graspnet/mustard.npy",
            "6dof_graspnet/sugar.npy", "gpd/krylon.pcd", "gpd/table_mug.pcd",
            "pcl/milk_cartoon_all_small_clorox.pcd", "pcl/milk_color.pcd", "pcl/table_scene_mug_stereo_textured.pcd"]


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


OBJECT_ONLY = {"gpd/krylon.pcd": "true,true", "pcl/milk_color.pcd": "true,false"}  # no_table, complete (SOURCE.md)


def write_manifest(path: Path, real: Path, repeats: int) -> int:
    """One row per capture and repeat, ids ``rKK/<capture>``: every row a separate input. The
    captures are in their camera frame (no pose); the 6-DOF GraspNet frames carry their
    intrinsics; the two object-only clouds have no table (the Krylon can is a fused 360-degree scan)."""
    rows = ["input,id,no_table,complete"] + [f"{real / c},r{k:02d}/{c},{OBJECT_ONLY.get(c, ',')}"
                                           for k in range(repeats) for c in CAPTURES]
    path.write_text("\n".join(rows) + "\n")
    return len(rows) - 1


def batch_command(manifest: Path, out: Path, engine: str, workers: int, threads: int) -> list:
    return [sys.executable, "-m", "normalgrasp", "batch", str(manifest), "-o", str(out), "--engine", engine,
            "--workers", str(workers), "--threads", str(threads), "--no-timing", "--quiet"]


def digests(out: Path) -> dict:
    return {p.relative_to(out).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*.json"))}


def timed_run(manifest: Path, out: Path, engine: str, workers: int, threads: int, items: int) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.run(batch_command(manifest, out, engine, workers, threads), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0,) and proc.returncode < 100:
        raise SystemExit(f"batch failed ({proc.returncode}): {proc.stderr.strip()}")
    rows = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
    seconds = [r["seconds"] for r in rows]
    cpu = {c: round(statistics.median(r["cpu_seconds"] for r in rows if r["name"].split("/", 1)[1] == c), 3)
           for c in CAPTURES}  # the median over the repeats: the workers' first (cold) inputs left out
    return {"engine": engine, "workers": workers, "threads": threads, "items": items, "wall_s": round(wall, 2),
            "items_per_s": round(items / wall, 3), "failed": sum(1 for r in rows if r["error"]),
            "item_seconds_median": round(statistics.median(seconds), 3), "item_seconds_sum": round(sum(seconds), 1),
            "cpu_seconds_by_capture": cpu, "cpu_seconds_mean": round(statistics.mean(cpu.values()), 3),
            "exit_code": proc.returncode}


def kill_test(manifest: Path, out: Path, engine: str, workers: int, kill_at: int, items: int) -> dict:
    proc = subprocess.Popen(batch_command(manifest, out, engine, workers, 1), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    journal = out / "journal.jsonl"
    while proc.poll() is None:
        if journal.is_file() and journal.read_bytes().count(b"\n") >= kill_at:
            break
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    journaled = {json.loads(line)["name"] for line in journal.read_text().splitlines()
                 if line.endswith("}") and json.loads(line)["result"]}  # with a result file (not an error row)
    on_disk = {p.relative_to(out).as_posix()[:-len(".json")] for p in out.rglob("*.json")}
    stamps = {n: os.stat(out / f"{n}.json").st_mtime_ns for n in journaled}
    lines = journal.read_bytes().count(b"\n")
    t0 = time.perf_counter()
    rerun = subprocess.run(batch_command(manifest, out, engine, workers, 1), capture_output=True, text=True)
    rerun_wall = time.perf_counter() - t0
    ran = [json.loads(line)["name"] for line in journal.read_bytes().splitlines()[lines:]]
    final = {json.loads(line)["name"] for line in journal.read_text().splitlines()}
    lost = [n for n in journaled if n in ran or not (out / f"{n}.json").is_file()
            or os.stat(out / f"{n}.json").st_mtime_ns != stamps[n]]
    return {"engine": engine, "workers": workers, "journaled_at_kill": len(journaled),
            "result_files_at_kill": len(on_disk), "rerun_ran": len(ran), "rerun_wall_s": round(rerun_wall, 2),
            "redone": len(set(ran) & (on_disk - journaled)), "lost": len(lost), "complete": len(final) == items,
            "rerun_exit_code": rerun.returncode}


def driver_costs(out: Path, real: Path, repeat: int = 200) -> dict:
    """Per input, what the driver does itself: the result write + the journal line, and the
    SHA-256 of an input (a rerun checks every input it skips)."""
    from normalgrasp.batch import Job, file_sha256
    from normalgrasp.io import write_atomic

    results = sorted(out.rglob("*.json"))
    data = results[0].read_bytes()
    scratch = out / "_cost"
    scratch.mkdir()
    t0 = time.perf_counter()
    with open(scratch / "journal.jsonl", "ab") as log:
        for k in range(repeat):
            write_atomic(scratch / f"{k}.json", lambda f: f.write(data))
            log.write(b'{"name": "x"}\n')
            log.flush()
    write_s = (time.perf_counter() - t0) / repeat
    inputs = [real / c for c in CAPTURES]
    t0 = time.perf_counter()
    for path in inputs:
        file_sha256(path)
    hashed = sum(p.stat().st_size for p in inputs)
    hash_s = time.perf_counter() - t0
    sizes = [p.stat().st_size for p in results]
    job = Job("r00/6dof_graspnet/cheezit.npy", str(real / CAPTURES[1]))
    return {"write_and_journal_ms": round(1000 * write_s, 2), "hash_mb_per_s": round(hashed / hash_s / 1e6, 1),
            "input_mb_mean": round(hashed / len(inputs) / 1e6, 2),
            "result_kb_mean": round(statistics.mean(sizes) / 1e3, 1), "result_kb_max": round(max(sizes) / 1e3, 1),
            "job_pickle_bytes": len(pickle.dumps(job))}


def ray_round_trip(calls: int = 300, result_bytes: int = 60_000) -> dict:
    """The driver's time per input on Ray without the detector: one actor call that sends a
    job-sized argument and returns a result-sized reply, ``calls`` times, one at a time and two
    actors at a time (as the batch keeps one call in flight per actor)."""
    import logging

    import ray

    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    try:
        @ray.remote(num_cpus=1)
        class Echo:
            def run(self, job):
                return b"x" * result_bytes

        actors = [Echo.remote() for _ in range(2)]
        ray.get([a.run.remote("warm") for a in actors])
        job = "r00/6dof_graspnet/cheezit.npy" * 7
        t0 = time.perf_counter()
        for _ in range(calls):
            ray.get(actors[0].run.remote(job))
        serial = (time.perf_counter() - t0) / calls
        t0 = time.perf_counter()
        for _ in range(calls // 2):
            ray.get([a.run.remote(job) for a in actors])
        paired = (time.perf_counter() - t0) / (2 * (calls // 2))
    finally:
        ray.shutdown()
    return {"call_ms": round(1000 * serial, 2), "call_ms_two_actors": round(1000 * paired, 2),
            "reply_bytes": result_bytes}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="repeats of the nine captures (default 20: 180 inputs)")
    ap.add_argument("--runs", nargs="+", default=["local:1", "local:2", "ray:1", "ray:2"],
                    help="ENGINE:WORKERS runs (default local:1 local:2 ray:1 ray:2)")
    ap.add_argument("--threads", type=int, default=1, help="threads per worker (default 1)")
    ap.add_argument("--no-kill", action="store_true", help="skip the kill test")
    ap.add_argument("--kill-engine", default="local:2", help="ENGINE:WORKERS of the kill test (default local:2)")
    ap.add_argument("--kill-at", type=int, default=None, help="journal lines before the kill (default: half)")
    ap.add_argument("--real", default=str(REAL), help=f"folder of the real captures (default {REAL})")
    ap.add_argument("--json", default=None, help="also write the figures as JSON")
    args = ap.parse_args(argv)
    real = Path(args.real)
    if not all((real / c).is_file() for c in CAPTURES):
        raise SystemExit(f"the nine real captures are not all in {real}: pass --real DIR")
    report = {"load_before": load()}
    print(f"load average before: {report['load_before']} ({os.cpu_count()} CPUs)")
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        tmp = Path(tmp)
        manifest = tmp / "manifest.csv"
        items = write_manifest(manifest, real, args.repeats)
        report["runs"], reference = [], None
        for k, spec in enumerate(args.runs):
            engine, workers = spec.split(":")
            out = tmp / f"run{k}"
            run = timed_run(manifest, out, engine, int(workers), args.threads, items)
            got = digests(out)
            reference = reference or got
            run["same_bytes_as_first_run"] = got == reference
            report["runs"].append(run)
            print(f"{engine:>5} x {workers} workers: {items} inputs in {run['wall_s']:.1f} s = {run['items_per_s']:.2f} "
                  f"inputs/s (median {run['item_seconds_median']:.2f} s per input in its worker; "
                  f"{run['failed']} failed; same bytes as run 1: {run['same_bytes_as_first_run']}) "
                  f"[load {load()}]")
            print("  CPU s per input (median over repeats): " + ", ".join(
                f"{c.split('/')[1]} {v:.3f}" for c, v in run["cpu_seconds_by_capture"].items())
                + f"; mean {run['cpu_seconds_mean']:.3f}")
        report["costs"] = driver_costs(tmp / "run0", real)
        print(f"driver per input: result write + journal line {report['costs']['write_and_journal_ms']} ms; "
              f"input hash {report['costs']['hash_mb_per_s']} MB/s; input {report['costs']['input_mb_mean']} MB, "
              f"result {report['costs']['result_kb_mean']} kB (max {report['costs']['result_kb_max']}), "
              f"job sent to a worker {report['costs']['job_pickle_bytes']} B")
        if any(spec.startswith("ray:") for spec in args.runs):
            report["ray_round_trip"] = rt = ray_round_trip()
            print(f"ray round trip per input (job out, a {rt['reply_bytes'] // 1000} kB result back): {rt['call_ms']} ms "
                  f"one at a time, {rt['call_ms_two_actors']} ms per call with two actors")
        if not args.no_kill:
            engine, workers = args.kill_engine.split(":")
            kill = kill_test(manifest, tmp / "kill", engine, int(workers), args.kill_at or items // 2, items)
            kill["same_bytes_as_first_run"] = digests(tmp / "kill") == reference
            report["kill"] = kill
            print(f"kill test ({engine} x {workers}): SIGKILL with {kill['journaled_at_kill']} inputs journaled "
                  f"({kill['result_files_at_kill']} result files on disk); the rerun ran {kill['rerun_ran']} in "
                  f"{kill['rerun_wall_s']:.1f} s: {kill['redone']} redone, {kill['lost']} lost; complete: "
                  f"{kill['complete']}; same bytes: {kill['same_bytes_as_first_run']}")
    report["load_after"] = load()
    print(f"load average after: {report['load_after']}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``normalgrasp batch`` and the engines: the detector's own results for every input, the same
bytes for any engine and worker count, nothing lost to a SIGKILL, one error row per bad input."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REAL

from normalgrasp import scenes
from normalgrasp.batch import (JOURNAL, Job, Settings, _Lock, file_sha256, list_jobs, progress_line, read_journal,
                               read_summary, run_batch, write_summary)
from normalgrasp.config import load_config
from normalgrasp.engines import serve
from normalgrasp.errors import InputError

SMALL = {"width": 200, "height": 150, "fx": 165.0}  # a 200 x 150 view: about 23,000 points, 0.3-0.6 s each
REAL_INPUTS = ["gpd/table_mug.pcd", "6dof_graspnet/mustard.npy"]


def small_scene(folder: Path, seed: int):
    points_camera, camera2world = scenes.tabletop(seed=seed, **SMALL)
    np.save(folder / f"scene{seed}.npy", points_camera.astype(np.float32))
    np.savetxt(folder / f"scene{seed}_pose.txt", camera2world)
    return f"scene{seed}.npy", f"scene{seed}_pose.txt"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Seven synthetic inputs, one manifest row each, using every per-row option: camera-frame
    scenes with a pose file, a depth image with intrinsics and an inline pose, a world-frame cloud
    in millimetres with a viewpoint, a complete object without a table; plus two real captures
    (plain inputs) when ../shared is present."""
    folder = tmp_path_factory.mktemp("inputs")
    rows = ["input,id,camera_pose,viewpoint,intrinsics,units,no_table,complete"]
    for seed in range(4):
        cloud, pose = small_scene(folder, seed)
        rows.append(f"{cloud},s{seed},{pose},,,,,")
    import open3d as o3d

    table = o3d.geometry.TriangleMesh.create_box(0.6, 0.6, 0.02)
    table.translate((-0.3, -0.3, -0.02))
    camera2world = scenes.look_at((-0.45, 0.05, 0.5), (0.0, 0.0, 0.05))
    depth = scenes.render_depth_image([table, scenes.box_mesh((0.05, 0.08, 0.1))], camera2world, rng=0, **SMALL,
                                      fy=SMALL["fx"])
    np.save(folder / "depth.npy", depth)
    rows.append(f"depth.npy,depth,{' '.join(map(str, camera2world.ravel()))},,{SMALL['fx']} {SMALL['fx']} 100 75,,,")
    points_world, _ = scenes.box_on_table(spacing=0.004)
    np.savetxt(folder / "box_world.xyz", points_world * 1000)
    rows.append("box_world.xyz,box,,500 0 600,,mm,,")
    object_points, _ = scenes.box_surface((0.05, 0.07, 0.1), 0.003, bottom=True)
    np.savetxt(folder / "object.xyz", object_points)
    rows.append("object.xyz,object,,,,,yes,true")
    (folder / "manifest.csv").write_text("\n".join(rows) + "\n")
    given = [folder / "manifest.csv"] + ([REAL / name for name in REAL_INPUTS] if REAL.is_dir() else [])
    return folder, list_jobs(given)


SETTINGS = Settings(load_config(), "json", timing=False)


@pytest.fixture(scope="module")
def local_run(inputs, tmp_path_factory):
    """The inputs labelled once by the local engine with 2 workers: ``{name: result bytes}``."""
    out = tmp_path_factory.mktemp("local")
    counts = run_batch(inputs[1], out, SETTINGS, workers=2)
    assert counts["failed"] == 0 and counts["done"] == len(inputs[1])
    return out, results(out, inputs[1])


def results(out: Path, jobs) -> dict:
    return {job.name: SETTINGS.result_path(out, job.name).read_bytes() for job in jobs}


def test_every_result_is_the_detectors_own_for_its_row_options(inputs, local_run):
    from normalgrasp.io import result_bytes
    from normalgrasp.pipeline import detect_file

    _, jobs = inputs
    assert [j.name for j in jobs][:7] == ["s0", "s1", "s2", "s3", "depth", "box", "object"]
    box = next(j for j in jobs if j.name == "box")
    assert box.units == "mm" and box.viewpoint == (500.0, 0.0, 600.0)
    complete = load_config(preprocess={"table": False}, normals={"orientation": "outward"})  # --no-table --complete
    for job in jobs[:7]:
        pose = None if job.camera2world is None else np.reshape(job.camera2world, (4, 4))
        config = complete if job.name == "object" else SETTINGS.config
        _, result = detect_file(job.input, config, units=job.units, camera2world=pose,
                                intrinsics=job.intrinsics, viewpoint_world=job.viewpoint)
        assert len(result) > 0, (job.name, result.reason)
        assert local_run[1][job.name] == result_bytes(result, "json", timing=False), job.name
    rows = {r["name"]: r for r in read_summary(local_run[0])}
    assert set(rows) == {j.name for j in jobs}
    for job in jobs:
        saved = json.loads(local_run[1][job.name])
        assert rows[job.name]["grasps"] == len(saved["grasps"]) and rows[job.name]["error"] is None
        assert rows[job.name]["input_sha256"] == file_sha256(job.input)
        if saved["grasps"]:
            assert rows[job.name]["best_score"] == pytest.approx(saved["grasps"][0]["score"], abs=1e-9)


def test_one_worker_with_two_threads_writes_the_same_bytes_and_timing_only_in_its_fields(inputs, local_run, tmp_path):
    jobs = inputs[1][:7]  # the synthetic ones
    timed = Settings(SETTINGS.config, "json", timing=True)
    assert run_batch(jobs, tmp_path, timed, workers=1, threads=2)["failed"] == 0
    for job in jobs:
        got = json.loads(timed.result_path(tmp_path, job.name).read_bytes())
        assert got["meta"]["seconds_total"] > 0
        for stage in got["meta"]["stages"]:
            stage["seconds"] = None
        got["meta"]["seconds_total"] = None
        assert (json.dumps(got, indent=1) + "\n").encode() == local_run[1][job.name], job.name


def run_cli(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "normalgrasp", "batch", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def test_sigkill_mid_run_then_rerun_loses_nothing(inputs, local_run, tmp_path):
    folder, jobs = inputs
    repeats = [f"{j.input},r{k}/{j.name},{folder / f'scene{j.name[1]}_pose.txt'}" for k in range(3) for j in jobs[:4]]
    manifest = tmp_path / "twelve.csv"
    manifest.write_text("input,id,camera_pose\n" + "\n".join(repeats) + "\n")
    out = tmp_path / "out"
    proc = run_cli(manifest, "-o", out, "--workers", "1", "--no-timing", "--quiet", start_new_session=True)
    journal = out / JOURNAL
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.is_file() and journal.read_bytes().count(b"\n") >= 3:
            break
        time.sleep(0.05)
    assert proc.poll() is None, f"the batch ended before it could be killed: {proc.communicate()}"
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, at once
    proc.wait()
    finished = read_journal(journal)
    assert 3 <= len(finished) < 12
    stamps = {n: os.stat(out / r["result"]).st_mtime_ns for n, r in finished.items()}
    counts = run_batch(list_jobs([manifest]), out, SETTINGS, workers=1)
    assert counts["failed"] == 0
    assert counts["skipped"] == len(finished), "a result finished before the kill was redone"
    assert counts["done"] == 12 - len(finished)
    assert {n: os.stat(out / finished[n]["result"]).st_mtime_ns for n in finished} == stamps
    for k in range(3):
        for name in ("s0", "s1", "s2", "s3"):
            assert (out / f"r{k}" / f"{name}.json").read_bytes() == local_run[1][name]
    assert not [p for p in out.rglob(".*") if p.name != ".lock"], "a temporary file was left behind"


def test_a_corrupt_input_in_the_middle_is_one_error_row_and_the_others_are_intact(inputs, local_run, tmp_path):
    folder, _ = inputs
    corrupt = tmp_path / "corrupt.npy"
    corrupt.write_bytes((folder / "scene1.npy").read_bytes()[:5000])  # cut short: the header promises more
    manifest = tmp_path / "three.csv"
    manifest.write_text("input,id,camera_pose\n"
                        f"{folder / 'scene0.npy'},s0,{folder / 'scene0_pose.txt'}\n"
                        f"{corrupt},bad,{folder / 'scene1_pose.txt'}\n"
                        f"{folder / 'scene2.npy'},s2,{folder / 'scene2_pose.txt'}\n")
    out = tmp_path / "out"
    proc = run_cli(manifest, "-o", out, "--workers", "2", "--no-timing", "--quiet")
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 101, stderr  # 100 + one failed input
    assert stderr.strip().splitlines() == [stderr.strip()] and "1 of 3 inputs failed" in stderr
    assert "Traceback" not in stderr and stdout == ""
    rows = read_summary(out)
    assert [r["name"] for r in rows] == ["s0", "bad", "s2"]
    assert [r["error"] is None for r in rows] == [True, False, True]
    assert "corrupt.npy" in rows[1]["error"] and rows[1]["grasps"] is None and rows[1]["result"] is None
    assert not (out / "bad.json").exists()
    assert (out / "s0.json").read_bytes() == local_run[1]["s0"]
    assert (out / "s2.json").read_bytes() == local_run[1]["s2"]
    assert rows[0]["grasps"] == len(json.loads(local_run[1]["s0"])["grasps"])


def test_a_rerun_redoes_exactly_the_failed_changed_and_tampered_inputs(inputs, local_run, tmp_path):
    folder, _ = inputs
    names = {}
    for k, seed in enumerate((0, 1, 2, 3)):
        names[k] = tmp_path / f"in{k}.npy"
        names[k].write_bytes((folder / f"scene{seed}.npy").read_bytes())
    names[3].write_bytes(b"not a numpy file")
    manifest = tmp_path / "four.csv"
    manifest.write_text("input,id,camera_pose\n" + "".join(
        f"{names[k]},in{k},{folder / f'scene{k}_pose.txt'}\n" for k in range(4)))
    out = tmp_path / "out"
    first = run_batch(list_jobs([manifest]), out, SETTINGS, workers=2)
    assert (first["done"], first["failed"]) == (4, 1)
    names[1].write_bytes((folder / "scene1.npy").read_bytes()[:-12] + bytes(12))  # other bytes, same size
    (out / "in2.json").write_text("{}\n")  # a result changed since it was written
    names[3].write_bytes((folder / "scene3.npy").read_bytes())  # the failed input, fixed
    lines = (out / JOURNAL).read_bytes().count(b"\n")
    second = run_batch(list_jobs([manifest]), out, SETTINGS, workers=2)
    assert (second["done"], second["skipped"], second["failed"]) == (3, 1, 0)
    rerun = [json.loads(line)["name"] for line in (out / JOURNAL).read_bytes().splitlines()[lines:]]
    assert sorted(rerun) == ["in1", "in2", "in3"]
    assert without_input(out / "in2.json") == without_input(local_run[1]["s2"])  # the same bytes, another path
    assert without_input(out / "in3.json") == without_input(local_run[1]["s3"])
    fewer = Settings(load_config(ranking={"top_k": 3}), "json", timing=False)
    third = run_batch(list_jobs([manifest]), out, fewer, workers=2)
    assert (third["done"], third["skipped"]) == (4, 0), "another configuration must redo every input"
    assert all(len(json.loads((out / f"in{k}.json").read_bytes())["grasps"]) == 3 for k in range(4))
    (out / ".in0.json.ab_c1234").write_bytes(b"{")  # a temporary file of a run killed while writing
    (out / ".keep").write_bytes(b"")
    assert run_batch(list_jobs([manifest]), out, fewer, workers=2)["done"] == 0
    assert not (out / ".in0.json.ab_c1234").exists() and (out / ".keep").exists()
    names[0].write_bytes(b"not a numpy file either")
    fifth = run_batch(list_jobs([manifest]), out, fewer, workers=2)
    assert (fifth["done"], fifth["failed"]) == (1, 1)
    assert not (out / "in0.json").exists(), "the result of the input's former bytes was kept"


def test_a_changed_detector_gets_another_key_so_a_rerun_redoes_its_inputs(inputs, monkeypatch):
    from normalgrasp import pipeline
    from normalgrasp.batch import job_key

    job = inputs[1][0]
    key = job_key(job, SETTINGS)
    assert job_key(job, SETTINGS) == key
    fingerprint = pipeline.detector_fingerprint()
    assert len(fingerprint) == 12 and int(fingerprint, 16) >= 0
    monkeypatch.setattr(pipeline, "detector_fingerprint", lambda: "0" * 12)  # the detector's code edited, same version
    assert job_key(job, SETTINGS) != key


def test_a_journal_line_cut_short_by_a_kill_is_ignored_and_the_next_line_starts_clean(tmp_path):
    journal = tmp_path / JOURNAL
    journal.write_bytes(b'{"name": "a", "key": "1"}\n{"name": "b", "ke')
    assert list(read_journal(journal)) == ["a"]
    with open(journal, "ab") as f:
        f.write(b'{"name": "c"}\n')
    assert list(read_journal(journal)) == ["a", "c"]


def without_input(result) -> dict:
    data = json.loads(result.read_bytes() if isinstance(result, Path) else result)
    data["meta"].pop("input")
    return data


def test_manifest_rows_that_cannot_run_become_error_rows_and_bad_manifests_are_refused(tmp_path):
    (tmp_path / "a.npy").write_bytes(b"")
    rows = ["input,id,viewpoint,camera_pose,units,no_table", "a.npy,ok,,,,", "a.npy,v,1 2,,,", "a.npy,../up,,,,",
            "a.npy,p,,1 0 0,,", "a.npy,u,,,km,", "a.npy,q,,missing_pose.txt,,", "a.npy,both,1 2 3,pose.txt,,",
            "a.npy,flat,,,,no", "a.npy,flag,,,,maybe"]
    manifest = tmp_path / "m.csv"
    manifest.write_text("\n".join(rows) + "\n")
    jobs = {j.name: j for j in list_jobs([manifest])}
    assert jobs["ok"].error is None and jobs["ok"].input == str(tmp_path / "a.npy")
    assert "row 3" in jobs["v"].error and "viewpoint must be 3 numbers" in jobs["v"].error
    assert "row 4" in jobs["../up"].error and "'..'" in jobs["../up"].error
    assert "camera_pose must be 16 numbers" in jobs["p"].error
    assert "units must be m or mm" in jobs["u"].error
    assert "missing_pose.txt" in jobs["q"].error and "not found" in jobs["q"].error
    assert "not both" in jobs["both"].error
    assert (jobs["flat"].no_table, jobs["flat"].error, jobs["ok"].no_table) == (False, None, None)
    assert "no_table must be true or false" in jobs["flag"].error
    for header, words in (("inputs,id", "unknown column 'inputs'"), ("id", "no 'input' column"),
                          ("input,input", "a column named twice")):
        bad = tmp_path / "bad.csv"
        bad.write_text(header + "\na.npy\n")
        with pytest.raises(InputError, match=words):
            list_jobs([bad])
    twice = tmp_path / "twice.csv"
    twice.write_text("input,id\na.npy,x\na.npy,x\n")
    with pytest.raises(InputError, match="both be written as 'x'"):
        list_jobs([twice])


def test_folders_globs_and_files_name_results_by_their_relative_paths(tmp_path):
    for name in ("x/a.pcd", "x/b.npy", "y/a.pcd", "x/.hidden.pcd", "x/notes.txt.bak"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(b"")
    jobs = list_jobs([tmp_path / "x", str(tmp_path / "*" / "a.pcd"), tmp_path / "x" / "a.pcd"])
    assert [j.name for j in jobs] == ["x/a.pcd", "x/b.npy", "y/a.pcd"]  # each file once; hidden files skipped
    with pytest.raises(InputError, match="matches no file"):
        list_jobs([str(tmp_path / "*.ply")])
    with pytest.raises(InputError, match="not found"):
        list_jobs([tmp_path / "nope.pcd"])
    with pytest.raises(InputError, match="inside the output folder"):
        run_batch(list_jobs([tmp_path / "x"]), tmp_path, SETTINGS)
    assert [j.name for j in list_jobs([tmp_path], exclude=tmp_path / "y")] == ["a.pcd", "b.npy"]  # y/: the output


def test_a_second_batch_on_the_same_folder_is_refused(tmp_path):
    (tmp_path / "in.npy").write_bytes(b"")
    out = tmp_path / "out"
    out.mkdir()
    with _Lock(out):
        with pytest.raises(InputError, match="another batch is writing"):
            run_batch(list_jobs([tmp_path / "in.npy"]), out, SETTINGS)


def test_summary_is_parquet_with_pyarrow_and_jsonl_without(tmp_path, monkeypatch):
    rows = [{"name": "a", "input": "/a.npy", "result": "a.json", "grasps": 3, "best_score": 0.5, "reason": None,
             "warnings": "the cloud has 2 duplicate points", "seconds": 1.5, "cpu_seconds": 1.4, "error": None,
             "input_sha256": "00", "key": "11"},
            {"name": "b", "input": "/b.npy", "result": None, "grasps": None, "best_score": None, "reason": None,
             "warnings": None, "seconds": 0.1, "cpu_seconds": None, "error": "input '/b.npy' is truncated",
             "input_sha256": None, "key": "11"}]
    pytest.importorskip("pyarrow", reason="pyarrow (the ray extra) is not installed")
    assert write_summary(rows, tmp_path).name == "summary.parquet"
    assert read_summary(tmp_path) == rows
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow now fails
    (tmp_path / "summary.parquet").unlink()
    assert write_summary(rows, tmp_path).name == "summary.jsonl"
    assert read_summary(tmp_path) == rows


def test_progress_line_gives_the_rate_and_eta():
    line = progress_line(45, 180, 2, 45.0, width=8)
    assert line == " 45/180 [##------]  25%  1.00/s  ETA 2:15  2 failed"
    assert "ETA 1:00:00" in progress_line(1, 3601, 0, 1.0) and "failed" not in progress_line(1, 2, 0, 1.0)


def test_cli_refuses_an_address_without_ray_and_an_output_that_is_a_file(tmp_path):
    (tmp_path / "in.npy").write_bytes(b"")
    for args, words, code in (([tmp_path / "in.npy", "-o", tmp_path / "o", "--address", "auto"], "--engine ray", 3),
                              ([tmp_path / "in.npy", "-o", tmp_path / "in.npy"], "is a file", 2),
                              ([tmp_path / "in.npy", "-o", tmp_path / "o", "--workers", "0"], "--workers", 3)):
        proc = run_cli(*args)
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == code and len(stderr.strip().splitlines()) == 1 and words in stderr, stderr


# -- the engines -------------------------------------------------------------------------------

class Behave:
    """A worker for the engine tests: task 'ok' returns the worker's call count, 'raise' raises,
    'crash' ends the process, 'hang' sleeps past the timeout."""

    def __init__(self):
        self.calls = 0

    def __call__(self, task):
        self.calls += 1
        if task == "raise":
            raise ValueError("bad task")
        if task == "crash":
            os._exit(7)
        if task == "hang":
            time.sleep(60)
        return (task, self.calls)


def check_engine(engine, **kw):
    tasks = ["ok", "raise", "ok", "crash", "ok", "hang", "ok", "ok"]
    done = {d.index: d for d in serve(Behave, tasks, 2, engine=engine, threads=None, timeout=4.0, **kw)}
    assert sorted(done) == list(range(len(tasks)))
    assert done[1].error == "ValueError: bad task" and done[1].value is None
    assert done[3].error.startswith("worker died") and not done[3].timed_out
    assert done[5].error == "timeout after 4 s" and done[5].timed_out
    ok = [done[k].value for k in (0, 2, 4, 6, 7)]
    assert all(v[0] == "ok" and d.error is None for v, d in zip(ok, (done[k] for k in (0, 2, 4, 6, 7))))
    assert max(v[1] for v in ok) >= 2, "a worker served one task and was thrown away: not kept warm"


def test_local_engine_reports_an_exception_a_crash_and_a_timeout_and_goes_on():
    check_engine("local")


def test_ray_engine_reports_an_exception_a_crash_and_a_timeout_and_goes_on(ray_cluster):
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the actors cannot import this test module
    try:
        check_engine("ray")
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_jobs_are_pickled_small():
    import pickle

    job = Job("r00/cheezit", "/data/real/6dof_graspnet/cheezit.npy", tuple(np.eye(4).ravel()), None, None, "m")
    assert len(pickle.dumps(job)) < 600  # what the driver sends per input: a path and options, never the bytes


def test_ray_engine_writes_the_same_bytes_as_the_local_engine(ray_cluster, inputs, local_run, tmp_path, monkeypatch):
    import normalgrasp.engines

    _, jobs = inputs
    monkeypatch.setattr(normalgrasp.engines, "_serve_local", None)  # it runs on Ray or not at all
    counts = run_batch(jobs, tmp_path, SETTINGS, engine="ray", workers=2)
    assert counts["failed"] == 0 and counts["done"] == len(jobs)
    assert ray_cluster.is_initialized()  # the cluster it was given, not one of its own
    assert results(tmp_path, jobs) == local_run[1]

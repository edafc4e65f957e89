"""The benchmark: every object x ``trials`` placements, trials in worker processes.

The detector is imported before the workers fork, so every trial of a run uses the same code.
Each trial runs in its own forked process (``workers`` at a time), so a crash inside one trial
(for example a segmentation fault in a compiled kernel) is recorded as that trial's failure,
reason ``crash``, instead of ending the benchmark. With ``engine="ray"`` the trials run on
``workers`` Ray actors instead (:mod:`normalgrasp.engines`), on this machine or a cluster; a
crash there ends only its actor, which is replaced, and the trial is recorded the same way. Placements, camera poses and sensor noise
are drawn from ``SeedSequence([seed, object index, trial index])``, the object's index in the
sorted listing of the objects folder (:func:`object_numbers`, also under ``--only``): the same
seed gives the same scenes for every planner and mode, and a run of a few objects repeats their
trials of the full run.

Outputs in ``out_dir``: ``results.json`` (every trial and all parameters), ``report.md``
(tables shaped like thesis Table 4.2, success per colour band, failure reasons, parameters)
and ``success_rate.png``.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from collections import Counter
from multiprocessing.connection import wait
from pathlib import Path

import numpy as np

from .. import __version__, pipeline
from ..config import DetectorConfig
from ..errors import ConfigError, optional
from .params import SimParams
from .planners import PLANNERS, warm_up
from .scene import list_objects, load_object, read_masses, random_placement
from .sensor import MODES, SensorParams
from .trial import REASONS, detector_config, run_trial

TRIAL_TIMEOUT = 600.0  # s; a trial running longer is stopped and recorded as 'timeout'
BANDS = ("green", "light green", "yellow", "orange", "red", "random")


def run_benchmark(objects_dir, trials: int = 10, mode: str = "partial", seed: int = 0, out_dir="results",
                  planner: str = "normalgrasp", workers: int = 2, attempts: int = 1, objects=None,
                  params: SimParams = SimParams(), sensor: SensorParams = SensorParams(),
                  config: "DetectorConfig | None" = None, progress=None, engine: str = "local",
                  address: "str | None" = None) -> dict:
    """Run the benchmark and write its outputs; returns the ``results.json`` content.

    objects : optional list of object folder names to run (default: all in ``objects_dir``).
    progress : optional callable ``(done, total, record)`` called after each trial.
    engine, address : where the trials run (:func:`run_trials`).
    """
    if trials < 1:
        raise ConfigError(f"trials must be >= 1, got {trials}")
    if attempts < 1:
        raise ConfigError(f"attempts must be >= 1, got {attempts}")
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {', '.join(MODES)}, got '{mode}'")
    config = detector_config(mode, config)
    numbers = object_numbers(objects_dir)

    def trial(assets, task):
        i, t = task
        record = run_trial(assets[i], np.random.SeedSequence([seed, numbers[assets[i].name], t]), mode, planner, attempts,
                           params, sensor, config)
        record["trial"] = t
        return record

    def crashed(assets, task, why):
        i, t = task
        return {"object": assets[i].name, "trial": t, "mode": mode, "planner": planner, "success": False,
                "reason": "crash", "score": None, "band": None, "planner_reason": why, "attempts": []}

    assets, records, meta = run_episodes(
        objects_dir, lambda assets: [(i, t) for i in range(len(assets)) for t in range(trials)], trial, crashed,
        planner=planner, workers=workers, seed=seed, objects=objects, params=params, sensor=sensor, config=config,
        progress=progress, mode=mode, run={"trials": trials, "attempts": attempts}, engine=engine, address=address)
    results = {"schema": "normalgrasp.sim/1", "meta": meta, "summary": summarise(records), "trials": records}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images = trial_images(records, assets, seed, mode, config, params, sensor, out, numbers) if planner == "normalgrasp" else []
    _write(out / "results.json", json.dumps(results, indent=1))
    _write(out / "report.md", report_markdown(results) + _images_markdown(images))
    bar_chart(results, out / "success_rate.png")
    return results


def run_episodes(objects_dir, tasks, episode, crashed, *, planner: str, workers: int, seed: int, objects, params: SimParams,
                 sensor: SensorParams, config: DetectorConfig, progress, mode: str, run: dict, tables: "dict | None" = None,
                 engine: str = "local", address: "str | None" = None) -> tuple:
    """The harness of the single-object benchmark and of clutter removal: check the planner and
    the workers, load the objects (before any worker forks), then run ``episode(assets, task)``
    for every task of ``tasks(assets)`` in forked workers, ``workers`` at a time, each with the
    detector warmed up (:func:`_run_forked`; ``crashed(assets, task, why)`` is the record of one
    that crashed or timed out; ``engine`` and ``address`` as for :func:`run_trials`). Returns ``(assets, records, meta)``, ``meta`` the run's
    ``results.json`` parameters: ``run`` (the protocol's counts) after the planner, ``tables``
    (further parameter groups) before the physics, and the wall time of the episodes."""
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    if planner not in PLANNERS:
        raise ConfigError(f"planner must be one of {', '.join(PLANNERS)}, got '{planner}'")
    assets = load_assets(objects_dir, objects, params)

    def work(task):
        if planner == "normalgrasp":
            warm_up(config)
        return episode(assets, task)

    t0 = time.perf_counter()
    records = run_trials(tasks(assets), work, lambda task, why: crashed(assets, task, why), workers, progress, engine,
                         address)
    meta = {
        "version": __version__, "detector_fingerprint": pipeline.detector_fingerprint(), "objects_dir": str(objects_dir),
        "mode": mode, "planner": planner, **run, "seed": seed, "workers": workers, "engine": engine,
        "seconds": round(time.perf_counter() - t0, 2),
        "objects": {o.name: {"mass_kg": o.mass, "mass_source": o.mass_source, "convex_parts": len(o.parts),
                             "parts_source": o.parts_source} for o in assets},
        **(tables or {}), "physics": params.to_dict(), "sensor": _plain(sensor), "detector": config.to_dict(),
    }
    return assets, records, meta


def object_numbers(objects_dir) -> dict:
    """``{folder name: index}`` of every object folder in ``objects_dir``, in its sorted listing:
    the object's number in the trials' seeds."""
    return {f.name: k for k, f in enumerate(list_objects(objects_dir))}


def load_assets(objects_dir, objects=None, params: SimParams = SimParams()) -> list:
    """The :class:`ObjectAsset` of every object folder in ``objects_dir`` (or of the folder names
    in ``objects``, in that order), their stable poses computed before any worker forks."""
    folders = list_objects(objects_dir)
    if objects:
        names = {f.name: f for f in folders}
        missing = [n for n in objects if n not in names]
        if missing:
            raise ConfigError(f"object '{missing[0]}' is not in {objects_dir} (known: {', '.join(names)})")
        folders = [names[n] for n in objects]
    masses = read_masses(objects_dir)
    assets = [load_object(f, params, masses) for f in folders]
    for obj in assets:  # fill the stable-pose cache once, before the workers fork
        random_placement(obj, np.random.default_rng(0))
    return assets


TRIAL_IMAGES = 2  # successful and failed trials drawn in the report, each


def trial_images(records, assets, seed, mode, config, params, sensor, out: Path, numbers: dict) -> list:
    """PNGs of the first few successful and failed trials that executed a grasp: the sensed
    cloud and the detector's grasps, the executed (top) one first. Returns ``(path, caption)``."""
    if optional("matplotlib") is None:  # only a missing matplotlib skips the images; a broken one is raised
        return []
    from .trial import place_and_sense

    index = {a.name: i for i, a in enumerate(assets)}
    picked = []
    for wanted in (True, False):
        picked += [r for r in records if r["success"] == wanted and r.get("attempts")][:TRIAL_IMAGES]
    images = []
    for r in picked:
        i, t = index[r["object"]], r["trial"]
        _, _, _, cloud, _ = place_and_sense(assets[i], np.random.SeedSequence([seed, numbers[r["object"]], t]), mode, config,
                                            params, sensor)
        path = out / "trials" / f"{r['object']}_trial{t}.png"
        cloud_png(cloud, config, path)
        outcome = "success" if r["success"] else r["reason"]
        images.append((path.relative_to(out), f"{r['object']} trial {t}: {outcome}, score {r['score']}"))
    return images


def cloud_png(cloud, config: DetectorConfig, path: Path) -> None:
    """A PNG of a sensed cloud and the detector's grasps on it, drawn by :mod:`normalgrasp.viz`."""
    from ..io import make_cloud
    from ..pipeline import detect
    from ..viz import render

    world = make_cloud(cloud.points_camera, cloud.normals_camera, camera2world=cloud.camera2world)
    render(detect(world, config=config), world, png=path)


def _images_markdown(images) -> str:
    if not images:
        return ""
    lines = ["", "## Trials seen", "", "The sensed cloud and the detector's grasps (rank 1 is the one executed).", ""]
    for path, caption in images:
        lines += [f"![{caption}]({path.as_posix()})", "", f"*{caption}*", ""]
    return "\n".join(lines)


def run_trials(tasks, work, crashed, workers: int, progress, engine: str = "local", address: "str | None" = None) -> list:
    """``work(task)`` for each task, in task order: ``local``, each in a forked child process,
    ``workers`` at a time; ``ray``, on ``workers`` Ray actors (at ``address``, or a local Ray
    instance), each given ``work`` once. A task that raises, crashes its process or runs past
    :data:`TRIAL_TIMEOUT` gets ``crashed(task, why)`` (reason ``timeout`` for the last). Do not
    run ``local`` in a process connected to Ray: children forked from it crashed (signal 11) in
    the test suite, Ray's gRPC threads being copied half-way."""
    if engine == "local":
        if address is not None:
            raise ConfigError("an address is for the ray engine: add --engine ray")
        return _run_forked(tasks, work, crashed, workers, progress)
    from contextlib import closing
    from functools import partial

    from ..engines import serve

    results = {}
    finished = serve(partial(_actor_work, work), tasks, workers, engine=engine, address=address, threads=None,
                     timeout=TRIAL_TIMEOUT)
    with closing(finished):  # the actors stop on Ctrl-C too
        for done in finished:
            record = done.value if done.error is None else crashed(tasks[done.index], done.error)
            if done.timed_out:
                record["reason"] = "timeout"
            results[done.index] = record
            if progress is not None:
                progress(len(results), len(tasks), record)
    return [results[k] for k in range(len(tasks))]


def _actor_work(work):
    """``work``, in an actor whose MuJoCo warnings are silenced as in :func:`_child`."""
    _quiet_mujoco()
    return work


def _quiet_mujoco() -> None:
    import mujoco

    mujoco.set_mju_user_warning(lambda message: None)  # no MUJOCO_LOG.TXT; Scene.unstable() reads the flags


def _run_forked(tasks, work, crashed, workers: int, progress) -> list:
    """Run ``work(task)`` for each task in a forked child, ``workers`` at a time, in task order."""
    ctx = mp.get_context("fork")
    results, pending, running = {}, list(enumerate(tasks)), {}
    while pending or running:
        while pending and len(running) < workers:
            k, task = pending.pop(0)
            reader, writer = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(work, task, writer), daemon=True)
            proc.start()
            writer.close()
            running[reader] = (proc, k, task, time.perf_counter())
        for reader in wait(list(running), timeout=5.0):
            proc, k, task, _ = running.pop(reader)
            try:
                record = reader.recv()
            except EOFError:
                record = None
            reader.close()
            proc.join()
            if record is None or "error" in record:
                why = record["error"] if record else f"worker died (exit code {proc.exitcode})"
                record = crashed(task, why)
            results[k] = record
            if progress is not None:
                progress(len(results), len(tasks), record)
        for reader, (proc, k, task, started) in list(running.items()):
            if time.perf_counter() - started > TRIAL_TIMEOUT:
                proc.kill()
                proc.join()
                del running[reader]
                reader.close()
                record = crashed(task, f"timeout after {TRIAL_TIMEOUT:.0f} s")
                record["reason"] = "timeout"
                results[k] = record
    return [results[k] for k in range(len(tasks))]


def _child(work, task, writer) -> None:
    _quiet_mujoco()
    try:
        record = work(task)
    except Exception as exc:  # reported in the parent as this trial's failure
        record = {"error": f"{type(exc).__name__}: {exc}"}
    writer.send(record)
    writer.close()
    os._exit(0)


def summarise(records: list) -> dict:
    """Per-object and overall successes, success per colour band (per executed grasp), failure counts."""
    per_object = {}
    for r in records:
        s = per_object.setdefault(r["object"], {"successes": 0, "trials": 0})
        s["trials"] += 1
        s["successes"] += int(r["success"])
    bands = {}
    for r in records:
        for a in r.get("attempts", []):
            b = bands.setdefault(a["band"], {"successes": 0, "grasps": 0})
            b["grasps"] += 1
            b["successes"] += int(a["success"])
    failures = Counter(r["reason"] for r in records if not r["success"])
    planner_reasons = Counter(r["planner_reason"] for r in records if r["reason"] == "no grasp")
    times = [r["planning_seconds"] for r in records if r.get("planning_seconds") is not None]
    n = len(records)
    ok = sum(int(r["success"]) for r in records)
    return {
        "successes": ok, "trials": n, "rate": ok / n if n else 0.0,
        "per_object": per_object,
        "per_band": {b: bands[b] for b in BANDS if b in bands},
        "failures": dict(failures.most_common()),
        "no_grasp_reasons": dict(planner_reasons.most_common()),
        "planning_seconds_mean": float(np.mean(times)) if times else None,
        "planning_seconds_max": float(np.max(times)) if times else None,
    }


def report_markdown(results: dict) -> str:
    """The report: a Table 4.2-shaped table, bands, failure reasons, all parameters."""
    m, s = results["meta"], results["summary"]
    lines = [f"# Simulated grasp benchmark: {m['planner']}, {m['mode']} clouds, {run_setup(m)}", "",
             f"normalgrasp {m['version']}; {s['trials']} trials ({m['trials']} per object), seed {m['seed']}, "
             f"{m['attempts']} attempt(s) per trial, {m['workers']} workers, {m['seconds']:.0f} s wall time.",
             "Success: the object lifted at least "
             f"{100 * m['physics']['success_height']:.1f} cm (hand lift {100 * m['physics']['lift_height']:.0f} cm) "
             f"and still between the pads after a {m['physics']['hold_time']:.0f} s hold (thesis section 4.2). "
             f"{contact_rule_sentence(m['physics'])}", "",
             "| Object | Grasps | Success Rate | failures |", "|---|---|---|---|"]
    by_object = {}
    for r in results["trials"]:
        if not r["success"]:
            by_object.setdefault(r["object"], Counter())[r["reason"]] += 1
    for name, o in s["per_object"].items():
        why = ", ".join(f"{k} {v}" for k, v in by_object.get(name, Counter()).most_common())
        lines.append(f"| {name} | {o['successes']}/{o['trials']} | {100 * o['successes'] / o['trials']:.0f}% | {why} |")
    lines.append(f"| **Success Rate** | **({s['successes']}/{s['trials']})** | **{100 * s['rate']:.0f}%** | |")
    lines += ["", "## Success per colour band (per executed grasp)", "", "| band | score | successes/grasps | rate |", "|---|---|---|---|"]
    ranges = {"green": "> 0.75", "light green": "0.60-0.75", "yellow": "0.45-0.60", "orange": "0.35-0.45", "red": "< 0.35", "random": "-"}
    for b, v in s["per_band"].items():
        lines.append(f"| {b} | {ranges.get(b, '')} | {v['successes']}/{v['grasps']} | {100 * v['successes'] / v['grasps']:.0f}% |")
    lines += ["", "## Failure reasons", "", "| reason | trials |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in s["failures"].items()]
    if s["no_grasp_reasons"]:
        lines += ["", "Why the planner returned no grasp:", ""]
        lines += [f"- {v} x {k}" for k, v in s["no_grasp_reasons"].items()]
    if s["planning_seconds_mean"] is not None:
        lines += ["", f"Planning time per cloud: mean {s['planning_seconds_mean']:.2f} s, max {s['planning_seconds_max']:.2f} s."]
    return "\n".join(lines + calibration_markdown(results["trials"]) + parameter_markdown(m))


def contact_rule(physics: dict) -> str:
    """The contact rule of a run's ``physics`` parameters; runs from before the rule was a
    parameter used the tolerant one."""
    return physics.get("contact_rule", "tolerant")


def run_setup(meta: dict) -> str:
    """The report title's gripper and contact rule: ``'thesis gripper, strict contact rule'``."""
    return f"{meta['detector']['gripper']['name']} gripper, {contact_rule(meta['physics'])} contact rule"


def contact_rule_sentence(physics: dict) -> str:
    """What counts as a collision on approach under the run's contact rule, as a report sentence."""
    if contact_rule(physics) == "strict":
        return ("Strict contact rule: any hand contact with the object or the table before the fingers close "
                "is a collision on approach.")
    return (f"Tolerant contact rule: only a hand penetration of the object or the table deeper than "
            f"{1000 * physics['collision_tolerance']:.1f} mm before the fingers close is a collision on approach.")


def calibration_markdown(records: list) -> list:
    """Report lines: the reliability table of the executed grasps that have a recorded ``confidence``
    (none when no grasp has one)."""
    from ..confidence import reliability, reliability_markdown

    graded = [a for r in records for a in r.get("attempts", []) if a.get("confidence") is not None]
    if not graded:
        return []
    rows = reliability([a["confidence"] for a in graded], [a["success"] for a in graded])
    return ["", "## Confidence calibration", "",
            f"The shipped confidence model's prediction against the observed success rate, {len(graded)} executed "
            "grasps in bins of predicted confidence (`normalgrasp.confidence`).", ""] + reliability_markdown(rows)


def parameter_markdown(meta: dict, tables=("physics", "sensor")) -> list:
    """Report lines: a table per parameter group of ``meta`` named in ``tables``, the objects, the gripper."""
    titles = {"physics": "Physical parameters", "sensor": "Sensor", "clutter": "Clutter protocol"}
    lines = []
    for key in tables:
        lines += ["", f"## {titles[key]}", "", "| parameter | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in meta[key].items()]
    lines += ["", "## Objects", "", "| object | mass kg | mass source | convex parts |", "|---|---|---|---|"]
    lines += [f"| {k} | {v['mass_kg']:.4g} | {v['mass_source']} | {v['convex_parts']} ({v.get('parts_source', 'V-HACD')}) |"
              for k, v in meta["objects"].items()]
    lines += ["", f"Gripper: {json.dumps(meta['detector']['gripper'])}", ""]
    return lines


def bar_chart(results: dict, path: Path) -> None:
    """Success rate per object as a PNG bar chart (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, m = results["summary"], results["meta"]
    names = list(s["per_object"])
    rates = [100 * v["successes"] / v["trials"] for v in s["per_object"].values()]
    fig, ax = plt.subplots(figsize=(max(4, 0.5 * len(names) + 2), 4))
    ax.bar(range(len(names)), rates, color="tab:green")
    ax.axhline(100 * s["rate"], color="k", ls="--", lw=1, label=f"overall {100 * s['rate']:.0f}%")
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    ax.set_ylim(0, 100)
    ax.set_ylabel("success rate, %")
    ax.set_title(f"{m['planner']}, {m['mode']}, {m['trials']} trials per object")
    ax.legend(loc="upper right")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _plain(obj) -> dict:
    import dataclasses

    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(obj).items()}


__all__ = ["run_benchmark", "run_trials", "summarise", "report_markdown", "REASONS"]
